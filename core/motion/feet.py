"""Foot contacts and the clean-up that takes the joins' sliding out of planted feet.

Contacts are detected on the source motion (in a stitched dance: on the pieces
as placed, before any join corrected them), per foot, from the height and
horizontal speed of heel (the foot joint) and toe, with hysteresis: a contact
starts where the lower of heel and toe is within CONTACT_ON of its standing
height and the foot moves slower than SPEED_ON, and lasts until it rises past
CONTACT_OFF or moves faster than SPEED_OFF (heights in skeleton scales, speeds
in scales per second). A glide on the floor stays one contact; a walk's swing
ends it.

In contact the clean-up makes the foot move as it moves in the pieces as placed,
from the frame it lands on (the contact's flattest frame, heel and toe lowest):
the joins' drift is taken out, while the dancer's own glide or pivot is kept
(steps faster than GLIDE_SPEED are followed, slower than PLANT_SPEED held still,
``glide_weights``, a foot held no farther than HOLD_REACH from its creeping source);
it rises and sinks as the placed foot does. The ankle gets
there by two-bone IK of hip, knee and ankle (the knee stays on the side of the
leg it bends to, ``knee_directions``, and a knee bent backwards is bent forwards;
a hold stretches the leg by at most REACH_GAIN, never past MAX_REACH, so the knee
never snaps straight), the foot's world orientation turns as the placed foot's does.
Between contacts the correction passes from one contact's to the next, and it
fades in and out within FADE (``_fade_weights``); it changes by at most
CORRECTION_SPEED from one frame to the next (``rate_limited``, the turn at the
toe's reach of that speed): a hold that must end sooner (a pinned span begins)
lets the foot slide there at that speed rather than snap. A foot already where
it is held is left exactly as it is.
"""
from __future__ import annotations

import logging

import numpy as np
from scipy.spatial.transform import Rotation

from .kinematics import forward_kinematics, quat_multiply, quat_rotate
from .skeleton import Motion

CONTACT_ON, CONTACT_OFF = 0.03, 0.05
SPEED_ON, SPEED_OFF = 0.5, 2.0  # a glide stays a contact; a walk's swing (4-5 scales/s) does not
CORRECTION_SPEED = 1.0  # scales per second: the fastest the clean-up's correction of a foot changes
PLANT_SPEED, GLIDE_SPEED = 0.3, 0.8  # scales per second: ``glide_weights``
HOLD_REACH = 0.1  # scales: the farthest a held foot stays behind its slowly creeping source
FADE = 0.15  # s: the longest a held foot's correction takes to fade in or out
MAX_REACH = 0.999  # of the leg's length
REACH_GAIN = 0.05  # of the leg's length: the most a hold stretches a leg
KNEE_BENT = 0.2  # of the thigh's length: a knee this far off the hip-ankle line says where it bends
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


def fade_frames(fps: float) -> int:
    """Frames over which a held foot's correction fades in before a contact and out after it."""
    return max(1, int(np.ceil(FADE * fps)))


