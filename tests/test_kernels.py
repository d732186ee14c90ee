"""The compiled loops of the layer steps: the rows numpy's whole reads give, to the bit."""
import numpy as np
import pytest

from core import kernels


@pytest.fixture(scope="module")
def loaded():
    assert kernels.wait_until_loaded()


def test_before_the_loop_is_loaded_nothing_is_read(unloaded):
    row = np.zeros(2, np.float32)
    assert kernels.lower_bound_row(np.ones(2, np.float32), 0, (), (), (), (), ()) is None
    assert not kernels.least_per_group_rows(np.ones(3, np.float32), np.zeros(4, np.intp), np.ones(4, np.float32),
                                            np.array([0, 2]), row, 0, 2)
    assert not kernels.least_into_targets(np.ones(3, np.float32), np.zeros((3, 2), np.intp), np.ones((3, 2), np.float32),
                                          (0, 2), None, np.array([0, 1]), row, 0, 2)
    assert kernels.unlisted_bound(np.ones(2, np.float32), np.arange(2), np.ones(2, np.float32), np.ones(2, np.intp),
                                  np.ones(2, np.float32), None) is None
    units = [np.zeros((3, 2, 3))] * 4
    assert not kernels.join_costs(units, np.zeros(2, np.intp), np.ones(2, np.intp), np.ones(2), 1e-12, 0.05, row, 0, 2)
    assert kernels.world_transforms(np.zeros((1, 1, 4)), np.zeros((1, 1, 3)), -np.ones(1, np.intp)) is None
    assert kernels.pushed_row(np.ones(2, np.float32), np.arange(2), np.zeros((2, 1), np.int32), np.ones((2, 1), np.float32),
                              np.ones(2, np.float32), None, False) is None
    assert (row == 0).all()


@pytest.mark.parametrize("seed", range(4))
def test_grouped_joins_give_each_groups_least_join(loaded, seed):
    """Groups of uneven length (one join to forty), unreachable sources, the least join anywhere
    in a group; only the groups asked for are written."""
    rng = np.random.default_rng(seed)
    M, G = 200, 90
    sizes = rng.integers(1, 41, G)
    starts = np.cumsum(sizes) - sizes
    cost = rng.random(M, dtype=np.float32) * 3
    cost[rng.random(M) < 0.2] = np.inf
    src = rng.integers(0, M, sizes.sum())
    weight = rng.random(sizes.sum(), dtype=np.float32)
    expected = [min(cost[src[e]] + weight[e] for e in range(a, a + n)) for a, n in zip(starts, sizes)]
    row = np.full(G, -1, np.float32)
    assert kernels.least_per_group_rows(cost, src, weight, starts, row, 10, G)
    np.testing.assert_array_equal(row[10:], expected[10:])
    assert (row[:10] == -1).all()


def pushed_by_definition(cost, sources, succ, succ_weight, within, needed, complete):
    """The row and open targets of a bounded step pushed from ``sources``, target by target."""
    M = len(cost)
    listed = np.full(M, np.inf, np.float32)
    for a in sources:
        for b, w in zip(succ[a], succ_weight[a]):
            listed[b] = min(listed[b], cost[a] + w)
    floor = np.inf if complete else min(cost[a] + succ_weight[a, -1] for a in sources)
    usable = np.ones(M, bool) if needed is None else needed
    if floor > within.max():  # nothing unlisted can be under a limit
        keep = (listed <= within) & usable
        return np.where(keep, listed, np.inf), np.zeros(0, int)
    keep = (np.minimum(listed, floor) <= within) & usable
    return np.where(keep, listed, np.inf), np.flatnonzero(keep & (listed > floor))


@pytest.mark.parametrize("complete", [False, True])
@pytest.mark.parametrize("needed", [False, True])
@pytest.mark.parametrize("limits", ["under the unlisted floor", "around the listed joins"])
def test_a_step_pushed_from_few_sources_gives_their_listed_least_under_its_limits(loaded, limits, needed, complete):
    """Eight sources whose successor lists share most targets (so many joins land on one target):
    the least listed join into each target kept where it is at most its limit (and needed), the
    targets an unlisted join could still reach under it left open."""
    rng = np.random.default_rng(len(limits) + 2 * needed + 4 * complete)
    M, D = 60, 12
    cost = np.full(M, np.inf, np.float32)
    sources = np.sort(rng.choice(M, 8, replace=False))
    cost[sources] = rng.random(8, dtype=np.float32)
    succ = rng.integers(0, 20, (M, D)).astype(np.int32)
    succ_weight = np.sort(rng.random((M, D), dtype=np.float32), axis=1)
    floor = min(cost[a] + succ_weight[a, -1] for a in sources)
    if limits == "under the unlisted floor":
        within = (rng.random(M) * floor).astype(np.float32)
    else:
        within = (rng.random(M) * 1.5).astype(np.float32)
    usable = rng.random(M) < 0.7 if needed else None
    best, open_ = kernels.pushed_row(cost, sources, succ, succ_weight, within, usable, complete)
    want, want_open = pushed_by_definition(cost, sources, succ, succ_weight, within, usable, complete)
    np.testing.assert_array_equal(best, want)
    np.testing.assert_array_equal(open_, want_open)
    assert np.isfinite(best).any() and (len(open_) > 0) == (limits != "under the unlisted floor" and not complete)


