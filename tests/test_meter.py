"""Meter detection: 3 or 4 beats per bar from bar-length repetition and accents."""
import numpy as np
import pytest

from core.music.meter import accent_contrast, detect_meter, lag_distances, rhythm_profiles


def periodic_profiles(period, n=96, seed=0):
    rng = np.random.default_rng(seed)
    pattern = rng.standard_normal((period, 12))
    return pattern[np.arange(n) % period] + 0.05 * rng.standard_normal((n, 12))


def test_accent_contrast_of_one_accent_per_bar():
    accent = np.array([1.0, 0, 0] * 8)
    assert accent_contrast(accent, 3) == pytest.approx(2.0)  # (1 - 1/3) / (1/3)
    assert accent_contrast(np.ones(12), 4) == pytest.approx(0.0)


def test_lag_distances_vanish_at_multiples_of_the_period():
    d = lag_distances(periodic_profiles(3))
    assert np.all(d[[2, 5, 8, 11]] < 0.3) and np.all(d[[0, 1, 3, 4]] > 1.0)


def test_rhythm_profiles_sample_four_points_per_beat():
    onsets = np.arange(40, dtype=float)[None].repeat(2, axis=0)
    profiles = rhythm_profiles(onsets, np.array([0, 8, 16]))
    assert profiles.shape == (2, 8)
    # beat 0 samples frames 0, 2, 4, 6 in both bands, beat 1 frames 8 .. 14; each column's spread is 4
    np.testing.assert_allclose(profiles * 4, [[0, 0, 2, 2, 4, 4, 6, 6], [8, 8, 10, 10, 12, 12, 14, 14]])


@pytest.mark.parametrize("meter", [3, 4])
def test_a_pattern_repeating_every_bar_gives_its_meter(meter):
    accent = np.tile([1.0] + [0.3] * (meter - 1), 96 // meter)
    estimate = detect_meter(periodic_profiles(meter), accent)
    assert estimate.beats_per_bar == meter and estimate.confidence > 0.9


def test_music_without_a_bar_pattern_has_low_confidence():
    rng = np.random.default_rng(1)
    estimate = detect_meter(rng.standard_normal((96, 12)), rng.uniform(0.9, 1.1, 96))
    assert estimate.confidence < 0.3


def test_a_trackers_choice_is_kept_and_disagreeing_evidence_means_no_confidence():
    estimate = detect_meter(periodic_profiles(3), np.tile([1.0, 0.3, 0.3], 32), choice=4)
    assert estimate.beats_per_bar == 4 and estimate.confidence == 0.0
