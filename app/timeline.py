"""The timeline: waveform (RMS envelope), beats, numbered bars with their segments, pins, playhead."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QPainter, QPen, QPolygonF
from PySide6.QtWidgets import QWidget

RULER = 18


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
        self.pinned: set[int] = set()
        self.selected: int | None = None
        self.playhead = 0.0
        self.view = (0.0, 1.0)
        self._press: QPointF | None = None
        self._dragged = False

    def set_song(self, duration: float, env_t: np.ndarray, env: np.ndarray, beats: np.ndarray,
                 bars: np.ndarray) -> None:
        self.duration = max(duration, 1e-3)
        self.env_t, self.env = env_t, env / max(float(env.max(initial=0)), 1e-12)
        self.beats, self.bars = beats, bars
        if self.view[1] - self.view[0] > self.duration or self.view == (0.0, 1.0):
            self.view = (0.0, self.duration)
        self.update()

    def set_bars(self, labels: list[str], pinned: set[int], selected: int | None) -> None:
        self.labels, self.pinned, self.selected = labels, pinned, selected
        self.update()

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
        for k, (xa, xb) in enumerate(xs):
            if xb < 0 or xa > w:
                continue
            rect = QRectF(xa, RULER, xb - xa, h - RULER)
            colour = QColor(70, 110, 160, 110) if k in self.pinned else QColor(255, 255, 255, 12 if k % 2 else 24)
            p.fillRect(rect, colour)
            if k == self.selected:
                p.setPen(QPen(QColor(255, 210, 90), 2))
                p.drawRect(rect.adjusted(1, 1, -1, -1))
            p.setPen(QColor(200, 200, 210))
            p.drawText(QRectF(xa + 3, 2, xb - xa - 4, RULER - 2), Qt.AlignLeft | Qt.AlignVCenter, str(k))
            if k < len(self.labels) and xb - xa > 30:
                p.setPen(QColor(140, 200, 255) if k in self.pinned else QColor(170, 170, 180))
                label = ("\N{PUSHPIN} " if k in self.pinned else "") + self.labels[k]
                p.drawText(QRectF(xa + 3, h - 18, xb - xa - 4, 16), Qt.AlignLeft | Qt.AlignVCenter, label)
        if len(self.env_t):
            step = max(1, len(self.env_t) // max(w, 1))
            t, e = self.env_t[::step], self.env[::step]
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
        x = float(self.x_of(self.playhead))
        p.setPen(QPen(QColor(240, 80, 70), 2))
        p.drawLine(QPointF(x, 0), QPointF(x, h))
        p.end()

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
