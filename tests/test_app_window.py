"""The studio window driven as a user drives it (pytest-qt under Xvfb, real OpenGL on llvmpipe)."""
import json

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QObject, Qt

from core.motion.bvh import read_bvh
from core.music.beats import TRACKER_NAMES, load_madmom
from core.render.renderer import CLEAR_COLOR


def test_opens_on_the_demo_ready_to_play(window):
    assert window.windowTitle() == "Choreo Studio - demo_song"
    assert window.project.plan is not None and len(window.timeline.labels) == window.project.song.n_bars
    assert "audio" in window.audio_label.text()


def test_once_the_first_dance_is_made_the_studio_loads_the_layer_steps_compiled_loop(demo_library, qtbot, monkeypatch,
                                                                                     request):
    from app.main import make_project
    from app.window import MainWindow
    from core import kernels
    kernels.wait_until_loaded()  # whatever loaded it before this test, then as a new process finds it
    monkeypatch.setattr(kernels, "_loading", None)
    request.getfixturevalue("unloaded")
    w = MainWindow(make_project(None))
    qtbot.addWidget(w)
    w.show()
    qtbot.waitUntil(lambda: w.ready, timeout=60000)
    qtbot.waitUntil(lambda: kernels._loading is not None, timeout=10000)
    assert kernels.wait_until_loaded()
    w.undo.setClean()


def test_choreograph_a_bar_generate_undo_redo_save_and_export(window, qtbot, tmp_path):
    w = window
    w.select_bar(2)
    searched(qtbot, w)
    first = list(w.grid.cells)
    assert len(first) == 6 and w.grid.info.text().startswith("round 1")
    liked = first[1].segment_id
    qtbot.mouseDClick(first[1].view, Qt.LeftButton)
    assert w.project.likes == {2: [liked]}
    assert first[1].like.isChecked()
    w.grid.search.click()
    qtbot.waitUntil(lambda: not w.searching, timeout=30000)
    second = [c.segment_id for c in w.grid.cells]
    assert w.grid.info.text().startswith("round 2") and not set(second) & {c.segment_id for c in first}
    chosen = second[0]
    w.grid.selected = chosen
    w.grid.set_button.click()
    assert w.project.pins == {2: chosen}
    w.generate_action.trigger()
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.placements[2].segment == chosen, timeout=30000)
    plan = w.project.plan
    assert plan.placements[2].pinned and all(p.segment for p in plan.placements)
    assert w.timeline.labels[2] == chosen and 2 in w.timeline.pinned

    w.undo.undo()  # the pin
    assert w.project.pins == {}
    w.undo.undo()  # the like
    assert w.project.likes == {}
    w.undo.redo()
    w.undo.redo()
    assert w.project.pins == {2: chosen} and w.project.likes == {2: [liked]}

    path = tmp_path / "mine.choreo"
    w.project.path = str(path)
    assert w.save() and w.windowTitle() == "Choreo Studio - mine"
    saved = json.loads(path.read_text())
    assert saved["pins"] == {"2": chosen} and saved["plan"] == w.project.plan.to_json()

    w.open_path(str(path))
    qtbot.waitUntil(lambda: w.ready, timeout=60000)
    assert w.project.to_json() == saved
    assert w.project.plan.to_json() == saved["plan"]

    out = tmp_path / "dance.bvh"
    w.export_bvh(str(out))
    assert read_bvh(out).n_frames == w.project.dance()[0].n_frames


def test_choosing_another_method_regenerates_with_the_pins_kept(window, qtbot):
    w = window
    pinned = set_from_grid(qtbot, w, 1, w.project.library.segments[9].id)
    combo = w.inspector.method
    index = combo.findData("random")
    combo.setCurrentIndex(index)
    combo.activated.emit(index)
    qtbot.waitUntil(lambda: not w.busy and w.project.plan is not None and w.project.plan.method == "random",
                    timeout=30000)
    assert w.project.method == "random" and w.project.plan.placements[1].segment == pinned
    assert w.inspector.parameter_editor("beta") is None and w.inspector.parameter_editor("seed") is not None
    w.undo.undo()
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.method == "authoring", timeout=30000)
    assert combo.currentData() == "authoring" and w.project.pins == {1: pinned}
    w.undo.undo()
    assert w.undo.isClean()


def test_the_tag_filter_restricts_the_dance_and_undoes(window, qtbot):
    w = window
    combo = w.inspector.tags
    assert combo.itemText(0) == "All dances" and combo.findData({"demo": "yes"}) > 0
    index = combo.findData({"demo": "yes"})
    combo.setCurrentIndex(index)
    combo.activated.emit(index)
    qtbot.waitUntil(lambda: not w.busy and w.project.plan is not None, timeout=30000)
    assert w.project.tags == {"demo": "yes"}
    lib = w.project.library
    assert all(lib.dances[lib.dance_index(p.dance, p.mirrored)].tags == {"demo": "yes"} for p in w.project.plan.placements)
    w.undo.undo()
    qtbot.waitUntil(lambda: not w.busy, timeout=30000)
    assert w.project.tags == {} and combo.currentIndex() == 0 and w.undo.isClean()


def test_viewport_shows_the_dancer(window, qtbot):
    qtbot.wait(300)
    image = window.viewport.grabFramebuffer()
    pixels = np.array([[image.pixelColor(x, y).getRgb()[:3] for x in range(0, image.width(), 8)]
                       for y in range(0, image.height(), 8)])
    clear = np.round(np.array(CLEAR_COLOR) * 255)
    assert (np.abs(pixels - clear).sum(axis=2) > 60).mean() > 0.01


class PaintCounter(QObject):
    def __init__(self, widget):
        super().__init__()
        self.count = 0
        widget.installEventFilter(self)

    def eventFilter(self, obj, event):
        self.count += event.type() == QEvent.Paint
        return False


def test_a_paused_studio_repaints_nothing_until_the_frame_to_show_changes(window, qtbot):
    """With software OpenGL a repaint per timer tick kept both cores busy, starving the workers."""
    paints = PaintCounter(window.viewport)
    qtbot.wait(600)
    assert paints.count == 0
    window.seek(2.0)
    qtbot.waitUntil(lambda: paints.count >= 1, timeout=5000)
    qtbot.wait(300)
    assert paints.count == 1


