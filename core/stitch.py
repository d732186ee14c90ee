"""Plan + library -> one continuous dance.

Each placement's source span is resampled onto its target span through its
time warp (rhythm synchronisation) and placed so that its root heading and
ground position continue from the previous placement's; its height stays as
recorded (every dance stands on y = 0 in the library). A pinned placement thus
keeps its joint rotations; its root only gets one heading and ground offset.

Join policy ``"inertialise"`` (the default): at each seam one side is corrected
over its blend window (``Placement.blend_in`` of the later placement, or
``blend_out`` of the earlier one when only the later is pinned): the offset
that makes it continue the other side at that side's velocity, and the velocity
difference, decay to zero along a cubic Hermite curve (h00 x0 + h10 v0), for
every joint rotation and the root position, so poses and their rates are
continuous across the seam. A window before a seam is the same correction run
backwards in time. Blending moves the legs, so inside the windows the root is
then corrected to keep a planted foot where it stands (no sliding) and the
lowest foot point at the height it had before blending (no floating or sinking).
A placement whose ``join`` is ``"slerp"`` is instead cross-faded into from the one before:
over the earlier placement's ``blend_out`` before the seam and its own ``blend_in`` after
it, the earlier motion continued past its end and this one begun early are blended, joint
rotations by SLERP and the root linearly (the two-level synchroniser's overlaps); with
``"slerp-hold"`` the two sides are held at their last and first frames instead (a SLERP
from one pose to the other, for words that do not meet).
Join policy ``"cut"`` concatenates without correction. Last, planted feet are
held where they landed by leg IK (``core.motion.feet``).
Before the first placement the dancer holds its first pose, after the last its last.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import ChoreoError
from .library import Library
from .motion.feet import foot_contacts, hold_planted_feet, standing_heights
from .motion.features import headings, yaw_matrices
from .motion.kinematics import joint_positions, resample
from .motion.skeleton import Motion
from .plan import Placement, Plan

TRANSITION = 0.3
STANDING_FRAMES = 20_000  # library frames a library's standing foot heights are measured on
JOINS = ("inertialise", "cut")


def _yaw_quats(angles: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.outer(angles, [0.0, 1.0, 0.0]))


def bar_placements(lib: Library, segments: Sequence[int], bars: np.ndarray,
                   transition: float = TRANSITION) -> list[Placement]:
    """One library segment per bar [K, 2], with the default join windows."""
    plan = Plan("bars", {}, [lib.segment_placement(int(m), a, b) for m, (a, b) in zip(segments, bars)], 0.0)
    return plan.with_blends(transition).placements


def assemble(lib: Library, placements: Plan | Sequence[Placement], fps: float | None = None,
             duration: float | None = None, join: str = "inertialise", feet: bool = True) -> tuple[Motion, np.ndarray]:
    """Stitch placements (song order, contiguous) into one dance on the library's skeleton.

    With ``feet``, planted feet are held where they landed (``core.motion.feet``),
    contacts taken from the pieces as placed, before any join corrected them.

    Returns the dance (frame f at time f / fps, lasting ``duration`` or to the
    last placement's end) and the frame index of every seam [P - 1].
    """
    if isinstance(placements, Plan):
        placements = placements.placements
    if join not in JOINS:
        raise ChoreoError(f"join policy {join!r} is not one of {', '.join(JOINS)}")
    fps = float(fps or lib.fps)
    spans = np.array([[p.start, p.end] for p in placements])
    end = max(float(duration or 0.0), float(spans[-1, 1]))
    n_frames = int(np.floor(end * fps)) + 1
    first = np.ceil(spans[:, 0] * fps - 1e-9).astype(int)
    last = np.ceil(spans[:, 1] * fps - 1e-9).astype(int)  # exclusive
    J = lib.skeleton.n_joints
    rotations = np.zeros((n_frames, J, 4))
    translations = np.zeros((n_frames, J, 3))
    pieces = {q: resample(lib.dances[lib.dance_index(p.dance, p.mirrored)].motion,
                          p.source_times(np.arange(first[q], last[q]) / fps))
              for q, p in enumerate(placements) if last[q] > first[q]}
    yaw_start, yaw_end = _piece_headings(lib, list(pieces.values()))
    pos = np.zeros(3)
    yaw = 0.0
    transforms = {}  # q -> (turn, the piece's first root position, where it is placed)
    for (q, piece), yaw0, (end_a, end_b) in zip(pieces.items(), yaw_start, yaw_end):
        n = piece.n_frames
        turn = yaw - yaw0
        transforms[q] = (turn, piece.translations[0, 0].copy(), pos)
        rot, placed = _placed(piece, *transforms[q])
        rotations[first[q]:last[q]] = rot
        translations[first[q]:last[q]] = piece.translations
        translations[first[q]:last[q], 0] = placed
        # continue one frame beyond the end, so consecutive placements do not repeat a position
        step = placed[-1] - placed[-2] if n > 1 else np.zeros(3)
        pos = (placed[-1] + step) * [1.0, 0.0, 1.0]
        yaw = float(end_b + turn + np.angle(np.exp(1j * (end_b - end_a))))
    rotations[:first[0]] = rotations[first[0]]
    translations[:first[0]] = translations[first[0]]
    rotations[last[-1]:] = rotations[last[-1] - 1]
    translations[last[-1]:] = translations[last[-1] - 1]
    seams = first[1:]
    dance = Motion(lib.skeleton, fps, rotations, translations)
    contacts = None
    if feet or join != "cut":
        contacts = foot_contacts(joint_positions(dance), lib.roles, fps, lib.skeleton.scale(), library_standing(lib))
    if join != "cut":
        slerp = np.array([p.join != "inertialise" for p in placements[1:]], bool)
        _cross_fade(dance, lib, placements, first, last, transforms, np.flatnonzero(slerp) + 1, fps)
        dance = _inertialise(dance, placements, seams, fps, lib, contacts, skip=slerp)
    if feet:
        # a pinned span keeps its own joint rotations, except in the join windows at its edges
        editable = np.ones(n_frames, bool)
        for p in placements:
            if p.pinned:
                editable[int(np.ceil((p.start + p.blend_in) * fps - 1e-9)):
                         int(np.ceil((p.end - p.blend_out) * fps - 1e-9))] = False
        dance = hold_planted_feet(dance, contacts, lib.roles, editable)
    return dance, seams


def library_standing(lib: Library) -> np.ndarray:
    """[2, 2] standing heights of heel and toe of each foot over the library's dances
    (``core.motion.feet.standing_heights`` of up to STANDING_FRAMES frames spread over them),
    made once per library: every stretch of every dance then finds its contacts alike,
    whatever else is in the plan."""
    standing = getattr(lib, "_standing", None)
    if standing is None:
        motions = [d.motion for d in lib.dances]
        step = max(1, int(np.ceil(sum(m.n_frames for m in motions) / STANDING_FRAMES)))
        rot = np.concatenate([np.asarray(m.rotations[::step]) for m in motions])
        trans = np.concatenate([np.asarray(m.translations[::step]) for m in motions])
        standing = standing_heights(joint_positions(Motion(lib.skeleton, lib.fps, rot, trans)), lib.roles)
        lib._standing = standing
    return standing


def _piece_headings(lib: Library, pieces: list[Motion]) -> tuple[np.ndarray, np.ndarray]:
    """Facing yaw of each piece's first frame [P], and of its last two frames [P, 2] (the same
    frame twice for a one-frame piece), from one forward-kinematics pass over those frames only."""
    index = np.array([[0, max(0, p.n_frames - 2), p.n_frames - 1] for p in pieces])
    frames = Motion(lib.skeleton, lib.fps, np.concatenate([p.rotations[i] for p, i in zip(pieces, index)]),
                    np.concatenate([p.translations[i] for p, i in zip(pieces, index)]))
    yaw = headings(joint_positions(frames), lib.roles).reshape(-1, 3)
    return yaw[:, 0], yaw[:, 1:]


def _placed(piece: Motion, turn: float, origin: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A piece's rotations [n, J, 4] and root positions [n, 3] turned by ``turn`` about the
    vertical and moved so that ``origin`` (a root position of its dance) lands on ``pos`` on the
    ground; heights stay as recorded."""
    root = piece.translations[:, 0]
    ground = (root - origin) * [1.0, 0.0, 1.0]
    placed = np.einsum("ij,tj->ti", yaw_matrices(np.array([turn]))[0], ground) + pos
    placed[:, 1] = root[:, 1]
    rot = piece.rotations.copy()
    rot[:, 0] = (_yaw_quats(np.full(len(rot), turn)) * Rotation.from_quat(rot[:, 0])).as_quat()
    return rot, placed


