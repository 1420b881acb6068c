"""The face demo's automatic rig build is started again once the inputs settle after a build was
stopped as stale: the user edits a marker while the rig is being built (the build is stopped, its
rig never used), the Rig dock says the rig is built again once the correspondence is current, and
Undo (or Solve again) makes it so: the rig is built and driven, with no file to look for.  A rig the
user loads meanwhile, or another source, ends the automatic build."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from test_rig_mode import _rig_session, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def hold_first_build(monkeypatch):
    """The first rig build waits for the returned event before its first step; later ones run."""
    from dtviewer.core import subspace

    gate, calls = threading.Event(), []
    real = subspace.build_target_rig_iter

    def held(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            gate.wait(30)
        return (yield from real(*args, **kwargs))

    monkeypatch.setattr(subspace, "build_target_rig_iter", held)
    return gate, calls


def activate(qtbot, w):
    w.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is w, timeout=5000)


def test_a_demo_rig_build_stopped_as_stale_is_started_again_once_the_inputs_settle(window, qtbot, face,  # noqa: F811
                                                                                  dialogs, monkeypatch):
    gate, calls = hold_first_build(monkeypatch)
    panel, st = window.rig_panel, window.state
    try:
        window.open_demo("face")
        st.set_correspondence(face["corr"])               # solved: the demo's rig build starts
        qtbot.waitUntil(lambda: panel.builder.busy and calls == [1], timeout=10000)
        st.delete_markers([st.markers[-1].id])           # an edit while it builds: the build is stale
        assert not panel.building and st.rig is None
        assert panel.info.text() == ("building the rig was stopped: the correspondence changed during the build; "
                                     "it is built again from source-rig.npz once the correspondence is current "
                                     "(Solve again, or undo the edit)")
    finally:
        gate.set()
    qtbot.wait(200)
    assert st.rig is None and len(calls) == 1               # the stopped build's rig is never used
    activate(qtbot, window)
    QTest.keyClick(window.right, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)     # Undo: settled
    assert st.status("correspondence") == "current"
    qtbot.waitUntil(lambda: st.rig is not None, timeout=60000)
    assert len(calls) == 2 and st.rig_origin["built_from"].endswith("source-rig.npz")
    np.testing.assert_allclose(st.rig.basis, face["rig"].basis, rtol=0, atol=1e-9)
    s = _rig_session(qtbot, window)
    assert s.rig is st.rig and panel.demo_rig is None      # done: nothing is built automatically any more
    assert dialogs.warnings == []


def test_a_loaded_rig_or_another_source_ends_the_demo_build(window, qtbot, face, dialogs, monkeypatch):  # noqa: F811
    gate, calls = hold_first_build(monkeypatch)
    panel, st = window.rig_panel, window.state
    try:
        window.open_demo("face")
        st.set_correspondence(face["corr"])
        qtbot.waitUntil(lambda: panel.builder.busy, timeout=10000)
        window.load_rig(face["rig_path"])                 # the user's own rig: the build is stopped
        assert not panel.building and panel.demo_rig is None and st.rig.path == face["rig_path"]
    finally:
        gate.set()
    st.set_rig(None)
    st.set_correspondence(face["corr"])
    qtbot.wait(200)
    assert len(calls) == 1 and st.rig is None              # not built again: the user chose a rig
    # another source (the demo's source moved) solved: the demo's source rig does not fit it, no build
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.meshio import Mesh

    window.open_demo("face")
    moved = Mesh(st.source.vertices + np.array([1.0, 0.0, 0.0]), st.source.faces, name="moved")
    st.set_mesh("source", moved)
    st.set_correspondence(correspond(moved, st.target, face["scene"].markers))
    assert st.status("correspondence") == "current"
    qtbot.wait(200)
    assert len(calls) == 1 and st.rig is None and panel.demo_rig is None and dialogs.warnings == []


def test_a_cancelled_demo_build_says_how_to_build_it_and_is_not_started_again(window, qtbot, face, dialogs,  # noqa: F811
                                                                              monkeypatch):
    from PySide6.QtCore import Qt as _Qt

    gate, calls = hold_first_build(monkeypatch)
    panel, st = window.rig_panel, window.state
    try:
        window.open_demo("face")
        st.set_correspondence(face["corr"])
        # the build is under way (its generator made, held): a cancel before that ends the job
        # before it calls the build at all
        qtbot.waitUntil(lambda: calls == [1] and panel.cancel_button.isVisible(), timeout=10000)
        qtbot.mouseClick(panel.cancel_button, _Qt.MouseButton.LeftButton)
    finally:
        gate.set()
    qtbot.waitUntil(lambda: not panel.building, timeout=30000)
    path = panel.demo_source.path.with_name("source-rig.npz")
    assert panel.info.text() == f"building the rig was cancelled; Build from source rig... with {path} builds it"
    st.delete_markers([st.markers[-1].id])
    st.undo()                                           # the correspondence is current again
    qtbot.wait(200)
    assert len(calls) == 1 and st.rig is None and panel.demo_rig is None and dialogs.warnings == []
