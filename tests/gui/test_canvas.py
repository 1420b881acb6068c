"""The two canvases (dtviewer.app.canvas) under Xvfb.

The image canvas shows exactly the frame VTK rendered, with labels at their points. A click
picks and a drag rotates. The GL canvas behind the same interface draws and picks too.
"""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import Mesh
from hosts import hosted
from meshes import grid

pytestmark = pytest.mark.gui


def bumpy_grid() -> Mesh:
    V, F = grid(10, 8)
    V[:, 2] = 0.25 * np.sin(2.0 * V[:, 0]) * np.cos(2.5 * V[:, 1])
    return Mesh(V, F, name="bumpy")


def shown_view(qapp, kind):
    """A MeshView of canvas ``kind`` in a shown top-level window, showing a bumpy grid."""
    from dtviewer.app.views import MeshView

    v = MeshView("target", canvas=kind)
    with hosted(qapp, [v], (520, 440)):
        v.set_mesh(bumpy_grid())
        v.plotter.view_xy()
        v.render_now()
        qapp.processEvents()
        yield v


@pytest.fixture(params=["image", "gl"])
def view(request, qapp):
    yield from shown_view(qapp, request.param)


@pytest.fixture
def image_view(qapp):
    """The image canvas only: its frame and labels are painted by the widget itself (the GL
    canvas's frame is composed by Qt and its labels are VTK's)."""
    yield from shown_view(qapp, "image")


def qimage_to_array(img: QtGui.QImage) -> np.ndarray:
    img = img.convertToFormat(QtGui.QImage.Format.Format_RGB888)
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
    return arr[:, : 3 * img.width()].reshape(img.height(), img.width(), 3).copy()


def settle(view) -> None:
    view.render_now()
    for _ in range(3):
        QtWidgets.QApplication.processEvents()


def test_render_window_follows_the_widget_size(view, qapp):
    w = view.widget
    ratio = w.devicePixelRatioF()
    assert tuple(view.plotter.render_window.GetSize()) == (round(w.width() * ratio), round(w.height() * ratio))
    w.window().resize(600, 380)
    qapp.processEvents()
    settle(view)
    assert tuple(view.plotter.render_window.GetSize()) == (round(w.width() * ratio), round(w.height() * ratio))


def test_image_canvas_paints_exactly_the_rendered_frame(image_view):
    view = image_view
    settle(view)
    rendered = view.image()                       # VTK's own read-back of the frame
    assert view.canvas.frame().shape == rendered.shape
    assert np.array_equal(view.canvas.frame(), rendered)
    on_screen = qimage_to_array(view.widget.grab().toImage())
    assert on_screen.shape == rendered.shape
    # exact on a 24-bit screen; pytest-xvfb's default 16-bit screen keeps 5-6 bits per channel
    tolerance = 0 if view.widget.screen().depth() >= 24 else 8
    assert np.abs(on_screen.astype(int) - rendered).max() <= tolerance
    # and the picture holds the mesh: plenty of non-background pixels
    bg = np.round(np.array(view.plotter.background_color.float_rgb) * 255)
    assert (np.abs(rendered.astype(int) - bg).sum(axis=2) > 40).mean() > 0.2


def test_click_picks_the_vertex_under_the_cursor(view, qtbot):
    mesh = view.mesh
    hits = []
    view.vertex_clicked.connect(hits.append)
    interior = (10, 37, 88, 50)           # (a click exactly on the mesh's border may miss it)
    for vertex in interior:
        settle(view)
        pt = view.from_world(mesh.vertices[vertex])
        qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, pos=pt)
        QtWidgets.QApplication.processEvents()
    assert hits == list(interior)


def test_a_click_that_changes_nothing_renders_no_frame(image_view, qtbot):
    """The click reaches the view (a pick) but not VTK's camera, whose end would render a frame
    (a full frame of a million-triangle mesh); a drag still rotates (the next test)."""
    view = image_view
    settle(view)
    frames = []
    view.plotter.render_window.AddObserver("EndEvent", lambda *_: frames.append(1))
    pos0, _ = camera(view)
    hits = []
    view.vertex_clicked.connect(hits.append)
    pt = view.from_world(view.mesh.vertices[37])
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, pos=pt)
    QtWidgets.QApplication.processEvents()
    assert hits == [37] and frames == []
    assert np.array_equal(camera(view)[0], pos0)


def camera(view):
    cam = view.plotter.renderer.GetActiveCamera()
    return np.array(cam.GetPosition()), np.array(cam.GetFocalPoint())


