"""The per-frame pose vector the two-level models read, and words resampled by phase.

Per frame, as in the paper: the joint positions relative to the root, on the ground
and in the dancer's heading frame (heights kept), in skeleton scales; the root's
velocity in the ground plane, in the heading frame (scales per second); the root's
angular velocity about the vertical (radians per second); the two foot contacts.
D = 3 J + 5 numbers.
"""
from __future__ import annotations

import numpy as np

from ...motion.features import headings, yaw_matrices
from ...motion.feet import foot_contacts
from ...motion.kinematics import joint_positions
from ...motion.skeleton import Motion
from .words import Word, phase_frames

WORD_FRAMES = 32  # every word resampled to this many frames by its phase (emphasis at the middle)


def pose_vectors(motion: Motion, roles: dict[str, int]) -> np.ndarray:
    """[T, 3 J + 5] pose vectors of a motion (see the module docstring)."""
    pos = joint_positions(motion)
    scale = motion.skeleton.scale()
    yaw = np.unwrap(headings(pos, roles))
    to_heading = yaw_matrices(-yaw)  # world -> the dancer's heading frame
    root_ground = pos[:, :1] * [1.0, 0.0, 1.0]
    local = np.einsum("tij,tkj->tki", to_heading, pos - root_ground) / scale
    velocity = np.gradient(pos[:, 0], axis=0) * motion.fps / scale
    velocity = np.einsum("tij,tj->ti", to_heading, velocity)[:, [0, 2]]
    turning = np.gradient(yaw) * motion.fps
    contacts = foot_contacts(pos, roles, motion.fps, scale).astype(float)
    return np.concatenate([local.reshape(len(pos), -1), velocity, turning[:, None], contacts], axis=1)


def word_tensor(vectors: np.ndarray, word: Word, frames: int = WORD_FRAMES) -> np.ndarray:
    """[frames, D] the pose vectors [T, D] of a dance sampled at ``frames`` even phases of
    ``word`` (linear interpolation between frames)."""
    at = word.start + phase_frames(word, np.linspace(0.0, 1.0, frames))
    low = np.floor(at).astype(int)
    high = np.minimum(low + 1, len(vectors) - 1)
    w = (at - low)[:, None]
    return (1 - w) * vectors[low] + w * vectors[high]
