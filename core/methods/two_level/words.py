"""Dance words: a dance cut into segments with at most one motion emphasis each.

An **emphasis** is a hit: the body moving fast, then nearly stopping. It is detected
on the mean speed of the joints relative to the root (the body's own movement, not its
travel), smoothed by a Gaussian of SMOOTH_SECONDS: a local minimum of that speed, lower
than STOP_RATIO times the fastest speed within CONTEXT_SECONDS before it and within
CONTEXT_SECONDS after it, marks an emphasis at the slowest unsmoothed frame within two
sigmas of it; emphases are at least MIN_GAP_SECONDS apart (of two closer ones the
slower stays).

Word boundaries lie halfway between consecutive emphases, so every word holds one
emphasis; the frames before the first boundary and after the last form the first and
last word, and a stretch without any emphasis is one **connection** word.

A word's **phase** p in [0, 1] maps to frames so that the emphasis is at p = 1/2:
T(p) = 2 p t_e for p <= 1/2 and t_e + 2 (p - 1/2)(t - t_e) above (t_e the emphasis
frame within the word, t its last frame, both counted from its first); a connection
maps p linearly, T(p) = p t.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import gaussian_filter1d

SMOOTH_SECONDS = 0.05
CONTEXT_SECONDS = 0.4
STOP_RATIO = 0.75  # real captures rarely halve their speed at a hit: 0.5 found one emphasis in 16 beats on Perfume
MIN_GAP_SECONDS = 0.25


@dataclass(frozen=True)
class Word:
    """Frames [start, stop) of a dance; ``emphasis`` the emphasis frame (absolute), or None
    for a connection."""

    start: int
    stop: int
    emphasis: int | None

    @property
    def length(self) -> int:
        return self.stop - self.start


def body_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """[T] mean speed of the joints relative to the root (joint 0) of positions [T, J, 3]."""
    local = positions - positions[:, :1]
    return np.linalg.norm(np.gradient(local, axis=0), axis=-1).mean(axis=1) * fps


def emphases(positions: np.ndarray, fps: float) -> np.ndarray:
    """Emphasis frames [E] of joint positions [T, J, 3] (the rule in the module docstring)."""
    raw = body_speed(positions, fps)
    sigma = max(SMOOTH_SECONDS * fps, 1e-3)
    speed = gaussian_filter1d(raw, sigma, mode="nearest")
    T = len(speed)
    if T < 3:
        return np.zeros(0, int)
    reach = max(int(round(CONTEXT_SECONDS * fps)), 1)
    # windows[i] = speed[i - reach .. i] (edges repeated): the fastest before frame i and after it
    windows = sliding_window_view(np.pad(speed, reach, mode="edge"), reach + 1).max(axis=1)
    before, after = windows[:T], windows[reach:reach + T]
    minimum = np.r_[False, (speed[1:-1] <= speed[:-2]) & (speed[1:-1] < speed[2:]), False]
    candidates = np.flatnonzero(minimum & (speed < STOP_RATIO * before) & (speed < STOP_RATIO * after))
    # smoothing shifts a minimum towards the side the body approaches it more slowly from:
    # the emphasis is the slowest raw frame near the smoothed minimum
    near = int(np.ceil(2 * sigma))
    candidates = np.array([max(f - near, 0) + int(np.argmin(raw[max(f - near, 0):f + near + 1]))
                           for f in candidates], int)
    gap = MIN_GAP_SECONDS * fps
    kept: list[int] = []
    for f in candidates:
        if kept and f - kept[-1] < gap:
            if speed[f] < speed[kept[-1]]:
                kept[-1] = int(f)
            continue
        kept.append(int(f))
    return np.array(kept, int)


def dance_words(n_frames: int, emphasis_frames: np.ndarray) -> list[Word]:
    """The words of a dance of ``n_frames`` with emphases at ``emphasis_frames`` (sorted)."""
    e = np.asarray(emphasis_frames, int)
    if len(e) == 0:
        return [Word(0, n_frames, None)]
    cuts = np.r_[0, (e[:-1] + e[1:] + 1) // 2, n_frames]
    return [Word(int(a), int(b), int(f)) for a, b, f in zip(cuts[:-1], cuts[1:], e)]


def phase_frames(word: Word, p: np.ndarray) -> np.ndarray:
    """Frame offsets T(p) within ``word`` (float, 0 at its start) of phases p [n] in [0, 1]."""
    p = np.clip(np.asarray(p, float), 0.0, 1.0)
    t = word.length - 1
    if word.emphasis is None:
        return p * t
    te = word.emphasis - word.start
    return np.where(p <= 0.5, 2 * p * te, te + 2 * (p - 0.5) * (t - te))
