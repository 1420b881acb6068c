"""A project reopened without one of its files -- its correspondence or its rig moved away or
damaged -- says so in a dialog naming the file and what to do (put it back and open the project
again, or compute it again), as a project whose mesh changed does; the status bar alone was easy
to miss, and the user then took the map (or rig mode) for there."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def answer_boxes(seen: list):
    """Record (title, text) of each modal message box as it is shown and press its OK: a real box."""

    def look():
        box = QtWidgets.QApplication.activeModalWidget()
        if isinstance(box, QtWidgets.QMessageBox) and box.isVisible():
            seen.append((box.windowTitle(), box.text()))
            box.button(QtWidgets.QMessageBox.StandardButton.Ok).click()

    timer = QtCore.QTimer()
    timer.timeout.connect(look)
    timer.start(30)
    return timer


def saved_project(window, demo, tmp_path, rig: bool):
    """The creature demo's meshes from files, its markers and correspondence (and a rig of two
    bumps on the camel), saved as a project: the correspondence and the rig beside it."""
    from dtviewer.core.subspace import TargetBasis

    st = demo_from_files(window, demo, tmp_path)
    if rig:
        basis = np.zeros((2,) + st.target.vertices.shape)
        basis[0, :, 1] = 0.01
        basis[1, :10, 0] = 0.02
        made = TargetBasis(st.target.vertices.copy(), basis, ["up", "ten"])
        made.save(tmp_path / "bumps.npz")
        st.set_rig(made, {"path": str(tmp_path / "bumps.npz")})
    window.save_project(tmp_path / "p.dtvproj")
    assert (tmp_path / "p.corr.npz").exists() and not st.dirty


def reopen(window, path, monkeypatch):
    """File > Open project (the file dialog answering ``path``), a real message box answered OK."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.interactive = True
    seen: list = []
    timer = answer_boxes(seen)
    try:
        window.act["open_project"].trigger()
        QtWidgets.QApplication.processEvents()
    finally:
        timer.stop()
    return seen


def test_a_missing_correspondence_is_said_in_a_dialog_naming_it(window, demo, tmp_path, monkeypatch):
    saved_project(window, demo, tmp_path, rig=False)
    (tmp_path / "p.corr.npz").rename(tmp_path / "elsewhere.npz")     # moved away
    seen = reopen(window, tmp_path / "p.dtvproj", monkeypatch)
    st = window.state
    assert st.status("correspondence") == "none" and len(st.markers) == len(demo[0].markers)
    assert seen == [("Not loaded", f"the project's correspondence {tmp_path / 'p.corr.npz'} is missing, so the "
                     "project opened without it (the markers are loaded): put the file back there and open "
                     "the project again, or press Solve (Ctrl+R) to compute it again")]
    assert seen[0][1] in window.statusBar().currentMessage()
    # back in place: the project opens with it, and says nothing
    (tmp_path / "elsewhere.npz").rename(tmp_path / "p.corr.npz")
    seen = reopen(window, tmp_path / "p.dtvproj", monkeypatch)
    assert seen == [] and st.status("correspondence") == "current"
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)


def test_a_damaged_correspondence_and_a_missing_rig_are_said_in_one_dialog(window, demo, tmp_path, monkeypatch):
    saved_project(window, demo, tmp_path, rig=True)
    (tmp_path / "p.corr.npz").write_bytes(b"not a zip archive")
    (tmp_path / "bumps.npz").unlink()
    seen = reopen(window, tmp_path / "p.dtvproj", monkeypatch)
    st = window.state
    assert st.status("correspondence") == "none" and st.rig is None
    assert len(seen) == 1 and seen[0][0] == "Not loaded"
    damaged, rig = seen[0][1].split("\n")
    assert damaged.startswith(f"the project's correspondence {tmp_path / 'p.corr.npz'} could not be loaded, so "
                              "the project opened without it: ")
    assert damaged.endswith("; press Solve (Ctrl+R) to compute it again")
    assert rig == (f"the project's rig {tmp_path / 'bumps.npz'} is missing, so the project opened without "
                   "rig mode: put the file back there and open the project again, or load or build the rig "
                   "again (File > Load target rig, File > Build target rig)")