def test_the_looping_previews_rest_while_a_worker_computes(window, qtbot, monkeypatch):
    import time
    window.select_bar(2)
    searched(qtbot, window)
    qtbot.waitUntil(lambda: 2 in window.candidates_of, timeout=30000)
    paints = PaintCounter(window.grid.cells[0].view)
    qtbot.waitUntil(lambda: paints.count >= 3, timeout=5000)  # a preview plays
    method = type(window.project.method_object())
    monkeypatch.setattr(method, "prepare", lambda self, library, progress: time.sleep(1.5))  # a long Generate
    qtbot.keyClick(window, Qt.Key_G)
    qtbot.waitUntil(lambda: window.busy, timeout=5000)
    qtbot.wait(50)
    paints.count = 0
    qtbot.wait(800)
    assert window.busy and paints.count == 0
    qtbot.waitUntil(lambda: not window.busy, timeout=30000)
    qtbot.waitUntil(lambda: paints.count >= 3, timeout=5000)  # and play again after it
    from app import tasks
    qtbot.waitUntil(lambda: not tasks._running, timeout=30000)  # the quality report's worker too


def test_grid_correction_updates_bars_and_refills(window, qtbot):
    bars = window.project.song.n_bars
    window.inspector.meter.setValue(3)
    window.inspector.meter.editingFinished.emit()
    qtbot.waitUntil(lambda: not window.busy and len(window.project.plan.placements) == window.project.song.n_bars,
                    timeout=30000)
    assert window.project.song.grid.beats_per_bar == 3 and window.project.song.n_bars > bars
    window.undo.undo()
    qtbot.waitUntil(lambda: not window.busy and len(window.project.plan.placements) == bars, timeout=30000)


def test_the_three_halves_button_repairs_a_two_to_three_tempo_error(window, qtbot):
    w = window
    tempo = w.project.song.grid.tempo
    qtbot.mouseClick(w.inspector.three_halves, Qt.LeftButton)
    qtbot.waitUntil(lambda: not w.busy and len(w.project.plan.placements) == w.project.song.n_bars, timeout=30000)
    assert w.project.tempo_factor == pytest.approx(1.5)
    assert w.project.song.grid.tempo == pytest.approx(1.5 * tempo, rel=0.01)
    qtbot.mouseClick(w.inspector.two_thirds, Qt.LeftButton)
    qtbot.waitUntil(lambda: not w.busy, timeout=30000)
    assert w.project.tempo_factor == pytest.approx(1.0)
    w.undo.undo()
    w.undo.undo()
    qtbot.waitUntil(lambda: not w.busy, timeout=30000)
    assert w.undo.isClean()


def test_playback_without_audio_runs_on_the_wall_clock(window, qtbot):
    window.play_pause()
    qtbot.wait(400)
    window.play_pause()
    t = window.player.position()
    assert 0.2 < t < 2.0
    assert window.timeline.playhead == pytest.approx(t, abs=0.1)


def test_bad_song_is_reported_not_raised(window, qtbot, tmp_path):
    bad = tmp_path / "broken.wav"
    bad.write_bytes(b"not audio at all" * 50)
    before, title = window.project, window.windowTitle()
    window.open_path(str(bad))
    qtbot.waitUntil(lambda: getattr(window, "last_error", "").startswith(str(bad)), timeout=30000)
    assert "broken.wav" in window.last_error
    # the previous document is untouched and still works; the bad file is not a recent file
    assert window.project is before and window.windowTitle() == title and window.ready
    assert str(bad) not in [a.text() for a in window.recent_menu.actions()]
    pins = dict(before.pins)
    qtbot.keyClick(window, Qt.Key_G)
    qtbot.waitUntil(lambda: not window.busy, timeout=30000)
    assert window.project.plan is not None and window.project.pins == pins


def test_video_export_from_the_studio(window, qtbot, tmp_path):
    out = tmp_path / "dance.mp4"
    import dataclasses
    made = window.project.stitched()  # already made; the export renders it: a second of it here
    window.project._dance = dataclasses.replace(made, stitched=dataclasses.replace(made.stitched,
                                                                                 motion=made.motion.frames(0, 30)))
    window.export_video(str(out), size=(160, 120))
    qtbot.waitUntil(out.exists, timeout=60000)


def test_the_inspector_shows_the_tracker_and_the_detected_meter(window):
    f = window.project.song.features
    assert window.inspector.fields["beats"].text() == TRACKER_NAMES[f.tracker]
    assert f"detected {f.meter}, confidence {f.meter_confidence:.2f}" in window.inspector.fields["meter"].text()
    assert window.inspector.meter.value() == window.project.song.grid.beats_per_bar


def test_return_in_an_unchanged_meter_box_is_not_an_edit(window, qtbot):
    box = window.inspector.meter
    box.setFocus()
    qtbot.keyClick(box, Qt.Key_Return)
    box.clearFocus()
    assert window.undo.count() == 0 and window.project.beats_per_bar is None


def test_the_about_box_names_the_beat_tracker_and_pytorch_licences(window, qtbot):
    from PySide6.QtWidgets import QMessageBox
    help_menu = next(a.menu() for a in window.menuBar().actions() if a.text() == "&Help")
    next(a for a in help_menu.actions() if "About" in a.text()).trigger()
    box = window.findChild(QMessageBox, "about")
    qtbot.waitUntil(box.isVisible)
    assert "librosa" in box.text()
    if load_madmom() is not None:
        assert "CC BY-NC-SA" in box.text()
    import importlib.util
    if importlib.util.find_spec("torch") is not None:
        assert "torch" in box.text() and "BSD 3-Clause" in box.text()
    box.accept()


def dance_folder(tmp_path, library, n):
    from core.motion.bvh import write_bvh
    motion = library.dances[0].motion
    for i in range(n):
        write_bvh(tmp_path / f"d{i}.bvh", motion.frames(0, motion.n_frames - 20 * i))
    (tmp_path / "d0.json").write_text(json.dumps({"bpm": 100}))
    for i in range(1, n):
        (tmp_path / f"d{i}.json").write_text(json.dumps({"bpm": 100}))
    return tmp_path


