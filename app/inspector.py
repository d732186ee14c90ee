"""The inspector: the selected bar's segment and costs, the song's tempo and meter, grid corrections,
the fill's parameters, and the quality report of the current dance."""
from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt, Signal
from PySide6.QtWidgets import (QComboBox, QDoubleSpinBox, QFormLayout, QGridLayout, QHBoxLayout, QLabel,
                               QPushButton, QSpinBox, QVBoxLayout, QWidget)

from core.methods import DEFAULT_METHOD, METHODS, method_class
from core.search import DEFAULT_RHO


class TypingKeys(QObject):
    """Keeps plain keys (digits, Return, arrows, letters) in an editor while the user types in it,
    instead of letting the window's single-key shortcuts take them."""

    def eventFilter(self, watched, event) -> bool:
        if event.type() == QEvent.ShortcutOverride and not event.modifiers() & (Qt.ControlModifier | Qt.AltModifier):
            event.accept()
        return False


class Inspector(QWidget):
    """Emits gridChanged(dict of set_grid arguments), parametersChanged(dict) and methodChanged(name)."""

    gridChanged = Signal(dict)
    parametersChanged = Signal(dict)
    methodChanged = Signal(str)
    tagsChanged = Signal(dict)
    editingDone = Signal()  # Return in an editor: the window takes the keyboard back

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.method = QComboBox()
        self.method.setToolTip("How Generate makes the dance; pins are kept by every method")
        for name, cls in METHODS.items():
            self.method.addItem(cls.title, name)
            reason = cls.unavailable()
            item = self.method.model().item(self.method.count() - 1)
            item.setToolTip(reason or cls.summary)
            if reason:
                item.setEnabled(False)
        self.method.activated.connect(lambda i: self.methodChanged.emit(self.method.itemData(i)))
        self.tags = QComboBox()
        self.tags.setToolTip("Search and generate only with dances that carry this tag in their JSON")
        self.tags.activated.connect(lambda i: self.tagsChanged.emit(self.tags.itemData(i) or {}))
        self.fields = {k: QLabel("") for k in ("bar", "segment", "dance", "connect", "music", "stretch",
                                                "tempo", "meter", "beats", "bars")}
        form = QFormLayout()
        form.addRow("Method:", self.method)
        form.addRow("Dances:", self.tags)
        for k, label in self.fields.items():
            form.addRow(k.capitalize() + ":", label)
        self.meter = QSpinBox()
        # blank and disabled until a song is analysed: there is no meter to show yet
        self.meter.setRange(1, 12)
        self.meter.setSpecialValueText(" ")
        self.meter.setValue(1)
        self.meter.setEnabled(False)
        self.meter.setToolTip("Beats per bar (the detected meter unless you set one)")
        self._meter_shown = None
        self.meter.editingFinished.connect(self._commit_meter)
        self.earlier, self.later = QPushButton("\N{LEFTWARDS ARROW} downbeat"), QPushButton("downbeat \N{RIGHTWARDS ARROW}")
        self.half, self.double = QPushButton("tempo \N{DIVISION SIGN}2"), QPushButton("tempo \N{MULTIPLICATION SIGN}2")
        # a tracker that locked on a 2:3 or 3:2 relation of the real tempo (e.g. 113 for 170 bpm)
        self.two_thirds = QPushButton("\N{MULTIPLICATION SIGN}2/3")
        self.three_halves = QPushButton("\N{MULTIPLICATION SIGN}3/2")
        self.slower, self.faster = QPushButton("-1 %"), QPushButton("+1 %")
        self.beta = QDoubleSpinBox()
        self.beta.setRange(0.0, 1.0)
        self.beta.setSingleStep(0.05)
        self.beta.setToolTip("beta: weight of connection against music in the fill")
        self.rho = QDoubleSpinBox()
        self.rho.setRange(0.0, 1.0)
        self.rho.setSingleStep(0.05)
        self.rho.setToolTip("rho: weight of relevance against diversity/likes in the search")
        self.beta.editingFinished.connect(lambda: self.parametersChanged.emit({"beta": round(self.beta.value(), 3)}))
        self.rho.editingFinished.connect(lambda: self.parametersChanged.emit({"rho": round(self.rho.value(), 3)}))
        self._typing = TypingKeys(self)
        for box in (self.meter, self.beta, self.rho):
            box.lineEdit().installEventFilter(self._typing)
            box.lineEdit().returnPressed.connect(self.editingDone)
        beta = next(p.default for p in method_class("authoring").PARAMETERS if p.name == "beta")
        self.show_parameters(None, beta, DEFAULT_RHO, DEFAULT_METHOD)
        form.addRow("Beats per bar:", self.meter)
        row1, tempo = QHBoxLayout(), QGridLayout()
        for b in (self.earlier, self.later):
            row1.addWidget(b)
        # two rows of three, so the panel stays narrow: halving and doubling, then the fine steps
        for i, b in enumerate((self.half, self.two_thirds, self.slower, self.double, self.three_halves, self.faster)):
            tempo.addWidget(b, i // 3, i % 3)
        form.addRow("First downbeat:", row1)
        form.addRow("Tempo:", tempo)
        form.addRow("beta:", self.beta)
        form.addRow("rho:", self.rho)
        self.quality = QLabel("")
        self.quality.setWordWrap(True)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(QLabel("<b>Quality</b>"))
        lay.addWidget(self.quality)
        lay.addStretch(1)

    def _commit_meter(self) -> None:
        # Return or a focus change on an unchanged box is not an edit
        if self.meter.value() != self._meter_shown:
            self._meter_shown = self.meter.value()
            self.gridChanged.emit({"beats_per_bar": self.meter.value()})

    def show_values(self, values: dict) -> None:
        for k, v in values.items():
            if k in self.fields:
                self.fields[k].setText(v if isinstance(v, str) else f"{v:.4g}")

    def show_parameters(self, beats_per_bar: int | None, beta: float, rho: float, method: str) -> None:
        """The editors' values; ``beats_per_bar`` None (no song yet) leaves the meter blank."""
        self._meter_shown = beats_per_bar
        if beats_per_bar is not None:
            self.meter.setRange(2, 12)
            self.meter.setValue(beats_per_bar)
            self.meter.setEnabled(True)
        self.beta.setValue(beta)
        self.beta.setEnabled(method == "authoring")
        self.rho.setValue(rho)
        self.method.setCurrentIndex(self.method.findData(method))

    def show_tags(self, available: list[tuple[str, str]], current: dict) -> None:
        """The tag filter's choices: every dance, or the dances with one ``key=value`` tag."""
        self.tags.clear()
        self.tags.addItem("All dances", {})
        for key, value in available:
            self.tags.addItem(f"{key} = {value}", {key: value})
        index = self.tags.findData(current) if current else 0
        self.tags.setCurrentIndex(max(index, 0))

    def show_quality(self, metrics: dict) -> None:
        self.quality.setText("<br>".join(f"{k.replace('_', ' ')}: {v:.3f}" if isinstance(v, float)
                                         else f"{k.replace('_', ' ')}: {v}" for k, v in metrics.items()))
