"""The sparse transition graph and the exact layer step over it."""
import logging

import numpy as np
import pytest

from core.connect import connect_cost_matrix, connect_cost_pairs
from core.errors import Cancelled
from core.fill import Filler, layered_shortest_path
from core import transitions
from core.transitions import LayerRelaxer, build_graph, cached_graph, graph_from_matrix, least_per_group
from resources.synthetic_library import random_library


def dense(f):
    C = connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate)
    np.fill_diagonal(C, np.inf)
    return C


@pytest.mark.parametrize("structured", [True, False])
def test_the_graph_lists_each_segments_k_cheapest_joins(structured):
    f = random_library(300, seed=1, structured=structured).features
    C = dense(f)
    g = build_graph(f, k=8, deep=20, workers=2)
    assert g.k == 8 and np.allclose(g.succ_cost, np.sort(C, axis=1)[:, :20], rtol=1e-6)
    assert np.allclose(g.pred_cost, np.sort(C, axis=0)[:20].T, rtol=1e-6)
    rows = np.arange(300)[:, None]
    assert np.array_equal(C[rows, g.succ], g.succ_cost) and np.array_equal(C[g.pred, rows], g.pred_cost)
    assert not (g.succ == rows).any() and not (g.pred == rows).any()  # never a join into itself


def test_one_worker_and_two_build_the_same_graph():
    f = random_library(400, seed=2).features
    a, b = build_graph(f, k=6, deep=9, workers=1), build_graph(f, k=6, deep=9, workers=2)
    assert np.array_equal(a.succ_cost, b.succ_cost) and np.array_equal(a.pred_cost, b.pred_cost)


@pytest.mark.parametrize("k", [2, 6, 20])
@pytest.mark.parametrize("spread", [0.01, 1.0, 30.0])
@pytest.mark.parametrize("deep", [2, 1])  # deep lists twice as long as the first, or no longer
@pytest.mark.parametrize("cores", [1, 3])
def test_a_layer_step_is_the_dense_min_plus_product(k, spread, deep, cores, loops, monkeypatch):
    """Every (k, cost spread) pair, including ones where the bound proves almost nothing and the
    exact fall-back does most of the work; read by the compiled loops or numpy, on one core or
    every stage split over three."""
    monkeypatch.setattr(transitions, "CORES", cores)
    monkeypatch.setattr(transitions, "PARALLEL_JOINS", 1)
    monkeypatch.setattr(transitions, "PARALLEL_COMPILED_JOINS", 1)
    f = random_library(250, seed=3).features
    C = dense(f)
    relaxer = LayerRelaxer(build_graph(f, k=k, deep=deep * k), beta=0.5)
    W = (0.5 * C).astype(np.float32)
    rng = np.random.default_rng(k)
    for trial in range(4):
        row, node = (rng.random((2, 250)) * spread).astype(np.float32)
        node[rng.random(250) < 0.2] = np.inf  # segments that do not fit the bar
        cost = row + node
        best = relaxer.relax(cost)
        total = cost[:, None] + W
        np.testing.assert_allclose(best, total.min(axis=0), rtol=1e-6)
        for b in rng.choice(250, 20, replace=False):
            # the predecessor reaches it, from the row before its node costs
            assert total[relaxer.predecessor(row, node, b, best[b]), b] == pytest.approx(best[b], rel=1e-6)
    assert relaxer.layers == 4


@pytest.mark.parametrize("cores", [2, 3, 8])
def test_a_long_stage_read_on_every_core_gives_each_groups_least_join(monkeypatch, cores, loops):
    monkeypatch.setattr(transitions, "PARALLEL_JOINS", 1)
    monkeypatch.setattr(transitions, "PARALLEL_COMPILED_JOINS", 1)
    monkeypatch.setattr(transitions, "CORES", cores)
    rng = np.random.default_rng(cores)
    sizes = rng.integers(1, 40, 101)  # groups of uneven length
    starts = np.cumsum(sizes) - sizes
    src = rng.integers(0, 50, sizes.sum())
    weight = rng.random(sizes.sum()).astype(np.float32)
    weight[(starts + sizes - 1)[::2]] -= 1  # the least join last in some groups, first in others
    weight[starts[1::2]] -= 1
    cost = rng.random(50).astype(np.float32)
    direct = [min(cost[src[e]] + weight[e] for e in range(a, a + n)) for a, n in zip(starts, sizes)]
    np.testing.assert_array_equal(least_per_group(cost, src, weight, starts), direct)
    edges = rng.permutation(sizes.sum())  # groups of gathered joins, as a step for some targets reads them
    direct = [min(cost[src[e]] + weight[e] for e in edges[a:a + n]) for a, n in zip(starts, sizes)]
    np.testing.assert_array_equal(least_per_group(cost, src, weight, starts, edges), direct)


