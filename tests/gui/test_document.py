"""The document model in the window: out-of-date results are shown and never used, undo brings
inputs and results back together, recovery says what it restores, the window fits the screen,
renames, cameras, screenshots that leave the user's files alone, the internal-error dialog."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.markers import Markers, save_markers

pytestmark = pytest.mark.gui
ROOT = Path(__file__).resolve().parents[2]


def solved_demo(window, demo, qtbot):
    window.open_demo("creature")
    window.state.set_correspondence(demo[1])
    qtbot.waitUntil(lambda: window.playback.session is not None, timeout=30000)
    QtWidgets.QApplication.processEvents()


def test_deleting_a_marker_after_solving_puts_the_correspondence_out_of_date(window, qtbot, demo, dialogs):
    solved_demo(window, demo, qtbot)
    panel, st = window.corr_panel, window.state
    qtbot.waitUntil(lambda: window.timeline.cache_bar.value() == len(st.poses), timeout=30000)
    session = window.playback.session
    pairs = panel.report_labels["pairs"].text()
    assert window.act["export"].isEnabled() and "out of date" not in panel.phase.text()
    st.delete_markers([st.markers[-1].id])
    QtWidgets.QApplication.processEvents()
    # shown as out of date, with one click to recompute
    assert "out of date" in panel.phase.text() and "Solve again" in panel.phase.text()
    assert panel.solve_button.text() == "Solve again" and panel.report.title() == "Quality (out of date)"
    assert panel.report_labels["pairs"].text() == pairs          # the old report, greyed
    # ...and never used: no transfer, no export, no colour field from it, no overlay
    assert not window.playback.active and window.timeline.cache_bar.value() == 0
    assert window.timeline.solve_button.isVisibleTo(window.timeline)
    assert not window.act["export"].isEnabled()
    window.set_pose(3)
    np.testing.assert_array_equal(np.asarray(window.right.poly.points), st.target.vertices)
    window.set_pose(-1)
    assert window.right.overlay is None
    window.set_color_mode("field")
    assert "rgb" not in window.right.poly.cell_data                 # the target stays plain
    with pytest.raises(ValueError, match="out of date"):
        window.export_dialog().plan()
    # undo: the markers and the correspondence that was made from them come back, with the same
    # factorized transfer (no new build)
    builds = window.playback.builds
    window.act["undo"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is demo[1] and "out of date" not in panel.phase.text()
    assert window.act["export"].isEnabled() and "rgb" in window.right.poly.cell_data
    qtbot.waitUntil(lambda: window.playback.session is session, timeout=10000)
    assert window.playback.builds == builds
    window.set_color_mode("plain")


def test_other_markers_over_a_solve_then_the_saved_project_reopens_out_of_date(window, qtbot, demo, tmp_path,
                                                                                dialogs):
    scene = demo[0]
    window.open_demo("creature")
    st = window.state
    st.set_markers(Markers(scene.markers.pairs[:5], scene.markers.names[:5]))
    window.corr_panel.schedule.setText("1, 10")
    try:
        window.corr_panel.solve()
        qtbot.waitUntil(lambda: not window.corr_panel.running, timeout=60000)
    finally:
        window.corr_panel.schedule.setText("1, 10, 100, 1000, 5000, 5000, 5000")
    assert st.correspondence is not None
    all_markers = tmp_path / "all.json"
    save_markers(all_markers, scene.markers)
    window.load_markers(all_markers)
    assert st.correspondence is None and st.status("correspondence") == "stale"
    assert "out of date (the markers changed)" in window.corr_panel.phase.text()
    assert any("out of date" in text for text in dialogs.warnings[-1:][0]), dialogs.warnings   # said at once
    proj = tmp_path / "p.dtvproj"
    window.save_project(proj)
    window.open_project(proj)
    # reopened: the correspondence is there, out of date, and the panel offers to solve again
    assert st.status("correspondence") == "stale" and st.correspondence is None
    assert "Solve again" in window.corr_panel.phase.text()
    assert "press Solve" in dialogs.warnings[-1][1] and "dtviewer correspond" not in dialogs.warnings[-1][1]


def write_mesh_files(folder):
    from dtviewer.core.meshio import write_obj
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    write_obj(folder / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(folder / "tgt.obj", scene.target.vertices, scene.target.faces)
    return scene


def test_recovery_says_what_it_restores_and_never_replaces_loaded_meshes_silently(qapp, qtbot, tmp_path, dialogs):
    from dtviewer.app.main_window import MainWindow
    from dtviewer.core.meshio import write_obj

    scene = write_mesh_files(tmp_path)
    state_dir = tmp_path / "state"
    # the untouched demo autosaves nothing
    first = MainWindow(state_dir=state_dir)
    first.ask_on_close = False
    first.open_demo("creature")
    qtbot.wait(3 * 400)
    assert not first.autosave.path.exists()
    # a session with edits, then a "crash" (no clean close)
    first.load_source(tmp_path / "src.obj")
    first.load_target(tmp_path / "tgt.obj")
    first.state.set_markers([], "clear markers")
    first.state.add_marker(10, 20, "a")
    first.state.pins.add(5)
    qtbot.waitUntil(lambda: first.autosave.path.exists(), timeout=3000)
    first._autosave_timer.stop()
    # the next launch with other meshes on the command line
    other = tmp_path / "other.obj"
    write_obj(other, scene.target.vertices * 2.0, scene.target.faces)
    second = MainWindow(state_dir=state_dir)
    second.ask_on_close = False
    try:
        second.load_source(tmp_path / "src.obj")
        second.load_target(other)
        poses = tmp_path / "poses.npz"
        np.savez(poses, vertices=scene.poses.vertices[:3])
        second.load_poses([poses])
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery()
        text = dialogs.questions[-1]
        assert "1 marker and 1 pin" in text and "src.obj" in text and "tgt.obj" in text
        assert "It replaces the source src and the target other loaded now" in text
        st = second.state
        assert st.target.path.name == "tgt.obj" and [(m.source, m.target) for m in st.markers] == [(10, 20)]
        assert st.pins.vertices() == [5]
        restored = second.autosave.path.read_text()        # the restored work, this window's autosave now
        # one undo brings back what was loaded, poses included
        second.act["undo"].trigger()
        assert st.target.path == other and st.poses is not None and len(st.poses) == 3 and st.markers == []
        # with the very meshes loaded, only the markers and pins are restored onto them
        second.state.clear()                # clean: nothing unsaved, so no autosave of its own
        assert not second.autosave.path.exists()
        second.load_source(tmp_path / "src.obj")
        second.load_target(tmp_path / "tgt.obj")
        second._autosave_timer.stop()
        second.autosave.path.write_text(restored)           # as if the restored work had crashed again
        assert second.offer_recovery()
        assert "made on the meshes loaded now" in dialogs.questions[-1]
        assert st.source.path.name == "src.obj" and [(m.source, m.target) for m in st.markers] == [(10, 20)]
    finally:
        for w in (first, second):
            w.shutdown()
            w.deleteLater()
        qapp.processEvents()


RENAME_PROBE = r"""
import sys
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest
from dtviewer.app.main_window import MainWindow
from dtviewer.core.meshio import Mesh
sys.path.insert(0, "tests")
from meshes import grid
app = QtWidgets.QApplication([])
win = MainWindow(state_dir=sys.argv[1])
win.ask_on_close = False
win.show()
app.processEvents()
V, F = grid(8, 6)
win.state.set_mesh("source", Mesh(V, F, name="a"))
win.state.set_mesh("target", Mesh(V * 1.5, F, name="b"))
win.state.add_marker(1, 2)
win.state.add_marker(3, 4)
app.processEvents()
table = win.markers_panel.table
win.activateWindow()
app.processEvents()
# as an artist does: select the name cell, F2, type, Enter
table.setCurrentIndex(win.markers_panel.model.index(0, 1))
table.setFocus()
QTest.keyClick(table, Qt.Key.Key_F2)
app.processEvents()
editors = [e for e in table.viewport().findChildren(QtWidgets.QLineEdit) if e.isVisible()]
assert len(editors) == 1, editors
QTest.keyClicks(editors[0], "nose")
QTest.keyClick(editors[0], Qt.Key.Key_Return)
app.processEvents()
QTest.qWait(200)
print("NAMES", [m.name for m in win.state.markers])
win.shutdown()
"""


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
def test_renaming_a_marker_in_the_table_gives_no_qt_warning(tmp_path):
    proc = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24", sys.executable, "-c", RENAME_PROBE,
                           str(tmp_path)], capture_output=True, text=True, timeout=240, cwd=ROOT,
                          env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr
    assert "NAMES ['nose', '']" in proc.stdout
    assert "does not belong to this view" not in proc.stderr, proc.stderr


def test_the_camera_and_centre_on_selection_come_back_from_the_project(window, qtbot, demo, tmp_path):
    window.open_demo("creature")
    window.markers_panel.center.setChecked(False)
    for view in window.views.values():
        view.plotter.renderer.GetActiveCamera().Azimuth(40)
        view.plotter.renderer.GetActiveCamera().Zoom(1.7)
    cams = {side: view.camera() for side, view in window.views.items()}
    proj = tmp_path / "cam.dtvproj"
    window.save_project(proj)
    window.reset_cameras()
    window.markers_panel.center.setChecked(True)
    window.open_project(proj)
    assert not window.markers_panel.center.isChecked() and not window.state.view.center_on_selection
    assert not window.act["center_on_selection"].isChecked()
    for side, view in window.views.items():
        got = view.camera()
        for key in ("position", "focal_point", "view_up"):
            np.testing.assert_allclose(got[key], cams[side][key], rtol=0, atol=1e-9)
        assert got["view_angle"] == pytest.approx(cams[side]["view_angle"])
    window.markers_panel.center.setChecked(True)


def run_gui(args, env_extra, screen="1920x1080x24", timeout=240):
    env = {**os.environ, **env_extra}
    cmd = ["xvfb-run", "-a", "-s", f"-screen 0 {screen}", sys.executable, "-m", "dtviewer", "gui", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
def test_screenshot_mode_never_touches_the_autosave_or_recent_files(tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    autosave = state / "session-autosave.json"
    recent = state / "recent.json"
    autosave.write_text('{"the user": "s own unsaved work"}')
    recent.write_text(json.dumps(["/somewhere/horse.obj"]))
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (autosave, recent)}
    scene_dir = tmp_path / "scene"
    scene_dir.mkdir()
    write_mesh_files(scene_dir)
    out = tmp_path / "shot.png"
    proc = run_gui(["--source", str(scene_dir / "src.obj"), "--target", str(scene_dir / "tgt.obj"),
                    "--screenshot", str(out)], {"DTVIEWER_STATE_DIR": str(state)})
    assert proc.returncode == 0, proc.stderr
    assert out.exists()
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (autosave, recent)} == before
    assert sorted(p.name for p in state.iterdir()) == ["recent.json", "session-autosave.json"]


LAYOUT_PROBE = r"""
import json, sys
from PySide6 import QtWidgets
from dtviewer.app.main_window import MainWindow
app = QtWidgets.QApplication([])
win = MainWindow(state_dir=sys.argv[1])
win.ask_on_close = False
win.show()
app.processEvents()
win.open_demo("creature")
for _ in range(5):
    app.processEvents()
