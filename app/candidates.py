"""The candidate grid of the selected bar: looping 3-D previews, likes, the liked strip, Search and Set.

A click selects a candidate (the window previews it large); a double-click or its Like
button marks it as preferred for the next feedback round, as the paper's interface keeps
marking and choosing apart. Liked moves stay in the strip above the grid after the round
that showed them is gone, beside the bar's pinned move, and Set pins whichever is selected.
"""
from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (QFrame, QGridLayout, QHBoxLayout, QLabel, QPushButton, QScrollArea,
                               QSizePolicy, QToolButton, QVBoxLayout, QWidget)

from .glyphs import draw_heart, draw_pin, icon
from .viewport import DanceView

LIKED = "border: 3px solid #5fd068;"
PLAIN = "border: 3px solid #3a3d46;"
SELECTED = "border: 3px solid #ffd25a;"


class ElidedLabel(QLabel):
    """A one-line label that shortens its text in the middle to fit its width (the end of a move's
    name, its bar, is what tells it from its neighbours), whole in the tooltip."""

    def __init__(self, parent=None) -> None:
        super().__init__("", parent)
        self.full = ""
        # a long name must not widen the panel: it is shortened instead
        self.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Preferred)

    def set_full_text(self, text: str, bold: bool = False) -> None:
        self.full = text
        font = self.font()
        font.setBold(bold)
        self.setFont(font)
        self.setToolTip(text)
        self._fit()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._fit()

    def _fit(self) -> None:
        self.setText(self.fontMetrics().elidedText(self.full, Qt.ElideMiddle, max(self.width() - 2, 0)))


class CandidateCell(QFrame):
    clicked = Signal(int)
    likeClicked = Signal(int)

    def __init__(self, index: int, parent=None) -> None:
        super().__init__(parent)
        self.index = index
        self.segment_id: str | None = None
        self.view = DanceView(self, interactive=False)
        self.view.setMinimumSize(96, 80)
        self.label = ElidedLabel(self)
        self.label.setAlignment(Qt.AlignLeft | Qt.AlignVCenter)
        self.like = QToolButton(self)
        self.like.setIcon(icon(draw_heart))
        self.like.setCheckable(True)
        self.like.setToolTip("Like: search for more like this in the next round (or double-click)")
        self.like.setFocusPolicy(Qt.NoFocus)
        row = QHBoxLayout()
        row.addWidget(self.label, 1)
        row.addWidget(self.like)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addWidget(self.view, 1)
        lay.addLayout(row)
        self.view.mousePressEvent = lambda e: self.clicked.emit(self.index)
        self.view.mouseDoubleClickEvent = lambda e: self.likeClicked.emit(self.index)
        self.like.clicked.connect(lambda: self.likeClicked.emit(self.index))
        self.set_state(False, False)

    def set_state(self, liked: bool, selected: bool) -> None:
        style = SELECTED if selected else LIKED if liked else PLAIN
        self.setStyleSheet(f"CandidateCell {{ {style} }}")
        self.like.setChecked(liked)
        self.label.set_full_text(self.segment_id or "", bold=selected)


