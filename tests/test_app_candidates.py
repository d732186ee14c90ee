"""The candidate grid as the user works it: click selects and previews, double-click or Like
likes, the liked strip keeps liked moves after their round is gone, Set pins what is selected."""
from PySide6.QtCore import Qt

from tests.test_app_window import click_bar


def test_a_click_selects_and_previews_large_without_liking(window, qtbot):
    w = window
    click_bar(qtbot, w, 2)
    cell = w.grid.cells[2]
    qtbot.mouseClick(cell.view, Qt.LeftButton)
    assert w.grid.selected == cell.segment_id and w.project.likes == {}
    assert w.undo.count() == 0
    assert w.viewport.clock is None and len(w.viewport.positions) == len(cell.view.positions)
    assert w.previewing == cell.segment_id
    qtbot.keyClick(w.focusWidget(), Qt.Key_Space)  # play: back to the dance on the audio clock
    assert w.viewport.clock is not None and w.viewport.positions is w.positions
    w.player.pause()


def test_double_click_and_the_like_button_both_like(window, qtbot):
    w = window
    click_bar(qtbot, w, 1)
    a, b = w.grid.cells[0], w.grid.cells[4]
    qtbot.mouseDClick(a.view, Qt.LeftButton)
    qtbot.mouseClick(b.like, Qt.LeftButton)
    assert w.project.likes == {1: [a.segment_id, b.segment_id]} and a.like.isChecked() and b.like.isChecked()
    qtbot.mouseClick(b.like, Qt.LeftButton)  # again: not liked any more
    assert w.project.likes == {1: [a.segment_id]} and not b.like.isChecked()


def test_a_liked_move_stays_in_the_strip_after_its_round_and_set_pins_it(window, qtbot):
    w = window
    click_bar(qtbot, w, 3)
    liked = w.grid.cells[1].segment_id
    qtbot.mouseDClick(w.grid.cells[1].view, Qt.LeftButton)
    qtbot.mouseClick(w.grid.search, Qt.LeftButton)
    qtbot.waitUntil(lambda: not w.searching, timeout=30000)
    assert w.grid.info.text().startswith("round 2") and liked not in [c.segment_id for c in w.grid.cells]
    chip = next(c for c in w.grid.chips if c.segment_id == liked)
    qtbot.mouseClick(chip, Qt.LeftButton)
    assert w.grid.selected == liked and w.previewing == liked
    qtbot.mouseClick(w.grid.set_button, Qt.LeftButton)
    assert w.project.pins == {3: liked}
    assert [c.segment_id for c in w.grid.chips] == [liked]  # shown once, as the bar's pin
    assert w.grid.chips[0].toolTip() == "Pinned to this bar"
    click_bar(qtbot, w, 4)
    assert w.grid.chips == []  # the strip belongs to the bar
    click_bar(qtbot, w, 3)
    assert [c.segment_id for c in w.grid.chips] == [liked]


def test_each_preview_frames_its_dancer(window, qtbot):
    import numpy as np
    from core.render.renderer import BONE_COLOR
    w = window
    click_bar(qtbot, w, 5)
    qtbot.wait(200)
    target = np.array(BONE_COLOR) / sum(BONE_COLOR)
    for cell in w.grid.cells:
        image = cell.view.grabFramebuffer().convertToFormat(cell.view.grabFramebuffer().Format.Format_RGB888)
        h, wd = image.height(), image.width()
        pixels = np.frombuffer(image.constBits(), np.uint8).reshape(h, image.bytesPerLine())[:, :wd * 3]
        pixels = pixels.reshape(h, wd, 3).astype(int)
        chroma = pixels / np.maximum(pixels.sum(axis=2, keepdims=True), 1)
        body = (np.abs(chroma - target).max(axis=2) < 0.04) & (pixels.sum(axis=2) > 150)
        rows, cols = np.flatnonzero(body.any(axis=1)), np.flatnonzero(body.any(axis=0))
        assert len(rows), cell.segment_id
        # the dancer's whole clip fits, and fills the frame at least one way (it was a small figure)
        assert max((rows[-1] - rows[0]) / h, (cols[-1] - cols[0]) / wd) > 0.6, cell.segment_id
        assert rows[0] > 0 and rows[-1] < h - 1


