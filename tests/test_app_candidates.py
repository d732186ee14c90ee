"""The candidate grid as the user works it: click selects and previews, double-click or Like
likes, the liked strip keeps liked moves after their round is gone, Set pins what is selected."""
from PySide6.QtCore import Qt


def test_a_click_selects_and_previews_large_without_liking(window, qtbot):
    w = window
    w.select_bar(2)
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
    w.select_bar(1)
    a, b = w.grid.cells[0], w.grid.cells[4]
    qtbot.mouseDClick(a.view, Qt.LeftButton)
    qtbot.mouseClick(b.like, Qt.LeftButton)
    assert w.project.likes == {1: [a.segment_id, b.segment_id]} and a.like.isChecked() and b.like.isChecked()
    qtbot.mouseClick(b.like, Qt.LeftButton)  # again: not liked any more
    assert w.project.likes == {1: [a.segment_id]} and not b.like.isChecked()


def test_a_liked_move_stays_in_the_strip_after_its_round_and_set_pins_it(window, qtbot):
    w = window
    w.select_bar(3)
    liked = w.grid.cells[1].segment_id
    qtbot.mouseDClick(w.grid.cells[1].view, Qt.LeftButton)
    qtbot.mouseClick(w.grid.search, Qt.LeftButton)
    assert w.grid.info.text().startswith("round 2") and liked not in [c.segment_id for c in w.grid.cells]
    chip = next(c for c in w.grid.chips if c.segment_id == liked)
    qtbot.mouseClick(chip, Qt.LeftButton)
    assert w.grid.selected == liked and w.previewing == liked
    qtbot.mouseClick(w.grid.set_button, Qt.LeftButton)
    assert w.project.pins == {3: liked}
    assert [c.segment_id for c in w.grid.chips] == [liked]  # shown once, as the bar's pin
    assert w.grid.chips[0].toolTip() == "Pinned to this bar"
    w.select_bar(4)
    assert w.grid.chips == []  # the strip belongs to the bar
    w.select_bar(3)
    assert [c.segment_id for c in w.grid.chips] == [liked]
