"""Neutral-pose panel: no warning for the demo's neutral pair, a warning with regions for a posed
target reference, region highlight on both meshes, "use pose k as source reference", reruns; the
face demo's open-jawed reference flagged through the poses (the verdict of `dtviewer check`), the
neutral frame offered and taken by a click, and the preset box."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtWidgets

from dtviewer.core.meshio import Mesh

pytestmark = pytest.mark.gui


def wait_checked(qtbot, panel, runs_before=None, timeout=60000):
    if runs_before is not None:
        qtbot.waitUntil(lambda: panel.runs > runs_before, timeout=timeout)
    qtbot.waitUntil(lambda: not panel.busy, timeout=timeout)
    QtWidgets.QApplication.processEvents()


def test_demo_neutral_pair_has_no_warning(window, qtbot, dialogs):
    from dtviewer.core.check import check_neutral
    from dtviewer.demos import load_demo

    panel = window.neutral_panel
    runs = panel.runs
    window.open_demo("creature")
    wait_checked(qtbot, panel, runs)
    assert panel.runs == runs + 1                     # the load's many events: one debounced check
    scene = load_demo("creature")
    expect = check_neutral(scene.source, scene.target, scene.markers, poses=scene.poses)
    r = panel.result
    assert r is not None and r.comparable and r.regions == []
    assert r.score == pytest.approx(expect.score, abs=1e-9)
    assert panel.verdict.text() == "Comparable reference poses" and "Warning" not in panel.verdict.text()
    assert panel.score.text() == (f"body preset: rotation {expect.score:.1f} deg (threshold 35 deg), stretch "
                                  f"{expect.stretch_score:.0f} % (not judged)")
    assert panel.reason.text() == f"({expect.preset_reason})" and "body sequence" in panel.reason.text()
    assert panel.regions.count() == 0 and not panel.best_button.isEnabled()
    # editing the markers reruns the check
    runs = panel.runs
    window.state.delete_markers([window.state.markers[0].id])
    wait_checked(qtbot, panel, runs)
    assert panel.runs == runs + 1 and panel.result is not r
    assert dialogs.warnings == []


def test_posed_target_reference_warns_and_best_pose_fixes_it(window, qtbot, dialogs, horse, horse_poses):
    from dtviewer.core.check import farthest_point_sample
    from dtviewer.core.markers import Markers

    panel = window.neutral_panel
    st = window.state
    st.clear()
    k = 3                                             # target = horse pose 3 (same topology)
    posed = Mesh(horse_poses.vertices[k - 1], horse.faces, name="horse-posed")
    idx = farthest_point_sample(horse.vertices, 107)
    runs = panel.runs
    st.set_mesh("source", horse)
    st.set_mesh("target", posed)
    st.set_poses(horse_poses, [])
    st.set_markers(Markers(np.stack([idx, idx], axis=1)))
    wait_checked(qtbot, panel, runs)
    r = panel.result
    assert r is not None and not r.comparable and r.score > r.threshold
    assert panel.verdict.text().startswith("Warning: the reference poses differ")
    assert panel.regions.count() == len(r.regions) > 0
    assert panel.regions.item(0).text().startswith(f"{r.regions[0]['name']}: ")
    # selecting a region highlights its vertices on both meshes
    panel.regions.setCurrentRow(0)
    for side, view in window.views.items():
        ids = np.asarray(r.regions[0][f"{side}_vertices"])
        assert np.array_equal(panel.highlighted[side], ids) and ids.size > 0
        glyph = view.plotter.actors["check-region"].GetMapper().GetInput()
        from vtkmodules.util.numpy_support import vtk_to_numpy

        np.testing.assert_allclose(vtk_to_numpy(glyph.GetPoints().GetData()),
                                   np.asarray(view.poly.points)[ids])
    # the best-matching source pose is the target's own pose
    assert r.best_source_pose["index"] == k - 1
    assert panel.best_button.isEnabled() and panel.best_button.text().startswith(f"Use pose {k} (")
    runs = panel.runs
    panel.best_button.click()
    np.testing.assert_array_equal(st.source.vertices, horse_poses.vertices[k - 1])
    assert st.source.n_vertices == horse.n_vertices and st.poses is not None and len(st.markers) == 107
    said = window.statusBar().currentMessage()          # said in the status bar, no box to click away
    assert dialogs.warnings == [] and "source reference is now pose 3" in said
    assert st.source_origin == (k - 1, horse.path)
    assert "poses came from no file, so a project cannot store" in said   # poses: no specs
    wait_checked(qtbot, panel, runs)
    assert panel.result.comparable and panel.result.score < 1e-3
    assert panel.verdict.text() == "Comparable reference poses"
    assert "check-region" not in window.right.plotter.actors


def test_best_pose_clears_the_correspondence_and_says_so(window, qtbot, dialogs, horse, horse_poses):
    from dtviewer.core.transfer import identity_mapping

    class FakeCorr:      # enough of a Correspondence for the panel's action (the state only holds it)
        pairs = identity_mapping(horse.n_faces)
        deformed = horse.vertices
        report = {}

    st = window.state
    panel = window.neutral_panel
    st.clear()
    st.set_mesh("source", horse)
    st.set_mesh("target", Mesh(horse_poses.vertices[7], horse.faces, name="horse-8"))
    st.set_poses(horse_poses, [])
    from dtviewer.core.check import farthest_point_sample
    from dtviewer.core.markers import Markers

    idx = farthest_point_sample(horse.vertices, 60)
    st.set_markers(Markers(np.stack([idx, idx], axis=1)))
    st.set_correspondence(FakeCorr())
    runs = panel.runs
    wait_checked(qtbot, panel, runs)
    assert panel.best_button.isEnabled()
    panel.use_best_pose()
    assert st.correspondence is None
    assert "correspondence is out of date" in window.statusBar().currentMessage() and not dialogs.warnings
    wait_checked(qtbot, panel)
    st.clear()


def choose_preset(qtbot, panel, name: str) -> None:
    """Pick ``name`` in the preset box as a user does: a click opens the list, the arrow keys move to
    the item, Return picks it."""
    from PySide6.QtCore import Qt

    box = panel.preset
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton)
    view = box.view()
    qtbot.waitUntil(lambda: view.isVisible(), timeout=5000)
    step = box.findText(name) - box.currentIndex()
    for _ in range(abs(step)):
        qtbot.keyClick(view, Qt.Key.Key_Down if step > 0 else Qt.Key.Key_Up)
    qtbot.keyClick(view, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: box.currentText() == name and not view.isVisible(), timeout=5000)


def test_face_open_jaw_reference_is_flagged_and_the_neutral_frame_taken(window, qtbot, dialogs):
    """The face demo with its source's jaw half open: the panel shows the check's verdict (a source
    pose matches the target clearly better), offers a neutral frame and takes it on a click; the
    body preset, picked in the box, does not see the jaw."""
    import facevariants as fv
    from PySide6.QtCore import Qt

    from dtviewer.core.check import check_neutral
    from dtviewer.demos import face

    panel = window.neutral_panel
    st = window.state
    runs = panel.runs
    window.open_demo("face")
    wait_checked(qtbot, panel, runs)
    assert panel.result.comparable and panel.result.preset == "face"
    runs = panel.runs
    st.set_mesh("source", fv.expressive("open jaw", 0.5))
    wait_checked(qtbot, panel, runs)
    r = panel.result
    sc = fv.scene()
    expect = check_neutral(st.source, sc.target, sc.markers, poses=sc.poses)
    assert not r.comparable and r.reasons == expect.reasons == ["pose", "rest"]
    best = r.best_source_pose
    assert best["index"] == expect.best_source_pose["index"] and best["clearly_better"]
    with np.load(sc.source_path.parent / face.FILES["rig"]) as z:
        assert np.abs(z["weights"][best["index"]]).max() < 0.01          # a neutral frame
    rest = r.rest_pose
    c = rest["closest_pose"]
    assert panel.verdict.text() == (f"Warning: source pose {best['index'] + 1} ({best['name']}) matches the target "
                                    f"clearly better than the source reference, and the source reference is not "
                                    f"the rest pose of its poses (at {rest['regions'][0]['name']}); source pose "
                                    f"{c['index'] + 1} ({c['name']}) is at rest; transferred poses will carry the "
                                    "difference")
    assert panel.score.text().startswith("face preset: rotation ") and "(threshold 40 %)" in panel.score.text()
    assert "expression sequence" in panel.reason.text()
    assert panel.regions.count() == len(r.regions) + len(rest["regions"]) and r.regions
    assert panel.best_button.isEnabled()
    assert panel.best_button.text() == f"Use pose {best['index'] + 1} ({best['name']}) as source reference"
    # the body preset does not judge the stretch: the half-open jaw passes
    runs = panel.runs
    choose_preset(qtbot, panel, "body")
    wait_checked(qtbot, panel, runs)
    assert panel.result.preset == "body" and panel.result.comparable
    assert panel.verdict.text() == "Comparable reference poses" and not panel.best_button.isEnabled()
    runs = panel.runs
    choose_preset(qtbot, panel, "auto")
    wait_checked(qtbot, panel, runs)
    assert not panel.result.comparable and panel.best_button.isEnabled()
    # one click takes the neutral frame as the source reference; the check then passes
    runs = panel.runs
    qtbot.mouseClick(panel.best_button, Qt.MouseButton.LeftButton)
    np.testing.assert_array_equal(st.source.vertices, sc.poses.vertices[best["index"]])
    said = window.statusBar().currentMessage()          # said in the status bar, no box to click away
    assert dialogs.warnings == [] and f"source reference is now pose {best['index'] + 1}" in said
    wait_checked(qtbot, panel, runs)
    assert panel.result.comparable and panel.verdict.text() == "Comparable reference poses"
    st.clear()


@pytest.mark.parametrize("expression", ["smile", "raised brows"])
def test_face_smiling_reference_is_not_at_rest_and_the_neutral_frame_taken(window, qtbot, dialogs, expression):
    """The face demo with a smiling (or brow-raising) source at half weight: the target cannot tell
    (no region, no better pose), the source's own animation can.  The panel says the reference is
    not the rest pose of its poses and where, lists that region (selecting it highlights its
    vertices), offers a neutral frame and takes it on a click; the check then passes."""
    import facevariants as fv
    from PySide6.QtCore import Qt

    from dtviewer.core.check import check_neutral
    from dtviewer.demos import face

    panel = window.neutral_panel
    st = window.state
    runs = panel.runs
    window.open_demo("face")
    wait_checked(qtbot, panel, runs)
    assert panel.result.comparable and panel.result.rest_pose["at_rest"]
    assert not panel.best_button.isEnabled()
    runs = panel.runs
    st.set_mesh("source", fv.expressive(expression, 0.5))
    wait_checked(qtbot, panel, runs)
    r = panel.result
    sc = fv.scene()
    expect = check_neutral(st.source, sc.target, sc.markers, poses=sc.poses)
    assert not r.comparable and r.reasons == expect.reasons == ["rest"] and r.regions == []
    rest = r.rest_pose
    assert rest["severity"] == pytest.approx(expect.rest_pose["severity"], abs=1e-9)
    c = rest["closest_pose"]
    assert c["index"] == expect.rest_pose["closest_pose"]["index"] and c["at_rest"]
    with np.load(sc.source_path.parent / face.FILES["rig"]) as z:
        assert np.abs(z["weights"][c["index"]]).max() < 0.01             # a neutral frame
    region = rest["regions"][0]
    assert panel.verdict.text() == (f"Warning: the source reference is not the rest pose of its poses (at "
                                    f"{region['name']}); source pose {c['index'] + 1} ({c['name']}) is at rest; "
                                    "transferred poses will carry the difference")
    assert panel.regions.count() == len(rest["regions"])
    assert panel.regions.item(0).text().startswith(f"not at rest: {region['name']}: ")
    # a click on the region highlights its vertices on the source
    got = []
    panel.regionSelected.connect(got.append)
    rect = panel.regions.visualItemRect(panel.regions.item(0))
    qtbot.mouseClick(panel.regions.viewport(), Qt.MouseButton.LeftButton, pos=rect.center())
    qtbot.waitUntil(lambda: len(got) > 0, timeout=5000)
    np.testing.assert_array_equal(got[-1]["source"], region["source_vertices"])
    np.testing.assert_array_equal(panel.highlighted["source"], region["source_vertices"])
    # the button offers the neutral frame; a click takes it and the check passes
    assert panel.best_button.isEnabled()
    assert panel.best_button.text() == f"Use pose {c['index'] + 1} ({c['name']}) as source reference"
    assert "at rest" in panel.best_button.toolTip()
    runs = panel.runs
    qtbot.mouseClick(panel.best_button, Qt.MouseButton.LeftButton)
    np.testing.assert_array_equal(st.source.vertices, sc.poses.vertices[c["index"]])
    assert dialogs.warnings == [] and f"source reference is now pose {c['index'] + 1}" in window.statusBar().currentMessage()
    wait_checked(qtbot, panel, runs)
    assert panel.result.comparable and panel.verdict.text() == "Comparable reference poses"
    assert panel.result.rest_pose["at_rest"]
    st.clear()
