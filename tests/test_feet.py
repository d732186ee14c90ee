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
