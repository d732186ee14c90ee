"""Foot contacts and the clean-up that keeps planted feet where they landed.

Contacts are detected on the source motion (in a stitched dance: on the pieces
as placed, before any join corrected them), per foot, from the height and
horizontal speed of heel (the foot joint) and toe, with hysteresis: a contact
starts where the lower of heel and toe is within CONTACT_ON of its standing
height and the foot moves slower than SPEED_ON, and lasts until it rises past
CONTACT_OFF or moves faster than SPEED_OFF (heights in skeleton scales, speeds
in scales per second).

The clean-up holds each planted foot as it is at its contact's flattest frame
(heel and toe lowest): that position by two-bone IK of hip, knee and ankle (the
knee stays in the plane it bends in, the reach is clamped so the knee never
snaps straight) and that world orientation of the foot, blending in and out
over BLEND frames around each contact. The correction of the ankle's position
changes by at most SPEED_OFF (the fastest a foot in contact moves) from one frame
to the next (``rate_limited``), and the orientation follows it in proportion: a
hold that must end sooner than its ramp (a pinned span begins, the held point is
far from the foot after a seam) lets the foot slide there at that speed rather
than snap. A foot that does not slide is left exactly as it is.
"""
from __future__ import annotations

import logging

import numpy as np

from .kinematics import forward_kinematics, quat_multiply, quat_rotate
from .skeleton import Motion

CONTACT_ON, CONTACT_OFF = 0.03, 0.05
SPEED_ON, SPEED_OFF = 0.5, 1.0
BLEND = 4
MAX_REACH = 0.999  # of the leg's length
SIDES = ("left", "right")
log = logging.getLogger("choreo")


def hysteresis(start: np.ndarray, stay: np.ndarray) -> np.ndarray:
    """[T, ...] bool: on where ``start``, then on while ``stay``, off elsewhere (vectorised latch)."""
    T = len(start)
    decided = start | ~stay  # frames whose state does not depend on the past
    idx = np.where(decided, np.arange(T).reshape(-1, *([1] * (start.ndim - 1))), -1)
    last = np.maximum.accumulate(idx, axis=0)
    return np.where(last >= 0, np.take_along_axis(start, np.maximum(last, 0), axis=0), False)


def standing_heights(positions: np.ndarray, roles: dict[str, int]) -> np.ndarray:
    """[2, 2] standing height of the heel (row 0) and toe (row 1) of the left and right foot: the
    5th percentile of their heights over the frames of ``positions`` [T, J, 3]."""
    joints = [[roles["left_foot"], roles["right_foot"]], [roles["left_toe"], roles["right_toe"]]]
    return np.percentile(positions[:, joints, 1], 5, axis=0)


