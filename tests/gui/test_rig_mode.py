"""Rig mode in the viewer (Face2Face): load or build a rig, scrub, weight curves, settings in the
model and the project, display modes, export = the command line's files."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from dtviewer.core.subspace import SubspaceTransfer, build_target_rig, load_target_basis

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton


@pytest.fixture(scope="module")
def face(tmp_path_factory):
    """The face demo, its correspondence (saved), the source rig and the target rig built from it."""
    from pathlib import Path

    from dtviewer.core.correspondence import correspond
    from dtviewer.demos import load_demo

    scene = load_demo("face")
    corr = correspond(scene.source, scene.target, scene.markers)
    root = tmp_path_factory.mktemp("rig-mode")
    corr.save(root / "corr.npz")
    src_rig = Path(scene.source.path).with_name("source-rig.npz")
    srig = load_target_basis(src_rig, scene.source, role="source")
    rig = build_target_rig(scene.source, srig, scene.target, corr.pairs)
    rig.save(root / "rig.npz")
    from dtviewer.app.state import AppState

    return dict(scene=scene, corr=corr, root=root, rig=rig, rig_path=root / "rig.npz", source_rig=src_rig,
                corr_fingerprint=AppState.built_through(corr))   # what a rig built through it records


def _open(window, face):
    scene = face["scene"]
    st = window.state
    st.clear()
    st.set_mesh("source", scene.source)
    st.set_mesh("target", scene.target)
    st.set_poses(scene.poses, [])
    st.set_markers(scene.markers)
    st.set_correspondence(face["corr"], face["root"] / "corr.npz")
    QtWidgets.QApplication.processEvents()


def _rig_session(qtbot, window, settings=None):
    def ready():
        s = window.rig_panel.rig_session()
        return s is not None and (settings is None or s.settings == settings)

    qtbot.waitUntil(ready, timeout=30000)
    return window.rig_panel.rig_session()


def _shown(qtbot, window, k):
    qtbot.waitUntil(lambda: window.playback.shown == k, timeout=20000)


def test_load_scrub_curves_and_cursor_follow(window, qtbot, face, dialogs):
    _open(window, face)
    window.load_any([face["rig_path"]])          # as a drop: an .npz with neutral and basis is a rig
    st = window.state
    assert st.rig is not None and st.rig.K == face["rig"].K and window.docks["Rig"].isVisible()
    s = _rig_session(qtbot, window)
    scene = face["scene"]
    T = SubspaceTransfer(scene.target, face["rig"], face["corr"].pairs, source=scene.source)
    curves = window.rig_panel.curves
    for k in (3, 17, 0, len(scene.poses) - 1):
        window.timeline.slider.setValue(k)
        _shown(qtbot, window, k)
        d = T.weights(scene.poses.vertices[k])
        np.testing.assert_allclose(np.asarray(window.right.poly.points), face["rig"].evaluate(d), rtol=0,
                                   atol=1e-9)
        assert curves.current_frame == k and curves.cursor.value() == k + 1      # the axis counts from 1
        np.testing.assert_array_equal(curves.weights()[k], s.weights[k])
    # the background pass fills every frame's weights and fit error into the curves
    qtbot.waitUntil(lambda: np.isfinite(s.fit).all(), timeout=60000)
    qtbot.waitUntil(lambda: np.isfinite(curves.fit_error()).all(), timeout=5000)
    np.testing.assert_array_equal(curves.weights(), s.weights)
    np.testing.assert_allclose(s.weights, np.stack([T.weights(P) for P in scene.poses.vertices]), atol=1e-12)
    # playback moves the cursor with the frames
    window.timeline.play()
    qtbot.waitUntil(lambda: window.playback.shown not in (None, 0) and curves.current_frame == window.playback.shown,
                    timeout=10000)
    window.timeline.pause()
    # clicking the plot's background shows that frame
    pos = curves.data_to_widget(curves.fit_plot, 9 + 1, curves.fit_plot.vb.viewRange()[1][1] * 0.97)
    QTest.mouseClick(curves.graphics.viewport(), LEFT, QtCore.Qt.KeyboardModifier.NoModifier, pos)
    qtbot.waitUntil(lambda: st.view.pose_index == 9, timeout=5000)
    assert window.errors == []


def test_bounded_toggles_the_plot_range_and_makes_the_results_out_of_date(window, qtbot, face):
    _open(window, face)
    window.load_rig(face["rig_path"])
    st = window.state
    panel = window.rig_panel
    old = _rig_session(qtbot, window)
    assert panel.curves.bounds is None and not panel.curves.bound_lines[0].isVisible()
    QTest.mouseClick(panel.bounded, LEFT, pos=QtCore.QPoint(8, panel.bounded.height() // 2))
    assert st.rig_settings.bounded is True
    assert panel.curves.bounds == (0.0, 1.0) and panel.curves.bound_lines[1].isVisible()
    ymin, ymax = panel.curves.weights_plot.vb.viewRange()[1]
    assert -0.1 < ymin < 0 and 1 < ymax < 1.1
    assert st.status("rig") == "stale"             # made with the unbounded solve: out of date
    s = _rig_session(qtbot, window, st.rig_settings)
    assert s is not old and s.solver.bounds is not None
    qtbot.waitUntil(lambda: np.isfinite(s.weights).all(), timeout=60000)
    assert s.weights.min() >= 0 and s.weights.max() <= 1
    # the objective and Tikhonov go through the model as well; back to unbounded: the old one is current
    panel.objective.setCurrentText("full")
    assert st.rig_settings.objective == "full"
    panel.objective.setCurrentText("edge")
    QTest.mouseClick(panel.bounded, LEFT, pos=QtCore.QPoint(8, panel.bounded.height() // 2))
    assert st.status("rig") == "current" and st.result("rig").value is old


def test_rig_settings_are_undo_steps(window, qtbot, face):
    """Each change of the subspace solve's options is one undo step: undo brings the setting, the
    panel's widget and the rig result made with it back (they were changed for good before)."""
    _open(window, face)
    window.load_rig(face["rig_path"])
    st, panel = window.state, window.rig_panel
    old = _rig_session(qtbot, window)
    QTest.mouseClick(panel.bounded, LEFT, pos=QtCore.QPoint(8, panel.bounded.height() // 2))
    assert st.rig_settings.bounded is True and st.undo_stack.undo_text == "rig settings"
    panel.objective.setCurrentText("full")
    assert st.rig_settings.objective == "full" and st.status("rig") == "stale"
    window.activateWindow()                         # Ctrl+Z goes to the active window
    qtbot.waitUntil(window.isActiveWindow, timeout=5000)
    _undo(window, qtbot)
    assert st.rig_settings.objective == "edge" and panel.objective.currentText() == "edge"
    assert st.undo() == "rig settings"
    assert st.rig_settings.bounded is False and not panel.bounded.isChecked()
    assert st.status("rig") == "current" and st.result("rig").value is old
    assert st.redo() == "rig settings" and panel.bounded.isChecked() and st.rig_settings.bounded is True


def test_display_modes_rig_free_and_both_with_a_ghost(window, qtbot, face):
    _open(window, face)
    window.load_rig(face["rig_path"])
    s = _rig_session(qtbot, window)
    st = window.state
    # the free transfer inside the rig session is the model's current transfer (stored under the
    # transfer's own fingerprint, so leaving rig mode or an undo finds it)
    assert st.result("transfer") is not None and st.result("transfer").value is s.free
    k = 11
    window.timeline.slider.setValue(k)
    _shown(qtbot, window, k)
    rig_points = np.asarray(window.right.poly.points).copy()
    st.set_view(rig_display="free")
    qtbot.waitUntil(lambda: s.free.cached(k) is not None and
                    np.allclose(np.asarray(window.right.poly.points), s.free.cached(k)), timeout=20000)
    assert "rig-ghost" not in window.right.plotter.actors
    st.set_view(rig_display="both")
    qtbot.waitUntil(lambda: "rig-ghost" in window.right.plotter.actors, timeout=20000)
    np.testing.assert_allclose(np.asarray(window.right.poly.points), rig_points, atol=0)
    np.testing.assert_allclose(window.rig_panel._ghost_poly.points, s.free.cached(k), atol=1e-5)
    assert window.rig_panel.display.currentData() == "both"
    st.set_view(rig_display="rig")
    assert "rig-ghost" not in window.right.plotter.actors


def test_bad_rigs_get_the_command_lines_messages(window, qtbot, face, tmp_path, dialogs):
    _open(window, face)
    bad = tmp_path / "other.npz"
    np.savez(bad, neutral=np.zeros((3, 3)), basis=np.zeros((1, 3, 3)))
    window.guard("Load rig", window.load_rig, bad)
    assert window.errors and str(bad) in window.errors[-1][1] and "vertices" in window.errors[-1][1]
    assert dialogs.warnings and str(bad) in dialogs.warnings[-1][1]     # shown in a dialog
    window.guard("Load rig", window.load_rig, face["source_rig"])      # the source's rig: wrong neutral
    assert "source-rig.npz" in window.errors[-1][1] and "another mesh" in window.errors[-1][1]
    assert window.state.rig is None


def test_build_from_the_source_rig_with_progress_and_cancel(window, qtbot, face, dialogs):
    _open(window, face)
    panel = window.rig_panel
    seen = []
    panel.builder.progress.connect(lambda p: seen.append(p.done))
    window.build_rig(face["source_rig"])
    qtbot.waitUntil(lambda: window.state.rig is not None, timeout=60000)
    np.testing.assert_allclose(window.state.rig.basis, face["rig"].basis, atol=1e-9)
    assert window.state.rig_origin == {"built_from": str(face["source_rig"]),    # and the map it went through
                                       "correspondence_fingerprint": list(face["corr_fingerprint"])}
    assert seen[-1] == face["rig"].K and not panel.bar.isVisible()
    # cancelled: the rig stays what it was
    window.state.set_rig(None)
    window.build_rig(face["source_rig"])
    assert panel.cancel_button.isVisible()
    QTest.mouseClick(panel.cancel_button, LEFT)
    qtbot.waitUntil(lambda: not panel.building, timeout=30000)
    assert window.state.rig is None


def test_project_keeps_the_rig_and_its_settings(window, qtbot, face, tmp_path, dialogs):
    from dtviewer.app import session

    _open(window, face)
    window.build_rig(face["source_rig"])
    qtbot.waitUntil(lambda: window.state.rig is not None, timeout=60000)
    window.state.set_rig_settings(objective="full", bounded=True, tikhonov=1e-5)
    scene = face["scene"]
    proj = tmp_path / "face.dtvproj"
    window.state.source.path, window.state.target.path   # the demo meshes have files
    session.save_project(window.state, proj)
    data = json.loads(proj.read_text())
    assert data["rig"]["path"] == "face.rig.npz" and data["rig"]["settings"] == {
        "objective": "full", "bounded": True, "tikhonov": 1e-5}
    window.state.set_rig(None)
    session.open_project(window.state, proj)
    st = window.state
    assert st.rig is not None and st.rig.K == face["rig"].K
    assert st.rig_settings.to_dict() == {"objective": "full", "bounded": True, "tikhonov": 1e-5}
    np.testing.assert_allclose(st.rig.basis, face["rig"].basis, atol=0)
    from pathlib import Path

    assert Path(st.rig_origin["built_from"]).resolve() == Path(face["source_rig"]).resolve()
    assert Path(st.rig_origin["path"]).resolve() == (tmp_path / "face.rig.npz").resolve()


def export_obj(dialog, out) -> None:
    """Export with ``dialog`` as OBJ without the extras into ``out``, to the end; it must succeed."""
    dialog.folder.setText(str(out))
    dialog.format.setCurrentText("obj")
    dialog.extras.setChecked(False)
    assert dialog.start()
    dialog.wait(300000)
    assert dialog.outcome == "done", dialog.status.text()


@pytest.mark.parametrize("child", [False, True], ids=["thread", "child"])
def test_export_in_rig_mode_writes_what_the_command_line_writes(window, qtbot, face, tmp_path, dialogs, monkeypatch,
                                                                child):
    """On the dialog's thread, and in a child process (big meshes: here every mesh is big), the
    rig-mode export writes the command line's bytes."""
    from dtviewer.cli import main

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0" if child else str(10**9))
    _open(window, face)
    window.load_rig(face["rig_path"])
    window.state.set_rig_settings(bounded=True)
    _rig_session(qtbot, window, window.state.rig_settings)
    scene = face["scene"]
    dialog = window.export_dialog()
    assert dialog.rig_mode.isVisible() and dialog.rig_mode.isChecked()
    out = tmp_path / "gui"
    export_obj(dialog, out)
    assert dialog.in_child is child
    cli = tmp_path / "cli"
    assert main(["transfer", "--source", str(scene.source.path), "--target", str(scene.target.path),
                 "--poses", str(scene.source.path.with_name("poses.npz")),
                 "--correspondence", str(face["root"] / "corr.npz"), "--target-basis", str(face["rig_path"]),
                 "--bounded", "-o", str(cli), "-q"]) == 0
    assert (out / "weights.csv").read_bytes() == (cli / "weights.csv").read_bytes()
    assert (out / "animation.glb").read_bytes() == (cli / "animation.glb").read_bytes()
    for name in scene.poses.names:
        assert (out / f"{name}.obj").read_bytes() == (cli / f"{name}.obj").read_bytes()
    assert {p.name for p in out.iterdir()} == {p.name for p in cli.iterdir()}
    assert [p.name for p in dialog.outputs] == [f"{n}.obj" for n in scene.poses.names] + \
        ["animation.glb", "weights.csv", "manifest.json"]
    m = json.loads((out / "manifest.json").read_text())
    assert m["mode"] == "subspace" and m["bounded"] is True and m["weights"] == "weights.csv"
    cli_m = json.loads((cli / "manifest.json").read_text())
    assert m["keep_cuts"] is False and cli_m["keep_cuts"] is False       # a loaded rig: as the command line says
    assert {k: m[k] for k in ("rig_built", "objective", "tikhonov", "unmatched_weight")} == \
        {k: cli_m[k] for k in ("rig_built", "objective", "tikhonov", "unmatched_weight")}
    dialog.close()


def test_a_rig_export_of_a_range_in_a_child_writes_the_threads_bytes(window, qtbot, face, tmp_path, monkeypatch):
    """Frames 3 to 7 in rig mode (with the markers, the correspondence and the timeline's fit
    error): the child, handed only that range of poses, writes the files the dialog's thread
    writes, byte for byte (the meshes are the poses 3 to 7, not the first five)."""
    _open(window, face)
    window.load_rig(face["rig_path"])
    _rig_session(qtbot, window)
    st = window.state
    qtbot.waitUntil(lambda: st.result("rig") is not None and np.isfinite(st.result("rig").value.fit).all(),
                    timeout=60000)
    names = face["scene"].poses.names
    written = {}
    for child in (False, True):
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0" if child else str(10**9))
        d = window.export_dialog()
        out = tmp_path / ("child" if child else "thread")
        d.folder.setText(str(out))
        d.format.setCurrentText("obj")
        d.first.setValue(3)
        d.last.setValue(7)
        d.extras.setChecked(True)
        try:
            d.export_button.click()
            d.wait(300000)
            assert d.outcome == "done", d.status.text()
            assert d.in_child is child
            written[child] = {p.name: p.read_bytes() for p in out.iterdir()}
            assert [p.name for p in d.outputs] == [f"{n}.obj" for n in names[2:7]] + [
                "animation.glb", "weights.csv", "fit-error.csv", "markers.json", "markers.cons",
                "correspondence.npz", "manifest.json"]
        finally:
            d.close()
    assert sorted(written[True]) == sorted(written[False])
    for name in written[True]:
        assert written[True][name] == written[False][name], name
    m = json.loads(written[True]["manifest.json"])
    assert [f["index"] for f in m["frames"]] == [2, 3, 4, 5, 6] and m["frame_range"] == [2, 6]
    assert [f["name"] for f in m["frames"]] == names[2:7]


def test_rig_export_in_a_child_cancelled_before_its_commit_writes_nothing(window, qtbot, face, tmp_path,
                                                                           monkeypatch):
    """Big meshes in rig mode: the export runs in a child in step with the dialog.  The child has
    staged every rig-mode file (meshes, weights, rig GLB, extras) and asks to move them in: Cancel
    (a click) ends it, the folders it made are gone, and the dialog says nothing was written."""
    import multiprocessing
    import os

    hold = tmp_path / "hold"
    hold.mkdir()
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    monkeypatch.setenv("DTVIEWER_TEST_EXPORT_HOLD", f"commit@{hold}")
    _open(window, face)
    window.load_rig(face["rig_path"])
    _rig_session(qtbot, window)
    names = face["scene"].poses.names
    d = window.export_dialog()
    out = tmp_path / "made" / "rig"
    d.folder.setText(str(out))
    d.format.setCurrentText("obj")
    d.first.setValue(2)
    d.last.setValue(len(names))
    d.extras.setChecked(True)
    try:
        d.export_button.click()
        qtbot.waitUntil(lambda: (hold / "held").exists(), timeout=120000)
        assert d.in_child and int((hold / "held").read_text().split()[0]) != os.getpid()
        (staging,) = [p for p in out.iterdir() if p.name.startswith(".dtviewer-staging-")]
        assert sorted(p.name for p in staging.iterdir()) == sorted(
            [f"{n}.obj" for n in names[1:]] + ["animation.glb", "weights.csv", "markers.json", "markers.cons",
                                                "correspondence.npz"])
        d.cancel_button.click()
        d.wait(60000)
        assert d.outcome == "cancelled", d.status.text()
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)"
        assert not (tmp_path / "made").exists()
        assert not [p for p in multiprocessing.active_children() if p.name == "dtviewer-export"]
    finally:
        d.close()


def test_the_face_demo_opens_in_rig_mode(window, qtbot, face, dialogs):
    """dtviewer --demo face: once solved, the target's rig is built from the source's blendshapes and
    the curves fill."""
    window.open_demo("face")
    assert window.docks["Rig"].isVisible() and window.state.rig is None
    window.state.set_correspondence(face["corr"])
    qtbot.waitUntil(lambda: window.state.rig is not None, timeout=60000)
    np.testing.assert_allclose(window.state.rig.basis, face["rig"].basis, atol=1e-9)
    s = _rig_session(qtbot, window)
    qtbot.waitUntil(lambda: np.isfinite(s.fit).all(), timeout=60000)
    qtbot.waitUntil(lambda: np.isfinite(window.rig_panel.curves.weights()).all(), timeout=5000)
    assert window.rig_panel.curves.names == window.state.rig.names


# -- dropping a folder: the target's rig or the source poses ------------------------------------


def _drop(window, paths, view):
    """A real drop event of ``paths`` (local file URLs) over the centre of ``view``."""
    from PySide6 import QtGui

    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(p)) for p in paths])
    pos = QtCore.QPointF(view.mapTo(window, view.rect().center()))
    args = (QtCore.Qt.DropAction.CopyAction, mime, QtCore.Qt.MouseButton.NoButton,
            QtCore.Qt.KeyboardModifier.NoModifier)
    # Qt delivers a drop only to the widget that accepted the drag's enter (the drag manager's target)
    with warnings.catch_warnings():          # PySide6 marks the QPoint constructor deprecated, the only one
        warnings.simplefilter("ignore", DeprecationWarning)
        enter = QtGui.QDragEnterEvent(pos.toPoint(), *args)
    QtWidgets.QApplication.sendEvent(window, enter)
    assert enter.isAccepted()
    QtWidgets.QApplication.sendEvent(window, QtGui.QDropEvent(pos, *args))
    QtWidgets.QApplication.processEvents()


