"""Peaks of 1-D signals by the rules of ``scipy.signal.find_peaks`` (``distance``, ``prominence``).

The quality report's kinematic beats and the novelty boundaries each find peaks in one signal
of some thousand samples; importing ``scipy.signal`` for that takes about a second (its
array-API layer rewrites every docstring at import), more than every other import of a
``choreo generate`` run. These are the same rules as array operations:

- a peak is a sample higher than the one before it and than the first differing one after it
  (the middle of a flat top, rounded down; never the first or last sample);
- ``distance``: of peaks closer than that, the higher is kept, highest first (equal heights:
  the later first);
- ``prominence``: how far a peak stands above the higher of the lowest points on each side
  before the signal rises above the peak again (or ends).

Range maxima and minima come from sparse tables ([log2 T, T]), so nothing walks the signal
sample by sample; ``tests/test_peaks.py`` checks the peaks against scipy's.
"""
from __future__ import annotations

import numpy as np


def find_peaks(x: np.ndarray, distance: int = 1, prominence: float | None = None) -> np.ndarray:
    """[P] indices of the peaks of ``x`` [T], in order: local maxima, thinned to ``distance``
    samples apart, then those of at least ``prominence`` (scipy's order)."""
    x = np.asarray(x, float)
    peaks = local_maxima(x)
    if distance > 1 and len(peaks) > 1:
        peaks = peaks[keep_apart(peaks, x[peaks], int(np.ceil(distance)))]
    if prominence is not None and len(peaks):
        peaks = peaks[prominences(x, peaks) >= prominence]
    return peaks


def local_maxima(x: np.ndarray) -> np.ndarray:
    """[P] samples above their left neighbour and above the first differing sample to their
    right, a flat top once at its middle (rounded down)."""
    if len(x) < 3:
        return np.array([], int)
    starts = np.r_[0, np.flatnonzero(np.diff(x) != 0) + 1]  # runs of equal samples
    ends = np.r_[starts[1:], len(x)] - 1
    level = x[starts]
    top = np.r_[False, level[1:] > level[:-1]] & np.r_[level[:-1] > level[1:], False]
    return (starts[top] + ends[top]) // 2


def keep_apart(peaks: np.ndarray, height: np.ndarray, distance: int) -> np.ndarray:
    """[P] bool, the peaks kept when, highest first, each kept one removes those closer than
    ``distance`` to it. Computed in rounds: a live peak higher than every live one within
    ``distance`` is kept (the sequential rule keeps it too: every higher neighbour is gone) and
    removes its neighbours; rounds end when none is live (as many as the longest rising chain
    of peaks closer than ``distance``)."""
    P = len(peaks)
    rank = np.empty(P, int)
    rank[np.argsort(height, kind="stable")] = np.arange(P)
    lo = np.searchsorted(peaks, peaks - distance, side="right")  # neighbours: lo..hi
    hi = np.searchsorted(peaks, peaks + distance, side="left") - 1
    keep, live = np.zeros(P, bool), np.ones(P, bool)
    while live.any():
        ranks = np.where(live, rank, -1)
        win = live & (range_reduce(sparse_table(ranks, np.maximum), lo, hi, np.maximum) == ranks)
        keep |= win
        cover = np.zeros(P + 1, int)
        np.add.at(cover, lo[win], 1)
        np.add.at(cover, hi[win] + 1, -1)
        live &= np.cumsum(cover[:P]) == 0
    return keep


def prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """[P] x[peak] minus the higher of the least samples on each side of it, each side reaching
    until the first sample above the peak (or the signal's end)."""
    highest = sparse_table(x, np.maximum)
    lowest = sparse_table(x, np.minimum)
    height, T = x[peaks], len(x)
    left, right = peaks.copy(), peaks.copy()  # the reach of each side, widened by halving steps
    for j in range(len(highest) - 1, -1, -1):
        step = 1 << j
        can = left - step >= 0
        can[can] = highest[j][left[can] - step] <= height[can]
        left[can] -= step
        can = right + step <= T - 1
        can[can] = highest[j][right[can] + 1] <= height[can]
        right[can] += step
    base = np.maximum(range_reduce(lowest, left, peaks, np.minimum), range_reduce(lowest, peaks, right, np.minimum))
    return height - base


def sparse_table(x: np.ndarray, op) -> list[np.ndarray]:
    """Rows j = 0, 1, ... of ``op`` over the windows of 2^j samples: row j [T - 2^j + 1], its
    entry i over x[i:i + 2^j]."""
    rows = [np.asarray(x)]
    while 2 ** len(rows) <= len(x):
        half = 2 ** (len(rows) - 1)
        rows.append(op(rows[-1][:-half], rows[-1][half:]))
    return rows


def range_reduce(table: list[np.ndarray], lo: np.ndarray, hi: np.ndarray, op) -> np.ndarray:
    """[Q] ``op`` over x[lo:hi + 1] for each query (lo <= hi): two windows of the table that
    cover the range."""
    j = np.floor(np.log2(hi - lo + 1)).astype(int)
    out = np.empty(len(lo), table[0].dtype)
    for level in np.unique(j):
        at = j == level
        row = table[level]
        out[at] = op(row[lo[at]], row[hi[at] - (1 << level) + 1])
    return out
