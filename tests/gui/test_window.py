"""The main window under Xvfb: picking, table, undo, mirror, errors, solve, project, screenshot."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import Mesh, write_obj
from meshes import cylinder, gidx, grid, sym_grid

pytestmark = pytest.mark.gui


def project_vertex(view, point):
    """Widget pixel of world ``point`` in ``view`` (after a render)."""
    view.canvas.draw()
    return view.from_world(np.asarray(point, float))




def load_grids(window):
    st = window.state
    st.clear()
    window.errors.clear()
    st.set_mesh("source", sym_grid(8, 6))
    st.set_mesh("target", sym_grid(10, 4, scale=1.5))
    st.undo_stack.clear()
    st.mark_clean()
    for view in window.views.values():
        view.plotter.view_xy()
    QtWidgets.QApplication.processEvents()


def click_vertex(qtbot, view, vertex):
    pt = project_vertex(view, view.mesh.vertices[vertex])
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, pos=pt)
    QtWidgets.QApplication.processEvents()


def table_rows(window):
    model = window.markers_panel.model
    return [tuple(model.data(model.index(r, c)) for c in range(4)) for r in range(model.rowCount())]


def test_click_on_each_view_adds_exactly_that_pair(window, qtbot, dialogs):
    load_grids(window)
    s, t = gidx(3, 2, 6), gidx(6, 3, 4)
    click_vertex(qtbot, window.left, s)
    assert window.state.pending == ("source", s)
    assert window.left.plotter.actors.get("selected-markers") is not None     # pending glyph drawn
    click_vertex(qtbot, window.right, t)
    assert table_rows(window) == [(0, "", s, t)]
    assert window.state.pending is None and window.state.selected == 0
    for view in window.views.values():
        assert "selected-markers" in view.plotter.actors and view.canvas.labels() == ["0"]
    s2, t2 = gidx(5, 4, 6), gidx(2, 1, 4)
    click_vertex(qtbot, window.right, t2)         # target first
    click_vertex(qtbot, window.left, s2)
    assert table_rows(window) == [(0, "", s, t), (1, "", s2, t2)]
    assert dialogs.warnings == []

    window.act["undo"].trigger()
    assert table_rows(window) == [(0, "", s, t)]
    window.act["undo"].trigger()
    assert table_rows(window) == []
    window.act["redo"].trigger()
    window.act["redo"].trigger()
    assert table_rows(window) == [(0, "", s, t), (1, "", s2, t2)]


def test_drag_rotates_and_does_not_pick(window, qtbot):
    load_grids(window)
    view = window.left
    pt = project_vertex(view, view.mesh.vertices[gidx(4, 3, 6)])
    qtbot.mousePress(view.widget, Qt.MouseButton.LeftButton, pos=pt)
    qtbot.mouseMove(view.widget, pt + QtCore.QPoint(40, 25))
    qtbot.mouseRelease(view.widget, Qt.MouseButton.LeftButton, pos=pt + QtCore.QPoint(40, 25))
    assert window.state.pending is None and window.state.markers == []


def test_rename_in_table_delete_and_undo(window, qtbot):
    load_grids(window)
    window.state.add_marker(1, 2)
    model = window.markers_panel.model
    assert model.setData(model.index(0, 1), "nose")
    assert table_rows(window) == [(0, "nose", 1, 2)]
    window.markers_panel.table.selectRow(0)
    assert window.state.selected == 0
    window.act["delete"].trigger()
    assert table_rows(window) == []
    window.act["undo"].trigger()
    assert table_rows(window) == [(0, "nose", 1, 2)]
    window.act["undo"].trigger()
    assert table_rows(window) == [(0, "", 1, 2)]


def test_repick_moves_the_end_by_click(window, qtbot):
    load_grids(window)
    window.state.add_marker(gidx(1, 1, 6), gidx(1, 1, 4))
    window.markers_panel.table.selectRow(0)
    window.markers_panel.repick_target.click()
    new = gidx(7, 2, 4)
    click_vertex(qtbot, window.right, new)
    assert table_rows(window) == [(0, "", gidx(1, 1, 6), new)]


def test_mirror_button_creates_the_partner(window, qtbot):
    load_grids(window)
    window.state.add_marker(gidx(2, 3, 6), gidx(1, 2, 4), "left_eye")
    window.markers_panel.table.selectRow(0)
    window.markers_panel.mirror_button.click()
    assert table_rows(window) == [(0, "left_eye", gidx(2, 3, 6), gidx(1, 2, 4)),
                                  (1, "right_eye", gidx(6, 3, 6), gidx(9, 2, 4))]
    window.act["undo"].trigger()
    assert len(table_rows(window)) == 1


def test_hover_shows_mesh_and_vertex(window, qtbot):
    load_grids(window)
    v = gidx(4, 2, 6)
    pt = project_vertex(window.left, window.left.mesh.vertices[v])
    qtbot.mouseMove(window.left.widget, pt)
    qtbot.waitUntil(lambda: f"vertex {v}" in window.hover_label.text(), timeout=2000)
    assert window.hover_label.text().startswith("source grid8x6")


def test_bad_files_give_a_dialog_not_a_traceback(window, tmp_path, dialogs):
    load_grids(window)
    bad = tmp_path / "broken.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 7\n")
    window.guard("Open", window.load_any, [bad], "source")
    window.guard("Open", window.load_any, [tmp_path / "missing.ply"], "target")
    cons = tmp_path / "m.cons"
    cons.write_text("1\n99999, 0\n")
    window.guard("Open", window.load_any, [cons])
    window.guard("Open", window.load_any, [tmp_path / "notes.txt"])
    texts = [t for _, t in dialogs.warnings]
    assert len(texts) == 4
    assert "broken.obj" in texts[0] and "missing.ply: no such file" in texts[1]
    assert "m.cons" in texts[2] and "source vertex 99999" in texts[2]
    assert "unknown file kind" in texts[3]
    assert window.state.source.name == "grid8x6"        # nothing was replaced


def test_unsaved_changes_prompt_guards_closing(window, dialogs):
    load_grids(window)
    window.state.add_marker(1, 2)
    window.ask_on_close = True
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Cancel
        event = QtGui.QCloseEvent()
        window.closeEvent(event)
        assert not event.isAccepted() and len(dialogs.questions) == 1
        assert window.maybe_save() is False
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Discard
        assert window.maybe_save() is True
        window.state.mark_clean()
        dialogs.questions.clear()
        assert window.maybe_save() is True and dialogs.questions == []
    finally:
        window.ask_on_close = False


def test_autosave_and_recovery(window, qtbot, dialogs, tmp_path):
    from dtviewer.app.main_window import MainWindow

    load_grids(window)
    window.autosave.clear()                       # an earlier test's session may have been autosaved
    window.state.add_marker(3, 4, "a")
    window.state.add_marker(5, 6)
    qtbot.waitUntil(lambda: window.autosave.read() is not None, timeout=3000)
    assert [(m.source, m.target) for m in window.autosave.read()["markers"]] == [(3, 4), (5, 6)]
    # a "crash": a new window over the same state folder offers to recover
    other = MainWindow(state_dir=window.autosave.folder)
    try:
        other.ask_on_close = False
        other.state.set_mesh("source", sym_grid(8, 6))      # the very meshes the markers were made on
        other.state.set_mesh("target", sym_grid(10, 4, scale=1.5))
        other.user_session = True
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert other.offer_recovery() is True, (dialogs.questions, dialogs.warnings, other.errors)
        assert [(m.source, m.target, m.name) for m in other.state.markers] == [(3, 4, "a"), (5, 6, "")]
        assert "2 markers, made on the meshes loaded now" in dialogs.questions[-1]
    finally:
        other._autosave_timer.stop()
        other.corr_panel.shutdown()
        for view in other.views.values():
            view.close_view()
        other.deleteLater()
    window.state.clear()
    window.autosave.clear()


# ---------------------------------------------------------------------------
# correspondence


def tubes():
    Vs, Fs = cylinder(16, 12, radius=0.3, length=2.0)
    Vt, Ft = cylinder(20, 12, radius=0.36, length=2.3)
    Vt = Vt + np.array([0.4, -0.2, 0.1])
    pairs = [(ring * 16 + js, ring * 20 + jt) for ring in (0, 6, 12) for js, jt in ((0, 0), (8, 10))]
    pairs += [(3 * 16 + 4, 3 * 20 + 5), (9 * 16 + 12, 9 * 20 + 15)]
    return Mesh(Vs, Fs, name="tube-s"), Mesh(Vt, Ft, name="tube-t"), pairs



@pytest.fixture(scope="module")
def tube_files(tmp_path_factory):
    from dtviewer.core.markers import Markers, save_markers

    folder = tmp_path_factory.mktemp("tubes")
    src, tgt, pairs = tubes()
    write_obj(folder / "tube-s.obj", src.vertices, src.faces)
    write_obj(folder / "tube-t.obj", tgt.vertices, tgt.faces)
    save_markers(folder / "tubes.json", Markers(np.array(pairs)))
    return folder


def load_tubes(window, folder):
    st = window.state
    st.clear()
    window.errors.clear()
    window.load_source(folder / "tube-s.obj")
    window.load_target(folder / "tube-t.obj")
    window.load_markers(folder / "tubes.json")
    QtWidgets.QApplication.processEvents()


@pytest.fixture(scope="module")
def solved(window, qapp, tube_files):
    """Solve the tubes once in the window; returns the Correspondence."""
    load_tubes(window, tube_files)
    panel = window.corr_panel
    panel.schedule.setText("1, 10, 100")
    seen = []
    assert panel.solve()
    job = panel.job
    job.progress.connect(lambda p: seen.append((p.phase, p.done, p.total)))
    deadline = QtCore.QDeadlineTimer(60000)
    while panel.running and not deadline.hasExpired():
        qapp.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 50)
    assert not panel.running
    return window.state.correspondence, seen


def test_solve_emits_progress_and_finishes_with_a_map(window, solved):
    corr, seen = solved
    assert corr is not None, window.errors
    assert [p for p, _, _ in seen][:2] == ["align", "markers"] and seen[-1][0] == "map"
    assert seen[-1][1] == seen[-1][2] == 5 + 3                   # 5 + one per w_C step
    assert window.corr_panel.progress_items == len(seen)
    src = window.state.source
    assert corr.pairs.shape[1] == 2 and len(corr.pairs) >= src.n_faces
    assert set(corr.pairs[:, 0]) == set(range(src.n_faces))       # every source triangle matched
    # the overlay over the target shows the final deformed source
    ov = window.right.overlay
    assert ov is not None and np.allclose(ov.points, corr.deformed, atol=1e-5)
    assert window.corr_panel.report_labels["pairs"].text() == str(len(corr.pairs))
    assert window.corr_panel.report_labels["seconds"].toolTip() == "3 steps on the full mesh"
    assert window.corr_panel.report_labels["seconds"].text().endswith(" s")
    assert window.corr_panel.bar.value() == window.corr_panel.bar.maximum()


def test_inspection_colours(window, solved, qtbot):
    from dtviewer.app import colors

    corr, _ = solved
    src, tgt = window.state.source, window.state.target
    window.set_color_mode("field")
    field = colors.smooth_field(src.vertices)
    expect = colors.transfer_face_colors(colors.face_colors(field, src.faces), corr.pairs, tgt.n_faces)
    got = np.asarray(window.right.poly.cell_data["rgb"])
    assert np.abs(got.astype(int) - (expect * 255).astype(np.uint8)).max() <= 1
    assert np.array_equal(window.left.poly.point_data["rgb"], (field * 255).astype(np.uint8))
    window.set_color_mode("unmatched")
    un = np.asarray(window.right.poly.cell_data["rgb"])
    magenta = (un == [255, 0, 255]).all(axis=1)
    assert np.array_equal(magenta, ~colors.matched_mask(corr.pairs, tgt.n_faces, 1))
    window.set_color_mode("heatmap")
    qtbot.waitUntil(lambda: window.state.result("distances") is not None, timeout=20000)
    fit = window.state.result("distances").value
    d = fit.source_distance
    assert d.shape == (src.n_vertices,) and np.isfinite(d).all()
    np.testing.assert_allclose(d, colors.surface_distance(corr.deformed, tgt.vertices, tgt.faces), atol=1e-9)
    np.testing.assert_allclose(fit.target_distance,
                               colors.surface_distance(tgt.vertices, corr.deformed, src.faces), atol=1e-9)
    # both meshes coloured on the absolute scale (red from 1 % of the target's diagonal), a bar on each
    bar = colors.heat_bar(fit.diagonal)
    assert bar.vmax == pytest.approx(0.01 * np.linalg.norm(np.ptp(tgt.vertices, axis=0)))
    for view, dist in ((window.left, d), (window.right, fit.target_distance)):
        assert view.color_mode == "heatmap" and view.colorbar() == bar
        want = (np.clip(colors.heat_colors(dist, bar.vmax), 0, 1) * 255).astype(np.uint8)
        assert np.array_equal(np.asarray(view.poly.point_data["rgb"]), want)
    window.set_color_mode("plain")
    assert window.left.colorbar() is None and window.right.colorbar() is None   # gone with the colouring


def test_project_restores_markers_and_correspondence(window, solved, tmp_path, dialogs):
    corr, _ = solved
    st = window.state
    st.rename_marker(st.markers[0].id, "end")
    markers = [(m.id, m.source, m.target, m.name) for m in st.markers]
    window.set_color_mode("field")
    proj = tmp_path / "proj" / "tubes.dtvproj"
    window.save_project(proj)
    assert not st.dirty and (proj.parent / "tubes.corr.npz").exists()
    assert json.loads(proj.read_text())["correspondence"] == "tubes.corr.npz"
    st.clear()
    window.open_project(proj)
    assert [(m.id, m.source, m.target, m.name) for m in st.markers] == markers
    assert st.correspondence is not None and np.array_equal(st.correspondence.pairs, corr.pairs)
    assert st.view.color_mode == "field" and window.mode_actions["field"].isChecked()
    assert window.right.color_mode == "field"
    # an older (version 1) project loads too
    old = tmp_path / "old.dtvproj"
    old.write_text(json.dumps({"format": "dtviewer-project", "version": 1,
                               "source": str(st.source.path), "target": str(st.target.path), "markers": [[m[1], m[2]] for m in markers]}))
    window.open_project(old)
    assert [(m.source, m.target) for m in st.markers] == [(m[1], m[2]) for m in markers]
    assert st.correspondence is None and dialogs.warnings == []


def test_solve_can_be_cancelled_mid_run(window, qapp, qtbot, tube_files):
    load_tubes(window, tube_files)
    panel = window.corr_panel
    panel.schedule.setText(", ".join(["10"] * 400))
    try:
        assert panel.solve()
        job = panel.job
        with qtbot.waitSignal(job.cancelled, timeout=30000):
            with qtbot.waitSignal(job.progress, timeout=30000):
                pass
            panel.cancel()
        qtbot.waitUntil(lambda: not panel.running, timeout=10000)
    finally:
        from dtviewer.core.correspondence import CorrespondenceParams
        panel.schedule.setText(", ".join(f"{w:g}" for w in CorrespondenceParams().w_closest))
    assert window.state.correspondence is None
    assert 0 < panel.progress_items < 3 + 400
    assert panel.phase.text() == "cancelled" and panel.solve_button.isEnabled()


def test_worker_reports_errors_as_failures(qtbot):
    from dtviewer.app.worker import Job
    from dtviewer.core.errors import DtviewerError
    from dtviewer.core.progress import Progress

    def gen(exc):
        yield Progress("a", 1, 2)
        raise exc

    got = []
    for exc in (DtviewerError("source.obj: broken on purpose"), KeyError("bug")):
        job = Job(lambda exc=exc: gen(exc))
        job.failed.connect(got.append)
        with qtbot.waitSignal(job.done, timeout=5000):
            job.start()
        job.wait()
    assert [(f.user, f.message) for f in got] == [(True, "source.obj: broken on purpose"),
                                                  (False, "KeyError: 'bug'")]
    assert "raise exc" in got[1].details and "Traceback" in got[1].details

    def ok():
        yield Progress("a", 1, 1)
        return 42

    job2 = Job(ok)
    results = []
    job2.finished.connect(results.append)
    with qtbot.waitSignal(job2.done, timeout=5000):
        job2.start()
    job2.wait()
    assert results == [42]


# ---------------------------------------------------------------------------
# demo and screenshot


def non_background_fraction(arr, rect):
    from dtviewer.app.views import BACKGROUND

    x, y, w, h = rect
    region = arr[y:y + h, x:x + w, :3].astype(int)
    bg = (np.array(BACKGROUND) * 255).round().astype(int)
    return float((np.abs(region - bg).sum(axis=2) > 40).mean())


def test_demo_screenshot_shows_both_meshes(window, tmp_path):
    window.open_demo("creature")
    st = window.state
    assert st.source.n_vertices != st.target.n_vertices and len(st.poses) >= 24 and len(st.markers) >= 3
    out = window.save_screenshot(tmp_path / "demo.png")
    img = QtGui.QImage(str(out)).convertToFormat(QtGui.QImage.Format.Format_RGB888)
    assert img.width() == window.width() and img.height() == window.height()
    ptr = img.constBits()
    arr = np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine())[:, : 3 * img.width()]
    arr = arr.reshape(img.height(), img.width(), 3)
    fractions = []
    for view in window.views.values():
        tl = view.widget.mapTo(window, QtCore.QPoint(0, 0))
        fractions.append(non_background_fraction(arr, (tl.x(), tl.y(), view.widget.width(),
                                                         view.widget.height())))
    assert all(f > 0.03 for f in fractions), fractions
    # and the two halves of the whole picture each hold one mesh view
    left_view = window.left.widget.mapTo(window, QtCore.QPoint(0, 0)).x()
    assert left_view < img.width() / 2 < window.right.widget.mapTo(window, QtCore.QPoint(0, 0)).x() \
        + window.right.widget.width()


def test_pose_stepping_moves_the_source(window):
    window.open_demo("creature")
    st = window.state
    window.act["next_pose"].trigger()
    assert st.view.pose_index == 0
    assert np.allclose(window.left.poly.points, st.poses.vertices[0], atol=1e-5)
    window.act["prev_pose"].trigger()
    assert st.view.pose_index == -1
    assert np.allclose(window.left.poly.points, st.source.vertices, atol=1e-5)


def test_drop_loads_by_kind_and_side(window, tmp_path, dialogs):
    from dtviewer.core.markers import Markers, save_markers

    window.state.clear()
    src, tgt = sym_grid(8, 6), sym_grid(10, 4, scale=1.5)
    write_obj(tmp_path / "a.obj", src.vertices, src.faces)
    write_obj(tmp_path / "b.obj", tgt.vertices, tgt.faces)
    save_markers(tmp_path / "m.json", Markers(np.array([[1, 2], [3, 4]]), ["x", "y"]))
    np.savez(tmp_path / "poses.npz", vertices=np.stack([src.vertices, src.vertices + 0.1]))

    def drop(paths, view):
        mime = QtCore.QMimeData()
        mime.setUrls([QtCore.QUrl.fromLocalFile(str(p)) for p in paths])
        centre = view.mapTo(window, view.rect().center())
        event = QtGui.QDropEvent(QtCore.QPointF(centre), Qt.DropAction.CopyAction, mime,
                                 Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier)
        window.dropEvent(event)

    drop([tmp_path / "b.obj"], window.right)
    assert window.state.target.name == "b" and window.state.source is None
    drop([tmp_path / "a.obj"], window.left)
    drop([tmp_path / "poses.npz"], window.left)
    drop([tmp_path / "m.json"], window.right)
    st = window.state
    assert st.source.name == "a" and len(st.poses) == 2
    assert [(m.source, m.target, m.name) for m in st.markers] == [(1, 2, "x"), (3, 4, "y")]
    assert dialogs.warnings == []


def test_linked_cameras_follow_each_other(window):
    load_grids(window)
    window.act["link"].setChecked(True)
    try:
        left = window.left.plotter.renderer.GetActiveCamera()
        assert window.right.plotter.renderer.GetActiveCamera() is left
        left.Azimuth(30)
        assert window.right.plotter.renderer.GetActiveCamera().GetPosition() == left.GetPosition()
    finally:
        window.act["link"].setChecked(False)
    right = window.right.plotter.renderer.GetActiveCamera()
    assert right is not window.left.plotter.renderer.GetActiveCamera()
    before = right.GetPosition()
    window.left.plotter.renderer.GetActiveCamera().Azimuth(40)
    assert right.GetPosition() == before


def test_cli_bad_input_exits_2_without_traceback(tmp_path):
    import os
    import subprocess
    import sys

    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nf 1 2 3\n")
    out = tmp_path / "shot.png"
    proc = subprocess.run([sys.executable, "-m", "dtviewer", "gui", "--source", str(bad), "--screenshot",
                           str(out)], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path)})
    assert proc.returncode == 2, proc.stderr
    assert "bad.obj" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def test_cli_unknown_canvas_in_the_environment_exits_2(tmp_path):
    import os
    import subprocess
    import sys

    out = tmp_path / "shot.png"
    proc = subprocess.run([sys.executable, "-m", "dtviewer", "gui", "--no-demo", "--screenshot", str(out)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path), "DTVIEWER_CANVAS": "vulkan"})
    assert proc.returncode == 2, proc.stderr
    assert "DTVIEWER_CANVAS='vulkan': use one of image, gl" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def test_vtk_key_bindings_do_not_reach_the_views(window, qtbot):
    load_grids(window)
    qtbot.keyClick(window.left.widget, "w")          # VTK would switch every actor to wireframe
    QtWidgets.QApplication.processEvents()
    assert window.left.actor.GetProperty().GetRepresentation() == 2      # still a surface


def test_parameter_widgets_start_at_the_core_defaults(window):
    from dtviewer.app.correspondence_panel import CorrespondencePanel
    from dtviewer.core.correspondence import CorrespondenceParams

    panel = CorrespondencePanel(window.state)
    try:
        got, want = panel.params(), CorrespondenceParams()
        assert got.w_closest == want.w_closest
        assert (got.w_smooth, got.w_identity, got.map_threshold) == (want.w_smooth, want.w_identity,
                                                                     want.map_threshold)
    finally:
        panel.deleteLater()


def test_superseded_jobs_are_kept_and_joined_at_shutdown(qtbot):
    import threading

    from dtviewer.app.worker import Job
    from dtviewer.core.progress import Progress

    release = threading.Event()

    def slow():
        for i in range(1000):
            release.wait(0.01)
            yield Progress("x", i, 1000)
        return "never"

    jobs = [Job(slow) for _ in range(3)]
    for job in jobs:
        job.start()
    del job
    assert all(j in Job.running for j in jobs)
    qtbot.waitUntil(lambda: all(j.thread.isRunning() for j in jobs), timeout=5000)
    Job.shutdown_all(10000)
    assert not Job.running
    assert not any(j.thread.isRunning() for j in jobs)   # cancelled and joined, none left running


def test_back_faces_of_closed_meshes_are_culled_without_changing_the_picture(window):
    window.open_demo("creature")                     # a closed pony and camel
    assert window.state.view.cull_back_faces and window.act["cull"].isChecked()
    assert all(view.closed_surface() and view.culling() for view in window.views.values())
    culled = {side: view.image() for side, view in window.views.items()}
    window.act["cull"].trigger()                     # off: every face drawn
    assert not window.state.view.cull_back_faces
    assert not any(view.culling() for view in window.views.values())
    for side, view in window.views.items():
        full = view.image()
        differ = (np.abs(full.astype(int) - culled[side]).sum(axis=2) > 30).mean()
        assert differ < 0.002, (side, differ)        # the same picture from outside
    window.act["cull"].trigger()                     # on again
    assert all(view.culling() for view in window.views.values())
    window.open_demo("face")                         # open surfaces: their back faces are visible
    assert not any(view.closed_surface() or view.culling() for view in window.views.values())


def test_each_dock_tab_group_has_one_tab_bar_after_a_resize(window, qapp):
    def groups():
        bars = [b for b in window.findChildren(QtWidgets.QTabBar) if b.isVisible()]
        return sorted(tuple(b.tabText(i) for i in range(b.count())) for b in bars)

    size = window.size()
    try:
        for w, h in ((1400, 820), (1250, 700)):
            window.resize(w, h)
            for _ in range(5):
                qapp.processEvents()
            assert groups() == [("Correspondence", "Neutral pose"), ("Markers", "Pins")]
    finally:
        window.resize(size)
        qapp.processEvents()


def test_a_new_window_opens_at_the_size_asked_for(qapp, tmp_path):
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=tmp_path)
    win.ask_on_close = False
    try:
        win.resize(1300, 850)
        win.show()
        qapp.processEvents()
        assert (win.width(), win.height()) == (1300, 850)      # (stacked docks would need more)
    finally:
        win.shutdown()
        win.close()
        win.deleteLater()
        qapp.processEvents()
