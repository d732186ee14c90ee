"""Perceptual music/motion feature matching (after J. W. Kim 2009).

The changes from one bar of the music to another should be matched by changes
of the same size in the motion, and music and motion features that move
together in the library's own dances should move together in ours.

- Units: ``unit_bars`` bars of the song (one by default, like the rest of the
  engine; the thesis uses 16 beats), cut at the pins, against runs of as many
  consecutive bars of one library dance.
- Features: the 30 Tzanetakis features of each song unit (beat and pitch
  histograms over 16 beats around it, ``core.music.features``) and of each
  library segment's source bar; the 37 perceptual motion features of each
  segment (``core.motion.perceptual``), a run of several bars taking its bars'
  means (an approximation of features over the run); each normalised to zero
  mean and unit variance over the library.
- Motion graph: each segment's ``successors`` best successors by C_connect
  (pins may follow any segment: the user's choice wins over the graph); where
  the music repeats an earlier bar, the move danced there is a candidate too.
- Progression (eq. 3.8-3.9): D_music[i, j] and D_motion[i, j] are the mean
  absolute differences of the normalised features of units i, j and of the
  library units chosen for them; a sequence costs sum_ij |D_music - D_motion|.
  Searched by a beam of ``beam`` partial sequences over the bars, then a
  depth-first branch and bound seeded with the beam's best ``keep`` sequences
  (a partial sequence costs no more than any of its completions, so pruning
  at the ``keep``-th best cost is safe) within ``search_nodes`` expansions:
  exact whenever the bound finishes, which it does on small cases.
- Correlation rerank (eq. 3.10-3.13): over the library's segments with music,
  the correlation r of each music feature with each motion feature, and of
  their changes from a segment to the next bar of its dance; every pair with
  |r| >= ``min_r`` predicts the motion feature from the music feature by linear
  regression (on normalised features: slope r). The kept sequences are ranked
  by the summed absolute prediction error, lowest first. A library without
  music has no correlations: the method ranks by progression alone and says so.
- Repetition: bars whose music repeats (D_music below ``repeat_music`` times
  its median) count as the same music (D_music 0), and the engine's window (no
  segment twice within ``repeat_window`` bars) holds except between them.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..fill import fits_stretch, stretch_factors
from ..transitions import DEEP_K, library_graph
from ..library import Library
from ..music.features import beat_windows, song_tzanetakis
from ..plan import Placement, Plan
from .base import Method, MethodError, Parameter, Request

log = logging.getLogger("choreo")


@dataclass
class Correlations:
    """Feature pairs that move together in the library: (music index, motion index, r) rows."""

    level: np.ndarray   # [P, 3]
    change: np.ndarray  # [Q, 3]


def _zscore(x: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    return np.nan_to_num((x - mean) / std)


def library_correlations(lib: Library, min_r: float) -> Correlations:
    """The music-motion feature pairs with |r| >= ``min_r`` over the library's segments with music,
    for the features themselves and for their changes into the next bar of the same dance."""
    f = lib.features
    has = ~np.isnan(f.music).any(axis=1)
    if has.sum() < 3:
        return Correlations(np.zeros((0, 3)), np.zeros((0, 3)))
    seg = lib.segments
    nxt = np.array([m for m in range(len(seg) - 1) if has[m] and has[m + 1] and seg[m].dance == seg[m + 1].dance
                    and seg[m + 1].bar == seg[m].bar + 1], int)

    def pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if len(x) < 3:
            return np.zeros((0, 3))
        xs = (x - x.mean(0)) / np.where(x.std(0) > 1e-12, x.std(0), np.inf)
        ys = (y - y.mean(0)) / np.where(y.std(0) > 1e-12, y.std(0), np.inf)
        r = xs.T @ ys / len(x)  # [30, 37]
        g, m = np.nonzero(np.abs(r) >= min_r)
        return np.stack([g, m, r[g, m]], axis=1)

    return Correlations(pairs(f.music[has], f.motion[has]),
                        pairs(f.music[nxt + 1] - f.music[nxt], f.motion[nxt + 1] - f.motion[nxt]))


class FeatureMatching(Method):
    name = "features"
    title = "Perceptual feature matching"
    summary = ("Matches how the music changes from bar to bar with how the motion changes, then prefers the "
               "dance whose features follow the music as the library's own dances do.")
    PARAMETERS = (
        Parameter("successors", 20, "edges of the motion graph: best successors per segment", low=1,
                  high=DEEP_K),
        Parameter("beam", 64, "partial sequences kept per bar by the beam", low=1),
        Parameter("keep", 20, "complete sequences kept for the correlation rerank", low=1),
        Parameter("search_nodes", 2000, "expansions of the branch and bound after the beam", low=0),
        Parameter("min_r", 0.5, "smallest |correlation| of a music-motion feature pair used", low=0.0, high=1.0),
        Parameter("repeat_window", 8, "no segment twice within this many bars, unless the music repeats", low=1),
        Parameter("repeat_music", 0.4, "units repeat when D_music is below this fraction of its median", low=0.0),
        Parameter("unit_bars", 1, "bars per unit of song and library (the thesis: 16 beats, 4 bars of 4/4)",
                  low=1, high=8),
    )

    # -- the pieces the search works with --------------------------------------------------------
    def song_units(self, n_bars: int, pins: dict[int, int]) -> list[tuple[int, int]]:
        """(first bar, bars) of each song unit: ``unit_bars`` bars at a time, cut at the pins
        (a pinned bar is a unit of its own; a run's remainder is a shorter unit)."""
        n, out, q = self.params["unit_bars"], [], 0
        while q < n_bars:
            if q in pins:
                out.append((q, 1))
                q += 1
                continue
            stop = min(n_bars, q + n, min([p for p in pins if p > q], default=n_bars))
            out.append((q, stop - q))
            q = stop
        return out

    def context(self, request: Request) -> dict:
        """What the search of one request reads: the song's and the library's units, their
        normalised features and fits, the motion graph and the correlations."""
        lib, song = request.library, request.song
        f = lib.features
        bars = song.grid.bars
        pins = request.pinned_bars()
        units = self.song_units(len(bars), pins)
        first = np.array([a for a, _ in units])
        length = np.array([k for _, k in units])
        spans = np.stack([bars[first, 0], bars[first + length - 1, 1]], axis=1)
        has_music = ~np.isnan(f.music).any(axis=1)
        song_music = song_tzanetakis(song.path, spans, beat_windows(spans, song.grid.beats))
        ref = f.music[has_music] if has_music.any() else song_music
        m_mean, m_std = ref.mean(0), np.where(ref.std(0) > 1e-12, ref.std(0), 1.0)
        o_mean, o_std = f.motion.mean(0), np.where(f.motion.std(0) > 1e-12, f.motion.std(0), 1.0)
        music = _zscore(song_music, m_mean, m_std)
        d_music = np.abs(music[:, None] - music[None]).mean(-1)
        median = float(np.median(d_music[np.triu_indices(len(music), 1)])) if len(music) > 1 else 1.0
        repeats = d_music < self.params["repeat_music"] * median
        # a unit that repeats another is the same music: its motion should be the same move
        d_music = np.where(repeats, 0.0, d_music)
        fits_bar = fits_stretch(stretch_factors(bars[:, 1] - bars[:, 0], f.duration)) & request.allowed_mask()
        # library units: runs of k consecutive bars of one dance, k = each song unit's length;
        # a unit's features are the means of its bars' (an approximation of features over the run)
        M = len(lib)
        src = np.array([[s.dance, s.bar] for s in lib.segments])
        motion_z = _zscore(f.motion, o_mean, o_std)
        table_start, table_n, unit_of = [], [], {}
        for k in sorted(set(length.tolist())):
            ok = np.ones(M, bool)
            for i in range(1, k):
                ok[:M - i] &= (src[i:, 0] == src[:-i, 0]) & (src[i:, 1] == src[:-i, 1] + i)
                ok[M - i:] = False
            starts = np.flatnonzero(ok)
            unit_of[k] = np.full(M, -1)
            unit_of[k][starts] = len(table_start) + np.arange(len(starts))
            table_start += starts.tolist()
            table_n += [k] * len(starts)
        table_start, table_n = np.array(table_start, int), np.array(table_n, int)
        csum = np.concatenate([np.zeros((1, motion_z.shape[1])), np.cumsum(motion_z, axis=0)])
        unit_motion = (csum[table_start + table_n] - csum[table_start]) / table_n[:, None]
        fits = np.zeros((len(units), len(table_start)), bool)
        for u, (a, k) in enumerate(units):
            cols = np.flatnonzero(table_n == k)
            fits[u, cols] = np.all([fits_bar[a + i, table_start[cols] + i] for i in range(k)], axis=0)
        succ = library_graph(lib).succ[:, :self.params["successors"]]
        corr = library_correlations(lib, self.params["min_r"]) if has_music.any() else None
        if corr is None:
            log.warning("method features: the library has no music, so no correlations: ranking by progression alone")
        pinned_units = {u: int(unit_of[1][pins[a]]) for u, (a, k) in enumerate(units) if a in pins}
        return {"music": music, "d_music": d_music, "repeats": repeats, "motion": unit_motion, "fits": fits,
                "succ": succ, "unit_of": unit_of, "unit_n": length, "unit_start": table_start,
                "unit_end": table_start + table_n - 1, "corr": corr, "units": units, "pins": pinned_units}

    def candidates_at(self, ctx: dict, q: int, last: int | None, used: list[int], pins: dict[int, int]) -> np.ndarray:
        """Library units that may follow unit ``last`` at song unit q given the units so far ``used``."""
        if q in pins:
            return np.array([pins[q]])
        n = int(ctx["unit_n"][q])
        if last is None:
            cands = np.flatnonzero(ctx["fits"][q])
        else:
            cands = ctx["unit_of"][n][ctx["succ"][ctx["unit_end"][last]]]
            cands = cands[cands >= 0]
        # where the music repeats an earlier unit, the move danced there is a candidate too
        echoes = [used[p] for p in np.flatnonzero(ctx["repeats"][q, :len(used)]) if ctx["unit_n"][p] == n]
        cands = np.unique(np.concatenate([cands, np.array(echoes, int)]))
        cands = cands[ctx["fits"][q, cands]]
        w = self.params["repeat_window"]
        recent = {m for p, m in enumerate(used) if q - p < w and not ctx["repeats"][q, p]}
        if last is not None:
            recent.add(last)
        return np.array([m for m in cands if m not in recent], int)

    def step_costs(self, ctx: dict, q: int, seq: list[int], cands: np.ndarray) -> np.ndarray:
        """The progression cost that choosing each candidate [C] for bar q adds to ``seq`` (bars 0..q-1)."""
        if q == 0 or len(cands) == 0:
            return np.zeros(len(cands))
        mo = ctx["motion"]
        d_motion = np.abs(mo[cands][:, None] - mo[np.array(seq)][None]).mean(-1)  # [C, q]
        return 2 * np.abs(ctx["d_music"][q, :q][None] - d_motion).sum(axis=1)

    def progression_cost(self, ctx: dict, seq: list[int]) -> float:
        """sum_ij |D_music - D_motion| of a whole sequence (eq. 3.9)."""
        mo = ctx["motion"][np.array(seq)]
        return float(np.abs(ctx["d_music"] - np.abs(mo[:, None] - mo[None]).mean(-1)).sum())

    def rerank_error(self, ctx: dict, seq: list[int]) -> float:
        """Eq. 3.13: summed absolute error of the regressions' predictions of the motion features."""
        corr = ctx["corr"]
        if corr is None or (len(corr.level) == 0 and len(corr.change) == 0):
            return 0.0
        x, y = ctx["music"], ctx["motion"][np.array(seq)]
        err = 0.0
        if len(corr.level):
            g, m, r = corr.level[:, 0].astype(int), corr.level[:, 1].astype(int), corr.level[:, 2]
            err += np.abs(r * x[:, g] - y[:, m]).sum()
        if len(corr.change) and len(seq) > 1:
            g, m, r = corr.change[:, 0].astype(int), corr.change[:, 1].astype(int), corr.change[:, 2]
            err += np.abs(r * np.diff(x, axis=0)[:, g] - np.diff(y, axis=0)[:, m]).sum()
        return float(err)

    # -- the search ------------------------------------------------------------------------------
    def search(self, ctx: dict, n_bars: int, pins: dict[int, int]) -> list[tuple[float, list[int]]]:
        """The ``keep`` cheapest sequences by progression (beam, then branch and bound)."""
        beam: list[tuple[float, list[int]]] = [(0.0, [])]
        for q in range(n_bars):
            grown = []
            for cost, seq in beam:
                cands = self.candidates_at(ctx, q, seq[-1] if seq else None, seq, pins)
                for m, c in zip(cands, self.step_costs(ctx, q, seq, cands)):
                    grown.append((cost + float(c), seq + [int(m)]))
            if not grown:
                raise MethodError(f"method features: the motion graph has no path through bar {q}; "
                                  "raise 'successors' or add dances near this tempo")
            grown.sort(key=lambda s: s[0])
            beam = grown[:self.params["beam"]]
        kept = beam[:self.params["keep"]]
        return self._branch_and_bound(ctx, n_bars, pins, kept)

    def _branch_and_bound(self, ctx: dict, n_bars: int, pins: dict[int, int],
                          kept: list[tuple[float, list[int]]]) -> list[tuple[float, list[int]]]:
        keep = self.params["keep"]
        best = sorted(kept, key=lambda s: s[0])
        known = {tuple(s) for _, s in best}
        stack = [(0.0, [])]
        nodes = 0
        while stack and nodes < self.params["search_nodes"]:
            cost, seq = stack.pop()
            nodes += 1
            bound = best[-1][0] if len(best) >= keep else np.inf
            if cost >= bound:
                continue
            q = len(seq)
            if q == n_bars:
                if tuple(seq) not in known:
                    best.append((cost, seq))
                    known.add(tuple(seq))
                    best.sort(key=lambda s: s[0])
                    del best[keep:]
                continue
            cands = self.candidates_at(ctx, q, seq[-1] if seq else None, seq, pins)
            costs = self.step_costs(ctx, q, seq, cands)
            for i in np.argsort(-costs):  # cheapest last, so it is expanded first
                if cost + costs[i] < bound:
                    stack.append((cost + float(costs[i]), seq + [int(cands[i])]))
        self.last_search = {"nodes": nodes, "exhausted": not stack}
        return best

    def generate(self, request: Request) -> Plan:
        ctx = self.context(request)
        bars = request.bars
        pins = request.pinned_bars()
        kept = self.search(ctx, len(ctx["units"]), ctx["pins"])
        ranked = sorted(kept, key=lambda s: (self.rerank_error(ctx, s[1]), s[0]))
        cost, seq = ranked[0]
        lib = request.library
        segments = np.concatenate([ctx["unit_start"][r] + np.arange(k) for (_, k), r in zip(ctx["units"], seq)])
        progression = {a: float(self.step_costs(ctx, u, seq[:u], np.array([r]))[0])
                       for u, ((a, _), r) in enumerate(zip(ctx["units"], seq))}
        connect = np.r_[0.0, library_graph(lib).pair_costs(segments[:-1], segments[1:])]
        placements = [lib.segment_placement(int(m), *bars[q], pinned=q in pins,
                                            cost={"progression": progression.get(q, 0.0), "connect": float(connect[q])})
                      for q, m in enumerate(segments)]
        return self.plan(placements, self.progression_cost(ctx, seq), bar_based=True)

    def step(self, request: Request, previous: Placement | None, start: float, end: float) -> Placement:
        """Live: the successor of ``previous`` whose motion features best follow this bar's music by the
        library's regressions (progression needs the whole song)."""
        ctx = FeatureMatching(**{**self.params, "unit_bars": 1}).context(request)  # live: one bar at a time
        lib = request.library
        bars = request.bars
        q = int(np.argmin(np.abs(bars[:, 0] - start)))
        last = lib.index(previous.segment) if previous is not None and previous.segment else None
        cands = self.candidates_at(ctx, q, last, [], {})
        if len(cands) == 0:
            cands = np.flatnonzero(ctx["fits"][q])
        corr = ctx["corr"]
        if corr is not None and len(corr.level):
            g, m, r = corr.level[:, 0].astype(int), corr.level[:, 1].astype(int), corr.level[:, 2]
            err = np.abs(r * ctx["music"][q, g] - ctx["motion"][cands][:, m]).sum(axis=1)
        else:
            err = library_graph(lib).pair_costs(np.full(len(cands), last), cands) if last is not None \
                else np.zeros(len(cands))
        return lib.segment_placement(int(cands[int(np.argmin(err))]), start, end)
