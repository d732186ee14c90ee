"""The exact fill with pins (eq. 5-9)."""
from dataclasses import replace

import numpy as np
import pytest

from core.errors import LibraryError
from core.fill import STRETCH_MAX, Filler, brute_force, repetition_violation
from core.library import Library
from core.transitions import graph_from_matrix


def first_segments(lib, n):
    """The library cut down to its first n segments."""
    f = lib.features
    few = replace(f, **{k: v[:n] for k, v in vars(f).items() if isinstance(v, np.ndarray)})
    return Library(lib.skeleton, lib.roles, lib.fps, lib.dances, lib.segments[:n], few)


def small_filler(lib, n_segments=7, n_bars=4, seed=0, beta=0.5, window=1, run=0, connect=None, bounded=None):
    """A filler over the first segments of a library, for brute force (repetition rule off by default);
    ``connect`` sets C_connect by hand."""
    rng = np.random.default_rng(seed)
    few = first_segments(lib, n_segments)
    graph = None if connect is None else graph_from_matrix(connect)
    return Filler(few, rng.random(n_bars), np.full(n_bars, float(np.median(lib.features.duration))), beta=beta,
                  graph=graph, repeat_window=window, repeat_run=run, bounded=bounded)


@pytest.mark.parametrize("bounded", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("pins", [{}, {1: 3}, {0: 2, 3: 2}, {1: 4, 2: 5}])
def test_fill_is_as_cheap_as_brute_force(demo_library, seed, pins, bounded):
    f = small_filler(demo_library, seed=seed, bounded=bounded)
    plan = f.solve(pins)
    assert plan.total_cost == pytest.approx(brute_force(f, pins), rel=1e-5)
    assert all(plan.choices[q].segment == m and plan.choices[q].pinned for q, m in pins.items())


def looping_filler(lib, seed, window, run, bounded=None):
    """A small filler whose cheapest path would loop: segments 0 and 1 join almost for free."""
    rng = np.random.default_rng(seed)
    connect = rng.uniform(0.5, 2.0, (6, 6)).astype(np.float32)
    connect[0, 1] = connect[1, 0] = 0.01
    return small_filler(lib, n_segments=6, n_bars=6, seed=seed, window=window, run=run, connect=connect,
                        bounded=bounded)


@pytest.mark.parametrize("bounded", [False, True])
@pytest.mark.parametrize("seed", range(5))
def test_the_repetition_rule_is_kept_at_the_constrained_optimum(demo_library, seed, bounded):
    from core.fill import repetition_violation
    source = small_filler(demo_library)._source_order()
    loose = looping_filler(demo_library, seed, window=1, run=0).solve({})
    assert repetition_violation(loose.segments, set(), source, 3, 0) is not None  # the rule has work to do
    f = looping_filler(demo_library, seed, window=3, run=0, bounded=bounded)
    plan = f.solve({})
    assert repetition_violation(plan.segments, set(), source, 3, 0) is None
    assert plan.total_cost == pytest.approx(brute_force(f, {}), rel=1e-6)  # the best-first search is exact
    assert plan.mended == 0


@pytest.mark.parametrize("seed", range(5))
def test_a_branch_dearer_than_its_runs_threshold_is_found_exact_under_a_wider_one(demo_library, seed, monkeypatch):
    """With no margin, a bounded run's threshold is its own optimum (when the first lists hold
    it), so every branch of the repetition search is dearer: each is solved again under wider
    thresholds, and the search still ends at the constrained optimum."""
    import core.fill
    from core.fill import RunTables
    monkeypatch.setattr(core.fill, "BOUND_MARGIN", 0.0)
    widened = []
    with_threshold = RunTables.with_threshold
    monkeypatch.setattr(RunTables, "with_threshold", lambda self, t: widened.append(t) or with_threshold(self, t))
    f = looping_filler(demo_library, seed, window=3, run=0, bounded=True)
    assert f.solve({}).total_cost == pytest.approx(brute_force(f, {}), rel=1e-6)
    assert widened


@pytest.mark.parametrize("seed", range(5))
def test_out_of_search_budget_the_breaks_are_mended_where_they_are(demo_library, seed, monkeypatch):
    """With no budget for the best-first search, the unconstrained optimum is mended bar by bar:
    the rule is kept, at a cost no lower than the constrained optimum."""
    import core.fill
    from core.fill import repetition_violation
    monkeypatch.setattr(core.fill, "REPEAT_SEARCH_WORK", 0)
    f = looping_filler(demo_library, seed, window=3, run=0)
    plan = f.solve({})
    assert repetition_violation(plan.segments, set(), f._source_order(), 3, 0) is None
    assert plan.mended > 0 and np.isfinite(plan.total_cost) and plan.total_cost >= brute_force(f, {}) * (1 - 1e-9)


def test_repetition_rule_examples():
    from core.fill import repetition_violation
    source = np.array([[0, b] for b in range(6)] + [[1, 0], [1, 1]])  # dance 0 bars 0-5, dance 1 bars 0-1
    assert repetition_violation(np.array([0, 6, 0]), set(), source, 3, 0) == (2, 0)
    assert repetition_violation(np.array([0, 6, 7, 0]), set(), source, 3, 0) is None
    assert repetition_violation(np.array([0, 6, 0]), {2}, source, 3, 0) == (0, 0)  # the free one moves
    assert repetition_violation(np.array([0, 6, 0]), {0, 2}, source, 3, 0) is None  # the user's choice
    # the run 1-2-3 of dance 0 played twice, far apart
    assert repetition_violation(np.array([1, 2, 3, 6, 7, 1, 2, 3]), set(), source, 1, 3) == (7, 3)
    assert repetition_violation(np.array([1, 2, 3, 6, 7, 1, 2, 4]), set(), source, 1, 3) is None


def first_break_by_scan(segments, pinned, source, window, run):
    """The rule's first break, found by scanning the bars in order (the rule as stated): the
    earliest bar whose segment was played fewer than ``window`` bars before, else the earliest
    end of a run of ``run`` consecutive source bars played before (and ended by then), each
    only where one of its bars is free; every free (bar, segment) choice that would mend it."""
    last = {}
    for q, m in enumerate(segments):
        p = last.get(int(m))
        if p is not None and q - p < window and [j for j in (q, p) if j not in pinned]:
            return [(j, int(m)) for j in (q, p) if j not in pinned]
        last[int(m)] = q
    seen = {}
    for q in range(run - 1, len(segments) if run >= 2 else 0):
        bars = range(q - run + 1, q + 1)
        if not all(tuple(source[segments[j + 1]]) == (source[segments[j]][0], source[segments[j]][1] + 1)
                   for j in bars[:-1]):
            continue
        first = seen.setdefault(tuple(int(segments[j]) for j in bars), q)
        twice = list(range(q, q - run, -1)) + list(range(first, first - run, -1))
        if first <= q - run and [j for j in twice if j not in pinned]:
            return [(j, int(segments[j])) for j in twice if j not in pinned]
    return None


def test_the_first_break_of_the_rule_is_the_one_a_scan_of_the_bars_finds():
    """On random dances over a small library (so that repeats are common), with random pins,
    windows and run lengths: the first break and its choices are those of the scan."""
    rng = np.random.default_rng(4)
    source = np.array([[d, b] for d in range(3) for b in range(4)])  # 3 dances of 4 bars
    found = 0
    for case in range(3000):
        K = int(rng.integers(1, 24))
        segments = rng.integers(0, 12, K) if case % 2 else np.minimum(np.arange(K) % 5 + rng.integers(0, 2), 11)
        pinned = set(np.flatnonzero(rng.random(K) < 0.2).tolist())
        window, run = int(rng.integers(0, 5)), int(rng.integers(0, 4))
        expected = first_break_by_scan(segments, pinned, source, window, run)
        assert repetition_violation(segments, pinned, source, window, run, every_choice=True) == expected
        assert repetition_violation(segments, pinned, source, window, run) == (expected and expected[0])
        found += expected is not None
    assert 500 < found < 2500  # both kinds of case were met


def test_a_run_through_a_bar_played_again_elsewhere_is_found_at_that_bar():
    from core.fill import repeats_a_run_at
    source = np.array([[0, b] for b in range(6)] + [[1, 0], [1, 1]])
    dance = np.array([1, 2, 3, 6, 7, 1, 2, 3])
    assert repeats_a_run_at(dance, 0, source, 3) and repeats_a_run_at(dance, 7, source, 3)
    assert not repeats_a_run_at(dance, 3, source, 3) and not repeats_a_run_at(dance, 4, source, 3)
    assert not repeats_a_run_at(np.array([1, 2, 3, 6, 7, 1, 2, 4]), 7, source, 3)
    assert not repeats_a_run_at(np.array([1, 2, 3, 2, 3]), 2, source, 3)  # 1-2-3 and 2-3 overlap, not twice


@pytest.mark.parametrize("q, sorted_first", [(0, 1024), (6, 1024), (11, 1024), (6, 70), (11, 1)])
def test_a_mended_bar_tries_the_segments_between_its_neighbours_cheapest_first(q, sorted_first, monkeypatch):
    """Exact joins only in order of their bound (short lists, so the floors matter), yet the
    same order and costs as every join computed; also where the candidates pass the bounds
    sorted first (``sorted_first`` of the 300)."""
    monkeypatch.setattr("core.fill.MEND_SORTED", sorted_first)
    from core.connect import connect_cost_matrix
    from core.fill import MEND_CANDIDATES
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib = random_library(300, seed=12)
    rng = np.random.default_rng(q)
    f = Filler(lib, rng.random(12), np.full(12, 2.0), graph=build_graph(lib.features, k=4, deep=8))
    segments = rng.choice(300, 12, replace=False)
    banned = [int(segments[q]), 7]
    fe = lib.features
    C = connect_cost_matrix(fe.exit_dir, fe.exit_rate, fe.entry_dir, fe.entry_rate).astype(float)
    np.fill_diagonal(C, np.inf)
    direct = f.node[q].astype(float)
    direct += f.beta * C[segments[q - 1]] if q > 0 else 0
    direct += f.beta * C[:, segments[q + 1]] if q < 11 else 0
    direct[banned] = np.inf
    tried = list(f._cheapest_between(segments, q, banned))
    assert [b for b, _ in tried] == list(np.argsort(direct)[:MEND_CANDIDATES])
    np.testing.assert_allclose([c for _, c in tried], np.sort(direct)[:MEND_CANDIDATES], rtol=1e-5)


@pytest.mark.parametrize("n", [1, 5, 40, 199, 200, 500])
def test_the_start_of_an_order_is_the_stable_sorts_start(n):
    """Ties (a value repeated across the cut) and infinities keep the stable sort's order."""
    from core.fill import ascending_start
    rng = np.random.default_rng(n)
    values = rng.integers(0, 30, 200).astype(float)
    values[rng.random(200) < 0.2] = np.inf
    start = ascending_start(values, n)
    full = np.argsort(values, kind="stable")
    assert len(start) >= min(n, 200)
    assert list(start) == list(full[:len(start)])
    assert np.all(values[full[len(start):]] > values[start[-1]])


def test_total_cost_is_the_sum_of_the_reported_terms(demo_library):
    f = small_filler(demo_library)
    plan = f.solve({})
    terms = sum(f.beta * p.connect + (1 - f.beta) * p.music + f.stretch_weight * p.stretch for p in plan.choices)
    assert plan.total_cost == pytest.approx(terms)


def test_no_segment_fills_two_consecutive_bars(demo_library, demo_song_path):
    from core.music.analysis import analyze_song
    song = analyze_song(demo_song_path)
    bars = song.grid.bars
    f = Filler(demo_library, song.bar_climax, bars[:, 1] - bars[:, 0])
    seg = f.solve({}).segments
    assert len(seg) == song.n_bars and np.all(seg[1:] != seg[:-1])


def test_changing_one_pin_resolves_only_the_runs_beside_it(demo_library):
    K = 12
    f = Filler(demo_library, np.linspace(0, 1, K), np.full(K, float(np.median(demo_library.features.duration))))
    f.solve({3: 0, 7: 1})
    solved = set(f._runs)
    f.solve({3: 0, 7: 2})
    new = set(f._runs) - solved
    assert {(a, b) for a, b, *_ in new} == {(4, 7), (8, 12)}


def test_a_new_pin_inside_a_solved_run_needs_no_layer_step_and_finds_the_fresh_optimum():
    """Rows from a run's first bar depend only on what precedes it, rows from its last only on what
    follows: after both halves of a run are known, a pin inside it splits it into two runs, one
    solved by the kept forward rows, the other by the kept backward rows."""
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib = random_library(300, seed=4)
    graph = build_graph(lib.features, k=8, deep=16)
    rng = np.random.default_rng(5)
    climax, durations = rng.random(16), np.full(16, 2.0)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    f.solve({})
    f._new_tables(0, 16, None, None, {}).extended(f, 0, 15)  # both halves of the only run
    steps = f.relaxer.layers + f.reverse_relaxer().layers
    plan = f.solve({6: 17})
    assert f.relaxer.layers + f.reverse_relaxer().layers == steps
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0).solve({6: 17})
    assert plan.total_cost == pytest.approx(fresh.total_cost, rel=1e-6)
    assert np.array_equal(plan.segments, fresh.segments)


