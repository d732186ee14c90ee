"""The relevance-feedback search of one bar (authoring paper, eq. 1-4).

    m_{n+1} = argmax_{m in U \\ S_n} rho rel(q, m) + (1 - rho) Phi(m, S_n, L)
    Phi     = tau min_{m_i in S_n} D(m, m_i) + (1 - tau) max_{m_j in L} Sim(m, m_j)
    tau_0 = 1, tau_k = (19/20) tau_{k-1};  D = 1 - Sim

S_n holds every segment shown for this bar so far, and grows with each pick
inside a round, so a round's candidates differ from each other and from all
earlier ones. Empty sets: min over an empty S_n is 1 (nothing shown, everything
is new); max over an empty L is 0 (no likes, no pull).

rel(q, m) = 1 - |r_q - w_m|, r_q the bar's mean RMS divided by the song's
largest bar RMS, w_m the segment's mean intensity divided by the library's
largest: loud bars ask for energetic moves.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .library import Library

DEFAULT_COUNT = 6
MIN_COUNT, MAX_COUNT = 4, 8
DEFAULT_RHO = 0.5
LAZY_BLOCK = 512  # segments scored exactly at a time while looking for a pick
SORTED_FIRST = 4 * LAZY_BLOCK  # segments put in order of their bound before the picks (more only if read)


def tau(round_index: int) -> float:
    """The diversity weight of feedback round k (0 for the first, unprompted round)."""
    return (19.0 / 20.0) ** round_index


def relevance(bar_rms: np.ndarray, bar: int, lib: Library) -> np.ndarray:
    """rel(q, m) [M] in [0, 1] for bar q of a song with per-bar RMS ``bar_rms`` [K]."""
    r = bar_rms[bar] / max(float(np.max(bar_rms)), 1e-12)
    w = lib.features.intensity / max(float(lib.features.intensity.max()), 1e-12)
    return 1.0 - np.abs(r - w)


@dataclass
class SearchResult:
    candidates: list[int]
    round: int
    tau: float
    diversity: float
    scores: list[float] = field(default_factory=list)


def search_round(lib: Library, rel: np.ndarray, shown: list[int], liked: list[int], round_index: int,
                 count: int = DEFAULT_COUNT, rho: float = DEFAULT_RHO,
                 allowed: np.ndarray | None = None) -> SearchResult:
    """The candidates of one feedback round.

    Parameters
    ----------
    rel : [M] relevance of every segment to the bar (see ``relevance``)
    shown : S_n, segment indices shown for this bar in earlier rounds
    liked : L, segment indices the user likes
    allowed : [M] bool, segments that may fill the bar (e.g. within the stretch range)
    """
    if not MIN_COUNT <= count <= MAX_COUNT:
        raise ValueError(f"count must be between {MIN_COUNT} and {MAX_COUNT}, not {count}")
    M = len(lib)
    t = tau(round_index)
    open_ = np.ones(M, bool) if allowed is None else allowed.copy()
    open_[list(shown)] = False
    # Sim falls as the distance grows, so the least D and the most Sim over a set are those of its
    # least distance: one exp per segment, not one per segment and row. The library keeps each
    # shown segment's distances, so a round computes only those of the segments new since the last
    min_d = 1.0 - lib.similarity_of(lib.least_shape_distance(shown)) if shown else np.ones(M)
    like_sim = lib.similarity_of(lib.least_shape_distance(liked)) if liked else np.zeros(M)
    # A pick only lowers the others' min D, so each segment's score before the round's picks
    # bounds its score after them: a pick is found by scoring blocks of segments exactly, in
    # order of that bound, until no later block can win (a lazy greedy; the same picks, ties
    # to the lowest index as argmax would, without a pass over all M segments per pick).
    bound = np.where(open_, rho * rel + (1 - rho) * (t * min_d + (1 - t) * like_sim), -np.inf)
    n_open = int(open_.sum())
    order = by_bound(bound, min(n_open, SORTED_FIRST))
    picks, scores = [], []
    for _ in range(count):
        best, best_score = -1, -np.inf
        for start in range(0, n_open, LAZY_BLOCK):
            if start >= len(order):
                order = by_bound(bound, n_open, order)
            if bound[order[start]] < best_score:
                break
            block = order[start:start + LAZY_BLOCK]
            block = block[open_[block]]
            if not len(block):
                continue
            d = min_d[block]
            if picks:
                d = np.minimum(d, 1.0 - lib.similarity_of(lib.shape_distance(np.array(picks), block).min(axis=0)))
            exact = rho * rel[block] + (1 - rho) * (t * d + (1 - t) * like_sim[block])
            top = float(exact.max())
            m = int(block[exact == top].min())
            if top > best_score or top == best_score and m < best:
                best, best_score = m, top
        if best < 0:
            break
        picks.append(best)
        scores.append(best_score)
        open_[best] = False
    return SearchResult(picks, round_index, t, diversity(lib, picks), scores)


def by_bound(bound: np.ndarray, n: int, first: np.ndarray | None = None) -> np.ndarray:
    """[n] the segments of the n highest ``bound``, highest first (a full sort of M costs more than
    a round's picks: only the first blocks are usually read). ``first``, the result for fewer,
    stays its prefix."""
    if first is None:
        top = np.argpartition(-bound, n - 1)[:n] if n < len(bound) else np.arange(len(bound))
        return top[np.argsort(-bound[top], kind="stable")]
    rest = np.ones(len(bound), bool)
    rest[first] = False
    rest = np.flatnonzero(rest)
    return np.concatenate([first, rest[np.argsort(-bound[rest], kind="stable")][:n - len(first)]])


def diversity(lib: Library, segments: list[int]) -> float:
    """Mean pairwise D = 1 - Sim over a set of segments (0 for fewer than two)."""
    if len(segments) < 2:
        return 0.0
    d = 1.0 - lib.similarity(np.asarray(segments), np.asarray(segments))
    return float(d[np.triu_indices(len(segments), 1)].mean())
