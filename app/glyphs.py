"""Small symbols drawn with QPainter (a pin, a heart), so they never depend on a font having the glyph."""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QIcon, QPainter, QPainterPath, QPen, QPixmap

PIN_COLOR = QColor(235, 90, 80)
HEART_COLOR = QColor(95, 208, 104)


def draw_pin(p: QPainter, rect: QRectF, color: QColor = PIN_COLOR) -> None:
    """A push pin in ``rect``: a round head and a needle pointing down-left."""
    s = min(rect.width(), rect.height())
    head = QPointF(rect.left() + 0.62 * s, rect.top() + 0.38 * s)
    p.save()
    p.setRenderHint(QPainter.Antialiasing)
    p.setPen(QPen(QColor(220, 220, 225), max(1.0, s * 0.1), Qt.SolidLine, Qt.RoundCap))
    p.drawLine(head, QPointF(rect.left() + 0.12 * s, rect.top() + 0.9 * s))
    p.setPen(Qt.NoPen)
    p.setBrush(color)
    p.drawEllipse(head, 0.3 * s, 0.3 * s)
    p.restore()


def draw_heart(p: QPainter, rect: QRectF, color: QColor = HEART_COLOR) -> None:
    s = min(rect.width(), rect.height())
    x, y = rect.left() + (rect.width() - s) / 2, rect.top() + (rect.height() - s) / 2
    path = QPainterPath(QPointF(x + 0.5 * s, y + 0.92 * s))
    path.cubicTo(x - 0.1 * s, y + 0.45 * s, x + 0.15 * s, y - 0.05 * s, x + 0.5 * s, y + 0.28 * s)
    path.cubicTo(x + 0.85 * s, y - 0.05 * s, x + 1.1 * s, y + 0.45 * s, x + 0.5 * s, y + 0.92 * s)
    p.save()
    p.setRenderHint(QPainter.Antialiasing)
    p.setPen(Qt.NoPen)
    p.setBrush(color)
    p.drawPath(path)
    p.restore()


def icon(draw, size: int = 16) -> QIcon:
    """An icon of one of the symbols above."""
    pixmap = QPixmap(size, size)
    pixmap.fill(Qt.transparent)
    p = QPainter(pixmap)
    draw(p, QRectF(1, 1, size - 2, size - 2))
    p.end()
    return QIcon(pixmap)