def test_a_library_without_segments_near_the_tempo_is_too_small(demo_library):
    too_long = np.full(4, demo_library.features.duration.max() * STRETCH_MAX * 1.5)
    with pytest.raises(LibraryError, match="too small"):
        Filler(demo_library, np.zeros(4), too_long)


def test_segments_outside_the_stretch_range_fill_no_free_bar_but_may_be_pinned(demo_library):
    K = 6
    d = demo_library.features.duration
    bar = 2.0 * float(np.percentile(d, 30))  # segments shorter than half a bar cannot fill it
    f = Filler(demo_library, np.zeros(K), np.full(K, bar))
    short = np.flatnonzero(bar / d > 2.0)
    assert len(short) > 10 and (~f.fits[0]).sum() == len(short)
    plan = f.solve({2: int(short[0])})
    assert all(0.5 <= c.stretch_factor <= 2.0 for q, c in enumerate(plan.choices) if q != 2)
    assert plan.choices[2].segment == short[0] and plan.choices[2].stretch_factor > 2.0
    assert np.isfinite(plan.total_cost)


def test_music_cost_is_equation_7(demo_library):
    climax = np.array([0.1, 0.9, 0.5])
    f = Filler(demo_library, climax, np.full(3, float(np.median(demo_library.features.duration))))
    plan = f.solve({})
    for q, c in enumerate(plan.choices):
        assert c.music == pytest.approx(abs(climax[q] - demo_library.features.climax[c.segment]))
    m = 33
    assert f.music[1, m] == pytest.approx(abs(0.9 - demo_library.features.climax[m]))