def _write_rig_folder(folder, rig, faces, k=6, neutral=False):
    from dtviewer.core.meshio import write_obj

    folder.mkdir()
    for j in range(k):
        write_obj(folder / f"{rig.names[j]}.obj", rig.neutral + rig.basis[j], faces)
    if neutral:
        write_obj(folder / "neutral.obj", rig.neutral, faces)
    return folder


def _click_when_asked(qtbot, label):
    """Click the button ``label`` of the modal question as soon as it is shown; returns its text."""
    seen = {}

    def click():
        box = QtWidgets.QApplication.activeModalWidget()
        if not isinstance(box, QtWidgets.QMessageBox):
            QtCore.QTimer.singleShot(20, click)
            return
        seen["text"] = box.text()
        next(b for b in box.buttons() if b.text().replace("&", "") == label).click()

    QtCore.QTimer.singleShot(0, click)
    return seen


@pytest.mark.parametrize("neutral", [False, True])
def test_dropping_a_rig_folder_loads_the_target_rig_not_poses(window, qtbot, face, tmp_path, dialogs, neutral):
    _open(window, face)
    window.reporter.shown.clear()
    st, scene, rig = window.state, face["scene"], face["rig"]
    folder = _write_rig_folder(tmp_path / "blendshapes", rig, scene.target.faces, neutral=neutral)
    expected = load_target_basis(folder, scene.target)        # what --target-basis FOLDER reads
    _drop(window, [folder], window.right)
    assert window.errors == [] and dialogs.warnings == []
    assert st.rig is not None and st.rig.names == expected.names and set(st.rig.names) == set(rig.names[:6])
    np.testing.assert_array_equal(st.rig.basis, expected.basis)
    assert st.rig_origin == {"path": str(folder)}
    assert st.poses is scene.poses                             # the source poses are untouched
    assert window.docks["Rig"].isVisible()