def test_importing_a_folder_keeps_the_library_in_the_cache_not_in_the_folder(window, qtbot, tmp_path):
    folder = dance_folder(tmp_path, window.project.library, 2)
    before = sorted(p.name for p in folder.iterdir())
    window.import_library(str(folder))
    qtbot.waitUntil(lambda: window.project.library_path == str(folder) and not window.busy, timeout=60000)
    assert sorted(p.name for p in folder.iterdir()) == before  # nothing written into the user's folder
    assert {d.name for d in window.project.library.dances} == {"d0", "d1"}
    assert window.project.plan is not None


def test_the_library_in_use_is_named_and_a_song_opened_next_dances_with_it(window, qtbot, tmp_path,
                                                                           demo_song_path):
    """The status bar names the library; after an import from the File menu, a song opened as
    ``choreo-studio SONG`` does opens with that library, not the demo's."""
    from PySide6.QtWidgets import QFileDialog
    from app.main import studio_window
    w = window
    label = w.statusBar().findChild(type(w.time_label), "library-name")
    assert label.text() == "Library: demo"
    folder = dance_folder(tmp_path, w.project.library, 2)
    import unittest.mock
    with unittest.mock.patch.object(QFileDialog, "getExistingDirectory", lambda *a, **k: str(folder)):
        file_menu = next(a.menu() for a in w.menuBar().actions() if a.text() == "&File")
        next(a for a in file_menu.actions() if "library" in a.text()).trigger()
        qtbot.waitUntil(lambda: w.project.library_path == str(folder) and not w.busy, timeout=60000)
    assert label.text() == f"Library: {folder.name}" and label.toolTip() == str(folder)
    later = studio_window(str(demo_song_path))
    qtbot.addWidget(later, before_close_func=lambda w: w.undo.setClean())
    assert later.project.library_path == str(folder)
    qtbot.waitUntil(lambda: later.ready, timeout=60000)
    assert {d.name for d in later.project.library.dances} == {"d0", "d1"}


def test_the_import_dialog_cancels(window, qtbot, tmp_path):
    from PySide6.QtWidgets import QProgressDialog, QPushButton
    folder = dance_folder(tmp_path, window.project.library, 4)
    library = window.project.library
    window.import_library(str(folder))
    dialog = window.findChild(QProgressDialog, "import-progress")
    qtbot.mouseClick(dialog.findChild(QPushButton), Qt.LeftButton)
    qtbot.waitUntil(lambda: "cancelled" in window.statusBar().currentMessage(), timeout=60000)
    assert window.project.library is library and window.project.library_path != str(folder)


def answer_when_asked(qtbot, button):
    """Click ``button`` of the unsaved-changes question as soon as it shows (it is modal)."""
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication, QMessageBox

    def click():
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox) and box.objectName() == "unsaved-changes":
            qtbot.mouseClick(box.button(button), Qt.LeftButton)
        else:
            QTimer.singleShot(50, click)
    QTimer.singleShot(50, click)


@pytest.mark.parametrize("answer", ["cancel", "discard"])
def test_opening_a_recent_file_over_unsaved_changes_asks_first(window, qtbot, demo_song_path, answer):
    from PySide6.QtWidgets import QMessageBox
    w = window
    w._remember(str(demo_song_path))
    w.select_bar(1)
    searched(qtbot, w)
    qtbot.mouseDClick(w.grid.cells[0].view, Qt.LeftButton)  # a like: an unsaved change
    assert not w.undo.isClean()
    before = w.project
    recent = next(a for a in w.recent_menu.actions() if a.text() == str(demo_song_path))
    answer_when_asked(qtbot, QMessageBox.Cancel if answer == "cancel" else QMessageBox.Discard)
    recent.trigger()
    if answer == "cancel":
        assert w.project is before and w.project.likes  # nothing replaced, the like kept
    else:
        qtbot.waitUntil(lambda: w.project is not before and w.ready, timeout=60000)
        assert w.project.likes == {} and w.undo.isClean()


def test_an_autosave_without_edits_or_older_than_the_save_is_not_offered(qtbot, tmp_path, demo_song_path):
    import os
    from app.main import recover
    from app.window import autosave_path
    from core.project import Project
    song_only = Project(song_path=str(demo_song_path))
    untouched = autosave_path(song_only)
    Project(song_path=str(demo_song_path)).save(untouched)  # an autosave holding no edit
    assert recover(song_only, None) is song_only and not untouched.exists()  # no question asked

    document = tmp_path / "dance.choreo"
    Project(song_path=str(demo_song_path)).save(document)
    project = Project.load(document)
    edited = Project.load(document)
    edited.pins = {3: "x:1"}
    stale = autosave_path(project)
    edited.save(stale)
    os.utime(stale, (document.stat().st_mtime - 60,) * 2)  # the document was saved after it
    assert recover(project, None) is project and not stale.exists()


def test_an_autosave_with_newer_edits_is_offered_and_recovered(qtbot, tmp_path, demo_song_path):
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication, QMessageBox
    from app.main import recover
    from app.window import autosave_path
    from core.project import Project
    document = tmp_path / "dance.choreo"
    Project(song_path=str(demo_song_path)).save(document)
    project = Project.load(document)
    edited = Project.load(document)
    edited.likes = {2: ["x:1"]}
    edited.save(autosave_path(project))
    asked = []

    def yes():
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox):
            asked.append(box.text())
            qtbot.mouseClick(box.button(QMessageBox.Yes), Qt.LeftButton)
        else:
            QTimer.singleShot(50, yes)
    QTimer.singleShot(50, yes)
    recovered = recover(project, None)
    assert asked and "dance.choreo" in asked[0]
    assert recovered.likes == {2: ["x:1"]} and recovered.path == str(document)


def set_from_grid(qtbot, w, bar: int, segment_id: str) -> str:
    """Select ``bar``, make ``segment_id`` the grid's selected move and press Set: the bar pinned to it."""
    w.select_bar(bar)
    searched(qtbot, w)
    w.grid.selected = segment_id
    w.grid.set_button.click()
    return segment_id


def searched(qtbot, w):
    """Wait for the feedback round the window is finding on a worker, if any."""
    qtbot.waitUntil(lambda: not w.searching, timeout=30000)