def contact_evidence(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float,
                     standing: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """[T, 2] bool each: where a contact of the left and right foot may start (low and slow) and
    where one may last, from joint positions [T, J, 3], heights measured from the ``standing``
    heights (``standing_heights``; of these frames when not given). Given those, each frame
    depends on its neighbours only; a contact is on where its latch says (``hysteresis``)."""
    heel = positions[:, [roles["left_foot"], roles["right_foot"]]]
    toe = positions[:, [roles["left_toe"], roles["right_toe"]]]
    standing = standing_heights(positions, roles) if standing is None else standing
    low = np.minimum(heel[..., 1] - standing[0], toe[..., 1] - standing[1]) / scale
    speed = np.linalg.norm(np.gradient(heel[..., [0, 2]], axis=0), axis=-1) * fps / scale
    return (low < CONTACT_ON) & (speed < SPEED_ON), (low < CONTACT_OFF) & (speed < SPEED_OFF)


def foot_contacts(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float,
                  standing: np.ndarray | None = None) -> np.ndarray:
    """[T, 2] bool contacts of the left and right foot from joint positions [T, J, 3]."""
    return hysteresis(*contact_evidence(positions, roles, fps, scale, standing))


def _ramps(on: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hold weights [T] of one foot from its contacts ``on`` [T] (1 in contact, ramping to 0 over
    BLEND frames before and after), and each frame's distance to the last contact frame before
    it and to the next after it."""
    T = len(on)
    frames = np.arange(T)
    dist_after = frames - np.maximum.accumulate(np.where(on, frames, -10 * T))
    dist_before = np.minimum.accumulate(np.where(on, frames, 10 * T)[::-1])[::-1] - frames
    return np.clip(1 - np.minimum(dist_after, dist_before) / (BLEND + 1), 0, 1), dist_after, dist_before


def hold_weights(contacts: np.ndarray) -> np.ndarray:
    """[T, 2] how much ``hold_planted_feet`` holds each foot at each frame, from contacts [T, 2]."""
    return np.stack([_ramps(contacts[:, side])[0] for side in range(contacts.shape[1])], axis=1)


def rate_limited(wanted: np.ndarray, zero: np.ndarray, step: float,
                 zero_outside: tuple[bool, bool] = (False, False)) -> np.ndarray:
    """The curve [T, D] nearest ``wanted`` [T, D] that changes by at most ``step`` (a Euclidean
    length) from one frame to the next and is 0 where ``zero`` [T]: each frame's length capped
    by ``step`` times its distance in frames to the nearest zero (``zero_outside``: also to the
    frame just before or after the curve, when it is cut out of a longer one there), then a
    forward and a backward
    pass that move each frame towards the wanted value by at most ``step`` from its neighbour."""
    T = len(wanted)
    frames = np.arange(T)
    far = 10 * T + 10
    after = frames - np.maximum.accumulate(np.where(zero, frames, -1 if zero_outside[0] else -far))
    before = np.minimum.accumulate(np.where(zero, frames, T if zero_outside[1] else far)[::-1])[::-1] - frames
    cap = step * np.minimum(after, before).astype(float)
    length = np.linalg.norm(wanted, axis=1)
    capped = wanted * np.minimum(1.0, cap / np.maximum(length, 1e-300))[:, None]
    # only runs whose wanted values change faster than ``step`` need the passes (a sequential
    # recursion, so over those frames alone)
    out = capped.copy()
    jumps = np.flatnonzero(np.linalg.norm(np.diff(capped, axis=0), axis=1) > step * (1 + 1e-9))
    if not len(jumps):
        return out
    runs = np.flatnonzero(zero)
    for a, b in _runs_around(jumps, runs, T):
        seq = out[a:b].tolist()
        for order in (range(1, b - a), range(b - a - 2, -1, -1)):
            for t in order:
                prev = seq[t - 1] if order.step == 1 else seq[t + 1]
                d = [x - y for x, y in zip(seq[t], prev)]
                n = sum(x * x for x in d) ** 0.5
                if n > step:
                    seq[t] = [y + x * step / n for x, y in zip(d, prev)]
        out[a:b] = seq
    return out


def _runs_around(jumps: np.ndarray, zeros: np.ndarray, T: int) -> list[tuple[int, int]]:
    """The stretches [a, b) between zero frames (each bounded by them or the ends) holding a jump."""
    bounds = np.concatenate([[-1], zeros, [T]])
    k = np.searchsorted(bounds, jumps, side="right")
    return [(int(bounds[i - 1]) + 1, int(bounds[i])) for i in np.unique(k)]


def _chains(motion: Motion, roles: dict[str, int]) -> list[tuple[int, int, int]] | None:
    """(hip, knee, ankle) joint indices per side, or None when a leg is not a direct two-bone chain."""
    parents = motion.skeleton.parents
    chains = []
    for side in SIDES:
        hip, knee, ankle = roles[f"{side}_hip"], roles[f"{side}_knee"], roles[f"{side}_foot"]
        if parents[knee] != hip or parents[ankle] != knee:
            return None
        chains.append((hip, knee, ankle))
    return chains


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotations turning directions a [n, 3] onto b [n, 3], as quaternions [n, 4]."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=1, keepdims=True)
    half = 0.5 * np.arctan2(s[:, 0], (a * b).sum(1))
    unit = np.where(s > 1e-12, axis / np.maximum(s, 1e-12), 0.0)
    return np.concatenate([unit * np.sin(half)[:, None], np.cos(half)[:, None]], axis=1)


def _inverse(q: np.ndarray) -> np.ndarray:
    """Inverses of unit quaternions [..., 4] (x, y, z, w)."""
    return q * [-1.0, -1.0, -1.0, 1.0]


def hold_planted_feet(motion: Motion, contacts: np.ndarray, roles: dict[str, int],
                      editable: np.ndarray | None = None, cut: tuple[bool, bool] = (False, False)) -> Motion:
    """The motion with each foot held where its contacts [T, 2] began (see the module docstring);
    only frames where ``editable`` [T] is true change (e.g. not a pinned span). ``cut``: the motion
    is a stretch of a longer one, cut at a frame before (after) it where no foot is held."""
    chains = _chains(motion, roles)
    if chains is None:
        log.warning("the legs are not hip-knee-ankle chains; feet are left as they are")
        return motion
    T = motion.n_frames
    rotations = motion.rotations.copy()
    glob_q, pos = forward_kinematics(motion)
    scale = motion.skeleton.scale()
    frames = np.arange(T)
    for side, (hip, knee, ankle) in enumerate(chains):
        on = contacts[:, side]
        if not on.any():
            continue
        # each contact holds the foot as it is at the contact's flattest frame (heel and toe lowest)
        edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
        begin, end = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        # heights within a billionth of the skeleton of the lowest are ties, the first taken: a
        # turned or moved copy of the dance then holds the same frames
        flatness = pos[:, ankle, 1] + pos[:, roles[f"{SIDES[side]}_toe"], 1]
        flat = np.array([a + int(np.argmax(flatness[a:b] <= flatness[a:b].min() + 1e-9 * scale))
                         for a, b in zip(begin, end)])
        landed = np.zeros(T, int)
        landed[begin] = flat
        landed = np.maximum.accumulate(np.where(np.isin(frames, begin), landed, 0))
        # the held point of a ramp is that of the nearest contact
        w, dist_after, dist_before = _ramps(on)
        if editable is not None:
            w = w * editable
        anchor = np.where(on, landed, np.where(dist_after <= dist_before,
                                               landed[np.clip(frames - dist_after, 0, T - 1)],
                                               np.clip(frames + dist_before, 0, T - 1)))
        # the correction may change by at most a contact's own speed limit a frame: entering,
        # leaving or losing a hold (a pinned span, a jump of the held point) never snaps the foot
        wanted = w[:, None] * (pos[anchor, ankle] - pos[:, ankle])
        shift = rate_limited(wanted, w <= 0, SPEED_OFF * scale / motion.fps, cut)
        full = np.linalg.norm(pos[anchor, ankle] - pos[:, ankle], axis=1)
        w = np.where(full > 1e-12, np.minimum(np.linalg.norm(shift, axis=1) / np.maximum(full, 1e-12), 1.0), w)
        # a frame whose foot is where it is held is left exactly as it is
        sel = np.flatnonzero(w > 0)
        sel = sel[np.abs(shift[sel]).max(axis=1) >= 1e-9]
        if not len(sel):
            continue
        H, K, A = pos[sel, hip], pos[sel, knee], pos[sel, ankle]
        target = A + shift[sel]
        l1 = np.linalg.norm(K - H, axis=1)
        l2 = np.linalg.norm(A - K, axis=1)
        to = target - H
        d_now = np.linalg.norm(A - H, axis=1)
        d = np.clip(np.linalg.norm(to, axis=1), np.abs(l1 - l2) + 1e-6,
                    np.maximum(MAX_REACH * (l1 + l2), d_now))  # no knee pops; a straight leg stays as it was
        u = to / np.maximum(np.linalg.norm(to, axis=1, keepdims=True), 1e-12)
        bend = (K - H) - ((K - H) * u).sum(1, keepdims=True) * u  # the knee's side of the hip-target line, kept
        bend /= np.maximum(np.linalg.norm(bend, axis=1, keepdims=True), 1e-12)
        cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1, 1)
        K2 = H + l1[:, None] * (cos_a[:, None] * u + np.sqrt(1 - cos_a ** 2)[:, None] * bend)
        A2 = H + d[:, None] * u
        swing1 = _swing(K - H, K2 - H)
        hip_new = quat_multiply(swing1, glob_q[sel, hip])
        swing2 = _swing(quat_rotate(swing1, A - K), A2 - K2)
        knee_new = quat_multiply(quat_multiply(swing2, swing1), glob_q[sel, knee])
        parent = motion.skeleton.parents[hip]
        parent_g = glob_q[sel, parent] if parent >= 0 else np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(sel), 4))
        rotations[sel, hip] = quat_multiply(_inverse(parent_g), hip_new)
        rotations[sel, knee] = quat_multiply(_inverse(hip_new), knee_new)
        # the planted foot keeps the orientation of that frame too (blended like the position)
        own, held = glob_q[sel, ankle], glob_q[anchor[sel], ankle]
        held = held * np.where((own * held).sum(1, keepdims=True) < 0, -1.0, 1.0)
        foot = (1 - w[sel, None]) * own + w[sel, None] * held
        foot /= np.linalg.norm(foot, axis=1, keepdims=True)
        rotations[sel, ankle] = quat_multiply(_inverse(knee_new), foot)
    return Motion(motion.skeleton, motion.fps, rotations, motion.translations)
