"""The Project document: commands, undo/redo, files."""
import json

import pytest

from core.project import Project, ProjectError, clear_pins, set_grid, set_parameters, set_pin, toggle_like


@pytest.fixture
def project(demo_song_path, demo_library):
    p = Project(song_path=str(demo_song_path))
    p.library = demo_library
    return p


def test_generate_keeps_pins_and_fills_every_other_bar(project):
    seg = project.library.segments[7].id
    project.history.push(set_pin(project, 2, seg))
    plan = project.generate()
    assert plan.placements[2].segment == seg and plan.placements[2].pinned
    assert len(plan.placements) == project.song.n_bars
    assert sum(p.pinned for p in plan.placements) == 1


def test_a_dance_at_a_frame_rate_is_assembled_once_per_plan(project, monkeypatch):
    """The CLI writes the dance and then reports on it: one assembly of the dance, not two (the
    report's baseline, the sources cut together at the same rate, is another kind of assembly)."""
    import core.stitch
    calls = []
    assemble = core.stitch.assemble

    def counted(*a, **k):
        if "fps" in k and k.get("join") != "cut":
            calls.append(k["fps"])
        return assemble(*a, **k)
    monkeypatch.setattr(core.stitch, "assemble", counted)
    project.generate()
    motion, _ = project.dance(fps=24)
    project.quality_report(24)
    assert project.dance(fps=24)[0] is motion and calls == [24]
    project.dance(fps=30)
    project.pins = {2: project.library.segments[7].id}
    project.generate()
    assert project.dance(fps=24)[0] is not motion and calls == [24, 30, 24]


def test_undo_and_redo_restore_pins_likes_and_parameters(project):
    seg = project.library.segments[3].id
    project.history.push(set_pin(project, 1, seg))
    project.history.push(toggle_like(project, 1, seg))
    project.history.push(set_parameters(project, beta=0.8))
    assert project.pins == {1: seg} and project.likes == {1: [seg]} and project.parameters_of()["beta"] == 0.8
    assert project.history.undo() and project.parameters_of()["beta"] == 0.5
    assert project.history.undo() and project.likes == {}
    assert project.history.undo() and project.pins == {}
    assert not project.history.undo()
    assert project.history.redo() and project.pins == {1: seg}
    project.history.push(clear_pins(project))
    assert project.pins == {} and not project.history.redo()


def test_views_hear_about_every_change(project):
    events = []
    project.subscribe(events.append)
    project.history.push(set_grid(project, beats_per_bar=3))
    project.history.undo()
    assert events == ["grid", "grid"]


def test_grid_correction_changes_the_bars(project):
    four = project.song.n_bars
    project.history.push(set_grid(project, beats_per_bar=3))
    assert project.song.grid.beats_per_bar == 3 and project.song.n_bars > four
    project.history.push(set_grid(project, tempo_factor=2.0))
    assert project.song.grid.tempo == pytest.approx(2 * 118, rel=0.02)


def test_search_rounds_advance_and_remember_what_was_shown(project):
    first = project.search(4)
    second = project.search(4)
    assert project.feedback[4]["round"] == 2
    assert not set(first.candidates) & set(second.candidates)
    assert len(project.feedback[4]["shown"]) == 12


def test_save_and_load_give_the_same_document(project, tmp_path):
    seg = project.library.segments[5].id
    project.history.push(set_pin(project, 0, seg))
    project.history.push(toggle_like(project, 3, seg))
    project.search(3)
    project.generate()
    path = tmp_path / "song.choreo"
    project.save(path)
    again = Project.load(path)
    again.library = project.library
    assert again.to_json() == project.to_json()
    assert again.restore_plan().to_json() == project.plan.to_json()


