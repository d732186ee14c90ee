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
difference, decay to zero (the offset along the cubic Hermite h00; the velocity turns
into the arriving side's within VELOCITY_TIME, and what it carried meanwhile is paid
back along h00), for every joint rotation and the root position, so poses and their
rates are continuous across the seam. On an unpinned side the offset's window grows, up to the next seam, until the
offset term turns no joint faster than JOIN_TURN_SPEED and moves none faster than
JOIN_SPEED: a large pose difference is joined over a longer time rather than swung
through in 0.3 s. A window before a seam
is the same correction run backwards in time. Blending moves the legs, so inside the windows the root is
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

from dataclasses import dataclass, field, replace
from typing import NamedTuple, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import ChoreoError
from .library import Library
from .motion.feet import (SPEED_ON, contact_evidence, fade_frames, hold_planted_feet, hold_weights,
                          hysteresis, knee_directions, standing_heights)
from .motion.features import headings, yaw_matrices
from .motion.kinematics import forward_kinematics, joint_positions, resample
from .motion.skeleton import Motion
from .plan import Placement, Plan

TRANSITION = 0.3
JOIN_TURN_SPEED = 4.0  # rad/s: the fastest a join's correction turns a joint
JOIN_SPEED = 0.5  # scales per second: the fastest a join's correction moves a joint
VELOCITY_TIME = 0.05  # s: a join turns the leaving side's velocity into the arriving side's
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
    done = stitch(lib, placements, fps, duration, join, feet)
    return done.motion, done.seams


@dataclass(frozen=True)
class PlacedFeet:
    """The pieces as placed, before the joins corrected them (one rigid turn and shift of their
    sources each), over T frames: the ankles' world positions [T, 2, 3] and orientations
    [T, 2, 4], and the root's rotation [T, 4] and position [T, 3], by which a stitch that reuses
    another places them (a join's root correction may leave the joined dance shifted from its
    pieces)."""

    ankles: np.ndarray
    orientations: np.ndarray
    root_rotations: np.ndarray
    root_positions: np.ndarray

    def frames(self, a: int, b: int) -> "PlacedFeet":
        return PlacedFeet(self.ankles[a:b], self.orientations[a:b], self.root_rotations[a:b], self.root_positions[a:b])

    def root(self, skeleton) -> Motion:
        """The root alone, as a one-joint motion (what ``_rigid_between`` reads)."""
        return Motion(skeleton, 1.0, self.root_rotations[:, None], self.root_positions[:, None])

    def turned(self, turn: float, shift: np.ndarray) -> "PlacedFeet":
        """Turned by ``turn`` about the vertical, then shifted."""
        n = len(self.orientations)
        orientations = (_yaw_quats(np.full(2 * n, turn)) * Rotation.from_quat(self.orientations.reshape(-1, 4))).as_quat()
        root = _turned(self.root_rotations, self.root_positions, turn, shift)
        return PlacedFeet(_turned_points(self.ankles, turn, shift), orientations.reshape(n, 2, 4), *root)


def _spliced_feet(previous: PlacedFeet, sub: PlacedFeet, a: int, b: int, f0: int, skeleton) -> PlacedFeet:
    """``previous`` with its frames a..b-1 those of ``sub`` (stitched again from song frame
    ``f0``), each part moved by its own pieces' roots, so that every piece lies where a whole
    stitch places it relative to its neighbours."""
    turn, shift = _rigid_between(sub.root(skeleton), a - f0, previous.root(skeleton), a) if a > 0 else (0.0, np.zeros(3))
    middle = sub.turned(turn, shift)
    later = previous.frames(b, len(previous.ankles))
    if len(later.ankles):
        later = later.turned(*_rigid_between(previous.root(skeleton), b, middle.root(skeleton), b - f0))
    parts = (previous.frames(0, a), middle.frames(a - f0, b - f0), later)
    return PlacedFeet(*(np.concatenate([getattr(x, k) for x in parts])
                        for k in ("ankles", "orientations", "root_rotations", "root_positions")))


