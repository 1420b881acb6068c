"""Single-key shortcuts (A, F, 1, 3, 7, M, D, Shift+F, F2, PgUp, Space, the arrows, ...) belong to the
main window: pressed in a non-modal dialog (the quick guide, the export dialog) they do nothing to
the main window's views, markers or timeline; pressed in the main window they act.  The rule is the
actions table's: every shortcut without Ctrl, Alt or Meta is a window shortcut."""

from __future__ import annotations

import pytest
from PySide6 import QtGui, QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from dtviewer.app import actions

pytestmark = pytest.mark.gui

#: the table's single-key shortcuts (no Ctrl, Alt or Meta), Esc left out: it closes the dialog
#: it is pressed in (tests/gui/test_dialog_escape.py)
SINGLE = [a for a in actions.ACTIONS if a.label and a.shortcut and a.shortcut != "Esc"
          and not {"Ctrl", "Alt", "Meta"} & set(a.shortcut.split("+")[:-1])]


def press(widget, shortcut: str) -> None:
    """A real key press and release of ``shortcut`` ("Shift+F", "PgUp", "1") on ``widget``."""
    combo = QtGui.QKeySequence(shortcut)[0]
    QTest.keyClick(widget, combo.key(), combo.keyboardModifiers())
    QtWidgets.QApplication.processEvents()


def activate(qtbot, w):
    qtbot.waitUntil(w.isVisible, timeout=5000)
    w.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is w, timeout=5000)


@pytest.fixture
def counted(window, qtbot, demo):
    """The creature demo solved, marker 0 selected, and a count of every single-key action's
    triggers (by id)."""
    window.open_demo("creature")
    window.state.set_correspondence(demo[1])
    window.state.select(0)
    fired: dict[str, int] = {}
    slots = []
    for a in SINGLE:
        slot = (lambda *_, i=a.id: fired.__setitem__(i, fired.get(i, 0) + 1))
        window.act[a.id].triggered.connect(slot)
        slots.append((window.act[a.id], slot))
    activate(qtbot, window)
    yield window, fired
    for act, slot in slots:
        act.triggered.disconnect(slot)
    for name in ("_guide", "_export_dialog"):
        dialog = getattr(window, name, None)
        if dialog is not None:
            dialog.close()
    window.ask_on_close = False


def test_the_table_makes_every_single_key_shortcut_a_window_shortcut():
    assert len(SINGLE) >= 19
    assert all(a.window_only for a in SINGLE)
    assert not any(a.window_only for a in actions.ACTIONS
                   if a.shortcut and {"Ctrl", "Alt"} & set(a.shortcut.split("+")[:-1]))


def test_single_keys_pressed_in_the_guide_and_the_export_dialog_do_not_reach_the_main_window(counted, qtbot):
    window, fired = counted
    st = window.state
    markers, selected, view = len(st.markers), st.selected, st.view.to_dict()
    cameras = window.scene.cameras()
    press(window.right, "F1")
    guide = window._guide
    assert fired == {"guide": 1}
    activate(qtbot, guide)
    browser = guide.findChild(QtWidgets.QTextBrowser)
    for a in SINGLE:
        press(browser, a.shortcut)
    assert fired == {"guide": 1}, "pressed in the guide"
    guide.close()
    activate(qtbot, window)
    press(window.right, "Ctrl+E")
    dialog = window._export_dialog
    activate(qtbot, dialog)
    for a in SINGLE:
        press(dialog.extras, a.shortcut)            # a check box: it takes no letter or digit itself
    assert fired == {"guide": 1}, "pressed in the export dialog"
    dialog.close()
    # nothing of the main window changed: its markers, selection, view settings, cameras
    assert (len(st.markers), st.selected) == (markers, selected)
    assert st.view.to_dict() == view and window.scene.cameras() == cameras


def test_single_keys_pressed_in_the_main_window_act(counted, qtbot):
    window, fired = counted
    activate(qtbot, window)
    for a in SINGLE:
        if a.id in ("guide", "rename", "delete"):
            continue          # a dialog, an editor, a deleted marker: checked elsewhere
        press(window.right, a.shortcut)
        activate(qtbot, window)
    assert fired == {a.id: 1 for a in SINGLE if a.id not in ("guide", "rename", "delete")}
