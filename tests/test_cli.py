"""The ``choreo`` command line, run as a user runs it."""
import json
import subprocess
import sys

import pytest

from core.motion.bvh import read_bvh


def choreo(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "core.cli", *map(str, args)], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


@pytest.fixture(scope="module")
def demo_lib_file():
    from resources.demo import demo_library_path
    return demo_library_path()


def test_analyze_prints_tempo_beats_and_bars_as_json(write_click):
    out = json.loads(choreo("analyze", write_click(bpm=120.0, seconds=12.0), "--json").stdout)
    assert out["tempo"] == pytest.approx(120, rel=0.01)
    assert len(out["bars"]) >= 4 and {"index", "start", "end", "climax", "rms"} <= set(out["bars"][0])


def test_analyze_detects_a_waltz_and_says_which_tracker_found_the_beats(write_click):
    path = write_click(bpm=90.0, seconds=20.0, beats_per_bar=3)
    out = json.loads(choreo("analyze", path, "--tracker", "librosa", "--json").stdout)
    assert out["tracker"] == "librosa"
    assert out["beats_per_bar"] == 3 and out["detected_meter"]["beats_per_bar"] == 3
    assert 0.5 < out["detected_meter"]["confidence"] <= 1.0
    forced = json.loads(choreo("analyze", path, "--beats-per-bar", "4", "--json").stdout)
    assert forced["beats_per_bar"] == 4 and forced["detected_meter"]["beats_per_bar"] == 3


def test_generate_with_pins_writes_bvh_and_plan(demo_song_path, demo_lib_file, tmp_path):
    info = json.loads(choreo("library", "info", demo_lib_file, "--json").stdout)
    seg = info["segments"][10]["id"]
    out, plan = tmp_path / "dance.bvh", tmp_path / "plan.json"
    choreo("generate", demo_song_path, "--library", demo_lib_file, "--out", out, "--pin", f"3={seg}",
           "--plan-json", plan, "--beta", "0.6")
    data = json.loads(plan.read_text())
    assert data["bars"][3]["segment"] == seg and data["bars"][3]["pinned"]
    assert all(b["segment"] for b in data["bars"]) and data["parameters"]["beta"] == 0.6 and data["method"] == "authoring"
    assert {"connect", "music", "stretch"} <= set(data["bars"][1]["cost"])
    motion = read_bvh(out)
    assert motion.duration >= data["bars"][-1]["end"] - 1 / motion.fps


def test_search_shows_new_candidates_for_each_round(demo_song_path, demo_lib_file):
    first = json.loads(choreo("search", demo_song_path, "--library", demo_lib_file, "--bar", 2, "--json").stdout)
    ids = [c["id"] for c in first["candidates"]]
    second = json.loads(choreo("search", demo_song_path, "--library", demo_lib_file, "--bar", 2, "--round", 1,
                               "--shown", *ids, "--like", ids[0], "--json").stdout)
    assert len(ids) == 6 and not {c["id"] for c in second["candidates"]} & set(ids)
    assert second["tau"] == pytest.approx(0.95)


def test_methods_lists_every_method_with_parameters():
    out = json.loads(choreo("methods", "--json").stdout)
    names = [m["name"] for m in out["methods"]]
    assert names[:3] == ["authoring", "similarity", "random"]
    similarity = out["methods"][1]
    assert {p["name"]: p["default"] for p in similarity["parameters"]}["unit"] == "novelty"


def test_library_info_prints_features_and_correlations_by_name(demo_lib_file):
    out = json.loads(choreo("library", "info", demo_lib_file, "--features", "--correlations", "--json").stdout)
    seg = out["segments"][0]
    assert len(seg["music_features"]) == 30 and len(seg["motion_features"]) == 37
    assert "beat_P1" in seg["music_features"] and "footsteps" in seg["motion_features"]
    assert all(abs(c["r"]) >= 0.5 for c in out["correlations"]["level"])


