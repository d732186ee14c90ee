"""Foot contacts with hysteresis, and planted feet held by two-bone leg IK."""
import numpy as np
import pytest

from core.motion.feet import foot_contacts, hold_planted_feet, hysteresis
from core.motion.kinematics import joint_positions
from core.motion.skeleton import Motion


def test_hysteresis_starts_on_the_strict_test_and_ends_on_the_loose_one():
    start = np.array([0, 1, 0, 0, 0, 0, 1, 0, 0], bool)
    stay = np.array([0, 1, 1, 1, 0, 1, 1, 1, 0], bool)
    assert hysteresis(start, stay).astype(int).tolist() == [0, 1, 1, 1, 0, 0, 1, 1, 0]


def standing(demo_library, n=60):
    """The demo skeleton standing still with its knees bent (thighs 25 degrees forward, shins 50 back)."""
    from scipy.spatial.transform import Rotation
    sk, roles = demo_library.skeleton, demo_library.roles
    rotations = np.zeros((n, sk.n_joints, 4))
    rotations[..., 3] = 1.0
    for side in ("left", "right"):
        rotations[:, roles[f"{side}_hip"]] = Rotation.from_euler("x", -25, degrees=True).as_quat()
        rotations[:, roles[f"{side}_knee"]] = Rotation.from_euler("x", 50, degrees=True).as_quat()
        rotations[:, roles[f"{side}_foot"]] = Rotation.from_euler("x", -25, degrees=True).as_quat()
    translations = np.broadcast_to(sk.offsets, (n, sk.n_joints, 3)).copy()
    translations[:, 0] = [0.0, 90.0, 0.0]
    return rotations, translations


def test_a_foot_that_does_not_slide_is_left_exactly_as_it_is(demo_library):
    rotations, translations = standing(demo_library)
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    pos = joint_positions(motion)
    contacts = foot_contacts(pos, demo_library.roles, 30.0, motion.skeleton.scale())
    assert contacts.all()
    held = hold_planted_feet(motion, contacts, demo_library.roles)
    assert np.array_equal(held.rotations, motion.rotations)


def test_a_sliding_planted_foot_is_held_where_it_landed_with_the_legs_bones_intact(demo_library):
    rotations, translations = standing(demo_library)
    translations[:, 0, 0] += np.linspace(0, 8.0, len(translations))  # the body drifts 8 cm in 2 s
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    roles = demo_library.roles
    contacts = np.ones((len(rotations), 2), bool)
    held = hold_planted_feet(motion, contacts, roles)
    before, after = joint_positions(motion), joint_positions(held)
    for side in ("left", "right"):
        ankle, knee, hip = roles[f"{side}_foot"], roles[f"{side}_knee"], roles[f"{side}_hip"]
        assert np.abs(after[:, ankle] - before[0, ankle]).max() < 1e-6 * motion.skeleton.scale()
        for a, b in ((hip, knee), (knee, ankle)):
            length = np.linalg.norm(after[:, a] - after[:, b], axis=1)
            assert np.allclose(length, np.linalg.norm(before[0, a] - before[0, b]))
        # the foot keeps its world orientation, so the toe moves with the held ankle
        toe = roles[f"{side}_toe"]
        assert np.abs(after[:, toe] - before[0, toe]).max() < 1e-6 * motion.skeleton.scale()
    # the upper body still drifts: only the legs changed
    assert np.allclose(after[:, roles["head"]], before[:, roles["head"]])


def test_a_target_out_of_reach_stops_short_instead_of_snapping_the_knee(demo_library):
    rotations, translations = standing(demo_library, n=20)
    translations[:, 0, 1] += np.linspace(0, 30.0, len(translations))  # the body rises 30 cm: too far
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    roles = demo_library.roles
    held = joint_positions(hold_planted_feet(motion, np.ones((20, 2), bool), roles))
    hip, knee, ankle = roles["left_hip"], roles["left_knee"], roles["left_foot"]
    reach = np.linalg.norm(held[:, ankle] - held[:, hip], axis=1)
    leg = np.linalg.norm(held[0, knee] - held[0, hip]) + np.linalg.norm(held[0, ankle] - held[0, knee])
    assert reach.max() <= 0.999 * leg + 1e-6 and np.isfinite(held).all()


def test_stitched_dances_skate_less_than_their_sources(demo_library, demo_song_path):
    from core.project import Project
    p = Project(song_path=str(demo_song_path))
    p.library = demo_library
    p.generate()
    report = p.quality_report()
    assert report["foot_skating"] < report["foot_skating_sources"]
    assert report["foot_skating_library"] == pytest.approx(
        np.mean([__import__("core.quality", fromlist=["foot_skating"]).foot_skating(d.motion, demo_library.roles)
                 for d in demo_library.dances]))