def click_bar(qtbot, w, k):
    """A real mouse click in the middle of bar ``k`` on the timeline."""
    from PySide6.QtCore import QPoint
    x = float(w.timeline.x_of(w.project.song.grid.bars[k].mean()))
    qtbot.mouseClick(w.timeline, Qt.LeftButton, pos=QPoint(int(x), w.timeline.height() // 2))
    searched(qtbot, w)  # the bar's round, found on a worker


def test_the_keyboard_drives_the_studio_from_launch_and_after_a_bar_click(window, qtbot):
    w = window
    assert w.focusWidget() is w.timeline  # not the beats-per-bar box, which would swallow keys
    qtbot.keyClick(w.focusWidget(), Qt.Key_Right)
    assert w.selected_bar == 0
    searched(qtbot, w)
    click_bar(qtbot, w, 3)
    assert w.selected_bar == 3 and w.focusWidget() is w.timeline
    qtbot.keyClick(w.focusWidget(), Qt.Key_Right)
    searched(qtbot, w)
    assert w.selected_bar == 4 and w.grid.title.text() == "Bar 4: candidates"
    qtbot.keyClick(w.focusWidget(), Qt.Key_S)
    searched(qtbot, w)
    assert w.grid.info.text().startswith("round 2")
    qtbot.keyClick(w.focusWidget(), Qt.Key_Return)  # Set: the selected candidate pinned
    assert w.project.pins == {4: w.grid.selected}
    assert w.undo.count() == 1 and w.project.beats_per_bar is None  # no grid edit on the way


def test_an_edited_meter_commits_once_and_hands_the_keys_back(window, qtbot):
    w = window
    box = w.inspector.meter
    qtbot.mouseClick(box.lineEdit(), Qt.LeftButton)
    box.lineEdit().selectAll()
    qtbot.keyClicks(box.lineEdit(), "3")
    qtbot.keyClick(box.lineEdit(), Qt.Key_Return)
    assert w.project.beats_per_bar == 3 and w.undo.count() == 1
    assert w.focusWidget() is w.timeline
    qtbot.waitUntil(lambda: not w.busy, timeout=30000)
    qtbot.keyClick(w.focusWidget(), Qt.Key_Right)
    assert w.selected_bar == 0 and w.undo.count() == 1


def test_before_the_song_is_analysed_the_inspector_shows_no_placeholder(qtbot, demo_library):
    from app.main import make_project
    from app.window import MainWindow
    from core.methods.authoring import DEFAULT_BETA
    from core.search import DEFAULT_RHO
    w = MainWindow(make_project(None))
    qtbot.addWidget(w)
    w.show()
    assert not w.ready
    ins = w.inspector
    assert ins.meter.text().strip() == "" and not ins.meter.isEnabled()  # no made-up "2 beats per bar"
    assert ins.parameter_editor("beta").value() == pytest.approx(DEFAULT_BETA)
    assert ins.rho.value() == pytest.approx(DEFAULT_RHO)
    assert all(label.text() in ("", "-") for label in ins.fields.values())
    qtbot.waitUntil(lambda: w.ready, timeout=60000)
    assert ins.meter.value() == w.project.song.grid.beats_per_bar and ins.meter.isEnabled()


def test_the_panels_follow_set_undo_and_a_new_library(window, qtbot, tmp_path):
    w = window
    click_bar(qtbot, w, 2)
    before = w.inspector.fields["segment"].text()
    chosen = w.grid.cells[3].segment_id
    assert chosen != before
    qtbot.mouseClick(w.grid.cells[3].view, Qt.LeftButton)
    qtbot.mouseClick(w.grid.set_button, Qt.LeftButton)
    assert w.inspector.fields["segment"].text() == chosen and "pinned" in w.inspector.fields["bar"].text()
    w.undo.undo()
    assert w.inspector.fields["segment"].text() == before and "pinned" not in w.inspector.fields["bar"].text()
    folder = dance_folder(tmp_path, w.project.library, 2)
    w.import_library(str(folder))
    qtbot.waitUntil(lambda: w.project.library_path == str(folder) and not w.busy, timeout=60000)
    assert w.grid.cells == [] and not w.grid.set_button.isEnabled()  # no stale candidates to click


def test_the_window_fits_a_small_screen_and_keeps_the_size_the_user_gave_it(window, qtbot):
    from PySide6.QtCore import QRect
    from app.window import default_size
    w = window
    width, height = default_size(QRect(0, 0, 1366, 768 - 30))  # a laptop's screen, less a panel
    assert width <= 1366 and height <= 768 - 30 - 30  # and the title bar
    hint = w.minimumSizeHint()
    assert hint.width() <= 1366 and hint.height() <= 768 - 30
    w.resize(1280, 700)
    qtbot.waitUntil(lambda: w.size().height() == 700)
    click_bar(qtbot, w, 2)  # candidates appear in the dock
    qtbot.keyClick(w.focusWidget(), Qt.Key_S)
    qtbot.wait(100)
    assert (w.width(), w.height()) == (1280, 700)
    assert w.minimumSizeHint().height() <= 700


def test_a_folder_with_a_bad_file_imports_the_rest_and_lists_the_skipped_file(window, qtbot, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QFileDialog, QMessageBox
    w = window
    folder = dance_folder(tmp_path, w.project.library, 2)
    (folder / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *a, **k: str(folder))
    file_menu = next(a.menu() for a in w.menuBar().actions() if a.text() == "&File")
    next(a for a in file_menu.actions() if "library" in a.text()).trigger()
    qtbot.waitUntil(lambda: w.findChild(QMessageBox, "import-skipped") is not None, timeout=60000)
    box = w.findChild(QMessageBox, "import-skipped")
    assert "broken.bvh" in box.text() and str(folder / "broken.bvh") in box.detailedText()
    assert {d.name for d in w.project.library.dances} == {"d0", "d1"}
    box.accept()


def test_a_song_never_analysed_shows_a_progress_bar_saying_what_it_does(qtbot, write_click, demo_library,
                                                                       monkeypatch):
    from PySide6.QtCore import QThreadPool
    from PySide6.QtWidgets import QProgressBar
    from app.main import make_project
    from app.window import MainWindow
    shown = []  # what the status bar showed at each progress report (they may all arrive at once)

    def loading(self, fraction, message):
        loading.original(self, fraction, message)
        bar = self.findChild(QProgressBar, "load-progress")
        shown.append((bar.isVisible(), bar.format(), self.ready))

    loading.original = MainWindow._loading
    monkeypatch.setattr(MainWindow, "_loading", loading)
    song = write_click("fresh.wav", bpm=111, seconds=40)
    w = MainWindow(make_project(str(song)))
    w.show()
    try:
        qtbot.waitUntil(lambda: w.ready, timeout=60000)
        assert any(visible and "analysing the song" in text and not ready for visible, text, ready in shown)
        assert not w.findChild(QProgressBar, "load-progress").isVisible()
    finally:
        w.close()
        QThreadPool.globalInstance().waitForDone(60000)  # the dance's quality report, as main() waits


def test_quitting_while_a_worker_generates_touches_no_deleted_widget(qtbot, demo_library, capfd):
    from PySide6.QtCore import QThreadPool
    from app.main import make_project
    from app.window import MainWindow
    w = MainWindow(make_project(None))
    w.show()
    w.activateWindow()
    qtbot.waitUntil(lambda: w.ready and w.isActiveWindow() and w.preparing is None, timeout=60000)
    project = w.project
    qtbot.keyClick(w.timeline, Qt.Key_G)  # Generate, in a worker
    assert w.busy
    w.close()
    w.deleteLater()
    qtbot.wait(50)  # Qt deletes the window and its undo stack, status bar, timeline...
    assert QThreadPool.globalInstance().waitForDone(60000)
    qtbot.wait(100)  # the worker's answer arrives: it must be dropped, not raise
    project.changed("plan")  # nor may the document still call into the closed window
    assert "already deleted" not in capfd.readouterr().err


@pytest.mark.parametrize("answer", ["cancel", "discard"])
def test_importing_a_library_over_unsaved_pins_asks_and_drops_pins_it_cannot_keep(
        window, qtbot, tmp_path, monkeypatch, answer):
    from PySide6.QtWidgets import QFileDialog, QMessageBox
    w = window
    click_bar(qtbot, w, 2)
    qtbot.keyClick(w.focusWidget(), Qt.Key_Return)  # a pin: an unsaved change
    old_library = w.project.library
    folder = dance_folder(tmp_path, old_library, 2)
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *a, **k: str(folder))
    answer_when_asked(qtbot, QMessageBox.Cancel if answer == "cancel" else QMessageBox.Discard)
    file_menu = next(a.menu() for a in w.menuBar().actions() if a.text() == "&File")
    next(a for a in file_menu.actions() if "library" in a.text()).trigger()
    if answer == "cancel":
        assert w.project.library is old_library and 2 in w.project.pins
        return
    qtbot.waitUntil(lambda: w.project.library_path == str(folder) and not w.busy and w.project.plan is not None,
                    timeout=60000)
    assert w.project.pins == {}  # its move is not in the new library
    assert all(p.dance in ("d0", "d1") for p in w.project.plan.placements)
    assert w.windowTitle().endswith("*") and w.undo.count() == 0  # a changed document, no stale history


def test_choosing_the_two_level_method_trains_it_with_a_progress_dialog_then_generates(window, qtbot):
    pytest.importorskip("torch")
    from PySide6.QtWidgets import QProgressDialog
    w = window
    # a short training: the defaults take about a minute on the demo
    w.project.method_parameters["two-level"] = {"epochs": 3, "autoencoder_epochs": 11}
    combo = w.inspector.method
    combo.setFocus()
    while combo.currentData() != "two-level":
        qtbot.keyClick(combo, Qt.Key_Down)
    # the methods passed on the way generate first, one after the other
    qtbot.waitUntil(lambda: w.findChild(QProgressDialog, "method-preparation") is not None, timeout=120000)
    dialog = w.findChild(QProgressDialog, "method-preparation")
    qtbot.waitUntil(lambda: "epoch" in dialog.labelText(), timeout=60000)
    # a bound on a loaded machine, not a speed target (that is benchmarks/bench_two_level.py)
    qtbot.waitUntil(lambda: not w.busy and w.project.plan is not None and w.project.plan.method == "two-level",
                    timeout=300000)
    assert not dialog.isVisible()
    assert w.project.plan.start == pytest.approx(w.project.song.grid.bars[0, 0])


def test_a_method_chosen_while_another_generates_is_prepared_with_its_dialog_after_it(window, qtbot, monkeypatch):
    """The worker computes the plan of the method it was started for; the one chosen meanwhile
    follows, with its own preparation dialog (it once trained inside the first one's worker,
    with no progress shown)."""
    pytest.importorskip("torch")
    import time
    from PySide6.QtWidgets import QProgressDialog
    w = window
    # settings of its own, so that no earlier test has trained these models
    w.project.method_parameters["two-level"] = {"epochs": 2, "autoencoder_epochs": 7}
    authoring = w.project.method_object()
    monkeypatch.setattr(type(authoring), "prepare", lambda self, library, progress: time.sleep(2))
    qtbot.keyClick(w, Qt.Key_G)
    qtbot.waitUntil(lambda: w.busy, timeout=10000)
    w.change_method("two-level")
    qtbot.waitUntil(lambda: w.findChild(QProgressDialog, "method-preparation") is not None, timeout=120000)
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.method == "two-level", timeout=300000)


def test_the_quality_panel_shows_the_report_of_the_dance_on_screen(window, qtbot):
    """The viewport gets the new dance first; its quality report follows from a worker."""
    window.inspector.quality.setText("")
    qtbot.keyClick(window, Qt.Key_G)
    qtbot.waitUntil(lambda: not window.busy, timeout=30000)
    report = window.project.quality_report()
    line = f"seam jump ratio: {report['seam_jump_ratio']:.3f}"
    qtbot.waitUntil(lambda: line in window.inspector.quality.text(), timeout=30000)
    assert window.positions is window.project.stitched().positions


def test_a_worst_moment_clicked_in_the_quality_panel_takes_the_playhead_there(window, qtbot):
    """The report's worst moments (time, joint, ratio) are listed under the figures; a click on
    one moves the playhead to its time."""
    qtbot.keyClick(window, Qt.Key_G)
    qtbot.waitUntil(lambda: not window.busy, timeout=30000)
    moments = window.project.quality_report()["worst_moments"]
    listed = window.inspector.moments
    shown = f"{moments[-1]['time']:.2f} s  {moments[-1]['joint']}"
    qtbot.waitUntil(lambda: listed.count() == len(moments) > 0
                    and listed.item(listed.count() - 1).text().startswith(shown), timeout=30000)
    assert "largest step ratio" in window.inspector.quality.text()
    last = listed.item(listed.count() - 1)
    listed.scrollToItem(last)
    qtbot.mouseClick(listed.viewport(), Qt.LeftButton, pos=listed.visualItemRect(last).center())
    assert window.player.position() == pytest.approx(moments[-1]["time"], abs=0.05)


def test_a_document_opened_readies_its_method_for_the_first_pin_change(demo_library, qtbot, monkeypatch):
    """The plan made as a document opens is a generate like any other: the method's idle work
    (``prepare_edits``) follows it, with the document's request."""
    from app.main import make_project
    from app.window import MainWindow
    from core.methods.authoring import Authoring
    calls = []
    monkeypatch.setattr(Authoring, "prepare_edits", lambda self, request, should_stop: calls.append(request))
    w = MainWindow(make_project(None))
    qtbot.addWidget(w)
    w.show()
    qtbot.waitUntil(lambda: w.ready and len(calls) == 1 and w.preparing is None, timeout=60000)
    assert calls[0].song is w.project.song and calls[0].pinned_bars() == {}
    w.undo.setClean()


def test_the_idle_work_after_a_generate_gives_way_to_the_next_one(window, qtbot, monkeypatch):
    """After a generate the method readies itself for the next pin change on a worker; a
    generate asked for meanwhile stops that work, runs after it, and readies the method again."""
    import threading
    import time
    from core.methods.authoring import Authoring
    w = window
    calls, stopped = [], threading.Event()

    def slow_prepare(self, request, should_stop):
        calls.append(request)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if should_stop():
                stopped.set()
                return
            time.sleep(0.005)
    monkeypatch.setattr(Authoring, "prepare_edits", slow_prepare)
    w.generate_action.trigger()
    qtbot.waitUntil(lambda: not w.busy and w.preparing is not None and len(calls) == 1, timeout=30000)
    pinned = w.project.library.segments[9].id
    w.select_bar(1)
    searched(qtbot, w)
    w.grid.selected = pinned
    w.grid.set_button.click()
    w.generate_action.trigger()
    qtbot.waitUntil(stopped.is_set, timeout=5000)
    qtbot.waitUntil(lambda: w.project.plan.placements[1].segment == pinned and len(calls) == 2, timeout=30000)
    assert calls[1].pinned_bars() == {1: w.project.library.index(pinned)}


def visible_messages(w):
    from PySide6.QtWidgets import QMessageBox
    return [b.text() for b in w.findChildren(QMessageBox) if b.isVisible()]


def test_every_method_of_the_method_box_generates_with_the_pin_kept_and_no_error(window, qtbot):
    """The method box stepped through with the keyboard, as a user does: each method the studio
    lists makes its dance with the pinned bar kept, and nothing goes wrong on screen."""
    from core.methods import METHODS
    w = window
    w.project.method_parameters["two-level"] = {"epochs": 2, "autoencoder_epochs": 4}  # a quick training
    pinned = set_from_grid(qtbot, w, 1, w.project.library.segments[9].id)
    combo = w.inspector.method
    for name in list(METHODS)[1:]:
        if METHODS[name].unavailable():
            continue
        combo.setFocus()
        while combo.currentData() != name:
            qtbot.keyClick(combo, Qt.Key_Down)
        qtbot.waitUntil(lambda: not w.busy and w.project.plan is not None and w.project.plan.method == name,
                        timeout=300000)
        assert getattr(w, "last_error", None) is None and visible_messages(w) == [], name
        assert w.project.bar_placement(1).pinned and w.project.bar_placement(1).segment == pinned, name


def test_a_project_saved_with_the_features_method_opens_and_generates_in_the_studio(window, qtbot, tmp_path):
    w = window
    w.change_method("features")
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.method == "features", timeout=60000)
    path = tmp_path / "features.choreo"
    w.project.save(path)
    w.undo.setClean()
    w.open_path(str(path))
    qtbot.waitUntil(lambda: w.ready and w.project.path == str(path), timeout=60000)
    before = w.project.plan
    w.generate_action.trigger()
    qtbot.waitUntil(lambda: not w.busy and w.project.plan is not before, timeout=60000)
    assert w.project.plan.method == "features"
    assert getattr(w, "last_error", None) is None and visible_messages(w) == []


