"""Which correspondence the window uses when the current one is not the newest: an undo that makes
an older correspondence current again, a correspondence file loaded while a solve runs.  The panel's
report, the colour field and the saved project all follow the current one."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from dtviewer.app import colors
from dtviewer.app.correspondence_panel import REPORT_ROWS

pytestmark = pytest.mark.gui
Ctrl = QtCore.Qt.KeyboardModifier.ControlModifier


def report_texts(corr) -> dict:
    """The panel's Quality rows as they read for ``corr`` (from its report, not from the panel)."""
    out = {}
    for key, _, fmt in REPORT_ROWS:
        value = corr.report.get(key)
        out[key] = fmt.format(value) if value is not None else "-"
    if "coarse" in corr.report and corr.report.get("seconds") is not None:
        out["seconds"] = f"{corr.report['seconds']:.1f} s, decimated copy"
    return out


def shown_texts(panel) -> dict:
    return {key: panel.report_labels[key].text() for key, _, _ in REPORT_ROWS}


def field_colors(st, corr) -> np.ndarray:
    """The target's face colours of the colour field carried by ``corr``."""
    f = colors.smooth_field(st.source.vertices)
    return (colors.transfer_face_colors(colors.face_colors(f, st.source.faces), corr.pairs, st.target.n_faces)
            * 255).astype(np.uint8)


def click_solve(window, qtbot, solved):
    panel = window.corr_panel
    n = len(solved)
    qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not panel.running and len(solved) == n + 1, timeout=120000)
    QtWidgets.QApplication.processEvents()
    return solved[-1]


def open_creature_to_solve(window):
    """The creature demo in the active window (Ctrl+Z goes to it), a short schedule, and the list
    the panel's ``solved`` signal appends to (the caller disconnects it)."""
    window.open_demo("creature")
    window.activateWindow()
    QTest.qWaitForWindowActive(window)
    panel = window.corr_panel
    solved = []
    panel.solved.connect(solved.append)
    panel.schedule.setText("1, 10, 100")
    panel.schedule.editingFinished.emit()
    return window.state, panel, solved


def test_an_undo_that_makes_the_older_correspondence_current_shows_colours_and_saves_it(window, qtbot, tmp_path,
                                                                                        dialogs):
    from dtviewer.core.correspondence import load_correspondence

    st, panel, solved = open_creature_to_solve(window)
    try:
        c1 = click_solve(window, qtbot, solved)
        assert st.correspondence is c1
        st.move_marker(st.markers[0].id, "target", 2000)       # a bad marker: another map
        c2 = click_solve(window, qtbot, solved)
        assert st.correspondence is c2 and len(c1.pairs) != len(c2.pairs)
        assert report_texts(c1) != report_texts(c2)
        qtbot.mouseClick(panel.mode_buttons["field"], QtCore.Qt.MouseButton.LeftButton)
        QtWidgets.QApplication.processEvents()
        np.testing.assert_array_equal(np.asarray(window.right.poly.cell_data["rgb"]), field_colors(st, c2))

        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl)       # the marker goes back: c1 is current
        QtWidgets.QApplication.processEvents()
        assert st.correspondence is c1 and st.status("correspondence") == "current"
        # the panel reports c1, the colour field is c1's
        assert shown_texts(panel) == report_texts(c1)
        assert panel.phase.text() == f"{len(c1.pairs)} triangle pairs"
        np.testing.assert_array_equal(np.asarray(window.right.poly.cell_data["rgb"]), field_colors(st, c1))

        # Save project writes c1, and the project reopens with it current
        proj = tmp_path / "u.dtvproj"
        window.save_project(proj)
        saved = load_correspondence(tmp_path / "u.corr.npz", st.source, st.target)
        np.testing.assert_array_equal(saved.pairs, c1.pairs)
        # redo: c2 is current again; saving again writes c2 (the file no longer holds it)
        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl | QtCore.Qt.KeyboardModifier.ShiftModifier)
        QtWidgets.QApplication.processEvents()
        assert st.correspondence is c2 and shown_texts(panel) == report_texts(c2)
        np.testing.assert_array_equal(np.asarray(window.right.poly.cell_data["rgb"]), field_colors(st, c2))
        window.save_project(proj)
        saved = load_correspondence(tmp_path / "u.corr.npz", st.source, st.target)
        np.testing.assert_array_equal(saved.pairs, c2.pairs)
        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl)
        QtWidgets.QApplication.processEvents()
        window.save_project(proj)
        n_warnings = len(dialogs.warnings)
        window.open_project(proj)
        QtWidgets.QApplication.processEvents()
        assert st.status("correspondence") == "current" and dialogs.warnings[n_warnings:] == []
        np.testing.assert_array_equal(st.correspondence.pairs, c1.pairs)
        assert shown_texts(panel) == report_texts(c1)
    finally:
        panel.solved.disconnect(solved.append)
        window.set_color_mode("plain")
        panel.schedule.setText("1, 10, 100, 1000, 5000, 5000, 5000")
        panel.schedule.editingFinished.emit()


