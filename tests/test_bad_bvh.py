"""The BVH reader on broken files: each is refused naming the file and the line, or read correctly."""
import numpy as np
import pytest

from core.errors import BVHError
from core.motion.bvh import parse_bvh, read_bvh
from core.motion.kinematics import joint_positions
from test_bvh import SIMPLE  # the two-joint file both test modules break in different ways

ROW0, ROW1 = "0 100 0 0 0 0 0 0 0", "1 100 0 90 0 0 0 0 0"


def refused(text, *expected, tmp_path):
    path = tmp_path / "bad.bvh"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    with pytest.raises(BVHError) as err:
        read_bvh(path)
    message = str(err.value)
    assert message.startswith(str(path))
    for e in expected:
        assert e in message, message
    return message


@pytest.mark.parametrize("text, expected", [
    ("nothing here", ["no MOTION"]),
    (SIMPLE.replace("Frames: 2", "Frames: 3"), ["'Frames: 3' but the file holds 2 frame rows"]),
    (SIMPLE.replace("Frames: 2", "Frames: 1"), ["line 20", "'Frames: 1' but the file holds 2"]),
    (SIMPLE + ROW1 + "\n", ["line 21", "holds 3 frame rows"]),
    (SIMPLE.replace(ROW1, ROW1 + " 0"), ["line 20", "10 values", "declares 9 channels"]),
    (SIMPLE.replace(ROW1, ROW1[:-2]), ["line 20", "8 values"]),
    (SIMPLE.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 2 Xrotation Yrotation"),
     ["line 19", "9 values", "declares 8 channels"]),
    (SIMPLE.replace("\t\tCHANNELS 3 Xrotation Yrotation Zrotation\n", ""), ["line 18", "declares 6 channels"]),
    (SIMPLE.replace("\tJOINT Arm\n", ""), ["line 6", "'{' without a joint"]),
    (SIMPLE.replace("\t\tEnd Site\n", ""), ["line 10", "'{' without a joint"]),
    (SIMPLE.replace("CHANNELS 3 Xrotation", "CHANNELS 3 Qrotation"), ["line 9", "unknown channel 'Qrotation'"]),
    (SIMPLE.replace("Xrotation Yrotation Zrotation", "Zrotation Zrotation Yrotation"), ["line 9", "repeats a rotation axis"]),
    (SIMPLE.replace("\t}\n}", "\t}\n"), ["HIERARCHY ends inside an open block"]),
    (SIMPLE.replace("JOINT Arm", "JOINT Hips"), ["line 6", "'Hips' is used twice"]),
    (SIMPLE.replace("ROOT Hips\n{\n", "{\nROOT Hips\n{\n"), ["line 2", "'{' without a joint"]),
    (SIMPLE.replace("HIERARCHY\n", "HIERARCHY\nCHANNELS 1 Xrotation\n"), ["line 2", "CHANNELS before any joint"]),
    (SIMPLE.replace(ROW0, "0 100 0 x 0 0 0 0 0"), ["line 19", "frame data needs numbers"]),
    (SIMPLE.replace(ROW0, "0 100 0 nan 0 0 0 0 0"), ["line 19", "Hips Zrotation = nan is not finite"]),
    (SIMPLE.replace(ROW0, "0 100 0 inf 0 0 0 0 0"), ["line 19", "not finite"]),
    (SIMPLE.replace(ROW0, "0 1e9 0 0 0 0 0 0 0"), ["line 19", "Hips Yposition", "out of range"]),
    (SIMPLE.replace(ROW0, "0 100 0 0 0 0 0 0 2e5"), ["line 19", "Arm Zrotation", "out of range"]),
    (SIMPLE.replace("OFFSET 10 0 0", "OFFSET 10 nan 0"), ["line 8", "OFFSET value out of range"]),
    (SIMPLE.replace("OFFSET 10 0 0", "OFFSET 1e7 0 0"), ["line 8", "out of range"]),
    (SIMPLE.replace("Frame Time: 0.0333333", "Frame Time: 0"), ["line 18", "Frame Time"]),
    (SIMPLE.replace("Frame Time: 0.0333333", "Frame Time: 50"), ["Frame Time"]),
    (SIMPLE.replace("Frame Time: 0.0333333", "Frame Time: 1e-7"), ["Frame Time"]),
    (SIMPLE.replace("Frames: 2", "Frames: -2"), ["line 17", "Frames: N"]),
    (SIMPLE.replace("Frames: 2", "Frames: 0"), ["Frames: N"]),
    (SIMPLE.replace("\t\tOFFSET 10 0 0\n", ""), ["joint 'Arm' has no OFFSET"]),
    (SIMPLE.replace("End Site", "End Sight"), ["line 10", "'End' must be followed by 'Site'"]),
    (SIMPLE.replace("ROOT Hips", "ROOT Hips\nROOT Other"), ["expected '{'"]),
    (b"\xff\xfe" + SIMPLE.encode("utf-16-le"), ["not a text file"]),
])
def test_a_broken_file_is_refused_naming_the_line(text, expected, tmp_path):
    refused(text, *expected, tmp_path=tmp_path)


@pytest.mark.parametrize("variant", ["bom", "crlf", "cr", "tabs", "blank lines", "scientific"])
def test_valid_variants_read_the_same_motion(variant, tmp_path):
    text = {"bom": "\ufeff" + SIMPLE, "crlf": SIMPLE.replace("\n", "\r\n"), "cr": SIMPLE.replace("\n", "\r"),
            "tabs": SIMPLE.replace(" ", "\t"), "blank lines": SIMPLE.replace("\n", "\n\n"),
            "scientific": SIMPLE.replace(ROW1, "1e0 1.0E2 0 9e1 0 0 0 0 0")}[variant]
    path = tmp_path / "ok.bvh"
    path.write_bytes(text.encode("utf-8"))
    got, want = read_bvh(path), parse_bvh(SIMPLE)
    assert got.skeleton.names == want.skeleton.names and np.allclose(joint_positions(got), joint_positions(want))


def z_up(text):
    """The same dance stood along Z: root positions (x, y, z) -> (x, -z, y), root turned +90 degrees about X."""
    from scipy.spatial.transform import Rotation
    head, _, rest = text.partition("MOTION")
    lines = rest.strip().splitlines()
    rows = []
    for row in lines[2:]:
        v = np.array(row.split(), float)
        r = Rotation.from_euler("x", 90, degrees=True)
        v[:3] = r.apply(v[:3])
        v[3:6] = (r * Rotation.from_euler("ZXY", v[3:6], degrees=True)).as_euler("ZXY", degrees=True)
        rows.append(" ".join(f"{x:.6f}" for x in v))
    return head + "MOTION\n" + "\n".join(lines[:2] + rows) + "\n"


def test_a_z_up_file_is_turned_upright_and_says_so(demo_library, tmp_path, caplog):
    from core.motion.bvh import write_bvh
    upright = tmp_path / "upright.bvh"
    write_bvh(upright, demo_library.dances[0].motion.frames(0, 40))
    lying = tmp_path / "lying.bvh"
    lying.write_text(z_up(upright.read_text()))
    with caplog.at_level("WARNING", logger="choreo"):
        turned = read_bvh(lying)
    assert "stands along Z; turned to Y-up" in caplog.text
    assert np.abs(joint_positions(turned) - joint_positions(read_bvh(upright))).max() < 1e-3
