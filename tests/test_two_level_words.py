"""Dance words: emphases found where a synthetic motion's hits are, words around them, the phase map."""
import numpy as np
import pytest

from core.methods.two_level.words import Word, dance_words, emphases, phase_frames

FPS = 30.0


def hits(keys: list[int], n_frames: int, joints: int = 6, seed: int = 0) -> np.ndarray:
    """Joint positions [T, J, 3]: the body moves between random poses, easing in and out
    (smoothstep), so it stops exactly at the key frames; the root travels steadily."""
    rng = np.random.default_rng(seed)
    frames = np.r_[0, keys, n_frames - 1]
    poses = rng.normal(size=(len(frames), joints, 3))
    poses[:, 0] = 0
    t = np.arange(n_frames)
    k = np.clip(np.searchsorted(frames, t, side="right") - 1, 0, len(frames) - 2)
    u = (t - frames[k]) / (frames[k + 1] - frames[k])
    s = u * u * (3 - 2 * u)
    out = poses[k] + s[:, None, None] * (poses[k + 1] - poses[k])
    return out + np.array([0.02, 0, 0.01]) * t[:, None, None]  # travel: not an emphasis


@pytest.mark.parametrize("seed", range(4))
def test_emphases_are_the_frames_where_the_body_stops_after_moving(seed):
    keys = [24, 45, 80, 101, 140]
    found = emphases(hits(keys, 170, seed=seed), FPS)
    assert len(found) == len(keys) and np.abs(found - keys).max() <= 1


def test_a_steady_motion_has_no_emphasis():
    t = np.arange(120) / 10
    hand = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)  # round and round, never stopping
    circle = np.stack([np.zeros_like(hand), hand, 2 * hand], axis=1)
    assert len(emphases(circle, FPS)) == 0


def test_words_hold_one_emphasis_each_and_cover_the_dance():
    words = dance_words(170, np.array([24, 45, 80]))
    assert [(w.start, w.stop, w.emphasis) for w in words] == [(0, 35, 24), (35, 63, 45), (63, 170, 80)]
    assert dance_words(50, np.zeros(0, int)) == [Word(0, 50, None)]


def test_the_phase_map_puts_the_emphasis_at_one_half():
    word = Word(100, 131, 110)  # emphasis 10 frames in, last frame 30 in
    assert phase_frames(word, np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 10.0, 30.0])
    assert phase_frames(word, np.array([0.25, 0.75])) == pytest.approx([5.0, 20.0])  # linear on each side
    connection = Word(0, 41, None)
    assert phase_frames(connection, np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 20.0, 40.0])
