"""Without dialogs (``--screenshot``: the window is not interactive) a note the user must act on --
a project's file that was not loaded -- is not only in the status bar, which cuts it at the
window's width (at 1366 wide it ended "... or press Solve (Ct"): it is printed whole on stderr, as
the errors are, and shown whole above the views, wrapped; another session takes it away."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from test_project_missing_files import saved_project

pytestmark = pytest.mark.gui


def test_a_file_not_loaded_is_said_whole_without_a_dialog(window, demo, tmp_path, capsys, dialogs):
    saved_project(window, demo, tmp_path, rig=False)
    (tmp_path / "p.corr.npz").rename(tmp_path / "elsewhere.npz")     # moved away
    note = (f"the project's correspondence {tmp_path / 'p.corr.npz'} is missing, so the project opened without "
            "it (the markers are loaded): put the file back there and open the project again, or press Solve "
            "(Ctrl+R) to compute it again")
    window.interactive = False
    try:
        capsys.readouterr()
        window.open_project(tmp_path / "p.dtvproj")
        QtWidgets.QApplication.processEvents()
        assert capsys.readouterr().err == f"dtviewer: Not loaded: {note}\n"
        assert dialogs.warnings == [] and window.state.status("correspondence") == "none"
        label = window.notice
        assert label.isVisible() and label.text() == f"Not loaded: {note}"
        # whole: as tall as its wrapped lines need, above the views, as wide as they are
        assert label.height() >= label.heightForWidth(label.width())
        assert label.mapTo(window, label.rect().bottomLeft()).y() < window.left.mapTo(window, window.left.rect().topLeft()).y()
        assert label.width() == window.splitter.width()
        # another session (the demo): the note is not about it
        window.open_demo("creature")
        assert label.isHidden() and label.text() == ""
    finally:
        window.interactive = True