def test_many_exact_joins_computed_on_every_core_equal_the_definition(monkeypatch):
    monkeypatch.setattr(transitions, "CORES", 3)
    f = random_library(300, seed=6).features
    rng = np.random.default_rng(6)
    n = 3 * 8 * transitions.PAIRS_PER_BLOCK + 5  # enough to be split over the three
    a, b = rng.integers(0, 300, n), rng.integers(0, 300, n)
    direct = connect_cost_pairs(f.exit_dir[a], f.exit_rate[a], f.entry_dir[b], f.entry_rate[b])
    np.testing.assert_allclose(transitions.FeatureCosts(f).pairs(a, b), direct, rtol=1e-6)


def test_the_exact_joins_complete_the_steps_no_list_proves():
    """Short lists and widely spread costs: many steps are left open by both bounds, and the last
    stage settles each from the few joins the deep bound cannot exclude."""
    f = random_library(250, seed=3).features
    relaxer = LayerRelaxer(build_graph(f, k=2, deep=4), beta=0.5)
    cost = (np.random.default_rng(1).random(250) * 30).astype(np.float32)
    best = relaxer.relax(cost)
    assert relaxer.fallbacks > 50
    assert relaxer.exact_pairs < 0.25 * 250 * relaxer.fallbacks  # the bound still excludes most joins
    np.testing.assert_allclose(best, (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0), rtol=1e-6)


def test_a_layer_a_few_segments_dominate_is_still_the_dense_minimum():
    """A layer where a few segments cost far less than the rest (as after a pin): every step the
    lists leave open is settled by the exact joins out of those few."""
    f = random_library(400, seed=5).features
    relaxer = LayerRelaxer(build_graph(f, k=4, deep=8), beta=0.5)
    rng = np.random.default_rng(2)
    cost = (10 + rng.random(400) * 30).astype(np.float32)
    cheap = rng.choice(400, 30, replace=False)
    cost[cheap] = rng.random(30).astype(np.float32)
    best = relaxer.relax(cost)
    assert relaxer.fallbacks > 100 and relaxer.exact_pairs < 0.15 * 400 * relaxer.fallbacks
    np.testing.assert_allclose(best, (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0), rtol=1e-6)


def test_a_step_asked_for_some_segments_is_exact_there_and_an_upper_bound_elsewhere():
    f = random_library(250, seed=3).features
    relaxer = LayerRelaxer(build_graph(f, k=2, deep=4), beta=0.5)
    rng = np.random.default_rng(2)
    cost = (rng.random(250) * 30).astype(np.float32)
    needed = rng.random(250) < 0.3
    best = relaxer.relax(cost, needed)
    exact = (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0)
    np.testing.assert_allclose(best[needed], exact[needed], rtol=1e-6)
    assert (best >= exact * (1 - 1e-6)).all()
    assert relaxer.fallbacks <= needed.sum()


def test_the_bound_proves_most_steps_when_joins_are_sharp():
    """Costs that vary little against the joins: the listed joins decide, no fall-back is needed."""
    f = random_library(500, seed=4).features
    relaxer = LayerRelaxer(build_graph(f, k=32, deep=64), beta=0.5)
    relaxer.relax(np.random.default_rng(0).random(500).astype(np.float32) * 0.01)
    assert relaxer.fallbacks < 0.05 * 500