@dataclass(frozen=True)
class Stitched:
    """A stitched dance, with what a stitch of placements that differ in a few reuses.

    motion, seams : as ``assemble`` returns them
    positions : [T, J, 3] world joint positions of ``motion``
    joined : the dance before the foot clean-up
    evidence : [2, T, 2] bool, where a contact of each foot may start and where one may last
        (``core.motion.feet.contact_evidence``, on the pieces as placed)
    placed_feet : the ankles of the pieces as placed (``PlacedFeet``): what a held foot follows
    windows : [T] bool, the frames an inertialised join changed (its windows as grown)
    library, placements, settings : what was stitched and how (fps, frames, join, feet)
    recomputed : frames this stitch computed (all of them unless it reused an earlier one)
    """

    motion: Motion
    seams: np.ndarray
    positions: np.ndarray
    joined: Motion
    evidence: np.ndarray
    placed_feet: PlacedFeet
    windows: np.ndarray
    library: Library = field(repr=False)
    placements: tuple[Placement, ...]
    settings: tuple
    recomputed: int


def stitch(lib: Library, placements: Plan | Sequence[Placement], fps: float | None = None,
           duration: float | None = None, join: str = "inertialise", feet: bool = True,
           previous: Stitched | None = None) -> Stitched:
    """``assemble`` with the joint positions, reusing ``previous`` (a stitch of other placements
    on the same song and library) where the placements are the same.

    Every step of the stitch is local in time but three: each placement's heading and
    ground position continue from the one before, a contact's latch carries its state
    through frames that do not decide it, and a foot is held where it landed for as long as
    its contact lasts. So the joins are made again only over the changed placements and
    ``margin`` placements either side (a seam's windows lie within the placements beside it),
    and spliced into the previous dance at frames outside every seam window where both
    feet's contact states are decided; every later frame is the previous dance moved by one
    rigid turn and shift about the vertical. The foot clean-up is made again over every
    contact that reaches the spliced frames, however long. Where no splice frames are
    found the margin grows, then the whole dance is stitched. The result equals a whole
    stitch to rounding (tested).
    """
    if isinstance(placements, Plan):
        placements = placements.placements
    if join not in JOINS:
        raise ChoreoError(f"join policy {join!r} is not one of {', '.join(JOINS)}")
    placements = tuple(placements)
    fps = float(fps or lib.fps)
    end = max(float(duration or 0.0), float(placements[-1].end))
    n_frames = int(np.floor(end * fps)) + 1
    settings = (fps, n_frames, join, feet)
    if previous is not None and previous.library is lib and previous.settings == settings:
        for margin in (2, 4):
            done = _restitch(lib, placements, previous, margin)
            if done is not None:
                return done
    joined = _joined(lib, placements, fps, 0, n_frames, join)
    motion = _held(lib, placements, joined.motion, hysteresis(joined.start, joined.stay), 0, joined.placed) \
        if feet else joined.motion
    return Stitched(motion, joined.seams, joint_positions(motion), joined.motion, np.stack([joined.start, joined.stay]),
                    joined.placed, joined.windows, lib, placements, settings, n_frames)


def _frame_spans(placements: Sequence[Placement], fps: float) -> tuple[np.ndarray, np.ndarray]:
    """First frame and end frame (exclusive) of every placement [P]."""
    spans = np.array([[p.start, p.end] for p in placements])
    return np.ceil(spans[:, 0] * fps - 1e-9).astype(int), np.ceil(spans[:, 1] * fps - 1e-9).astype(int)


class _Joined(NamedTuple):
    """``_joined``'s dance before the foot clean-up, its seams (song frames), the contact
    evidence [T, 2] of the pieces as placed (where a contact may start, where one may last),
    the pieces' ``PlacedFeet`` and [T] bool, the frames an inertialised join changed."""

    motion: Motion
    seams: np.ndarray
    start: np.ndarray
    stay: np.ndarray
    placed: PlacedFeet
    windows: np.ndarray


