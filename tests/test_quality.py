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


def test_step_ratios_compare_every_step_with_the_fastest_source_step_and_skip_the_seams():
    """Two joints moving 1 and 4 units a frame in the sources; the dance moves them as the
    sources do but for a 6-unit snap of joint 0 at frame pair 20 and a jump at seam 30."""
    from core.quality import source_steps, step_ratios, worst_moments
    T = 50
    sources = np.zeros((T, 2, 3))
    sources[:, 0, 0] = np.arange(T) * 1.0
    sources[:, 1, 0] = np.arange(T) * 4.0
    sources[30:, :, 2] += 100.0  # the cut between two placements: not a motion
    dance = sources.copy()
    dance[21:, 0, 0] += 5.0  # joint 0 steps 6 from frame 20 to 21
    dance[30:, :, 2] += 50.0  # a jump at the seam, which the seam ratio measures instead
    seams = np.array([30])
    assert source_steps(sources, seams) == pytest.approx(4.0)
    ratios = step_ratios(dance, seams, source_steps(sources, seams))
    assert ratios[20, 0] == pytest.approx(1.5) and ratios[29].tolist() == [0.0, 0.0]
    assert ratios.max() == pytest.approx(1.5) and ratios[25].tolist() == pytest.approx([0.25, 1.0])
    moments = worst_moments(ratios, fps=10.0, names=["Snapped", "Steady"], n=2)
    assert moments[0] == {"time": pytest.approx(2.1), "joint": "Snapped", "ratio": pytest.approx(1.5)}
    assert abs(moments[1]["time"] - 2.1) >= 0.5 and moments[1]["joint"] == "Steady"


def test_the_report_of_a_stitched_dance_flags_a_snap_inserted_between_seams(demo_library, demo_song_path):
    from core.project import Project
    from core.quality import dance_report
    p = Project(song_path=str(demo_song_path))
    p.library = demo_library
    plan = p.generate()
    dance = p.stitched()
    clean = dance_report(demo_library, plan, dance.motion, dance.seams, p.song.grid.beats)
    # the left arm turned by 60 degrees for one frame, halfway between two seams
    frame = int((dance.seams[4] + dance.seams[5]) // 2)
    rotations = dance.motion.rotations.copy()
    arm = demo_library.roles["left_shoulder"]
    from scipy.spatial.transform import Rotation
    rotations[frame, arm] = (Rotation.from_euler("z", 60, degrees=True) * Rotation.from_quat(rotations[frame, arm])).as_quat()
    snapped = Motion(dance.motion.skeleton, dance.motion.fps, rotations, dance.motion.translations)
    report = dance_report(demo_library, plan, snapped, dance.seams, p.song.grid.beats)
    assert report["largest_step_ratio"] > max(clean["largest_step_ratio"], 1.1) + 0.5
    assert report["acceleration_p99_ratio"] >= clean["acceleration_p99_ratio"]
    worst = report["worst_moments"][0]
    assert abs(worst["time"] - frame / dance.motion.fps) <= 1.5 / dance.motion.fps
    assert worst["joint"] in demo_library.skeleton.names[arm:arm + 4]  # the arm or a joint below it
    assert report["seam_step_ratio"] == pytest.approx(clean["seam_step_ratio"])  # no seam near it
