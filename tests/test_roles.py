import pytest

from core.motion.bvh import read_bvh
from core.motion.kinematics import drop_static_root
from core.motion.roles import find_roles, mirror_pairs, name_side
from resources.demo import demo_skeleton


def named(sk):
    return {k: sk.names[v] for k, v in find_roles(sk).items()}


def test_perfume_shoulder_is_the_upper_arm(shared_bvh_dir):
    roles = named(read_bvh(shared_bvh_dir / "perfume" / "A_test.bvh").skeleton)
    assert roles["right_shoulder"] == "RightShoulder"
    assert roles["right_elbow"] == "RightElbow" and roles["right_hand"] == "RightWrist"
    assert roles["left_hip"] == "LeftHip" and roles["left_foot"] == "LeftAnkle"
    assert roles["chest"] == "Chest4" and roles["head"] == "Head"


def test_bandai_suffix_names_and_extra_root(shared_bvh_dir):
    sk = drop_static_root(read_bvh(shared_bvh_dir / "bandai" / "dataset-1_walk_happy_001.bvh")).skeleton
    roles = named(sk)
    assert roles["pelvis"] == "Hips"
    assert roles["left_shoulder"] == "UpperArm_L" and roles["right_hand"] == "Hand_R"
    assert roles["left_knee"] == "LowerLeg_L" and roles["right_toe"] == "Toes_R"


def test_roles_of_an_unnamed_skeleton_come_from_the_tree():
    sk = demo_skeleton()
    sk.names = [f"j{i}" for i in range(sk.n_joints)]  # no names to go by
    roles = find_roles(sk)
    ref = find_roles(demo_skeleton())
    assert roles == ref


@pytest.mark.parametrize("name, side", [("LeftArm", "left"), ("UpperArm_L", "left"), ("r_hip", "right"),
                                        ("RHand", "right"), ("mixamorig:RightFoot", "right"), ("Spine", None)])
def test_side_from_name(name, side):
    assert name_side(name) == side


def test_mirror_pairs_swap_sides_and_keep_the_midline():
    sk = demo_skeleton()
    partner = mirror_pairs(sk)
    assert sk.names[partner[sk.index("LeftForeArm")]] == "RightForeArm"
    assert partner[sk.index("Spine")] == sk.index("Spine")
