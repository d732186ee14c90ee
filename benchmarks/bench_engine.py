"""Engine timings, printed as JSON.

    python benchmarks/bench_engine.py [--quick] [--sizes=500,2000,20000]

On synthetic libraries with the structure of real ones (``resources.synthetic_library``:
dances whose bars continue into each other) of 500, 2,000 and 20,000 segments:
the transition graph's build, the fill of 90 and 180 bars with and without the
repetition rule, a re-fill after one pin change, how often the layer bound
needed the exact fall-back, one feedback round, and the peak resident memory so
far (sizes run in increasing order, so each line's peak is its own). Also, when
``../shared/data/bvh`` is there, a library of real motion: the Perfume dances
cut at 24 tempi (mirrored); and last, at 500 segments, scipy's Dijkstra on the
explicit bar-layered graph for the same costs. On the real motion also the studio's
editing: eleven pin changes in turn, each after the idle preparation (``studio_moves``).
Before and after, the machine's pace
(``machine_pace_ms``: one fixed layer row), and the share of CPU time the virtual machine's
host took meanwhile (``stolen_share``): figures from different hours compare only with both.
The fills run as in the studio, which loads the layer steps' compiled loop once it is up
(``core.kernels``; its load time is printed).
"""
from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core import kernels  # noqa: E402
from core.connect import connect_cost_matrix  # noqa: E402
from core.fill import Fill, Filler, brute_force, repetition_violation  # noqa: E402
from core.library import Library, Segment, SegmentFeatures  # noqa: E402
from core.search import relevance, search_round  # noqa: E402
from core.transitions import build_graph  # noqa: E402
from resources.synthetic_library import random_library  # noqa: E402


def peak_rss_mb() -> float:
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def machine_pace_ms(repeat: int = 51) -> float:
    """Milliseconds of one fixed layer row (the least over 256 random joins into each of 2,250
    segments, a real-motion lower-bound row's size and memory pattern), median of ``repeat``.
    This machine's speed drifts by up to 2x from hour to hour; a benchmark prints its pace
    before and after, and runs compare only where their paces (and ``stolen_share``) agree: it
    is no divisor (at one stop the fills slowed by more than it did)."""
    rng = np.random.default_rng(0)
    src = rng.integers(0, 2250, (2250, 256)).astype(np.intp)
    weight = rng.random((2250, 256), dtype=np.float32)
    cost = rng.random(2250, dtype=np.float32)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        np.min(np.take(cost, src) + weight, axis=1)
        times.append(time.perf_counter() - t)
    return round(1e3 * float(np.median(times)), 3)


