"""The relevance-feedback search (eq. 1-4)."""
import numpy as np
import pytest

from core.search import diversity, relevance, search_round, tau


def test_tau_decays_by_19_20_per_round():
    assert tau(0) == 1.0
    assert tau(3) == pytest.approx((19 / 20) ** 3)


def test_first_round_is_purely_relevance_and_diversity(demo_library):
    rel = np.linspace(0, 1, len(demo_library))
    r = search_round(demo_library, rel, [], [], 0, count=6, rho=1.0)
    # with rho = 1 only relevance counts: the six most relevant segments
    assert sorted(r.candidates) == list(range(len(demo_library) - 6, len(demo_library)))


def test_diversity_term_spreads_candidates_out(demo_library):
    rel = np.zeros(len(demo_library))
    spread = search_round(demo_library, rel, [], [], 0, count=6, rho=0.0)
    by_relevance = search_round(demo_library, np.linspace(0, 1, len(demo_library)), [], [], 0, rho=1.0)
    assert spread.diversity > by_relevance.diversity
    assert spread.diversity == pytest.approx(diversity(demo_library, spread.candidates))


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
