"""Rig mode and cuts (a slit modelled with coincident vertices, closed lips): a rig built from a
source rig with 'Keep cuts open' ticked opens the target's slit as the source's shapes do, a rig
built without keeps it shut and the timeline says so; ticking the box makes the rig session out of
date (a new one is built, never the old one reused) and the rig panel says the built rig needs
building again; the build's setting is kept in the project."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6.QtCore import Qt

from dtviewer.core.subspace import RIG_JOINED
from test_rig_mode import export_obj
from test_subspace_cuts import WEIGHTS, slit_rig

pytestmark = [pytest.mark.gui, pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")]


@pytest.fixture
def lips(window, tmp_path):
    from dtviewer.core.correspondence import Correspondence, markers_hash, mesh_hash
    from dtviewer.core.meshio import PoseSequence, load_mesh, write_obj
    from dtviewer.core.transfer import identity_mapping

    V, F, originals, copies, rig, P = slit_rig()
    for name in ("face", "face-target"):          # files, so that a project can name them
        write_obj(tmp_path / f"{name}.obj", V, F)
    source, target = load_mesh(tmp_path / "face.obj"), load_mesh(tmp_path / "face-target.obj")
    V, F, originals, copies, rig, P = slit_rig(source.vertices)    # on the vertices as read back
    assert np.array_equal(target.vertices, V) and np.array_equal(target.faces, F)
    rig.save(tmp_path / "source-rig.npz")
    st = window.state
    st.clear()
    st.set_mesh("source", source)
    st.set_mesh("target", target)
    st.set_poses(PoseSequence(P, ["say", "hum", "shout"], [None] * 3))
    st.set_correspondence(Correspondence(
        pairs=identity_mapping(len(F)), deformed=V, params={}, source_hash=mesh_hash(source.vertices, source.faces),
        target_hash=mesh_hash(target.vertices, target.faces), markers_hash=markers_hash(np.zeros((0, 2), np.int64))))
    return tmp_path, originals, copies, P


def _built(qtbot, window, path, origin):
    # the origin also records the correspondence the build went through (the current one)
    origin = {**origin, "correspondence_fingerprint": window.state.rig_correspondence()}
    window.build_rig(path)
    qtbot.waitUntil(lambda: not window.rig_panel.building and window.state.rig_origin == origin, timeout=60000)


def _session(qtbot, window, keep_cuts, index=0):
    """The rig session of the current rig and transfer settings, with frame ``index`` drawn."""
    pb = window.playback

    def ready():
        s = window.rig_panel.rig_session()
        return (s is not None and s.free.transfer.keep_cuts == keep_cuts and pb.shown == index
                and window.timeline.info.text().startswith("factorized"))

    qtbot.waitUntil(ready, timeout=60000)
    return window.rig_panel.rig_session()


def test_keep_cuts_builds_a_rig_that_opens_the_lips_and_a_stale_rig_session_is_never_reused(
        window, qtbot, lips, dialogs):
    from dtviewer.app.project import read_project, restore_state, save_state
    from dtviewer.app.state import AppState
    from dtviewer.core.meshio import bbox_diagonal

    root, originals, copies, P = lips
    st, info, panel = window.state, window.timeline.info, window.rig_panel
    source_rig = str(root / "source-rig.npz")
    # the default: the build joins the target's lips, every built shape keeps the slit shut
    _built(qtbot, window, source_rig, {"built_from": source_rig})
    window.set_pose(0)
    joined = _session(qtbot, window, False)
    shown = np.asarray(window.right.poly.points, np.float64)
    assert np.array_equal(shown[copies], shown[originals])
    assert np.array_equal(st.rig.basis[:, copies], st.rig.basis[:, originals])
    tip = info.toolTip()
    assert f"source vertices {originals[0]}, {copies[0]} share one position" in tip and "in pose 1 (say)" in tip
    assert f"{RIG_JOINED}; build the rig with 'Keep cuts open' ticked, or load one whose blendshapes open them, " \
           "if they must open too" in tip and "warning:" in info.text()
    assert "out of date" not in panel.info.text()
    # a real click on 'Keep cuts open': the rig session is out of date and a new one is built (its
    # free transfer keeps the cuts apart); the built rig still joins them, and both panels say so
    box = window.timeline.cuts_box
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=box.rect().center())
    assert st.transfer_settings.keep_cuts and st.result("rig") is None
    kept_free = _session(qtbot, window, True)
    assert kept_free is not joined and st.result("rig").value is kept_free
    assert RIG_JOINED in info.toolTip()
    assert "out of date (built with keep cuts open off (now on)): Build again" in panel.info.text()
    # built again: the rig opens the slit, the weights reproduce the slit-opening pose
    _built(qtbot, window, source_rig, {"built_from": source_rig, "keep_cuts": True})
    opened = _session(qtbot, window, True)
    assert opened is not kept_free
    shown = np.asarray(window.right.poly.points, np.float64)
    assert np.abs(shown - P[0]).max() <= 1e-9 * bbox_diagonal(P[0])
    assert np.abs(opened.weights[0] - WEIGHTS[0]).max() <= 1e-9
    assert info.toolTip() == "" and "warning" not in info.text() and "out of date" not in panel.info.text()
    # the project keeps how the rig was built
    path = root / "p.dtvproj"
    save_state(path, st)
    assert json.loads(path.read_text())["rig"]["keep_cuts"] is True
    back = AppState()
    restore_state(read_project(path), back, path)
    assert back.rig_origin["keep_cuts"] is True and back.transfer_settings.keep_cuts
    np.testing.assert_array_equal(back.rig.basis, st.rig.basis)
    # undo twice (the build, then the box): the first rig session is current again, not rebuilt
    window.act["undo"].trigger()
    window.act["undo"].trigger()
    assert not st.transfer_settings.keep_cuts and st.rig_origin == {"built_from": source_rig, "correspondence_fingerprint":
                                                                 AppState.built_through(st.correspondence)}
    assert st.result("rig").value is joined
    qtbot.waitUntil(lambda: window.rig_panel.rig_session() is joined, timeout=30000)


def test_a_rig_that_opens_the_lips_with_cuts_joined_warns_of_the_free_transfer(window, qtbot, lips, dialogs):
    root, originals, copies, P = lips
    window.load_rig(root / "source-rig.npz")          # its shapes open the slit
    window.set_pose(0)
    s = _session(qtbot, window, False)
    shown = np.asarray(window.right.poly.points, np.float64)
    assert np.abs(s.weights[0] - WEIGHTS[0]).max() <= 1e-9 and not np.array_equal(shown[copies], shown[originals])
    tip = window.timeline.info.toolTip()
    assert "the free transfer (the ghost and the rig fit error) joins the target's cuts; tick 'Keep cuts open' " \
           "if they must open too" in tip and RIG_JOINED not in tip


def test_the_rig_export_s_manifest_says_whether_the_rig_was_built_with_the_cuts_apart(
        window, qtbot, lips, dialogs):
    """As the command line's (``--source-basis --keep-cuts``): ``keep_cuts`` is how the exported
    rig was built, true after a build with 'Keep cuts open' ticked, false after one without."""
    root, originals, copies, P = lips
    st = window.state
    source_rig = str(root / "source-rig.npz")
    for keep in (False, True):
        st.set_transfer_settings(keep_cuts=keep)
        _built(qtbot, window, source_rig, {"built_from": source_rig, **({"keep_cuts": True} if keep else {})})
        window.set_pose(0)
        _session(qtbot, window, keep)
        dialog = window.export_dialog()
        assert dialog.rig_mode.isChecked()
        out = root / f"export-{keep}"
        export_obj(dialog, out)
        m = json.loads((out / "manifest.json").read_text())
        assert m["mode"] == "subspace" and m["rig_built"] is True and m["keep_cuts"] is keep
        dialog.close()