avail = win.screen().availableGeometry()
frame = win.frameGeometry()
out = {"fits": avail.contains(frame), "size": [win.width(), win.height()], "avail": [avail.width(), avail.height()],
       "problems": []}
def check(widget, where):
    # every control of a visible dock is inside the window, inside its dock's viewport, and no two
    # sibling controls overlap
    top = widget.mapTo(win, widget.rect().topLeft())
    kids = [w for w in widget.findChildren(QtWidgets.QWidget) if w.isVisibleTo(win) and w.isVisible()
            and isinstance(w, (QtWidgets.QAbstractButton, QtWidgets.QAbstractSpinBox, QtWidgets.QSlider,
                               QtWidgets.QLineEdit, QtWidgets.QComboBox, QtWidgets.QProgressBar,
                               QtWidgets.QAbstractItemView))]
    for w in kids:
        r = w.geometry(); r.moveTopLeft(w.mapTo(win, w.rect().topLeft()))
        if not win.rect().contains(r):
            out["problems"].append(f"{where}: {type(w).__name__} {w.objectName() or getattr(w, 'text', lambda: '')()} outside the window {r}")
    for i, a in enumerate(kids):
        for b in kids[i + 1:]:
            if a.parentWidget() is not b.parentWidget():
                continue
            ra, rb = a.geometry(), b.geometry()
            if ra.intersects(rb) and not (a.isAncestorOf(b) or b.isAncestorOf(a)):
                out["problems"].append(f"{where}: {type(a).__name__} overlaps {type(b).__name__}")
