"""Motion features: heading, intensity, link directions, shape descriptors, kinematic beats.

Positions are in the skeleton's units; features that compare across skeletons are
divided by the skeleton's scale (its longest chain length), so centimetre and
metre files agree. The vertical axis is +Y, as in BVH.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from ..peaks import find_peaks

UP = np.array([0.0, 1.0, 0.0])

# Per-joint weights alpha_i of the intensity W(f) = sum_i alpha_i |x_i'(f)|: the
# end effectors and the pelvis carry what a viewer reads as energy.
INTENSITY_WEIGHTS = {"pelvis": 1.0, "head": 0.5, "left_hand": 1.0, "right_hand": 1.0,
                     "left_foot": 1.0, "right_foot": 1.0, "left_elbow": 0.5, "right_elbow": 0.5,
                     "left_knee": 0.5, "right_knee": 0.5}

# Links l (from role, to role) and their weights gamma_l in the connection costs:
# the trunk and the limbs' proximal bones decide how a pose reads.
LINKS = [("pelvis", "chest", 2.0), ("chest", "head", 1.0),
         ("left_shoulder", "left_elbow", 1.0), ("left_elbow", "left_hand", 0.75),
         ("right_shoulder", "right_elbow", 1.0), ("right_elbow", "right_hand", 0.75),
         ("left_hip", "left_knee", 1.0), ("left_knee", "left_foot", 0.75),
         ("right_hip", "right_knee", 1.0), ("right_knee", "right_foot", 0.75)]
LINK_WEIGHTS = np.array([w for *_, w in LINKS]) / sum(w for *_, w in LINKS)

SHAPE_JOINTS = ("head", "left_hand", "right_hand", "left_elbow", "right_elbow",
                "left_foot", "right_foot", "left_knee", "right_knee", "pelvis")
SHAPE_SAMPLES = 8


def headings(positions: np.ndarray, roles: dict[str, int]) -> np.ndarray:
    """Facing yaw [T] (radians about +Y, 0 facing +Z) from the hip line of positions [T, J, 3]."""
    lateral = positions[:, roles["left_hip"]] - positions[:, roles["right_hip"]]
    forward = np.cross(lateral, UP)
    return np.arctan2(forward[:, 0], forward[:, 2])


def yaw_matrices(angles: np.ndarray) -> np.ndarray:
    """Rotation matrices [T, 3, 3] about +Y by ``angles`` [T]."""
    c, s = np.cos(angles), np.sin(angles)
    m = np.zeros((len(angles), 3, 3))
    m[:, 0, 0], m[:, 0, 2], m[:, 1, 1], m[:, 2, 0], m[:, 2, 2] = c, s, 1.0, -s, c
    return m


def body_local(positions: np.ndarray, roles: dict[str, int]) -> np.ndarray:
    """Positions [T, J, 3] relative to the pelvis's ground point, facing +Z each frame."""
    origin = positions[:, roles["pelvis"]] * np.array([1.0, 0.0, 1.0])
    unturn = yaw_matrices(-headings(positions, roles))
    return np.einsum("tij,tkj->tki", unturn, positions - origin[:, None])


def intensity(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float) -> np.ndarray:
    """W(f) [T]: weighted joint speeds in skeleton scales per second."""
    idx = [roles[r] for r in INTENSITY_WEIGHTS]
    w = np.array(list(INTENSITY_WEIGHTS.values()))
    speed = np.linalg.norm(np.gradient(positions[:, idx], axis=0), axis=-1) * fps / scale
    return speed @ w


def link_directions(positions: np.ndarray, roles: dict[str, int], fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit link vectors v_l [T, L, 3] in the body's heading frame and their rates v_l' [T, L, 3] per second."""
    local = body_local(positions, roles)
    a = local[:, [roles[p] for p, _, _ in LINKS]]
    b = local[:, [roles[c] for _, c, _ in LINKS]]
    v = b - a
    v /= np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    return v, np.gradient(v, axis=0) * fps


def shape_descriptor(positions: np.ndarray, roles: dict[str, int], scale: float) -> np.ndarray:
    """A fixed-length vector [SHAPE_SAMPLES * len(SHAPE_JOINTS) * 3] of a clip's body-local,
    scale-normalised key-joint positions at evenly spaced times."""
    local = body_local(positions, roles)[:, [roles[r] for r in SHAPE_JOINTS]] / scale
    t = np.linspace(0, len(local) - 1, SHAPE_SAMPLES)
    i0 = np.floor(t).astype(int)
    i1 = np.minimum(i0 + 1, len(local) - 1)
    a = (t - i0)[:, None, None]
    return ((1 - a) * local[i0] + a * local[i1]).ravel()


def mean_speed(positions: np.ndarray, fps: float, scale: float, smooth: float = 0.1) -> np.ndarray:
    """Mean joint speed [T], scales per second, smoothed over ``smooth`` seconds."""
    speed = np.linalg.norm(np.gradient(positions, axis=0), axis=-1).mean(axis=1) * fps / scale
    return uniform_filter1d(speed, max(1, int(round(smooth * fps))))


def kinematic_beats(positions: np.ndarray, fps: float, scale: float, smooth: float = 0.1,
                    spacing: float = 0.1, prominence: float = 0.05) -> np.ndarray:
    """Frames [K] where the smoothed mean joint speed has a local minimum.

    A minimum counts when it is at least ``spacing`` seconds from the next one and
    dips by ``prominence`` times the speed's 95th percentile below its neighbouring
    maxima, so that numerical ripples of a steady motion are not beats.
    """
    speed = mean_speed(positions, fps, scale, smooth)
    depth = prominence * max(float(np.percentile(speed, 95)), 1e-9)
    return find_peaks(-speed, distance=max(1, int(round(spacing * fps))), prominence=depth)
