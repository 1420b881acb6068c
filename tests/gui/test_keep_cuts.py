"""The timeline's "Keep cuts open" box: an undoable transfer setting (saved in projects) that solves
the target with its coincident vertices apart, so a slit (closed lips) opens as the pose opens it;
while it is off and a source cut opens in a pose, the timeline says so."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6.QtCore import Qt

from test_transfer_cuts import opened, slit_grid

pytestmark = [pytest.mark.gui, pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")]


def _wait_frame(qtbot, window, index, keep_cuts):
    pb = window.playback
    qtbot.waitUntil(lambda: pb.session is not None and getattr(pb.session, "transfer", None) is not None
                    and pb.session.transfer.keep_cuts == keep_cuts and pb.shown == index, timeout=60000)


def test_the_keep_cuts_box_opens_the_slit_and_is_undoable(window, qtbot, tmp_path):
    from dtviewer.app.project import read_project, restore_state, save_state
    from dtviewer.app.state import AppState
    from dtviewer.core.correspondence import Correspondence, markers_hash, mesh_hash
    from dtviewer.core.meshio import PoseSequence, bbox_diagonal, load_mesh, write_obj
    from dtviewer.core.transfer import identity_mapping

    V, F, originals, copies = slit_grid()
    # the meshes as files (a project refers to its meshes by file: one without is not saved)
    write_obj(tmp_path / "face.obj", V, F)
    write_obj(tmp_path / "face-target.obj", V, F)
    source, target = load_mesh(tmp_path / "face.obj"), load_mesh(tmp_path / "face-target.obj")
    V, F = source.vertices, source.faces
    P = np.stack([V.copy(), opened(V, copies)])
    st = window.state
    st.clear()
    st.set_mesh("source", source)
    st.set_mesh("target", target)
    st.set_poses(PoseSequence(P, ["still", "open"], [None, None]))
    st.set_correspondence(Correspondence(
        pairs=identity_mapping(len(F)), deformed=V, params={}, source_hash=mesh_hash(V, F),
        target_hash=mesh_hash(V, F), markers_hash=markers_hash(np.zeros((0, 2), np.int64))))
    box = window.timeline.cuts_box
    assert not box.isChecked() and not st.transfer_settings.keep_cuts
    window.set_pose(1)
    _wait_frame(qtbot, window, 1, False)
    shown = np.asarray(window.right.poly.points, np.float64)
    assert np.array_equal(shown[copies], shown[originals])                 # joined: the slit is shut
    info = window.timeline.info
    assert f"source vertices {originals[0]}, {copies[0]} share one position" in info.toolTip()
    assert "in pose 2 (open)" in info.toolTip() and "tick 'Keep cuts open' if they must open too" in info.toolTip()
    assert "warning:" in info.text()
    # the warning goes with the session: without a correspondence neither the line nor its tooltip says it
    corr = st.correspondence
    st.set_correspondence(None)
    assert info.toolTip() == "" and "warning" not in info.text()
    st.set_correspondence(corr)
    _wait_frame(qtbot, window, 1, False)
    assert "warning:" in info.text() and "in pose 2 (open)" in info.toolTip()
    # a real click on the box: the transfer refactorizes without joining, and the slit opens as in the pose
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=box.rect().center())
    assert box.isChecked() and st.transfer_settings.keep_cuts and st.dirty
    _wait_frame(qtbot, window, 1, True)
    shown = np.asarray(window.right.poly.points, np.float64)
    assert np.abs(shown - P[1]).max() <= 1e-9 * bbox_diagonal(P[1])
    assert info.toolTip() == "" and "warning" not in info.text()
    path = tmp_path / "p.dtvproj"
    save_state(path, st)
    assert json.loads(path.read_text())["transfer"] == {"unmatched_weight": st.transfer_settings.unmatched_weight,
                                                        "keep_cuts": True}
    back = AppState()
    restore_state(read_project(path), back, path)
    assert back.transfer_settings.keep_cuts
    # undo (Ctrl+Z's action): joined again, the box follows the model
    assert window.act["undo"].isEnabled()
    window.act["undo"].trigger()
    assert not st.transfer_settings.keep_cuts and not box.isChecked()
    _wait_frame(qtbot, window, 1, False)
    shown = np.asarray(window.right.poly.points, np.float64)
    assert np.array_equal(shown[copies], shown[originals])