def test_dropping_a_pose_folder_still_loads_poses(window, qtbot, face, tmp_path, dialogs):
    from dtviewer.core.meshio import write_obj

    _open(window, face)
    window.reporter.shown.clear()
    st, scene = window.state, face["scene"]
    folder = tmp_path / "poses"
    folder.mkdir()
    for k in (2, 5, 7):
        write_obj(folder / f"pose{k:02d}.obj", scene.poses.vertices[k], scene.source.faces)
    _drop(window, [folder], window.right)                      # even over the target view
    assert window.errors == [] and st.rig is None
    assert len(st.poses) == 3
    np.testing.assert_allclose(st.poses.vertices, scene.poses.vertices[[2, 5, 7]], atol=1e-5)


def test_dropping_a_folder_that_fits_source_and_target_asks(window, qtbot, face, tmp_path, dialogs):
    _open(window, face)
    window.reporter.shown.clear()
    st, scene, rig = window.state, face["scene"], face["rig"]
    st.set_mesh("source", scene.target)           # same topology on both sides: the folder could be either
    QtWidgets.QApplication.processEvents()
    folder = _write_rig_folder(tmp_path / "shapes", rig, scene.target.faces, k=3)
    # Cancel: nothing is loaded
    seen = _click_when_asked(qtbot, "Cancel")
    _drop(window, [folder], window.left)
    assert "rig" in seen["text"] and "poses" in seen["text"] and st.rig is None and st.poses is None
    # the artist says: the target's rig
    seen = _click_when_asked(qtbot, "Target rig")
    _drop(window, [folder], window.left)
    assert st.rig is not None and set(st.rig.names) == set(rig.names[:3]) and st.poses is None
    # or: source poses
    st.set_rig(None)
    seen = _click_when_asked(qtbot, "Source poses")
    _drop(window, [folder], window.left)
    assert st.rig is None and st.poses is not None and len(st.poses) == 3
    assert window.errors == []


