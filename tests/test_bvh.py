"""BVH reading and writing, checked against the shared real files and two independent parsers."""
import numpy as np
import pytest

from conftest import shared_files
from core.motion.bvh import parse_bvh, read_bvh, write_bvh
from core.motion.kinematics import drop_static_root, joint_positions

SIMPLE = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Arm
\t{
\t\tOFFSET 10 0 0
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 100 0 0 0 0 0 0 0
1 100 0 90 0 0 0 0 0
"""


def test_parses_hierarchy_channels_and_frame_rate():
    m = parse_bvh(SIMPLE)
    assert m.skeleton.names == ["Hips", "Arm"]
    assert list(m.skeleton.parents) == [-1, 0]
    assert m.skeleton.channels[1] == ("Xrotation", "Yrotation", "Zrotation")
    assert m.skeleton.rotation_order(1) == "XYZ"
    assert np.allclose(m.skeleton.end_sites[1], [0, 5, 0])
    assert m.n_frames == 2 and m.fps == pytest.approx(30.0, rel=1e-5)


def test_forward_kinematics_applies_root_rotation_to_children():
    pos = joint_positions(parse_bvh(SIMPLE))
    assert np.allclose(pos[0, 1], [10, 100, 0])
    # frame 1: root moved 1 along x and turned 90 degrees about z: the arm points up
    assert np.allclose(pos[1, 1], [1, 110, 0], atol=1e-9)


def _roundtrip_error(motion, tmp_path):
    out = tmp_path / "again.bvh"
    write_bvh(out, motion)
    back = read_bvh(out)
    return np.abs(joint_positions(back) - joint_positions(motion)).max() / motion.skeleton.scale(), back


@pytest.mark.parametrize("path", shared_files(), ids=lambda p: p.name)
def test_every_shared_file_imports_and_reexports_exactly(path, tmp_path):
    motion = read_bvh(path)
    assert motion.n_frames > 0
    error, _ = _roundtrip_error(motion, tmp_path)
    assert error < 1e-4


@pytest.mark.parametrize("path", shared_files(), ids=lambda p: p.name)
def test_export_of_shared_files_has_the_portable_channel_layout(path, tmp_path):
    motion = drop_static_root(read_bvh(path))
    error, back = _roundtrip_error(motion, tmp_path)
    assert error < 1e-4
    assert len(back.skeleton.channels[0]) == 6
    assert all(len(c) == 3 for c in back.skeleton.channels[1:])


def test_export_reads_back_in_two_independent_parsers(tmp_path, demo_library):
    bvhio = pytest.importorskip("bvhio")
    pybvh = pytest.importorskip("pybvh")
    motion = demo_library.dances[0].motion.frames(0, 60)
    path = tmp_path / "dance.bvh"
    write_bvh(path, motion)
    ours = joint_positions(motion)

    theirs = pybvh.read_bvh_file(str(path))
    assert theirs.frame_count == 60 and list(theirs.joint_names) == motion.skeleton.names
    assert np.abs(np.asarray(theirs.joint_positions()) - ours).max() < 1e-3

    h = bvhio.readAsHierarchy(str(path))
    joints = [j for j, _, _ in h.layout()]
    assert [j.Name for j in joints] == motion.skeleton.names
    for f in (0, 59):
        h.loadPose(f)
        pos = np.array([list(j.PositionWorld) for j in joints])
        assert np.abs(pos - ours[f]).max() < 1e-3
