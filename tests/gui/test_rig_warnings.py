"""The rig solve's warnings -- a badly conditioned K x K system, weights beyond +-10 -- are shown in
the Rig dock, as the command line prints them (with the dock's options as the fixes), and greyed as
out of date once the rig results they are about are (another solve option), until the new results'
replace them.  They went to the viewer's stderr only."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from dtviewer.core.meshio import Mesh, PoseSequence
from dtviewer.core.subspace import RigWarning, SubspaceTransfer, TargetBasis, load_target_basis
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.gui

TRUTH = np.array([[0.5, 0.0, 0.0, 0.0], [1.5, 0.2, 0.0, 0.0], [-0.5, 0.0, 1.0, 0.0], [0.3, 0.3, 0.3, 0.3]])
NAMES = ["a", "b", "c", "d", "a_copy"]
POSES = ["w05", "w15", "wneg", "wall", "twist"]


def _bump(V, centre, radius, offset):
    w = np.exp(-np.sum((V - centre) ** 2, axis=1) / radius ** 2)[:, None]
    return w * np.asarray(offset, float)


class Identity:
    """The identity triangle map of a mesh onto itself, made for the current inputs (no hashes)."""

    def __init__(self, mesh):
        self.pairs = np.stack([np.arange(mesh.n_faces)] * 2, axis=1)
        self.deformed = mesh.vertices.copy()
        self.report = {"pairs": mesh.n_faces, "source_coverage": 1.0, "target_coverage": 1.0,
                       "p95_distance_pct": 0.0, "flipped": 0, "source_unmatched": 0.0, "target_unmatched": 0.0,
                       "source_unmatched_regions": [], "target_unmatched_regions": []}


@pytest.fixture(scope="module")
def dup_rig(tmp_path_factory):
    """A cylinder, a rig of four bumps and a near copy of the first (badly conditioned) saved as an
    .npz, and five poses: four the rig expresses, a twist it cannot (huge opposing weights)."""
    V, F = cylinder(16, 10)
    B = np.stack([_bump(V, V[i], 0.45, off) for i, off in
                  ((20, [0.0, 0.2, 0.1]), (75, [0.1, -0.15, 0.0]), (130, [0.0, 0.1, -0.2]), (150, [-0.1, 0.0, 0.15]))])
    copy = B[0] + 1e-7 * np.random.default_rng(1).standard_normal(B[0].shape)
    poses = np.concatenate([V[None] + np.tensordot(TRUTH, B, 1), bend_twist(V, 0.0, 0.5)[None]])
    path = tmp_path_factory.mktemp("rig-warnings") / "dup.npz"
    TargetBasis(V, np.concatenate([B, copy[None]]), NAMES).save(path)
    return Mesh(V, F, "cyl"), poses, path


def _core_warnings(mesh, poses, path):
    """What the core warns, for the same solve the timeline makes (the command line's texts)."""
    rig = load_target_basis(path, mesh)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        T = SubspaceTransfer(mesh, rig, Identity(mesh).pairs, source=mesh)
    cond = [str(w.message) for w in caught if issubclass(w.category, RigWarning)]
    W = T.weights_many(poses)
    return cond, T.exploded(W, POSES), W


def _ready(qtbot, window, settings):
    def ready():
        s = window.rig_panel.rig_session()
        res = window.state.result("rig")
        return s is not None and s.settings == settings and res is not None and res.value is s \
            and np.isfinite(s.weights).all()

    qtbot.waitUntil(ready, timeout=60000)
    QTest.qWait(window.rig_panel._sync_timer.interval() + 50)      # the curves' and warnings' redraw
    return window.rig_panel.rig_session()


def test_the_rig_s_conditioning_and_weight_warnings_are_shown_and_go_out_of_date(window, qtbot, dialogs, dup_rig):
    mesh, poses, path = dup_rig
    cond, exploded, W = _core_warnings(mesh, poses, path)
    assert len(cond) == 1 and "badly conditioned" in cond[0] and exploded is not None
    assert np.abs(W).max() > 10
    st, panel = window.state, window.rig_panel
    st.clear()
    st.set_mesh("source", mesh)
    st.set_mesh("target", mesh)
    st.set_poses(PoseSequence(poses, POSES, [None] * len(POSES)), [])
    st.set_correspondence(Identity(mesh))
    window.load_rig(path)
    s = _ready(qtbot, window, st.rig_settings)
    np.testing.assert_allclose(s.weights, W, rtol=0, atol=1e-6 * np.abs(W).max())
    said = [
        "warning: " + cond[0].replace("pass --bounded or --tikhonov 1e-6", "tick 'bounded [0, 1]' or set Tikhonov "
                                      "to 1e-6"),
        "warning: " + exploded.replace("pass --bounded (weights in [0, 1]) or --tikhonov 1e-6",
                                       "tick 'bounded [0, 1]' (weights in [0, 1]) or set Tikhonov to 1e-6")]
    assert "--" not in "".join(said)
    assert panel.warning.isVisible() and panel.warning.text() == "\n".join(said)
    assert panel.warning.toolTip() == panel.warning.text()
    # the fix it names, clicked: the warnings are about the unbounded results, out of date now ...
    QTest.mouseClick(panel.bounded, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(8, panel.bounded.height() // 2))
    assert st.rig_settings.bounded is True and st.status("rig") == "stale"
    assert panel.warning.text() == "\n".join(f"out of date (the rig's solve options changed; solved again): {t}"
                                             for t in said)
    assert panel.warning.isVisible()
    # ... until the bounded results are there, which warn of nothing
    b = _ready(qtbot, window, st.rig_settings)
    assert b.weights.min() >= 0 and b.weights.max() <= 1
    assert not panel.warning.isVisible() and panel.warning.text() == ""
    # undo: the unbounded results are current again, and so are their warnings
    window.activateWindow()                         # Ctrl+Z goes to the active window
    qtbot.waitUntil(window.isActiveWindow, timeout=5000)
    QTest.keyClick(window, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier)
    QtWidgets.QApplication.processEvents()
    assert st.rig_settings.bounded is False
    assert _ready(qtbot, window, st.rig_settings) is s
    assert panel.warning.isVisible() and panel.warning.text() == "\n".join(said)
    assert window.errors == []
