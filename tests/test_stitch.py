"""Stitching a plan into one dance: timing, seams, ground contact."""
import numpy as np
import pytest

from core.fill import Filler
from core.motion.kinematics import joint_positions
from core.stitch import assemble, bar_placements


@pytest.fixture(scope="module")
def dance(demo_library, demo_song_path):
    from core.music.analysis import analyze_song
    song = analyze_song(demo_song_path)
    bars = song.grid.bars
    plan = Filler(demo_library, song.bar_climax, bars[:, 1] - bars[:, 0]).solve({})
    motion, seams = assemble(demo_library, bar_placements(demo_library, plan.segments, bars),
                             duration=song.features.duration)
    return motion, seams, bars, song


def test_dance_lasts_the_song_and_seams_sit_on_bar_lines(dance):
    motion, seams, bars, song = dance
    assert motion.duration == pytest.approx(song.features.duration, abs=2 / motion.fps)
    assert np.allclose(seams / motion.fps, bars[1:, 0], atol=1 / motion.fps)


def test_seams_are_no_jumpier_than_the_motion_inside_bars(dance, demo_library):
    motion, seams, _, _ = dance
    pos = joint_positions(motion)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=1)  # [T-1]
    at_seams = step[seams - 1]
    inside = np.delete(step, np.concatenate([seams - 2, seams - 1, seams]))
    assert at_seams.max() < 1.5 * np.percentile(inside, 99.5)


def test_unblended_concatenation_would_jump(demo_library, dance):
    motion, seams, bars, _ = dance
    placements = bar_placements(demo_library, [0, 60, 120], bars[:3])
    raw, _ = assemble(demo_library, placements, join="cut")
    smooth, s2 = assemble(demo_library, placements)
    jump = lambda m, s: np.linalg.norm(np.diff(joint_positions(m), axis=0), axis=-1).max(axis=1)[s - 1].max()
    assert jump(smooth, s2) < jump(raw, s2)


def test_feet_stay_on_the_ground(dance, demo_library):
    motion, _, _, _ = dance
    feet = [demo_library.roles[k] for k in ("left_toe", "right_toe", "left_foot", "right_foot")]
    low = joint_positions(motion)[:, feet, 1].min(axis=1)
    scale = motion.skeleton.scale()
    assert np.percentile(np.abs(low), 50) < 0.01 * scale
    assert low.min() > -0.03 * scale


def test_planted_feet_do_not_slide_more_at_seams_than_inside(dance, demo_library):
    from core.quality import foot_skating
    motion, seams, _, _ = dance
    skate = foot_skating(motion, demo_library.roles, per_frame=True)
    near = np.zeros(len(skate), bool)
    for s in seams:
        near[max(0, s - 5):s + 5] = True
    assert skate[near].mean() <= 1.5 * skate[~near].mean() + 1e-3


def test_root_heading_continues_across_seams(dance, demo_library):
    from core.motion.features import headings
    motion, seams, _, _ = dance
    yaw = np.unwrap(headings(joint_positions(motion), demo_library.roles))
    turn = np.abs(np.diff(yaw))
    assert turn[seams - 1].max() < np.radians(10)
