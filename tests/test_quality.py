"""Dance metrics on constructed motions whose right answers are known."""
import numpy as np
import pytest

from core.motion.roles import find_roles
from core.motion.skeleton import Motion
from core.quality import beat_metrics, diversity, evaluate, foot_skating, seam_quality
from resources.demo import demo_skeleton

FPS = 60.0


def still_dancer(seconds=8.0):
    sk = demo_skeleton()
    T = int(seconds * FPS)
    rotations = np.zeros((T, sk.n_joints, 4))
    rotations[..., 3] = 1
    translations = np.broadcast_to(sk.offsets, (T, sk.n_joints, 3)).copy()
    translations[:, 0] = [0, 92.0, 0]  # feet on the ground (legs reach 95 cm down, toes 8 cm further)
    return Motion(sk, FPS, rotations, translations), find_roles(sk)


def test_a_motion_that_stops_on_every_beat_hits_every_beat():
    motion, roles = still_dancer()
    t = np.arange(motion.n_frames) / FPS
    beat = 0.5
    motion.translations[:, 0, 0] = 20 * np.cos(np.pi * t / beat)  # at rest exactly on each beat
    music = np.arange(0, 8.0, beat)
    m = evaluate(motion, roles, music)
    assert m["beat_hit_rate"] == pytest.approx(1.0)
    assert m["beat_alignment_score"] > 0.99
    assert m["beat_coverage"] == pytest.approx(1.0, abs=0.15)


def test_a_motion_that_never_stops_has_no_kinematic_beats():
    motion, roles = still_dancer()
    motion.translations[:, 0, 2] = np.arange(motion.n_frames) / FPS * 50  # steady walk-through
    m = evaluate(motion, roles, np.arange(0, 8.0, 0.5))
    assert m["kinematic_beats"] == 0 and m["beat_coverage"] == 0.0


def test_beat_metrics_known_answer():
    m = beat_metrics(np.array([1.0, 2.05, 3.3]), np.array([1.0, 2.0, 3.0, 4.0]), tolerance=0.1, sigma=0.1)
    assert m["beat_coverage"] == pytest.approx(0.75)
    assert m["beat_hit_rate"] == pytest.approx(2 / 3)
    expected = np.mean(np.exp(-np.array([0.0, 0.05, 0.3]) ** 2 / (2 * 0.01)))
    assert m["beat_alignment_score"] == pytest.approx(expected)


def test_a_jump_at_a_seam_shows_in_seam_quality():
    motion, _ = still_dancer()
    t = np.arange(motion.n_frames) / FPS
    motion.translations[:, 0, 0] = 10 * np.sin(2 * np.pi * t)
    smooth = seam_quality(motion, np.array([240]))
    motion.translations[240:, 0, 0] += 15
    jumpy = seam_quality(motion, np.array([240]))
    assert smooth["seam_jump_ratio"] < 1.2
    assert jumpy["seam_jump_ratio"] > 5 and jumpy["seam_acceleration_ratio"] > 5


def test_foot_skating_measures_sliding_in_contact():
    motion, roles = still_dancer()
    assert foot_skating(motion, roles) == pytest.approx(0.0, abs=1e-9)
    motion.translations[:, 0, 0] = np.arange(motion.n_frames) / FPS * 30  # slides 30 cm/s, feet down
    expected = 30 / motion.skeleton.scale()
    assert foot_skating(motion, roles) == pytest.approx(expected, rel=0.02)


def test_diversity_is_the_mean_pairwise_distance():
    assert diversity(np.array([[0.0, 0], [3, 4], [0, 0]])) == pytest.approx((5 + 0 + 5) / 3)