def test_a_project_saved_after_an_undo_reopens_with_the_current_correspondence_not_a_file_overwritten_since(
        window, qtbot, tmp_path, dialogs):
    """Save correspondence writes c1 to x.corr.npz, then c2 (other markers) to the same file; an undo
    makes c1 current: Save project must not point at x.corr.npz, which holds c2 now."""
    from dtviewer.core.correspondence import load_correspondence
    from dtviewer.app.project import read_project

    st, panel, solved = open_creature_to_solve(window)
    x = tmp_path / "x.corr.npz"
    try:
        c1 = click_solve(window, qtbot, solved)
        window.save_correspondence(x)
        st.move_marker(st.markers[0].id, "target", 2000)       # another map
        c2 = click_solve(window, qtbot, solved)
        assert len(c1.pairs) != len(c2.pairs)
        window.save_correspondence(x)
        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl)       # c1 is current again
        QtWidgets.QApplication.processEvents()
        assert st.correspondence is c1 and st.status("correspondence") == "current"
        proj = tmp_path / "p.dtvproj"
        window.save_project(proj)
        referenced = read_project(proj).correspondence
        saved = load_correspondence(referenced, st.source, st.target)
        np.testing.assert_array_equal(saved.pairs, c1.pairs)
        np.testing.assert_array_equal(load_correspondence(x, st.source, st.target).pairs, c2.pairs)
        n_warnings = len(dialogs.warnings)
        window.open_project(proj)
        QtWidgets.QApplication.processEvents()
        assert st.status("correspondence") == "current" and dialogs.warnings[n_warnings:] == []
        np.testing.assert_array_equal(st.correspondence.pairs, c1.pairs)
    finally:
        panel.solved.disconnect(solved.append)
        panel.schedule.setText("1, 10, 100, 1000, 5000, 5000, 5000")
        panel.schedule.editingFinished.emit()


def test_a_correspondence_loaded_while_a_solve_runs_stays_current_and_shown(window, qtbot, tmp_path, demo,
                                                                           dialogs):
    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    corr_file = tmp_path / "creature.corr.npz"
    demo[1].save(corr_file)                     # the default solve settings
    solved = []
    panel.solved.connect(solved.append)
    panel.schedule.setText("1, 10")
    panel.schedule.editingFinished.emit()
    try:
        qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
        assert panel.running
        window.load_correspondence(corr_file)   # its settings become the model's: the solve is out of date
        loaded = st.correspondence
        assert loaded is not None and np.array_equal(loaded.pairs, demo[1].pairs)
        qtbot.waitUntil(lambda: not panel.running and len(solved) == 1, timeout=120000)
        QtWidgets.QApplication.processEvents()
        assert report_texts(solved[0]) != report_texts(loaded)
        # the loaded one is current, shown and said to be; the solve's result is kept out of date
        assert st.correspondence is loaded and st.correspondence_path == corr_file
        assert shown_texts(panel) == report_texts(loaded)
        message = window.statusBar().currentMessage()
        assert message.startswith("the finished solve is out of date (the solve settings changed while it ran)")
        assert "correspondence solved" not in message
    finally:
        panel.solved.disconnect(solved.append)
        panel.schedule.setText("1, 10, 100, 1000, 5000, 5000, 5000")
        panel.schedule.editingFinished.emit()


# -- a rig build that ends after its inputs changed -----------------------------------------------