def _cross_fade(dance: Motion, lib: Library, placements: Sequence[Placement], first: np.ndarray, last: np.ndarray,
                transforms: dict, joins: np.ndarray, fps: float) -> None:
    """SLERP seams, in place: over the earlier placement's ``blend_out`` before the seam and the
    later one's ``blend_in`` after it, the earlier motion continued past its end (its warp's
    last stretch goes on; held at its last frame for "slerp-hold") is cross-faded into the
    later one begun early (held at its first frame), joint rotations by SLERP and the root
    position linearly, the later weight rising from 0 to 1."""
    for q in joins:
        a, b = placements[q - 1], placements[q]
        if q - 1 not in transforms or q not in transforms:
            continue
        s = first[q]
        lo, hi = max(s - int(round(a.blend_out * fps)), first[q - 1]), min(s + int(round(b.blend_in * fps)), last[q])
        if hi - lo < 2:
            continue
        frames = np.arange(lo, hi)
        sides = []
        for p, r in ((a, q - 1), (b, q)):
            d = lib.dances[lib.dance_index(p.dance, p.mirrored)].motion
            times = p.source_times(frames / fps)
            if b.join == "slerp-hold":  # each side held at its own end frame outside its span
                times = np.clip(times, p.source_start, p.source_end)
            times = np.clip(times, 0.0, d.duration)
            sides.append(_placed(resample(d, times), *transforms[r]))
        (rot_a, root_a), (rot_b, root_b) = sides
        w = (frames - lo + 0.5) / (hi - lo)
        J = rot_a.shape[1]
        ra, rb = Rotation.from_quat(rot_a.reshape(-1, 4)), Rotation.from_quat(rot_b.reshape(-1, 4))
        step = (ra.inv() * rb).as_rotvec() * np.repeat(w, J)[:, None]
        dance.rotations[frames] = (ra * Rotation.from_rotvec(step)).as_quat().reshape(-1, J, 4)
        dance.translations[frames, 0] = (1 - w)[:, None] * root_a + w[:, None] * root_b