def test_a_long_training_shows_the_time_left_and_cancels_from_its_dialog(window, qtbot):
    pytest.importorskip("torch")
    from PySide6.QtWidgets import QProgressDialog, QPushButton
    w = window
    before = w.project.plan
    w.project.method_parameters["two-level"] = {"epochs": 5000, "autoencoder_epochs": 5000}
    w.change_method("two-level")
    qtbot.waitUntil(lambda: w.findChild(QProgressDialog, "method-preparation") is not None, timeout=60000)
    dialog = w.findChild(QProgressDialog, "method-preparation")
    qtbot.waitUntil(lambda: "left)" in dialog.labelText(), timeout=120000)
    cancel = next(b for b in dialog.findChildren(QPushButton) if b.text() == "Cancel")
    qtbot.mouseClick(cancel, Qt.LeftButton)
    qtbot.waitUntil(lambda: not w.busy, timeout=30000)  # within an epoch or so, not 5,000 of them
    assert w.project.plan is before and not dialog.isVisible()
    assert "cancelled" in w.statusBar().currentMessage()
    assert getattr(w, "last_error", None) is None


def test_a_warning_of_the_engine_while_it_generates_is_shown_in_the_studio(window, qtbot, monkeypatch):
    import logging
    from core.methods.random_walk import RandomWalk
    made = RandomWalk.generate

    def warned(self, request):
        logging.getLogger("choreo").warning("the library has no music")
        return made(self, request)
    monkeypatch.setattr(RandomWalk, "generate", warned)
    w = window
    w.change_method("random")
    qtbot.waitUntil(lambda: any("the library has no music" in t for t in visible_messages(w)), timeout=60000)
    assert w.project.plan.method == "random"