@pytest.mark.parametrize("method", ["similarity", "random", "features"])
def test_generate_with_another_method_keeps_the_pin(method, demo_song_path, demo_lib_file, tmp_path):
    info = json.loads(choreo("library", "info", demo_lib_file, "--json").stdout)
    seg = info["segments"][30]["id"]
    out, plan = tmp_path / "dance.bvh", tmp_path / "plan.json"
    choreo("generate", demo_song_path, "--library", demo_lib_file, "--out", out, "--pin", f"5={seg}",
           "--plan-json", plan, "--method", method, "--tag", "demo=yes",
           *(["--param", "seed=2"] if method != "features" else ["--param", "beam=16"]))
    data = json.loads(plan.read_text())
    assert data["method"] == method and data["parameters"]["seed" if method != "features" else "beam"] in (2, 16)
    pinned = [p for p in data["placements"] if p["pinned"]]
    assert [p["segment"] for p in pinned] == [seg]
    assert read_bvh(out).n_frames > 0


def test_search_by_music_similarity_and_bad_method_parameters(demo_song_path, demo_lib_file):
    found = json.loads(choreo("search", demo_song_path, "--library", demo_lib_file, "--bar", 4, "--method",
                              "similarity", "--json").stdout)
    assert found["method"] == "similarity" and len(found["candidates"]) == 6
    proc = choreo("generate", demo_song_path, "--out", "x.bvh", "--method", "similarity", "--param", "unit=beat",
                  check=False)
    assert proc.returncode == 1 and "parameter unit" in proc.stderr


def test_analyze_novelty_gives_curve_boundaries_and_segments(demo_song_path):
    out = json.loads(choreo("analyze", demo_song_path, "--novelty", "--json").stdout)
    nov = out["novelty"]
    assert nov["curve_hz"] == pytest.approx(16.0, rel=1e-3) and len(nov["boundaries"]) >= 3
    assert nov["segments"][0][0] == 0.0 and nov["segments"][-1][1] == pytest.approx(out["duration"])


def test_library_build_and_info(tmp_path, demo_library):
    from core.motion.bvh import write_bvh
    folder = tmp_path / "dances"
    write_bvh(folder / "one.bvh", demo_library.dances[0].motion)
    choreo("library", "build", folder, "--out", tmp_path / "lib.choreolib", "--bpm", 92)
    info = json.loads(choreo("library", "info", tmp_path / "lib.choreolib", "--json").stdout)
    assert info["segments"][0]["id"] == "one:0" and info["dances"][0]["tempo"] == pytest.approx(92)


def test_library_build_skips_a_bad_file_with_a_warning_and_strict_refuses(tmp_path, demo_library):
    from core.motion.bvh import write_bvh
    folder = tmp_path / "dances"
    write_bvh(folder / "one.bvh", demo_library.dances[0].motion)
    (folder / "two.bvh").write_text("HIERARCHY\nROOT x\n{")
    proc = choreo("library", "build", folder, "--out", tmp_path / "lib.choreolib", "--bpm", 92)
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("choreo: warning:")]
    assert warnings == [f"choreo: warning: skipped {folder / 'two.bvh'}: no MOTION section"]
    assert "1 dances" in proc.stdout
    strict = choreo("library", "build", folder, "--out", tmp_path / "strict.choreolib", "--bpm", 92, "--strict",
                    check=False)
    assert strict.returncode != 0 and "two.bvh" in strict.stderr and not (tmp_path / "strict.choreolib").exists()
    (folder / "one.bvh").write_text("nothing here")
    none = choreo("library", "build", folder, "--out", tmp_path / "none.choreolib", check=False)
    assert none.returncode != 0 and "none of its .bvh files" in none.stderr