def _inertialise(dance: Motion, placements: Sequence[Placement], seams: np.ndarray, fps: float,
                 lib: Library, contacts: np.ndarray, skip: np.ndarray | None = None) -> Motion:
    """Cubic corrections at every seam but those ``skip`` [P - 1] marks (cross-faded already);
    the heels in ``contacts`` [T, 2] must not slide."""
    n_frames = dance.n_frames
    keep = np.ones(len(seams), bool) if skip is None else ~skip
    after = np.array([p.blend_in for p in placements[1:]]) * keep
    before = np.array([p.blend_out for p in placements[:-1]]) * keep
    forward = after > 0
    backward = ~forward & (before > 0)
    dance = _join(dance, seams[forward], np.round(after[forward] * fps).astype(int), lib, contacts)
    if backward.any():
        # a window before the seam is the forward correction of the time-reversed dance
        reverse = lambda m: Motion(m.skeleton, m.fps, m.rotations[::-1].copy(), m.translations[::-1].copy())
        dance = reverse(_join(reverse(dance), n_frames - seams[backward],
                              np.round(before[backward] * fps).astype(int), lib, contacts[::-1]))
    return dance


def _seam_windows(seams: np.ndarray, h: np.ndarray, n_frames: int) -> tuple[np.ndarray, ...]:
    """Frames after each seam (h[s] of them), their seam, and the cubic Hermite basis
    h00(u), h10(u) at u = k / h[s]."""
    seam_of = np.repeat(np.arange(len(seams)), h)
    k = np.arange(len(seam_of)) - np.repeat(np.cumsum(h) - h, h)
    u = k / h[seam_of]
    h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
    frames = seams[seam_of] + k
    ok = frames < n_frames
    return frames[ok], seam_of[ok], h00[ok], h10[ok]