def _joined(lib: Library, placements: Sequence[Placement], fps: float, frame0: int, n_frames: int,
            join: str) -> _Joined:
    """The placements placed and joined over song frames frame0 .. frame0 + n_frames - 1 (the
    first one's heading and ground position those of its source)."""
    first, last = _frame_spans(placements, fps)
    first, last = first - frame0, last - frame0
    J = lib.skeleton.n_joints
    rotations = np.zeros((n_frames, J, 4))
    translations = np.zeros((n_frames, J, 3))
    pieces = {q: resample(lib.dances[lib.dance_index(p.dance, p.mirrored)].motion,
                          p.source_times((frame0 + np.arange(first[q], last[q])) / fps))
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
    glob_q, placed_pos = forward_kinematics(dance)
    ankles = [lib.roles["left_foot"], lib.roles["right_foot"]]
    placed = PlacedFeet(placed_pos[:, ankles], glob_q[:, ankles], dance.rotations[:, 0].copy(),
                        dance.translations[:, 0].copy())
    start, stay = contact_evidence(placed_pos, lib.roles, fps, lib.skeleton.scale(), library_standing(lib))
    windows = np.zeros(n_frames, bool)
    if join != "cut":
        slerp = np.array([p.join != "inertialise" for p in placements[1:]], bool)
        _cross_fade(dance, lib, placements, first, last, transforms, np.flatnonzero(slerp) + 1, frame0, fps)
        # a join's root keeps a foot still only where it stands still, not where it glides
        speed = np.linalg.norm(np.gradient(placed.ankles[..., [0, 2]], axis=0), axis=-1) * fps / lib.skeleton.scale()
        dance, windows = _inertialise(dance, placements, seams, fps, lib,
                                      hysteresis(start, stay) & (speed < SPEED_ON), skip=slerp)
    return _Joined(dance, seams + frame0, start, stay, placed, windows)


def _held(lib: Library, placements: Sequence[Placement], dance: Motion, contacts: np.ndarray, frame0: int,
          placed: PlacedFeet, cut: tuple[bool, bool] = (False, False)) -> Motion:
    """``dance`` (song frames frame0 on) with its planted feet held (``core.motion.feet``),
    following ``placed`` (``Stitched.placed_feet`` of these frames); a pinned span keeps its own
    joint rotations, except in the join windows at its edges. ``cut``: ``dance`` is a stretch of
    the whole one, cut before (after) it where no foot is held."""
    fps, n = dance.fps, dance.n_frames
    editable = np.ones(n, bool)
    for p in placements:
        if p.pinned:
            lo = int(np.ceil((p.start + p.blend_in) * fps - 1e-9)) - frame0
            hi = int(np.ceil((p.end - p.blend_out) * fps - 1e-9)) - frame0
            editable[max(lo, 0):max(hi, 0)] = False
    seams = _frame_spans(placements, fps)[0][1:] - frame0
    return hold_planted_feet(dance, contacts, lib.roles, editable, cut, (placed.ankles, placed.orientations), seams,
                             library_knees(lib))


def _same_motion(a: Placement, b: Placement) -> bool:
    """The two placements dance the same frames (their cost terms aside)."""
    return replace(a, cost={}) == replace(b, cost={})


def _restitch(lib: Library, placements: tuple[Placement, ...], previous: Stitched, margin: int) -> Stitched | None:
    """``stitch`` from ``previous`` with ``margin`` placements either side of the changed ones, or
    None where no splice frames are found (see ``stitch``)."""
    fps, n_frames, join, feet = previous.settings
    old = previous.placements
    P, Q = len(placements), len(old)
    i = next((k for k in range(min(P, Q)) if not _same_motion(placements[k], old[k])), min(P, Q))
    if i == P == Q:
        return previous
    e = 0  # placements the same from the end
    while e < min(P, Q) - i and _same_motion(placements[P - 1 - e], old[Q - 1 - e]):
        e += 1
    first, last = _frame_spans(placements, fps)
    lo, hi = max(0, i - margin), min(P - 1, P - 1 - e + margin)
    if lo == 0 and hi == P - 1:
        return None  # nothing to reuse
    f0 = 0 if lo == 0 else int(first[lo])
    f1 = n_frames if hi == P - 1 else int(last[hi])
    redone = _joined(lib, placements[lo:hi + 1], fps, f0, f1 - f0, join)
    sub, start, stay = redone.motion, redone.start, redone.stay
    decided = (start | ~stay).all(axis=1)
    # a splice frame lies outside every join window, as grown, of the previous stitch and this one
    calm = ~previous.windows[f0:f1] & ~redone.windows

    def splice_frame(q: int, from_end: bool) -> int | None:
        """A frame of placement q outside its seam windows (with room for the velocity
        estimates) where both feet's contact states are decided: the first, or the last."""
        p = placements[q]
        frames = np.arange(first[q] + int(np.ceil(p.blend_in * fps)) + 3, last[q] - int(np.ceil(p.blend_out * fps)) - 3)
        hits = frames[decided[frames - f0] & calm[frames - f0]]
        return int(hits[-1] if from_end else hits[0]) if len(hits) else None

    a = splice_frame(lo, False) if lo > 0 else 0
    b = splice_frame(hi, True) if hi < P - 1 else n_frames
    if a is None or b is None or a >= b:
        return None
    # the joined dance: the previous one to a, the new stitch moved onto it from a, and from b the
    # previous one moved onto the new stitch
    rot, trans = previous.joined.rotations.copy(), previous.joined.translations.copy()
    turn, shift = _rigid_between(sub, a - f0, previous.joined, a) if lo > 0 else (0.0, np.zeros(3))
    sub_root = _turned(sub.rotations[:, 0], sub.translations[:, 0], turn, shift)
    later = (0.0, np.zeros(3))
    if b < n_frames:
        at_b = Motion(lib.skeleton, fps, sub_root[0][:, None], sub_root[1][:, None])
        later = _rigid_between(previous.joined, b, at_b, b - f0)
        rot[b:, 0], trans[b:, 0] = _turned(rot[b:, 0], trans[b:, 0], *later)
    rot[a:b], trans[a:b] = sub.rotations[a - f0:b - f0], sub.translations[a - f0:b - f0]
    rot[a:b, 0], trans[a:b, 0] = sub_root[0][a - f0:b - f0], sub_root[1][a - f0:b - f0]
    joined = Motion(lib.skeleton, fps, rot, trans)
    evidence = previous.evidence.copy()
    evidence[:, a:b] = np.stack([start, stay])[:, a - f0:b - f0]
    placed = _spliced_feet(previous.placed_feet, redone.placed, a, b, f0, lib.skeleton)
    windows = previous.windows.copy()
    windows[a:b] = redone.windows[a - f0:b - f0]
    motion, r0, r1 = joined, a, b
    if feet:
        # per foot, the frames to clean up again: the spliced ones and every stretch held, before
        # or now, that reaches them; the other frames keep their previous legs
        contacts = hysteresis(*evidence)
        held = (hold_weights(contacts, fps) > 0) | (hold_weights(hysteresis(*previous.evidence), fps) > 0)
        reach = np.zeros(n_frames, bool)
        fade = fade_frames(fps)
        reach[max(0, a - fade - 1):b + fade + 1] = True
        spans = []
        for side in range(2):
            s0, s1 = a, b
            edges = np.diff(np.concatenate([[0], held[:, side].astype(int), [0]]))
            for h0, h1 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                if reach[h0:h1].any():
                    s0, s1 = min(s0, int(h0)), max(s1, int(h1))
            spans.append((s0, s1))
        r0, r1 = min(s0 for s0, _ in spans), max(s1 for _, s1 in spans)
        done = _held(lib, placements, Motion(lib.skeleton, fps, rot[r0:r1], trans[r0:r1]), contacts[r0:r1], r0,
                     placed.frames(r0, r1), (r0 > 0, r1 < n_frames))
        final = rot.copy()
        for side, (s0, s1) in zip(("left", "right"), spans):
            leg = [lib.roles[f"{side}_{j}"] for j in ("hip", "knee", "foot")]
            final[:, leg] = previous.motion.rotations[:, leg]
            final[s0:s1, leg] = done.rotations[s0 - r0:s1 - r0, leg]
        motion = Motion(lib.skeleton, fps, final, trans)
    positions = previous.positions.copy()
    if b < n_frames:
        positions[b:] = _turned_points(positions[b:], *later)
    positions[r0:r1] = joint_positions(Motion(lib.skeleton, fps, motion.rotations[r0:r1], trans[r0:r1]))
    return Stitched(motion, _frame_spans(placements, fps)[0][1:], positions, joined, evidence, placed, windows, lib,
                    placements, previous.settings, (f1 - f0) + (r1 - r0))


def _rigid_between(a: Motion, fa: int, b: Motion, fb: int) -> tuple[float, np.ndarray]:
    """The turn about the vertical and ground shift that move the root of ``a`` at frame fa onto
    the root of ``b`` at frame fb."""
    qa, qb = Rotation.from_quat(a.rotations[fa, 0]), Rotation.from_quat(b.rotations[fb, 0])
    turn = float((qb * qa.inv()).as_rotvec()[1])
    return turn, (b.translations[fb, 0] - _turned_points(a.translations[fa, 0], turn, np.zeros(3))) * [1.0, 0.0, 1.0]


def _turned(root_rot: np.ndarray, root_pos: np.ndarray, turn: float, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root rotations [n, 4] and positions [n, 3] turned by ``turn`` about the vertical, then shifted."""
    rot = (_yaw_quats(np.full(len(root_rot), turn)) * Rotation.from_quat(root_rot)).as_quat()
    return rot, _turned_points(root_pos, turn, shift)


def _turned_points(points: np.ndarray, turn: float, shift: np.ndarray) -> np.ndarray:
    """Points [..., 3] turned by ``turn`` about the vertical, then shifted."""
    return points @ yaw_matrices(np.array([turn]))[0].T + shift


def _library_sample(lib: Library) -> Motion:
    """Up to STANDING_FRAMES frames spread evenly over the library's dances, as one motion."""
    motions = [d.motion for d in lib.dances]
    step = max(1, int(np.ceil(sum(m.n_frames for m in motions) / STANDING_FRAMES)))
    motions = [m.frames(0, m.n_frames, step) for m in motions]  # a stored dance makes only these frames
    rot = np.concatenate([np.asarray(m.rotations) for m in motions])
    trans = np.concatenate([np.asarray(m.translations) for m in motions])
    return Motion(lib.skeleton, lib.fps, rot, trans)


def library_standing(lib: Library) -> np.ndarray:
    """[2, 2] standing heights of heel and toe of each foot over the library's dances
    (``core.motion.feet.standing_heights`` of ``_library_sample``), made once per library (at
    its import, kept in its file): every stretch of every dance then finds its contacts alike,
    whatever else is in the plan."""
    if lib.standing is None:  # a library file keeps what its import measured
        lib.standing = standing_heights(joint_positions(_library_sample(lib)), lib.roles)
    return lib.standing


def library_knees(lib: Library) -> np.ndarray | None:
    """[2, 3] the way each knee bends in its thigh's frame (``core.motion.feet.knee_directions``
    of ``_library_sample``), made once per library: every stretch of a dance then bends its held
    legs alike."""
    if lib.knees is None:
        found = knee_directions(_library_sample(lib), lib.roles)
        lib.knees = np.zeros((0, 3)) if found is None else found
    return lib.knees if len(lib.knees) else None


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
                transforms: dict, joins: np.ndarray, frame0: int, fps: float) -> None:
    """SLERP seams, in place: over the earlier placement's ``blend_out`` before the seam and the
    later one's ``blend_in`` after it, the earlier motion continued past its end (its warp's
    last stretch goes on; held at its last frame for "slerp-hold") is cross-faded into the
    later one begun early (held at its first frame), joint rotations by SLERP and the root
    position linearly, the later weight rising from 0 to 1. Frame f of ``dance`` is song frame
    frame0 + f."""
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
            times = p.source_times((frame0 + frames) / fps)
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
                 lib: Library, contacts: np.ndarray, skip: np.ndarray | None = None) -> tuple[Motion, np.ndarray]:
    """Cubic corrections at every seam but those ``skip`` [P - 1] marks (cross-faded already);
    the heels in ``contacts`` [T, 2] must not slide. Also [T] bool: the frames they change."""
    n_frames = dance.n_frames
    keep = np.ones(len(seams), bool) if skip is None else ~skip
    after = np.array([p.blend_in for p in placements[1:]]) * keep
    before = np.array([p.blend_out for p in placements[:-1]]) * keep
    forward = after > 0
    backward = ~forward & (before > 0)
    # a pinned side keeps its own motion outside its declared window: only a free side's grows
    free_after = np.array([not p.pinned for p in placements[1:]], bool)
    free_before = np.array([not p.pinned for p in placements[:-1]], bool)
    windows = np.zeros(n_frames, bool)
    dance, frames = _join(dance, seams[forward], np.round(after[forward] * fps).astype(int), lib, contacts,
                          grows=free_after[forward])
    windows[frames] = True
    if backward.any():
        # a window before the seam is the forward correction of the time-reversed dance
        reverse = lambda m: Motion(m.skeleton, m.fps, m.rotations[::-1].copy(), m.translations[::-1].copy())
        reversed_dance, frames = _join(reverse(dance), n_frames - seams[backward],
                                       np.round(before[backward] * fps).astype(int), lib, contacts[::-1],
                                       reversed_time=True, grows=free_before[backward])
        dance = reverse(reversed_dance)
        windows[n_frames - 1 - frames] = True
    return dance, windows


