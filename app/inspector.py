"""The inspector: the selected bar's segment and costs, the song's tempo and meter, grid corrections,
the fill's parameters, and the quality report of the current dance."""
from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt, Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QGridLayout, QHBoxLayout, QLabel,
                               QLineEdit, QListWidget, QListWidgetItem, QPushButton, QSpinBox, QVBoxLayout, QWidget)

from core.methods import DEFAULT_METHOD, METHODS, method_class
from core.search import DEFAULT_RHO


class TypingKeys(QObject):
    """Keeps plain keys (digits, Return, arrows, letters) in an editor while the user types in it,
    instead of letting the window's single-key shortcuts take them."""

    def eventFilter(self, watched, event) -> bool:
        if event.type() == QEvent.ShortcutOverride and not event.modifiers() & (Qt.ControlModifier | Qt.AltModifier):
            event.accept()
        return False


class WheelOnlyWhenFocused(QObject):
    """Spin and combo boxes take the mouse wheel only once the user has clicked or tabbed into
    them: a wheel over the panel scrolls it (the event goes on to the scroll area) and edits nothing."""

    def eventFilter(self, watched, event) -> bool:
        if event.type() == QEvent.Wheel and not watched.hasFocus():
            event.ignore()
            return True
        return False


def wheel_only_when_focused(box: QWidget, guard: WheelOnlyWhenFocused) -> None:
    box.setFocusPolicy(Qt.StrongFocus)
    box.installEventFilter(guard)


class ParameterEditors(QWidget):
    """One editor per parameter of a method, built from ``Method.PARAMETERS`` (its type, range and
    choices; its help as the tooltip). Emits ``edited({name: value})`` when the user commits a
    value that differs from the one shown; ``show_values`` sets the values without emitting."""

    edited = Signal(dict)

    def __init__(self, guard: WheelOnlyWhenFocused, typing: QObject, done: Signal, parent=None) -> None:
        super().__init__(parent)
        self.guard, self.typing, self.done = guard, typing, done
        self.form = QFormLayout(self)
        self.form.setContentsMargins(0, 0, 0, 0)
        self.method: str | None = None
        self.editors: dict[str, QWidget] = {}
        self.shown: dict = {}

    def show_values(self, method: str, values: dict) -> None:
        if method != self.method:
            self._build(method_class(method).PARAMETERS)
            self.method = method
        self.shown = dict(values)
        for name, editor in self.editors.items():
            editor.blockSignals(True)
            value = values[name]
            if isinstance(editor, QCheckBox):
                editor.setChecked(bool(value))
            elif isinstance(editor, QComboBox):
                editor.setCurrentIndex(editor.findData(value))
            elif isinstance(editor, QLineEdit):
                editor.setText(str(value))
            else:
                editor.setValue(value)
            editor.blockSignals(False)

    def _commit(self, name: str, value) -> None:
        if value != self.shown.get(name):
            self.shown[name] = value
            self.edited.emit({name: value})

    def _build(self, parameters) -> None:
        while self.form.rowCount():
            self.form.removeRow(0)
        self.editors = {}
        for p in parameters:
            editor = self._editor(p)
            editor.setObjectName(f"parameter-{p.name}")
            editor.setToolTip(p.help)
            self.editors[p.name] = editor
            self.form.addRow(p.name.replace("_", " ") + ":", editor)

    def _editor(self, p) -> QWidget:
        kind = type(p.default)
        if kind is bool:
            box = QCheckBox()
            box.toggled.connect(lambda on, n=p.name: self._commit(n, bool(on)))
            return box
        if p.choices is not None:
            box = QComboBox()
            for choice in p.choices:
                box.addItem(str(choice), choice)
            box.activated.connect(lambda i, n=p.name, b=box: self._commit(n, b.itemData(i)))
            wheel_only_when_focused(box, self.guard)
            return box
        if kind is str:
            box = QLineEdit()
            box.editingFinished.connect(lambda n=p.name, b=box: self._commit(n, b.text()))
            box.installEventFilter(self.typing)
            return box
        if kind is int:
            box = QSpinBox()
            box.setRange(int(p.low) if p.low is not None else -2 ** 31 + 1,
                         int(p.high) if p.high is not None else 2 ** 31 - 1)
            read = lambda b: int(b.value())
        else:
            box = QDoubleSpinBox()
            box.setDecimals(3)
            box.setRange(p.low if p.low is not None else -1e9, p.high if p.high is not None else 1e9)
            box.setSingleStep((p.high - p.low) / 20 if p.low is not None and p.high is not None else 0.05)
            read = lambda b: round(float(b.value()), 3)
        box.editingFinished.connect(lambda n=p.name, b=box: self._commit(n, read(b)))
        box.lineEdit().installEventFilter(self.typing)
        box.lineEdit().returnPressed.connect(self.done)
        wheel_only_when_focused(box, self.guard)
        return box