@pytest.mark.parametrize("needed", [False, True])  # or only the segments the next bar can use
@pytest.mark.parametrize("sources", [250, 12])  # every segment reached, or a bounded run's few
def test_a_step_within_limits_is_exact_at_or_under_them_and_inf_only_above(sources, needed, loops):
    f = random_library(250, seed=3).features
    relaxer = LayerRelaxer(build_graph(f, k=3, deep=6), beta=0.5)
    rng = np.random.default_rng(4)
    cost = np.full(250, np.inf, np.float32)
    cost[rng.permutation(250)[:sources]] = rng.random(sources) * 3
    # a row of few finite entries is read forward along their successor lists
    assert (sources * 6 <= len(relaxer.first.src)) == (sources < 250)
    exact = (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0)
    within = (exact + rng.normal(0, 0.05, 250)).astype(np.float32)  # half the limits just under the minimum
    usable = rng.random(250) < 0.7 if needed else np.ones(250, bool)
    best = relaxer.relax(cost, usable if needed else None, within=within)
    finite = np.isfinite(best)
    np.testing.assert_allclose(best[finite], exact[finite], rtol=1e-6)  # what it gives is exact
    assert finite[(exact <= within * (1 - 1e-6)) & usable].all()  # and it gives all it must
    assert not finite[~usable].any()
    assert 0.3 * usable.mean() < finite.mean() < 0.8
    assert relaxer.exact_pairs > 0  # the short lists leave joins to compute: the exact fall-back ran


@pytest.mark.parametrize("needed", [False, True])
def test_a_step_whose_limits_are_all_under_the_sources_unlisted_joins_reads_only_their_lists(needed, loops):
    """No join a source leaves out of its list is cheaper than its deepest listed one: when every
    limit is under the least of those (most steps of a bounded repetition search), the row is the
    listed joins' least at or under its limit and inf elsewhere, with no later stage."""
    f = random_library(250, seed=3).features
    graph = build_graph(f, k=3, deep=6)
    relaxer = LayerRelaxer(graph, beta=0.5)
    rng = np.random.default_rng(6)
    cost = np.full(250, np.inf, np.float32)
    sources = rng.permutation(250)[:8]
    cost[sources] = rng.random(8)
    unlisted_floor = np.min(cost[sources] + (0.5 * graph.succ_cost[sources, -1]).astype(np.float32))
    exact = (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0)
    within = np.minimum(exact + rng.normal(0, 0.02, 250), np.nextafter(unlisted_floor, -np.inf)).astype(np.float32)
    usable = rng.random(250) < 0.7 if needed else np.ones(250, bool)
    best = relaxer.relax(cost, usable if needed else None, within=within)
    finite = np.isfinite(best)
    np.testing.assert_allclose(best[finite], exact[finite], rtol=1e-6)
    np.testing.assert_array_equal(finite, (exact <= within) & usable)
    assert finite.sum() >= 4 and relaxer.deep == 0 and relaxer.exact_pairs == 0

def test_a_deferring_step_gives_up_only_where_exact_joins_would_dominate_it():
    from core.transitions import ExactJoinsDeferred
    rng = np.random.default_rng(5)
    flat = (1 + 0.01 * rng.random((300, 300))).astype(np.float32)  # every join about as good
    cost = rng.random(300).astype(np.float32)
    relaxer = LayerRelaxer(graph_from_matrix(flat, k=4, deep=8), beta=0.5)
    with pytest.raises(ExactJoinsDeferred):
        relaxer.relax(cost, defer=True)
    f = random_library(300, seed=4).features
    sharp = LayerRelaxer(build_graph(f, k=32, deep=64), beta=0.5)
    exact = (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0)
    np.testing.assert_allclose(sharp.relax(cost, defer=True), exact, rtol=1e-6)


@pytest.mark.parametrize("chunk", [None, 64], ids=["one chunk", "chunks of 64"])
def test_a_step_that_defers_its_exact_joins_computes_none_of_them(chunk, monkeypatch):
    """The joins a step would compute exactly are counted before any is: a step that gives up has
    computed none, read in one chunk of candidates or in many, and counts no layer with exact
    joins; the same step not deferred computes them in those chunks, exactly."""
    import core.transitions as transitions
    from core.transitions import ExactJoinsDeferred
    if chunk:
        monkeypatch.setattr(transitions, "PAIR_CHUNK", chunk)
    rng = np.random.default_rng(5)
    flat = (1 + 0.01 * rng.random((300, 300))).astype(np.float32)
    cost = rng.random(300).astype(np.float32)
    relaxer = LayerRelaxer(graph_from_matrix(flat, k=4, deep=8), beta=0.5)
    with pytest.raises(ExactJoinsDeferred):
        relaxer.relax(cost, defer=True)
    assert relaxer.exact_pairs == 0 and relaxer.fallback_layers == 0
    joins = (0.5 * flat).astype(np.float32)
    np.fill_diagonal(joins, np.inf)
    np.testing.assert_allclose(relaxer.relax(cost), (cost[:, None] + joins).min(axis=0), rtol=1e-6)
    assert relaxer.exact_pairs > 0 and relaxer.fallback_layers == 1


