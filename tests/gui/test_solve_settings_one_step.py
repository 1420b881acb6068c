"""A value typed into a solve-setting box (w smooth, w identity, map threshold) is one edit when it
is committed (Enter, leaving the box, or Save's commit of pending edits), not one per keystroke:
typing 12.5 made two undo steps (12, then 12.5; one Undo gave 12, a value never meant) and put the
correspondence out of date, and scheduled an autosave, at each keystroke."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui


@pytest.mark.parametrize("name, text, value", [("w_smooth", "12.5", 12.5), ("map_threshold", "0.25", 0.25)])
def test_typing_a_solve_setting_is_one_undo_step_when_committed(window, qtbot, demo, dialogs, name, text, value):
    from dtviewer.app.actions import commit_pending_edits

    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    st.set_correspondence(demo[1])
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "current"
    box = getattr(panel, name)
    before = st.correspondence_params
    steps = len(st.undo_stack._done)
    edits = []
    st.events.solve_settings.connect(lambda: edits.append(getattr(st.correspondence_params, name)))
    edit = box.lineEdit()
    window.activateWindow()
    box.setFocus()
    edit.selectAll()
    QTest.keyClicks(edit, text)                      # typed, not committed: the model keeps its value
    QtWidgets.QApplication.processEvents()
    assert edits == [] and st.correspondence_params == before and len(st.undo_stack._done) == steps
    assert st.status("correspondence") == "current"
    QTest.keyClick(edit, Qt.Key.Key_Return)          # committed: one edit, one undo step
    QtWidgets.QApplication.processEvents()
    assert edits == [value] and getattr(st.correspondence_params, name) == value
    assert len(st.undo_stack._done) == steps + 1 and st.status("correspondence") == "stale"
    window.act["undo"].trigger()                     # one Undo: the value before the typing, exactly
    QtWidgets.QApplication.processEvents()
    assert st.correspondence_params == before and st.status("correspondence") == "current"
    assert box.value() == getattr(before, name)
    # typed and left uncommitted, Save's commit of pending edits takes it as one edit
    edits.clear()
    edit.selectAll()
    QTest.keyClicks(edit, text)
    assert edits == []
    assert commit_pending_edits(window) >= 1
    assert edits == [value] and len(st.undo_stack._done) == steps + 1
    st.clear()
