import numpy as np

from core.motion.bvh import read_bvh
from core.motion.kinematics import drop_static_root, joint_positions, resample


def test_dropping_a_static_root_keeps_every_joint_in_place(shared_bvh_dir):
    motion = read_bvh(shared_bvh_dir / "bandai" / "dataset-1_bow_active_001.bvh")
    dropped = drop_static_root(motion)
    assert dropped.skeleton.names[0] == "Hips"
    assert dropped.skeleton.n_joints == motion.skeleton.n_joints - 1
    assert np.allclose(joint_positions(dropped), joint_positions(motion)[:, 1:], atol=1e-6)


def test_resampling_at_the_frame_times_returns_the_frames(demo_library):
    motion = demo_library.dances[0].motion.frames(0, 20)
    again = resample(motion, np.arange(20) / motion.fps)
    assert np.allclose(joint_positions(again), joint_positions(motion), atol=1e-9)


def test_resampling_halfway_lies_between_frames(demo_library):
    motion = demo_library.dances[0].motion.frames(0, 20)
    mid = resample(motion, (np.arange(19) + 0.5) / motion.fps)
    pos, mpos = joint_positions(motion), joint_positions(mid)
    assert np.abs(mpos - 0.5 * (pos[:-1] + pos[1:])).max() < 0.01 * motion.skeleton.scale()


def test_quaternion_products_and_rotations_agree_with_scipy():
    from scipy.spatial.transform import Rotation
    from core.motion.kinematics import quat_multiply, quat_rotate
    a, b = Rotation.random(50, random_state=1), Rotation.random(50, random_state=2)
    v = np.random.default_rng(3).standard_normal((50, 3))
    ours = Rotation.from_quat(quat_multiply(a.as_quat(), b.as_quat()))
    assert np.allclose((ours * (a * b).inv()).magnitude(), 0, atol=1e-12)
    assert np.allclose(quat_rotate(a.as_quat(), v), a.apply(v), atol=1e-12)
