"""Importing dance folders into bar segments."""
import json
import re
import shutil

import numpy as np
import pytest

from core.errors import HierarchyMismatch, LibraryError
from core.library import build_library, load_library, mirror_motion, save_library
from core.motion.bvh import read_bvh, write_bvh
from core.motion.kinematics import joint_positions
from resources.demo import demo_library_folder


def test_demo_library_is_big_enough_and_humanoid(demo_library):
    assert len(demo_library) >= 150
    assert len({d.name for d in demo_library.dances}) >= 8
    assert {"pelvis", "head", "left_hand", "right_foot"} <= set(demo_library.roles)
    ids = [s.id for s in demo_library.segments]
    assert len(set(ids)) == len(ids) and ids[0].count(":") == 1


def test_segments_are_cut_at_the_music_bars(demo_library):
    dance = demo_library.dances[0]  # 92 bpm: a bar of 4 beats lasts 2.61 s
    segs = [s for s in demo_library.segments if s.dance == 0]
    assert np.median([s.duration for s in segs]) == pytest.approx(4 * 60 / 92, rel=0.02)
    assert all(abs((s.stop - s.start) / dance.motion.fps - s.duration) < 2 / dance.motion.fps for s in segs)


def test_louder_music_comes_with_more_energetic_moves(demo_library):
    f = demo_library.features
    assert np.corrcoef(f.rms, f.intensity)[0, 1] > 0.3


def test_library_file_roundtrip(demo_library, tmp_path):
    path = tmp_path / "lib.choreolib"
    save_library(path, demo_library)
    again = load_library(path)
    assert [s.id for s in again.segments] == [s.id for s in demo_library.segments]
    assert np.allclose(again.features.shape, demo_library.features.shape)
    assert np.allclose(joint_positions(again.clip(5)), joint_positions(demo_library.clip(5)), atol=1e-3)


def test_a_different_hierarchy_is_skipped_with_the_difference(tmp_path, shared_bvh_dir):
    shutil.copy(shared_bvh_dir / "perfume" / "A_test.bvh", tmp_path / "a.bvh")
    shutil.copy(shared_bvh_dir / "bandai" / "dataset-1_walk_happy_001.bvh", tmp_path / "b.bvh")
    lib = build_library(tmp_path, bpm=120)
    assert [d.name for d in lib.dances] == ["a"]
    [(file, why)] = lib.skipped
    assert file == str(tmp_path / "b.bvh") and re.search("b.bvh.*joints", why)
    with pytest.raises(HierarchyMismatch, match="b.bvh.*joints"):
        build_library(tmp_path, bpm=120, strict=True)


def test_dances_without_music_use_the_given_tempo(tmp_path, shared_bvh_dir):
    for name in ("A_test", "B_test"):
        shutil.copy(shared_bvh_dir / "perfume" / f"{name}.bvh", tmp_path / f"{name}.bvh")
    (tmp_path / "B_test.json").write_text(json.dumps({"bpm": 60}))
    lib = build_library(tmp_path, bpm=120)
    durations = {lib.dances[s.dance].name: s.duration for s in lib.segments}
    assert durations["A_test"] == pytest.approx(2.0) and durations["B_test"] == pytest.approx(4.0)
    # performers of different size play on the first dance's skeleton
    assert all(d.motion.skeleton is lib.skeleton for d in lib.dances)


def test_dances_of_other_performers_keep_their_rotations_on_the_reference(tmp_path, shared_bvh_dir):
    shutil.copy(shared_bvh_dir / "perfume" / "A_test.bvh", tmp_path / "A.bvh")
    shutil.copy(shared_bvh_dir / "perfume" / "B_test.bvh", tmp_path / "B.bvh")
    lib = build_library(tmp_path, bpm=120)
    original = read_bvh(tmp_path / "B.bvh")
    assert np.allclose(np.abs(lib.dances[1].motion.rotations[:, 1:]), np.abs(original.rotations[:, 1:]))


def test_mirroring_doubles_the_library_and_swaps_sides(demo_library, tmp_path):
    folder = demo_library_folder()
    for p in sorted(folder.glob("demo_0[01]*")):
        shutil.copy(p, tmp_path / p.name)
    plain = build_library(tmp_path)
    mirrored = build_library(tmp_path, mirror=True)
    assert len(mirrored) == 2 * len(plain)
    assert any(s.id.endswith("m") for s in mirrored.segments)
    m = plain.dances[0].motion
    pos, mpos = joint_positions(m), joint_positions(mirror_motion(m))
    lh, rh = plain.roles["left_hand"], plain.roles["right_hand"]
    assert np.allclose(mpos[:, rh] * [-1, 1, 1], pos[:, lh], atol=1e-6)


