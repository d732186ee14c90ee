"""Seeded mutations of real BVH files: the reader raises only its own error, and whatever it
accepts agrees with the file's header."""
import os
import re

import numpy as np
import pytest

from conftest import shared_files
from core.errors import ChoreoError
from core.motion.bvh import parse_bvh, write_bvh

CASES = int(os.environ.get("CHOREO_FUZZ_CASES", 300))  # a longer run: CHOREO_FUZZ_CASES=6000


def mutate(text: str, rng: np.random.Generator) -> str:
    lines = text.splitlines()
    i = int(rng.integers(len(lines)))
    kind = rng.integers(7)
    if kind == 0:
        del lines[i]
    elif kind == 1:
        lines.insert(i, lines[i])
    elif kind == 2:
        words = lines[i].split() or [""]
        words[int(rng.integers(len(words)))] = str(rng.choice(["nan", "inf", "-1e300", "x", "{", "}", "JOINT", "0", "3"]))
        lines[i] = " ".join(words)
    elif kind == 3:
        lines[i] += " " + str(float(rng.normal()))
    elif kind == 4:
        lines = lines[:i]
    elif kind == 5:
        words = lines[i].split()
        lines[i] = " ".join(words[:-1])
    else:
        lines[i] = lines[i].replace("CHANNELS 3", "CHANNELS 2").replace("Frames: ", "Frames: 1")
    return "\n".join(lines) + "\n"


def base_texts(tmp_path_factory, demo_library):
    folder = tmp_path_factory.mktemp("fuzz")
    write_bvh(folder / "demo.bvh", demo_library.dances[0].motion.frames(0, 40))
    texts = [(folder / "demo.bvh").read_text()]
    for path in shared_files()[:2]:
        text = path.read_text()
        head, _, motion = text.partition("MOTION")
        rows = motion.strip().splitlines()
        texts.append(head + "MOTION\nFrames: 30\n" + rows[1] + "\n" + "\n".join(rows[2:32]) + "\n")
    return texts


def test_mutated_files_raise_only_the_readers_error_and_parses_match_their_header(tmp_path_factory, demo_library):
    rng = np.random.default_rng(2024)
    texts = base_texts(tmp_path_factory, demo_library)
    outcomes = {"refused": 0, "read": 0}
    for case in range(CASES):
        text = mutate(texts[case % len(texts)], rng)
        try:
            motion = parse_bvh(text)
        except ChoreoError:
            outcomes["refused"] += 1
            continue
        outcomes["read"] += 1
        declared = int(re.search(r"Frames:\s*(\d+)", text).group(1))
        joints = len(re.findall(r"^\s*(?:ROOT|JOINT)\s", text, re.MULTILINE))
        assert motion.n_frames == declared and motion.skeleton.n_joints == joints
        assert np.isfinite(motion.rotations).all() and np.isfinite(motion.translations).all()
        assert np.allclose(np.linalg.norm(motion.rotations, axis=-1), 1.0)
    assert outcomes["refused"] > 50 and outcomes["read"] > 20  # both outcomes really occur


@pytest.mark.parametrize("seed", range(3))
def test_a_library_of_mutated_files_imports_or_is_refused_cleanly(tmp_path, demo_library, seed):
    from core.library import build_library
    rng = np.random.default_rng(seed)
    write_bvh(tmp_path / "a.bvh", demo_library.dances[1].motion.frames(0, 120))
    good = (tmp_path / "a.bvh").read_text()
    for k in range(4):
        (tmp_path / f"m{k}.bvh").write_text(mutate(good, rng))
    try:
        lib = build_library(tmp_path, bpm=120, use_cache=False)
    except ChoreoError:
        return
    for name in ("intensity", "climax", "duration", "entry_dir", "exit_dir", "shape"):
        assert np.isfinite(getattr(lib.features, name)).all()
