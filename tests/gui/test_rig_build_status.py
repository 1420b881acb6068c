"""A rig build that ends in the background says so on the Rig dock's own line, never in the window's
status bar, where it replaced the line of what the user did meanwhile (a save's, an export's end)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtWidgets

from dtviewer.core.meshio import Mesh, PoseSequence
from dtviewer.core.subspace import TargetBasis
from meshes import cylinder
from test_rig_warnings import Identity, _bump

pytestmark = pytest.mark.gui


@pytest.fixture
def held_build(monkeypatch):
    """The rig build's generator waits for ``gate`` before its first step (``reached`` set then)."""
    from dtviewer.core import subspace

    gate, reached, real = threading.Event(), threading.Event(), subspace.build_target_rig_iter

    def held(*a, **k):
        reached.set()
        gate.wait(60)
        return (yield from real(*a, **k))

    monkeypatch.setattr(subspace, "build_target_rig_iter", held)
    yield gate, reached
    gate.set()


@pytest.mark.parametrize("end", ["built", "cancelled"])
def test_a_build_ending_in_the_background_leaves_the_user_s_status_line(window, qtbot, dialogs, tmp_path, held_build,
                                                                       end):
    gate, reached = held_build
    V, F = cylinder(16, 10)
    mesh = Mesh(V, F, "cyl")
    B = np.stack([_bump(V, V[i], 0.45, off) for i, off in ((20, [0.0, 0.2, 0.1]), (75, [0.1, -0.15, 0.0]))])
    TargetBasis(V, B, ["a", "b"]).save(tmp_path / "source-rig.npz")
    st, panel, bar = window.state, window.rig_panel, window.statusBar()
    st.clear()
    st.set_mesh("source", mesh)
    st.set_mesh("target", mesh)
    st.set_poses(PoseSequence(V[None] + B[:1], ["p"], [None]), [])
    st.add_marker(0, 0, "m")
    st.set_correspondence(Identity(mesh))
    QtWidgets.QApplication.processEvents()
    assert window.build_rig(tmp_path / "source-rig.npz")
    qtbot.waitUntil(reached.is_set, timeout=20000)
    seen: list[str] = []
    bar.messageChanged.connect(seen.append)
    try:
        window.save_markers(tmp_path / "m.json")               # what the user does meanwhile
        mine = f"1 markers saved to {tmp_path / 'm.json'}"
        assert bar.currentMessage() == mine
        if end == "cancelled":
            panel.cancel_button.click()                        # the dock's Cancel; the build notices it once let go
        gate.set()
        qtbot.waitUntil(lambda: not panel.building, timeout=60000)
        QtWidgets.QApplication.processEvents()
    finally:
        bar.messageChanged.disconnect(seen.append)
    # the status bar said the user's line only (or nothing once its time was up)
    assert [m for m in seen if m] == [mine] and bar.currentMessage() in (mine, "")
    if end == "built":
        assert st.rig is not None and st.rig.K == 2
        assert panel.info.text() == "rig: 2 blendshapes (built from source-rig.npz); edge objective"
    else:
        assert st.rig is None and panel.info.text() == "building the rig was cancelled"
    assert window.errors == []