def test_neither_the_studio_nor_the_command_line_reads_a_private_field_of_the_project(
        qtbot, demo_library, demo_song_path, monkeypatch, tmp_path):
    """Every attribute read and write of a Project is watched while a user session and CLI runs go on."""
    import sys
    from app.main import make_project
    from app.window import MainWindow
    from core.cli import main
    from core.project import Project
    touched = []
    read, write = object.__getattribute__, object.__setattr__

    def note(name):
        if name.startswith("_") and not name.startswith("__"):
            caller = sys._getframe(2).f_globals.get("__name__", "")
            if caller.startswith("app") or caller == "core.cli":
                touched.append((caller, name))

    def watched_read(self, name):
        note(name)
        return read(self, name)

    def watched_write(self, name, value):
        note(name)
        write(self, name, value)
    monkeypatch.setattr(Project, "__getattribute__", watched_read)
    monkeypatch.setattr(Project, "__setattr__", watched_write)
    w = MainWindow(make_project(None))
    qtbot.addWidget(w, before_close_func=lambda w: w.undo.setClean())
    w.show()
    qtbot.waitUntil(lambda: w.ready, timeout=60000)
    w.select_bar(2)
    searched(qtbot, w)
    w.grid.search.click()
    qtbot.waitUntil(lambda: not w.searching, timeout=30000)
    w.grid.selected = w.grid.cells[0].segment_id
    w.grid.set_button.click()
    w.preview_candidate(w.grid.cells[1].segment_id)
    before = w.project.plan
    w.generate_action.trigger()
    qtbot.waitUntil(lambda: not w.busy and w.project.plan is not before, timeout=60000)
    w.project.path = str(tmp_path / "p.choreo")
    assert w.save()
    song = str(demo_song_path)
    assert main(["generate", song, "--out", str(tmp_path / "d.bvh"), "--pin", f"1={demo_library.segments[4].id}"]) == 0
    assert main(["search", song, "--bar", "1"]) == 0
    assert touched == []


