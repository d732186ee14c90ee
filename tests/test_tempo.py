"""Tempo sanity: a tracker's tempo against its octave and 2:3 / 3:2 alternatives."""
import numpy as np
import pytest

from core.music.analysis import HOP
from core.music.tempo import grid_fit, onset_peaks, tempo_candidates, tempo_prior
from resources.rhythm import SR, render_song


def onset_envelope(y):
    import librosa
    return librosa.onset.onset_strength(y=y, sr=SR, hop_length=HOP)


def test_the_prior_prefers_dance_tempi_and_is_symmetric_in_octaves():
    assert tempo_prior(115.0) == pytest.approx(1.0)
    assert tempo_prior(57.5) == pytest.approx(tempo_prior(230.0))
    assert tempo_prior(120.0) > tempo_prior(60.0) > tempo_prior(30.0)


def test_grid_fit_of_pulses_on_every_tenth_frame():
    envelope = np.zeros(400)
    envelope[5::10] = 1.0
    peaks = onset_peaks(envelope)
    assert np.array_equal(peaks, np.arange(5, 400, 10))
    assert grid_fit(envelope, np.arange(5, 400, 10), peaks) == pytest.approx((1.0, 1.0))
    precision, recall = grid_fit(envelope, np.arange(5, 400, 20), peaks)  # half tempo misses every other pulse
    assert precision == pytest.approx(1.0) and recall == pytest.approx(0.5)
    precision, recall = grid_fit(envelope, np.arange(5, 400, 5), peaks)  # double tempo: 39 of its 79 beats on silence
    assert precision == pytest.approx(40 / 79) and recall == pytest.approx(1.0)


@pytest.fixture(scope="module")
def rock_170():
    song = render_song("rock", 170, 4, n_bars=16, seed=3, drift=0.02, jitter=0.008)
    return song, onset_envelope(song.samples)


@pytest.mark.parametrize("estimate", [170 * 2 / 3, 85.0], ids=["two-to-three", "half-tempo"])
def test_a_wrong_estimate_of_a_170_bpm_song_is_repaired(rock_170, estimate):
    song, envelope = rock_170
    best = tempo_candidates(envelope, SR, HOP, estimate)[0]
    assert best.bpm == pytest.approx(170, rel=0.03)
    beats = best.beat_frames * HOP / SR
    assert np.median(np.min(np.abs(beats[:, None] - song.beats[None]), axis=1)) < 0.03


def test_a_double_tempo_estimate_of_a_waltz_is_halved():
    song = render_song("waltz", 84, 3, n_bars=16, seed=4, drift=0.02, jitter=0.008)
    best = tempo_candidates(onset_envelope(song.samples), SR, HOP, 168.0)[0]
    assert best.bpm == pytest.approx(84, rel=0.03)


def test_candidates_stay_in_the_trackable_range():
    envelope = onset_envelope(render_song("click", 180, 4, n_bars=8).samples)
    assert all(55 <= c.bpm <= 215 for c in tempo_candidates(envelope, SR, HOP, 180.0))
    assert {round(c.bpm) for c in tempo_candidates(envelope, SR, HOP, 180.0)} == {180, 90, 120}
