"""Pins: a clicked target vertex stays where it was pinned across frames, follow pins track their
source vertex, one factorization per pin set (none per frame), pins saved in the project."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import bbox_diagonal

pytestmark = pytest.mark.gui

NOSE = 4089          # the camel's nose tip (demo marker "nose"): visible from the default camera


def open_solved_demo(window, demo):
    # reuse the loaded demo: after a mesh is replaced in a view, picking in that view misses
    # (a MeshView issue, reported), and these tests click
    st = window.state
    if st.target is None or st.target.name != demo[0].target.name or st.source.name != demo[0].source.name \
            or st.poses is None:
        window.open_demo("creature")
    window.pins.clear()
    window.set_pose(-1)
    window.playback.precompute = True
    window.state.set_correspondence(demo[1])
    window.pins_panel.pin_mode.setChecked(False)
    window.pins_panel.new_mode.setCurrentText("reference")
    QtWidgets.QApplication.processEvents()


def show(qtbot, window, k):
    window.set_pose(k)
    qtbot.waitUntil(lambda: window.playback.shown == k, timeout=20000)
    return np.asarray(window.right.poly.points).copy()


def click_target(qtbot, window, vertex, modifier=Qt.KeyboardModifier.NoModifier):
    view = window.right
    view.canvas.draw()
    pt = view.from_world(view.mesh.vertices[vertex])
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, modifier, pos=pt)
    QtWidgets.QApplication.processEvents()


def test_clicked_reference_pin_stays_put_across_frames(window, qtbot, demo):
    from dtviewer.core.transfer import Transfer

    scene, corr = demo
    open_solved_demo(window, demo)
    markers_before = len(window.state.markers)
    window.pins_panel.pin_mode.setChecked(True)
    click_target(qtbot, window, NOSE)
    window.pins_panel.pin_mode.setChecked(False)
    assert window.pins.vertices() == [NOSE] and [p.mode for p in window.pins] == ["reference"], (window.errors, window.statusBar().currentMessage(), window.state.pending)
    assert len(window.state.markers) == markers_before and window.state.pending is None  # no marker pick
    assert window.pins_panel.table.item(0, 0).text() == str(NOSE)
    core = Transfer(scene.target, corr.pairs, source=scene.source, constraints=[NOSE])
    unpinned = Transfer(scene.target, corr.pairs, source=scene.source)
    for k in (0, 9, 17, 31):
        X = show(qtbot, window, k)
        np.testing.assert_allclose(X[NOSE], scene.target.vertices[NOSE], rtol=0, atol=1e-12)
        np.testing.assert_allclose(X, core.pose(scene.poses.vertices[k]), rtol=0, atol=1e-9)
        # the pin changed the pose (without it the nose moves with the walk)
        assert np.linalg.norm(unpinned.pose(scene.poses.vertices[k])[NOSE] - scene.target.vertices[NOSE]) > 1e-3
        # the pin glyph sits on the vertex
        np.testing.assert_allclose(window.scene._pins_poly.points[0], X[NOSE], atol=1e-6)


def test_shift_click_unpins(window, qtbot, demo):
    open_solved_demo(window, demo)
    window.pins.add(NOSE)
    window.set_pose(-1)
    click_target(qtbot, window, NOSE, Qt.KeyboardModifier.ShiftModifier)
    assert window.pins.vertices() == []


def test_follow_pin_tracks_its_source_vertex_and_frames_never_refactorize(window, qtbot, demo):
    scene, corr = demo
    open_solved_demo(window, demo)
    pb = window.playback
    builds = pb.builds
    window.pins_panel.new_mode.setCurrentText("follow")
    window.pins_panel.toggle(NOSE)
    foot = int(scene.markers.target[scene.markers.names.index("hoof front L")])
    window.pins_panel.toggle(foot)
    qtbot.waitUntil(lambda: pb.session is not None and len(pb.session.pins) == 2, timeout=20000)
    session = pb.session
    factor = session.factor
    assert pb.builds == builds + 2                  # one factorization per change of the pin set
    # the followed source vertex: nearest deformed-source vertex (computed here independently)
    expect_s = [int(np.argmin(np.linalg.norm(corr.deformed - scene.target.vertices[v], axis=1)))
                for v in (NOSE, foot)]
    assert session.followed_source_vertices().tolist() == expect_s
    scale = bbox_diagonal(scene.target.vertices) / bbox_diagonal(scene.source.vertices)
    for k in (3, 12, 25):
        X = show(qtbot, window, k)
        P = scene.poses.vertices[k]
        for v, s in zip((NOSE, foot), expect_s):
            np.testing.assert_allclose(X[v], scene.target.vertices[v] + scale * (P[s] - scene.source.vertices[s]),
                                       rtol=0, atol=1e-12)
    assert pb.session is session and session.factor is factor and pb.builds == builds + 2
    # toggling a mode is a new constraint set too: one more build
    window.pins_panel.table.setCurrentCell(0, 0)
    assert window.pins_panel.selected_vertices() == [NOSE]
    window.pins_panel.toggle_selected_mode()
    assert [p.mode for p in window.pins] == ["reference", "follow"] and pb.builds == builds + 3


def test_pins_are_saved_in_the_project_and_old_projects_load(window, qtbot, demo, tmp_path, dialogs):
    scene, corr = demo
    open_solved_demo(window, demo)
    window.pins_panel.new_mode.setCurrentText("reference")
    window.pins_panel.toggle(NOSE)
    window.pins_panel.new_mode.setCurrentText("follow")
    window.pins_panel.toggle(17)
    proj = tmp_path / "demo.dtvproj"
    window.save_project(proj)
    data = json.loads(proj.read_text())
    assert data["version"] == 5
    assert data["pins"] == [{"vertex": NOSE, "mode": "reference"}, {"vertex": 17, "mode": "follow"}]
    window.pins.clear()
    window.open_project(proj)
    assert [(p.vertex, p.mode) for p in window.pins] == [(NOSE, "reference"), (17, "follow")]
    assert not window.state.dirty
    # a version-2 project (no pins) still opens, with no pins
    del data["pins"]
    data["version"] = 2
    old = tmp_path / "old.dtvproj"
    old.write_text(json.dumps(data))
    window.open_project(old)
    assert len(window.pins) == 0 and window.state.target.n_vertices == scene.target.n_vertices
    assert len(window.state.markers) == len(scene.markers) and dialogs.warnings == []


def test_bad_pins_in_a_project_name_the_file(tmp_path):
    from dtviewer.app.project import ProjectError, read_project

    p = tmp_path / "bad.dtvproj"
    p.write_text(json.dumps({"format": "dtviewer-project", "version": 3, "pins": [{"vertex": "x"}]}))
    with pytest.raises(ProjectError, match="bad.dtvproj: pin 0"):
        read_project(p)


def test_pin_list_model():
    from dtviewer.app.playback import Pin, PinList

    pins = PinList()
    events = []
    pins.changed.connect(lambda: events.append(pins.vertices()))
    assert pins.toggle(5) is True and pins.toggle(7, "follow") is True and pins.toggle(5) is False
    assert pins.vertices() == [7] and events == [[5], [5, 7], [7]]
    with pytest.raises(ValueError, match="already pinned"):
        pins.add(7)
    with pytest.raises(ValueError, match="pin mode"):
        Pin(1, "glue")
    pins.replace([Pin(1), Pin(2, "follow")])
    assert pins.remove([1, 99]) == 1 and pins.vertices() == [2]
