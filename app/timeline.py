"""The timeline: waveform (RMS envelope), beats, numbered bars with their segments, pins, playhead."""
from __future__ import annotations

import zlib

import numpy as np
from PySide6.QtCore import QEvent, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QPainter, QPen, QPolygonF
from PySide6.QtWidgets import QToolTip, QWidget

from .glyphs import draw_pin

RULER = 18
SOURCE_STRIP = 4  # px: the colour of each bar's source dance, along the bottom
LABEL_STEPS = (1, 2, 4, 5, 8, 10, 16, 20, 25, 50, 100, 200, 500, 1000)
LEGIBLE = 4  # characters of a move's name a bar shows at least, or none


def source_colour(name: str) -> QColor:
    """A steady colour per source dance (the same name, the same colour, in every session)."""
    return QColor.fromHsv(zlib.crc32(name.encode()) % 360, 140, 215)


def label_step(bar_px: float, label_px: float) -> int:
    """Label every n-th bar, n the first of LABEL_STEPS whose spacing fits the widest label."""
    return next((n for n in LABEL_STEPS if n * bar_px >= label_px), LABEL_STEPS[-1])


def legible(shown: str, name: str) -> bool:
    """A shortened name says something: the whole name, or at least LEGIBLE characters of it
    (at a zoom where not even that fits a bar shows no name rather than an ellipsis)."""
    return bool(shown) and (shown == name or len(shown.replace("\N{HORIZONTAL ELLIPSIS}", "")) >= LEGIBLE)


