"""Ctrl+Q with a marker name typed into the Markers table's editor but not committed: the close
commits it before asking about unsaved changes.  (A module of its own: a second main window's
application shortcuts would make Ctrl+Q ambiguous.)"""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets

from hosts import demo_from_files, press
from test_markers_name_editor_commit import type_name

pytestmark = pytest.mark.gui


def test_ctrl_q_commits_the_typed_name_and_asks(qapp, demo, tmp_path, dialogs):
    """Before: closing found nothing unsaved and closed without a question; the name was lost."""
    from dtviewer.app import worker
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=tmp_path / "state")
    win.resize(1366, 740)
    win.show()
    qapp.processEvents()
    try:
        st = demo_from_files(win, demo, tmp_path, correspondence=False)
        win.save_project(tmp_path / "p.dtvproj")
        assert not st.dirty
        type_name(win, 0, "muzzle")
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Cancel
        press(win, "Ctrl+Q")
        assert win.isVisible()                                          # Cancel keeps the window
        assert dialogs.questions == ["The project has unsaved changes. Save them before closing?"]
        assert st.markers[0].name == "muzzle" and st.dirty
    finally:
        worker.Job.shutdown_all()
        win.ask_on_close = False
        win.shutdown()
        win.close()                     # gone before the next module: its shortcuts would make Ctrl+S ambiguous
        win.deleteLater()
        qapp.sendPostedEvents(None, QtCore.QEvent.Type.DeferredDelete)
        qapp.processEvents()
