"""The export dialog's warning line (pose check verdict, poor fit, inputs changed on disk) follows
the document while the dialog is open: a file reloaded takes its line away, and a change no event
tells (a file rewritten on disk) is caught at the click on Export, which refuses, shows the line
anew and writes nothing."""

from __future__ import annotations

import os

import pytest
from PySide6 import QtCore

from hosts import demo_from_files, press
from test_changed_on_disk import _with_poses as _poses   # two poses written and loaded

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton


def _rewrite(path, scale: float) -> None:
    """``path`` (an OBJ pose) rewritten in place with its first vertex moved, its mtime put back."""
    st = os.stat(path)
    text = path.read_text().split("\n")
    k = next(i for i, line in enumerate(text) if line.startswith("v "))
    x, y, z = (float(t) for t in text[k].split()[1:4])
    text[k] = f"v {x * scale:.6f} {y:.6f} {z:.6f}"
    path.write_text("\n".join(text))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def _line(path) -> str:
    return (f"The source poses' file {path} changed on disk after they were loaded: the export uses what was "
            "loaded, not the new content, and its manifest says so (load it again to use it).")


def test_the_line_follows_poses_reloaded_while_the_dialog_is_open(window, demo, tmp_path, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    paths = _poses(window, demo, tmp_path)
    _rewrite(paths[0], 1.5)
    press(window, "Ctrl+E")
    d = window._export_dialog
    try:
        assert d.check_note.text().split("\n") == [_line(paths[0])]
        window.load_poses(paths)                    # reloaded while the dialog is open
        assert d.check_note.text() == "" and not d.check_note.isVisible()
    finally:
        d.close()
        st.clear()


def test_export_refuses_a_line_that_no_longer_holds(window, demo, tmp_path, dialogs, qtbot):
    st = demo_from_files(window, demo, tmp_path)
    paths = _poses(window, demo, tmp_path)
    press(window, "Ctrl+E")
    d = window._export_dialog
    try:
        assert d.check_note.text() == ""
        _rewrite(paths[1], 2.0)                     # no event says so
        assert d.check_note.text() == ""
        d.folder.setText(str(tmp_path / "out"))
        qtbot.mouseClick(d.export_button, LEFT)
        assert not d.exporter.busy and not (tmp_path / "out").exists()
        assert d.check_note.isVisible() and d.check_note.text().split("\n") == [_line(paths[1])]
        assert d.status.text() == ("nothing written: the warnings above changed since they were shown; read them, "
                                   "then click Export again")
    finally:
        d.close()
        st.clear()


def test_the_line_follows_a_pose_check_landing_while_the_dialog_is_open(window, demo, tmp_path, dialogs, qtbot):
    """Opened before the Neutral pose check of the markers has landed (its worker), the dialog's
    line says the verdict once it lands, and goes once the markers are gone."""
    from test_export_check_verdicts import open_pair

    st = open_pair(window, demo, tmp_path, True)
    markers = st.to_markers()
    st.set_markers([])
    d = window.export_dialog()
    try:
        assert d.check_note.text() == "" and st.result("check") is None
        st.set_markers(markers)                     # the check runs on its worker, the dialog open
        qtbot.waitUntil(lambda: st.result("check") is not None, timeout=60000)
        assert not st.result("check").value.comparable
        qtbot.waitUntil(lambda: d.check_note.isVisible(), timeout=5000)
        assert d.check_note.text().startswith("Neutral pose: NOT COMPARABLE (local rotation ")
        st.set_markers([])                          # no check of these inputs: the line goes
        assert d.check_note.text() == "" and not d.check_note.isVisible()
    finally:
        d.close()
        st.clear()