@pytest.fixture(scope="module")
def face(tmp_path_factory):
    """The face demo, its correspondence, the source rig and a target rig file built from it."""
    from pathlib import Path

    from dtviewer.core.correspondence import correspond
    from dtviewer.core.meshio import write_obj
    from dtviewer.core.subspace import build_target_rig, load_target_basis
    from dtviewer.demos import load_demo

    scene = load_demo("face")
    corr = correspond(scene.source, scene.target, scene.markers)
    root = tmp_path_factory.mktemp("stale-rig")
    src_rig = Path(scene.source.path).with_name("source-rig.npz")
    srig = load_target_basis(src_rig, scene.source, role="source")
    rig = build_target_rig(scene.source, srig, scene.target, corr.pairs)
    rig.save(root / "rig.npz")
    write_obj(root / "target-wide.obj", scene.target.vertices * [1.4, 1.0, 1.0], scene.target.faces)
    return dict(scene=scene, corr=corr, rig=rig, rig_path=root / "rig.npz", source_rig=src_rig,
                wide=root / "target-wide.obj")


@pytest.fixture
def gated_build(monkeypatch):
    """The rig build waits at its start until ``gate.set()``: the test changes the inputs while it
    certainly runs."""
    import threading

    from dtviewer.core import subspace

    gate = threading.Event()
    real = subspace.build_target_rig_iter

    def gated(*args, **kwargs):
        gate.wait(60)
        return (yield from real(*args, **kwargs))

    monkeypatch.setattr(subspace, "build_target_rig_iter", gated)
    yield gate
    gate.set()


def open_face(window, face):
    scene, st = face["scene"], window.state
    st.clear()
    st.set_mesh("source", scene.source)
    st.set_mesh("target", scene.target)
    st.set_poses(scene.poses, [])
    st.set_markers(scene.markers)
    st.set_correspondence(face["corr"])
    window.show_rig_dock()
    QtWidgets.QApplication.processEvents()


def click_build(window, face, monkeypatch):
    """Rig dock > Build from source rig..., the file dialog answering the face's source rig."""
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName",
                        staticmethod(lambda *a, **k: (str(face["source_rig"]), "")))
    panel = window.rig_panel
    QTest.mouseClick(panel.build_button, QtCore.Qt.MouseButton.LeftButton)
    assert panel.building


def test_a_rig_build_that_ends_after_the_target_changed_never_rigs_the_new_target(window, qtbot, face, dialogs,
                                                                                  gated_build, monkeypatch):
    from dtviewer.core.meshio import load_mesh

    open_face(window, face)
    st, panel = window.state, window.rig_panel
    click_build(window, face, monkeypatch)
    window.load_target(face["wide"])          # same topology, another shape
    QtWidgets.QApplication.processEvents()
    gated_build.set()
    qtbot.waitUntil(lambda: not panel.building, timeout=60000)
    QtWidgets.QApplication.processEvents()
    # the old target's rig is not put on the new target; the status bar says why
    wide = load_mesh(face["wide"])
    np.testing.assert_array_equal(st.target.vertices, wide.vertices)
    assert st.rig is None and st.undo_stack.undo_text == "load target"
    assert panel.info.text() == ("building the rig was stopped: the target and the correspondence changed during "
                                 "the build; build it again")
    assert panel.build_button.isEnabled() and window.errors == []


def test_a_rig_build_never_overrides_a_later_unload_or_load_of_the_rig(window, qtbot, face, dialogs, gated_build,
                                                                        monkeypatch):
    open_face(window, face)
    st, panel = window.state, window.rig_panel
    window.load_rig(face["rig_path"])
    loaded = st.rig
    assert loaded is not None and st.rig_origin == {"path": str(face["rig_path"])}
    # build, then Unload while it runs: the rig stays unloaded
    click_build(window, face, monkeypatch)
    QTest.mouseClick(panel.unload_button, QtCore.Qt.MouseButton.LeftButton)
    gated_build.set()
    qtbot.waitUntil(lambda: not panel.building, timeout=60000)
    QtWidgets.QApplication.processEvents()
    assert st.rig is None and st.undo_stack.undo_text == "unload rig"
    assert panel.info.text() == \
        "building the rig was stopped: the loaded rig changed during the build; build it again"
    # build, then load a rig file while it runs: the loaded file stays the rig
    gated_build.clear()
    click_build(window, face, monkeypatch)
    window.load_rig(face["rig_path"])
    gated_build.set()
    qtbot.waitUntil(lambda: not panel.building, timeout=60000)
    QtWidgets.QApplication.processEvents()
    assert st.rig_origin == {"path": str(face["rig_path"])} and st.undo_stack.undo_text == "load rig"
    np.testing.assert_array_equal(st.rig.basis, face["rig"].basis)
    assert window.errors == []