def _seam_windows(seams: np.ndarray, h: np.ndarray, n_frames: int) -> tuple[np.ndarray, ...]:
    """Frames after each seam (h[s] of them), their seam, and the cubic Hermite basis h00(u) at
    u = k / h[s]."""
    seam_of = np.repeat(np.arange(len(seams)), h)
    k = np.arange(len(seam_of)) - np.repeat(np.cumsum(h) - h, h)
    u = k / h[seam_of]
    frames = seams[seam_of] + k
    ok = frames < n_frames
    return frames[ok], seam_of[ok], (2 * u ** 3 - 3 * u ** 2 + 1)[ok]


def _join(dance: Motion, seams: np.ndarray, h: np.ndarray, lib: Library, planted: np.ndarray,
          reversed_time: bool = False, grows: np.ndarray | None = None) -> tuple[Motion, np.ndarray]:
    """Inertialise the frames after each seam over h[s] frames (see the module docstring), and
    say which frames the windows (grown where they must) cover; a heel ``planted`` [T, 2] must
    not slide. The root shift that keeps it still carries on to the
    frames that follow in song time, also when ``dance`` runs backwards (``reversed_time``), so
    no seam moves the dance before it."""
    T, J = dance.n_frames, dance.skeleton.n_joints
    grows = np.ones(len(seams), bool) if grows is None else np.asarray(grows, bool)
    keep = (seams >= 2) & (seams < T - 1) & (h >= 1)
    seams, h, grows = seams[keep], h[keep], grows[keep]
    if len(seams) == 0:
        return dance, np.zeros(0, int)
    order = np.argsort(seams)
    seams, h, grows = seams[order], h[order], grows[order]
    q = lambda f: Rotation.from_quat(dance.rotations[f].reshape(-1, 4))
    # the offset that makes B start where A, continued at its last velocity, would be,
    # and the velocity difference; both decay to zero along a cubic Hermite curve
    va = (q(seams - 2).inv() * q(seams - 1)).as_rotvec()
    vb = (q(seams).inv() * q(seams + 1)).as_rotvec()
    x0 = (q(seams).inv() * q(seams - 1) * Rotation.from_rotvec(va)).as_rotvec()
    v0 = va - vb
    gap = np.diff(np.append(seams, T))
    # a large pose offset gets a longer window on a free side: the cubic's offset term moves a
    # joint at most 1.5 |x0| / h a frame, kept under JOIN_TURN_SPEED and, for how far the offset
    # moves each joint (its pose at the seam with and without the offset), under JOIN_SPEED
    # (within the next seam's gap)
    angle = np.linalg.norm(x0.reshape(len(seams), J, 3), axis=-1).max(axis=1)
    root = dance.translations[:, 0]
    root_x0 = 2 * root[seams - 1] - root[seams - 2] - root[seams]
    at_seam = Motion(dance.skeleton, dance.fps, dance.rotations[seams], dance.translations[seams])
    offset_pose = dance.translations[seams].copy()
    offset_pose[:, 0] += root_x0
    moved = Motion(dance.skeleton, dance.fps,
                   (q(seams) * Rotation.from_rotvec(x0)).as_quat().reshape(-1, J, 4), offset_pose)
    reach = np.linalg.norm(joint_positions(moved) - joint_positions(at_seam), axis=-1).max(axis=1)
    longer = np.maximum(1.5 * angle * dance.fps / JOIN_TURN_SPEED,
                        1.5 * reach * dance.fps / (JOIN_SPEED * dance.skeleton.scale()))
    longer = np.minimum(np.ceil(longer), gap - 1).astype(int)
    h = np.where(grows, np.maximum(h, longer), h)
    frames, seam_of, h00 = _seam_windows(seams, h, T)
    ok = (frames - seams[seam_of]) < gap[seam_of]
    frames, seam_of, h00 = frames[ok], seam_of[ok], h00[ok]
    # the velocity term, tau (1 - exp(-k / tau)) h00: the leaving side's velocity at the seam,
    # turned into the arriving side's within tau = VELOCITY_TIME, and what it carried in that
    # time (tau times the difference) paid back along the offset's curve. Hermite's h10 would
    # carry on over the whole window and pay back a third of the velocity difference a frame,
    # faster than either side moves.
    tau = max(VELOCITY_TIME * dance.fps, 1e-9)
    hv = tau * (1 - np.exp(-(frames - seams[seam_of]) / tau)) * h00
    x0, v0 = x0.reshape(len(seams), J, 3), v0.reshape(len(seams), J, 3)
    offset = h00[:, None, None] * x0[seam_of] + hv[:, None, None] * v0[seam_of]
    rotations = dance.rotations.copy()
    rotations[frames] = (Rotation.from_quat(rotations[frames].reshape(-1, 4))
                         * Rotation.from_rotvec(offset.reshape(-1, 3))).as_quat().reshape(-1, J, 4)
    translations = dance.translations.copy()
    root_v0 = (root[seams - 1] - root[seams - 2]) - (root[seams + 1] - root[seams])
    translations[frames, 0] += h00[:, None] * root_x0[seam_of] + hv[:, None] * root_v0[seam_of]

    feet = [lib.roles[k] for k in ("left_foot", "right_foot", "left_toe", "right_toe")]
    # only the window frames changed: the feet are measured there alone
    window = np.unique(frames)
    before_pos = joint_positions(Motion(dance.skeleton, dance.fps, dance.rotations[window], dance.translations[window]))
    after_pos = joint_positions(Motion(dance.skeleton, dance.fps, rotations[window], translations[window]))
    # keep the lowest foot point where it was before blending
    translations[window, 0, 1] += before_pos[:, feet, 1].min(axis=1) - after_pos[:, feet, 1].min(axis=1)
    # a planted foot must not slide: cancel its drift via the root
    moved = (after_pos[:, feet[:2]] - before_pos[:, feet[:2]]) * [1, 0, 1]  # [W, 2, 3], 0 outside the windows
    shift = -1 if reversed_time else 1  # rolls the song frame before each window frame onto it
    earlier = np.roll(moved, shift, axis=0)
    adjacent = np.roll(window, shift) == window - shift
    drift = moved - np.where(adjacent[:, None, None], earlier, 0.0)
    # the lower heel, the planted one where both are as low to a billionth of the skeleton (feet
    # flat on the floor tie, and a turned copy of the dance must choose alike)
    height = after_pos[:, feet[:2], 1]
    level = np.abs(height[:, 1] - height[:, 0]) <= 1e-9 * dance.skeleton.scale()
    lowest = np.where(level, planted[window, 1] & ~planted[window, 0], height[:, 1] < height[:, 0]).astype(int)
    rows = np.arange(len(window))
    fix = np.zeros((T, 3))
    fix[window] = np.where(planted[window, lowest][:, None], -drift[rows, lowest], 0.0)
    translations[:, 0] += np.cumsum(fix[::-1], axis=0)[::-1] if reversed_time else np.cumsum(fix, axis=0)
    return Motion(dance.skeleton, dance.fps, rotations, translations), window