for title, dock in win.docks.items():
    if dock.isVisible() and not dock.visibleRegion().isEmpty():
        check(dock.widget(), title)
        w = dock.widget()
        inner = w.widget() if isinstance(w, QtWidgets.QScrollArea) else w
        if isinstance(w, QtWidgets.QScrollArea) and inner.minimumSizeHint().width() > w.viewport().width() + 1:
            out["problems"].append(f"{title}: cut horizontally ({inner.minimumSizeHint().width()} > {w.viewport().width()})")
for view in win.views.values():
    r = view.title.geometry(); r.moveTopLeft(view.title.mapTo(win, view.title.rect().topLeft()))
    if not win.rect().contains(r) or view.widget.height() < 200 or view.widget.width() < 200:
        out["problems"].append(f"{view.side} view too small or cut: {view.widget.size()}")
# long labels do not widen the window
w0 = win.width()
win.neutral_panel.best_button.setText("Use pose 1 (horse-reference, score 21.1) as source reference" * 2)
win.views["target"].title.setText("Target: " + "a-very-long-mesh-name-" * 8)
for _ in range(5):
    app.processEvents()
out["widened"] = win.width() - w0
win.save_screenshot(sys.argv[2])
win.shutdown()
print("RESULT " + json.dumps(out))
"""


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
@pytest.mark.parametrize("screen", ["1366x768", "1920x1080"])
def test_the_default_window_fits_the_screen_and_no_control_is_cut_or_overlaps(tmp_path, screen):
    shot = tmp_path / f"window-{screen}.png"
    proc = subprocess.run(["xvfb-run", "-a", "-s", f"-screen 0 {screen}x24", sys.executable, "-c", LAYOUT_PROBE,
                           str(tmp_path), str(shot)], capture_output=True, text=True, timeout=240,
                          env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path)}, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert out["fits"], out
    assert out["problems"] == [], out["problems"]
    assert out["widened"] == 0
    if screen == "1366x768":
        assert out["size"][0] <= 1366 and out["size"][1] <= 768


def test_an_internal_error_shows_a_dialog_with_details_to_copy_and_a_log(window, tmp_path, monkeypatch, qapp):
    from dtviewer.core.errors import DtviewerError

    log = tmp_path / "errors.log"
    monkeypatch.setenv("DTVIEWER_LOG", str(log))
    shown = len(window.errors)

    def bug():
        return {}["missing"]

    monkeypatch.setattr(QtWidgets.QMessageBox, "warning", staticmethod(lambda *a, **k: None))
    window.guard("Solve", bug)
    dialog = window.reporter.last_dialog
    assert dialog is not None and dialog.isVisible()
    assert window.errors[shown:] == [("Internal error", "internal error: KeyError: 'missing'")]
    assert "KeyError" in log.read_text() and "return {}[\"missing\"]" in log.read_text()
    # the command line's log entry (one log helper, dtviewer.core.errors): version, what was done
    from dtviewer import __version__

    assert f"dtviewer {__version__} internal error" in log.read_text() and "while: viewer: Solve" in log.read_text()
    dialog.copy_button.click()
    assert "Traceback" in qapp.clipboard().text() and "KeyError" in qapp.clipboard().text()
    dialog.close()
    # a user-facing error is its one line, no traceback, no log entry
    window.guard("Open", lambda: (_ for _ in ()).throw(DtviewerError("horse.obj: no faces; export triangles")))
    assert window.errors[-1] == ("Open", "horse.obj: no faces; export triangles")
    assert log.read_text().count("\n--- ") + log.read_text().startswith("--- ") == 1   # one entry


def type_into(qtbot, widget, text):
    """Select the field's text, type ``text`` and press Enter (as a user edits a parameter)."""
    line = widget.lineEdit() if isinstance(widget, QtWidgets.QAbstractSpinBox) else widget
    line.setFocus()
    line.selectAll()
    qtbot.keyClicks(line, text)
    qtbot.keyClick(line, Qt.Key.Key_Return)
    QtWidgets.QApplication.processEvents()


