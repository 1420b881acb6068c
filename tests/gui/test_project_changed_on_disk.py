"""Save over a project file that changed on disk since the window opened or saved it (another
window, a colleague on a shared folder, a version-control update) asks first, naming it: two
windows on one project, the second Save replaced the first's saved work without a word."""

from __future__ import annotations

import json
import os

import pytest
from PySide6 import QtWidgets

from test_recovery_changed import close, write_meshes

pytestmark = pytest.mark.gui


def shown(state_dir, qapp, qtbot):
    """A main window of its own state folder, shown at a laptop's size and drawn."""
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=state_dir)
    win.ask_on_close = False
    win.resize(1366, 740)
    win.show()
    qtbot.waitExposed(win)
    qapp.processEvents()
    return win


def names(path) -> list[str]:
    return [m["name"] for m in json.loads(path.read_text())["markers"]]


# File > Save project from the menu: Ctrl+S acts from any window of the viewer, so with two main
# windows in one process it is ambiguous (two processes, as a user has them, each have one)


def two_windows_on(project, tmp_path, qapp, qtbot):
    """Window A (state folder ``state-a``) saves ``project`` of the meshes ``write_meshes`` wrote
    in ``tmp_path`` with two unnamed markers; window B (``state-b``) opens it.  Returns ``(a, b)``."""
    a = shown(tmp_path / "state-a", qapp, qtbot)
    a.load_source(tmp_path / "src.obj")
    a.load_target(tmp_path / "tgt.obj")
    a.state.add_marker(10, 20, "")
    a.state.add_marker(30, 40, "")
    a.save_project(project)
    b = shown(tmp_path / "state-b", qapp, qtbot)
    b.open_project(project)
    return a, b


def test_saving_over_a_project_another_window_saved_asks_first(qapp, qtbot, tmp_path, dialogs):
    write_meshes(tmp_path)
    project = tmp_path / "p.dtvproj"
    a, b = two_windows_on(project, tmp_path, qapp, qtbot)
    assert [m.name for m in b.state.markers] == ["", ""]
    a.state.rename_marker(a.state.markers[0].id, "from A")
    a.act["save_project"].trigger()
    assert names(project) == ["from A", ""] and dialogs.questions == []
    b.state.rename_marker(b.state.markers[1].id, "from B")
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
    b.act["save_project"].trigger()                                     # asked: No writes nothing
    assert len(dialogs.questions) == 1 and "p.dtvproj" in dialogs.questions[0]
    assert "changed on disk" in dialogs.questions[0]
    assert names(project) == ["from A", ""] and b.state.dirty
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    b.act["save_project"].trigger()                                     # Yes: this window's session replaces it
    assert len(dialogs.questions) == 2 and names(project) == ["", "from B"] and not b.state.dirty
    b.state.rename_marker(b.state.markers[0].id, "B again")
    b.act["save_project"].trigger()                                     # its own save: nothing to ask
    assert len(dialogs.questions) == 2 and names(project) == ["B again", "from B"]
    before = project.read_bytes()
    project.write_bytes(before)                            # the same bytes written again: no change
    os.utime(project, (1, 1))
    b.state.rename_marker(b.state.markers[1].id, "B last")
    b.act["save_project"].trigger()
    assert len(dialogs.questions) == 2 and names(project) == ["B again", "B last"]
    close(qapp, a, b)
