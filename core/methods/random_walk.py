"""The seeds' baseline: a random walk through the library's motion graph.

Nodes are the library's bar segments; an edge A -> B exists where
C_connect(A, B) is below the ``quantile`` of C_connect over the library (the
threshold is estimated from a fixed sample of segment pairs, so the graph has
about that fraction of all possible edges). One segment per bar, each of them
within the stretch range of its bar: the walk starts anywhere, then moves to a
successor drawn uniformly; a bar before a pin draws among successors that also
have an edge into the pin when there are any. Segments played in the last
``repeat_window`` bars are not admissible (the engine's repetition window) while
others are. A walk that reaches a segment without admissible successors jumps
to the best-connected admissible one.
Reproducible with ``seed``. Rows of C_connect are computed as the walk needs
them: no [M, M] array.
"""
from __future__ import annotations

import numpy as np

from ..connect import connect_cost_matrix, connect_cost_pairs
from ..fill import DEFAULT_REPEAT_WINDOW, fits_stretch, stretch_factors
from ..library import Library
from ..plan import Placement, Plan
from .authoring import previous_connect
from .base import Method, MethodError, Parameter, Request

SAMPLE_PAIRS = 200_000


def connect_threshold(lib: Library, quantile: float) -> float:
    """The ``quantile`` of C_connect over a fixed random sample of segment pairs."""
    cached = getattr(lib, "_connect_quantiles", {})
    if quantile not in cached:
        rng = np.random.default_rng(0)
        M = len(lib)
        n = min(SAMPLE_PAIRS, M * M)
        a, b = rng.integers(0, M, n), rng.integers(0, M, n)
        keep = a != b
        a, b, f = a[keep], b[keep], lib.features
        costs = connect_cost_pairs(f.exit_dir[a], f.exit_rate[a], f.entry_dir[b], f.entry_rate[b])
        cached[quantile] = float(np.quantile(costs, quantile))
        lib._connect_quantiles = cached
    return cached[quantile]


class RandomWalk(Method):
    name = "random"
    title = "Random walk (baseline)"
    summary = "A random path through the motion graph (edges where segments connect well), one segment per bar."
    PARAMETERS = (
        Parameter("seed", 0, "random seed: the same seed gives the same dance", low=0),
        Parameter("quantile", 0.2, "edges are pairs whose connect cost is below this quantile", low=0.001, high=1.0),
        Parameter("repeat_window", DEFAULT_REPEAT_WINDOW, "no segment twice within this many bars", low=1),
    )

    def _rows(self, lib: Library, m: int) -> np.ndarray:
        f = lib.features
        return connect_cost_matrix(f.exit_dir[m:m + 1], f.exit_rate[m:m + 1], f.entry_dir, f.entry_rate)[0]

    def generate(self, request: Request) -> Plan:
        lib, bars = request.library, request.bars
        K = len(bars)
        pins = request.pinned_bars()
        threshold = connect_threshold(lib, self.params["quantile"])
        fits = fits_stretch(stretch_factors(bars[:, 1] - bars[:, 0], lib.features.duration)) & request.allowed_mask()
        rng = np.random.default_rng(self.params["seed"])
        segments = np.empty(K, int)
        connect = np.zeros(K)
        for q in range(K):
            if q in pins:
                segments[q] = pins[q]
                if q:
                    connect[q] = self._rows(lib, int(segments[q - 1]))[pins[q]]
                continue
            ok = fits[q].copy()
            recent = segments[max(0, q - self.params["repeat_window"] + 1):q]
            if (ok & ~np.isin(np.arange(len(ok)), recent)).any():
                ok[recent] = False  # the engine's repetition window, while the library allows it
            elif q:
                ok[segments[q - 1]] = False
            if not ok.any():
                raise MethodError(f"method random: no segment of the library fits bar {q} "
                                  f"({bars[q, 1] - bars[q, 0]:.2f} s) within the stretch range")
            if q == 0:
                segments[q] = rng.choice(np.flatnonzero(ok))
                continue
            row = self._rows(lib, int(segments[q - 1]))
            choice = ok & (row < threshold)
            if q + 1 in pins:
                into_pin = choice & (_column(lib, pins[q + 1]) < threshold)
                choice = into_pin if into_pin.any() else choice
            segments[q] = rng.choice(np.flatnonzero(choice)) if choice.any() else int(np.argmin(np.where(ok, row, np.inf)))
            connect[q] = row[segments[q]]
        placements = [lib.segment_placement(int(m), *bars[q], pinned=q in pins, cost={"connect": float(connect[q])})
                      for q, m in enumerate(segments)]
        return self.plan(placements, float(connect.sum()), bar_based=True)

    def step(self, request: Request, previous: Placement | None, start: float, end: float) -> Placement:
        lib = request.library
        rng = np.random.default_rng(self.params["seed"] + int(round(start * 1000)))
        ok = fits_stretch(stretch_factors([end - start], lib.features.duration))[0] & request.allowed_mask()
        row = np.zeros(len(lib))
        if previous is not None:
            row = previous_connect(request, previous)
            if previous.segment is not None:
                ok[lib.index(previous.segment)] = False
            good = ok & (row < connect_threshold(lib, self.params["quantile"]))
            ok = good if good.any() else ok
        m = int(rng.choice(np.flatnonzero(ok)))
        return lib.segment_placement(m, start, end, cost={"connect": float(row[m])})


def _column(lib: Library, m: int) -> np.ndarray:
    """C_connect [M] from every segment into segment m."""
    f = lib.features
    return connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir[m:m + 1], f.entry_rate[m:m + 1])[:, 0]
