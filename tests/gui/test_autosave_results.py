"""Crash recovery brings back the correspondence and the rig the session showed, from their files
(a project's own ``<name>.corr.npz``, a loaded rig), with the rig's solve options, and the question
says so; one that has no file (solved or built and never saved) is named as not restored.  They
were not in the autosave: a recovered project opened without its correspondence and rig, nothing
said so, and the next Ctrl+S wrote the project without them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets

from hosts import press
from test_recovery_changed import write_meshes

pytestmark = pytest.mark.gui


def bumps(target, k: int, scale: float):
    from dtviewer.core.subspace import TargetBasis

    basis = np.zeros((k,) + target.vertices.shape)
    for j in range(k):
        basis[j, j::k, j % 3] = scale * (j + 1)
    return TargetBasis(target.vertices.copy(), basis, [f"b{j}" for j in range(k)])


def close(qapp, *windows):
    """Shut the windows down and delete them at once: a main window left for later would make the
    next modules' shortcuts (Ctrl+S) ambiguous."""
    from PySide6 import QtCore

    for w in windows:
        w._autosave_timer.stop()
        w.shutdown()
        w.close()
        w.deleteLater()
    qapp.sendPostedEvents(None, QtCore.QEvent.Type.DeferredDelete)
    qapp.processEvents()


def shown_window(state_dir, qapp):
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=state_dir)
    win.ask_on_close = False
    win.resize(1366, 740)
    win.show()
    qapp.processEvents()
    return win


def crashed(folder, qapp, qtbot, demo, saved: bool):
    """A window with the creature's meshes (from files), its markers and correspondence and a rig
    with bounded weights and Tikhonov 1e-3; ``saved``: saved as ``p.dtvproj`` (its own
    ``p.corr.npz``) with the rig loaded from ``rig.npz``, else the correspondence only solved and the
    rig only built.  Then a marker renamed, autosaved, and the window "crashed" (never shut down)."""
    scene, corr = demo
    win = shown_window(folder / "state", qapp)
    win.load_source(folder / "src.obj")
    win.load_target(folder / "tgt.obj")
    st = win.state
    st.set_markers(scene.markers)
    st.set_correspondence(corr)
    rig = bumps(st.target, 3, 0.01)
    if saved:
        rig.save(folder / "rig.npz")
        win.load_rig(folder / "rig.npz")
    else:
        st.set_rig(rig, {"built_from": str(folder / "source-rig.npz")})
    st.set_rig_settings(bounded=True, tikhonov=1e-3)
    if saved:
        win.save_project(folder / "p.dtvproj")
    st.rename_marker(st.markers[0].id, "renamed")
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    win._autosave_timer.stop()
    return win, corr, rig


def test_a_recovered_project_keeps_its_correspondence_and_rig_and_saves_them(qapp, qtbot, tmp_path, dialogs, demo):
    write_meshes(tmp_path)
    first, corr, rig = crashed(tmp_path, qapp, qtbot, demo, saved=True)
    record = json.loads(first.autosave.path.read_text())
    assert record["correspondence"] == {"path": str(tmp_path / "p.corr.npz")}
    assert record["rig"]["path"] == str(tmp_path / "rig.npz")
    second = shown_window(tmp_path / "state", qapp)
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        asked = dialogs.questions[-1].split("\n\n")
        assert asked[-2] == ("It restores its correspondence (p.corr.npz) and its rig (rig.npz: edge objective, "
                             "bounded [0, 1], Tikhonov 0.001).")
        st = second.state
        assert st.markers[0].name == "renamed" and st.project_path == tmp_path / "p.dtvproj"
        assert st.status("correspondence") == "current"
        assert np.array_equal(st.correspondence.pairs, corr.pairs)
        assert np.array_equal(st.correspondence.deformed, corr.deformed)
        assert st.rig is not None and np.array_equal(st.rig.basis, rig.basis) and st.rig.names == rig.names
        assert (st.rig_settings.objective, st.rig_settings.bounded, st.rig_settings.tikhonov) == ("edge", True, 1e-3)
        assert second.docks["Rig"].isVisible()
        close(qapp, first)
        press(second, "Ctrl+S")
        saved = json.loads((tmp_path / "p.dtvproj").read_text())
        assert saved["correspondence"] == "p.corr.npz" and saved["markers"][0]["name"] == "renamed"
        assert saved["rig"]["path"] == "rig.npz"
        assert saved["rig"]["settings"] == {"objective": "edge", "bounded": True, "tikhonov": 1e-3}
    finally:
        close(qapp, second)


def test_a_correspondence_and_rig_never_saved_are_named_as_not_restored(qapp, qtbot, tmp_path, dialogs, demo):
    write_meshes(tmp_path)
    first, _, _ = crashed(tmp_path, qapp, qtbot, demo, saved=False)
    second = shown_window(tmp_path / "state", qapp)
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        asked = dialogs.questions[-1].split("\n\n")
        assert asked[-2] == ("Not restored: the correspondence solved in that session was never saved to a file: "
                             "press Solve (Ctrl+R) again after the restore; the rig built in that session was never "
                             "saved to a file: load or build it again (File > Load target rig, File > Build target "
                             "rig).")
        st = second.state
        assert st.markers[0].name == "renamed"
        assert st.status("correspondence") == "none" and st.rig is None
    finally:
        close(qapp, first, second)
