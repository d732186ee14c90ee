"""The join cost C_connect (eq. 8-9)."""
import numpy as np
import pytest

from core.connect import connect_cost_matrix, connect_cost_pairs


def connect_costs(f):
    return connect_cost_matrix(f.exit_dir, f.exit_rate, f.entry_dir, f.entry_rate)


def test_connect_cost_follows_equations_7_to_9(demo_library):
    f = demo_library.features
    c = connect_costs(f)
    h = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True) if np.linalg.norm(v) > 1e-9 else 0 * v
    from core.motion.features import LINK_WEIGHTS as gamma
    for a, b in [(0, 1), (5, 90), (120, 7), (33, 34)]:
        s_pose = sum(gamma[l] * h(f.exit_dir[a, l]) @ h(f.entry_dir[b, l]) for l in range(len(gamma)))
        s_move = 0.0
        for l in range(len(gamma)):
            step = h(f.entry_dir[b, l] - f.exit_dir[a, l])
            s_move += gamma[l] * max(step @ h(f.exit_rate[a, l]), 0) * max(step @ h(f.entry_rate[b, l]), 0)
        assert c[a, b] == pytest.approx(1 / max(s_pose + s_move, 0.05) ** 2, rel=1e-3)
        pair = connect_cost_pairs(f.exit_dir[[a]], f.exit_rate[[a]], f.entry_dir[[b]], f.entry_rate[[b]])[0]
        assert pair == pytest.approx(1 / max(s_pose + s_move, 0.05) ** 2, rel=1e-9)


def test_connect_cost_is_lowest_for_the_natural_continuation(demo_library):
    c = connect_costs(demo_library.features)
    segs = demo_library.segments
    nxt = [(i, i + 1) for i in range(len(segs) - 1)
           if segs[i + 1].dance == segs[i].dance and segs[i + 1].start == segs[i].stop]
    natural = np.array([c[a, b] for a, b in nxt])
    assert np.median(natural) < np.median(c)


@pytest.mark.parametrize("which", ["demo", "shared"])
def test_connect_costs_by_matrix_products_equal_the_definition_for_every_pair(demo_library, which, tmp_path):
    from conftest import shared_files
    from core.library import build_library
    if which == "shared":
        files = shared_files()
        if not files:
            pytest.skip("../shared/data/bvh is not present")
        for f in files:
            if "perfume" in str(f):
                (tmp_path / f.name).write_bytes(f.read_bytes())
        lib = build_library(tmp_path, bpm=120)
    else:
        lib = demo_library
    f = lib.features
    C = connect_costs(f)
    a, b = (g.ravel() for g in np.meshgrid(np.arange(len(C)), np.arange(len(C)), indexing="ij"))
    direct = connect_cost_pairs(f.exit_dir[a], f.exit_rate[a], f.entry_dir[b], f.entry_rate[b])
    assert np.allclose(C[a, b], direct, rtol=1e-5)
    # natural continuations (a bar into the next bar of its dance) are among the cheapest joins
    nxt = [(m, m + 1) for m in range(len(lib) - 1) if lib.segments[m].dance == lib.segments[m + 1].dance]
    cont = np.array([C[m, k] for m, k in nxt])
    assert np.median(cont) < np.percentile(C, 10)
