"""Audio novelty (Foote 2000): where the music changes, and the segments between.

A checkerboard kernel with a Gaussian taper, ``kernel`` frames wide, slides
along the diagonal of the cosine self-similarity matrix of the frame vectors;
the novelty at frame i is high where the frames before i are alike, the frames
after i are alike, and the two groups differ. Only the diagonal band the kernel
touches is ever computed ([F, kernel] numbers, not [F, F]).

Boundaries are peaks of the novelty curve N above the adaptive threshold
T(i) = delta + lambda * median(N over ``window`` frames centred on i),
at least ``min_gap`` seconds apart.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

from ..peaks import find_peaks

KERNEL = 64          # frames: 4 s at 16 frames/s
DELTA = 0.05         # absolute part of the threshold (see novelty_curve for the curve's scale)
LAMBDA = 1.0         # weight of the local median
WINDOW = 128         # frames of the local median: 8 s
MIN_GAP = 2.0        # seconds between boundaries


@dataclass(frozen=True)
class Novelty:
    """curve [F] at ``rate`` frames/s (frame i: the change at i / rate s); boundaries [B] s."""

    curve: np.ndarray
    rate: float
    boundaries: np.ndarray

    def segments(self, start: float, end: float) -> np.ndarray:
        """[S, 2] spans between consecutive boundaries inside [start, end]."""
        inner = self.boundaries[(self.boundaries > start) & (self.boundaries < end)]
        edges = np.concatenate([[start], inner, [end]])
        return np.stack([edges[:-1], edges[1:]], axis=1)

    def to_json(self, start: float, end: float) -> dict:
        return {"curve_hz": self.rate, "curve": [round(float(v), 5) for v in self.curve],
                "boundaries": [float(b) for b in self.boundaries], "segments": self.segments(start, end).tolist()}


def checkerboard_kernel(size: int = KERNEL) -> np.ndarray:
    """[size, size] Gaussian-tapered checkerboard: +1 quadrants past-past and future-future."""
    half = size / 2
    k = np.arange(size) - half + 0.5
    sign = np.sign(k)
    taper = np.exp(-0.5 * (k / (0.5 * half)) ** 2)
    return np.outer(sign * taper, sign * taper)


def novelty_curve(frames: np.ndarray, kernel: int = KERNEL) -> np.ndarray:
    """Foote novelty [F] in [0, 1] of frame vectors [F, D] (ideally normalised per dimension).

    About 0.5 where two internally steady passages that are unlike each other meet."""
    F = len(frames)
    if F < 2:
        return np.zeros(F)
    norm = np.linalg.norm(frames, axis=1, keepdims=True)
    u = np.divide(frames, norm, out=np.zeros_like(frames, dtype=float), where=norm > 1e-12)
    half = kernel // 2
    pad = np.pad(u, ((half, half), (0, 0)))  # zero vectors beyond the ends: no similarity
    K = checkerboard_kernel(2 * half)
    # band[i, d] = similarity of padded frames i and i + d, d = 0 .. 2 half - 1
    n = len(pad)
    band = np.zeros((n, 2 * half))
    for d in range(2 * half):
        band[:n - d, d] = (pad[:n - d] * pad[d:]).sum(axis=1)
    curve = np.zeros(F)
    for a in range(2 * half):
        # kernel row a pairs padded frame i + a with frames i + b, b >= a (upper triangle, doubled by symmetry)
        b = np.arange(a, 2 * half)
        w = K[a, b] * np.where(b == a, 1.0, 2.0)
        curve += band[a:a + F, b - a] @ w
    # scaled by the kernel's mass: 1 would be identical halves that are opposite to each other,
    # so the threshold's delta means the same on every song
    return np.maximum(curve, 0) / np.abs(K).sum()


def novelty_boundaries(curve: np.ndarray, rate: float, delta: float = DELTA, lam: float = LAMBDA,
                       window: int = WINDOW, min_gap: float = MIN_GAP) -> np.ndarray:
    """Boundary times [B] (s): peaks of ``curve`` [F] above delta + lam * local median."""
    if len(curve) < 3:
        return np.array([])
    threshold = delta + lam * median_filter(curve, size=max(1, int(window)), mode="nearest")
    peaks = find_peaks(curve, distance=max(1, int(round(min_gap * rate))))
    peaks = peaks[curve[peaks] > threshold[peaks]]
    return peaks / rate


def novelty(frames: np.ndarray, rate: float, kernel: int = KERNEL, delta: float = DELTA, lam: float = LAMBDA,
            window: int = WINDOW, min_gap: float = MIN_GAP) -> Novelty:
    """The novelty curve and boundaries of frame vectors [F, D] at ``rate`` frames/s."""
    curve = novelty_curve(frames, kernel)
    return Novelty(curve, rate, novelty_boundaries(curve, rate, delta, lam, window, min_gap))


def snap_to_grid(boundaries: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Each boundary moved to the nearest grid time (e.g. bar lines), duplicates removed."""
    if len(boundaries) == 0 or len(grid) == 0:
        return np.asarray(boundaries, float)
    grid = np.asarray(grid, float)
    i = np.clip(np.searchsorted(grid, boundaries), 1, len(grid) - 1)
    nearer = np.where(np.abs(grid[i - 1] - boundaries) <= np.abs(grid[i] - boundaries), i - 1, i)
    return np.unique(grid[nearer])


def best_lag(reference: np.ndarray, candidate: np.ndarray, lags: np.ndarray | None = None) -> int:
    """The lag L maximising sum_t reference[t] * candidate[t + L] (the candidate's frames L onward
    line up with the reference's start); ``lags`` defaults to every lag that keeps the reference
    inside the candidate."""
    reference, candidate = np.asarray(reference, float), np.asarray(candidate, float)
    n = len(reference)
    if lags is None:
        lags = np.arange(max(1, len(candidate) - n + 1))
    lags = np.asarray(lags, int)
    lags = lags[(lags >= 0) & (lags + n <= len(candidate))]
    if len(lags) == 0:
        return 0
    r = reference - reference.mean()
    windows = np.lib.stride_tricks.sliding_window_view(candidate, n)[lags]
    score = (windows - windows.mean(axis=1, keepdims=True)) @ r
    return int(lags[int(np.argmax(score))])
