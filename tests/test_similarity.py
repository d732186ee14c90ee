"""Music-similarity retrieval: style follows music, candidates are the nearest cluster, tags filter."""
import json

import numpy as np
import pytest

from core.library import build_library, load_library, save_library
from core.music.features import song_frame_features
from core.project import Project
from resources.styles import write_style_library, write_style_song


@pytest.fixture(scope="module")
def styles(tmp_path_factory):
    root = tmp_path_factory.mktemp("styles")
    folder = write_style_library(root / "lib")
    songs = {"waltz": (write_style_song(root / "waltz.wav", "waltz", 84.0), 3),
             "rock": (write_style_song(root / "rock.wav", "rock", 140.0), 4)}
    return build_library(folder), songs, folder


def style_of(lib, placement):
    return lib.dances[lib.dance_index(placement.dance, placement.mirrored)].tags["style"]


def project_for(styles, style, method="similarity", **params):
    lib, songs, _ = styles
    song, meter = songs[style]
    p = Project(song_path=str(song), beats_per_bar=meter, method=method, method_parameters={method: params})
    p.library = lib
    return p


@pytest.mark.parametrize("unit", ["novelty", "bar"])
@pytest.mark.parametrize("style", ["waltz", "rock"])
def test_a_song_gets_only_dances_made_for_its_style_of_music(styles, style, unit):
    p = project_for(styles, style, unit=unit)
    plan = p.generate()
    assert {style_of(p.library, q) for q in plan.placements} == {style}
    assert plan.bar_based == (unit == "bar")


def test_candidates_are_the_members_of_the_nearest_centre_by_brute_force(styles):
    p = project_for(styles, "rock", unit="bar", per_cluster=3)
    method = p.method_object()
    model = method.model(p.library, None)
    units = model.units["bar"]
    assert len(units.centres) == round(len(units.dance) / 3)
    rng = np.random.default_rng(0)
    for v in rng.standard_normal((20, units.vector.shape[1])) * 0.8:
        dists = [sum((v[i] - c[i]) ** 2 for i in range(len(v))) for c in units.centres]
        nearest = min(range(len(dists)), key=dists.__getitem__)
        expected = {u for u in range(len(units.label)) if units.label[u] == nearest}
        assert set(method._candidates(units, v, np.ones(len(units.label), bool))) == expected


def test_the_feedback_search_starts_from_the_nearest_music_cluster(styles):
    p = project_for(styles, "waltz")
    result = p.search(2)
    lib = p.library
    assert len(result.candidates) == p.count
    assert {lib.dance_of(m).tags["style"] for m in result.candidates} == {"waltz"}


@pytest.mark.parametrize("method", ["similarity", "authoring", "random"])
def test_a_tag_filter_restricts_generation_to_dances_with_that_tag(styles, method):
    p = project_for(styles, "rock", method)
    p.tags = {"style": "waltz"}
    plan = p.generate()
    assert {style_of(p.library, q) for q in plan.placements} == {"waltz"}


def test_an_unknown_tag_is_refused_with_the_tags_there_are(styles):
    from core.errors import LibraryError
    from core.project import set_tags
    p = project_for(styles, "rock")
    with pytest.raises(LibraryError, match="style=rock"):
        set_tags(p, {"genre": "salsa"})


def test_the_library_keeps_each_dances_music_features(styles, tmp_path):
    lib, _, folder = styles
    save_library(tmp_path / "s.choreolib", lib)
    again = load_library(tmp_path / "s.choreolib")
    for d in again.dances:
        assert np.array_equal(d.music_frames, song_frame_features(folder / f"{d.name}.wav"))


def test_a_library_of_an_older_format_is_rebuilt_from_its_folder_or_refused(styles, tmp_path, caplog):
    from core.errors import LibraryError
    lib, _, folder = styles
    save_library(tmp_path / "new.choreolib", lib)
    with np.load(tmp_path / "new.choreolib") as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    meta["version"] = "library-1"
    for source, name in ((str(folder), "old.choreolib"), (str(tmp_path / "gone"), "orphan.choreolib")):
        meta["source"] = source
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        with open(tmp_path / name, "wb") as fh:  # a file object: np.savez would append ".npz" to a name
            np.savez(fh, **arrays)
    with caplog.at_level("WARNING", logger="choreo"):
        rebuilt = load_library(tmp_path / "old.choreolib")
    assert "rebuilding it from" in caplog.text and len(rebuilt) == len(lib)
    assert load_library(tmp_path / "old.choreolib").dances[0].music_frames is not None  # saved back in place
    with pytest.raises(LibraryError, match="orphan.choreolib.*not there to rebuild"):
        load_library(tmp_path / "orphan.choreolib")


def test_a_library_of_a_newer_format_is_refused_and_left_as_it_is(styles, tmp_path):
    from core.errors import LibraryError
    lib, _, folder = styles
    save_library(tmp_path / "new.choreolib", lib)
    with np.load(tmp_path / "new.choreolib") as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["meta"].tobytes().decode())
    meta["version"], meta["source"] = "library-99", str(folder)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with open(tmp_path / "future.choreolib", "wb") as fh:
        np.savez(fh, **arrays)
    before = (tmp_path / "future.choreolib").read_bytes()
    with pytest.raises(LibraryError, match="future.choreolib: library format library-99 was made by a newer"):
        load_library(tmp_path / "future.choreolib")
    assert (tmp_path / "future.choreolib").read_bytes() == before


def test_a_library_without_music_says_similarity_cannot_run(demo_song_path, tmp_path):
    from core.methods import MethodError
    from resources.demo import demo_library_folder
    for bvh in sorted(demo_library_folder().glob("*.bvh"))[:2]:
        (tmp_path / bvh.name).write_bytes(bvh.read_bytes())
        (tmp_path / bvh.with_suffix(".json").name).write_text('{"bpm": 110}')
    p = Project(song_path=str(demo_song_path), library_path=str(tmp_path), method="similarity")
    with pytest.raises(MethodError, match="no dance of this library has music"):
        p.generate()