@pytest.mark.parametrize("extras", [False, True])
def test_a_step_read_for_some_targets_gives_their_least_over_part_of_their_lists_and_the_extras(loaded, extras):
    """Targets in any order, repeated; a part of each own list (past the first few columns); the
    extra joins into each target, some targets with none; unreachable sources."""
    rng = np.random.default_rng(3)
    M, n = 150, 12
    cost = rng.random(M, dtype=np.float32) * 2
    cost[rng.random(M) < 0.2] = np.inf
    src, weight = rng.integers(0, M, (M, n)), rng.random((M, n), dtype=np.float32)
    sizes = rng.integers(0, 5, M)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    extra_src, extra_weight = rng.integers(0, M, starts[-1]), rng.random(starts[-1], dtype=np.float32) * 0.5
    targets = rng.integers(0, M, 60)
    expected = []
    for b in targets:
        joins = [cost[src[b, j]] + weight[b, j] for j in range(4, n)]
        if extras:
            joins += [cost[extra_src[e]] + extra_weight[e] for e in range(starts[b], starts[b + 1])]
        expected.append(min(joins))
    row = np.full(len(targets), -1, np.float32)
    assert kernels.least_into_targets(cost, src, weight, (4, n), (extra_src, extra_weight, starts) if extras else None,
                                      targets, row, 0, len(targets))
    np.testing.assert_array_equal(row, expected)


@pytest.mark.parametrize("targets", [None, "some"])
def test_the_bound_on_unlisted_joins_is_the_least_over_sources_of_cost_plus_the_larger_floor(loaded, targets):
    """min over A of cost[A] + max(floor_in[b], floor_out[A]), summed directly, for every b or for
    some in any order; floors with ties, unreachable sources, a b whose floor is under every A's
    and one over every A's (the split at either end)."""
    rng = np.random.default_rng(5)
    M = 120
    cost = rng.random(M, dtype=np.float32) * 2
    cost[rng.random(M) < 0.25] = np.inf
    floor_out = rng.choice(np.linspace(0.1, 1.0, 10), M).astype(np.float32)
    floor_in = rng.choice(np.linspace(0.05, 1.05, 21), M).astype(np.float32)
    floor_in[:2] = (0.0, 5.0)
    by_floor_out = np.argsort(floor_out, kind="stable")
    split = np.searchsorted(floor_out[by_floor_out], floor_in, side="right")
    b = np.arange(M) if targets is None else rng.integers(0, M, 40)
    expected = (cost[:, None] + np.maximum(floor_in[None, b], floor_out[:, None])).min(axis=0)
    got = kernels.unlisted_bound(cost, by_floor_out, floor_out[by_floor_out], split, floor_in,
                                 None if targets is None else b)
    np.testing.assert_array_equal(got, expected)


def test_join_costs_are_the_definitions_to_float32_rounding(loaded):
    """Random unit directions, some links of zero length (h(0) = 0), pairs whose entry pose is the
    exit pose (no link moves across the join: S_move vanishes) and opposite poses (the cost
    capped by EPS): C_connect as ``connect_cost_units`` computes it, in float64 then float32."""
    from core.connect import EPS, STILL, connect_cost_units, unit_vectors
    from core.motion.features import LINK_WEIGHTS
    rng = np.random.default_rng(8)
    M, L = 60, len(LINK_WEIGHTS)
    units = [unit_vectors(rng.normal(size=(M, L, 3))) for _ in range(4)]
    units[1][3, 2] = units[3][5, 0] = 0.0
    units[2][10] = units[0][10]  # the pair (10, 10): entry pose = exit pose
    units[2][11] = -units[0][12]  # the pair (12, 11): opposite poses
    a = np.concatenate([rng.integers(0, M, 500), [10, 12, 3]])
    b = np.concatenate([rng.integers(0, M, 500), [10, 11, 5]])
    out = np.full(len(a), -1, np.float32)
    assert kernels.join_costs(units, a, b, LINK_WEIGHTS, STILL, EPS, out, 0, len(a))
    expected = connect_cost_units(*(u[i] for u, i in zip(units, (a, a, b, b)))).astype(np.float32)
    np.testing.assert_allclose(out, expected, rtol=1e-6)
    assert out[-2] == np.float32(1 / EPS ** 2)


def test_world_transforms_are_the_numpy_codes_to_the_bit(loaded, demo_library, monkeypatch):
    """A demo dance (its 21 joints, seven deep) and the same dance with a rotation stored as
    zeros: the compiled loop's world quaternions and positions are numpy's, to the bit."""
    from core.motion.kinematics import forward_kinematics
    from core.motion.skeleton import Motion
    dance = demo_library.dances[0].motion
    motion = Motion(dance.skeleton, dance.fps, dance.rotations[:200].copy(), dance.translations[:200].copy())
    motion.rotations[5, 3] = 0.0
    compiled = forward_kinematics(motion)
    monkeypatch.setattr(kernels, "_world", None)
    by_numpy = forward_kinematics(motion)
    for a, b in zip(compiled, by_numpy):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["perfume/A_test.bvh", "bandai/dataset-1_dance-short_normal_001.bvh"])
def test_world_transforms_of_real_captures_are_the_numpy_codes_to_the_bit(loaded, shared_bvh_dir, monkeypatch, name):
    """Two real captures of other skeletons and conventions (``../shared/data/bvh``), read whole."""
    from core.motion.bvh import read_bvh
    from core.motion.kinematics import forward_kinematics
    motion = read_bvh(shared_bvh_dir / name)
    compiled = forward_kinematics(motion)
    monkeypatch.setattr(kernels, "_world", None)
    for a, b in zip(compiled, forward_kinematics(motion)):
        np.testing.assert_array_equal(a, b)