@pytest.mark.parametrize("cores", [1, 2, 3])
def test_the_lower_and_listed_steps_bracket_the_exact_one(cores, loops, monkeypatch):
    """With the compiled loops or before they load, on one core or split over several."""
    monkeypatch.setattr(transitions, "PARALLEL_JOINS", 1)  # the deep lists read on every core
    monkeypatch.setattr(transitions, "PARALLEL_COMPILED_JOINS", 1)
    monkeypatch.setattr(transitions, "CORES", cores)
    f = random_library(300, seed=8).features
    relaxer = LayerRelaxer(build_graph(f, k=4, deep=8), beta=0.5)
    cost = (np.random.default_rng(1).random(300) * 2).astype(np.float32)
    exact = (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0)
    low, high = relaxer.lower(cost), relaxer.listed(cost)
    assert (low <= exact * (1 + 1e-6)).all() and (high >= exact * (1 - 1e-6)).all()
    assert (low < exact * (1 - 1e-3)).any() and (high > exact * (1 + 1e-3)).any()  # neither is the step itself
    assert relaxer.lower_rows == 1


@pytest.mark.parametrize("cores", [1, 2])
def test_a_runs_two_chains_of_bound_rows_bracket_the_exact_programme_and_keep_the_rows_given(cores, loops,
                                                                                             monkeypatch):
    """The lower and the listed chain through five bars (the listed one on another core) bound the
    dense programme's rows from below and above; given rows are taken as they are, and each
    chain goes on from them. Every row's stages are split over the cores as well."""
    monkeypatch.setattr(transitions, "PARALLEL_JOINS", 1)
    monkeypatch.setattr(transitions, "PARALLEL_COMPILED_JOINS", 1)
    monkeypatch.setattr(transitions, "CORES", cores)
    f = random_library(300, seed=8).features
    relaxer = LayerRelaxer(build_graph(f, k=4, deep=8), beta=0.5)
    rng = np.random.default_rng(1)
    start = (rng.random(300) * 2).astype(np.float32)
    nodes = [rng.random(300).astype(np.float32) for _ in range(5)]
    W = (0.5 * dense(f)).astype(np.float32)
    exact, row = [], start
    for node in nodes:
        row = ((node + row)[:, None] + W).min(axis=0)
        exact.append(row)
    lows, highs = relaxer.bound_chains(start, nodes, [None] * 5, [None] * 5)
    for low, high, truth in zip(lows, highs, exact):
        assert (low <= truth * (1 + 1e-6)).all() and (high >= truth * (1 - 1e-6)).all()
    assert (lows[-1] < exact[-1] * (1 - 1e-3)).any() and (highs[-1] > exact[-1] * (1 + 1e-3)).any()
    assert relaxer.lower_rows == 5
    given = np.zeros(300, np.float32)
    lows2, highs2 = relaxer.bound_chains(start, nodes, [None, None, given, None, None], [None, given, None, None, None])
    assert lows2[2] is given and highs2[1] is given
    assert all(np.array_equal(a, b) for a, b in zip(lows2[:2], lows[:2]))
    np.testing.assert_array_equal(lows2[3], relaxer.lower(nodes[3] + given))
    np.testing.assert_array_equal(highs2[4], relaxer.listed(nodes[4] + relaxer.listed(nodes[3] + relaxer.listed(
        nodes[2] + given))))
    assert relaxer.lower_rows == 5 + 4 + 1