def test_the_model_refuses_a_rig_built_for_other_inputs_or_for_another_target(face):
    from dtviewer.app.state import AppState, StateError
    from dtviewer.core.meshio import load_mesh

    scene, rig = face["scene"], face["rig"]
    st = AppState()
    st.set_mesh("source", scene.source)
    st.set_mesh("target", scene.target)
    st.set_markers(scene.markers)
    st.set_correspondence(face["corr"])
    started = st.rig_build_inputs()
    st.set_mesh("target", load_mesh(face["wide"]))
    with pytest.raises(StateError,
                       match=r"built for other inputs \(the target and the correspondence changed while it was built"):
        st.set_rig(rig, {"built_from": "source-rig.npz"}, built_for=started)
    # without a fingerprint: a rig whose neutral is another mesh of the same topology is refused too
    with pytest.raises(StateError, match="the rig's neutral is not the target"):
        st.set_rig(rig, {"path": "rig.npz"})
    assert st.rig is None
    st.undo()                                  # the demo target again: the build's inputs are back
    assert st.rig_build_inputs() == started
    st.set_rig(rig, {"built_from": "source-rig.npz"}, built_for=started)
    assert st.rig is rig


# -- the neutral-pose check's offered pose while the check runs again ------------------------------


def test_the_offered_source_pose_is_never_taken_from_a_check_of_other_poses(window, qtbot, dialogs, horse,
                                                                            horse_poses):
    from dtviewer.core.check import farthest_point_sample
    from dtviewer.core.errors import DtviewerError
    from dtviewer.core.markers import Markers
    from dtviewer.core.meshio import Mesh, PoseSequence

    panel, st = window.neutral_panel, window.state
    st.clear()
    k = 3                                             # the target is horse pose 3 (same topology)
    st.set_mesh("source", horse)
    st.set_mesh("target", Mesh(horse_poses.vertices[k - 1], horse.faces, name="horse-posed"))
    st.set_poses(horse_poses, [])
    idx = farthest_point_sample(horse.vertices, 107)
    st.set_markers(Markers(np.stack([idx, idx], axis=1)))
    qtbot.waitUntil(lambda: not panel.busy and panel.result is not None, timeout=60000)
    QtWidgets.QApplication.processEvents()
    name = horse_poses.names[k - 1]
    assert panel.best_button.isEnabled() and panel.best_button.text() == f"Use pose {k} ({name}) as source reference"
    # the same poses in reverse order: pose 3 is another pose now; while the check runs again the
    # button is disabled and the old index is never applied
    n = len(horse_poses)
    st.set_poses(PoseSequence(horse_poses.vertices[::-1].copy(), horse_poses.names[::-1],
                              horse_poses.paths[::-1]), [])
    QtWidgets.QApplication.processEvents()
    assert not panel.best_button.isEnabled()
    QTest.mouseClick(panel.best_button, QtCore.Qt.MouseButton.LeftButton)
    assert st.source is horse and st.undo_stack.undo_text == "load poses"
    with pytest.raises(DtviewerError, match="the neutral-pose check is out of date"):
        panel.use_best_pose()
    assert st.source is horse
    # the new check offers the same pose under its new number, and a click takes it
    qtbot.waitUntil(lambda: not panel.busy and panel.best_button.isEnabled(), timeout=60000)
    assert panel.best_button.text() == f"Use pose {n - k + 1} ({name}) as source reference"
    QTest.mouseClick(panel.best_button, QtCore.Qt.MouseButton.LeftButton)
    np.testing.assert_array_equal(st.source.vertices, horse_poses.vertices[k - 1])
    assert st.source_origin == (n - k, horse.path)
