import numpy as np
from scipy.spatial.transform import Rotation

from core.motion.bvh import read_bvh
from core.motion.kinematics import drop_static_root, forward_kinematics, joint_positions, resample
from core.motion.skeleton import Motion, Skeleton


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


def test_world_transforms_are_the_chain_of_each_joints_parents(loops):
    """A branching skeleton (two chains off the root, one three deep) with random local rotations,
    some stored unnormalised and one as zeros (the identity), and offsets that change per frame
    (a moving root): each joint's world rotation and position is its parents' applied in turn,
    from the root down, by scipy; by the compiled loop or numpy."""
    rng = np.random.default_rng(4)
    parents = np.array([-1, 0, 1, 2, 0, 4])
    T, J = 7, len(parents)
    skeleton = Skeleton([f"j{j}" for j in range(J)], parents, rng.normal(size=(J, 3)), [["Xrotation"]] * J)
    rotations = Rotation.random(T * J, random_state=5).as_quat().reshape(T, J, 4) * rng.uniform(0.5, 2, (T, J, 1))
    rotations[3, 2] = 0.0
    translations = np.broadcast_to(skeleton.offsets, (T, J, 3)).copy()
    translations[:, 0] = rng.normal(size=(T, 3))
    quats, positions = forward_kinematics(Motion(skeleton, 30.0, rotations, translations))
    for t in range(T):
        for j in range(J):
            chain = [j]
            while parents[chain[-1]] >= 0:
                chain.append(parents[chain[-1]])
            world, pos = Rotation.identity(), np.zeros(3)
            for k in chain[::-1]:  # root first
                pos = pos + world.apply(translations[t, k])
                local = rotations[t, k] if np.any(rotations[t, k]) else np.array([0.0, 0.0, 0.0, 1.0])
                world = world * Rotation.from_quat(local)
            assert (Rotation.from_quat(quats[t, j]) * world.inv()).magnitude() < 1e-12
            np.testing.assert_allclose(positions[t, j], pos, atol=1e-12)