@pytest.mark.parametrize("bounded", [False, True])
def test_a_branch_of_the_repetition_search_is_the_run_solved_again_with_its_ban(bounded):
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib = random_library(200, seed=11)
    rng = np.random.default_rng(12)
    f = Filler(lib, rng.random(12), np.full(12, 2.0), graph=build_graph(lib.features, k=6, deep=12), bounded=bounded)
    path, _ = f._solve_run(0, 7, None, 3, {})
    tables = f._new_tables(0, 7, None, 3, {}).extended(f, 0, 6)
    for q in (0, 3, 6):
        branch = tables.best_avoiding(f, q, path[q])
        again, cost = f._solve_run(0, 7, None, 3, {q: {path[q]}})
        assert branch[q] != path[q]
        segments = np.r_[branch, 3, np.zeros(4, int)]
        expected = np.r_[again, 3, np.zeros(4, int)]
        assert f.plan_of(segments).total_cost == pytest.approx(f.plan_of(expected).total_cost, rel=1e-6)


def flat_joins(M, K, seed):
    """A library whose joins all cost about the same (1 to 1.01 of one another, as real capture's
    nearly do) and a song for it: (library, climax [K], bar durations [K], join costs [M, M],
    their transition graph with short lists)."""
    from resources.synthetic_library import random_library
    lib = random_library(M, seed=seed)
    rng = np.random.default_rng(seed + 1)
    climax, durations = rng.random(K), np.full(K, 2.0)
    flat = (1 + 0.01 * rng.random((M, M))).astype(np.float32)
    return lib, climax, durations, flat, graph_from_matrix(flat, k=4, deep=8)


