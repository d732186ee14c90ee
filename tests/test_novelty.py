"""Music frame features and audio novelty (Foote): boundaries, snapping, cross-correlation lags."""
import numpy as np
import pytest

from core.music.features import N_FEATURES, frame_features, frame_rate, normaliser, span_means
from core.music.novelty import best_lag, novelty, snap_to_grid

SR = 22050


def sectioned_song(seed=0):
    """Five sections of different timbre and pitch; returns samples and the section-change times."""
    rng = np.random.default_rng(seed)
    parts, t0, changes = [], 0.0, []
    for i, (f, d) in enumerate([(220, 7.3), (660, 5.1), (330, 6.2), (880, 4.4), (150, 8.0)]):
        t = np.arange(int(d * SR)) / SR
        tone = np.sin(2 * np.pi * f * t) + 0.3 * np.sin(2 * np.pi * 2.5 * f * t)
        beats = 0.5 * (np.sin(2 * np.pi * 2 * t) > 0.95)  # a little rhythm, the same in every section
        noise = 0.2 * rng.standard_normal(len(t)) if i % 2 else 0.0
        parts.append(tone + beats + noise)
        t0 += d
        changes.append(t0)
    return np.concatenate(parts).astype(np.float32), np.array(changes[:-1])


def test_frames_are_62_5_ms_and_hold_the_30_features():
    y = np.sin(2 * np.pi * 440 * np.arange(3 * SR) / SR).astype(np.float32)
    frames = frame_features(y, SR)
    assert frames.shape == (48, N_FEATURES) and frame_rate(SR) == pytest.approx(16.0, rel=1e-3)
    chroma, centroid = frames[10, :12], frames[10, 13]
    assert int(np.argmax(chroma)) == 9  # A
    assert centroid == pytest.approx(440, rel=0.05)


def test_novelty_boundaries_land_on_the_section_changes():
    y, changes = sectioned_song()
    frames = frame_features(y, SR)
    mean, std = normaliser(frames)
    nov = novelty((frames - mean) / std, frame_rate(SR))
    assert len(nov.boundaries) == len(changes)
    assert np.abs(nov.boundaries - changes).max() < 0.25


def test_segments_tile_the_span_between_boundaries():
    y, changes = sectioned_song()
    frames = frame_features(y, SR)
    mean, std = normaliser(frames)
    segs = novelty((frames - mean) / std, frame_rate(SR)).segments(0.0, 31.0)
    assert segs[0, 0] == 0.0 and segs[-1, 1] == 31.0 and np.allclose(segs[1:, 0], segs[:-1, 1])


def test_a_steady_groove_has_no_boundaries():
    from conftest import click_track
    t = np.arange(20 * SR) / SR
    y = click_track(120, 20.0) + 0.2 * np.sin(2 * np.pi * 220 * t) + 0.02 * np.random.default_rng(1).standard_normal(len(t))
    y = y.astype(np.float32)
    frames = frame_features(y, SR)
    mean, std = normaliser(frames)
    assert len(novelty((frames - mean) / std, frame_rate(SR)).boundaries) == 0


@pytest.mark.parametrize("shift", [0, 7, 23, 40])
def test_cross_correlation_finds_the_lag_of_a_shifted_copy(shift):
    rng = np.random.default_rng(shift)
    signal = rng.random(200)
    reference = signal[shift:shift + 100]
    assert best_lag(reference, signal) == shift
    assert best_lag(reference, signal, lags=np.array([3, shift, 60])) == shift


def test_snapping_moves_boundaries_to_the_nearest_grid_line():
    assert np.allclose(snap_to_grid(np.array([1.9, 4.2, 4.3, 9.0]), np.arange(0, 10.1, 2.0)), [2.0, 4.0, 8.0])


def test_span_means_average_the_frames_inside_each_span():
    frames = np.arange(32, dtype=float)[:, None] * np.ones((1, 2))
    assert np.allclose(span_means(frames, 16.0, np.array([[0.0, 0.5], [1.0, 2.0]])), [[3.5, 3.5], [23.5, 23.5]])
