"""Bad input other than BVH: sidecar JSON, library files, project files, command-line values, audio,
and the files the engine writes. Each is a clear error naming the file and field, a warning, or
a correct import; never a built-in exception, never silently wrong data."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from core.errors import AudioError, LibraryError
from core.project import Project, ProjectError

SR = 22050


@pytest.fixture
def dance_folder(tmp_path, demo_library):
    """A folder with one real dance (BVH written from the demo) and its sidecar JSON."""
    from core.motion.bvh import write_bvh
    folder = tmp_path / "dances"
    write_bvh(folder / "one.bvh", demo_library.dances[0].motion.frames(0, 150))
    return folder


@pytest.mark.parametrize("meta, expected", [
    ({"beats_per_bar": 3.7}, "field 'beats_per_bar' must be an integer, not 3.7"),
    ({"beats_per_bar": 0}, "field 'beats_per_bar' is 0, outside 1..16"),
    ({"beats_per_bar": True}, "must be an integer"),
    ({"bpm": 1e9}, "field 'bpm' is 1000000000.0, outside 20.0..400.0"),
    ({"bpm": "fast"}, "field 'bpm' must be a finite number"),
    ({"first_downbeat": None}, "field 'first_downbeat' must be a finite number"),
    ({"audio_offset": "soon"}, "field 'audio_offset'"),
    ({"tags": ["rock"]}, "field 'tags' must be an object"),
    ({"tags": {"style": {"a": 1}}}, "field 'tags.style' must be a string"),
    ({"tempo": 120}, "unknown field 'tempo'"),
    ([1, 2], "must hold a JSON object"),
])
def test_a_bad_sidecar_field_is_named_with_its_file(dance_folder, meta, expected):
    from core.library import build_library
    (dance_folder / "one.json").write_text(json.dumps(meta))
    with pytest.raises(LibraryError) as err:
        build_library(dance_folder, bpm=110, use_cache=False)
    assert str(dance_folder / "one.json") in str(err.value) and expected in str(err.value)


def test_a_sidecar_that_is_not_utf8_is_a_clear_error(dance_folder):
    from core.library import build_library
    (dance_folder / "one.json").write_bytes(b'{"bpm": 100, "tags": {"who": "J\xf6rg"}}')
    with pytest.raises(LibraryError, match="one.json: not UTF-8"):
        build_library(dance_folder, use_cache=False)


def test_a_dance_shorter_than_a_bar_says_so(tmp_path, demo_library):
    from core.library import build_library
    from core.motion.bvh import write_bvh
    write_bvh(tmp_path / "short.bvh", demo_library.dances[0].motion.frames(0, 12))
    with pytest.raises(LibraryError, match=r"12 frames = 0.40 s, shorter than one bar \(4 beats\) at 120 bpm"):
        build_library(tmp_path, bpm=120, use_cache=False)


@pytest.mark.parametrize("damage", ["truncated", "foreign zip", "text", "header not an object", "missing array",
                                    "foot skating not a number"])
def test_a_damaged_library_file_is_a_clear_error(tmp_path, demo_library, damage):
    import zipfile
    from core.library import load_library, save_library
    path = tmp_path / "lib.choreolib"
    save_library(path, demo_library)
    raw = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(raw[:len(raw) // 3])
    elif damage == "foreign zip":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("hello.txt", "not a library")
    elif damage == "text":
        path.write_text("just text")
    else:
        with np.load(tmp_path / "lib.choreolib") as data:
            arrays = {k: data[k] for k in data.files}
        if damage == "header not an object":
            arrays["meta"] = np.frombuffer(b"[1, 2]", dtype=np.uint8)
        elif damage == "foot skating not a number":
            meta = json.loads(arrays["meta"].tobytes().decode())
            meta["foot_skating"] = "fast"
            arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        else:
            del arrays["rotations"]
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)
    with pytest.raises(LibraryError, match="lib.choreolib"):
        load_library(path)


def saved_project(tmp_path, demo_song_path):
    p = Project(song_path=str(demo_song_path))
    p.save(tmp_path / "p.choreo")
    return json.loads((tmp_path / "p.choreo").read_text())


@pytest.mark.parametrize("content, expected", [
    (b"\x00\x01\x02binary", "its text is not JSON"),
    (b"\xff\xfe{}", "its text is not JSON"),
    (b"{\"format\": \"choreo-project\", \"version\": 9, \"song\": \"a.wav\"}", "project version 9"),
    (b"{\"format\": \"choreo-project\", \"version\": 2}", "field 'song'"),
    (b"{\"format\": \"choreo-project\", \"version\": 2, \"song\": null}", "field 'song'"),
    (b"{\"format\": \"other\"}", "not a Choreo Studio project"),
])
def test_a_project_that_cannot_be_read_is_an_error_naming_the_file(tmp_path, content, expected):
    (tmp_path / "bad.choreo").write_bytes(content)
    with pytest.raises(ProjectError, match="bad.choreo") as err:
        Project.load(tmp_path / "bad.choreo")
    assert expected in str(err.value)


@pytest.mark.parametrize("change, field", [
    ({"grid": {"tempo_factor": 0}}, "grid"), ({"grid": {"tempo_factor": 1e6}}, "grid"),
    ({"grid": {"beats_per_bar": "four"}}, "grid"), ({"search": {"count": 100}}, "search"),
    ({"search": {"rho": float("nan")}}, "search"), ({"search": {"rho": 1.5}}, "search"),
    ({"method_parameters": {"authoring": {"stretch_weight": -1}}}, "method_parameters.authoring.stretch_weight"),
    ({"method_parameters": {"authoring": {"beta": 2}}}, "method_parameters.authoring.beta"),
    ({"method": "dreams"}, "method"), ({"pins": {"x": "a:1"}}, "pins"), ({"pins": [1, 2]}, "pins"),
    ({"feedback": {"3": {"round": -1, "shown": []}}}, "feedback"), ({"feedback": {"3": [1]}}, "feedback"),
    ({"likes": {"2": "a:1"}}, "likes"), ({"plan": {"placements": "none"}}, "plan"), ({"plan": 7}, "plan"),
    ({"tags": [1]}, "tags"),
])
def test_a_bad_project_field_is_dropped_with_a_warning_and_the_rest_loads(tmp_path, demo_song_path, change, field):
    data = saved_project(tmp_path, demo_song_path)
    data["pins"] = {"1": "keep:1"}
    data.update({k: (dict(data.get(k) or {}, **v) if isinstance(v, dict) and isinstance(data.get(k), dict) else v)
                 for k, v in change.items()})
    (tmp_path / "p.choreo").write_text(json.dumps(data))
    p = Project.load(tmp_path / "p.choreo")
    assert any(f"field '{field}' dropped" in w for w in p.load_warnings), p.load_warnings
    assert p.song_path == str(demo_song_path)
    fresh = Project(song_path=str(demo_song_path))
    assert p.rho == fresh.rho and p.count == fresh.count and p.tempo_factor == fresh.tempo_factor
    if field != "pins":
        assert p.pins == {1: "keep:1"}


@pytest.mark.parametrize("args", [
    ["analyze", "x.wav", "--beats-per-bar", "0"], ["analyze", "x.wav", "--bpm", "-5"],
    ["search", "x.wav", "--bar", "1", "--count", "100"], ["search", "x.wav", "--bar", "1", "--rho", "nan"],
    ["generate", "x.wav", "--out", "y.bvh", "--fps", "-5"], ["generate", "x.wav", "--out", "y.bvh", "--beta", "2"],
])
def test_out_of_range_command_line_values_are_refused_by_name(args):
    proc = subprocess.run([sys.executable, "-m", "core.cli", *args], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"argument {args[-2]}" in proc.stderr


def test_audio_with_nan_samples_is_refused(tmp_path):
    from core.music.audio import load_audio
    y = np.zeros(SR * 2, np.float32)
    y[1000:1010] = np.nan
    sf.write(str(tmp_path / "nan.wav"), y, SR, subtype="FLOAT")
    with pytest.raises(AudioError, match="nan.wav: 10 samples are not numbers"):
        load_audio(tmp_path / "nan.wav")


def test_a_partly_decodable_file_says_how_much_was_used(tmp_path, caplog):
    from conftest import click_track
    from core.music.audio import load_audio
    sf.write(str(tmp_path / "full.wav"), click_track(120, 10.0), SR)
    raw = (tmp_path / "full.wav").read_bytes()
    (tmp_path / "half.wav").write_bytes(raw[:len(raw) // 2])
    with caplog.at_level("WARNING", logger="choreo"):
        y = load_audio(tmp_path / "half.wav")
    assert len(y) / SR == pytest.approx(5.0, abs=0.05)
    assert "half.wav: only 5.0 s of the declared 10.0 s could be decoded" in caplog.text


def test_a_short_decode_is_said_again_each_time_its_cached_analysis_is_used(tmp_path, caplog):
    """The second analysis of a file that decodes short comes from the cache and says it too, as
    does ``choreo generate`` of it afterwards."""
    import subprocess
    import sys
    from conftest import click_track
    from core.music.analysis import analyze_song
    sf.write(str(tmp_path / "full.wav"), click_track(120, 20.0), SR)
    raw = (tmp_path / "full.wav").read_bytes()
    (tmp_path / "half.wav").write_bytes(raw[:len(raw) // 2])
    said = "half.wav: only 10.0 s of the declared 20.0 s could be decoded"
    for _ in range(2):
        caplog.clear()
        with caplog.at_level("WARNING", logger="choreo"):
            song = analyze_song(tmp_path / "half.wav")
        assert said in caplog.text and song.features.duration == pytest.approx(10.0, abs=0.05)
    proc = subprocess.run([sys.executable, "-m", "core.cli", "generate", str(tmp_path / "half.wav"), "--out",
                           str(tmp_path / "d.bvh")], capture_output=True, text=True)
    assert proc.returncode == 0 and said in proc.stderr, proc.stderr


def test_white_noise_gets_a_warning_that_the_grid_is_uncertain(tmp_path, caplog):
    from core.music.analysis import analyze_song
    noise = np.random.default_rng(0).standard_normal(SR * 20).astype(np.float32) * 0.2
    sf.write(str(tmp_path / "noise.wav"), noise, SR)
    with caplog.at_level("WARNING", logger="choreo"):
        analyze_song(tmp_path / "noise.wav", use_cache=False)
    assert "noise.wav: the beat grid is uncertain" in caplog.text


def test_a_click_track_gets_no_such_warning(write_click, caplog):
    from core.music.analysis import analyze_song
    with caplog.at_level("WARNING", logger="choreo"):
        analyze_song(write_click(seconds=12.0), use_cache=False)
    assert "uncertain" not in caplog.text


def test_stereo_channels_that_cancel_are_analysed_from_one_channel(tmp_path, caplog):
    from conftest import click_track
    from core.music.analysis import analyze_song
    y = click_track(120, 12.0)
    sf.write(str(tmp_path / "phase.wav"), np.stack([y, -y], axis=1), SR)
    with caplog.at_level("WARNING", logger="choreo"):
        song = analyze_song(tmp_path / "phase.wav", use_cache=False)
    assert "channels cancel out" in caplog.text
    assert song.grid.tempo == pytest.approx(120, rel=0.03)


def test_saves_keep_the_umask_and_clear_orphans_of_interrupted_saves(tmp_path):
    from core.fileio import atomic_write_text
    orphan = tmp_path / ".p.choreo.abc123.tmp"
    orphan.write_text("half a project")
    old = os.umask(0o027)
    try:
        import importlib

        import core.fileio
        importlib.reload(core.fileio)
        core.fileio.atomic_write_text(tmp_path / "p.choreo", "{}")
    finally:
        os.umask(old)
        importlib.reload(core.fileio)
    assert (tmp_path / "p.choreo").stat().st_mode & 0o777 == 0o640
    assert not orphan.exists() and [f.name for f in tmp_path.iterdir()] == ["p.choreo"]
    atomic_write_text(tmp_path / "p.choreo", "{}")
    assert (tmp_path / "p.choreo").stat().st_mode & 0o777 == 0o666 & ~old