def test_dropping_a_folder_that_fits_neither_says_so_in_one_line(window, qtbot, face, tmp_path, dialogs):
    from dtviewer.core.meshio import write_obj

    _open(window, face)
    window.reporter.shown.clear()
    st, scene = window.state, face["scene"]
    folder = tmp_path / "other"
    folder.mkdir()
    write_obj(folder / "a.obj", np.eye(3), np.array([[0, 1, 2]]))
    _drop(window, [folder], window.right)
    assert st.rig is None and st.poses is scene.poses
    assert len(window.errors) == 1 and "\n" not in window.errors[0][1]
    assert "3 vertices" in window.errors[0][1] and "neither" in window.errors[0][1]
    # a rig folder of a mesh with another vertex count than the target: named as such
    window.reporter.shown.clear()
    write_obj(folder / "neutral.obj", np.eye(3), np.array([[0, 1, 2]]))
    _drop(window, [folder], window.right)
    assert st.rig is None and len(window.errors) == 1 and "rig" in window.errors[0][1]
    window.reporter.shown.clear()


# -- undo / redo of the rig --------------------------------------------------------------------


def _undo(window, qtbot):
    QTest.keyClick(window, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier)
    QtWidgets.QApplication.processEvents()


def _redo(window, qtbot):
    QTest.keyClick(window, QtCore.Qt.Key.Key_Z, QtCore.Qt.KeyboardModifier.ControlModifier
                   | QtCore.Qt.KeyboardModifier.ShiftModifier)
    QtWidgets.QApplication.processEvents()


