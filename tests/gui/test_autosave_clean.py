"""A window that becomes clean again without a save -- an undo back to the saved project, a project
opened over an untitled session whose edits the user discarded -- has nothing unsaved: its autosave
goes.  It stayed, holding the undone (or discarded) edit, and the start after the next crash offered
it as "Unsaved work", restoring over the saved project what the user had taken back."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from hosts import press
from test_project_changed_on_disk import shown
from test_recovery_changed import close, write_meshes

pytestmark = pytest.mark.gui


def offered(state_dir):
    """What the next start would offer from ``state_dir`` (this process's windows count as crashed)."""
    from dtviewer.app.autosave import Autosave

    return Autosave(state_dir).read()


def test_an_undo_back_to_the_saved_project_removes_the_autosave(qapp, qtbot, tmp_path, dialogs):
    write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    win = shown(state_dir, qapp, qtbot)
    win.load_source(tmp_path / "src.obj")
    win.load_target(tmp_path / "tgt.obj")
    st = win.state
    st.add_marker(10, 20, "a")
    st.add_marker(30, 40, "b")
    win.save_project(tmp_path / "p.dtvproj")
    assert not st.dirty
    st.rename_marker(st.markers[0].id, "renamed")
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    assert [m.name for m in offered(state_dir)["markers"]] == ["renamed", "b"]
    press(win, "Ctrl+Z")                                  # back to the saved project
    assert not st.dirty and [m.name for m in st.markers] == ["a", "b"]
    qtbot.waitUntil(lambda: not win.autosave.path.exists(), timeout=5000)
    assert offered(state_dir) is None                     # a crash now: nothing to recover
    press(win, "Ctrl+Shift+Z")                            # unsaved again: autosaved again
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    assert [m.name for m in offered(state_dir)["markers"]] == ["renamed", "b"]
    close(qapp, win)


def test_a_project_opened_over_discarded_edits_leaves_no_autosave_of_them(qapp, qtbot, tmp_path, dialogs):
    write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    saved = shown(tmp_path / "other-state", qapp, qtbot)
    saved.load_source(tmp_path / "src.obj")
    saved.load_target(tmp_path / "tgt.obj")
    saved.state.add_marker(1, 2, "saved")
    saved.save_project(tmp_path / "p.dtvproj")
    close(qapp, saved)
    win = shown(state_dir, qapp, qtbot)
    win.load_source(tmp_path / "src.obj")
    win.load_target(tmp_path / "tgt.obj")
    win.state.add_marker(5, 6, "discarded")
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    win.ask_on_close = True
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Discard      # "Save them first?": Discard
    win.open_project(tmp_path / "p.dtvproj")
    win.ask_on_close = False
    st = win.state
    assert [m.name for m in st.markers] == ["saved"] and not st.dirty
    assert any("unsaved changes" in q for q in dialogs.questions)
    qtbot.waitUntil(lambda: not win.autosave.path.exists(), timeout=5000)
    assert offered(state_dir) is None
    close(qapp, win)