def _fade_weights(on: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For one foot's contacts ``on`` [T]: each frame's weights [T] of the last contact before it
    and of the next after it (1 in contact; between two contacts they share the gap, a smooth
    step from one to the other, and fade to 0 within ``fade_frames`` of each), and the indices
    [T] of those two contact frames (clipped into range where there is none)."""
    T = len(on)
    frames = np.arange(T)
    last = np.maximum.accumulate(np.where(on, frames, -1))
    following = np.minimum.accumulate(np.where(on, frames, T)[::-1])[::-1]
    after = np.where(last >= 0, frames - last, np.inf)
    before = np.where(following < T, following - frames, np.inf)
    span = np.clip(after + before, 1, fade_frames(fps) + 1)
    w_after = np.clip(1 - after / span, 0, 1)
    w_before = np.clip(1 - before / span, 0, 1)
    smooth = lambda w: w * w * (3 - 2 * w)  # noqa: E731  (h(w) + h(1 - w) = 1: a shared gap stays whole)
    return smooth(w_after), smooth(w_before), np.clip(last, 0, T - 1), np.clip(following, 0, T - 1)


def hold_weights(contacts: np.ndarray, fps: float) -> np.ndarray:
    """[T, 2] how much ``hold_planted_feet`` holds each foot at each frame, from contacts [T, 2]."""
    return np.stack([np.maximum(*_fade_weights(contacts[:, side], fps)[:2]) for side in range(contacts.shape[1])],
                    axis=1)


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


def _across(H: np.ndarray, K: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The knee's offset [n, 3] from the hip-ankle line of legs (hip H, knee K, ankle A [n, 3])."""
    u = (A - H) / np.maximum(np.linalg.norm(A - H, axis=1, keepdims=True), 1e-12)
    return (K - H) - ((K - H) * u).sum(1, keepdims=True) * u


def knee_directions(motion: Motion, roles: dict[str, int]) -> np.ndarray | None:
    """[2, 3] the way each knee bends, in its thigh's frame: the mean direction of the knee's
    offset from the hip-ankle line over the frames whose knee bends by more than KNEE_BENT of
    the thigh's length; None when the legs are not two-bone chains or never bend."""
    chains = _chains(motion, roles)
    if chains is None:
        return None
    glob_q, pos = forward_kinematics(motion)
    out = []
    for hip, knee, ankle in chains:
        across = _across(pos[:, hip], pos[:, knee], pos[:, ankle])
        thigh = np.linalg.norm(pos[:, knee] - pos[:, hip], axis=1)
        bent = np.linalg.norm(across, axis=1) > KNEE_BENT * thigh
        if not bent.any():
            return None
        local = quat_rotate(_inverse(glob_q[bent, hip]), across[bent])
        mean = (local / np.linalg.norm(local, axis=1, keepdims=True)).mean(0)
        if np.linalg.norm(mean) < 1e-6:
            return None
        out.append(mean / np.linalg.norm(mean))
    return np.array(out)


def glide_weights(speed: np.ndarray) -> np.ndarray:
    """How much of a planted foot's own motion is kept, from its speed (scales per second): none
    below PLANT_SPEED (a foot on the floor that creeps: capture noise, the time-stretch), all of
    it from GLIDE_SPEED on (a slide on purpose), linear between."""
    return np.clip((speed - PLANT_SPEED) / (GLIDE_SPEED - PLANT_SPEED), 0.0, 1.0)


def _reference_path(positions: np.ndarray | None, orientations: np.ndarray | None, seams: np.ndarray,
                    T: int, fps: float, scale: float) -> tuple[np.ndarray, np.ndarray, Rotation]:
    """A held foot's reference: the placed ankle's path [T, 3], the same with its horizontal
    steps weighted by ``glide_weights`` [T, 3], and its world orientation [T], each continued
    across the seams (the step into a new piece is a cut, not a motion of the foot); heights
    are the placed foot's own. Without positions a foot standing still."""
    if positions is None:
        return np.zeros((T, 3)), np.zeros((T, 3)), Rotation.identity(T)
    steps = np.diff(positions, axis=0)
    seams = np.asarray(seams, int)
    inside = seams[(seams >= 1) & (seams < T)]
    steps[inside - 1] = 0.0
    weights = glide_weights(np.linalg.norm(steps[:, [0, 2]], axis=1) * fps / scale)
    paths = []
    for w in (1.0, weights[:, None]):
        path = np.concatenate([np.zeros((1, 3)), np.cumsum(steps * w, axis=0)])
        path[:, 1] = positions[:, 1]  # never a sum that drifts
        paths.append(path)
    turns = Rotation.from_quat(orientations)
    # per piece one right factor that makes the orientation continue the piece before: the
    # world-frame turn from one frame to another, turns[b] * turns[a].inv(), is then the
    # placed foot's own within a piece and leaves out the cut between pieces
    factors = np.tile([0.0, 0.0, 0.0, 1.0], (T, 1))
    factor = Rotation.identity()
    for s in inside:
        factor = turns[s].inv() * turns[s - 1] * factor
        factors[s:] = factor.as_quat()
    return paths[0], paths[1], turns * Rotation.from_quat(factors)


def _faded(held: np.ndarray, on: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Corrections [T, D] that are ``held`` [T, D] in contact (``on`` [T]), pass from one contact's
    to the next over the gap between them and fade out within ``fade_frames`` of a contact
    (``_fade_weights``); and [T] bool, where no contact reaches (the correction is zero there)."""
    w_after, w_before, last, following = _fade_weights(on, fps)
    out = w_after[:, None] * held[last] + w_before[:, None] * held[following]
    out[on] = held[on]
    return out, (w_after <= 0) & (w_before <= 0) & ~on


def _corrections(motion: Motion, glob_q: np.ndarray, pos: np.ndarray, ankle: int, toe: int, on: np.ndarray,
                 editable: np.ndarray, reference: tuple[np.ndarray, np.ndarray] | None, seams: np.ndarray,
                 cut: tuple[bool, bool]) -> tuple[np.ndarray, np.ndarray]:
    """One foot's corrections [T, 3] of the ankle's position and of the foot's world orientation
    (a rotation vector) over its contacts ``on`` [T], following ``reference`` (the placed
    ankle's positions [T, 3] and orientations [T, 4]; None: standing still); zero where
    ``editable`` [T] is false."""
    T = motion.n_frames
    scale = motion.skeleton.scale()
    # each contact holds the foot as it is at the contact's flattest frame (heel and toe
    # lowest); heights within a billionth of the skeleton of the lowest are ties, the first
    # taken: a turned or moved copy of the dance then holds the same frames
    edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
    begin, end = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    flatness = pos[:, ankle, 1] + pos[:, toe, 1]
    flat = np.array([a + int(np.argmax(flatness[a:b] <= flatness[a:b].min() + 1e-9 * scale))
                     for a, b in zip(begin, end)])
    landed = np.zeros(T, int)
    landed[begin] = flat
    landed = np.maximum.accumulate(np.where(np.isin(np.arange(T), begin), landed, 0))
    path, gliding, turns = _reference_path(*(reference or (None, None)), seams, T, motion.fps, scale)
    # in contact the foot moves as its reference does from the landing on: the joins' drift is
    # taken out, the dancer's own glide or pivot kept, a creep held up to HOLD_REACH
    held = (gliding - gliding[landed]) - (path - path[landed])
    held *= np.minimum(1.0, HOLD_REACH * scale / np.maximum(np.linalg.norm(held, axis=1), 1e-300))[:, None]
    shift = pos[landed, ankle] + path - path[landed] + held - pos[:, ankle]
    own = Rotation.from_quat(glob_q[:, ankle])
    turn = (turns * turns[landed].inv() * own[landed] * own.inv()).as_rotvec()
    shift, free = _faded(np.where(on[:, None], shift, 0.0), on, motion.fps)
    turn, _ = _faded(np.where(on[:, None], turn, 0.0), on, motion.fps)
    free = free | ~editable
    # neither correction changes faster than CORRECTION_SPEED (the toe's, for the turn):
    # entering, leaving or losing a hold (a pinned span) never snaps the foot
    step = CORRECTION_SPEED * scale / motion.fps
    foot_length = max(float(np.linalg.norm(motion.skeleton.offsets[toe])), 1e-6 * scale)
    shift = rate_limited(np.where(free[:, None], 0.0, shift), free, step, cut)
    turn = rate_limited(np.where(free[:, None], 0.0, turn), free, step / foot_length, cut)
    return shift, turn


def hold_planted_feet(motion: Motion, contacts: np.ndarray, roles: dict[str, int],
                      editable: np.ndarray | None = None, cut: tuple[bool, bool] = (False, False),
                      placed: tuple[np.ndarray, np.ndarray] | None = None, seams: np.ndarray = (),
                      knees: np.ndarray | None = None) -> Motion:
    """The motion with each planted foot following its reference from where it lands (see the
    module docstring); only frames where ``editable`` [T] is true change (e.g. not a pinned span).

    contacts : [T, 2] bool, per foot
    cut : the motion is a stretch of a longer one, cut at a frame before (after) it where no
        foot is held
    placed : the ankles' world positions [T, 2, 3] and orientations [T, 2, 4] in the pieces as
        placed, before the joins corrected them, cut together at ``seams`` (frames); without
        them a planted foot stands still
    knees : [2, 3] ``knee_directions``, the way each knee bends (of this motion when not given)
    """
    chains = _chains(motion, roles)
    if chains is None:
        log.warning("the legs are not hip-knee-ankle chains; feet are left as they are")
        return motion
    T = motion.n_frames
    rotations = motion.rotations.copy()
    glob_q, pos = forward_kinematics(motion)
    scale = motion.skeleton.scale()
    knees = knee_directions(motion, roles) if knees is None else knees
    editable = np.ones(T, bool) if editable is None else np.asarray(editable, bool)
    for side, (hip, knee, ankle) in enumerate(chains):
        toe = roles[f"{SIDES[side]}_toe"]
        on = contacts[:, side] & editable
        if on.any():
            reference = None if placed is None else (placed[0][:, side], placed[1][:, side])
            shift, turn = _corrections(motion, glob_q, pos, ankle, toe, on, editable, reference, seams, cut)
        else:
            shift, turn = np.zeros((T, 3)), np.zeros((T, 3))
        moved = (np.abs(shift).max(axis=1) >= 1e-9) | (np.abs(turn).max(axis=1) >= 1e-9)
        # a knee bent backwards is bent forwards instead, by as much (mirrored about the leg's
        # straight line: continuous where the leg passes straight), wherever it may be edited
        forward = None
        if knees is not None:
            line = pos[:, ankle] - pos[:, hip]
            line /= np.maximum(np.linalg.norm(line, axis=1, keepdims=True), 1e-12)
            forward = quat_rotate(glob_q[:, hip], np.broadcast_to(knees[side], (T, 3)))
            forward -= (forward * line).sum(1, keepdims=True) * line
            forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-12)
            backward = ((_across(pos[:, hip], pos[:, knee], pos[:, ankle]) * forward).sum(1) < -1e-9 * scale) & editable
            moved |= backward
        # a frame whose foot is where it is held and whose knee bends forwards is left exactly as it is
        sel = np.flatnonzero(moved)
        if not len(sel):
            continue
        H, K, A = pos[sel, hip], pos[sel, knee], pos[sel, ankle]
        target = A + shift[sel]
        l1 = np.linalg.norm(K - H, axis=1)
        l2 = np.linalg.norm(A - K, axis=1)
        to = target - H
        d_now = np.linalg.norm(A - H, axis=1)
        # the held leg stretches at most REACH_GAIN of its length further than the leg as it is
        # (never past MAX_REACH, unless it is already): a held point out of reach lets the foot
        # slide, where pulling the leg straight would snap the knee when it comes back in reach
        d = np.clip(np.linalg.norm(to, axis=1), np.abs(l1 - l2) + 1e-6,
                    np.minimum(np.maximum(MAX_REACH * (l1 + l2), d_now), d_now + REACH_GAIN * (l1 + l2)))
        u = to / np.maximum(np.linalg.norm(to, axis=1, keepdims=True), 1e-12)
        # the knee stays on the side of the leg it bends to (off the hip-ankle line, carried over
        # to the hip-target line); a leg too straight to say which side that is bends the way
        # its knees bend (knee_directions), the more the larger the correction
        bend = _across(H, K, A)
        if forward is not None:
            ahead = forward[sel]
            bend -= 2 * np.minimum((bend * ahead).sum(1, keepdims=True), 0.0) * ahead
            bend += np.minimum(KNEE_BENT * l1, np.linalg.norm(shift[sel], axis=1))[:, None] * ahead
        bend = bend - (bend * u).sum(1, keepdims=True) * u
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
        foot = quat_multiply(Rotation.from_rotvec(turn[sel]).as_quat(), glob_q[sel, ankle])
        rotations[sel, ankle] = quat_multiply(_inverse(knee_new), foot)
    return Motion(motion.skeleton, motion.fps, rotations, motion.translations)