def lower_rows(filler):
    """The lower-bound rows the filler's layer steps have made, both ways."""
    return filler.relaxer.lower_rows + filler.reverse_relaxer().lower_rows


def dense_optimum(node, joins, beta=0.5):
    """The dense programme's least cost over the node rows [K, M] with joins beta ``joins``."""
    from core.fill import layered_shortest_path
    W = (beta * joins).astype(np.float32)
    np.fill_diagonal(W, np.inf)
    return layered_shortest_path(list(node), [W] * (len(node) - 1))[1]


def test_a_prepared_filler_moves_a_pin_with_no_lower_bound_row():
    """Both pins new at the first solve: the run between them is bounded toward the first, so
    moving that one leaves no bounds kept for the run (an unprepared twin makes a chain of
    lower-bound rows). After ``prepare`` every run has its bounds from both ends kept: the move
    makes no lower-bound row and finds a fresh exact filler's cost."""
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    pins, moved, moved_to = {6: 40, 13: 90}, 6, 41
    fillers = [Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0) for _ in range(2)]
    for f in fillers:
        f.solve(pins)
        assert f.bounds_pay()
    prepared, unprepared = fillers
    assert prepared.prepare(pins)
    rows = [lower_rows(f) for f in fillers]
    plans = [f.solve({**pins, moved: moved_to}) for f in fillers]
    assert lower_rows(prepared) == rows[0] and lower_rows(unprepared) > rows[1]
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    expected = fresh.solve({**pins, moved: moved_to}).total_cost
    assert plans[0].total_cost == pytest.approx(expected, rel=1e-6)


def layer_steps(filler):
    """The layer steps the filler has taken, both ways."""
    return filler.relaxer.layers + filler.reverse_relaxer().layers


@pytest.mark.parametrize("change", [{6: 41}, {10: 7}], ids=["moved pin", "new pin inside a run"])
def test_a_prepared_filler_changes_a_pin_with_no_layer_step(change):
    """``prepare`` makes each run's exact rows from both ends: after it, moving a pin or pinning
    a bar inside a run finds every new run's rows from its other end kept, so the re-fill takes
    no layer step (an unprepared twin takes some) and costs what a fresh exact filler finds."""
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    pins = {6: 40, 13: 90}
    fillers = [Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0) for _ in range(2)]
    for f in fillers:
        f.solve(pins)
    prepared, unprepared = fillers
    assert prepared.prepare(pins)
    steps = [layer_steps(f) for f in fillers]
    plans = [f.solve({**pins, **change}) for f in fillers]
    assert layer_steps(prepared) == steps[0] and layer_steps(unprepared) > steps[1]
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    assert plans[0].total_cost == pytest.approx(fresh.solve({**pins, **change}).total_cost, rel=1e-6)


def test_a_filler_prepared_before_any_solve_solves_its_pins_first():
    """A plan restored from a file leaves its filler unsolved: preparing it solves the pins (the
    next generate with them takes no layer step) and then keeps the bounds and rows of both ends,
    so a moved pin takes no layer step either, at a fresh exact filler's cost."""
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    pins = {6: 40, 13: 90}
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    assert f.prepare(pins) and f.bounds_pay()
    steps = layer_steps(f)
    again, moved = f.solve(pins), f.solve({**pins, 6: 41})
    assert layer_steps(f) == steps
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    assert again.total_cost == pytest.approx(fresh.solve(pins).total_cost, rel=1e-6)
    assert moved.total_cost == pytest.approx(fresh.solve({**pins, 6: 41}).total_cost, rel=1e-6)


def test_a_filler_asked_to_stop_before_it_solved_prepares_nothing():
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    assert not f.prepare({6: 40}, should_stop=lambda: True)
    assert layer_steps(f) == 0


def kept_rows(filler):
    return sum(len(rows) for store in (filler._forward, filler._backward) for rows in store.values())


@pytest.mark.parametrize("limit, steps, kept", [("PREPARE_WORK", 1, 1), ("PREPARE_ROW_JOIN_WORK", 4, 0)])
def test_preparing_makes_exact_rows_only_within_its_work(monkeypatch, limit, steps, kept):
    """With no work to spend on exact rows the preparation stops after the first (PREPARE_WORK:
    it spent the work), or each of the two runs' four ends gives up its first row
    (PREPARE_ROW_JOIN_WORK: its exact joins would pass it); the fill that follows is as exact."""
    import core.fill as fill
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    f.solve({6: 40})
    monkeypatch.setattr(fill, limit, 0.0)
    before, rows = layer_steps(f), kept_rows(f)
    assert not f.prepare({6: 40})
    assert layer_steps(f) == before + steps and kept_rows(f) == rows + kept
    assert f.solve({6: 41}).total_cost == pytest.approx(
        Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0,
               bounded=False).solve({6: 41}).total_cost, rel=1e-6)


