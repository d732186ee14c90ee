"""The timeline as the user reads it: the whole song on open, bar numbers that never overlap,
each bar's move and source dance, a drawn pin, and the playhead's time and bar.beat."""
import numpy as np
import pytest
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QHelpEvent, QWheelEvent
from PySide6.QtWidgets import QApplication, QToolTip

from app.glyphs import PIN_COLOR
from app.timeline import label_step, source_colour
from app.window import time_readout
from core.music.grid import BarGrid


def wheel(widget, steps: int, x: float) -> None:
    """Scroll the mouse wheel over ``widget`` at ``x`` (positive: zoom in)."""
    pos = QPointF(x, widget.height() / 2)
    event = QWheelEvent(pos, widget.mapToGlobal(pos), QPoint(0, 0), QPoint(0, 120 * steps), Qt.NoButton,
                        Qt.NoModifier, Qt.NoScrollPhase, False)
    QApplication.sendEvent(widget, event)


def image_of(widget) -> np.ndarray:
    image = widget.grab().toImage().convertToFormat(widget.grab().toImage().Format.Format_RGB888)
    raw = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine())
    return raw[:, :image.width() * 3].reshape(image.height(), image.width(), 3).astype(int)


def test_a_longer_song_opens_fitted_with_bar_numbers_that_never_overlap(window, qtbot, write_click):
    w = window
    wheel(w.timeline, 6, 100)
    assert w.timeline.view[1] - w.timeline.view[0] < 0.6 * w.timeline.duration  # zoomed in
    long_song = write_click("long.wav", bpm=128, seconds=150)
    w._remember(str(long_song))
    next(a for a in w.recent_menu.actions() if a.text() == str(long_song)).trigger()
    qtbot.waitUntil(lambda: w.ready and w.project.song_path == str(long_song), timeout=120000)
    assert w.timeline.view == (0.0, pytest.approx(w.timeline.duration))
    w.timeline.repaint()
    numbers = w.timeline.drawn_numbers
    assert 3 < len(numbers) < w.project.song.n_bars  # zoomed out: every n-th bar
    assert all(a.right() < b.left() for a, b in zip(numbers, numbers[1:]))


def test_label_step_is_the_first_spacing_that_fits():
    assert label_step(40, 20) == 1
    assert label_step(6, 20) == 4  # 2 bars: 12 px < 20; 4 bars: 24 px
    assert label_step(0.5, 20) == 50


def test_hover_names_the_bar_move_and_source_and_the_strip_shows_its_colour(window, qtbot):
    w = window
    k = 3
    p = w.project.bar_placement(k)
    x = int(w.timeline.x_of(w.project.song.grid.bars[k].mean()))
    at = QPoint(x, w.timeline.height() // 2)
    QApplication.sendEvent(w.timeline, QHelpEvent(QHelpEvent.ToolTip, at, w.timeline.mapToGlobal(at)))
    qtbot.waitUntil(QToolTip.isVisible)
    assert f"Bar {k}" in QToolTip.text() and p.segment in QToolTip.text() and p.dance in QToolTip.text()
    strip = image_of(w.timeline)[w.timeline.height() - 2, x]
    assert np.abs(strip - source_colour(p.dance).getRgb()[:3]).max() <= 2


def test_a_pinned_bar_shows_a_drawn_pin(window, qtbot):
    from tests.test_app_window import click_bar
    w = window
    bars = w.project.song.grid.bars
    wheel(w.timeline, 8, float(w.timeline.x_of(bars[2].mean())))  # bars wide enough for a name
    click_bar(qtbot, w, 2)
    qtbot.keyClick(w.focusWidget(), Qt.Key_Return)  # Set
    assert 2 in w.project.pins
    image = image_of(w.timeline)
    xa, xb = (int(v) for v in w.timeline.x_of(bars[2]))
    box = image[w.timeline.height() - 24:, max(xa, 0):xb]
    assert (np.abs(box - PIN_COLOR.getRgb()[:3]).sum(axis=2) < 40).sum() >= 10


def test_the_readout_follows_the_playhead_in_time_and_bar_beat(window, qtbot):
    w = window
    grid = w.project.song.grid
    k = 2
    t = float(grid.beats[grid.first_downbeat + k * grid.beats_per_bar + 1]) + 0.05  # bar 2, beat 2
    qtbot.mouseClick(w.timeline, Qt.LeftButton, pos=QPoint(round(float(w.timeline.x_of(t))), 5))  # the ruler
    qtbot.waitUntil(lambda: "bar 2.2" in w.time_label.text())
    minutes, seconds = divmod(w.player.position(), 60)
    assert w.time_label.text().startswith(f"{int(minutes):02d}:{seconds:04.1f}")


def test_time_readout_formats_minutes_seconds_bar_and_beat():
    grid = BarGrid(beats=np.arange(0, 200.0, 0.5), beats_per_bar=3, first_downbeat=1)
    assert time_readout(0.2, grid) == "00:00.2"  # the pickup belongs to no bar
    assert time_readout(0.6, grid) == "00:00.6  bar 0.1"
    assert time_readout(1.55, grid) == "00:01.6  bar 0.3"
    assert time_readout(75.25, grid) == "01:15.2  bar 49.3"


def test_a_bar_too_narrow_for_a_few_letters_of_its_move_shows_no_name():
    from app.timeline import legible
    assert legible("demo_05_126bpm:12", "demo_05_126bpm:12") and legible("ab", "ab")  # whole names
    assert legible("demo\N{HORIZONTAL ELLIPSIS}m:12", "demo_05_126bpm:12")
    assert not legible("d\N{HORIZONTAL ELLIPSIS}2", "demo_05_126bpm:12") and not legible("\N{HORIZONTAL ELLIPSIS}", "x" * 9)
    assert not legible("", "demo_05_126bpm:12")
