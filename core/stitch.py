"""Plan + library -> one continuous dance.

Each bar's segment is resized in time to its bar (rhythm synchronisation) and
placed so that its root heading and ground position continue from the previous
segment's; its height stays as recorded (every dance stands on y = 0 in the
library). At each seam, segment B is corrected over the TRANSITION seconds after
it starts (inertialisation): the offset that makes its first frame continue A at
A's last velocity, and the velocity difference, decay to zero along a cubic
Hermite curve (h00 x0 + h10 v0), for every joint rotation and the root position,
so poses and their rates are continuous across the seam. Blending moves the legs,
so inside the windows the root is then corrected to keep a planted foot where it
stands (no sliding) and the lowest foot point at the height it had before
blending (no floating or sinking).
Before the first bar the dancer holds its first pose, after the last its last.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .library import Library
from .motion.features import headings, yaw_matrices
from .motion.kinematics import joint_positions, resample
from .motion.skeleton import Motion

TRANSITION = 0.3
CONTACT_HEIGHT = 0.03  # of the skeleton's scale
CONTACT_SPEED = 0.4  # skeleton scales per second


def _yaw_quats(angles: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.outer(angles, [0.0, 1.0, 0.0]))


def assemble(lib: Library, segments: np.ndarray, bars: np.ndarray, fps: float | None = None,
             duration: float | None = None, transition: float = TRANSITION) -> tuple[Motion, np.ndarray]:
    """Stitch ``segments`` [K] (library indices) into bars [K, 2] (seconds).

    Returns the dance (frame f at time f / fps, lasting ``duration`` or to the
    last bar's end) and the frame index of every seam [K - 1].
    """
    fps = float(fps or lib.fps)
    end = max(float(duration or 0.0), float(bars[-1, 1]))
    n_frames = int(np.floor(end * fps)) + 1
    first = np.ceil(bars[:, 0] * fps - 1e-9).astype(int)
    last = np.ceil(bars[:, 1] * fps - 1e-9).astype(int)  # exclusive
    J = lib.skeleton.n_joints
    rotations = np.zeros((n_frames, J, 4))
    translations = np.zeros((n_frames, J, 3))
    pos = np.zeros(3)
    yaw = 0.0
    for q, m in enumerate(segments):
        clip = lib.clip(int(m))
        t = (np.arange(first[q], last[q]) / fps - bars[q, 0]) / (bars[q, 1] - bars[q, 0]) * clip.duration
        piece = resample(clip, t)
        root = piece.translations[:, 0]
        yaw0 = headings(joint_positions(piece.frames(0, 1)), lib.roles)[0]
        turn = yaw - yaw0
        ground = (root - root[0]) * [1.0, 0.0, 1.0]
        placed = np.einsum("ij,tj->ti", yaw_matrices(np.array([turn]))[0], ground) + pos
        placed[:, 1] = root[:, 1]
        rot = piece.rotations.copy()
        rot[:, 0] = (_yaw_quats(np.full(len(t), turn)) * Rotation.from_quat(rot[:, 0])).as_quat()
        rotations[first[q]:last[q]] = rot
        translations[first[q]:last[q]] = piece.translations
        translations[first[q]:last[q], 0] = placed
        # continue one frame beyond the end, so consecutive segments do not repeat a position
        step = placed[-1] - placed[-2] if len(placed) > 1 else np.zeros(3)
        pos = (placed[-1] + step) * [1.0, 0.0, 1.0]
        yaw_end = headings(joint_positions(piece.frames(len(t) - 2, len(t))), lib.roles) + turn
        yaw = float(yaw_end[1] + np.angle(np.exp(1j * (yaw_end[1] - yaw_end[0]))))
    rotations[:first[0]] = rotations[first[0]]
    translations[:first[0]] = translations[first[0]]
    rotations[last[-1]:] = rotations[last[-1] - 1]
    translations[last[-1]:] = translations[last[-1] - 1]
    seams = first[1:]
    dance = Motion(lib.skeleton, fps, rotations, translations)
    return _join(dance, seams, int(round(transition * fps)), lib), seams


def _seam_windows(seams: np.ndarray, h: int, n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Frames after each seam, their seam, and the cubic Hermite basis h00(u), h10(u) at u = k / h."""
    k = np.arange(h)
    u = k / h
    h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
    frames = (seams[:, None] + k[None, :]).ravel()
    seam_of = np.repeat(np.arange(len(seams)), h)
    ok = frames < n_frames
    return frames[ok], seam_of[ok], np.tile(h00, len(seams))[ok], np.tile(h10, len(seams))[ok]


def _join(dance: Motion, seams: np.ndarray, h: int, lib: Library) -> Motion:
    if len(seams) == 0 or h < 1:
        return dance
    T, J = dance.n_frames, dance.skeleton.n_joints
    scale = dance.skeleton.scale()
    before_pos = joint_positions(dance)
    seams = seams[(seams >= 2) & (seams < T - 1)]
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
    offset = h00[:, None, None] * x0[seam_of] + h * h10[:, None, None] * v0[seam_of]
    rotations = dance.rotations.copy()
    rotations[frames] = (Rotation.from_quat(rotations[frames].reshape(-1, 4))
                         * Rotation.from_rotvec(offset.reshape(-1, 3))).as_quat().reshape(-1, J, 4)
    translations = dance.translations.copy()
    root = translations[:, 0]
    root_x0 = 2 * root[seams - 1] - root[seams - 2] - root[seams]
    root_v0 = (root[seams - 1] - root[seams - 2]) - (root[seams + 1] - root[seams])
    translations[frames, 0] += h00[:, None] * root_x0[seam_of] + h * h10[:, None] * root_v0[seam_of]
    blended = Motion(dance.skeleton, dance.fps, rotations, translations)

    feet = [lib.roles[k] for k in ("left_foot", "right_foot", "left_toe", "right_toe")]
    after_pos = joint_positions(blended)
    in_window = np.zeros(T, bool)
    in_window[frames] = True
    # keep the lowest foot point where it was before blending
    lift = before_pos[:, feet, 1].min(axis=1) - after_pos[:, feet, 1].min(axis=1)
    translations[in_window, 0, 1] += lift[in_window]
    # a planted foot (low and slow before blending) must not slide: cancel its drift via the root
    foot_before = before_pos[:, feet[:2]]
    speed = np.linalg.norm(np.gradient(foot_before * [1, 0, 1], axis=0), axis=-1) * dance.fps / scale
    height = foot_before[..., 1] / scale
    planted = (height < CONTACT_HEIGHT + height.min(axis=0)) & (speed < CONTACT_SPEED)  # [T, 2]
    drift = np.diff(after_pos[:, feet[:2]] - before_pos[:, feet[:2]], axis=0, prepend=0) * [1, 0, 1]  # [T, 2, 3]
    lowest = np.argmin(after_pos[:, feet[:2], 1], axis=1)
    stance = planted[np.arange(T), lowest] & in_window
    fix = np.where(stance[:, None], -drift[np.arange(T), lowest], 0.0)
    translations[:, 0] += np.cumsum(fix, axis=0)
    return Motion(dance.skeleton, dance.fps, rotations, translations)
