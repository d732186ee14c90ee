"""The 37 perceptual motion features of a segment (after J. W. Kim 2009).

Per frame, from joint positions in skeleton scales (``scale``) and seconds:

- velocity: the mean joint speed; acceleration: the mean joint acceleration;
  direction change: the mean angle per second between a joint's successive
  velocities, over the joints that move (thesis eq. 3.1-3.3);
- arm shape: hand minus shoulder of each arm, projected on the body's vertical
  (+Y), horizontal (the shoulder line in the ground plane) and sagittal
  (forward, perpendicular to both) axes;
- span: the mean distance of head, hands and feet from the pelvis (eq. 3.4-3.5);
  density: velocity over span; balance: the ground distance between the body
  centre (mean of all joints) and the midpoint of the heels.

A segment's features are the mean, variance and range over its frames of each
of these 12 curves, and its number of footsteps: foot contacts
(``core.motion.feet``) that start inside it and last at least MIN_STEP seconds.
"""
from __future__ import annotations

import numpy as np

from .feet import foot_contacts

MIN_STEP = 0.1
CURVES = (["velocity", "acceleration", "direction_change"]
          + [f"{side}_arm_{axis}" for side in ("left", "right") for axis in ("vertical", "horizontal", "sagittal")]
          + ["span", "density", "balance"])
MOTION_NAMES = [f"{c}_{s}" for c in CURVES for s in ("mean", "var", "range")] + ["footsteps"]


def motion_curves(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float) -> np.ndarray:
    """The 12 per-frame curves [T, 12] (``CURVES``) of joint positions [T, J, 3]."""
    p = positions / scale
    vel = np.gradient(p, axis=0) * fps  # [T, J, 3]
    acc = np.gradient(vel, axis=0) * fps
    speed = np.linalg.norm(vel, axis=-1)
    moving = speed > 0.05  # scales per second: slower joints have no meaningful direction
    nxt = np.roll(vel, -1, axis=0)
    nxt[-1] = vel[-1]
    cos = (vel * nxt).sum(-1) / np.maximum(speed * np.linalg.norm(nxt, axis=-1), 1e-12)
    turn = np.arccos(np.clip(cos, -1, 1)) * fps
    direction = np.where(moving, turn, 0).sum(1) / np.maximum(moving.sum(1), 1)
    up = np.array([0.0, 1.0, 0.0])
    lateral = (p[:, roles["left_shoulder"]] - p[:, roles["right_shoulder"]]) * [1.0, 0.0, 1.0]
    lateral /= np.maximum(np.linalg.norm(lateral, axis=1, keepdims=True), 1e-12)
    forward = np.cross(lateral, up)
    arms = []
    for side in ("left", "right"):
        arm = p[:, roles[f"{side}_hand"]] - p[:, roles[f"{side}_shoulder"]]
        arms += [arm @ up, (arm * lateral).sum(1), (arm * forward).sum(1)]
    ends = [roles[k] for k in ("head", "left_hand", "right_hand", "left_foot", "right_foot")]
    span = np.linalg.norm(p[:, ends] - p[:, roles["pelvis"]][:, None], axis=-1).mean(1)
    velocity = speed.mean(1)
    heels = 0.5 * (p[:, roles["left_foot"]] + p[:, roles["right_foot"]])
    balance = np.linalg.norm(((p.mean(1) - heels) * [1.0, 0.0, 1.0]), axis=1)
    return np.stack([velocity, np.linalg.norm(acc, axis=-1).mean(1), direction, *arms,
                     span, velocity / np.maximum(span, 1e-9), balance], axis=1)


def motion_features(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float,
                    starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """The 37 features [S, 37] (``MOTION_NAMES``) of the segments [starts, stops) (frames) of one motion."""
    curves = motion_curves(positions, roles, fps, scale)
    starts, stops = np.asarray(starts, int), np.asarray(stops, int)
    n = (stops - starts)[:, None]
    csum = np.concatenate([np.zeros((1, curves.shape[1])), np.cumsum(curves, axis=0)])
    csq = np.concatenate([np.zeros((1, curves.shape[1])), np.cumsum(curves ** 2, axis=0)])
    mean = (csum[stops] - csum[starts]) / n
    var = np.maximum((csq[stops] - csq[starts]) / n - mean ** 2, 0)
    # reduceat over the interleaved edges [a0, b0, a1, b1, ...]: even entries are the segments
    # (segments are in order and do not overlap; a padding row makes the last stop a valid index)
    padded = np.vstack([curves, curves[-1:]])
    edges = np.stack([starts, stops], axis=1).ravel()
    rng = (np.maximum.reduceat(padded, edges, axis=0) - np.minimum.reduceat(padded, edges, axis=0))[::2]
    steps = footsteps(positions, roles, fps, scale)
    count = np.array([np.count_nonzero((steps >= a) & (steps < b)) for a, b in zip(starts, stops)])
    stats = np.stack([mean, var, rng], axis=2).reshape(len(starts), -1)
    return np.concatenate([stats, count[:, None]], axis=1)


def footsteps(positions: np.ndarray, roles: dict[str, int], fps: float, scale: float) -> np.ndarray:
    """Frames [N] where a foot contact of at least MIN_STEP seconds begins (both feet, sorted)."""
    contacts = foot_contacts(positions, roles, fps, scale)
    out = []
    for side in range(2):
        c = np.concatenate([[False], contacts[:, side], [False]]).astype(int)
        begin, end = np.flatnonzero(np.diff(c) == 1), np.flatnonzero(np.diff(c) == -1)
        out.append(begin[(end - begin) >= MIN_STEP * fps])
    return np.sort(np.concatenate(out))