class Timeline(QWidget):
    """Click a bar to select it, drag to scrub, wheel to zoom, shift+wheel (or a side wheel) to scroll."""

    barClicked = Signal(int)
    seeked = Signal(float)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setMinimumHeight(110)
        self.setMouseTracking(False)
        self.duration = 1.0
        self.env_t = np.zeros(0)
        self.env = np.zeros(0)
        self.beats = np.zeros(0)
        self.bars = np.zeros((0, 2))
        self.labels: list[str] = []
        self.sources: list[str] = []
        self.drawn_numbers: list[QRectF] = []  # where the last paint put bar numbers
        self.pinned: set[int] = set()
        self.selected: int | None = None
        self.playhead = 0.0
        self.view = (0.0, 1.0)
        self._press: QPointF | None = None
        self._dragged = False

    def set_song(self, duration: float, env_t: np.ndarray, env: np.ndarray, beats: np.ndarray,
                 bars: np.ndarray, fit: bool = False) -> None:
        """Show a song; ``fit`` (a newly opened one) zooms out to all of it."""
        self.duration = max(duration, 1e-3)
        self.env_t, self.env = env_t, env / max(float(env.max(initial=0)), 1e-12)
        self.beats, self.bars = beats, bars
        if fit or self.view[1] - self.view[0] > self.duration or self.view[1] > self.duration:
            self.view = (0.0, self.duration)
        self.update()

    def set_bars(self, labels: list[str], pinned: set[int], selected: int | None,
                 sources: list[str] | None = None) -> None:
        """Each bar's segment label and source dance name, the pinned bars and the selected one."""
        self.labels, self.pinned, self.selected = labels, pinned, selected
        self.sources = sources or [""] * len(labels)
        self.update()

    def describe(self, k: int) -> str:
        """The hover text of bar ``k``."""
        a, b = self.bars[k]
        text = f"Bar {k} ({a:.2f}-{b:.2f} s)"
        if k < len(self.labels) and self.labels[k]:
            text += f"\n{self.labels[k]}" + (f" from {self.sources[k]}" if self.sources[k] else "")
        return text + ("\npinned" if k in self.pinned else "")

    def set_playhead(self, t: float) -> None:
        self.playhead = t
        t0, t1 = self.view
        if not t0 <= t <= t1:  # keep the playhead in view while playing
            span = t1 - t0
            start = float(np.clip(t - 0.1 * span, 0, max(self.duration - span, 0)))
            self.view = (start, start + span)
        self.update()

    # -- geometry ---------------------------------------------------------------------------------------
    def x_of(self, t):
        t0, t1 = self.view
        return (np.asarray(t) - t0) / (t1 - t0) * self.width()

    def t_of(self, x: float) -> float:
        t0, t1 = self.view
        return t0 + x / max(self.width(), 1) * (t1 - t0)

    def bar_at(self, t: float) -> int | None:
        hit = np.flatnonzero((self.bars[:, 0] <= t) & (t < self.bars[:, 1]))
        return int(hit[0]) if len(hit) else None

    # -- drawing ---------------------------------------------------------------------------------------
    def paintEvent(self, _event) -> None:
        p = QPainter(self)
        w, h = self.width(), self.height()
        p.fillRect(0, 0, w, h, QColor(30, 32, 38))
        p.fillRect(0, 0, w, RULER, QColor(44, 47, 55))
        mid = RULER + (h - RULER) / 2
        xs = self.x_of(self.bars) if len(self.bars) else np.zeros((0, 2))
        metrics = p.fontMetrics()
        step = label_step(float(np.min(xs[:, 1] - xs[:, 0])) if len(xs) else 1.0,
                          metrics.horizontalAdvance(str(max(len(xs) - 1, 0))) + 8)
        visible = [(k, xa, xb) for k, (xa, xb) in enumerate(xs) if xb >= 0 and xa <= w]
        for k, xa, xb in visible:
            colour = QColor(70, 110, 160, 110) if k in self.pinned else QColor(255, 255, 255, 12 if k % 2 else 24)
            p.fillRect(QRectF(xa, RULER, xb - xa, h - RULER), colour)
        if len(self.env_t):
            stride = max(1, len(self.env_t) // max(w, 1))
            t, e = self.env_t[::stride], self.env[::stride]
            x = self.x_of(t)
            amp = e * (h - RULER - 24) / 2
            pts = [QPointF(a, mid - b) for a, b in zip(x, amp)] + [QPointF(a, mid + b) for a, b in zip(x[::-1], amp[::-1])]
            p.setPen(Qt.NoPen)
            p.setBrush(QColor(110, 170, 120, 150))
            p.drawPolygon(QPolygonF(pts))
        p.setPen(QPen(QColor(255, 255, 255, 50), 1))
        for x in self.x_of(self.beats):
            if 0 <= x <= w:
                p.drawLine(QPointF(x, RULER), QPointF(x, h))
        p.setPen(QPen(QColor(255, 255, 255, 140), 1))
        for x in xs[:, 0] if len(xs) else []:
            if 0 <= x <= w:
                p.drawLine(QPointF(x, 0), QPointF(x, h))
        self._draw_bar_marks(p, visible, metrics, step)
        x = float(self.x_of(self.playhead))
        p.setPen(QPen(QColor(240, 80, 70), 2))
        p.drawLine(QPointF(x, 0), QPointF(x, h))
        p.end()

    def _draw_bar_marks(self, p: QPainter, visible: list, metrics, step: int) -> None:
        """Over the waveform: source colours, the selection, every ``step``-th number, pins and names."""
        h = self.height()
        self.drawn_numbers = []
        for k, xa, xb in visible:
            if k < len(self.sources) and self.sources[k]:
                p.fillRect(QRectF(xa, h - SOURCE_STRIP, xb - xa, SOURCE_STRIP), source_colour(self.sources[k]))
            if k == self.selected:
                p.setPen(QPen(QColor(255, 210, 90), 2))
                p.drawRect(QRectF(xa, RULER, xb - xa, h - RULER).adjusted(1, 1, -1, -1))
            if k % step == 0:
                number = QRectF(xa + 3, 2, metrics.horizontalAdvance(str(k)) + 2, RULER - 2)
                p.setPen(QColor(200, 200, 210))
                p.drawText(number, Qt.AlignLeft | Qt.AlignVCenter, str(k))
                self.drawn_numbers.append(number)
            x, room = xa + 3, xb - xa - 6
            if k in self.pinned and room >= 12:
                draw_pin(p, QRectF(x, h - SOURCE_STRIP - 16, 13, 13))
                x, room = x + 15, room - 15
            text = metrics.elidedText(self.labels[k], Qt.ElideMiddle, int(room)) if k < len(self.labels) else ""
            if legible(text, self.labels[k] if k < len(self.labels) else ""):  # the move's name, shortened
                p.setPen(QColor(140, 200, 255) if k in self.pinned else QColor(170, 170, 180))
                p.drawText(QRectF(x, h - SOURCE_STRIP - 18, room, 16), Qt.AlignLeft | Qt.AlignVCenter, text)

    def event(self, event) -> bool:
        if event.type() == QEvent.ToolTip:
            k = self.bar_at(self.t_of(event.pos().x()))
            if k is None:
                QToolTip.hideText()
            else:
                QToolTip.showText(event.globalPos(), self.describe(k), self)
            return True
        return super().event(event)

    # -- input -------------------------------------------------------------------------------------------
    def mousePressEvent(self, event) -> None:
        self._press, self._dragged = event.position(), False
        if event.position().y() < RULER:  # the ruler scrubs at once
            self.seeked.emit(self.t_of(event.position().x()))
            self._dragged = True

    def mouseMoveEvent(self, event) -> None:
        if self._press is not None and (self._dragged or abs(event.position().x() - self._press.x()) > 3):
            self._dragged = True
            self.seeked.emit(float(np.clip(self.t_of(event.position().x()), 0, self.duration)))

    def mouseReleaseEvent(self, event) -> None:
        if self._press is not None and not self._dragged:
            k = self.bar_at(self.t_of(event.position().x()))
            if k is not None:
                self.barClicked.emit(k)
        self._press = None

    def wheelEvent(self, event) -> None:
        t0, t1 = self.view
        span = t1 - t0
        delta = event.angleDelta()
        if event.modifiers() & Qt.ShiftModifier or delta.x():
            amount = (delta.x() or delta.y()) / 120 * 0.1 * span
            start = float(np.clip(t0 - amount, 0, max(self.duration - span, 0)))
            self.view = (start, start + span)
        else:
            at = self.t_of(event.position().x())
            factor = 0.85 ** (delta.y() / 120)
            span = float(np.clip(span * factor, 1.0, self.duration))
            start = float(np.clip(at - (at - t0) * span / (t1 - t0), 0, max(self.duration - span, 0)))
            self.view = (start, start + span)
        self.update()
