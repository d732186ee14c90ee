"""The compiled loops of the layer steps: the rows numpy's whole reads give, to the bit."""
import numpy as np
import pytest

from core import kernels


@pytest.fixture(scope="module")
def loaded():
    assert kernels.wait_until_loaded()


@pytest.mark.parametrize("seed", range(6))
def test_a_sorted_row_read_as_far_as_it_can_lower_the_entry_gives_the_least_over_all_of_it(loaded, seed):
    """Random costs with unreachable (inf) sources and ties, ascending weights with ties, a start row
    that some rows' joins beat and some do not: the least of the start and every join."""
    rng = np.random.default_rng(seed)
    M, G, n = 300, 120, 40
    cost = rng.choice([0.0, 0.5, 1.0, 2.5, np.inf], M).astype(np.float32) + rng.random(M, dtype=np.float32)
    cost[rng.random(M) < 0.3] = np.inf
    src = rng.integers(0, M, (G, n))
    weight = np.sort(rng.choice([0.1, 0.2, 0.4, 0.8], (G, n)) + rng.random((G, n)) * 0.1, axis=1).astype(np.float32)
    start = (rng.random(G) * 3).astype(np.float32)
    start[::7] = np.inf
    expected = np.minimum(start, (cost[src] + weight).min(axis=1))
    row = start.copy()
    assert kernels.least_per_sorted_row(cost, np.float32(cost.min()), src, weight, row, 0, G)
    np.testing.assert_array_equal(row, expected)
    assert (row < start).any() and (row == start).any()


def test_rows_outside_the_range_are_left_as_they_are(loaded):
    rng = np.random.default_rng(0)
    cost = rng.random(50, dtype=np.float32)
    src, weight = rng.integers(0, 50, (20, 8)), np.sort(rng.random((20, 8), dtype=np.float32), axis=1)
    row = np.full(20, np.inf, np.float32)
    kernels.least_per_sorted_row(cost, np.float32(cost.min()), src, weight, row, 5, 12)
    assert np.isinf(row[:5]).all() and np.isinf(row[12:]).all()
    np.testing.assert_array_equal(row[5:12], (cost[src[5:12]] + weight[5:12]).min(axis=1))


def test_with_every_source_unreachable_the_row_is_its_start(loaded):
    cost = np.full(10, np.inf, np.float32)
    row = np.array([1.0, np.inf], np.float32)
    kernels.least_per_sorted_row(cost, np.float32(np.inf), np.zeros((2, 3), np.intp), np.ones((2, 3), np.float32),
                                 row, 0, 2)
    np.testing.assert_array_equal(row, [1.0, np.inf])


def test_before_the_loop_is_loaded_nothing_is_read(monkeypatch):
    monkeypatch.setattr(kernels, "_least_sorted", None)
    row = np.zeros(2, np.float32)
    assert not kernels.least_per_sorted_row(np.ones(3, np.float32), np.float32(1), np.zeros((2, 2), np.intp),
                                            np.ones((2, 2), np.float32), row, 0, 2)
    assert (row == 0).all()
