"""The Rig dock's Tikhonov box shows small values (2.5e-07, not 0.000000), and a value it shows
rounded is kept exactly until the user edits the box: tabbing through it, or Enter without typing,
changes nothing (no undo step, the rig results stay current); a typed value is taken exactly."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from test_rig_mode import _open, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def _focus(qtbot, window, box):
    window.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is window, timeout=5000)
    box.setFocus(Qt.FocusReason.TabFocusReason)
    qtbot.waitUntil(box.hasFocus, timeout=5000)


def _type(box, text, enter=True):
    edit = box.lineEdit()
    edit.selectAll()
    QTest.keyClicks(edit, text)
    if enter:
        QTest.keyClick(edit, Qt.Key.Key_Return)
    QtWidgets.QApplication.processEvents()


def test_tabbing_through_the_tikhonov_box_keeps_a_small_value_and_typed_values_are_exact(  # noqa: F811
        window, qtbot, face, dialogs):
    from dtviewer.app.actions import commit_pending_edits

    _open(window, face)
    st, box = window.state, window.rig_panel.tikhonov
    window.load_rig(face["rig_path"])
    qtbot.waitUntil(lambda: st.rig is not None, timeout=30000)
    st.set_rig_settings(tikhonov=2.5e-7)          # as a project saved with Tikhonov 2.5e-7 reopens
    QtWidgets.QApplication.processEvents()
    assert box.text() == "2.5e-07"                  # shown, not 0.000000
    steps = len(st.undo_stack._done)

    # Tab through the box, then Enter in it without typing: nothing changes
    _focus(qtbot, window, box)
    QTest.keyClick(box, Qt.Key.Key_Tab)
    QtWidgets.QApplication.processEvents()
    assert st.rig_settings.tikhonov == 2.5e-7 and len(st.undo_stack._done) == steps
    _focus(qtbot, window, box)
    QTest.keyClick(box.lineEdit(), Qt.Key.Key_Return)
    QtWidgets.QApplication.processEvents()
    assert st.rig_settings.tikhonov == 2.5e-7 and len(st.undo_stack._done) == steps

    # a value the box shows rounded (6 significant digits) is kept exactly, its tooltip says so
    st.set_rig_settings(tikhonov=1.234567891e-7)
    QtWidgets.QApplication.processEvents()
    steps = len(st.undo_stack._done)
    assert box.text() == "1.23457e-07" and "1.234567891e-07" in box.toolTip()
    _focus(qtbot, window, box)
    QTest.keyClick(box, Qt.Key.Key_Tab)
    QtWidgets.QApplication.processEvents()
    assert st.rig_settings.tikhonov == 1.234567891e-7 and len(st.undo_stack._done) == steps

    # typed values are taken exactly, one undo step each, in either notation
    _focus(qtbot, window, box)
    _type(box, "3e-8")
    assert st.rig_settings.tikhonov == 3e-8 and len(st.undo_stack._done) == steps + 1
    assert box.text() == "3e-08" and "kept exactly" not in box.toolTip()
    _type(box, "0.0005")
    assert st.rig_settings.tikhonov == 0.0005 and len(st.undo_stack._done) == steps + 2
    # typed without Enter, then committed by Save's commit of pending edits
    _type(box, "4e-9", enter=False)
    assert st.rig_settings.tikhonov == 0.0005
    assert commit_pending_edits(window) >= 1
    assert st.rig_settings.tikhonov == 4e-9 and len(st.undo_stack._done) == steps + 3
    # undo brings back the value before, shown
    window.act["undo"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.rig_settings.tikhonov == 0.0005 and box.text() == "0.0005"