def test_saving_never_leaves_a_partial_file(project, tmp_path, monkeypatch):
    path = tmp_path / "song.choreo"
    project.save(path)
    before = path.read_text()
    monkeypatch.setattr(json, "dumps", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("disk full")))
    with pytest.raises(RuntimeError):
        project.save(path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["song.choreo"]


def test_a_moved_song_is_found_beside_the_project(project, tmp_path):
    import shutil
    song = tmp_path / "a" / "song.wav"
    song.parent.mkdir()
    shutil.copy(project.song_path, song)
    project.song_path = str(song)
    project.save(tmp_path / "a" / "p.choreo")
    shutil.move(tmp_path / "a", tmp_path / "b")
    moved = Project.load(tmp_path / "b" / "p.choreo")
    assert moved.song_path == str(tmp_path / "b" / "song.wav") and not moved.missing_files()


def test_not_a_project_is_a_clear_error(tmp_path):
    bad = tmp_path / "x.choreo"
    bad.write_text("[1, 2]")
    with pytest.raises(ProjectError, match="x.choreo"):
        Project.load(bad)


def test_pinning_an_unknown_segment_is_refused(project):
    from core.errors import LibraryError
    with pytest.raises(LibraryError, match="nope"):
        set_pin(project, 0, "nope")


def test_the_meter_is_the_detected_one_until_the_user_sets_one(write_click, tmp_path):
    p = Project(song_path=str(write_click(bpm=100.0, seconds=20.0, beats_per_bar=3)))
    assert p.beats_per_bar is None and p.song.grid.beats_per_bar == 3
    path = tmp_path / "waltz.choreo"
    p.save(path)
    assert json.loads(path.read_text())["grid"]["beats_per_bar"] is None
    assert Project.load(path).beats_per_bar is None
    p.history.push(set_grid(p, beats_per_bar=6))
    assert p.song.grid.beats_per_bar == 6
    # the accented clicks (every third, from 0 s) still start the bars: 6 is a multiple of the accent period
    assert all(abs(start / 1.8 - round(start / 1.8)) < 0.04 for start in p.song.grid.bars[:, 0])
    p.history.undo()
    assert p.beats_per_bar is None and p.song.grid.beats_per_bar == 3


def test_another_library_keeps_the_pins_and_likes_it_has_and_drops_the_others(demo_song_path, demo_library):
    from core.library import Library
    from core.project import Project
    project = Project(song_path=str(demo_song_path))
    ids = [s.id for s in demo_library.segments]
    project.pins = {1: ids[0], 2: ids[40]}
    project.likes = {1: [ids[0], ids[41]], 3: [ids[42]]}
    project.feedback = {1: {"round": 1, "shown": [ids[0]]}, 3: {"round": 1, "shown": [ids[42]]}}
    keep = [m for m, s in enumerate(demo_library.segments) if s.dance == demo_library.segments[0].dance]
    assert 0 in keep and 40 not in keep and 41 not in keep and 42 not in keep
    smaller = Library(demo_library.skeleton, demo_library.roles, demo_library.fps, demo_library.dances,
                      [demo_library.segments[m] for m in keep],
                      type(demo_library.features)(sim_scale=demo_library.features.sim_scale,
                                                  **{k: v[keep] for k, v in demo_library.features.__dict__.items()
                                                     if k != "sim_scale"}))
    events = []
    project.subscribe(events.append)
    assert project.use_library(smaller, "/somewhere") == 3  # one pin, two likes
    assert project.pins == {1: ids[0]} and project.likes == {1: [ids[0]]}
    assert project.feedback == {1: {"round": 1, "shown": [ids[0]]}}
    assert project.library is smaller and project.library_path == "/somewhere" and events == ["library"]


def test_a_first_downbeat_past_the_song_is_refused_naming_the_field(demo_song_path):
    project = Project(song_path=str(demo_song_path))
    project.first_downbeat = 1e9
    with pytest.raises(ProjectError, match=r"field 'grid.first_downbeat': 1e\+09 s is not within the song's beats"):
        project.song


def test_a_library_field_that_is_no_path_leaves_the_project_with_no_library_not_the_demo(tmp_path, demo_song_path):
    from core.project import NO_LIBRARY
    path = tmp_path / "odd.choreo"
    Project(song_path=str(demo_song_path)).save(path)
    data = json.loads(path.read_text())
    data["library"] = 7
    path.write_text(json.dumps(data))
    project = Project.load(path)
    assert any("field 'library' dropped: 7 is not the path of a library" in w for w in project.load_warnings)
    assert project.library_path == NO_LIBRARY and project.missing_files() == [NO_LIBRARY]
    with pytest.raises(ProjectError, match="no library chosen"):
        project.library