@pytest.mark.parametrize("cores", [1, 2, 3])
@pytest.mark.parametrize("leading", ["few", "many", "few reachable"])
@pytest.mark.parametrize("deep", [8, 13])  # the compiled loop reads a list eight joins at a time, then one by one
def test_a_lower_bound_row_reads_only_the_extra_joins_that_can_lower_it(leading, deep, loops, cores, monkeypatch):
    """The least over every listed join into B (its own deep list and each A listing B) and the
    bound over the joins neither end lists, as reading every listed join gives it, whether the own
    lists are read by the compiled loop (the cheapest sources' joins first, then each list as far
    as the rest could lower it) or, before it is loaded, whole, on one core or split over
    several. From a row a few segments lead, only their extra joins are read; where many sources
    can lower some B (its own predecessors all dear, the cheap sources those whose own lists end
    highest), every one; from a row of a few reachable sources (fewer than the loop's cheapest
    share), only theirs."""
    monkeypatch.setattr(transitions, "PARALLEL_JOINS", 1)
    monkeypatch.setattr(transitions, "PARALLEL_COMPILED_JOINS", 1)
    monkeypatch.setattr(transitions, "CORES", cores)
    f = random_library(300, seed=8).features
    graph = build_graph(f, k=4, deep=deep)
    relaxer = LayerRelaxer(graph, beta=0.5)
    rng = np.random.default_rng(2)
    if leading == "few":
        cost = (10 + rng.random(300)).astype(np.float32)
        cost[rng.choice(300, 3, replace=False)] = rng.random(3) * 1e-3
    elif leading == "few reachable":
        cost = np.full(300, np.inf, np.float32)
        cost[rng.choice(300, 6, replace=False)] = rng.random(6)
    else:
        b = int(np.argmin(graph.pred_cost[:, -1]))
        cheap = [a for a in np.argsort(-graph.succ_cost[:, -1]) if a not in graph.pred[b] and a != b][:150]
        cost = np.full(300, 100, np.float32)
        cost[cheap] = rng.random(150) * 0.1
    W = (0.5 * dense(f)).astype(np.float32)
    own, listed = np.zeros_like(W, bool), np.zeros_like(W, bool)
    rows = np.arange(300)[:, None]
    own[graph.pred, rows] = True  # (A, B): A among B's deep cheapest predecessors
    listed[graph.pred, rows] = listed[rows, graph.succ] = True  # or B among A's deep cheapest successors
    floor_in, floor_out = W[graph.pred[:, -1], np.arange(300)], W[np.arange(300), graph.succ[:, -1]]
    unlisted = cost[:, None] + np.maximum(floor_in[None, :], floor_out[:, None])
    expected = np.where(listed, cost[:, None] + W, unlisted).min(axis=0)
    assert (expected < np.where(own, cost[:, None] + W, unlisted).min(axis=0)).any()  # B's own list is not all
    low, read = relaxer.second.lower(cost)
    np.testing.assert_array_equal(low, expected)
    assert (read < relaxer.second.n_joins) == (leading != "many")


@pytest.mark.parametrize("bounded", [False, True])
@pytest.mark.parametrize("structured", [True, False])
@pytest.mark.parametrize("pins", [{}, {0: 7, 20: 3}, {11: 40}])
def test_the_sparse_fill_finds_the_dense_programmes_cost(structured, pins, bounded):
    lib = random_library(600, seed=5, structured=structured)
    K = 30
    rng = np.random.default_rng(6)
    f = Filler(lib, rng.random(K), np.full(K, 2.0), graph=build_graph(lib.features, k=12, deep=24),
               repeat_window=1, repeat_run=0, bounded=bounded)
    plan = f.solve(pins)
    W = (f.beta * dense(lib.features)).astype(np.float32)
    node = [f.node[q].copy() for q in range(K)]
    for q, m in pins.items():
        only = np.full(len(lib), np.inf, np.float32)
        only[m] = (1 - f.beta) * f.music[q, m] + f.stretch_weight * f.stretch[q, m]
        node[q] = only
    _, cost = layered_shortest_path(node, [W] * (K - 1))
    assert plan.total_cost == pytest.approx(cost, rel=1e-5)
    assert all(plan.segments[q] == m for q, m in pins.items())


