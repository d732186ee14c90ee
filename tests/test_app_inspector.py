"""The inspector's editors, driven as a user drives them: one per parameter of the chosen method,
each edit an undoable step that regenerates, and no edit by a wheel the user meant for scrolling."""
import json

import pytest
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QWheelEvent
from PySide6.QtWidgets import QApplication, QCheckBox, QComboBox, QDoubleSpinBox, QSpinBox

from core.methods import METHODS


def wheel(widget, steps=1):
    centre = QPointF(widget.rect().center())
    event = QWheelEvent(centre, QPointF(widget.mapToGlobal(centre.toPoint())), QPoint(0, 0), QPoint(0, 120 * steps),
                        Qt.NoButton, Qt.NoModifier, Qt.NoScrollPhase, False)
    QApplication.sendEvent(widget, event)


def type_into(qtbot, box, text):
    box.setFocus()
    qtbot.waitUntil(box.hasFocus, timeout=5000)
    box.lineEdit().selectAll()
    qtbot.keyClicks(box.lineEdit(), text)
    qtbot.keyClick(box.lineEdit(), Qt.Key_Return)


@pytest.mark.parametrize("name", [n for n in METHODS if not METHODS[n].unavailable()])
def test_the_editors_are_the_chosen_methods_parameters_with_their_ranges_and_help(window, qtbot, name):
    w = window
    w.project.method_parameters["two-level"] = {"epochs": 2, "autoencoder_epochs": 4}  # a quick training
    w.change_method(name)
    qtbot.waitUntil(lambda: w.inspector.parameters.method == name, timeout=10000)
    for p in METHODS[name].PARAMETERS:
        editor = w.inspector.parameter_editor(p.name)
        assert editor is not None and editor.toolTip() == p.help
        if name != "two-level" or p.name not in ("epochs", "autoencoder_epochs"):
            assert w.inspector.parameters.shown[p.name] == p.default
        kind = {bool: QCheckBox, int: QSpinBox, float: QDoubleSpinBox}.get(type(p.default), QComboBox)
        assert isinstance(editor, kind if p.choices is None else QComboBox), p.name
        if isinstance(editor, (QSpinBox, QDoubleSpinBox)) and p.low is not None:
            assert editor.minimum() == pytest.approx(p.low)
    assert set(w.inspector.parameters.editors) == {p.name for p in METHODS[name].PARAMETERS}
    w.undo.setClean()
    qtbot.waitUntil(lambda: not w.busy, timeout=300000)


def test_an_edited_parameter_is_an_undoable_step_that_regenerates_and_is_saved(window, qtbot, tmp_path):
    w = window
    pinned = w.project.library.segments[9].id
    w.select_bar(1)
    qtbot.waitUntil(lambda: not w.searching, timeout=30000)
    w.grid.selected = pinned
    w.grid.set_button.click()
    qtbot.keyClick(w, Qt.Key_G)
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.placements[1].segment == pinned, timeout=30000)
    before = w.project.plan
    beta = w.inspector.parameter_editor("beta")
    type_into(qtbot, beta, "0.9")
    assert w.project.parameters_of()["beta"] == pytest.approx(0.9)
    qtbot.waitUntil(lambda: not w.busy and w.project.plan is not before, timeout=30000)
    assert w.project.plan.parameters["beta"] == pytest.approx(0.9)
    assert w.project.plan.placements[1].segment == pinned  # the pin kept
    w.project.path = str(tmp_path / "edited.choreo")
    assert w.save()
    assert json.loads((tmp_path / "edited.choreo").read_text())["method_parameters"]["authoring"]["beta"] == 0.9
    w.undo.undo()
    assert w.project.parameters_of()["beta"] == pytest.approx(0.5)
    assert beta.value() == pytest.approx(0.5)  # the editor shows what the document holds
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.parameters["beta"] == pytest.approx(0.5), timeout=30000)


def test_a_choice_and_a_switch_of_another_method_are_edited_like_any_parameter(window, qtbot):
    w = window
    w.change_method("similarity")
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.method == "similarity", timeout=60000)
    unit = w.inspector.parameter_editor("unit")
    unit.setFocus()
    qtbot.keyClick(unit, Qt.Key_Down)  # novelty -> bar
    assert w.project.parameters_of()["unit"] == "bar"
    snap = w.inspector.parameter_editor("snap_to_bars")
    qtbot.mouseClick(snap, Qt.LeftButton, pos=QPoint(4, snap.height() // 2))
    assert w.project.parameters_of()["snap_to_bars"] is False
    qtbot.waitUntil(lambda: not w.busy and w.project.plan.parameters["unit"] == "bar"
                    and w.project.plan.parameters["snap_to_bars"] is False, timeout=60000)
    w.undo.undo()
    w.undo.undo()
    assert w.project.parameters_of()["unit"] == "novelty" and unit.currentData() == "novelty"


def test_a_wheel_over_an_unfocused_box_scrolls_the_panel_and_edits_nothing(window, qtbot):
    w = window
    beta, meter, method = w.inspector.parameter_editor("beta"), w.inspector.meter, w.inspector.method
    w.timeline.setFocus()
    shown = (beta.value(), meter.value(), method.currentIndex())
    count = w.undo.count()
    for box in (beta, meter, method, w.inspector.rho):
        wheel(box, -3)
    assert (beta.value(), meter.value(), method.currentIndex()) == shown
    qtbot.mouseClick(w.timeline, Qt.LeftButton)  # a click elsewhere commits nothing either
    assert w.undo.count() == count and w.project.parameters_of()["beta"] == pytest.approx(shown[0])
    beta.setFocus()  # focused, the wheel is the box's
    qtbot.waitUntil(beta.hasFocus, timeout=5000)
    wheel(beta, 1)
    assert beta.value() == pytest.approx(shown[0] + beta.singleStep())


def test_a_value_the_method_refuses_is_said_and_the_editor_shows_the_documents_value(window, qtbot, monkeypatch):
    """A parameter's own check may refuse what its box allows (here a check that refuses every
    beta): the user is told, no step is pushed, and the box goes back to what the document holds."""
    from core.methods.base import MethodError, Parameter
    w = window
    refuse = lambda self, value, method: (_ for _ in ()).throw(MethodError(f"method {method}: {self.name} refused"))
    monkeypatch.setattr(Parameter, "check", refuse)
    count = w.undo.count()
    beta = w.inspector.parameter_editor("beta")
    type_into(qtbot, beta, "0.9")
    assert "beta refused" in w.last_error
    assert w.undo.count() == count and w.project.parameters_of()["beta"] == pytest.approx(0.5)
    assert beta.value() == pytest.approx(0.5)
