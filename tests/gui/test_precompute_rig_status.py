"""The viewer's rig build shows the rig precompute's progress: the status line gets each item
SubspaceTransfer.prepare yields (its block counts, then 'rig operator ready'), in order."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from dtviewer.app.rig_session import RigSettings
from dtviewer.core.subspace import SubspaceTransfer, build_target_rig, load_target_basis

pytestmark = pytest.mark.gui


def test_rig_build_status_shows_the_precompute_steps(window, qtbot, tmp_path, dialogs):
    from pathlib import Path

    from dtviewer.core.correspondence import correspond
    from dtviewer.demos import load_demo

    scene = load_demo("face")
    corr = correspond(scene.source, scene.target, scene.markers)
    corr.save(tmp_path / "corr.npz")
    srig = load_target_basis(Path(scene.source.path).with_name("source-rig.npz"), scene.source, role="source")
    rig = build_target_rig(scene.source, srig, scene.target, corr.pairs)
    rig.save(tmp_path / "rig.npz")
    st = window.state
    st.clear()
    st.set_mesh("source", scene.source)
    st.set_mesh("target", scene.target)
    st.set_poses(scene.poses, [])
    st.set_markers(scene.markers)
    st.set_correspondence(corr, tmp_path / "corr.npz")
    QtWidgets.QApplication.processEvents()
    shown: list[str] = []
    window.playback.message.connect(shown.append)
    window.load_any([tmp_path / "rig.npz"])
    qtbot.waitUntil(lambda: window.rig_panel.rig_session() is not None, timeout=60000)
    s = window.rig_panel.rig_session()
    settings = s.settings if isinstance(s.settings, RigSettings) else RigSettings()
    expected = [p.message for p in _items(SubspaceTransfer.prepare(
        scene.target, rig, s.free.pairs, source=scene.source, objective=settings.objective, bounds=settings.bounds,
        tikhonov=settings.tikhonov, unmatched_weight=s.solver.unmatched_weight))]
    assert expected[0].startswith(f"rig operator: {rig.K} blendshapes, ") and expected[-1] == "rig operator ready"
    at = shown.index(expected[0])
    assert shown[at:at + len(expected)] == expected


def _items(gen):
    out = []
    while True:
        try:
            out.append(next(gen))
        except StopIteration:
            return out
