"""Stitching a plan into one dance: timing, seams, ground contact."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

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


def test_a_constant_velocity_motion_stays_constant_across_bars_seams_and_the_dance_end(tmp_path):
    """A dancer gliding at constant speed with one arm turning at a constant rate, cut into bars
    and played slower (bars of 2.2 s from 2 s segments): every frame step is the same, so nothing
    holds at the end of a bar and no seam needs a correction."""
    from core.library import build_library
    from core.motion.bvh import write_bvh
    from core.motion.skeleton import Motion
    from resources.demo import demo_skeleton
    sk = demo_skeleton()
    n, fps = 240, 30.0
    translations = np.broadcast_to(sk.offsets, (n, sk.n_joints, 3)).copy()
    translations[:, 0] = np.array([0.0, 95.0, 0.0]) + np.outer(np.arange(n), [0.0, 0.0, 1.5])
    rotvec = np.zeros((n, sk.n_joints, 3))
    rotvec[:, sk.index("LeftArm"), 0] = np.radians(0.8) * np.arange(n)
    rotations = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_quat().reshape(n, -1, 4)
    write_bvh(tmp_path / "glide.bvh", Motion(sk, fps, rotations, translations))
    lib = build_library(tmp_path, bpm=120, use_cache=False)
    assert [s.stop for s in lib.segments] == [60, 120, 180, 240]  # the last bar ends the dance
    bars = np.stack([np.arange(4) * 2.2, np.arange(1, 5) * 2.2], axis=1)
    motion, seams = assemble(lib, bar_placements(lib, [0, 1, 2, 3], bars), duration=bars[-1, 1])
    frames = slice(0, int(np.ceil(bars[-1, 1] * fps)) - 1)
    root_step = np.diff(motion.translations[frames, 0], axis=0)
    assert np.allclose(root_step, [0.0, 0.0, 1.5 / 1.1], atol=1e-6)
    arm = Rotation.from_quat(motion.rotations[frames, sk.index("LeftArm")])
    turn = (arm[:-1].inv() * arm[1:]).magnitude()
    assert np.allclose(turn, np.radians(0.8) / 1.1, atol=1e-6)


def test_a_slerp_join_cross_fades_the_earlier_motion_continued_into_the_later_begun_early(demo_library):
    from scipy.spatial.transform import Slerp
    from core.motion.kinematics import resample
    from core.plan import Placement
    lib = demo_library
    d0, d1 = lib.dances[0], lib.dances[3]
    a = Placement(0.0, 2.0, d0.name, False, 1.0, 3.0, blend_out=0.3)
    b = Placement(2.0, 4.0, d1.name, False, 5.0, 7.0, blend_in=0.3, join="slerp")
    dance, _ = assemble(lib, [a, b], feet=False)
    fps = lib.fps
    seam = int(np.ceil(2.0 * fps - 1e-9))  # b's first frame (the library's fps is not exactly 30)
    frames = np.arange(seam - int(round(0.3 * fps)), seam + int(round(0.3 * fps)))
    w = (frames - frames[0] + 0.5) / len(frames)
    ra = resample(d0.motion, a.source_times(frames / fps)).rotations  # a continued past its end
    rb = resample(d1.motion, b.source_times(frames / fps)).rotations  # b begun before its start
    for j in (3, 7, 14):  # joints below the root: no heading turn applies to them
        expected = np.array([Slerp([0, 1], Rotation.from_quat([ra[k, j], rb[k, j]]))(w[k]).as_quat()
                             for k in range(len(frames))])
        got = dance.rotations[frames, j]
        assert np.minimum(np.abs(got - expected).max(axis=1), np.abs(got + expected).max(axis=1)).max() < 1e-6
    # outside the window each placement plays as it is
    inside_b = int(round(3.0 * fps))
    assert np.allclose(dance.rotations[inside_b, 7], resample(d1.motion, b.source_times(np.array([3.0]))).rotations[0, 7])


def test_the_standing_foot_heights_are_the_librarys_own(demo_library, monkeypatch):
    """Contacts are measured from heights of the library, not of the dance being stitched, so a
    stretch of a dance finds the same contacts whatever else the plan holds."""
    import core.stitch
    from core.library import load_library
    from core.motion.feet import standing_heights
    from resources.demo import demo_library_path
    monkeypatch.setattr(core.stitch, "STANDING_FRAMES", 10 ** 9)  # every frame counts
    lib = load_library(demo_library_path())  # its own, uncached, standing heights
    every = np.concatenate([joint_positions(d.motion) for d in lib.dances])
    assert np.allclose(core.stitch.library_standing(lib), standing_heights(every, lib.roles))


def same_rotations(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """Quaternions [..., 4] a and b are the same rotations within ``tol`` (q and -q are one)."""
    sign = np.where((a * b).sum(axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return bool(np.abs(a * sign - b).max() < tol)


def reuses_matching_whole_stitches(lib, song_path, seed: int, pins: int) -> int:
    """Set ``pins`` random pins one after another, generating after each; stitch each dance from
    the last one and check it against a whole stitch of the same plan. Returns how many of those
    stitches reused the last one."""
    from core.project import Project, set_pin
    from core.stitch import stitch
    p = Project(song_path=str(song_path))
    p.library = lib
    p.generate()
    duration = p.song.features.duration
    last = stitch(lib, p.plan, duration=duration)
    rng = np.random.default_rng(seed)
    reused = 0
    for q in rng.permutation(p.song.n_bars)[:pins]:
        p.history.push(set_pin(p, int(q), lib.segments[int(rng.integers(len(lib)))].id))
        p.generate()
        again = stitch(lib, p.plan, duration=duration, previous=last)
        whole = stitch(lib, p.plan, duration=duration)
        assert same_rotations(again.motion.rotations, whole.motion.rotations, 1e-6)
        assert np.abs(again.motion.translations - whole.motion.translations).max() < 1e-6 * lib.skeleton.scale()
        assert np.abs(again.positions - whole.positions).max() < 1e-6 * lib.skeleton.scale()
        assert np.array_equal(again.seams, whole.seams)
        reused += again.recomputed < whole.recomputed
        last = again
    return reused


def test_a_stitch_reusing_the_last_one_equals_a_whole_stitch(demo_library, demo_song_path):
    """Pins set one after another change a few bars each: each dance is stitched from the last one
    (joins made again around the change, later frames moved rigidly, feet held again over every
    contact reaching the change) and matches a whole stitch of the same plan."""
    assert reuses_matching_whole_stitches(demo_library, demo_song_path, seed=4, pins=12) >= 3


def test_a_stitch_reusing_the_last_one_equals_a_whole_stitch_on_real_captures(shared_bvh_dir, demo_song_path,
                                                                            tmp_path):
    """The same on the Perfume captures (mirrored, 128 bpm), whose turns wrap past half a turn,
    so the root's quaternions may come out with the other sign: the same rotations."""
    import shutil
    from core.library import build_library
    for f in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        shutil.copy(f, tmp_path / f.name)
    lib = build_library(tmp_path, bpm=128.0, mirror=True)
    # the exact constrained fill may move bars far from a pin (the repetition rule reaches across
    # the dance), so the pins are drawn where some of these stitches still have few bars to redo
    assert reuses_matching_whole_stitches(lib, demo_song_path, seed=3, pins=8) >= 2