def test_undo_and_redo_of_loading_and_unloading_the_rig(window, qtbot, face, dialogs):
    _open(window, face)
    window.reporter.shown.clear()
    st, scene = window.state, face["scene"]
    window.activateWindow()
    window.setFocus()
    markers = list(st.markers)
    window.load_rig(face["rig_path"])
    assert st.rig is not None and "load rig" in window.act["undo"].text()
    s = _rig_session(qtbot, window)
    k = 5
    window.timeline.slider.setValue(k)
    _shown(qtbot, window, k)
    rig_points = np.asarray(window.right.poly.points).copy()
    qtbot.waitUntil(lambda: s.free.cached(k) is not None, timeout=60000)
    # Edit > Undo: no rig, free-vertex mode, the markers untouched
    _undo(window, qtbot)
    assert st.rig is None and st.rig_origin is None and st.markers == markers
    assert window.rig_panel.rig_session() is None and "no rig" in window.rig_panel.info.text()
    free = s.free.cached(k)
    assert free is not None and not np.allclose(free, rig_points, atol=1e-6)
    qtbot.waitUntil(lambda: np.allclose(np.asarray(window.right.poly.points), free, atol=1e-6), timeout=20000)
    # redo: the rig is back and its results are current again (the same session, nothing solved anew)
    _redo(window, qtbot)
    assert st.rig is not None and st.rig_origin == {"path": str(face["rig_path"])}
    assert st.status("rig") == "current" and st.result("rig").value is s
    qtbot.waitUntil(lambda: np.allclose(np.asarray(window.right.poly.points), rig_points, atol=1e-9),
                    timeout=20000)
    # unloading is undoable too
    QTest.mouseClick(window.rig_panel.unload_button, LEFT)
    assert st.rig is None
    _undo(window, qtbot)
    assert st.rig is not None and st.result("rig").value is s
    # a new target unloads the rig in the same undo step as its load
    other = scene.source
    st.set_mesh("target", other)
    assert st.rig is None and st.target is other
    _undo(window, qtbot)
    assert st.target is scene.target and st.rig is not None and st.result("rig").value is s
    assert window.errors == []


def test_undo_of_building_the_rig(window, qtbot, face, dialogs):
    _open(window, face)
    window.reporter.shown.clear()
    st = window.state
    window.build_rig(face["source_rig"])
    qtbot.waitUntil(lambda: st.rig is not None, timeout=120000)
    built = st.rig
    assert "build rig" in window.act["undo"].text() and st.rig_origin == {"built_from": str(face["source_rig"]),
                                                                "correspondence_fingerprint": list(face["corr_fingerprint"])}
    _undo(window, qtbot)
    assert st.rig is None
    _redo(window, qtbot)
    assert st.rig is built
    assert window.errors == []
