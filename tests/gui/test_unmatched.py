"""Partial maps in the viewer: the unmatched weight is a transfer setting (an undoable input, in
projects, autosaves and export manifests; the timeline's field sets it and the transfer uses it);
the "Unmatched triangles" view and the quality report give each mesh's unmatched share and regions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.transfer import UNMATCHED_WEIGHT

pytestmark = pytest.mark.gui


@pytest.fixture(scope="module")
def face():
    """The face demo (a mask driving a whole head) and its correspondence, solved once."""
    from dtviewer.core.correspondence import correspond
    from dtviewer.demos import load_demo

    scene = load_demo("face")
    return scene, correspond(scene.source, scene.target, scene.markers)


def test_transfer_settings_are_an_undoable_input_saved_in_projects(tmp_path, face):
    from dtviewer.app.project import ProjectError, read_project, restore_state, save_state
    from dtviewer.app.state import AppState, StateError
    from dtviewer.core.meshio import write_obj

    scene, _ = face
    write_obj(tmp_path / "mask.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "head.obj", scene.target.vertices, scene.target.faces)
    from dtviewer.core.meshio import load_mesh

    st = AppState()
    st.set_mesh("source", load_mesh(tmp_path / "mask.obj"))
    st.set_mesh("target", load_mesh(tmp_path / "head.obj"))
    assert st.transfer_settings.unmatched_weight == UNMATCHED_WEIGHT
    seen = []
    st.events.transfer.connect(lambda: seen.append(st.transfer_settings.unmatched_weight))
    before = st.fingerprint("transfer")
    st.set_transfer_settings(unmatched_weight=0.25)
    assert seen == [0.25] and st.dirty and st.fingerprint("transfer") != before   # the transfer is out of date
    assert st.undo() == "transfer settings" and st.transfer_settings.unmatched_weight == UNMATCHED_WEIGHT
    assert st.fingerprint("transfer") == before                                    # undo: current again
    st.redo()
    assert seen == [0.25, UNMATCHED_WEIGHT, 0.25]
    with pytest.raises(StateError, match="unmatched weight"):
        st.set_transfer_settings(unmatched_weight=-1)
    path = tmp_path / "p.dtvproj"
    save_state(path, st)
    data = json.loads(path.read_text())
    assert data["version"] == 5 and data["transfer"] == {"unmatched_weight": 0.25}
    back = AppState()
    restore_state(read_project(path), back, path)
    assert back.transfer_settings.unmatched_weight == 0.25 and not back.dirty
    # a version-4 project (before transfer settings) opens with the default
    old = dict(data, version=4)
    old.pop("transfer")
    (tmp_path / "old.dtvproj").write_text(json.dumps(old))
    restore_state(read_project(tmp_path / "old.dtvproj"), back, tmp_path / "old.dtvproj")
    assert back.transfer_settings.unmatched_weight == 0.1
    (tmp_path / "bad.dtvproj").write_text(json.dumps(dict(data, transfer={"unmatched_weight": "x"})))
    with pytest.raises(ProjectError, match="bad.dtvproj.*unmatched weight"):
        read_project(tmp_path / "bad.dtvproj")


def _wait_frame(qtbot, window, index, weight):
    pb = window.playback
    qtbot.waitUntil(lambda: pb.session is not None and pb.session.unmatched_weight == weight
                    and pb.shown == index, timeout=60000)


def test_the_timeline_field_sets_the_weight_the_transfer_uses(window, qtbot, face, dialogs, tmp_path):
    from dtviewer.core.transfer import Transfer

    scene, corr = face
    window.open_demo("face")
    window.state.set_correspondence(corr)
    # the face demo goes to rig mode once solved: let the rig build, then leave rig mode, so the
    # target view shows the full transfer
    qtbot.waitUntil(lambda: window.state.rig is not None, timeout=120000)
    window.set_pose(3)
    qtbot.waitUntil(lambda: getattr(window.playback.session, "solver", None) is not None, timeout=60000)
    assert window.playback.session.solver.unmatched_weight == UNMATCHED_WEIGHT      # the rig's solve too
    window.state.set_rig(None)
    QtWidgets.QApplication.processEvents()
    field = window.timeline.unmatched
    assert field.value() == UNMATCHED_WEIGHT
    window.set_pose(5)                                   # the jaw open
    _wait_frame(qtbot, window, 5, UNMATCHED_WEIGHT)
    P = scene.poses.vertices[5]
    expect = Transfer(scene.target, corr.pairs, source=scene.source).pose(P)
    np.testing.assert_allclose(np.asarray(window.right.poly.points), expect, rtol=0, atol=1e-9)
    builds = window.playback.builds
    # type 0 into the field, as a user does: the transfer refactorizes once with no identity rows
    field.selectAll()
    qtbot.keyClicks(field, "0")
    qtbot.keyClick(field, Qt.Key.Key_Return)
    assert window.state.transfer_settings.unmatched_weight == 0.0
    _wait_frame(qtbot, window, 5, 0.0)
    assert window.playback.builds == builds + 1
    before = Transfer(scene.target, corr.pairs, source=scene.source, unmatched_weight=0.0).pose(P)
    np.testing.assert_allclose(np.asarray(window.right.poly.points), before, rtol=0, atol=1e-9)
    # undo (Ctrl+Z): back to the default, the kept factorization shows again without a new one
    window.act["undo"].trigger()
    assert window.state.transfer_settings.unmatched_weight == UNMATCHED_WEIGHT == field.value()
    _wait_frame(qtbot, window, 5, UNMATCHED_WEIGHT)
    assert window.playback.builds == builds + 1
    np.testing.assert_allclose(np.asarray(window.right.poly.points), expect, rtol=0, atol=1e-9)
    # one step up with the arrow key, then export: the manifest stores the weight
    field.setFocus()
    qtbot.keyClick(field, Qt.Key.Key_Up)
    w = UNMATCHED_WEIGHT + field.singleStep()
    assert window.state.transfer_settings.unmatched_weight == pytest.approx(w)
    d = window.export_dialog()
    try:
        d.format.setCurrentText("npz")
        d.first.setValue(5)
        d.last.setValue(6)
        d.folder.setText(str(tmp_path / "out"))
        d.extras.setChecked(False)
        d.export_button.click()
        d.wait()
        assert d.outcome == "done", d.status.text()
    finally:
        d.close()
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert man["unmatched_weight"] == pytest.approx(w) and 0.6 < man["target_unmatched"] < 0.8
    with np.load(tmp_path / "out" / "sequence.npz") as z:
        got = z["vertices"][1]                           # frames 5..6 (1-based): poses 4 and 5
    ref = Transfer(scene.target, corr.pairs, source=scene.source, unmatched_weight=w).pose(scene.poses.vertices[5])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    window.state.set_transfer_settings(unmatched_weight=UNMATCHED_WEIGHT)


def test_the_unmatched_view_gives_the_partial_map_figures(window, qtbot, face):
    scene, corr = face
    window.open_demo("face")
    window.state.set_correspondence(corr)
    QtWidgets.QApplication.processEvents()
    panel = window.corr_panel
    window.docks["Correspondence"].raise_()
    button = panel.mode_buttons["unmatched"]
    panel.parentWidget() and QtWidgets.QApplication.processEvents()
    qtbot.waitUntil(button.isVisible, timeout=5000)
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton, pos=button.rect().center())
    assert window.state.view.color_mode == "unmatched"
    share = corr.report["target_unmatched"]
    line = window.statusBar().currentMessage()
    assert f"target {share:.1%} of the triangles" in line and "region: -z" in line, line
    assert f"keep their shape (unmatched weight {UNMATCHED_WEIGHT:g})" in line
    assert panel.unmatched_labels["source"].text() == "none"
    assert panel.unmatched_labels["target"].text().startswith(f"{share:.1%} of the triangles")
    # the magenta faces are exactly the unmatched target triangles
    from dtviewer.app.colors import UNMATCHED
    from dtviewer.core.transfer import unmatched_triangles

    rgb = np.asarray(window.right.poly.cell_data["rgb"], np.float64) / 255.0
    magenta = np.flatnonzero(np.all(np.abs(rgb - UNMATCHED) < 0.01, axis=1))
    np.testing.assert_array_equal(magenta, unmatched_triangles(scene.target.vertices, scene.target.faces,
                                                               corr.pairs))
    # weight 0: the line says they get no equation
    window.state.set_transfer_settings(unmatched_weight=0.0)
    assert "they get no equation (unmatched weight 0)" in window.statusBar().currentMessage()
    window.state.set_transfer_settings(unmatched_weight=UNMATCHED_WEIGHT)
    window.state.set_view(color_mode="plain")