class Inspector(QWidget):
    """Emits gridChanged(dict of set_grid arguments), parametersChanged(dict: the search's rho or
    the current method's parameters) and methodChanged(name)."""

    gridChanged = Signal(dict)
    parametersChanged = Signal(dict)
    methodChanged = Signal(str)
    tagsChanged = Signal(dict)
    editingDone = Signal()  # Return in an editor: the window takes the keyboard back
    momentChosen = Signal(float)  # a worst moment clicked: the time (s) to go to

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self._wheel = WheelOnlyWhenFocused(self)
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
        self.rho = QDoubleSpinBox()
        self.rho.setRange(0.0, 1.0)
        self.rho.setSingleStep(0.05)
        self.rho.setToolTip("rho: weight of relevance against diversity/likes in the search")
        self._rho_shown = DEFAULT_RHO
        self.rho.editingFinished.connect(self._commit_rho)
        self._typing = TypingKeys(self)
        for box in (self.meter, self.rho):
            box.lineEdit().installEventFilter(self._typing)
            box.lineEdit().returnPressed.connect(self.editingDone)
        for box in (self.meter, self.rho, self.method, self.tags):
            wheel_only_when_focused(box, self._wheel)
        self.parameters = ParameterEditors(self._wheel, self._typing, self.editingDone)
        self.parameters.edited.connect(self.parametersChanged)
        self.parameters_title = QLabel("")
        form.addRow("Beats per bar:", self.meter)
        row1, tempo = QHBoxLayout(), QGridLayout()
        for b in (self.earlier, self.later):
            row1.addWidget(b)
        # two rows of three, so the panel stays narrow: halving and doubling, then the fine steps
        for i, b in enumerate((self.half, self.two_thirds, self.slower, self.double, self.three_halves, self.faster)):
            tempo.addWidget(b, i // 3, i % 3)
        form.addRow("First downbeat:", row1)
        form.addRow("Tempo:", tempo)
        form.addRow("Search rho:", self.rho)
        self.quality = QLabel("")
        self.quality.setWordWrap(True)
        self.moments = QListWidget()
        self.moments.setObjectName("worst-moments")
        self.moments.setToolTip("The moments where a joint moves fastest against its source frames; click to go there")
        self.moments.setMaximumHeight(110)
        self.moments.itemClicked.connect(lambda item: self.momentChosen.emit(item.data(Qt.UserRole)))
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(self.parameters_title)
        lay.addWidget(self.parameters)
        lay.addWidget(QLabel("<b>Quality</b>"))
        lay.addWidget(self.quality)
        lay.addWidget(self.moments)
        lay.addStretch(1)
        self.show_parameters(None, DEFAULT_METHOD, {p.name: p.default for p in METHODS[DEFAULT_METHOD].PARAMETERS},
                             DEFAULT_RHO)

    def _commit_meter(self) -> None:
        # Return or a focus change on an unchanged box is not an edit
        if self.meter.value() != self._meter_shown:
            self._meter_shown = self.meter.value()
            self.gridChanged.emit({"beats_per_bar": self.meter.value()})

    def show_values(self, values: dict) -> None:
        for k, v in values.items():
            if k in self.fields:
                self.fields[k].setText(v if isinstance(v, str) else f"{v:.4g}")

    def _commit_rho(self) -> None:
        value = round(self.rho.value(), 3)
        if value != self._rho_shown:
            self._rho_shown = value
            self.parametersChanged.emit({"rho": value})

    def show_parameters(self, beats_per_bar: int | None, method: str, values: dict, rho: float) -> None:
        """The editors' values as the document holds them; ``beats_per_bar`` None (no song yet)
        leaves the meter blank."""
        self._meter_shown = beats_per_bar
        if beats_per_bar is not None:
            self.meter.setRange(2, 12)
            self.meter.setValue(beats_per_bar)
            self.meter.setEnabled(True)
        self._rho_shown = rho
        self.rho.setValue(rho)
        self.method.setCurrentIndex(self.method.findData(method))
        self.parameters_title.setText(f"<b>{METHODS[method].title}</b>")
        self.parameters.show_values(method, values)

    def parameter_editor(self, name: str) -> QWidget | None:
        """The current method's editor of parameter ``name`` (None when it has no such parameter)."""
        return self.parameters.editors.get(name)

    def show_tags(self, available: list[tuple[str, str]], current: dict) -> None:
        """The tag filter's choices: every dance, or the dances with one ``key=value`` tag."""
        self.tags.clear()
        self.tags.addItem("All dances", {})
        for key, value in available:
            self.tags.addItem(f"{key} = {value}", {key: value})
        index = self.tags.findData(current) if current else 0
        self.tags.setCurrentIndex(max(index, 0))

    def show_quality(self, metrics: dict) -> None:
        """The report's figures, and its worst moments as a list the user can click to go to."""
        self.quality.setText("<br>".join(f"{k.replace('_', ' ')}: {v:.3f}" if isinstance(v, float)
                                         else f"{k.replace('_', ' ')}: {v}" for k, v in metrics.items()
                                         if k != "worst_moments"))
        self.moments.clear()
        for m in metrics.get("worst_moments", []):
            item = QListWidgetItem(f"{m['time']:.2f} s  {m['joint']}  x{m['ratio']:.2f}")
            item.setData(Qt.UserRole, float(m["time"]))
            self.moments.addItem(item)