def test_on_real_mocap_the_dance_skates_no_more_than_the_librarys_own_dances(shared_bvh_dir, tmp_path, demo_song_path):
    from core.library import build_library
    from core.project import Project
    for f in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    p = Project(song_path=str(demo_song_path))
    p.library = build_library(tmp_path, bpm=120)
    p.generate()
    report = p.quality_report()
    assert report["foot_skating"] <= report["foot_skating_library"]
    assert report["foot_skating"] <= report["foot_skating_sources"]


def test_a_rate_limited_correction_ramps_at_the_step_and_is_zero_where_it_must_be():
    from core.motion.feet import rate_limited
    wanted = np.zeros((40, 3))
    wanted[5:30, 0] = 10.0  # a hold of 10 from frame 5 to 29
    wanted[18:30, 0] = 16.0  # whose held point jumps by 6 at frame 18
    out = rate_limited(wanted, ~wanted.any(axis=1), step=2.0)[:, 0]
    assert out[:5].tolist() == [0.0] * 5 and out[30:].tolist() == [0.0] * 10
    assert out[5:11].tolist() == [2.0, 4.0, 6.0, 8.0, 10.0, 10.0]  # in at the step, capped by the zeros
    assert np.abs(np.diff(out)).max() <= 2.0 + 1e-12  # never a larger step, at the jump or the ends
    assert out[21] == pytest.approx(16.0) and out[29] == pytest.approx(2.0)


def test_a_hold_that_a_pinned_span_ends_early_lets_the_foot_go_at_a_contacts_speed(demo_library):
    """The body drifts 20 cm while the feet are planted; the second half may not be edited (a pin):
    the ankle leaves its held point no faster than SPEED_OFF, not in one frame."""
    from core.motion.feet import SPEED_OFF
    rotations, translations = standing(demo_library, n=90)
    translations[:, 0, 0] += np.linspace(0, 20.0, 90)
    motion = Motion(demo_library.skeleton, 30.0, rotations, translations)
    editable = np.arange(90) < 60
    held = joint_positions(hold_planted_feet(motion, np.ones((90, 2), bool), demo_library.roles, editable))
    ankle = demo_library.roles["left_foot"]
    steps = np.linalg.norm(np.diff(held[:, ankle], axis=0), axis=1)
    own = np.linalg.norm(np.diff(joint_positions(motion)[:, ankle], axis=0), axis=1).max()
    assert steps.max() <= SPEED_OFF * motion.skeleton.scale() / 30.0 + own + 1e-9
    assert np.allclose(held[60:, ankle], joint_positions(motion)[60:, ankle])  # the pinned half as it was
    assert np.abs(held[:20, ankle] - held[0, ankle]).max() < 1e-6 * motion.skeleton.scale()  # held before


@pytest.mark.parametrize("method", ["authoring", "similarity", "random", "features", "two-level"])
def test_on_real_captures_the_clean_up_moves_no_foot_faster_than_a_contact_near_a_seam(shared_bvh_dir, tmp_path,
                                                                                        method):
    """Every method with two pins on the Perfume captures (each with a click track as its music):
    near any seam, the clean-up adds at most a contact's speed limit to a heel's step from one
    frame to the next (a hold that ended in one frame once made the heels jump 37-54 cm)."""
    import soundfile as sf
    from conftest import SR, click_track
    from core.library import build_library
    from core.methods import METHODS
    from core.motion.feet import SPEED_OFF
    from core.project import Project
    from core.quality import near_seams
    from core.stitch import TRANSITION, assemble
    if METHODS[method].unavailable():
        pytest.skip(METHODS[method].unavailable())
    for f in sorted((shared_bvh_dir / "perfume").glob("*.bvh")):
        (tmp_path / f.name).symlink_to(f)
        sf.write(str(tmp_path / f"{f.stem}.wav"), click_track(bpm=128, seconds=33.0), SR)
    song = tmp_path / "song" / "song.wav"
    song.parent.mkdir()
    sf.write(str(song), click_track(bpm=124, seconds=30.0), SR)
    p = Project(song_path=str(song), method=method, method_parameters={"two-level": {"epochs": 2,
                                                                                   "autoencoder_epochs": 4}})
    lib = p.library = build_library(tmp_path)
    p.pins = {3: lib.segments[5].id, 8: lib.segments[30].id}
    plan = p.generate()
    heels = [lib.roles["left_foot"], lib.roles["right_foot"]]
    steps = {}
    for feet in (True, False):
        motion, seams = assemble(lib, plan, feet=feet)
        pos = joint_positions(motion)[:, heels]
        step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)  # [T - 1, 2]
        steps[feet] = step[near_seams(len(step), seams, int(np.ceil(TRANSITION * motion.fps)))]
    limit = SPEED_OFF * lib.skeleton.scale() / lib.fps
    assert steps[True].max() <= steps[False].max() + limit * (1 + 1e-6)