def test_tables_bounded_where_the_other_ends_exact_rows_reach_take_the_known_optimums_margin():
    """A ban inside a prepared run: the rows after it are bounded, and the exact rows from the
    run's other end reach the ban, so the optimum under it is known: the threshold is that
    optimum (an exact filler's) plus KNOWN_BOUND_MARGIN of it, and the optimum is found under it."""
    from core.fill import KNOWN_BOUND_MARGIN
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    f.solve({6: 40})
    assert f.prepare({6: 40})
    tables = f._new_tables(7, 20, 40, None, {}).with_bans([(12, 3)])
    tables.extended(f, 19, 19)
    exact = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    optimum = exact._solve_run(7, 20, 40, None, {12: {3}})[1]
    assert tables.bounded and tables.threshold == pytest.approx(optimum * (1 + KNOWN_BOUND_MARGIN), rel=1e-6)
    assert float(tables.through(19).min()) == pytest.approx(optimum, rel=1e-6)


def test_widened_tables_keep_the_rows_made_before_the_bounding():
    """Bounded tables under a wider threshold start from their exact rows (those kept from the
    run's ends), not from the run's first rows."""
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    f.solve({6: 40})
    assert f.prepare({6: 40})
    tables = f._new_tables(7, 20, 40, None, {5: {1}}).with_bans([(12, 3)])
    exact = len(tables.arrive)
    assert exact == 6  # the kept exact rows up to the ban
    bounded = tables.extended(f, 19, 19)
    assert bounded.bounded
    steps = layer_steps(f)
    wide = bounded.with_threshold(bounded.threshold * 1.5)
    assert len(wide.arrive) == exact and layer_steps(f) == steps
    full = bounded.with_threshold(np.inf).extended(f, 19, 19)
    assert float(full.through(19).min()) == pytest.approx(float(bounded.through(19).min()), rel=1e-6)


@pytest.mark.parametrize("change", ["moved", "removed"])
def test_a_prepared_filler_on_real_capture_changes_a_pin_at_the_dense_programmes_cost(tmp_path, shared_bvh_dir, loops,
                                                                                       change):
    """The Perfume captures (mirrored: joins all about as good, so the filler bounds its runs):
    after ``prepare`` a moved pin makes no lower-bound row and takes no layer step, a removed one
    makes no lower-bound row, and the fill costs what the dense programme finds with the pins,
    with the compiled loops or without."""
    import shutil
    from core.connect import connect_cost_matrix
    from core.library import build_library
    from core.transitions import build_graph
    for path in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        shutil.copy(path, tmp_path / path.name)
    lib = build_library(tmp_path, bpm=128.0, mirror=True)
    K = 24
    climax, d = np.random.default_rng(9).random(K), float(np.median(lib.features.duration))
    f = Filler(lib, climax, np.full(K, d), graph=build_graph(lib.features, k=4, deep=8), repeat_window=1,
               repeat_run=0)
    fitting = np.flatnonzero(np.isfinite(f.node[6]) & np.isfinite(f.node[15]))
    pins = {6: int(fitting[0]), 15: int(fitting[1])}
    changed = {**pins, 6: int(fitting[2])} if change == "moved" else {15: pins[15]}
    f.solve(pins)
    assert f.bounds_pay() and f.prepare(pins)
    rows, steps = lower_rows(f), layer_steps(f)
    plan = f.solve(changed)
    assert lower_rows(f) == rows and (change == "removed" or layer_steps(f) == steps)
    node = f.node.copy()
    for q, m in changed.items():
        node[q] = np.where(np.arange(len(lib)) == m, node[q, m], np.inf)
    joins = connect_cost_matrix(lib.features.exit_dir, lib.features.exit_rate, lib.features.entry_dir,
                                lib.features.entry_rate)
    assert plan.total_cost == pytest.approx(dense_optimum(node, joins), rel=1e-5)


def test_preparing_stops_between_rows_when_asked():
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    f.solve({6: 40})
    rows, asked = lower_rows(f), []
    assert not f.prepare({6: 40}, should_stop=lambda: asked.append(1) or len(asked) > 3)
    assert lower_rows(f) == rows + 3


def test_runs_are_bounded_where_exact_joins_would_take_most_of_the_work():
    """Joins all about as good as one another (as in real libraries): the lists prove little, so
    the filler bounds its runs, computes far fewer exact joins, and finds the same optimum as the
    dense programme. Sharp joins: it keeps exact rows."""
    from core.connect import connect_cost_matrix
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=1)
    runs = {b: Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=b)
            for b in (None, False)}
    plans = {b: f.solve({}) for b, f in runs.items()}
    assert runs[None].bounds_pay()
    assert runs[None].relaxer.exact_pairs < 0.5 * runs[False].relaxer.exact_pairs
    assert plans[None].total_cost == pytest.approx(dense_optimum(runs[None].node, flat), rel=1e-5)
    f = lib.features
    sharp = graph_from_matrix(connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate), k=32)
    exact = Filler(lib, climax, durations, graph=sharp, repeat_window=1, repeat_run=0)
    exact.solve({})
    assert not exact.bounds_pay()


