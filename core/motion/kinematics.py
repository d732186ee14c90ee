"""Forward kinematics and whole-motion transforms, vectorised over frames."""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from .. import kernels
from .skeleton import Motion, Skeleton


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a b [..., 4] of quaternions (x, y, z, w), scipy's order: b applies first."""
    return np.moveaxis(_multiply(np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)), 0, -1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors v [..., 3] rotated by unit quaternions q [..., 4] (x, y, z, w): v + w t + u x t, t = 2 u x v."""
    return np.moveaxis(_rotate(np.moveaxis(q, -1, 0), np.moveaxis(v, -1, 0)), 0, -1)


def _multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``quat_multiply`` of quaternions stored component first [4, ...]."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``quat_rotate`` of quaternions [4, ...] and vectors [3, ...] stored component first."""
    ux, uy, uz, w = q
    vx, vy, vz = v
    tx, ty, tz = 2 * (uy * vz - uz * vy), 2 * (uz * vx - ux * vz), 2 * (ux * vy - uy * vx)
    return np.stack([vx + w * tx + uy * tz - uz * ty,
                     vy + w * ty + uz * tx - ux * tz,
                     vz + w * tz + ux * ty - uy * tx])


def forward_kinematics(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World quaternions [T, J, 4] and positions [T, J, 3] of every joint.

    Quaternion products run in numpy over all frames and all joints of one depth of the
    tree at a time, on arrays stored component first so that each component is one
    contiguous block (scipy's Rotation costs more in its per-call checks than in the
    arithmetic for the clips the stitcher measures)."""
    T, J = motion.n_frames, motion.skeleton.n_joints
    parents = np.asarray(motion.skeleton.parents)
    compiled = kernels.world_transforms(np.ascontiguousarray(motion.rotations, float),
                                        np.ascontiguousarray(motion.translations, float), parents.astype(np.intp))
    if compiled is not None:
        return compiled
    local = np.asarray(motion.rotations, float).transpose(2, 1, 0).copy()  # [4, J, T]
    norm = np.sqrt((local * local).sum(axis=0))
    local = np.where(norm > 0, local / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, 0.0, 1.0])[:, None, None])
    offsets = np.asarray(motion.translations, float).transpose(2, 1, 0)  # [3, J, T]
    quats = np.empty((4, J, T))
    positions = np.empty((3, J, T))
    for joints in _depth_levels(tuple(parents)):
        p = parents[joints]
        if p[0] < 0:
            quats[:, joints] = local[:, joints]
            positions[:, joints] = offsets[:, joints]
        else:
            parent = quats[:, p]
            quats[:, joints] = _multiply(parent, local[:, joints])
            positions[:, joints] = positions[:, p] + _rotate(parent, offsets[:, joints])
    return quats.transpose(2, 1, 0), positions.transpose(2, 1, 0)


@lru_cache(maxsize=64)
def _depth_levels(parents: tuple[int, ...]) -> list[np.ndarray]:
    """The joints at each depth of the tree, roots first."""
    depth = np.zeros(len(parents), int)
    for j, p in enumerate(parents):  # every parent comes before its children
        depth[j] = depth[p] + 1 if p >= 0 else 0
    return [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]


def global_transforms(motion: Motion) -> tuple[Rotation, np.ndarray]:
    """World rotations and positions of every joint.

    Returns
    -------
    rotations : Rotation of shape [T * J], frame-major (reshape with index t * J + j)
    positions : float array [T, J, 3], in the motion's units
    """
    quats, positions = forward_kinematics(motion)
    return Rotation.from_quat(quats.reshape(-1, 4)), positions


def joint_positions(motion: Motion) -> np.ndarray:
    """World positions [T, J, 3] of every joint."""
    return forward_kinematics(motion)[1]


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
