"""The interaction proxy of big meshes (dtviewer.app.proxy) in a real view under Xvfb.

The camel (43,814 triangles) stands in for a million-triangle mesh: the tests lower the view's
threshold to 20,000 triangles and the proxy's size to about 4,000, so the suite stays fast.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import VertexNormals
from hosts import hosted
from test_editing import pointer_to

pytestmark = pytest.mark.gui


@pytest.fixture
def small_proxy(monkeypatch):
    from dtviewer.app import proxy

    monkeypatch.setattr(proxy, "PROXY_TRIANGLES", 4000)
    monkeypatch.setattr(proxy, "IDLE_MS", 120)
    return proxy


@contextmanager
def shown(qapp, mesh, above, canvas="image"):
    """A target view of ``mesh`` with a proxy above ``above`` triangles, shown, closed afterwards."""
    from dtviewer.app.views import MeshView

    v = MeshView("target", canvas=canvas)
    v.proxy_above = above
    with hosted(qapp, [v], (560, 640)):
        v.set_mesh(mesh)
        v.render_now()
        qapp.processEvents()
        yield v


@pytest.fixture
def big_view(qapp, qtbot, camel, small_proxy):
    yield from shown_big_view(qapp, qtbot, camel, "image")


@pytest.fixture(params=["image", "gl"])
def big_view_both(request, qapp, qtbot, camel, small_proxy):
    """The same on both canvases (the GL widget's interactor style drives the proxy too)."""
    yield from shown_big_view(qapp, qtbot, camel, request.param)


def shown_big_view(qapp, qtbot, camel, canvas):
    with shown(qapp, camel, above=20_000, canvas=canvas) as v:
        qtbot.waitUntil(lambda: v.proxy is not None and v.idle, timeout=20000)
        qapp.processEvents()
        yield v


def drawn_points(actor) -> int:
    return int(actor.GetMapper().GetInput().GetNumberOfPoints())


def test_the_proxy_is_a_coarse_copy_made_of_full_mesh_vertices(big_view, camel):
    px = big_view.proxy
    assert 2000 < px.n_faces <= 1.3 * 4000 < camel.n_faces
    assert len(np.unique(px.vertex_map)) == px.n_vertices            # distinct full vertices
    assert px.vertex_map.min() >= 0 and px.vertex_map.max() < camel.n_vertices
    assert px.faces.min() >= 0 and px.faces.max() < px.n_vertices
    # its points are exactly those full-mesh vertices (clustering kept input points)
    P = np.asarray(big_view._proxy_poly.points, np.float64)
    assert np.abs(P - camel.vertices[px.vertex_map]).max() <= 1e-9 * np.linalg.norm(np.ptp(camel.vertices, axis=0))
    # the proxy keeps the orientation: its area-weighted normals mostly agree with the full mesh's
    Np = VertexNormals(px.faces, px.n_vertices)(P)
    Nf = VertexNormals(camel.faces, camel.n_vertices)(camel.vertices)[px.vertex_map]
    assert np.median(np.sum(Np * Nf, axis=1)) > 0.9


def test_rotating_draws_the_proxy_and_the_full_mesh_comes_back_when_idle(big_view_both, qtbot, camel):
    view = big_view_both
    assert view.idle and view.shown_actor() is view.actor
    assert drawn_points(view.actor) == camel.n_vertices and view.actor.GetVisibility()
    cam = view.plotter.renderer.GetActiveCamera()
    before = np.array(cam.GetPosition())
    start = QtCore.QPoint(view.widget.width() // 2, view.widget.height() // 2)
    qtbot.mousePress(view.widget, Qt.MouseButton.LeftButton, pos=start)
    seen = []
    for k in range(1, 6):
        qtbot.mouseMove(view.widget, start + QtCore.QPoint(15 * k, 4 * k))
        QtWidgets.QApplication.processEvents()
        actor = view.shown_actor()
        seen.append((view.proxy_shown, drawn_points(actor), bool(actor.GetVisibility()),
                     bool(view.actor.GetVisibility())))
    assert np.linalg.norm(np.array(cam.GetPosition()) - before) > 0          # it rotated
    assert seen == [(True, view.proxy.n_vertices, True, False)] * 5
    # still held down: the proxy stays even after the idle delay
    qtbot.wait(300)
    assert view.proxy_shown
    qtbot.mouseRelease(view.widget, Qt.MouseButton.LeftButton, pos=start + QtCore.QPoint(75, 20))
    qtbot.waitUntil(lambda: view.idle, timeout=5000)
    assert view.shown_actor() is view.actor and view.actor.GetVisibility()
    assert not view._proxy_actor.GetVisibility()
    assert drawn_points(view.actor) == camel.n_vertices


def test_the_wheel_draws_the_proxy_until_idle(big_view, qtbot):
    view = big_view
    from PySide6 import QtGui

    pos = QtCore.QPointF(view.widget.width() / 2, view.widget.height() / 2)
    ev = QtGui.QWheelEvent(pos, view.widget.mapToGlobal(pos), QtCore.QPoint(), QtCore.QPoint(0, 120),
                           Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase,
                           False)
    QtWidgets.QApplication.sendEvent(view.widget, ev)
    assert view.proxy_shown
    qtbot.waitUntil(lambda: view.idle, timeout=5000)
    assert view.actor.GetVisibility() and not view._proxy_actor.GetVisibility()


def test_a_new_pose_shows_the_proxy_of_that_pose_then_the_full_pose(big_view, qtbot, camel):
    view = big_view
    view.set_smooth_shading(True)
    rng = np.random.default_rng(3)
    P = camel.vertices + 0.002 * rng.standard_normal(camel.vertices.shape)
    view.set_points(P)
    assert view.proxy_shown and not view.actor.GetVisibility()
    px = view.proxy
    assert np.array_equal(np.asarray(view._proxy_poly.points, np.float64), P[px.vertex_map])
    assert np.array_equal(view.points, P)            # picking and the glyphs use the pose's full points
    Np = VertexNormals(px.faces, px.n_vertices)(P[px.vertex_map])
    assert np.abs(np.asarray(view._proxy_poly.point_data["Normals"]) - Np).max() <= 1e-6
    qtbot.waitUntil(lambda: view.idle, timeout=5000)
    N = VertexNormals(camel.faces, camel.n_vertices)(P)
    assert np.array_equal(np.asarray(view.poly.points), P)          # the full mesh took the pose when idle
    assert np.abs(np.asarray(view.poly.point_data["Normals"]) - N).max() <= 1e-6
    assert view.actor.GetVisibility() and drawn_points(view.actor) == camel.n_vertices


def test_the_proxy_takes_the_full_meshs_colours(big_view, camel):
    view = big_view
    rgb = np.random.default_rng(1).random((camel.n_vertices, 3))
    view.set_colors("field", point_rgb=rgb)
    got = np.asarray(view._proxy_poly.point_data["rgb"])
    assert np.array_equal(got, (rgb[view.proxy.vertex_map] * 255).astype(np.uint8))
    cells = np.zeros((camel.n_faces, 3))
    cells[:, 0] = 1.0                                                  # every face red
    view.set_colors("unmatched", cell_rgb=cells)
    got = np.asarray(view._proxy_poly.point_data["rgb"])
    assert np.array_equal(got, np.tile([255, 0, 0], (view.proxy.n_vertices, 1)).astype(np.uint8))


def visible_isolated_vertex(view, exclude):
    """A full-mesh vertex, not in ``exclude``, visible and facing the camera, with no other
    projected vertex within 4 pixels (a click on its pixel picks exactly it)."""
    xy, ok = view.screen_points()
    P = np.asarray(view.poly.points)
    cam = view.plotter.renderer.GetActiveCamera()
    d = np.asarray(cam.GetDirectionOfProjection())
    N = VertexNormals(view.mesh.faces, view.mesh.n_vertices)(P)
    w, h = view.widget.width(), view.widget.height()
    inside = ok & (xy[:, 0] > 20) & (xy[:, 0] < w - 20) & (xy[:, 1] > 20) & (xy[:, 1] < h - 20)
    cand = np.flatnonzero(inside & (N @ d < -0.8))
    cand = cand[~np.isin(cand, exclude)]
    for v in np.random.default_rng(0).permutation(cand)[:400]:
        near = np.flatnonzero(ok & (np.abs(xy[:, 0] - xy[v, 0]) < 5) & (np.abs(xy[:, 1] - xy[v, 1]) < 5))
        others = near[near != v]
        if (not len(others) or np.hypot(*(xy[others] - xy[v]).T).min() > 4) and view.visible_points(P[v][None])[0]:
            return int(v)
    raise AssertionError("no isolated visible vertex")


def test_a_click_picks_the_full_mesh_vertex_even_while_the_proxy_is_shown(big_view, small_proxy, qtbot,
                                                                          monkeypatch):
    view = big_view
    monkeypatch.setattr(small_proxy, "IDLE_MS", 60_000)              # the proxy stays for the clicks
    view.render_now()
    v = visible_isolated_vertex(view, view.proxy.vertex_map)       # a vertex the proxy does not have
    hits = []
    view.vertex_clicked.connect(hits.append)
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, pos=view.from_world(view.poly.points[v]))
    assert hits == [v]
    # the same while the proxy is drawn (a pose just shown: the mesh moved a little)
    view.set_points(np.asarray(view.poly.points) + 1e-5)
    view.render_now()
    assert view.proxy_shown
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, pos=view.from_world(view.points[v]))
    assert hits == [v, v] and view.proxy_shown
    assert view.pick_vertex(*view.from_world(view.points[v]).toTuple()) >= 0   # the picker sees the full mesh
    pointer_to(view.widget, view.from_world(view.points[v]))      # handled when it returns
    assert view.hover_vertex == v


