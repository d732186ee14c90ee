"""The relevance-feedback search (eq. 1-4)."""
import numpy as np
import pytest

from core.search import diversity, relevance, search_round, tau


def test_tau_decays_by_19_20_per_round():
    assert [tau(k) for k in range(25)] == pytest.approx([0.95 ** k for k in range(25)])


def direct_sim(lib, a, b):
    """Sim(a, b) = exp(-|s_a - s_b|^2 / sim_scale), one pair at a time."""
    d = lib.features.shape[a] - lib.features.shape[b]
    return float(np.exp(-(d @ d) / lib.features.sim_scale))


def greedy_eq1(lib, rel, shown, liked, k, count, rho):
    """Eq. 1-4 evaluated literally: each pick maximises rho rel + (1 - rho) Phi over unshown segments."""
    t = 0.95 ** k
    S, picks, scores = list(shown), [], []
    for _ in range(count):
        best, best_score = None, -np.inf
        for m in range(len(lib)):
            if m in S:
                continue
            min_d = min((1 - direct_sim(lib, m, i) for i in S), default=1.0)
            max_sim = max((direct_sim(lib, m, j) for j in liked), default=0.0)
            score = rho * rel[m] + (1 - rho) * (t * min_d + (1 - t) * max_sim)
            if score > best_score:
                best, best_score = m, score
        picks.append(best)
        scores.append(best_score)
        S.append(best)
    return picks, scores


@pytest.mark.parametrize("k, shown, liked", [(0, [], []), (1, [3, 40, 77], [40]), (7, [5, 6, 90], [6, 90]),
                                             (30, [12, 13, 14, 15], [13])])
def test_each_pick_maximises_equation_1_evaluated_directly(demo_library, k, shown, liked):
    rel = np.random.default_rng(k).random(len(demo_library))
    r = search_round(demo_library, rel, shown, liked, k, count=6, rho=0.5)
    picks, scores = greedy_eq1(demo_library, rel, shown, liked, k, 6, 0.5)
    assert r.candidates == picks and r.scores == pytest.approx(scores, rel=1e-6)


def test_diversity_is_the_mean_pairwise_distance(demo_library):
    segs = [0, 17, 50, 51, 120]
    pairs = [(a, b) for i, a in enumerate(segs) for b in segs[i + 1:]]
    assert diversity(demo_library, segs) == pytest.approx(np.mean([1 - direct_sim(demo_library, a, b)
                                                                   for a, b in pairs]))
    assert diversity(demo_library, [4]) == 0.0


def test_diversity_term_spreads_candidates_out(demo_library):
    rel = np.linspace(0, 1, len(demo_library))
    spread = search_round(demo_library, rel, [], [], 0, count=6, rho=0.0)
    by_relevance = search_round(demo_library, rel, [], [], 0, rho=1.0)
    assert by_relevance.candidates == list(range(len(demo_library) - 1, len(demo_library) - 7, -1))
    assert spread.diversity > by_relevance.diversity


def test_each_round_shows_new_segments(demo_library):
    rel = relevance(np.ones(8), 0, demo_library)
    shown = []
    for k in range(3):
        r = search_round(demo_library, rel, shown, [], k)
        assert not set(r.candidates) & set(shown)
        assert len(set(r.candidates)) == 6
        shown += r.candidates


def test_likes_pull_candidates_towards_the_liked_move(demo_library):
    rel = relevance(np.ones(8), 0, demo_library)
    liked = [10]
    r = search_round(demo_library, rel, liked, liked, 40, rho=0.2)  # tau = 0.13: the likes dominate
    near = demo_library.similarity(np.array(liked), np.array(r.candidates)).mean()
    baseline = demo_library.similarity(np.array(liked)).mean()
    assert near > baseline


def test_late_rounds_converge_more_than_early_ones(demo_library):
    rel = np.full(len(demo_library), 0.5)
    liked = [10, 11]
    early = search_round(demo_library, rel, liked, liked, 1, rho=0.0)
    late = search_round(demo_library, rel, liked, liked, 60, rho=0.0)
    s = lambda r: demo_library.similarity(np.array(liked), np.array(r.candidates)).max(axis=0).mean()
    assert s(late) > s(early)
    assert late.diversity < early.diversity


def test_relevance_prefers_energy_that_matches_loudness(demo_library):
    quiet_loud = np.array([0.1, 1.0])
    w = demo_library.features.intensity
    loud = relevance(quiet_loud, 1, demo_library)
    assert loud[np.argmax(w)] == pytest.approx(1.0)
    assert relevance(quiet_loud, 0, demo_library)[np.argmin(w)] > loud[np.argmin(w)]


def test_count_outside_4_to_8_is_refused(demo_library):
    with pytest.raises(ValueError):
        search_round(demo_library, np.zeros(len(demo_library)), [], [], 0, count=3)


def test_disallowed_segments_are_never_shown(demo_library):
    allowed = np.zeros(len(demo_library), bool)
    allowed[:5] = True
    r = search_round(demo_library, np.zeros(len(demo_library)), [], [], 0, count=6, allowed=allowed)
    assert sorted(r.candidates) == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("sorted_first", [16, 2048])  # 16: the order is extended as the scan reads past it
@pytest.mark.parametrize("k, shown, liked", [(0, [], []), (2, [3, 40, 77, 5, 9], [40, 9]), (12, [1, 2], [2])])
def test_the_lazy_greedy_over_many_blocks_picks_what_equation_1_picks(monkeypatch, k, shown, liked, sorted_first):
    import core.search
    from resources.synthetic_library import random_library
    lib = random_library(600, seed=k)
    monkeypatch.setattr(core.search, "LAZY_BLOCK", 16)  # many blocks, so the bound must stop the scan
    monkeypatch.setattr(core.search, "SORTED_FIRST", sorted_first)
    rel = np.random.default_rng(k).random(len(lib))
    r = search_round(lib, rel, shown, liked, k, count=8, rho=0.4)
    picks, scores = greedy_eq1(lib, rel, shown, liked, k, 8, 0.4)
    assert r.candidates == picks and r.scores == pytest.approx(scores, rel=1e-6)
