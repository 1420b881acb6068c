"""The export dialog says, before the export, the checks' verdicts that are not good (the Neutral
pose check's "not comparable", the fit's "check"), with the figure and the fix, in a line shown in
the dialog; the export's manifest records them (``pose_check`` as ``dtviewer transfer`` writes
it, ``fit_quality``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from hosts import press

pytestmark = pytest.mark.gui


def bent(target):
    """The target with everything above y = 1.5 turned by 80 degrees about z: not comparable."""
    V = target.vertices.copy()
    sel = V[:, 1] > 1.5
    a = np.radians(80.0)
    R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    pivot = np.array([0.0, 1.5, 0.0])
    V[sel] = (V[sel] - pivot) @ R.T + pivot
    return V


def open_pair(window, demo, tmp_path, bend: bool):
    """The demo's source, its target (:func:`bent` with ``bend``) and three poses, loaded from files
    in ``tmp_path``, with the demo's markers; returns the window's state."""
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "tgt.obj", bent(scene.target) if bend else scene.target.vertices, scene.target.faces)
    paths = []
    for k in range(3):
        paths.append(tmp_path / f"walk-{k:02d}.obj")
        write_obj(paths[-1], scene.poses.vertices[k], scene.source.faces)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "src.obj")
    window.load_target(tmp_path / "tgt.obj")
    window.load_poses(paths)
    st.set_markers(scene.markers)
    return st


def test_a_not_comparable_pair_is_said_in_the_export_dialog_and_recorded(window, demo, tmp_path, dialogs,
                                                                         qtbot):
    from dtviewer.core.check import check_neutral, verdict_text
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.meshio import Mesh

    scene = demo[0]
    st = open_pair(window, demo, tmp_path, True)
    corr = correspond(st.source, st.target, st.to_markers())
    st.set_correspondence(corr)
    qtbot.waitUntil(lambda: st.result("check") is not None, timeout=60000)
    # the check the panel runs, made here by the core
    expected = check_neutral(scene.source, Mesh(bent(scene.target), scene.target.faces), scene.markers,
                             corr, poses=st.poses, preset="auto")
    assert not expected.comparable
    summary = verdict_text(expected)
    assert summary.startswith("not comparable: local rotation ")
    press(window, "Ctrl+E")
    d = window._export_dialog
    try:
        qtbot.waitUntil(d.isVisible)
        assert d.check_note.isVisible()
        lines = d.check_note.text().split("\n")
        assert lines[0] == (f"Neutral pose: NOT COMPARABLE ({summary.removeprefix('not comparable: ')}; the "
                            "Neutral pose panel): every exported frame carries the difference. Fix: pose the "
                            "target like the source (the Neutral pose panel's regions, or its 'Use pose k as "
                            "source reference').")
        level = window.corr_panel.verdict_level
        assert len(lines) == (1 if level == "good" else 2)
        d.folder.setText(str(tmp_path / "out"))
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        d.wait()
        assert d.outcome == "done", d.status.text()
        manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
        assert manifest["pose_check"] == {"from": "viewer", "comparable": False, "summary": summary}
        assert manifest["fit_quality"]["level"] == level
        assert manifest["fit_quality"]["summary"].lower() == window.corr_panel.verdict.text().lower()
    finally:
        d.close()
        st.clear()


def test_a_comparable_pair_shows_no_warning_line(window, demo, tmp_path, dialogs, qtbot):
    from hosts import open_solved_demo

    open_solved_demo(window, demo, precompute=False)
    st = window.state
    qtbot.waitUntil(lambda: st.result("check") is not None, timeout=60000)
    assert st.result("check").value.comparable
    press(window, "Ctrl+E")
    d = window._export_dialog
    try:
        qtbot.waitUntil(d.isVisible)
        assert window.corr_panel.verdict_level == "good"
        assert not d.check_note.isVisible() and d.check_note.text() == ""
    finally:
        d.close()