def test_tables_bounded_where_exact_rows_from_both_ends_already_meet_stay_exact():
    """Exact rows forward through bar 6 and backward through bar 5, then bounded: the optimum
    through bar 6 is known, so the threshold is that optimum (plus KNOWN_BOUND_MARGIN of it) and
    later bars keep it."""
    from core.fill import KNOWN_BOUND_MARGIN
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib = random_library(200, seed=13)
    rng = np.random.default_rng(14)
    climax, graph = rng.random(10), build_graph(lib.features, k=4, deep=8)
    best = Filler(lib, climax, np.full(10, 2.0), graph=graph, repeat_window=1, repeat_run=0,
                  bounded=False)._solve_run(0, 10, None, None)[1]
    f = Filler(lib, climax, np.full(10, 2.0), graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    tables = f._new_tables(0, 10, None, None, {}).extended(f, 5, 6)
    f.bounded = True
    tables.extended(f, 8, 8)
    assert tables.bounded and tables.threshold == pytest.approx(best * (1 + KNOWN_BOUND_MARGIN), rel=1e-6)
    assert float(tables.through(8).min()) == pytest.approx(best, rel=1e-6)


def test_the_bounding_decision_counts_no_first_step_from_a_runs_end():
    """From a run's end with no pin, a step's costs are the node costs alone, about equal for
    every library: such a step says nothing about whether bounding pays."""
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib = random_library(200, seed=15)
    f = Filler(lib, np.random.default_rng(16).random(6), np.full(6, 2.0), graph=build_graph(lib.features, k=4, deep=8),
               repeat_window=1, repeat_run=0, bounded=None)
    f._new_tables(0, 6, None, None, {}).extended(f, 5, 1)  # forward: bar 0 to 1 only
    f._new_tables(0, 6, None, None, {}).extended(f, 4, 0)  # backward: bar 5 to 4 only
    assert f._tally[0] == 0 and f.relaxer.layers + f.reverse_relaxer().layers == 2
    f._new_tables(0, 6, None, None, {}).extended(f, 5, 2)  # forward on from the kept rows: 1 to 2 counts
    assert f._tally[0] == 1 and f.relaxer.layers == 2


def test_a_library_that_needs_bounding_skips_the_exact_first_step_from_a_runs_end():
    """Joins all about as good as one another: the first step's deferral is checked on the step
    after it, and the run is bounded from its first bar, so the whole fill computes fewer exact
    joins than that first step alone would, and still the dense programme's optimum."""
    K = 20
    lib, climax, durations, flat, graph = flat_joins(300, K, seed=1)
    exact = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    exact._new_tables(0, K, None, None, {}).extended(exact, K - 1, 1)  # the first step only
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=None)
    plan = f.solve({})
    assert f.bounded and f.relaxer.exact_pairs + f.reverse_relaxer().exact_pairs < exact.relaxer.exact_pairs
    assert plan.total_cost == pytest.approx(dense_optimum(f.node, flat), rel=1e-5)


def test_a_new_pin_reuses_the_bounds_kept_from_the_end_its_run_keeps():
    """Bounded runs keep the bound rows made from each end's own row: after a new pin on bar 5, the
    run from it to the song's end is bounded with the rows the first fill made from that end, so
    only the new run of bars 0-4 makes lower-bound rows, where a fresh filler makes them for both
    runs; the optimum is the same, the dense programme's."""
    M, K = 300, 24
    lib, climax, durations, flat, graph = flat_joins(M, K, seed=3)
    session = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=True)
    session.solve({})
    made = lower_rows(session)
    plan = session.solve({5: 7})
    refill = lower_rows(session) - made
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=True)
    fresh_plan = fresh.solve({5: 7})
    assert refill <= 4 < 4 + (K - 7) <= lower_rows(fresh)  # a run of n bars bounded from one end: n - 1 rows
    assert plan.total_cost == pytest.approx(fresh_plan.total_cost, rel=1e-6)
    node = session.node.copy()
    node[5, np.arange(M) != 7] = np.inf  # the pin
    assert plan.total_cost == pytest.approx(dense_optimum(node, flat), rel=1e-5)


def test_a_pin_changed_again_finds_its_runs_bounds_kept_from_the_pins_beside_it():
    """A user trying moves on one bar: the run between that pin and the next is bounded from the
    pin kept through earlier solves, so the second change of the same pin makes no lower-bound
    row at all; the optimum is a fresh filler's."""
    lib, climax, durations, flat, graph = flat_joins(300, 24, seed=3)
    session = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=True)
    for m in (7, 8, 9):
        made = lower_rows(session)
        plan = session.solve({5: m, 15: 3})
    assert lower_rows(session) == made
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=True)
    assert plan.total_cost == pytest.approx(fresh.solve({5: 9, 15: 3}).total_cost, rel=1e-6)


def test_tables_under_another_threshold_read_the_lower_rows_kept_from_their_runs_end():
    """The lower rows made from a run's end (its own row) hold under any threshold and ban: tables
    of that run bounded under a wider threshold (as the repetition search makes them) keep theirs
    for the filler, and later tables read them and step none again; banned tables keep none."""
    K = 24
    lib, climax, durations, flat, graph = flat_joins(300, K, seed=3)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=True)
    best = dense_optimum(f.node, flat)
    made = [0]

    def widened(banned):
        made[0] = lower_rows(f)
        tables = f._new_tables(0, K, None, None, banned).with_threshold(best + 0.01 * abs(best))
        return float(tables.extended(f, K - 1, K - 1).through(K - 1).min())

    def stepped():
        return lower_rows(f) > made[0]

    kept = f._new_tables(0, K, None, None, {}).kept_bounds[1].lower  # from the song's end
    node = f.node.copy()
    node[3, 5] = np.inf
    assert widened({3: {5}}) == pytest.approx(dense_optimum(node, flat), rel=1e-5)
    assert stepped() and not kept
    assert widened({}) == pytest.approx(best, rel=1e-5)
    assert stepped() and len(kept) == K - 2  # the rest after bars 1 to K - 2: the first step needs bar 1
    assert widened({}) == pytest.approx(best, rel=1e-5)
    assert not stepped()


