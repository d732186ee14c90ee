"""The candidate grid of the selected bar: looping 3-D previews, likes, Search and Set."""
from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (QFrame, QGridLayout, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget)

from .viewport import DanceView

LIKED = "border: 3px solid #5fd068;"
PLAIN = "border: 3px solid #3a3d46;"


class CandidateCell(QFrame):
    clicked = Signal(int)

    def __init__(self, index: int, parent=None) -> None:
        super().__init__(parent)
        self.index = index
        self.segment_id: str | None = None
        self.view = DanceView(self, interactive=False)
        self.view.setMinimumSize(150, 120)
        self.label = QLabel("", self)
        self.label.setAlignment(Qt.AlignCenter)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addWidget(self.view, 1)
        lay.addWidget(self.label)
        self.view.mousePressEvent = lambda e: self.clicked.emit(self.index)
        self.set_state(False, False)

    def set_state(self, liked: bool, selected: bool) -> None:
        self.setStyleSheet(f"CandidateCell {{ {LIKED if liked else PLAIN} }}")
        text = self.segment_id or ""
        self.label.setText(("\N{HEAVY CHECK MARK} " if liked else "") + (f"<b>{text}</b>" if selected else text))


class CandidateGrid(QWidget):
    """Emits searchRequested, setRequested(segment id), likeToggled(segment id), countChanged(n)."""

    searchRequested = Signal()
    setRequested = Signal(str)
    likeToggled = Signal(str)
    countChanged = Signal(int)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.cells: list[CandidateCell] = []
        self.selected: str | None = None
        self.title = QLabel("Select a bar on the timeline")
        self.info = QLabel("")
        self.minus, self.plus = QPushButton("\N{MINUS SIGN}"), QPushButton("+")
        self.search = QPushButton("Search")
        self.set_button = QPushButton("Set")
        for b in (self.minus, self.plus):
            b.setFixedWidth(32)
        self.search.setToolTip("Next feedback round with the liked candidates (S)")
        self.set_button.setToolTip("Pin the selected candidate to the bar (Return)")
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

    def show_candidates(self, bar: int, round_index: int, diversity: float, ids: list[str], clips: list,
                        liked: list[str]) -> None:
        """``clips``: (skeleton, positions [T, J, 3], fps) of each candidate, resized to the bar."""
        self.clear()
        columns = 2 if len(ids) <= 4 else 3
        for i, (segment_id, (skeleton, positions, fps)) in enumerate(zip(ids, clips)):
            cell = CandidateCell(i, self)
            cell.segment_id = segment_id
            cell.view.set_dance(skeleton, positions, fps)
            cell.clicked.connect(self._clicked)
            self.grid.addWidget(cell, i // columns, i % columns)
            self.cells.append(cell)
        self.selected = ids[0] if ids else None
        self.title.setText(f"Bar {bar}: candidates")
        self.info.setText(f"round {round_index + 1} \N{MIDDLE DOT} diversity {diversity:.3f}")
        self.enable(True)
        self.refresh(liked)

    def _clicked(self, i: int) -> None:
        self.selected = self.cells[i].segment_id
        self.likeToggled.emit(self.selected)

    def refresh(self, liked: list[str]) -> None:
        for cell in self.cells:
            cell.set_state(cell.segment_id in liked, cell.segment_id == self.selected)

    def tick(self) -> None:
        for cell in self.cells:
            cell.view.update()