def test_every_dance_stands_on_the_ground(demo_library):
    feet = [demo_library.roles[k] for k in ("left_toe", "right_toe", "left_foot", "right_foot")]
    for d in demo_library.dances:
        low = joint_positions(d.motion)[:, feet, 1].min(axis=1)
        assert abs(np.percentile(low, 2)) < 1e-6


def test_folder_without_bvh_is_an_error(tmp_path):
    with pytest.raises(LibraryError, match="no .bvh"):
        build_library(tmp_path)


def test_a_bad_file_is_skipped_and_named_and_strict_refuses_the_folder(tmp_path, demo_library):
    write_bvh(tmp_path / "good.bvh", demo_library.dances[0].motion)
    (tmp_path / "aa_bad.bvh").write_text("HIERARCHY\nROOT x\n{")  # first: not the reference either
    lib = build_library(tmp_path, bpm=100)
    assert [d.name for d in lib.dances] == ["good"] and lib.skipped[0][0] == str(tmp_path / "aa_bad.bvh")
    assert lib.skipped[0][1] == f"{tmp_path / 'aa_bad.bvh'}: no MOTION section"
    assert build_library(tmp_path, bpm=100).skipped == lib.skipped  # from the cache, still listed
    with pytest.raises(LibraryError, match="aa_bad.bvh"):
        build_library(tmp_path, bpm=100, strict=True)


def test_the_same_dances_imported_from_another_folder_name_that_folder(tmp_path, demo_library):
    """The second import comes from the cache (the same content): what it skipped is in the new folder."""
    import shutil
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    write_bvh(first / "good.bvh", demo_library.dances[0].motion)
    (first / "aa_bad.bvh").write_text("HIERARCHY\nROOT x\n{")
    build_library(first, bpm=100)
    shutil.copytree(first, second)
    lib = build_library(second, bpm=100)
    assert lib.source == str(second)
    assert lib.skipped == [(str(second / "aa_bad.bvh"), f"{second / 'aa_bad.bvh'}: no MOTION section")]


def test_a_folder_with_nothing_importable_lists_every_reason(tmp_path):
    (tmp_path / "a.bvh").write_text("HIERARCHY\nROOT x\n{")
    (tmp_path / "b.bvh").write_text("not a bvh")
    with pytest.raises(LibraryError) as err:
        build_library(tmp_path, bpm=100)
    assert "none of its .bvh files" in str(err.value) and "a.bvh" in str(err.value) and "b.bvh" in str(err.value)


def test_a_dance_has_its_own_music_only_where_a_file_of_its_name_is_audio(tmp_path):
    """Any case of the extension; a folder named like an audio file is no music."""
    import shutil
    from resources.demo import demo_library_folder
    demo = demo_library_folder()
    for name, music in (("a", "a.WAV"), ("b", None)):
        shutil.copy(demo / "demo_00_92bpm.bvh", tmp_path / f"{name}.bvh")
        shutil.copy(demo / "demo_00_92bpm.json", tmp_path / f"{name}.json")
        if music:
            shutil.copy(demo / "demo_00_92bpm.wav", tmp_path / music)
    (tmp_path / "b.wav").mkdir()
    lib = build_library(tmp_path, use_cache=False)
    assert {d.name: d.has_music for d in lib.dances} == {"a": True, "b": False}


def test_rebuilding_an_unchanged_folder_comes_from_the_cache(tmp_path, demo_library):
    write_bvh(tmp_path / "one.bvh", demo_library.dances[0].motion)
    first = build_library(tmp_path, bpm=100)
    messages = []
    second = build_library(tmp_path, bpm=100, progress=lambda f, m: messages.append(m))
    assert messages == ["loaded from cache"]
    assert [s.id for s in second.segments] == [s.id for s in first.segments]