def _join(dance: Motion, seams: np.ndarray, h: np.ndarray, lib: Library, planted: np.ndarray) -> Motion:
    """Inertialise the frames after each seam over h[s] frames (see the module docstring); a heel
    ``planted`` [T, 2] must not slide."""
    T, J = dance.n_frames, dance.skeleton.n_joints
    keep = (seams >= 2) & (seams < T - 1) & (h >= 1)
    seams, h = seams[keep], h[keep]
    if len(seams) == 0:
        return dance
    order = np.argsort(seams)
    seams, h = seams[order], h[order]
    q = lambda f: Rotation.from_quat(dance.rotations[f].reshape(-1, 4))
    # the offset that makes B start where A, continued at its last velocity, would be,
    # and the velocity difference; both decay to zero along a cubic Hermite curve
    va = (q(seams - 2).inv() * q(seams - 1)).as_rotvec()
    vb = (q(seams).inv() * q(seams + 1)).as_rotvec()
    x0 = (q(seams).inv() * q(seams - 1) * Rotation.from_rotvec(va)).as_rotvec()
    v0 = va - vb
    gap = np.diff(np.append(seams, T))
    frames, seam_of, h00, h10 = _seam_windows(seams, h, T)
    ok = (frames - seams[seam_of]) < gap[seam_of]
    frames, seam_of, h00, h10 = frames[ok], seam_of[ok], h00[ok], h10[ok]
    x0, v0 = x0.reshape(len(seams), J, 3), v0.reshape(len(seams), J, 3)
    hs = h[seam_of].astype(float)
    offset = h00[:, None, None] * x0[seam_of] + (hs * h10)[:, None, None] * v0[seam_of]
    rotations = dance.rotations.copy()
    rotations[frames] = (Rotation.from_quat(rotations[frames].reshape(-1, 4))
                         * Rotation.from_rotvec(offset.reshape(-1, 3))).as_quat().reshape(-1, J, 4)
    translations = dance.translations.copy()
    root = translations[:, 0]
    root_x0 = 2 * root[seams - 1] - root[seams - 2] - root[seams]
    root_v0 = (root[seams - 1] - root[seams - 2]) - (root[seams + 1] - root[seams])
    translations[frames, 0] += h00[:, None] * root_x0[seam_of] + (hs * h10)[:, None] * root_v0[seam_of]

    feet = [lib.roles[k] for k in ("left_foot", "right_foot", "left_toe", "right_toe")]
    # only the window frames changed: the feet are measured there alone
    window = np.unique(frames)
    before_pos = joint_positions(Motion(dance.skeleton, dance.fps, dance.rotations[window], dance.translations[window]))
    after_pos = joint_positions(Motion(dance.skeleton, dance.fps, rotations[window], translations[window]))
    # keep the lowest foot point where it was before blending
    translations[window, 0, 1] += before_pos[:, feet, 1].min(axis=1) - after_pos[:, feet, 1].min(axis=1)
    # a planted foot must not slide: cancel its drift via the root
    moved = (after_pos[:, feet[:2]] - before_pos[:, feet[:2]]) * [1, 0, 1]  # [W, 2, 3], 0 outside the windows
    follows = np.r_[False, np.diff(window) == 1]
    drift = moved - np.where(follows[:, None, None], np.roll(moved, 1, axis=0), 0.0)
    lowest = np.argmin(after_pos[:, feet[:2], 1], axis=1)
    rows = np.arange(len(window))
    fix = np.zeros((T, 3))
    fix[window] = np.where(planted[window, lowest][:, None], -drift[rows, lowest], 0.0)
    translations[:, 0] += np.cumsum(fix, axis=0)
    return Motion(dance.skeleton, dance.fps, rotations, translations)