@pytest.mark.parametrize("args, message", [
    (["analyze", "missing.wav"], "no such file"),
    (["generate", "missing.wav", "--out", "x.bvh"], "missing.wav"),
    (["library", "info", "nothing.choreolib"], "nothing.choreolib"),
])
def test_bad_input_exits_non_zero_with_one_line(args, message, tmp_path):
    proc = choreo(*args, check=False)
    assert proc.returncode == 1
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_train_caches_the_two_level_models_and_says_so_the_second_time(tmp_path):
    pytest.importorskip("torch")
    args = ("train", "--epochs", "2", "--autoencoder-epochs", "5")
    first = choreo(*args, "--out", tmp_path / "models.pt")
    assert "trained in" in first.stdout and (tmp_path / "models.pt").is_file()
    assert "from the cache" in choreo(*args).stdout


def test_evaluate_with_the_plan_finds_a_snap_put_into_the_written_dance(demo_song_path, demo_lib_file, tmp_path):
    """``choreo evaluate --plan`` compares the dance with the library frames its plan plays: a
    left arm turned 60 degrees for one frame of the written BVH is the worst moment, at its time."""
    from scipy.spatial.transform import Rotation
    from core.motion.bvh import write_bvh
    from core.motion.roles import find_roles
    from core.motion.skeleton import Motion
    out, plan = tmp_path / "dance.bvh", tmp_path / "plan.json"
    choreo("generate", demo_song_path, "--library", demo_lib_file, "--out", out, "--plan-json", plan)
    clean = json.loads(choreo("evaluate", out, "--audio", demo_song_path, "--plan", plan, "--json").stdout)
    motion = read_bvh(out)
    arm = find_roles(motion.skeleton)["left_shoulder"]
    frame = int(12.3 * motion.fps)
    rotations = motion.rotations.copy()
    rotations[frame, arm] = (Rotation.from_euler("z", 60, degrees=True) * Rotation.from_quat(rotations[frame, arm])).as_quat()
    snapped = tmp_path / "snapped.bvh"
    write_bvh(snapped, Motion(motion.skeleton, motion.fps, rotations, motion.translations))
    report = json.loads(choreo("evaluate", snapped, "--audio", demo_song_path, "--plan", plan, "--json").stdout)
    assert report["largest_step_ratio"] > max(clean["largest_step_ratio"], 1.1) + 0.5
    worst = report["worst_moments"][0]
    assert abs(worst["time"] - frame / motion.fps) <= 1.5 / motion.fps
    assert {"acceleration_p99_ratio", "foot_skating", "foot_skating_library", "seam_step_ratio"} <= set(report)
    text = choreo("evaluate", snapped, "--audio", demo_song_path, "--plan", plan).stdout
    assert "worst moments" in text and f"{worst['time']:8.3f} s  {worst['joint']}" in text


def test_evaluate_says_when_the_plans_library_is_not_there(demo_song_path, demo_lib_file, tmp_path):
    out, plan = tmp_path / "dance.bvh", tmp_path / "plan.json"
    choreo("generate", demo_song_path, "--library", demo_lib_file, "--out", out, "--plan-json", plan)
    data = json.loads(plan.read_text())
    data["library"] = str(tmp_path / "gone")
    plan.write_text(json.dumps(data))
    proc = choreo("evaluate", out, "--audio", demo_song_path, "--plan", plan, check=False)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert f"its library '{tmp_path / 'gone'}' is not there; give one with --library" in proc.stderr
    ok = choreo("evaluate", out, "--audio", demo_song_path, "--plan", plan, "--library", demo_lib_file, "--json")
    assert "largest_step_ratio" in json.loads(ok.stdout)


def test_a_folder_or_a_pipe_given_as_the_song_is_named_for_what_it_is(tmp_path):
    import os
    os.mkfifo(tmp_path / "pipe.wav")
    for path, what in ((tmp_path, "a folder, not a file"), (tmp_path / "pipe.wav", "a named pipe (FIFO), not a file")):
        proc = choreo("analyze", path, check=False)
        assert proc.returncode != 0 and f"{path}: {what}" in proc.stderr and "Traceback" not in proc.stderr