def test_a_dance_rewritten_since_the_folder_was_opened_is_imported_again(tmp_path, demo_library, monkeypatch):
    """The folder's key is remembered by the files' times (``cache.remembered_key``), not kept
    past a rewrite, even one whose modification time is put back."""
    import os
    import time
    monkeypatch.setattr("core.cache.FRESH_SECONDS", 0.02)
    motion = demo_library.dances[0].motion
    write_bvh(tmp_path / "one.bvh", motion)
    time.sleep(0.05)
    first = build_library(tmp_path, bpm=100)
    kept = os.stat(tmp_path / "one.bvh")
    write_bvh(tmp_path / "one.bvh", motion.frames(0, motion.n_frames // 2))
    os.utime(tmp_path / "one.bvh", ns=(kept.st_atime_ns, kept.st_mtime_ns))
    messages = []
    second = build_library(tmp_path, bpm=100, progress=lambda f, m: messages.append(m))
    assert "loaded from cache" not in messages
    assert len(second.segments) < len(first.segments)


@pytest.mark.parametrize("stretch, mirrors", [(1.04, True), (1.3, False)])
def test_a_slightly_lopsided_skeleton_mirrors_and_a_very_lopsided_one_does_not(demo_library, stretch, mirrors, caplog):
    from dataclasses import replace

    from core.errors import LibraryError
    m = demo_library.dances[0].motion.frames(0, 30)
    sk = m.skeleton
    offsets = sk.offsets.copy()
    offsets[sk.index("LeftForeArm")] *= stretch  # the left upper arm a little longer than the right
    lopsided = replace(m, skeleton=replace(sk, offsets=offsets))
    if mirrors:
        with caplog.at_level("WARNING", logger="choreo"):
            mirror_motion(lopsided)
        assert "differ by up to 3.8 %" in caplog.text  # 0.04 of the longer bone, 1.04
    else:
        with pytest.raises(LibraryError, match="'LeftForeArm' differs from its mirrored partner by 23%"):
            mirror_motion(lopsided)


def test_opening_a_library_maps_its_motion_and_reads_a_dance_only_when_used(tmp_path, demo_library):
    write_bvh(tmp_path / "one.bvh", demo_library.dances[0].motion)
    built = build_library(tmp_path, bpm=100, use_cache=False)
    save_library(tmp_path / "lib.choreolib", built)
    opened = load_library(tmp_path / "lib.choreolib")
    motion = opened.dances[0].motion
    assert isinstance(motion.rotations, np.memmap) and motion._translations is None  # nothing read yet
    assert np.allclose(motion.root_pos, built.dances[0].motion.root_pos)
    clip = opened.clip(3)
    assert clip.n_frames == built.segments[3].stop - built.segments[3].start
    assert np.allclose(joint_positions(clip), joint_positions(built.clip(3)), atol=1e-3)  # float32 rotations
    assert np.allclose(joint_positions(motion), joint_positions(built.dances[0].motion), atol=1e-3)


def test_every_nth_frame_of_a_stored_dance_is_made_without_reading_the_rest(tmp_path, demo_library):
    write_bvh(tmp_path / "one.bvh", demo_library.dances[0].motion)
    built = build_library(tmp_path, bpm=100, use_cache=False)
    save_library(tmp_path / "lib.choreolib", built)
    motion = load_library(tmp_path / "lib.choreolib").dances[0].motion
    sampled = motion.frames(5, motion.n_frames, 7)
    assert motion._translations is None and sampled.n_frames == len(range(5, motion.n_frames, 7))
    expected = built.dances[0].motion.frames(5, motion.n_frames, 7)
    assert np.allclose(sampled.translations, expected.translations, atol=1e-4)
    assert np.allclose(joint_positions(sampled), joint_positions(expected), atol=1e-3)


def test_a_library_file_with_motion_missing_is_refused_not_shortened(tmp_path, demo_library):
    write_bvh(tmp_path / "one.bvh", demo_library.dances[0].motion)
    save_library(tmp_path / "lib.choreolib", build_library(tmp_path, bpm=100, use_cache=False))
    with np.load(tmp_path / "lib.choreolib") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["rotations"] = arrays["rotations"][:-10]
    np.savez(tmp_path / "cut.npz", **arrays)
    with pytest.raises(LibraryError, match="damaged.*frames"):
        load_library(tmp_path / "cut.npz")


def small_folder(tmp_path, demo_library, n=4):
    motion = demo_library.dances[0].motion
    for i in range(n):
        write_bvh(tmp_path / f"d{i}.bvh", motion.frames(0, motion.n_frames - 20 * i))
    return tmp_path


def test_a_folder_imports_on_every_core_to_the_same_library_as_on_one(tmp_path, demo_library, monkeypatch):
    import core.library
    folder = small_folder(tmp_path, demo_library)
    monkeypatch.setattr(core.library, "PARALLEL_FROM", 2)
    parallel = build_library(folder, bpm=100, use_cache=False)
    monkeypatch.setattr(core.library, "PARALLEL_FROM", 10 ** 6)
    serial = build_library(folder, bpm=100, use_cache=False)
    assert [s.id for s in parallel.segments] == [s.id for s in serial.segments]
    assert [(s.dance, s.start, s.stop) for s in parallel.segments] == [(s.dance, s.start, s.stop) for s in serial.segments]
    assert np.array_equal(parallel.features.entry_dir, serial.features.entry_dir)


def test_a_bad_file_imported_in_a_worker_is_skipped_and_named(tmp_path, demo_library, monkeypatch):
    import core.library
    monkeypatch.setattr(core.library, "PARALLEL_FROM", 2)
    folder = small_folder(tmp_path, demo_library)
    (folder / "d2.bvh").write_text("HIERARCHY\nROOT x\n{")
    lib = build_library(folder, bpm=100, use_cache=False)
    assert "d2" not in {d.name for d in lib.dances} and [f for f, _ in lib.skipped] == [str(folder / "d2.bvh")]
    with pytest.raises(LibraryError, match="d2.bvh"):
        build_library(folder, bpm=100, use_cache=False, strict=True)


@pytest.mark.parametrize("parallel_from", [2, 10 ** 6])
def test_an_import_can_be_cancelled(tmp_path, demo_library, parallel_from, monkeypatch):
    import core.library
    from core.errors import Cancelled
    monkeypatch.setattr(core.library, "PARALLEL_FROM", parallel_from)
    folder = small_folder(tmp_path, demo_library)
    with pytest.raises(Cancelled):
        build_library(folder, bpm=100, use_cache=False, cancelled=lambda: True)


def test_a_library_keeps_the_foot_skating_its_import_measured(demo_library, tmp_path):
    """The quality report's baseline (every dance's FK) is measured once, at import, not per report."""
    from core.quality import foot_skating
    each = [foot_skating(d.motion, demo_library.roles) for d in demo_library.dances]
    assert demo_library.foot_skating == pytest.approx(np.mean(each)) and demo_library.foot_skating > 0
    save_library(tmp_path / "lib.choreolib", demo_library)
    assert load_library(tmp_path / "lib.choreolib").foot_skating == demo_library.foot_skating


def test_a_library_keeps_the_standing_foot_heights_its_import_measured(tmp_path, demo_library):
    """The stitch's contact heights (FK over frames of every dance) are measured at import."""
    import core.stitch
    folder = small_folder(tmp_path / "dances", demo_library, n=2)
    lib = build_library(folder, bpm=100, use_cache=False)
    assert lib.standing is not None
    fresh = load_library(saved(lib, tmp_path))
    fresh.standing = None
    assert np.allclose(core.stitch.library_standing(fresh), lib.standing)
    assert np.array_equal(load_library(saved(lib, tmp_path)).standing, lib.standing)


def saved(lib, tmp_path):
    path = tmp_path / "saved.choreolib"
    save_library(path, lib)
    return path


def rewritten_header(path, change) -> None:
    """The library file at ``path`` with its JSON header changed by ``change(meta)``."""
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    change(meta)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def test_a_library_file_from_before_the_foot_skating_and_standing_heights_were_kept_loads_and_measures_them(
        demo_library, tmp_path):
    import core.stitch
    from core.quality import library_foot_skating
    path = tmp_path / "old.choreolib"
    save_library(path, demo_library)
    rewritten_header(path, lambda meta: [meta.pop("foot_skating"), meta.pop("standing")])
    old = load_library(path)
    assert old.foot_skating is None and old.standing is None
    assert library_foot_skating(old) == pytest.approx(demo_library.foot_skating)
    assert np.allclose(core.stitch.library_standing(old), core.stitch.library_standing(demo_library))


def test_a_library_cached_before_its_standing_heights_were_kept_gets_them_once(tmp_path, demo_library):
    from core import cache
    folder = small_folder(tmp_path / "dances", demo_library, n=2)
    first = build_library(folder, bpm=100)
    cached = next(p for p in (cache.cache_dir() / "libraries").glob("*.npz")
                  if load_library(p).source == str(folder))
    rewritten_header(cached, lambda meta: meta.pop("standing"))
    before = load_library(cached)
    assert before.standing is None
    motion = np.array(before.dances[1].motion.rotations)
    messages = []
    again = build_library(folder, bpm=100, progress=lambda f, m: messages.append(m))
    assert messages == ["loaded from cache"]
    assert np.allclose(again.standing, first.standing)
    assert np.allclose(load_library(cached).standing, first.standing)
    assert np.array_equal(load_library(cached).dances[1].motion.rotations, motion)  # the rest as it was


def test_a_read_only_cache_still_opens_a_library_cached_before_its_standing_heights_were_kept(
        tmp_path, demo_library, monkeypatch):
    import core.library
    from core import cache
    folder = small_folder(tmp_path / "dances", demo_library, n=3)  # not the folder of the test before
    first = build_library(folder, bpm=100)
    cached = next(p for p in (cache.cache_dir() / "libraries").glob("*.npz")
                  if load_library(p).source == str(folder))
    rewritten_header(cached, lambda meta: meta.pop("standing"))

    def read_only(path, lib):
        raise PermissionError(13, "Permission denied", str(path))
    monkeypatch.setattr(core.library, "save_library", read_only)
    messages = []
    again = build_library(folder, bpm=100, progress=lambda f, m: messages.append(m))
    assert messages == ["loaded from cache"] and np.allclose(again.standing, first.standing)


def test_a_library_file_whose_standing_heights_are_not_two_feet_is_refused(demo_library, tmp_path):
    path = tmp_path / "bad.choreolib"
    save_library(path, demo_library)
    rewritten_header(path, lambda meta: meta.update(standing=[[0.1, 0.2]]))
    with pytest.raises(LibraryError, match="standing"):
        load_library(path)


def test_the_least_shape_distance_is_the_least_over_its_rows_and_computes_each_row_once(monkeypatch):
    """min over rows a of |shape_a - shape_b|^2 for every b, as evaluated directly; a later call
    computes only the rows it has not seen, and the rows kept stay within their memory cap."""
    import core.library
    from resources.synthetic_library import random_library
    lib = random_library(300, seed=2)
    shape = lib.features.shape
    direct = lambda rows: np.min([((shape - shape[a]) ** 2).sum(axis=1) for a in rows], axis=0)
    computed = []
    plain = lib.shape_distance
    monkeypatch.setattr(lib, "shape_distance", lambda rows, cols=None: computed.extend(rows) or plain(rows, cols))
    np.testing.assert_allclose(lib.least_shape_distance([7, 3, 40]), direct([7, 3, 40]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(lib.least_shape_distance([40, 5, 3, 5]), direct([40, 5, 3]), rtol=1e-9, atol=1e-9)
    assert sorted(computed) == [3, 5, 7, 40]
    monkeypatch.setattr(core.library, "SHAPE_ROWS_BYTES", 8 * len(lib) * 3)  # three rows
    np.testing.assert_allclose(lib.least_shape_distance([1, 2, 8, 9]), direct([1, 2, 8, 9]), rtol=1e-9, atol=1e-9)
    assert len(lib._shape_rows) == 4  # a call's own rows stay until it is done
    np.testing.assert_allclose(lib.least_shape_distance([11]), direct([11]), rtol=1e-9, atol=1e-9)
    assert len(lib._shape_rows) == 3


def test_a_link_to_nothing_and_a_loop_of_links_are_skipped_with_their_reasons(tmp_path, demo_library):
    """Both are listed like any unreadable file, the rest imported; --strict refuses the folder."""
    write_bvh(tmp_path / "good.bvh", demo_library.dances[0].motion)
    (tmp_path / "b.bvh").symlink_to("/nonexistent/x.bvh")
    (tmp_path / "b2.bvh").symlink_to(tmp_path / "b3.bvh")
    (tmp_path / "b3.bvh").symlink_to(tmp_path / "b2.bvh")
    for _ in range(2):  # the second import comes from the cache: the same list
        lib = build_library(tmp_path, bpm=100)
        assert [d.name for d in lib.dances] == ["good"]
        why = dict(lib.skipped)
        assert why[str(tmp_path / "b.bvh")] == f"{tmp_path / 'b.bvh'}: a link to a file that is not there"
        assert "Too many levels of symbolic links" in why[str(tmp_path / "b2.bvh")]
        assert set(why) == {str(tmp_path / n) for n in ("b.bvh", "b2.bvh", "b3.bvh")}
    with pytest.raises(LibraryError, match="b.bvh|b2.bvh|b3.bvh"):
        build_library(tmp_path, bpm=100, strict=True)