def test_small_meshes_never_use_a_proxy(qapp, qtbot, camel):
    with shown(qapp, camel, above=None) as view:          # the default threshold
        assert view.proxy is None and not view._proxy_job.busy
        start = QtCore.QPoint(view.widget.width() // 2, view.widget.height() // 2)
        qtbot.mousePress(view.widget, Qt.MouseButton.LeftButton, pos=start)
        for k in range(1, 4):
            qtbot.mouseMove(view.widget, start + QtCore.QPoint(15 * k, 4 * k))
            QtWidgets.QApplication.processEvents()
            assert not view.proxy_shown and view.shown_actor() is view.actor
            assert drawn_points(view.actor) == camel.n_vertices and view.actor.GetVisibility()
        qtbot.mouseRelease(view.widget, Qt.MouseButton.LeftButton, pos=start + QtCore.QPoint(45, 12))
        view.set_points(camel.vertices + 0.01)
        assert not view.proxy_shown and view._proxy_actor is None
        assert [a for a in view.plotter.actors if "proxy" in a] == []


def test_the_window_shows_horse_and_camel_without_proxies(window, horse, camel):
    st = window.state
    st.set_mesh("source", horse)
    st.set_mesh("target", camel)
    QtWidgets.QApplication.processEvents()
    for view in window.views.values():
        assert view.proxy is None and view.idle and view.shown_actor() is view.actor


def test_normals_are_computed_once_per_pose_not_per_colouring(qapp, camel):
    """A new colouring, or the same points set again, computes no new vertex normals (each costs
    about 0.2 s at a million triangles)."""
    with shown(qapp, camel, above=None) as view:
        view.set_smooth_shading(True)
        F, normals = view._normals
        calls = []

        class Counting:
            def __call__(self, P):
                calls.append(1)
                return normals(P)

        view._normals = (F, Counting())
        before = np.asarray(view.poly.point_data["Normals"]).copy()
        view.set_colors("field", point_rgb=np.full((camel.n_vertices, 3), 0.5))
        view.set_colors("plain")
        view.set_points(camel.vertices.copy())
        assert calls == []
        assert np.array_equal(np.asarray(view.poly.point_data["Normals"]), before)
        P = camel.vertices * 1.01
        view.set_points(P)
        assert calls == [1]
        assert np.abs(np.asarray(view.poly.point_data["Normals"]) - normals(P)).max() <= 1e-9


def test_linked_cameras_draw_both_proxies_while_one_view_is_dragged(qapp, qtbot, horse, camel, small_proxy):
    from dtviewer.app.views import CameraLink, MeshView

    left, right = MeshView("source", canvas="image"), MeshView("target", canvas="image")
    for v in (left, right):
        v.proxy_above = 10_000               # the horse's 16,843 triangles and the camel's get one
    with hosted(qapp, [left, right], (900, 600), horizontal=True):
        left.set_mesh(horse)
        right.set_mesh(camel)
        qtbot.waitUntil(lambda: left.proxy is not None and right.proxy is not None and left.idle and right.idle,
                        timeout=20000)
        link = CameraLink(left, right)
        link.set(True)
        qapp.processEvents()
        assert left.partner is right and right.partner is left
        start = QtCore.QPoint(left.widget.width() // 2, left.widget.height() // 2)
        qtbot.mousePress(left.widget, Qt.MouseButton.LeftButton, pos=start)
        for k in range(1, 5):
            qtbot.mouseMove(left.widget, start + QtCore.QPoint(15 * k, 3 * k))
            QtWidgets.QApplication.processEvents()
        right.render_now()                    # the linked view's frame of the moved camera
        assert left.proxy_shown and right.proxy_shown
        assert drawn_points(right.shown_actor()) == right.proxy.n_vertices
        qtbot.mouseRelease(left.widget, Qt.MouseButton.LeftButton, pos=start + QtCore.QPoint(60, 12))
        qtbot.waitUntil(lambda: left.idle and right.idle, timeout=5000)
        assert left.actor.GetVisibility() and right.actor.GetVisibility()
        # unlinked: dragging the left view leaves the right one on its full mesh
        link.set(False)
        assert left.partner is None and right.partner is None
        qtbot.mousePress(left.widget, Qt.MouseButton.LeftButton, pos=start)
        for k in range(1, 4):
            qtbot.mouseMove(left.widget, start + QtCore.QPoint(15 * k, 3 * k))
            QtWidgets.QApplication.processEvents()
        right.render_now()
        assert left.proxy_shown and not right.proxy_shown
        qtbot.mouseRelease(left.widget, Qt.MouseButton.LeftButton, pos=start + QtCore.QPoint(45, 9))


def test_a_big_meshs_closed_surface_test_runs_with_its_proxy(qapp, qtbot, camel, small_proxy):
    """The back faces are drawn until the worker has found the mesh closed, then culled (the
    window's default), as for a small closed mesh."""
    from dtviewer.app.views import MeshView
    from dtviewer.core.meshio import is_closed_outward

    assert is_closed_outward(camel.vertices, camel.faces)
    v = MeshView("target", canvas="image")
    v.proxy_above = 20_000
    with hosted(qapp, [v], (400, 400)):
        v.set_back_face_culling(True)
        v.set_mesh(camel)
        assert not v.culling()                      # not known yet: nothing is skipped
        qtbot.waitUntil(lambda: v.proxy is not None and v.idle, timeout=20000)
        assert v.proxy.closed is True and v.closed_surface()
        assert v.culling() and v._proxy_actor.GetProperty().GetBackfaceCulling()
        v.set_mesh(None)
        v.proxy_above = None                        # the default threshold: tested on the GUI thread
        v.set_mesh(camel)
        assert v.culling()


@contextmanager
def counted(monkeypatch, small_proxy):
    """Record, on the GUI thread, the vertex count of every normals computation and every proxy
    points computation (``(normals, points)`` lists)."""
    import threading

    normals, points = [], []
    real_normals, real_points = VertexNormals.__call__, small_proxy.Proxy.points

    def counting_normals(self, V):
        if threading.current_thread() is threading.main_thread():
            normals.append(self.n_vertices)
        return real_normals(self, V)

    def counting_points(self, full):
        if threading.current_thread() is threading.main_thread():
            points.append(self.n_vertices)
        return real_points(self, full)

    monkeypatch.setattr(VertexNormals, "__call__", counting_normals)
    monkeypatch.setattr(small_proxy.Proxy, "points", counting_points)
    yield normals, points


def test_a_pose_and_a_colouring_compute_the_proxy_s_normals_once_and_a_pick_not_the_full_ones(
        big_view, camel, small_proxy, monkeypatch):
    """While the proxy is shown, a pose computes the proxy's points and normals once; a new
    colouring computes none; a pick (or a label's visibility test) gives the full mesh the pose's
    points but not its normals, which come when the full mesh is drawn again."""
    view = big_view
    monkeypatch.setattr(small_proxy, "IDLE_MS", 60_000)              # the proxy stays shown
    view.set_smooth_shading(True)
    full, coarse = camel.n_vertices, view.proxy.n_vertices
    P = bend(camel.vertices)
    with counted(monkeypatch, small_proxy) as (normals, points):
        view.set_points(P)
        assert view.proxy_shown and (normals, points) == ([coarse], [coarse])
        view.set_colors("field", point_rgb=np.full((full, 3), 0.25))
        view.set_colors("plain")
        assert (normals, points) == ([coarse], [coarse])
        # a pick first: it finds a vertex under the cursor on the full mesh's new points ...
        x, y = view.from_world(P[0]).toTuple()
        v = view.pick_vertex(x, y)
        assert v >= 0
        px, py = view.from_world(P[v]).toTuple()
        assert abs(px - x) <= 12 and abs(py - y) <= 12
        assert np.array_equal(np.asarray(view.poly.points), P) and normals == [coarse]   # ... without its normals
        assert view.visible_points(P[:2]).shape == (2,)                 # the label visibility test
        assert normals == [coarse]
        view.show_full()
        assert not view.proxy_shown and (normals, points) == ([coarse, full], [coarse])
    diag = np.linalg.norm(np.ptp(P, axis=0))
    want_full = VertexNormals(camel.faces, full)(P)
    want_coarse = VertexNormals(view.proxy.faces, coarse)(P[view.proxy.vertex_map])
    assert np.abs(np.asarray(view.poly.point_data["Normals"]) - want_full).max() <= 1e-9 * diag
    assert np.abs(np.asarray(view._proxy_poly.point_data["Normals"]) - want_coarse).max() <= 1e-9 * diag
    assert view.actor.GetProperty().GetInterpolation() == view._proxy_actor.GetProperty().GetInterpolation() != 0


def bend(V: np.ndarray) -> np.ndarray:
    """A pose of ``V``: bent about its y axis (its normals differ from the reference's)."""
    x = V[:, 0] - V[:, 0].mean()
    out = V.copy()
    out[:, 2] += 0.3 * x * x / max(np.ptp(V[:, 0]), 1e-12)
    return out


def test_the_proxy_s_arrival_computes_its_points_and_normals_once(qapp, qtbot, camel, small_proxy, monkeypatch):
    from dtviewer.app.views import MeshView

    v = MeshView("target", canvas="image")
    v.proxy_above = 20_000
    with hosted(qapp, [v], (400, 400)), counted(monkeypatch, small_proxy) as (normals, points):
        v.set_smooth_shading(True)
        v.set_back_face_culling(True)
        v.set_mesh(camel)
        assert (normals, points) == ([camel.n_vertices], [])          # the full mesh's, once
        qtbot.waitUntil(lambda: v.proxy is not None and v.idle, timeout=20000)
        n = v.proxy.n_vertices
        assert (normals, points) == ([camel.n_vertices, n], [n])
        assert v.culling() and v._proxy_actor.GetProperty().GetBackfaceCulling()
        assert v._proxy_actor.GetProperty().GetInterpolation() == v.actor.GetProperty().GetInterpolation() != 0
