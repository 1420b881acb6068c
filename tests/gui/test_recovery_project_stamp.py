"""A session recovered after a crash is the unsaved work of its project as the crashed window had
opened or saved it: when another window (or a colleague) saved the project since, Save over it asks
first, as the crashed window's Save would have.  The recovered window knew nothing of the project's
content and replaced the other's saved work without a word."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from test_project_changed_on_disk import names, shown, two_windows_on
from test_recovery_changed import close, write_meshes

pytestmark = pytest.mark.gui


def _crashed_over(project, tmp_path, qapp, qtbot):
    """Window A saves ``project`` and window B opens it; A edits a marker, is autosaved and crashes."""
    a, b = two_windows_on(project, tmp_path, qapp, qtbot)
    a.state.rename_marker(a.state.markers[0].id, "from A")
    qtbot.waitUntil(lambda: a.autosave.path.exists(), timeout=5000)
    a._autosave_timer.stop()                       # A "crashes": its autosave stays
    return a, b


def test_saving_a_recovered_session_over_a_project_saved_since_asks_first(qapp, qtbot, tmp_path, dialogs):
    write_meshes(tmp_path)
    project = tmp_path / "p.dtvproj"
    a, b = _crashed_over(project, tmp_path, qapp, qtbot)
    b.state.rename_marker(b.state.markers[1].id, "from B")
    b.act["save_project"].trigger()                 # B saves the project after A's crash
    assert names(project) == ["", "from B"] and dialogs.questions == []
    c = shown(tmp_path / "state-a", qapp, qtbot)    # the next start of A
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    assert c.offer_recovery() is True
    assert [m.name for m in c.state.markers] == ["from A", ""] and c.state.project_path == project
    asked = len(dialogs.questions)
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
    c.act["save_project"].trigger()                 # asked: No writes nothing
    assert len(dialogs.questions) == asked + 1 and "changed on disk" in dialogs.questions[-1]
    assert names(project) == ["", "from B"] and c.state.dirty
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    c.act["save_project"].trigger()                 # Yes: the recovered session replaces it
    assert len(dialogs.questions) == asked + 2 and names(project) == ["from A", ""] and not c.state.dirty
    close(qapp, a, b, c)


def test_a_recovered_session_saves_over_its_project_unchanged_without_asking(qapp, qtbot, tmp_path, dialogs):
    write_meshes(tmp_path)
    project = tmp_path / "p.dtvproj"
    a, b = _crashed_over(project, tmp_path, qapp, qtbot)
    c = shown(tmp_path / "state-a", qapp, qtbot)
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    assert c.offer_recovery() is True
    asked = len(dialogs.questions)
    c.act["save_project"].trigger()                 # nobody saved it since: nothing to ask
    assert len(dialogs.questions) == asked and names(project) == ["from A", ""] and not c.state.dirty
    close(qapp, a, b, c)
