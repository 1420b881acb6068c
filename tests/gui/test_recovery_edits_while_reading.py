"""Markers edited while the recovery reads the autosaved poses (on a worker, after the user said Yes:
the window stays usable) are not replaced by the restore without a word.  The restore replaced
them silently (only Undo brought them back).  Now, once the poses are read, the window asks: Yes
restores the autosaved session over those edits (one undo step brings them back), No keeps them,
and the autosave, which is offered again at the next start."""

from __future__ import annotations


import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from dtviewer.core.meshio import write_obj
from meshes import gidx, sym_grid
from test_editing import click, pixel, settle
from test_recovery_changed import close, new_window
from test_recovery_poses_worker import crashed_session_with_poses, hold_pose_reads

pytestmark = pytest.mark.gui


def answer_in_turn(labels: list, seen: list):
    """Click, in each modal message box as it is shown, the next button of ``labels``; texts into ``seen``."""

    def look():
        box = QtWidgets.QApplication.activeModalWidget()
        if isinstance(box, QtWidgets.QMessageBox) and box.isVisible() and len(seen) < len(labels):
            seen.append(box.text())
            next(b for b in box.buttons() if b.text().replace("&", "") == labels[len(seen) - 1]).click()

    timer = QtCore.QTimer()
    timer.timeout.connect(look)
    timer.start(30)
    return timer


def _edit_while_reading(qapp, qtbot, tmp_path, monkeypatch, answers):
    """A crashed session with poses; a second window on grids of its own says Yes to restoring it,
    and while the poses are read (held) a marker is added there with two real clicks."""
    state_dir = tmp_path / "state"
    scene, first, made = crashed_session_with_poses(tmp_path, state_dir, qtbot)
    for name, mesh in (("grid-src.obj", sym_grid(8, 6)), ("grid-tgt.obj", sym_grid(10, 4, scale=1.5))):
        write_obj(tmp_path / name, mesh.vertices, mesh.faces)
    gate, reads = hold_pose_reads(monkeypatch)
    second = new_window(state_dir)
    second.resize(1400, 820)
    second.show()
    second.load_source(tmp_path / "grid-src.obj")
    second.load_target(tmp_path / "grid-tgt.obj")
    for view in second.views.values():
        view.plotter.view_xy()
    settle()
    seen: list = []
    clicker = answer_in_turn(answers, seen)
    try:
        assert second.offer_recovery(wait=False) is None
        qtbot.waitUntil(lambda: bool(reads), timeout=20000)               # Yes clicked: the poses are read
        assert "It replaces the source grid-src and the target grid-tgt loaded now" in seen[0]
        st = second.state
        grids = (st.source, st.target)
        left, right = second.left, second.right
        click(qtbot, left, pixel(left, gidx(2, 2, 6)))                     # the user goes on meanwhile
        click(qtbot, right, pixel(right, gidx(3, 1, 4)))
        mine = [(m.source, m.target, m.name) for m in st.markers]
        assert mine == [(gidx(2, 2, 6), gidx(3, 1, 4), "")] and st.poses is None
        gate.set()
        qtbot.waitUntil(lambda: second._recovered is not None, timeout=20000)
    finally:
        gate.set()
        clicker.stop()
    return first, second, made, mine, grids, seen, scene


QUESTION = ("While the autosaved poses were read, you edited the markers. Restoring the autosaved session now "
            "replaces those edits with the autosaved work (Undo brings them back).\n\nRestore it anyway? No keeps "
            "your edits, and the autosave, which is offered again at the next start.")


def test_no_keeps_the_markers_edited_while_the_poses_were_read_and_the_autosave(qapp, qtbot, tmp_path,
                                                                                 monkeypatch):
    first, second, made, mine, grids, seen, _ = _edit_while_reading(qapp, qtbot, tmp_path, monkeypatch,
                                                                    ["Yes", "No"])
    crashed = first.autosave.path
    try:
        st = second.state
        assert seen[1:] == [QUESTION]
        assert second._recovered is False
        assert (st.source, st.target) == grids and st.poses is None
        assert [(m.source, m.target, m.name) for m in st.markers] == mine
        assert second.statusBar().currentMessage() == (
            "the autosaved session was not restored (you edited the markers while the autosaved poses were "
            "read); it is kept and offered again at the next start")
        assert crashed.exists() and second.errors == []
    finally:
        close(qapp, first, second)


def test_yes_restores_over_them_and_one_undo_brings_them_back(qapp, qtbot, tmp_path, monkeypatch):
    first, second, made, mine, grids, seen, scene = _edit_while_reading(qapp, qtbot, tmp_path, monkeypatch,
                                                                        ["Yes", "Yes"])
    try:
        st = second.state
        assert seen[1:] == [QUESTION] and second._recovered is True
        np.testing.assert_array_equal(st.poses.vertices, scene.poses.vertices[:4])
        assert [(m.source, m.target, m.name) for m in st.markers] == made and st.pins.vertices() == [7]
        assert second.statusBar().currentMessage() == "recovered the session: 2 markers and 1 pin"
        st.undo()                                       # one undo step: the grids and the user's marker
        assert (st.source, st.target) == grids and st.poses is None
        assert [(m.source, m.target, m.name) for m in st.markers] == mine
    finally:
        close(qapp, first, second)