def cpu_counters() -> list[int] | None:
    """The machine's CPU time counters (``/proc/stat``'s first line, in ticks), None where absent."""
    try:
        with open("/proc/stat") as fh:
            return [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def stolen_share(before: list[int] | None, after: list[int] | None) -> float | None:
    """Of the CPU time used between two ``cpu_counters`` readings, the share the virtual
    machine's host took for others (steal): on this machine 16-25 % in some slow runs (others
    were slow with 3 %, so a low share does not mean a quiet hour)."""
    if before is None or after is None or len(before) < 8:
        return None
    d = [b - a for a, b in zip(before, after)]
    used = d[0] + d[1] + d[2] + d[5] + d[6] + d[7]  # user, nice, system, irq, softirq, steal
    return round(d[7] / used, 3) if used > 0 else None


def timed(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def explicit_dijkstra(filler: Filler) -> tuple[float, float, float]:
    """Seconds to build, seconds to search, and cost of scipy's Dijkstra on the explicit graph:
    source, K layers of M nodes, sink, with the dense C_connect (small libraries only)."""
    K, M = filler.node.shape
    f = filler.lib.features
    edge = filler.beta * connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate).astype(np.float64)
    np.fill_diagonal(edge, np.inf)
    t0 = time.perf_counter()
    node = filler.node.astype(np.float64)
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
        lib = random_library(5, seed, structured=False)
        rng = np.random.default_rng(seed)
        f = Filler(lib, rng.random(7), np.full(7, 2.0), repeat_window=3, repeat_run=2)
        plan = f.solve({})
        best = brute_force(f, {})
        gaps.append(plan.total_cost / best - 1)
    gaps = np.array(gaps)
    return {"cases": cases, "exact_fraction": round(float(np.mean(gaps < 1e-6)), 3),
            "mean_gap": round(float(gaps.mean()), 4), "max_gap": round(float(gaps.max()), 4)}




def feedback_round(lib: Library, bars: int = 5) -> dict:
    """Median seconds of a bar's third feedback round as the studio makes it (the candidates of
    rounds 0 and 1 shown, the first of each liked), over ``bars`` bars: after the studio's idle
    work (the distances of round 1's candidates made while they are looked at), with only
    round 0's kept from round 1, and with nothing kept."""
    bar_rms = np.random.default_rng(0).random(90)
    prepared, in_session, nothing_kept = [], [], []
    for bar in range(bars):
        rel = relevance(bar_rms, bar, lib)
        shown, liked = [], []
        for k in range(2):
            candidates = search_round(lib, rel, shown, liked, k).candidates
            shown, liked = shown + candidates, liked + candidates[:1]
        for times, forget in ((prepared, ()), (in_session, candidates), (nothing_kept, shown)):
            lib.least_shape_distance(candidates)  # the idle work
            for m in forget:
                lib._shape_rows.pop(m, None)
            t0 = time.perf_counter()
            search_round(lib, rel, shown, liked, 2)
            times.append(time.perf_counter() - t0)
    return {"after_idle_work": round(float(np.median(prepared)), 5), "in_session": round(float(np.median(in_session)), 5),
            "nothing_kept": round(float(np.median(nothing_kept)), 5)}


def real_motion_library() -> Library | None:
    """The shared Perfume dances (real capture) cut at 24 tempi from 96 to 142 bpm, mirrored, as one
    library: about 2,250 segments of real poses (None without ../shared/data/bvh)."""
    import shutil
    from core.library import build_library
    src = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh" / "perfume"
    if not src.is_dir():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        for f in sorted(src.glob("*.bvh")):
            shutil.copy(f, Path(tmp) / f.name)
        libs = [build_library(tmp, bpm=float(bpm), mirror=True) for bpm in np.arange(96, 144, 2.0)]
    arrays = {k: np.concatenate([getattr(lib.features, k) for lib in libs])
              for k, v in vars(libs[0].features).items() if isinstance(v, np.ndarray)}
    segments, dances = [], 0
    for i, lib in enumerate(libs):
        segments += [Segment(f"{s.id}@{i}", s.dance + dances, s.bar, s.start, s.stop, s.duration) for s in lib.segments]
        dances += len(lib.dances)
    return Library(None, {}, libs[0].fps, [], segments, SegmentFeatures(sim_scale=libs[0].features.sim_scale, **arrays))


REFILL_RUNS = 3  # the re-fills' figures are medians of this many runs


def cold(filler: Filler) -> Filler:
    """The filler without its solved runs and their tables, kept rows and kept bounds, pinned
    segments' joins and its record of the ends solved before, as a first solve finds it (what it
    has measured of the library's steps it keeps)."""
    for kept in (filler._runs, filler._tables, filler._forward, filler._backward, filler._bounds,
                 filler._pin_edges, filler._ends):
        kept.clear()
    return filler


def fill_figures(lib: Library, bars: tuple[int, ...], label: str) -> list[dict]:
    """Graph build, fills, re-fill and fall-back figures of one library."""
    M = len(lib)
    t_graph, graph = timed(lambda: build_graph(lib.features), repeat=1)
    rows = []
    duration = float(np.median(lib.features.duration))
    for K in bars:
        rng = np.random.default_rng(K)
        climax = rng.random(K)
        free = Filler(lib, climax, np.full(K, duration), graph=graph, repeat_window=1, repeat_run=0)
        t_free, _ = timed(lambda: cold(free).solve({}), repeat=2)
        steps = (free.relaxer, free.reverse_relaxer())  # a run is solved from either end
        layers, open_layers, opened, pairs = (sum(getattr(r, k) for r in steps)
                                              for k in ("layers", "fallback_layers", "fallbacks", "exact_pairs"))
        t_setup, filler = timed(lambda: Filler(lib, climax, np.full(K, duration), graph=graph), repeat=1)
        pins = {10: 0, K // 2: 1}
        t_fill, plan = timed(lambda: cold(filler).solve(pins), repeat=2)
        # moving the pin of bar 10 re-solves bars 0-9 and 11..K/2-1 only; then the same pin moved
        # on, as a user tries moves on one bar (the median of three more); each the median of
        # REFILL_RUNS such sequences, each after a first fill (a re-fill changes what is kept, so
        # it cannot be repeated as it is)

        def refills(f: Filler) -> tuple[float, float, Fill]:
            firsts, laters = [], []
            for _ in range(REFILL_RUNS):
                cold(f).solve(pins)
                first, again = timed(lambda: f.solve({10: 2, K // 2: 1}), repeat=1)
                firsts.append(first)
                laters.append(np.median([timed(lambda: f.solve({10: m, K // 2: 1}), repeat=1)[0] for m in (3, 4, 5)]))
            return float(np.median(firsts)), float(np.median(laters)), again
        t_refill, t_later, again = refills(filler)
        t_free_refill, t_free_later, _ = refills(free)

        def prepared_refill(f: Filler) -> tuple[float, float]:
            """The studio's idle work after a fill (``Filler.prepare``), then the first move of a pin
            (to a segment not pinned before, as the first re-fill above); medians of REFILL_RUNS."""
            runs = []
            for _ in range(REFILL_RUNS):
                cold(f).solve(pins)
                t_prepare, _ = timed(lambda: f.prepare(pins), repeat=1)
                runs.append((t_prepare, timed(lambda: f.solve({10: 6, K // 2: 1}), repeat=1)[0]))
            return tuple(float(t) for t in np.median(runs, axis=0))
        t_prepare, t_prepared = prepared_refill(filler)
        t_free_prepare, t_free_prepared = prepared_refill(free)
        row = {"library": label, "segments": M, "bars": K, "graph_build_s": round(t_graph, 3),
               "graph_edges": free.relaxer.n_edges, "fill_setup_s": round(t_setup, 4),
               "fill_without_rule_s": round(t_free, 4), "fill_with_rule_s": round(t_fill, 4),
               "refill_after_one_pin_change_s": round(t_refill, 4), "refill_same_pin_again_s": round(t_later, 4),
               "refill_without_rule_s": [round(t_free_refill, 4), round(t_free_later, 4)],
               "idle_preparation_s": [round(t_prepare, 4), round(t_free_prepare, 4)],
               "refill_after_idle_preparation_s": [round(t_prepared, 4), round(t_free_prepared, 4)],
               "layers_with_exact_joins": round(open_layers / layers, 3),
               "exact_joins_per_open_step": round(pairs / max(opened, 1), 1),
               "open_share_of_steps": round(opened / layers / M, 4),
               "bars_mended_past_the_search_budget": [plan.mended, again.mended],
               "keeps_repetition_rule": repetition_violation(plan.segments, set(pins), filler._source_order(),
                                                             filler.repeat_window, filler.repeat_run) is None,
               "peak_rss_mb": peak_rss_mb()}
        rows.append(row)
        print(json.dumps(row), file=sys.stderr)
    return rows


# pins of a 90-bar song in turn, as a user edits: the pin of bar 10 moved four times, the other
# moved twice, both replaced by one, that moved, two new pins, one of those moved, all removed
STUDIO_MOVES = [{10: 0, 45: 1}, {10: 2, 45: 1}, {10: 3, 45: 1}, {10: 4, 45: 1}, {10: 5, 45: 1}, {10: 5, 45: 6},
                {10: 5, 45: 7}, {30: 8}, {30: 9}, {30: 9, 60: 10, 75: 11}, {30: 9, 60: 12, 75: 11}, {}]


def studio_moves(lib: Library, bars: int = 90) -> dict:
    """Seconds of each re-fill of STUDIO_MOVES after the first fill, each after the idle preparation
    the studio makes after a generate (``Filler.prepare``), with and without the repetition rule:
    their median and largest, and the plans' costs (the same from one code to another when both
    searches end at the optimum)."""
    graph = build_graph(lib.features)
    climax = np.random.default_rng(bars).random(bars)
    duration = float(np.median(lib.features.duration))
    out = {}
    for name, rule in (("with_rule", {}), ("without_rule", {"repeat_window": 1, "repeat_run": 0})):
        filler = Filler(lib, climax, np.full(bars, duration), graph=graph, **rule)
        seconds, costs = [], []
        for pins in STUDIO_MOVES:
            t, plan = timed(lambda: filler.solve(pins), repeat=1)
            seconds.append(t)
            costs.append(round(plan.total_cost, 4))
            filler.prepare(pins)
        moves = seconds[1:]
        out[name] = {"median_s": round(float(np.median(moves)), 4), "max_s": round(max(moves), 4),
                     "each_s": [round(t, 4) for t in moves], "costs": costs[1:]}
    return out


def targets(out: dict) -> dict:
    """The engine's performance targets (issue 13) against this run's figures at 90 bars: for
    each, the figure, its limit and whether it is under it. A re-fill is read both cold (right
    after a fill, nothing prepared) and as the studio makes it (after its idle preparation)."""
    rows = {(r["library"].split()[0], r["segments"]): r for r in out["fill"] if r["bars"] == 90}
    checks = []
    for (kind, M), r in rows.items():
        if M >= 20000:
            checks += [(f"{kind} {M}: fill without the rule", r["fill_without_rule_s"], 1.0),
                       (f"{kind} {M}: fill with the rule", r["fill_with_rule_s"], 1.0),
                       (f"{kind} {M}: re-fill after one pin change", r["refill_after_one_pin_change_s"], 0.2)]
        elif M >= 2000:
            checks += [(f"{kind} {M}: fill with the rule", r["fill_with_rule_s"], 0.1),
                       (f"{kind} {M}: fill without the rule", r["fill_without_rule_s"], 0.1),
                       (f"{kind} {M}: re-fill after one pin change, cold", r["refill_after_one_pin_change_s"], 0.02),
                       (f"{kind} {M}: re-fill after the idle preparation", r["refill_after_idle_preparation_s"][0],
                        0.02)]
        if kind == "real":
            checks.append((f"{kind} {M}: share of layers with exact joins", r["layers_with_exact_joins"], 0.05))
    for M, rounds in out["feedback_round_s"].items():
        if M >= 20000:
            checks.append((f"synthetic {M}: one feedback round, nothing kept", rounds["nothing_kept"], 0.01))
    checks.append(("peak RSS of the run, MB", out["peak_rss_mb"], 2048))
    return {name: {"value": value, "limit": limit, "met": bool(value < limit)} for name, value, limit in checks}


def main(quick: bool = False, sizes: tuple[int, ...] | None = None) -> dict:
    counters = cpu_counters()
    out: dict = {"machine_pace_ms_before": machine_pace_ms(), "fill": [], "dijkstra_check": None,
                 "feedback_round_s": {}}
    t0 = time.perf_counter()  # the fills as the studio runs them: it loads the compiled loop once it is up
    out["compiled_loop_loaded"] = kernels.wait_until_loaded()
    out["compiled_loop_load_s"] = round(time.perf_counter() - t0, 3)
    sizes = sizes or ((500, 2000) if quick else (500, 2000, 20000))
    for M in sizes:
        lib = random_library(M)
        out["fill"] += fill_figures(lib, (90, 180) if M <= 2000 else (90,), "synthetic")
        out["feedback_round_s"][M] = feedback_round(lib)
    real = real_motion_library()
    if real is not None:
        out["fill"] += fill_figures(real, (90,), "real motion (Perfume, 24 cuts, mirrored)")
        out["studio_moves_after_idle_preparation"] = studio_moves(real)
    out["peak_rss_mb"] = peak_rss_mb()
    out["repetition_rule_gap"] = repetition_gap(cases=4 if quick else 12)
    # last: the explicit graph holds every bar x segment x segment edge (over 1 GB at 500 segments)
    lib = random_library(500)
    rng = np.random.default_rng(90)
    exact = Filler(lib, rng.random(90), np.full(90, 2.0), repeat_window=1, repeat_run=0)
    b, d, cost = explicit_dijkstra(exact)
    t_free, free = timed(lambda: cold(exact).solve({}))
    out["dijkstra_check"] = {"segments": 500, "bars": 90, "dp_s": round(t_free, 4),
                             "scipy_graph_build_s": round(b, 4), "scipy_dijkstra_s": round(d, 4),
                             "dp_cost": free.total_cost, "dijkstra_cost": cost,
                             "same_cost": bool(np.isclose(free.total_cost, cost, rtol=1e-5))}
    with tempfile.TemporaryDirectory() as cache:
        os.environ["CHOREO_CACHE"] = cache
        from resources.demo import demo_library_folder
        from core.library import build_library
        folder = demo_library_folder()
        t0 = time.perf_counter()
        build_library(folder)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        build_library(folder)
        out["demo_import_s"] = {"cold": round(first, 3), "warm": round(time.perf_counter() - t0, 3)}
    out["machine_pace_ms_after"] = machine_pace_ms()
    out["cpu_time_stolen_by_the_host"] = stolen_share(counters, cpu_counters())
    out["targets"] = targets(out)
    return out


if __name__ == "__main__":
    sizes = next((tuple(int(x) for x in a.split("=", 1)[1].split(",")) for a in sys.argv if a.startswith("--sizes=")),
                 None)
    print(json.dumps(main("--quick" in sys.argv, sizes), indent=2))
