"""Escape belongs to the window it is pressed in: it closes (cancels) every dialog of the viewer --
the non-modal quick guide and export dialog, the internal-error dialog, the modal file dialogs and
message boxes -- and never reaches the main window's Esc (cancel a drag or a pick, else deselect);
pressed in the main window or one of its floating docks, it still does that.  Del in a dialog
does not delete the main window's selected marker either."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui


@pytest.fixture
def selected(window, qtbot):
    """The creature demo with marker 0 selected (the main window's Esc would deselect it) and a
    counter of the main window's Esc action."""
    window.open_demo("creature")
    window.state.select(0)
    fired: list[int] = []
    act = window.act["cancel_pick"]
    def count(*_):
        fired.append(1)

    act.triggered.connect(count)
    activate(qtbot, window)
    yield window, fired
    act.triggered.disconnect(count)          # the window's own handler stays connected
    window.ask_on_close = False


def key(widget, k, modifiers=Qt.KeyboardModifier.NoModifier):
    """A real key press and release on ``widget``'s focus widget (or ``widget``)."""
    QTest.keyClick(widget.focusWidget() or widget, k, modifiers)
    QtWidgets.QApplication.processEvents()


def activate(qtbot, w):
    """Make the shown ``w`` the active window (what the window manager does with a new window; Xvfb
    has none)."""
    qtbot.waitUntil(w.isVisible, timeout=5000)
    w.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is w, timeout=5000)


def escape_in_modal(qtbot, start, delay_ms=300):
    """Run ``start()`` (which opens a modal dialog and returns when it closes); once the dialog is up,
    Escape is pressed in it.  Returns (the dialog's class name, whether Escape closed it, what
    ``start`` returned).  A dialog Escape does not close is closed after 5 s (and says so)."""
    seen: dict = {}

    def press():
        m = QtWidgets.QApplication.activeModalWidget()
        seen["kind"] = type(m).__name__ if m is not None else None
        if m is not None:
            QTest.qWaitForWindowActive(m)
            key(m, Qt.Key.Key_Escape)

    def fallback():
        m = QtWidgets.QApplication.activeModalWidget()
        if m is not None:
            seen["forced"] = True
            m.close()

    timers = []
    for ms, slot in ((delay_ms, press), (delay_ms + 5000, fallback)):
        t = QtCore.QTimer()
        t.setSingleShot(True)
        t.timeout.connect(slot)
        t.start(ms)
        timers.append(t)
    try:
        result = start()
    finally:
        for t in timers:
            t.stop()                 # never left to act on a later test's dialog
    return seen.get("kind"), not seen.get("forced", False), result


def test_escape_closes_the_quick_guide_and_keeps_the_selection(selected, qtbot):
    window, fired = selected
    n = len(window.state.markers)
    key(window.right, Qt.Key.Key_F1)
    guide = window._guide
    activate(qtbot, guide)
    key(guide, Qt.Key.Key_Delete)                     # Del in the guide deletes no marker
    assert len(window.state.markers) == n and window.state.selected == 0
    key(guide, Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: not guide.isVisible(), timeout=5000)
    assert fired == [] and window.state.selected == 0


def test_escape_closes_the_export_dialog_and_keeps_the_selection(selected, qtbot, demo):
    window, fired = selected
    window.state.set_correspondence(demo[1])
    key(window.right, Qt.Key.Key_E, Qt.KeyboardModifier.ControlModifier)
    dialog = window._export_dialog
    activate(qtbot, dialog)
    key(dialog, Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: not dialog.isVisible(), timeout=5000)
    assert fired == [] and window.state.selected == 0


def test_escape_closes_the_internal_error_dialog_and_keeps_the_selection(selected, qtbot):
    from dtviewer.app.worker import Failure

    window, fired = selected
    window.report("Test", Failure.of(RuntimeError("an internal failure (a test's)")))
    dialog = window.reporter.last_dialog
    activate(qtbot, dialog)
    key(dialog, Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: not dialog.isVisible(), timeout=5000)
    assert fired == [] and window.state.selected == 0


@pytest.mark.parametrize("kind", ["source", "poses", "pose_folder", "save_markers", "project"])
def test_escape_cancels_a_file_dialog_and_keeps_the_selection(selected, qtbot, kind):
    window, fired = selected
    source = window.state.source
    shown, closed, result = escape_in_modal(qtbot, lambda: window.open_dialog(kind))
    assert shown == "QFileDialog" and closed and result is False       # cancelled: nothing opened or saved
    assert fired == [] and window.state.selected == 0 and window.state.source is source


@pytest.mark.parametrize("which", ["load_dialog", "load_folder_dialog", "build_dialog"])
def test_escape_cancels_the_rig_panels_file_dialogs(selected, qtbot, which):
    window, fired = selected
    shown, closed, _ = escape_in_modal(qtbot, getattr(window.rig_panel, which))
    assert shown == "QFileDialog" and closed
    assert fired == [] and window.state.selected == 0 and window.state.rig is None


def test_escape_cancels_the_message_boxes(selected, qtbot, tmp_path):
    from dtviewer.app import files

    window, fired = selected
    # "Unsaved changes" (Save / Discard / Cancel): Escape is Cancel
    window.ask_on_close = True
    window.state.rename_marker(window.state.markers[1].id, "renamed for the test")
    assert window.state.dirty
    shown, closed, result = escape_in_modal(qtbot, lambda: window.maybe_save())
    assert shown == "QMessageBox" and closed and result is False
    # "Rig or poses?" (Target rig / Source poses / Cancel): Escape is neither
    shown, closed, result = escape_in_modal(qtbot, lambda: files.ask_rig_or_poses(window, tmp_path, "a test"))
    assert shown == "QMessageBox" and closed and result is None
    # a warning (one OK button)
    window.interactive = True
    shown, closed, _ = escape_in_modal(qtbot, lambda: window.show_error("Test", "a user-facing message"))
    assert shown == "QMessageBox" and closed
    assert fired == [] and window.state.selected == 0


def test_escape_in_the_main_window_and_its_floating_docks_still_cancels(selected, qtbot):
    window, fired = selected
    st = window.state
    key(window.right, Qt.Key.Key_Escape)               # a view has the focus: deselect
    assert fired == [1] and st.selected is None
    st.select(0)
    dock = window.docks["Pins"]
    dock.setFloating(True)
    try:
        dock.show()
        activate(qtbot, dock)
        key(dock.widget(), Qt.Key.Key_Escape)          # a floating dock is part of the main window
        assert fired == [1, 1] and st.selected is None
        st.select(0)
        n = len(st.markers)
        key(dock.widget(), Qt.Key.Key_Delete)          # and so is its Del
        assert len(st.markers) == n - 1
    finally:
        dock.setFloating(False)


def test_escape_in_the_marker_name_editor_cancels_the_edit_only(selected, qtbot):
    window, fired = selected
    st = window.state
    name = st.marker(0).name
    key(window.right, Qt.Key.Key_F2)
    table = window.markers_panel.table
    editor = QtWidgets.QApplication.focusWidget()
    assert isinstance(editor, QtWidgets.QLineEdit) and table.isAncestorOf(editor)
    QTest.keyClicks(editor, "typed, then abandoned")
    key(editor, Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: table.state() != QtWidgets.QAbstractItemView.State.EditingState, timeout=5000)
    assert st.marker(0).name == name                   # the edit is abandoned ...
    assert fired == [] and st.selected == 0            # ... and the main window's Esc did not run