@pytest.mark.parametrize("bounded", [False, True])
def test_the_sparse_fill_finds_the_dense_programmes_cost_on_a_real_library(demo_library, bounded):
    K = 24
    rng = np.random.default_rng(7)
    d = float(np.median(demo_library.features.duration))
    f = Filler(demo_library, rng.random(K), np.full(K, d), graph=build_graph(demo_library.features, k=4, deep=8),
               repeat_window=1, repeat_run=0, bounded=bounded)
    plan = f.solve({5: 10})
    W = (f.beta * dense(demo_library.features)).astype(np.float32)
    node = [f.node[q] for q in range(K)]
    node[5] = np.where(np.arange(len(demo_library)) == 10, f.node[5, 10], np.inf).astype(np.float32)
    _, cost = layered_shortest_path(node, [W] * (K - 1))
    assert plan.total_cost == pytest.approx(cost, rel=1e-5)


@pytest.mark.parametrize("structured", [True, False])
def test_a_segments_joins_out_and_in_are_the_dense_matrixs_row_and_column(structured):
    f = random_library(300, seed=2, structured=structured).features
    C = connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate)
    g = build_graph(f, k=8, deep=20, workers=2)
    for m in (0, 17, 299):
        np.testing.assert_allclose(g.row(m), C[m], rtol=1e-6)
        np.testing.assert_allclose(g.column(m), C[:, m], rtol=1e-6)


def test_a_graph_from_a_matrix_lists_its_cheapest_joins():
    C = np.array([[0, 3, 1, 2], [5, 0, 4, 6], [1, 1, 0, 9], [2, 8, 7, 0]], np.float32)
    g = graph_from_matrix(C, k=2, deep=2)
    assert g.succ.tolist() == [[2, 3], [2, 0], [0, 1], [0, 2]] and g.k == 2
    assert g.pred.tolist() == [[2, 3], [2, 0], [0, 1], [0, 1]]
    assert not g.complete and graph_from_matrix(C, k=2, deep=3).complete
    assert g.row(1).tolist() == [5, 0, 4, 6] and g.column(2).tolist() == [1, 4, 0, 7]


def test_the_graph_is_cached_by_content_and_a_damaged_entry_is_rebuilt(caplog):
    f = random_library(200, seed=8).features
    first = cached_graph(f, k=5, deep=10)
    from core import cache
    from core.transitions import graph_key
    key = graph_key(f, 10)
    assert cache.load_arrays("transitions", key) is not None
    again = cached_graph(f, k=5, deep=10)
    assert np.array_equal(first.pred, again.pred)
    cache.save_arrays("transitions", key, {"succ": first.succ[:3]})  # damaged: wrong shape, arrays missing
    with caplog.at_level(logging.WARNING, logger="choreo"):
        rebuilt = cached_graph(f, k=5, deep=10)
    assert "damaged" in caplog.text
    assert np.array_equal(rebuilt.succ, first.succ)
    other = random_library(200, seed=9).features  # another library, another key
    assert graph_key(other, 10) != key


def test_a_cached_graphs_grouped_joins_and_own_lists_are_kept_with_it_and_a_damaged_entry_is_made_again(caplog):
    f = random_library(300, seed=10).features
    fresh = build_graph(f, k=6, deep=12)  # not cached: its joins are grouped in memory only
    cached_graph(f, k=6, deep=12)
    graph = cached_graph(f, k=6, deep=12)  # as a later run opens it
    from core import cache
    earlier = cache.cache_dir() / "transitions" / f"{graph.key}-in-6-2.npz"  # an earlier version's grouping
    earlier.write_bytes(b"old")
    for depth, own in ((6, True), (12, True), (12, False)):
        expected = fresh.in_edges(depth, own)
        got = graph.in_edges(depth, own)
        assert all(np.array_equal(a, b) for a, b in zip(got, expected))
        assert not earlier.exists()
        key = f"{graph.key}-in-{depth}{'' if own else '-extra'}-{transitions.GROUPED_VERSION}"
        stored = cache.load_raw_arrays("transitions", key)
        assert all(np.array_equal(stored[n], a) for n, a in zip(("src", "starts", "cost"), expected))
        cache.save_raw_arrays("transitions", key, {"src": stored["src"][:5], "starts": stored["starts"],
                                               "cost": stored["cost"]})  # damaged
        with caplog.at_level(logging.WARNING, logger="choreo"):
            again = cached_graph(f, k=6, deep=12).in_edges(depth, own)
        assert "damaged" in caplog.text
        caplog.clear()
        assert all(np.array_equal(a, b) for a, b in zip(again, expected))
    expected = fresh.own_lists(12)
    assert np.array_equal(expected[0], fresh.pred[:, :12])
    # A -> B is an extra join exactly where B's own list lacks A
    for a in range(300):
        for j, b in enumerate(fresh.succ[a, :12]):
            assert expected[1][a, j] == (a not in fresh.pred[b, :12]) or fresh.succ_cost[a, j] == fresh.pred_cost[b, 11]
    assert all(np.array_equal(a, b) for a, b in zip(graph.own_lists(12), expected))
    key = f"{graph.key}-own-12-{transitions.GROUPED_VERSION}"
    stored = cache.load_raw_arrays("transitions", key)
    assert np.array_equal(stored["src"], expected[0]) and np.array_equal(stored["extra"], expected[1])
    cache.save_raw_arrays("transitions", key, {"src": stored["src"][:, :3], "extra": stored["extra"]})  # damaged
    with caplog.at_level(logging.WARNING, logger="choreo"):
        again = cached_graph(f, k=6, deep=12).own_lists(12)
    assert "damaged" in caplog.text and all(np.array_equal(a, b) for a, b in zip(again, expected))
    # and the layer step over them is the dense one
    cost = np.random.default_rng(3).random(300).astype(np.float32)
    exact = (cost[:, None] + (0.5 * dense(f)).astype(np.float32)).min(axis=0)
    np.testing.assert_allclose(LayerRelaxer(cached_graph(f, k=6, deep=12), 0.5).relax(cost), exact, rtol=1e-6)