SESSION = """
import os, signal, sys
from PySide6.QtCore import QTimer, Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication
app = QApplication(sys.argv[:1])
from app.main import studio_window
w = studio_window(sys.argv[1])
w.show()
w.activateWindow()
def edit():
    if not (w.ready and w.isActiveWindow()):
        return QTimer.singleShot(100, edit)
    from PySide6.QtCore import QPoint
    x = int(w.timeline.x_of(w.project.song.grid.bars[2].mean()))
    QTest.mouseClick(w.timeline, Qt.LeftButton, pos=QPoint(x, w.timeline.height() // 2))  # bar 2
    QTest.keyClick(w.timeline, Qt.Key_K)  # pin its move
    w.autosave()
    if sys.argv[2] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    w.project.path = sys.argv[3]
    w.save()
    w.close()
    app.quit()
QTimer.singleShot(100, edit)
sys.exit(app.exec())
"""


def run_session(song, how: str, project: str = "") -> int:
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-c", SESSION, str(song), how, project], timeout=240).returncode


def test_work_recovered_after_a_killed_session_is_modified_until_saved(qtbot, tmp_path, demo_song_path):
    """A real studio process pins a bar, autosaves and is killed; the next session recovers the
    pin, shows the document as modified and asks before quitting; the autosave stays till then."""
    import shutil
    import signal
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication, QMessageBox
    from app.main import studio_window
    from app.window import autosave_path
    from core.project import Project
    song = tmp_path / "song.wav"
    shutil.copy(demo_song_path, song)
    assert run_session(song, "kill") == -signal.SIGKILL
    saved = autosave_path(Project(song_path=str(song)))
    assert saved.is_file()

    asked = []

    def answer(button, tries=200):
        """Click ``button`` of the question once it shows, for ten seconds at most."""
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox) and box.button(button) is not None:
            asked.append(box.text())
            qtbot.mouseClick(box.button(button), Qt.LeftButton)
        elif tries:
            QTimer.singleShot(50, lambda: answer(button, tries - 1))
    QTimer.singleShot(50, lambda: answer(QMessageBox.Yes))
    w = studio_window(str(song))
    qtbot.addWidget(w, before_close_func=lambda w: w.undo.setClean())
    w.show()
    w.activateWindow()
    qtbot.waitUntil(lambda: w.ready and w.isActiveWindow(), timeout=60000)
    assert len(asked) == 1 and "Recover them?" in asked[0]
    assert len(w.project.pins) == 1 and w.windowTitle().endswith(" *")
    QTimer.singleShot(50, lambda: answer(QMessageBox.Cancel))
    qtbot.keyClick(w, Qt.Key_Q, Qt.ControlModifier)
    qtbot.waitUntil(lambda: len(asked) == 2, timeout=15000)
    assert "Save the changes" in asked[1]
    assert w.isVisible() and saved.is_file()  # asked, and the answer kept both


def test_a_song_saved_as_a_project_and_closed_leaves_no_autosave_to_offer(qtbot, tmp_path, demo_song_path):
    """Edit a song, autosave, Save As a project and quit (a real process): opening the song
    again asks nothing, as no autosave under the song's name or the project's is left."""
    import shutil
    from app.main import make_project, recover
    from app.window import autosave_path
    from core.project import Project
    song = tmp_path / "song.wav"
    shutil.copy(demo_song_path, song)
    project = tmp_path / "dance.choreo"
    assert run_session(song, "save", str(project)) == 0
    assert project.is_file() and len(Project.load(project).pins) == 1
    opened = make_project(str(song))
    assert not autosave_path(opened).exists() and not autosave_path(Project.load(project)).exists()
    assert recover(opened, None) is opened


def test_a_method_filter_or_grid_change_leaves_no_bar_selected_and_starts_the_rounds_again(window, qtbot):
    """After two feedback rounds on a bar, each of a method, a tag filter and a meter change
    (made in the Inspector by keyboard) leaves every panel with no bar selected; the bar's next
    search is round 1 again, and an undo brings its rounds back."""
    w = window
    combo, tags, meter = w.inspector.method, w.inspector.tags, w.inspector.meter

    def two_rounds():
        click_bar(qtbot, w, 2)
        qtbot.waitUntil(lambda: "round 1" in w.grid.info.text(), timeout=30000)
        qtbot.keyClick(w.focusWidget(), Qt.Key_S)
        qtbot.waitUntil(lambda: "round 2" in w.grid.info.text(), timeout=30000)

    def changes():
        combo.setFocus()
        qtbot.keyClick(combo, Qt.Key_Down)
        yield "method"
        tags.setFocus()
        qtbot.keyClick(tags, Qt.Key_Down)
        yield "filter"
        meter.setFocus()
        qtbot.keyClick(meter.lineEdit(), Qt.Key_Up)
        qtbot.keyClick(meter.lineEdit(), Qt.Key_Return)
        yield "grid"
    two_rounds()
    for what in changes():
        qtbot.waitUntil(lambda: not w.busy, timeout=120000)
        assert w.selected_bar is None and w.timeline.selected is None, what
        assert w.grid.title.text() == "Select a bar on the timeline" and w.grid.cells == [], what
        assert w.project.feedback == {}, what
        two_rounds()
    w.undo.undo()  # the meter back, and the rounds made before it
    assert w.project.feedback[2]["round"] == 2