def test_changing_a_solve_setting_puts_the_correspondence_out_of_date_and_one_click_recomputes(window, qtbot,
                                                                                               demo, dialogs):
    solved_demo(window, demo, qtbot)
    panel, st = window.corr_panel, window.state
    window.docks["Correspondence"].raise_()
    assert st.correspondence is demo[1] and window.act["export"].isEnabled()
    type_into(qtbot, panel.w_smooth, "2")
    # shown as out of date, never used
    assert st.status("correspondence") == "stale" and st.correspondence is None
    assert "out of date (the solve settings changed)" in panel.phase.text()
    assert panel.solve_button.text() == "Solve again" and panel.report.title() == "Quality (out of date)"
    assert not window.act["export"].isEnabled() and not window.playback.active
    with pytest.raises(ValueError, match="out of date"):
        window.export_dialog().plan()
    type_into(qtbot, panel.schedule, "1, 10")            # a short solve
    assert st.correspondence_params.w_smooth == 2.0 and st.correspondence_params.w_closest == (1.0, 10.0)
    # one click recomputes with the new settings
    qtbot.mouseClick(panel.solve_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not panel.running and st.correspondence is not None, timeout=120000)
    corr = st.correspondence
    assert corr is not demo[1] and corr.params["w_smooth"] == 2.0 and corr.params["w_closest"] == [1.0, 10.0]
    assert "out of date" not in panel.phase.text() and window.act["export"].isEnabled()
    # undo the two edits: the first correspondence is current again, the widgets show its settings
    window.act["undo"].trigger()
    window.act["undo"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is demo[1]
    assert panel.w_smooth.value() == 1.0 and panel.schedule.text() == "1, 10, 100, 1000, 5000, 5000, 5000"


def test_loading_a_correspondence_made_with_other_markers_loads_it_out_of_date(window, qtbot, demo, tmp_path,
                                                                              dialogs, monkeypatch):
    from dtviewer.app import files

    scene, corr = demo
    saved = tmp_path / "creature.corr.npz"
    corr.save(saved)
    window.open_demo("creature")
    st = window.state
    st.set_markers(Markers(scene.markers.pairs[:5], scene.markers.names[:5]))
    monkeypatch.setattr(files, "ask", lambda *a, **k: str(saved))
    shown = len(window.errors)
    window.act["load_corr"].trigger()                  # File > Load correspondence...
    QtWidgets.QApplication.processEvents()
    # not refused: loaded, out of date, and said so at once
    assert window.errors[shown:] == []
    res = st.latest("correspondence")
    assert res is not None and np.array_equal(res.value.pairs, corr.pairs)
    assert st.status("correspondence") == "stale" and st.correspondence is None
    title, text = dialogs.warnings[-1]
    assert title == "Out of date" and "made with other markers than the 5 loaded" in text
    assert "Load the markers it was made with" in text and "Solve again" in text
    assert "out of date (the markers changed)" in window.corr_panel.phase.text()
    assert not window.act["export"].isEnabled() and not window.playback.active
    # the markers it was made with make it current
    all_markers = tmp_path / "all.json"
    save_markers(all_markers, scene.markers)
    window.load_markers(all_markers)
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is res.value and window.act["export"].isEnabled()
    # with no markers loaded it is used as it is, and the markers it was made with keep it current
    st.set_markers(Markers())
    window.act["load_corr"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is not None and np.array_equal(st.correspondence.pairs, corr.pairs)
    loaded = st.correspondence
    window.load_markers(all_markers)
    assert st.correspondence is loaded
    st.delete_markers([st.markers[-1].id])                    # an edit: out of date
    assert st.status("correspondence") == "stale"