def test_while_a_round_is_looked_at_its_candidates_distances_are_made_for_the_next(window, qtbot):
    w = window
    click_bar(qtbot, w, 6)
    lib = w.project.library
    shown = [lib.index(c.segment_id) for c in w.grid.cells]
    qtbot.waitUntil(lambda: all(m in lib._shape_rows for m in shown), timeout=5000)


def test_the_minus_and_plus_keys_change_the_candidates_per_round_within_four_to_eight(window, qtbot):
    """The keys do what the buttons do, from the timeline, without an undo step; a minus typed
    into an editor stays there."""
    w = window
    click_bar(qtbot, w, 2)
    start = w.project.count
    qtbot.keyClick(w.focusWidget(), Qt.Key_Minus)
    assert w.project.count == max(start - 1, 4)
    for _ in range(6):
        qtbot.keyClick(w.focusWidget(), Qt.Key_Plus)
    assert w.project.count == 8
    qtbot.keyClick(w.focusWidget(), Qt.Key_Equal)  # + without Shift: still at most eight
    assert w.project.count == 8 and w.undo.count() == 0
    for _ in range(6):
        qtbot.keyClick(w.focusWidget(), Qt.Key_Minus)
    assert w.project.count == 4
    w.search()
    qtbot.waitUntil(lambda: len(w.grid.cells) == 4, timeout=30000)
    box = w.inspector.meter
    box.setFocus()
    before = w.project.count
    qtbot.keyClick(box.lineEdit(), Qt.Key_Minus)  # typed into the editor, not a shortcut
    assert w.project.count == before


def test_candidate_names_keep_their_bar_and_tell_the_moves_apart(window, qtbot):
    """A name too long for its cell is shortened in the middle: the bar at its end still shows,
    so no two cells read alike; the tooltip has the whole name."""
    w = window
    w.resize(900, 700)
    click_bar(qtbot, w, 2)
    qtbot.waitUntil(lambda: len(w.grid.cells) >= 4, timeout=30000)
    shown = [c.label.text() for c in w.grid.cells]
    for cell, text in zip(w.grid.cells, shown):
        assert cell.label.toolTip() == cell.segment_id
        assert text.endswith(cell.segment_id[-2:]) and cell.label.fontMetrics().horizontalAdvance(text) <= cell.label.width()
    assert len(set(shown)) == len(shown)


def test_a_feedback_round_is_found_while_the_window_goes_on(window, qtbot, monkeypatch):
    """A slow round (here 1.5 s) is found on a worker: the window keeps painting its views, the
    bar's previews included, and the round shows when it comes back."""
    import time
    from PySide6.QtCore import QEvent, QObject
    from core.project import Project
    w = window
    click_bar(qtbot, w, 2)
    slow = Project.next_round

    def next_round(self, bar):
        time.sleep(1.5)
        return slow(self, bar)
    monkeypatch.setattr(Project, "next_round", next_round)

    class Paints(QObject):
        count = 0

        def eventFilter(self, obj, event):
            self.count += event.type() == QEvent.Paint
            return False
    paints = Paints()
    view = w.grid.cells[0].view
    view.installEventFilter(paints)
    qtbot.keyClick(w.focusWidget(), Qt.Key_S)
    assert w.searching and "Searching" in w.statusBar().currentMessage()
    qtbot.wait(1200)
    # a preview still playing (a search on the GUI thread would paint nothing until it ends)
    assert w.searching and paints.count >= 2
    view.removeEventFilter(paints)
    qtbot.waitUntil(lambda: not w.searching, timeout=30000)
    assert w.grid.info.text().startswith("round 2") and w.project.feedback[2]["round"] == 2