def test_drag_rotates_about_the_focal_point_and_wheel_zooms(view, qtbot):
    settle(view)
    pos0, focal0 = camera(view)
    hits = []
    view.vertex_clicked.connect(hits.append)
    start = QtCore.QPoint(view.widget.width() // 2, view.widget.height() // 2)
    qtbot.mousePress(view.widget, Qt.MouseButton.LeftButton, pos=start)
    for k in range(1, 6):
        qtbot.mouseMove(view.widget, start + QtCore.QPoint(12 * k, 5 * k))
    qtbot.mouseRelease(view.widget, Qt.MouseButton.LeftButton, pos=start + QtCore.QPoint(60, 25))
    QtWidgets.QApplication.processEvents()
    pos1, focal1 = camera(view)
    assert hits == []                                        # a drag is not a pick
    assert np.linalg.norm(pos1 - pos0) > 0.05 * np.linalg.norm(pos0 - focal0)   # it moved
    assert np.allclose(focal1, focal0, atol=1e-12)           # about the same focal point
    assert np.isclose(np.linalg.norm(pos1 - focal1), np.linalg.norm(pos0 - focal0), rtol=1e-9)
    wheel = QtGui.QWheelEvent(QtCore.QPointF(start), QtCore.QPointF(view.widget.mapToGlobal(start)),
                              QtCore.QPoint(0, 0), QtCore.QPoint(0, 120), Qt.MouseButton.NoButton,
                              Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase, False)
    QtWidgets.QApplication.sendEvent(view.widget, wheel)
    pos2, focal2 = camera(view)
    assert np.linalg.norm(pos2 - focal2) < 0.95 * np.linalg.norm(pos1 - focal1)   # closer


def test_labels_sit_on_their_vertices_and_follow_a_pose(image_view):
    view = image_view
    vertices = [3, 40, 77]
    view.set_markers([(v, i, "committed") for i, v in enumerate(vertices)])
    settle(view)
    assert view.canvas.labels() == ["0", "1", "2"]

    def expected(points):
        out = []
        for p in points:
            q = view.from_world(p)
            out.append((q.x(), q.y()))
        return np.array(out, float)

    xy, ok = view.canvas.label_positions()
    assert ok.all()
    assert np.abs(xy - expected(view.mesh.vertices[vertices])).max() <= 1.0   # from_world rounds
    moved = view.mesh.vertices + np.array([0.3, -0.2, 0.0])
    view.set_points(moved, render=False)
    settle(view)
    xy, ok = view.canvas.label_positions()
    assert ok.all()
    assert np.abs(xy - expected(moved[vertices])).max() <= 1.0
    # the labels are painted: the labelled frame differs from the bare one near the first label
    view.suppress_labels(True)
    settle(view)
    bare = qimage_to_array(view.widget.grab().toImage())
    view.suppress_labels(False)
    settle(view)
    labelled = qimage_to_array(view.widget.grab().toImage())
    x, y = (int(round(c)) for c in xy[0])
    box = (slice(max(0, y - 16), y + 4), slice(max(0, x), x + 24))
    assert (np.abs(labelled[box].astype(int) - bare[box]).sum(axis=2) > 60).sum() >= 10
    assert np.array_equal(labelled[:, :max(0, int(xy[:, 0].min()) - 8)],
                          bare[:, :max(0, int(xy[:, 0].min()) - 8)])      # and nothing else changes


def test_closing_releases_the_render_window(qapp):
    from dtviewer.app import canvas

    c = canvas.ImageCanvas()
    c.resize(200, 150)
    c.show()
    qapp.processEvents()
    c.draw()
    assert c in canvas._LIVE and c.frame() is not None
    assert c.close_canvas() is True
    assert c.rw is None and c not in canvas._LIVE
    assert c.close_canvas() is False                         # idempotent
    c.draw()                                                 # harmless after closing
    c.close()
    c.deleteLater()


def test_unknown_canvas_kind_is_refused(monkeypatch, qapp):
    from dtviewer.app import canvas

    with pytest.raises(ValueError, match="canvas 'vulkan'"):
        canvas.make_canvas("vulkan", None)
    monkeypatch.setenv("DTVIEWER_CANVAS", "metal")
    with pytest.raises(ValueError, match="DTVIEWER_CANVAS='metal'"):
        canvas.default_kind()
    monkeypatch.setenv("DTVIEWER_CANVAS", "gl")
    assert canvas.default_kind() == "gl"


def test_marker_labels_come_and_go_on_either_canvas(view):
    view.set_markers([(5, 0, "committed"), (60, 1, "pending")])
    settle(view)
    assert view.canvas.labels() == ["0", "1"]
    view.set_markers([(5, 0, "committed"), (60, -1, "pending")], labels=True)
    settle(view)
    assert view.canvas.labels() == ["0", "?"]
    view.set_markers([], labels=True)
    settle(view)

    def label_actors():
        return [k for k in view.plotter.actors if k.startswith("labels")]

    assert view.canvas.labels() == [] and label_actors() == []       # nothing stale left drawn
    view.set_markers([(7, 3, "committed")], labels=False)
    settle(view)
    assert view.canvas.labels() == [] and "markers" in view.plotter.actors and label_actors() == []


def test_marker_glyphs_are_one_sprite_per_marker_and_follow_a_pose(view):
    from vtkmodules.util.numpy_support import vtk_to_numpy

    items = [(5, 0, "committed"), (60, 1, "committed"), (33, -1, "pending")]
    view.set_markers(items)
    settle(view)

    def glyph_points(name):
        return vtk_to_numpy(view.plotter.actors[name].GetMapper().GetInput().GetPoints().GetData())

    np.testing.assert_array_equal(glyph_points("markers"), view.mesh.vertices[[5, 60]])
    np.testing.assert_array_equal(glyph_points("selected-markers"), view.mesh.vertices[[33]])
    actor = view.plotter.actors["markers"]
    moved = view.mesh.vertices * 1.1 + np.array([0.2, 0.0, -0.1])
    view.set_points(moved)
    settle(view)
    assert view.plotter.actors["markers"] is actor                 # moved in place, not rebuilt
    np.testing.assert_allclose(glyph_points("markers"), moved[[5, 60]], rtol=0, atol=1e-6)
    np.testing.assert_allclose(glyph_points("selected-markers"), moved[[33]], rtol=0, atol=1e-6)
    assert actor.GetProperty().GetRenderPointsAsSpheres()


def test_a_view_shown_again_shows_what_changed_while_hidden(image_view, qapp):
    view = image_view
    settle(view)
    before = view.canvas.frame()
    host = view.widget.window()
    host.hide()
    qapp.processEvents()
    view.set_points(view.mesh.vertices + np.array([0.4, 0.0, 0.0]))     # render skipped: hidden
    settle(view)
    assert np.array_equal(view.canvas.frame(), before)
    host.show()
    qapp.processEvents()
    settle(view)
    after = view.canvas.frame()
    moved = (np.abs(after.astype(int) - before).sum(axis=2) > 30).mean()
    assert moved > 0.05                                   # the shifted mesh, not the stale frame
    again = view.image()                                  # a fresh render of the same scene
    # (llvmpipe may round a shaded pixel differently from one render to the next: one level at most)
    assert np.abs(after.astype(int) - again).max() <= 1


HIDPI_SCRIPT = r"""
import json, sys
import numpy as np
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest
app = QtWidgets.QApplication([])
from dtviewer.app import canvas
from dtviewer.app.views import MeshView
from dtviewer.core.meshio import Mesh
sys.path.insert(0, sys.argv[1])
from meshes import grid
V, F = grid(10, 8)
V[:, 2] = 0.25 * np.sin(2 * V[:, 0])
host = QtWidgets.QWidget()
QtWidgets.QVBoxLayout(host).addWidget(view := MeshView("target", canvas="image"))
host.resize(500, 400)
host.show()
app.processEvents()
view.set_mesh(Mesh(V, F, name="g"))
view.plotter.view_xy()
hits = []
view.vertex_clicked.connect(hits.append)
for v in (10, 37, 88, 50):
    view.render_now()
    app.processEvents()
    QTest.mouseClick(view.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, view.from_world(V[v]))
    app.processEvents()
view.set_markers([(3, 0, "committed"), (40, 1, "committed")])
view.render_now()
app.processEvents()
xy, ok = view.canvas.label_positions()
want = [[view.from_world(V[i]).x(), view.from_world(V[i]).y()] for i in (3, 40)]
shot = view.widget.grab()
out = dict(dpr=view.widget.devicePixelRatioF(), widget=[view.widget.width(), view.widget.height()],
           rw=list(view.plotter.render_window.GetSize()), hits=hits, labels=xy.tolist(), want=want,
           grab=[shot.width(), shot.height()])
view.close_view()
canvas.close_all()
print("RESULT " + json.dumps(out))
"""


def test_high_dpi_screens_render_device_pixels_pick_and_place_labels(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = tmp_path / "hidpi.py"
    script.write_text(HIDPI_SCRIPT)
    proc = subprocess.run([sys.executable, str(script), str(Path(__file__).parents[1])], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "QT_SCALE_FACTOR": "2"})
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert out["dpr"] == 2.0
    w, h = out["widget"]
    assert out["rw"] == [2 * w, 2 * h]                  # VTK renders every device pixel
    assert out["grab"] == [2 * w, 2 * h]                # and the widget shows them 1:1
    assert out["hits"] == [10, 37, 88, 50]              # clicks land on the right vertices
    assert np.abs(np.array(out["labels"]) - out["want"]).max() <= 1.0
