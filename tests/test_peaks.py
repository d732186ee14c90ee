"""Peaks found by the rules of scipy.signal.find_peaks, checked against scipy's own."""
import numpy as np
import pytest
from scipy.signal import find_peaks as scipy_find_peaks

from core.peaks import find_peaks, local_maxima, prominences


def signals():
    """Noise, smooth motion-like curves, and curves with flat tops and flat stretches (plateaus
    at the ends too), each with distinct peak heights, so the order of equal heights never
    decides."""
    rng = np.random.default_rng(0)
    for T in (3, 5, 40, 700, 5000):
        yield rng.random(T)
        t = np.linspace(0, 30, T)
        yield np.sin(t) + 0.3 * np.sin(3.7 * t + 1) + 0.05 * rng.random(T)
        yield np.round(np.convolve(rng.random(T + 4), np.ones(5) / 5, "valid") * 8) / 8 + 1e-3 * np.arange(T)
    yield np.r_[2.0, 2.0, 1.0, 3.0, 3.0, 3.0, 0.5, 4.0, 4.0]


@pytest.mark.parametrize("distance, prominence", [(1, None), (3, None), (17, None), (1, 0.2), (4, 0.05), (9, 0.5)])
def test_the_peaks_are_scipys(distance, prominence):
    for x in signals():
        expected, _ = scipy_find_peaks(x, distance=distance, prominence=prominence)
        np.testing.assert_array_equal(find_peaks(x, distance=distance, prominence=prominence), expected)


def test_a_flat_top_is_one_peak_at_its_middle_and_the_ends_are_never_peaks():
    x = np.array([5.0, 1.0, 3.0, 3.0, 3.0, 3.0, 2.0, 4.0, 4.0])
    np.testing.assert_array_equal(local_maxima(x), [3])


def test_prominence_is_the_height_above_the_higher_of_the_two_lowest_sides():
    # peak 4 at 3: left side reaches the start (lowest 0), right side stops at 9 (lowest 1)
    x = np.array([0.0, 2.0, 1.0, 4.0, 1.0, 3.0, 2.0, 9.0, 0.0])
    np.testing.assert_allclose(prominences(x, np.array([1, 3, 5])), [1.0, 3.0, 1.0])


def test_of_peaks_closer_than_the_distance_the_highest_are_kept_first():
    x = np.array([0, 5, 0, 6, 0, 7, 0, 1, 0, 8, 0], float)  # peaks 1, 3, 5, 7, 9
    np.testing.assert_array_equal(find_peaks(x, distance=3), [1, 5, 9])


def test_the_kinematic_beats_of_real_captures_are_scipys(shared_bvh_dir):
    """Every shared real capture: the smoothed joint speed's minima, as the quality report finds
    them, are the ones scipy finds with the same distance and prominence."""
    from core.motion.bvh import read_bvh
    from core.motion.features import kinematic_beats, mean_speed
    from core.motion.kinematics import joint_positions
    files = sorted(shared_bvh_dir.glob("*/*.bvh"))
    assert files
    for path in files:
        motion = read_bvh(path)
        positions, scale = joint_positions(motion), motion.skeleton.scale()
        speed = mean_speed(positions, motion.fps, scale)
        depth = 0.05 * max(float(np.percentile(speed, 95)), 1e-9)
        expected, _ = scipy_find_peaks(-speed, distance=max(1, int(round(0.1 * motion.fps))), prominence=depth)
        np.testing.assert_array_equal(kinematic_beats(positions, motion.fps, scale), expected, err_msg=path.name)