@pytest.mark.parametrize("cached", [False, True])
def test_the_own_lists_grouped_by_source_hold_each_join_once_as_the_lists_do(cached):
    """Every entry src[B, j] = A of the own lists, as (A, B, C_connect(A, B)), once, under A, the
    B ascending; kept with a cached graph (a later run reads the same)."""
    f = random_library(300, seed=10).features
    graph = cached_graph(f, k=6, deep=12) if cached else build_graph(f, k=6, deep=12)
    if cached:
        graph = cached_graph(f, k=6, deep=12)  # as a later run opens it
    starts, target, cost = graph.own_by_source(12)
    src = graph.own_lists(12)[0]
    expected = sorted((int(a), b, float(graph.pred_cost[b, j])) for b in range(300) for j, a in enumerate(src[b]))
    got = [(a, int(b), float(c)) for a in range(300) for b, c in zip(target[starts[a]:starts[a + 1]],
                                                                     cost[starts[a]:starts[a + 1]])]
    assert got == expected
    assert target.dtype == np.int32 and len(np.unique(np.diff(starts))) > 1  # some sources in more lists than others


def test_building_the_graph_can_be_cancelled():
    f = random_library(600, seed=10).features
    with pytest.raises(Cancelled):
        build_graph(f, k=4, deep=8, cancelled=lambda: True)


def test_a_bounded_fill_of_real_capture_finds_the_dense_programmes_cost(tmp_path, shared_bvh_dir, loops):
    """The Perfume captures (real motion, mirrored: joins all about as good, where bounding is
    chosen) with short lists, so the bounds and the exact joins both have work to do; the
    lower-bound rows read by the compiled loop or by numpy."""
    import shutil
    from core.library import build_library
    for f in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        shutil.copy(f, tmp_path / f.name)
    lib = build_library(tmp_path, bpm=128.0, mirror=True)
    K = 24
    climax, d = np.random.default_rng(9).random(K), float(np.median(lib.features.duration))
    graph = build_graph(lib.features, k=4, deep=8)
    fillers = {b: Filler(lib, climax, np.full(K, d), graph=graph, repeat_window=1, repeat_run=0, bounded=b)
               for b in (None, True)}
    plans = {b: f.solve({6: 3}) for b, f in fillers.items()}
    W = (0.5 * dense(lib.features)).astype(np.float32)
    node = [fillers[True].node[q] for q in range(K)]
    node[6] = np.where(np.arange(len(lib)) == 3, fillers[True].node[6, 3], np.inf).astype(np.float32)
    _, cost = layered_shortest_path(node, [W] * (K - 1))
    assert fillers[None].bounds_pay()  # real capture: the filler chose to bound by itself
    for plan in plans.values():
        assert plan.total_cost == pytest.approx(cost, rel=1e-5)