@pytest.mark.parametrize("bounded_toward", ["start", "end"])
def test_widened_tables_take_rows_on_where_the_bounds_from_the_other_end_reach(bounded_toward):
    """Tables bounded from one end, widened: the rows of a middle bar need rows from both ends,
    and where the lower bounds from one end reach, the rows from the other are taken on to the
    bar instead of computing lower-bound rows. The run's cost through that bar is the exact
    tables' wherever it is under the threshold, and above it elsewhere."""
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib, K = random_library(150, seed=5), 12
    graph = build_graph(lib.features, k=3, deep=6)
    climax, durations = np.random.default_rng(6).random(K), np.full(K, 2.0)
    f, exact = (Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=b)
                for b in (True, False))
    tables = f._new_tables(0, K, None, 5, {})
    bar = 0 if bounded_toward == "start" else K - 1  # the rows run toward that bar
    tables.extended(f, bar, bar)
    best = float(tables.through(bar).min())
    made = lower_rows(f)
    wide = tables.with_threshold(best * 1.2).extended(f, 6, 6)
    reference = exact._new_tables(0, K, None, 5, {}).extended(exact, 6, 6).through(6)
    under = reference <= wide.threshold
    assert under.sum() > 1 and lower_rows(f) == made
    np.testing.assert_allclose(wide.through(6)[under], reference[under], rtol=1e-6)
    assert (wide.through(6)[~under] > wide.threshold).all()


@pytest.mark.parametrize("seed", range(4))
def test_bounded_runs_with_widened_thresholds_keep_the_exact_constrained_optimum(seed, monkeypatch):
    """Short lists (their lower bounds far from exact), no margin: the repetition search's
    branches are solved again under wider thresholds, backward and forward, and end where
    the exact tables do (those are checked against brute force above)."""
    import core.fill
    from core.fill import RunTables
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    monkeypatch.setattr(core.fill, "BOUND_MARGIN", 0.0)
    widened = []
    with_threshold = RunTables.with_threshold
    monkeypatch.setattr(RunTables, "with_threshold", lambda self, t: widened.append(t) or with_threshold(self, t))
    lib = random_library(150, seed=seed)
    rng = np.random.default_rng(seed)
    graph, K = build_graph(lib.features, k=3, deep=6), 14
    climax = rng.random(K)
    plans = [Filler(lib, climax, np.full(K, 2.0), graph=graph, bounded=b, repeat_window=4, repeat_run=2).solve({3: 5})
             for b in (True, False)]
    assert widened and plans[0].mended == plans[1].mended == 0
    assert plans[0].total_cost == pytest.approx(plans[1].total_cost, rel=1e-6)


def branching_filler(seed, K=14):
    """A bounded filler with short lists and short dances, whose unconstrained optimum breaks the
    repetition rule (for these seeds)."""
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    lib = random_library(150, seed=seed, bars_per_dance=4)
    return Filler(lib, np.random.default_rng(seed).random(K), np.full(K, 2.0), graph=build_graph(lib.features, k=3, deep=6),
                  bounded=True, repeat_window=4, repeat_run=2)


def test_a_branch_dearer_than_its_runs_threshold_is_priced_only_when_it_is_the_cheapest(monkeypatch):
    """No margin: every branch is dearer than its run's threshold, so it waits in the search as a
    lower bound. Only those the search reaches are priced under wider thresholds, and the plan is
    the one exact tables give (no budget limit: both searches end at the constrained optimum)."""
    import core.fill
    from core.fill import RunTables
    monkeypatch.setattr(core.fill, "BOUND_MARGIN", 0.0)
    monkeypatch.setattr(core.fill, "REPEAT_SEARCH_WORK", 1e12)
    dearer, priced = set(), set()  # (bar, segment) of branches dearer than the threshold, and of those priced
    through_avoiding, exact_avoiding = RunTables.through_avoiding, RunTables.exact_avoiding

    def costing(self, bar, segment):
        best, branch = through_avoiding(self, bar, segment)
        if self.bounded and branch > self.threshold:
            dearer.add((bar, segment))
        return best, branch

    def pricing(self, filler, bar, segment, *args):
        if self.bounded and through_avoiding(self, bar, segment)[1] > self.threshold:
            priced.add((bar, segment))
        return exact_avoiding(self, filler, bar, segment, *args)
    monkeypatch.setattr(RunTables, "through_avoiding", costing)
    monkeypatch.setattr(RunTables, "exact_avoiding", pricing)
    plan = branching_filler(0, K=30).solve({3: 5})
    monkeypatch.setattr(core.fill, "BOUND_MARGIN", 1e-4)
    f = branching_filler(0, K=30)
    f.bounded = False
    assert plan.total_cost == pytest.approx(f.solve({3: 5}).total_cost, rel=1e-6) and plan.mended == 0
    assert priced and priced < dearer


