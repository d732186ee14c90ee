"""Engine timings, printed as JSON.

    python benchmarks/bench_engine.py [--quick]

Fill of 90 and 180 bars from synthetic libraries of 500, 2,000 and 10,000
segments; a re-fill after one pin change; one feedback round; importing the demo
library cold and warm; and, at 500 segments, scipy's Dijkstra on the explicit
bar-layered graph for the same costs.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.fill import Filler, brute_force, repetition_violation  # noqa: E402
from core.library import Library, Segment, SegmentFeatures  # noqa: E402
from core.search import relevance, search_round  # noqa: E402


def synthetic_library(M: int, seed: int = 0) -> Library:
    rng = np.random.default_rng(seed)
    L = 10

    def unit(shape):
        v = rng.standard_normal(shape)
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    f = SegmentFeatures(intensity=rng.random(M), climax=rng.random(M), rms=rng.random(M),
                        duration=rng.uniform(1.6, 2.4, M), entry_dir=unit((M, L, 3)), entry_rate=rng.standard_normal((M, L, 3)),
                        exit_dir=unit((M, L, 3)), exit_rate=rng.standard_normal((M, L, 3)),
                        shape=rng.standard_normal((M, 240)), music=rng.standard_normal((M, 30)),
                        motion=rng.standard_normal((M, 37)), sim_scale=480.0)
    segs = [Segment(f"s:{i}", 0, i, 0, 1, float(f.duration[i])) for i in range(M)]
    return Library(None, {}, 30.0, [], segs, f)


def timed(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def explicit_dijkstra(filler: Filler) -> tuple[float, float]:
    """Seconds and cost of scipy's Dijkstra on the explicit graph: source, K layers of M nodes, sink."""
    K, M = filler.node.shape
    t0 = time.perf_counter()
    node = filler.node.astype(np.float64)
    edge = filler.edge.astype(np.float64)
    rows, cols, vals = [], [], []
    src, sink = K * M, K * M + 1
    ok0 = np.isfinite(node[0])
    rows.append(np.full(ok0.sum(), src)); cols.append(np.flatnonzero(ok0)); vals.append(node[0, ok0])
    a, b = np.meshgrid(np.arange(M), np.arange(M), indexing="ij")
    for q in range(1, K):
        w = edge + node[q][None, :]
        ok = np.isfinite(w)
        rows.append((q - 1) * M + a[ok]); cols.append(q * M + b[ok]); vals.append(w[ok])
    rows.append((K - 1) * M + np.arange(M)); cols.append(np.full(M, sink)); vals.append(np.full(M, 1e-12))
    g = csr_matrix((np.concatenate(vals) + 1e-12, (np.concatenate(rows), np.concatenate(cols))), shape=(K * M + 2,) * 2)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    dist = dijkstra(g, indices=src)
    return build, time.perf_counter() - t0, float(dist[sink] - (K + 1) * 1e-12 - 1e-12)


def repetition_gap(cases: int) -> dict:
    """Optimality gap of the re-solved repetition rule against brute force on small random cases
    (5 segments, 7 bars, no segment twice within 3 bars, no 2-bar source run twice)."""
    gaps = []
    for seed in range(cases):
        lib = synthetic_library(5, seed)
        rng = np.random.default_rng(seed)
        f = Filler(lib, rng.random(7), np.full(7, 2.0), repeat_window=3, repeat_run=2)
        plan = f.solve({})
        best = brute_force(f, {})
        gaps.append(plan.total_cost / best - 1)
    gaps = np.array(gaps)
    return {"cases": cases, "exact_fraction": round(float(np.mean(gaps < 1e-6)), 3),
            "mean_gap": round(float(gaps.mean()), 4), "max_gap": round(float(gaps.max()), 4)}


def main(quick: bool = False) -> dict:
    out: dict = {"fill": [], "dijkstra_check": None}
    sizes = (500, 2000) if quick else (500, 2000, 10000)
    for M in sizes:
        lib = synthetic_library(M)
        for K in (90, 180):
            rng = np.random.default_rng(K)
            t_setup, filler = timed(lambda: Filler(lib, rng.random(K), np.full(K, 2.0)), repeat=1)
            t_fill, plan = timed(lambda: (filler._runs.clear(), filler.solve({10: 0, K // 2: 1}))[1])
            filler.solve({10: 0, K // 2: 1})
            # moving the pin of bar 10 re-solves bars 0-9 and 11..K/2-1 only
            t_refill, _ = timed(lambda: filler.solve({10: 2, K // 2: 1}), repeat=1)
            row = {"segments": M, "bars": K, "cost_matrices_s": round(t_setup, 4), "fill_s": round(t_fill, 4),
                   "refill_after_one_pin_change_s": round(t_refill, 4)}
            if M == 500 and K == 90:
                # Dijkstra knows no repetition rule beyond consecutive bars: compare with it switched off
                exact = Filler(lib, filler.bar_climax, filler.bar_durations, connect=filler.connect,
                               repeat_window=1, repeat_run=0)
                b, d, cost = explicit_dijkstra(exact)
                free = exact.solve({})
                t_free, _ = timed(lambda: (exact._runs.clear(), exact.solve({}))[1])
                out["dijkstra_check"] = {"segments": M, "bars": K, "dp_s": round(t_free, 4),
                                         "scipy_graph_build_s": round(b, 4), "scipy_dijkstra_s": round(d, 4),
                                         "ratio_dijkstra_over_dp": round(d / t_free, 2),
                                         "dp_cost": free.total_cost, "dijkstra_cost": cost,
                                         "same_cost": bool(np.isclose(free.total_cost, cost, rtol=1e-5))}
            row["keeps_repetition_rule"] = repetition_violation(
                plan.segments, {10, K // 2}, filler._source_order(), filler.repeat_window, filler.repeat_run) is None
            out["fill"].append(row)
            print(json.dumps(row), file=sys.stderr)
        rel = relevance(np.random.default_rng(0).random(90), 5, lib)
        t_search, _ = timed(lambda: search_round(lib, rel, list(range(12)), [3, 7], 2))
        out.setdefault("feedback_round_s", {})[M] = round(t_search, 5)

    out["repetition_rule_gap"] = repetition_gap(cases=4 if quick else 12)
    with tempfile.TemporaryDirectory() as cache:
        os.environ["CHOREO_CACHE"] = cache
        from resources.demo import demo_library_folder
        from core.library import build_library
        folder = demo_library_folder()
        t0 = time.perf_counter()
        build_library(folder)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        build_library(folder)
        out["demo_import_s"] = {"cold": round(cold, 3), "warm": round(time.perf_counter() - t0, 3)}
    return out


if __name__ == "__main__":
    print(json.dumps(main("--quick" in sys.argv), indent=2))