class CandidateGrid(QWidget):
    """Emits searchRequested, setRequested(segment id), likeToggled(segment id),
    previewRequested(segment id) and countChanged(delta)."""

    searchRequested = Signal()
    setRequested = Signal(str)
    likeToggled = Signal(str)
    previewRequested = Signal(str)
    countChanged = Signal(int)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.cells: list[CandidateCell] = []
        self.chips: list[QToolButton] = []
        self.selected: str | None = None
        self.liked: list[str] = []
        self.pinned: str | None = None
        self.title = QLabel("Select a bar on the timeline")
        self.info = QLabel("")
        for label in (self.title, self.info):
            label.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Preferred)
        self.minus, self.plus = QPushButton("\N{MINUS SIGN}"), QPushButton("+")
        self.search = QPushButton("Search")
        self.set_button = QPushButton("Set")
        for b in (self.minus, self.plus):
            b.setFixedWidth(32)
        self.minus.setToolTip("Fewer candidates per round")
        self.plus.setToolTip("More candidates per round")
        self.search.setToolTip("Next feedback round with the liked candidates (S)")
        self.set_button.setToolTip("Pin the selected candidate to the bar (Return)")
        self.strip = QHBoxLayout()
        self.strip.setContentsMargins(0, 0, 0, 0)
        strip_widget = QWidget()
        strip_widget.setLayout(self.strip)
        self.strip_area = QScrollArea()
        self.strip_area.setObjectName("liked-strip")
        self.strip_area.setWidget(strip_widget)
        self.strip_area.setWidgetResizable(True)
        self.strip_area.setFixedHeight(40)
        self.strip_area.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.grid = QGridLayout()
        top = QHBoxLayout()
        top.addWidget(self.title, 1)
        top.addWidget(self.minus)
        top.addWidget(self.plus)
        bottom = QHBoxLayout()
        bottom.addWidget(self.info, 1)
        bottom.addWidget(self.search)
        bottom.addWidget(self.set_button)
        lay = QVBoxLayout(self)
        lay.addLayout(top)
        lay.addWidget(QLabel("Liked and pinned for this bar:"))
        lay.addWidget(self.strip_area)
        lay.addLayout(self.grid, 1)
        lay.addLayout(bottom)
        self.minus.clicked.connect(lambda: self.countChanged.emit(-1))
        self.plus.clicked.connect(lambda: self.countChanged.emit(+1))
        self.search.clicked.connect(self.searchRequested)
        self.set_button.clicked.connect(lambda: self.selected and self.setRequested.emit(self.selected))
        self.enable(False)

    def enable(self, on: bool) -> None:
        for w in (self.search, self.set_button, self.minus, self.plus):
            w.setEnabled(on)

    def clear(self) -> None:
        """No bar's candidates: after a new song, library, grid or method they would be stale."""
        for cell in self.cells:
            self.grid.removeWidget(cell)
            cell.deleteLater()
        self.cells = []
        self.selected = None
        self.title.setText("Select a bar on the timeline")
        self.info.setText("")
        self.enable(False)
        self.refresh([], None)

    def show_candidates(self, bar: int, round_index: int, diversity: float, ids: list[str], clips: list,
                        liked: list[str], pinned: str | None) -> None:
        """``clips``: (skeleton, positions [T, J, 3], fps) of each candidate, resized to the bar."""
        self.clear()
        columns = 2 if len(ids) <= 4 else 3
        for i, (segment_id, (skeleton, positions, fps)) in enumerate(zip(ids, clips)):
            cell = CandidateCell(i, self)
            cell.segment_id = segment_id
            cell.view.set_dance(skeleton, positions, fps)
            cell.clicked.connect(lambda i: self.select(self.cells[i].segment_id))
            cell.likeClicked.connect(lambda i: self.likeToggled.emit(self.cells[i].segment_id))
            self.grid.addWidget(cell, i // columns, i % columns)
            self.cells.append(cell)
        self.selected = ids[0] if ids else None
        self.title.setText(f"Bar {bar}: candidates")
        self.info.setText(f"round {round_index + 1} \N{MIDDLE DOT} diversity {diversity:.3f}")
        self.enable(True)
        self.refresh(liked, pinned)

    def select(self, segment_id: str) -> None:
        self.selected = segment_id
        self.refresh(self.liked, self.pinned)
        self.previewRequested.emit(segment_id)

    def refresh(self, liked: list[str], pinned: str | None) -> None:
        """Show the bar's liked moves and its pin in the strip and on the cells."""
        self.liked, self.pinned = list(liked), pinned
        for cell in self.cells:
            cell.set_state(cell.segment_id in liked, cell.segment_id == self.selected)
        while self.strip.count():
            item = self.strip.takeAt(0)
            if item.widget() is not None:
                item.widget().deleteLater()
        self.chips = []
        for segment_id in ([pinned] if pinned else []) + [i for i in liked if i != pinned]:
            chip = QToolButton()
            chip.setText(segment_id)
            chip.setIcon(icon(draw_pin if segment_id == pinned else draw_heart))
            chip.setToolButtonStyle(Qt.ToolButtonTextBesideIcon)
            chip.setToolTip("Pinned to this bar" if segment_id == pinned else "Liked: click to select, Set to pin")
            chip.setCheckable(True)
            chip.setChecked(segment_id == self.selected)
            chip.setFocusPolicy(Qt.NoFocus)
            chip.clicked.connect(lambda _=False, s=segment_id: self.select(s))
            chip.segment_id = segment_id
            self.strip.addWidget(chip)
            self.chips.append(chip)
        self.strip.addStretch(1)

    def tick(self) -> None:
        for cell in self.cells:
            cell.view.tick()