def test_branches_with_the_same_bans_in_a_run_share_its_tables_across_solves(monkeypatch):
    """The tables of a run under one set of bans are kept while the run stays: the same search
    again (one that ends at the constrained optimum, branching below its first branches) takes no
    layer step and ends at the same plan."""
    import core.fill
    monkeypatch.setattr(core.fill, "REPEAT_SEARCH_WORK", 1e12)
    f = branching_filler(0, K=30)
    loose = Filler(f.lib, f.bar_climax, f.bar_durations, graph=f.graph, repeat_window=1, repeat_run=0).solve({3: 5})
    assert repetition_violation(loose.segments, {3}, f._source_order(), 4, 2) is not None  # the search branches
    plan = f.solve({3: 5})
    assert plan.mended == 0
    layers = f.relaxer.layers + f.reverse_relaxer().layers
    again = f.solve({3: 5})
    assert f.relaxer.layers + f.reverse_relaxer().layers == layers
    assert list(again.segments) == list(plan.segments)


def test_a_search_steps_back_once_per_row_and_segment_and_finds_the_same_plan(monkeypatch):
    """Branches that share a run's rows walk the same paths back: each step back along a row is
    taken once in a solve (the steps of a twin filler that takes every one repeat some), and the
    plan is the twin's."""
    import core.fill
    from core.transitions import LayerRelaxer
    monkeypatch.setattr(core.fill, "REPEAT_SEARCH_WORK", 1e12)
    steps, predecessor = [], LayerRelaxer.predecessor
    monkeypatch.setattr(LayerRelaxer, "predecessor",
                        lambda self, row, node, b, best: steps.append((id(self), id(row), id(node), b))
                        or predecessor(self, row, node, b, best))
    remembering, twin = branching_filler(0, K=30), branching_filler(0, K=30)
    monkeypatch.setattr(twin, "predecessor", lambda step, row, node, b, best: step.predecessor(row, node, b, best))
    plans, taken = [], []
    for f in (twin, remembering):
        steps.clear()
        plans.append(f.solve({3: 5}))
        taken.append(list(steps))
    assert len(taken[1]) == len(set(taken[1])) and len(taken[0]) > len(taken[1])
    assert list(plans[0].segments) == list(plans[1].segments) and plans[1].mended == 0


def test_the_tables_kept_under_bans_stay_within_the_kept_rows_budget(monkeypatch):
    """After a solve the filler keeps the search's tables under bans only up to KEPT_ROWS_BYTES
    of rows (the most recent), and every run's tables as solved."""
    import core.fill
    monkeypatch.setattr(core.fill, "REPEAT_SEARCH_WORK", 1e12)
    f = branching_filler(0, K=30)
    f.solve({3: 5})
    banned = [t for key, t in f._tables.items() if key[1]]
    rows = sum(len(t.arrive) + len(t.leave) for t in banned)
    assert len(banned) > 2
    monkeypatch.setattr(core.fill, "KEPT_ROWS_BYTES", 4 * f.node.shape[1] * (rows // 2))
    f.solve({3: 5})
    kept = [t for key, t in f._tables.items() if key[1]]
    assert 0 < sum(len(t.arrive) + len(t.leave) for t in kept) <= rows // 2
    assert all(any(key == (run, frozenset()) for key in f._tables) for run in f._free_runs({3: 5}))


@pytest.mark.parametrize("direction", [1, -1])
def test_a_bounded_runs_ranked_path_is_costed_as_the_dance_plays_it(direction, monkeypatch):
    """The path the lower bounds rank cheapest walks from the bounded bar toward the run's other end,
    against the bound rows: its joins are the dance's in bar order (C_connect is not symmetric), so
    its cost is that of a real fill, an upper bound on the optimum."""
    import core.fill as fill
    from core.transitions import build_graph
    from resources.synthetic_library import random_library
    K = 8
    lib = random_library(200, seed=17)
    f = Filler(lib, np.random.default_rng(18).random(K), np.full(K, 2.0), graph=build_graph(lib.features, k=4, deep=8),
               repeat_window=1, repeat_run=0, bounded=True)
    walks = []
    ranked = fill.ranked_path_cost
    monkeypatch.setattr(fill, "ranked_path_cost", lambda *a: walks.append(ranked(*a)) or walks[-1])
    f._new_tables(0, K, None, None, {})._bound(f, 0 if direction > 0 else K - 1, direction)
    (cost, path), = walks
    in_bar_order = path if direction > 0 else path[::-1]
    assert len(path) == K
    assert cost == pytest.approx(f.plan_of(in_bar_order).total_cost, rel=1e-6)


@pytest.mark.parametrize("pins, removed", [({6: 40, 13: 90}, 6), ({6: 40, 13: 90}, 13), ({4: 7, 9: 40, 15: 90}, 9)],
                         ids=["first pin", "last pin", "middle pin"])
def test_a_prepared_filler_removes_a_pin_with_no_lower_bound_row(pins, removed):
    """``prepare`` carries each run end's lower-bound rows on past the pins beyond: removing a pin
    merges two runs, and the merged run finds its ends' bounds made through it (no chain of
    lower-bound rows), at a fresh exact filler's cost."""
    lib, climax, durations, flat, graph = flat_joins(300, 20, seed=5)
    f = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0)
    f.solve(pins)
    assert f.bounds_pay() and f.prepare(pins)
    rows = lower_rows(f)
    left = {q: m for q, m in pins.items() if q != removed}
    plan = f.solve(left)
    assert lower_rows(f) == rows
    fresh = Filler(lib, climax, durations, graph=graph, repeat_window=1, repeat_run=0, bounded=False)
    assert plan.total_cost == pytest.approx(fresh.solve(left).total_cost, rel=1e-6)
