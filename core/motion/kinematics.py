"""Forward kinematics and whole-motion transforms, vectorised over frames."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from .skeleton import Motion, Skeleton


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b [..., 4] of quaternions (x, y, z, w), scipy's order: b applies first."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors v [..., 3] rotated by unit quaternions q [..., 4] (x, y, z, w): v + w t + u x t, t = 2 u x v."""
    ux, uy, uz, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    tx, ty, tz = 2 * (uy * vz - uz * vy), 2 * (uz * vx - ux * vz), 2 * (ux * vy - uy * vx)
    return np.stack([vx + w * tx + uy * tz - uz * ty,
                     vy + w * ty + uz * tx - ux * tz,
                     vz + w * tz + ux * ty - uy * tx], axis=-1)


def _forward_kinematics(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World quaternions [T, J, 4] and positions [T, J, 3] of every joint.

    Quaternion products run in numpy over all frames of one joint at a time
    (scipy's Rotation costs more in its per-call checks than in the arithmetic
    for the short clips the stitcher measures)."""
    T, J = motion.n_frames, motion.skeleton.n_joints
    parents = motion.skeleton.parents
    local = np.asarray(motion.rotations, float)
    norm = np.linalg.norm(local, axis=-1, keepdims=True)
    local = np.divide(local, norm, out=np.broadcast_to([0.0, 0.0, 0.0, 1.0], local.shape).copy(), where=norm > 0)
    quats = np.empty((T, J, 4))
    positions = np.empty((T, J, 3))
    for j in range(J):
        p = parents[j]
        if p < 0:
            quats[:, j] = local[:, j]
            positions[:, j] = motion.translations[:, j]
        else:
            quats[:, j] = quat_multiply(quats[:, p], local[:, j])
            positions[:, j] = positions[:, p] + quat_rotate(quats[:, p], motion.translations[:, j])
    return quats, positions


def global_transforms(motion: Motion) -> tuple[Rotation, np.ndarray]:
    """World rotations and positions of every joint.

    Returns
    -------
    rotations : Rotation of shape [T * J], frame-major (reshape with index t * J + j)
    positions : float array [T, J, 3], in the motion's units
    """
    quats, positions = _forward_kinematics(motion)
    return Rotation.from_quat(quats.reshape(-1, 4)), positions


def joint_positions(motion: Motion) -> np.ndarray:
    """World positions [T, J, 3] of every joint."""
    return _forward_kinematics(motion)[1]


def end_site_positions(motion: Motion) -> dict[int, np.ndarray]:
    """World positions [T, 3] of each End Site, keyed by the joint that carries it."""
    rotations, positions = global_transforms(motion)
    J = motion.skeleton.n_joints
    out = {}
    for j, offset in motion.skeleton.end_sites.items():
        rot = rotations[np.arange(motion.n_frames) * J + j]
        out[j] = positions[:, j] + rot.apply(offset)
    return out


def drop_static_root(motion: Motion, tolerance: float = 1e-6) -> Motion:
    """Remove a root that never moves and has one child, folding it into that child.

    Some files (e.g. Bandai Namco's) put a non-body ``joint_Root`` above the hips;
    removing it gives the usual form with the pelvis as root. Repeats while it applies.
    """
    sk = motion.skeleton
    children = sk.children(0)
    if sk.n_joints < 2 or len(children) != 1:
        return motion
    rot = Rotation.from_quat(motion.rotations[:, 0])
    still = (np.abs(motion.translations[:, 0] - motion.translations[0, 0]).max() <= tolerance * sk.scale()
             and (rot[0].inv() * rot).magnitude().max() <= 1e-6)
    if not still:
        return motion
    child = children[0]
    root_rot = rot[0]
    keep = np.arange(1, sk.n_joints)
    new_parents = sk.parents[keep] - 1
    new_parents[child - 1] = -1
    rotations = motion.rotations[:, keep].copy()
    translations = motion.translations[:, keep].copy()
    rotations[:, child - 1] = (root_rot * Rotation.from_quat(motion.rotations[:, child])).as_quat()
    translations[:, child - 1] = motion.translations[0, 0] + root_rot.apply(motion.translations[:, child])
    channels = list(sk.channels[1:])
    skeleton = Skeleton([sk.names[j] for j in keep], new_parents, sk.offsets[keep].copy(), channels,
                        {j - 1: off for j, off in sk.end_sites.items() if j > 0})
    return drop_static_root(replace(motion, skeleton=skeleton, rotations=rotations, translations=translations),
                            tolerance)


def resample(motion: Motion, times: np.ndarray) -> Motion:
    """The motion sampled at ``times`` (seconds from its frame 0), at the same frame rate label.

    Rotations are interpolated by normalised linear quaternion blending between the
    two neighbouring frames (indistinguishable from slerp at mocap frame spacing),
    translations linearly. Up to one frame past the last, the motion continues at
    its last frame's velocity (a segment that ends a dance maps onto its whole
    span, like the others); times before 0 hold the first frame, times later than
    that one extra frame hold it.
    """
    n = motion.n_frames
    rotations, translations = motion.rotations, motion.translations
    times = np.asarray(times, float)
    if n >= 2 and times.size and times.max() * motion.fps > n - 1:
        q1, q2 = rotations[-2], rotations[-1]
        step = Rotation.from_quat(q1.reshape(-1, 4)).inv() * Rotation.from_quat(q2.reshape(-1, 4))
        beyond = (Rotation.from_quat(q2.reshape(-1, 4)) * step).as_quat().reshape(q2.shape)
        rotations = np.concatenate([rotations, beyond[None]])
        translations = np.concatenate([translations, (2 * translations[-1] - translations[-2])[None]])
    last = len(rotations) - 1
    f = np.clip(times * motion.fps, 0, last)
    i0 = np.minimum(np.floor(f).astype(int), max(last - 1, 0))
    i1 = np.minimum(i0 + 1, last)
    a = (f - i0)[:, None, None]
    q0, q1 = rotations[i0], rotations[i1]
    sign = np.sign(np.sum(q0 * q1, axis=-1, keepdims=True))
    sign[sign == 0] = 1
    q = (1 - a) * q0 + a * sign * q1
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    t = (1 - a) * translations[i0] + a * translations[i1]
    return replace(motion, rotations=q, translations=t)


def to_y_up(motion: Motion) -> tuple[Motion, bool]:
    """The motion standing along +Y, and whether it had to be turned.

    A file is taken as Z-up when, in most frames, its head is further above the
    pelvis along Z than it is above or below it along Y; it is then turned by -90 degrees about X
    (Z becomes Y) at the root. Skeletons whose roles cannot be found are left as they are.
    """
    from ..errors import ChoreoError
    from .roles import find_roles
    try:
        roles = find_roles(motion.skeleton)
    except (ChoreoError, KeyError, ValueError, IndexError):
        return motion, False
    step = max(1, motion.n_frames // 200)
    sample = replace(motion, rotations=motion.rotations[::step], translations=motion.translations[::step])
    pos = joint_positions(sample)
    up = pos[:, roles["head"]] - pos[:, roles["pelvis"]]
    if not np.mean(up[:, 2] > np.abs(up[:, 1])) > 0.5:
        return motion, False
    turn = Rotation.from_euler("x", -90, degrees=True)
    rotations = motion.rotations.copy()
    rotations[:, 0] = (turn * Rotation.from_quat(rotations[:, 0])).as_quat()
    translations = motion.translations.copy()
    translations[:, 0] = turn.apply(translations[:, 0])
    return replace(motion, rotations=rotations, translations=translations), True