def test_a_long_preparation_keeps_saying_what_it_does_in_the_status_bar(window, qtbot, monkeypatch):
    """Past the 8 s a passing message lasts, the status bar still says what the preparation
    dialog says; the result replaces it."""
    import time
    from PySide6.QtWidgets import QProgressDialog
    from core.methods.authoring import Authoring
    w = window

    def prepare(self, library, progress=None):
        for epoch in range(1, 11):
            progress(epoch / 10, f"training: epoch {epoch}/10")
            time.sleep(0.95)
    monkeypatch.setattr(Authoring, "needs_preparation", lambda self, library: True)
    monkeypatch.setattr(Authoring, "prepare", prepare)
    qtbot.keyClick(w, Qt.Key_G)
    qtbot.waitUntil(lambda: w.findChild(QProgressDialog, "method-preparation") is not None, timeout=10000)
    dialog = w.findChild(QProgressDialog, "method-preparation")
    qtbot.wait(8500)
    assert w.busy and w.statusBar().currentMessage() == dialog.labelText()
    assert w.statusBar().currentMessage().startswith("training: epoch")
    qtbot.waitUntil(lambda: not w.busy, timeout=30000)
    assert w.statusBar().currentMessage().startswith("Generated with authoring")


QUIT_WHILE_TRAINING = """
import sys, time
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication, QProgressDialog
app = QApplication(sys.argv[:1])
from app.main import finish_workers, studio_window
w = studio_window(None)
w.project.method_parameters["two-level"] = {"epochs": 400, "autoencoder_epochs": 400}  # minutes of training
w.show()
asked = []
def quit_when_training():
    if w.ready and not asked:
        asked.append(1)
        w.change_method("two-level")
    dialog = w.findChild(QProgressDialog, "method-preparation")
    if dialog is None or "epoch" not in dialog.labelText():
        return QTimer.singleShot(100, quit_when_training)
    w.undo.setClean()  # nothing to save: the question would wait for an answer
    print("quitting", flush=True)
    start = time.monotonic()
    w.close()
    app.quit()
    app.exec_started = start
QTimer.singleShot(100, quit_when_training)
app.exec()
finish_workers()
print(f"quit in {time.monotonic() - app.exec_started:.2f} s", flush=True)
"""


def test_quitting_while_the_two_level_method_trains_ends_the_process_at_once_and_quietly():
    """A real studio process quits during a training of several minutes: the training stops at its
    next batch, the process ends within a few seconds and prints no traceback."""
    pytest.importorskip("torch")
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-c", QUIT_WHILE_TRAINING], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "quitting" in proc.stdout, proc.stderr
    took = float(proc.stdout.split("quit in ")[1].split(" s")[0])
    assert took < 5.0
    assert "Traceback" not in proc.stderr and "deleted" not in proc.stderr, proc.stderr


def test_a_project_pinning_a_bar_past_the_songs_end_opens_and_says_so(window, qtbot, tmp_path, demo_song_path):
    """The pin on bar 999 of a song of a few dozen bars is dropped with a message naming it; the
    pin on a real bar stays."""
    import json
    from core.project import Project
    segment = window.project.library.segments[4].id
    project = Project(song_path=str(demo_song_path))
    project.pins = {2: segment, 999: segment}
    path = tmp_path / "far.choreo"
    project.save(path)
    window.open_path(str(path))
    qtbot.waitUntil(lambda: window.project.path == str(path) and window.ready and not window.busy, timeout=60000)
    assert "field 'pins.999': the song has bars 0-" in window.last_error and "bar 999 is dropped" in window.last_error
    assert window.project.pins == {2: segment}
    assert json.loads(path.read_text())["pins"]["999"] == segment  # the file is as it was until saved


def test_a_project_naming_no_usable_library_asks_which_one(window, qtbot, tmp_path, demo_song_path, monkeypatch):
    import json
    from PySide6.QtWidgets import QFileDialog
    from core.project import Project
    from resources.demo import demo_library_path
    path = tmp_path / "odd.choreo"
    Project(song_path=str(demo_song_path)).save(path)
    data = json.loads(path.read_text())
    data["library"] = 7
    path.write_text(json.dumps(data))
    asked = []
    chosen = str(demo_library_path())
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda parent, title, *a: (asked.append(title), (chosen, ""))[1])
    window.open_path(str(path))
    qtbot.waitUntil(lambda: window.project.path == str(path) and window.ready and not window.busy, timeout=60000)
    assert asked == ["Which library does this project dance with?"]
    assert window.project.library_path == chosen and "field 'library' dropped" in window.last_error


def test_a_song_that_decodes_short_says_so_in_the_studio_each_time_it_opens(window, qtbot, tmp_path):
    import soundfile as sf
    from PySide6.QtWidgets import QMessageBox
    from conftest import SR, click_track
    sf.write(str(tmp_path / "full.wav"), click_track(120, 20.0), SR)
    raw = (tmp_path / "full.wav").read_bytes()
    (tmp_path / "half.wav").write_bytes(raw[:len(raw) // 2])
    said = "half.wav: only 10.0 s of the declared 20.0 s could be decoded"
    for _ in range(2):  # the second time, the analysis comes from the cache
        window.open_path(str(tmp_path / "half.wav"))
        qtbot.waitUntil(lambda: window.findChild(QMessageBox, "generation-warnings") is not None, timeout=60000)
        box = window.findChild(QMessageBox, "generation-warnings")
        assert said in box.text()
        box.close()
        qtbot.waitUntil(lambda: window.findChild(QMessageBox, "generation-warnings") is None, timeout=5000)
        window.undo.setClean()
        window.open_path(str(window.project.song_path).replace("half.wav", "full.wav"))
        qtbot.waitUntil(lambda: window.project.song_path.endswith("full.wav") and window.ready, timeout=60000)
