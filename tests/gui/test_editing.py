"""Marker editing as an artist does it, with real mouse moves, clicks, drags and keys on a shown
window: the hover ring shows the vertex a click picks (the visible one nearest the cursor on screen),
a click on a marker selects it, a drag moves its end, F2 or a double click renames it, labels have
modes and never overlap, a mirror that would land on a marker says so, the camera moves only when
asked, view presets."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from dtviewer.core.meshio import Mesh
from meshes import gidx, grid, sym_grid

pytestmark = pytest.mark.gui




def settle():
    for _ in range(3):
        QtWidgets.QApplication.processEvents()


class _MoveSeen(QtCore.QObject):
    """Event filter: whether its widget has received a mouse move at pixel ``pt``."""

    def __init__(self, pt) -> None:
        super().__init__()
        self.pt, self.seen = QtCore.QPointF(pt), False

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt API
        if event.type() == QtCore.QEvent.Type.MouseMove and (event.position() - self.pt).manhattanLength() < 1:
            self.seen = True
        return False


def pointer_to(widget, pt, timeout_ms: int = 10000) -> None:
    """Put the pointer on pixel ``pt`` of ``widget`` (no button held) and return once the widget has
    handled that move.

    QTest.mouseMove with no button held (Qt 6.3 on) only warps the X server's pointer
    (QCursor.setPos) and processes events once: the move itself comes back later, as the server's
    motion event. On a loaded machine Xvfb answers after a few event-loop passes, after the next
    click even (a click goes to the widget at once), and a test read the hover of the previous
    position (-1). A pointer already on that pixel does not move: the server sends nothing."""
    if QtGui.QCursor.pos() == widget.mapToGlobal(pt):
        settle()
        return
    seen = _MoveSeen(pt)
    widget.installEventFilter(seen)
    try:
        QTest.mouseMove(widget, pt)
        deadline = QtCore.QDeadlineTimer(timeout_ms)
        while not seen.seen:
            assert not deadline.hasExpired(), f"the pointer's move to {pt} never reached {widget}"
            QTest.qWait(5)
    finally:
        widget.removeEventFilter(seen)
    settle()


def load(window, source, target):
    st = window.state
    st.clear()
    window.errors.clear()
    st.set_mesh("source", source)
    st.set_mesh("target", target)
    st.undo_stack.clear()
    st.mark_clean()
    for view in window.views.values():
        view.plotter.view_xy()
    settle()
    for view in window.views.values():                    # the cursor over the background
        pointer_to(view.widget, QtCore.QPoint(3, 3))
        assert view.hover_vertex == -1


def load_grids(window):
    load(window, sym_grid(8, 6), sym_grid(10, 4, scale=1.5))


def pixel(view, vertex) -> QtCore.QPoint:
    """Widget pixel of ``vertex`` as displayed now (after a render)."""
    view.canvas.draw()
    return view.from_world(np.asarray(view.poly.points)[vertex])


def move(qtbot, view, pt):
    """The pointer onto widget pixel ``pt`` of ``view`` (handled when this returns)."""
    pointer_to(view.widget, pt)


def click(qtbot, view, pt, modifier=Qt.KeyboardModifier.NoModifier):
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, modifier, pos=pt)
    settle()


def camera(view):
    cam = view.plotter.renderer.GetActiveCamera()
    return cam.GetPosition() + cam.GetFocalPoint() + cam.GetViewUp()


def grab(view) -> np.ndarray:
    """The view as shown on screen (frame and overlay), (h, w, 3)."""
    image = view.widget.grab().toImage().convertToFormat(QtGui.QImage.Format.Format_RGB888)
    w, h = image.width(), image.height()
    rows = np.frombuffer(image.constBits(), np.uint8, image.bytesPerLine() * h).reshape(h, -1)
    return rows[:, :3 * w].reshape(h, w, 3).copy()


# -- hover and snapping -----------------------------------------------------------------------------
def test_hover_rings_the_vertex_a_click_picks_on_both_views(window, qtbot):
    load_grids(window)
    st = window.state
    for view, v, other in ((window.left, gidx(3, 2, 6), gidx(5, 4, 6)), (window.right, gidx(6, 3, 4), gidx(2, 1, 4))):
        pt = pixel(view, v) + QtCore.QPoint(4, -3)          # near the vertex, not on it
        before = grab(view)
        move(qtbot, view, pt)
        assert view.hover_vertex == v and view.marks() == [(v, "hover")]
        assert f"vertex {v}" in window.hover_label.text()
        # the ring is on screen, around the vertex, and nothing else changed
        changed = np.abs(grab(view).astype(int) - before).sum(axis=2) > 60
        ys, xs = np.nonzero(changed)
        c = pixel(view, v)
        assert changed.sum() > 20 and np.hypot(xs - c.x(), ys - c.y()).max() <= 12
        # moving on to another vertex moves the ring; a click picks exactly the ringed vertex
        move(qtbot, view, pixel(view, other))
        assert view.hover_vertex == other and view.marks() == [(other, "hover")]
        move(qtbot, view, pt)
        click(qtbot, view, pt)
        if view is window.left:
            assert st.pending == ("source", v)
    assert st.pending is None and [(m.source, m.target) for m in st.markers] == [(gidx(3, 2, 6), gidx(6, 3, 4))]


class LateMotion(QtCore.QAbstractNativeEventFilter):
    """Holds back each pointer motion event of the X server and delivers it ``delay_ms`` later (to
    the window under it, as Qt does with the server's events): a loaded Xvfb, deterministically."""

    GENERIC, XI_MOTION, MOTION_NOTIFY = 35, 6, 6          # X11 and XInput 2 event codes

    def __init__(self, window: QtGui.QWindow, delay_ms: int) -> None:
        super().__init__()
        self.window, self.delay_ms, self.held = window, delay_ms, []

    def nativeEventFilter(self, event_type, message):  # noqa: N802 - Qt API
        import ctypes

        if bytes(event_type) != b"xcb_generic_event_t":
            return False, 0
        raw = (ctypes.c_uint8 * 48).from_address(int(message))
        kind = raw[0] & 0x7F
        if kind == self.GENERIC and raw[8] | raw[9] << 8 == self.XI_MOTION:      # xcb_input_motion_event_t
            x, y = (ctypes.c_int32.from_address(int(message) + k).value / 65536.0 for k in (36, 40))
        elif kind == self.MOTION_NOTIFY:                                         # xcb_motion_notify_event_t
            x, y = (ctypes.c_int16.from_address(int(message) + k).value for k in (20, 22))
        else:
            return False, 0
        at = QtCore.QPoint(round(x), round(y))                                   # root (screen) pixels
        self.held.append(at)
        QtCore.QTimer.singleShot(self.delay_ms, lambda: QTest.mouseMove(self.window, self.window.mapFromGlobal(at)))
        return True, 0


def test_the_hover_of_a_move_the_x_server_reports_late_is_the_vertex_under_the_pointer(window, qtbot):
    """The hover tests move the pointer through the X server: a move it reports late (a loaded
    machine) is waited for, not read before it comes (the hover tests read -1, or the previous vertex)."""
    load_grids(window)
    late = LateMotion(window.windowHandle(), 500)
    dispatcher = QtCore.QAbstractEventDispatcher.instance()
    dispatcher.installNativeEventFilter(late)
    try:
        for view, v in ((window.left, gidx(3, 2, 6)), (window.right, gidx(6, 3, 4))):
            pt = pixel(view, v) + QtCore.QPoint(4, -3)
            move(qtbot, view, pt)
            assert late.held[-1] == view.widget.mapToGlobal(pt)       # the server's move came late
            assert view.hover_vertex == v and view.marks() == [(v, "hover")]
            assert f"vertex {v}" in window.hover_label.text()
    finally:
        dispatcher.removeNativeEventFilter(late)


def back_plane():
    """A coarse back plane: ``(V (25, 3), F (32, 3))``, z=0, vertices 1 apart from -2 to 2."""
    xs = np.arange(-2.0, 2.5, 1.0)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    back = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    n = len(xs)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return back, F


def ear_scene():
    """A coarse back plane (z=0, vertices 1 apart) with a small "ear" triangle in front of it
    (z=0.5), covering back vertex (0, 0)."""
    back, F = back_plane()
    ear = np.array([[-0.15, -0.15, 0.5], [0.15, -0.15, 0.5], [0.0, 0.25, 0.5]])
    V = np.vstack([back, ear])
    F = np.vstack([F, [[len(back), len(back) + 1, len(back) + 2]]])
    hidden = int(np.flatnonzero(np.all(back == 0.0, axis=1))[0])
    return Mesh(V, F, name="ear"), hidden, len(back) + 2


def test_snapping_prefers_the_visible_vertex_nearest_the_cursor(window, qtbot):
    mesh, hidden, tip = ear_scene()
    load(window, mesh, sym_grid(4, 3))
    view = window.left
    view.plotter.view_xy()                                # looking down -z: the ear hides (0, 0)
    # over the ear, right on the projection of the back vertex it hides: an ear corner, never the
    # hidden vertex (nearest on screen, but behind the ear)
    h, corner = pixel(view, hidden), pixel(view, tip - 2)
    at = h + (corner - h) * 0.45                           # both within the snap radius, the hidden one nearer
    assert 0 < np.hypot(*(at - h).toTuple()) < np.hypot(*(at - corner).toTuple()) <= 14
    move(qtbot, view, at)
    assert view.hover_vertex == tip - 2
    # just beyond the ear tip, over the back plane: the tip (the old pick took a corner of the back
    # triangle under the cursor, behind the ear)
    above = pixel(view, tip) + QtCore.QPoint(0, -6)
    assert view.pick_vertex(above.x(), above.y()) != tip          # the triangle under it is the back one
    move(qtbot, view, above)
    assert view.hover_vertex == tip
    click(qtbot, view, above)
    assert window.state.pending == ("source", tip)
    window.state.cancel_pick()


# -- select, camera -------------------------------------------------------------------------------
def test_a_click_on_a_marker_selects_it_and_no_pick_moves_the_camera(window, qtbot):
    load_grids(window)
    st, left, right = window.state, window.left, window.right
    assert st.view.center_on_selection                        # on by default: for the table only
    cams = (camera(left), camera(right))
    pairs = [(gidx(2, 2, 6), gidx(3, 1, 4)), (gidx(6, 4, 6), gidx(8, 3, 4))]
    for s, t in pairs:
        click(qtbot, left, pixel(left, s))
        click(qtbot, right, pixel(right, t))
    assert [(m.source, m.target) for m in st.markers] == pairs and st.selected == 1
    assert (camera(left), camera(right)) == cams              # committing a pair keeps the cameras
    # hovering a marker rings both of its ends; a click selects it (table row too), camera stays
    move(qtbot, left, pixel(left, pairs[0][0]) + QtCore.QPoint(3, 2))
    assert left.marks() == [(pairs[0][0], "hover-marker")] and right.marks() == [(pairs[0][1], "partner")]
    click(qtbot, left, pixel(left, pairs[0][0]) + QtCore.QPoint(3, 2))
    settle()
    assert st.selected == 0 and st.pending is None and len(st.markers) == 2
    assert window.markers_panel.selected_ids() == [0]
    for view, v in ((left, pairs[0][0]), (right, pairs[0][1])):
        assert (v, 0, "selected") in view._marker_key[0]
    assert "marker 0 selected" in window.statusBar().currentMessage()
    assert (camera(left), camera(right)) == cams
    # the same on the target view
    click(qtbot, right, pixel(right, pairs[1][1]))
    assert st.selected == 1 and (camera(left), camera(right)) == cams
    # selecting a row of the table is asking: both cameras centre on that marker's ends
    window.markers_panel.table.selectRow(0)
    settle()
    for view, v in ((left, pairs[0][0]), (right, pairs[0][1])):
        focal = view.plotter.renderer.GetActiveCamera().GetFocalPoint()
        np.testing.assert_allclose(focal, view.poly.points[v], atol=1e-9)
    # a pending pick on the other side cannot take a marker's vertex: it says so, and stays
    window.errors.clear()
    click(qtbot, right, pixel(right, gidx(5, 2, 4)))
    assert st.pending == ("target", gidx(5, 2, 4))
    click(qtbot, left, pixel(left, pairs[1][0]))
    assert st.pending == ("target", gidx(5, 2, 4)) and len(st.markers) == 2
    assert "already carries marker 1" in window.statusBar().currentMessage()
    window.act["cancel_pick"].trigger()                       # Esc (real keys: test_keys_in_a_fresh_session)
    settle()
    assert st.pending is None


# -- drag -------------------------------------------------------------------------------------------
def drag(qtbot, view, start, end, release=True, steps=6):
    qtbot.mousePress(view.widget, Qt.MouseButton.LeftButton, pos=start)
    for k in range(1, steps + 1):
        qtbot.mouseMove(view.widget, start + (end - start) * (k / steps))
        settle()
    if release:
        qtbot.mouseRelease(view.widget, Qt.MouseButton.LeftButton, pos=end)
        settle()


def test_dragging_a_marker_moves_that_end_and_undo_brings_it_back(window, qtbot):
    load_grids(window)
    st, left, right = window.state, window.left, window.right
    a, b = (gidx(2, 2, 6), gidx(3, 1, 4)), (gidx(6, 4, 6), gidx(8, 3, 4))
    st.add_marker(*a)
    st.add_marker(*b)
    st.select(None)
    settle()
    cams = (camera(left), camera(right))
    new = gidx(3, 4, 6)
    # while dragging, the landing vertex is marked and the partner on the other view too
    drag(qtbot, left, pixel(left, a[0]), pixel(left, new), release=False)
    assert left.dragging and (new, "drag") in left.marks() and right.marks() == [(a[1], "partner")]
    assert st.marker(0).source == a[0]                            # nothing moved yet
    qtbot.mouseRelease(left.widget, Qt.MouseButton.LeftButton, pos=pixel(left, new))
    settle()
    assert (st.marker(0).source, st.marker(0).target) == (new, a[1]) and st.selected == 0
    assert (camera(left), camera(right)) == cams                  # a drag on a marker never rotates
    assert "Ctrl+Z undoes" in window.statusBar().currentMessage()
    window.act["undo"].trigger()
    settle()
    assert (st.marker(0).source, st.marker(0).target) == a
    # on the target view too
    drag(qtbot, right, pixel(right, b[1]), pixel(right, gidx(9, 1, 4)))
    assert st.marker(1).target == gidx(9, 1, 4)
    # onto a vertex that carries another marker: refused (red mark while over it), nothing moves
    drag(qtbot, left, pixel(left, a[0]), pixel(left, b[0]), release=False)
    assert (b[0], "refused") in left.marks()
    qtbot.mouseRelease(left.widget, Qt.MouseButton.LeftButton, pos=pixel(left, b[0]))
    settle()
    assert st.marker(0).source == a[0] and st.marker(1).source == b[0]
    # Esc during a drag abandons it
    drag(qtbot, left, pixel(left, a[0]), pixel(left, new), release=False)
    window.act["cancel_pick"].trigger()                       # Esc
    qtbot.mouseRelease(left.widget, Qt.MouseButton.LeftButton, pos=pixel(left, new))
    settle()
    assert st.marker(0).source == a[0] and left.marks() != [(new, "drag")]
    assert (camera(left), camera(right)) == cams


def test_delete_removes_the_clicked_marker(window, qtbot):
    load_grids(window)
    st = window.state
    st.add_marker(gidx(2, 2, 6), gidx(3, 1, 4))
    st.add_marker(gidx(6, 4, 6), gidx(8, 3, 4))
    settle()
    click(qtbot, window.right, pixel(window.right, gidx(3, 1, 4)))
    assert st.selected == 0
    window.act["delete"].trigger()
    assert [(m.source, m.target) for m in st.markers] == [(gidx(6, 4, 6), gidx(8, 3, 4))]


# -- rename -----------------------------------------------------------------------------------------
def open_editor(window):
    table = window.markers_panel.table
    editors = [e for e in table.viewport().findChildren(QtWidgets.QLineEdit) if e.isVisible()]
    return editors[0] if len(editors) == 1 else None


def type_name(qtbot, window, name):
    qtbot.waitUntil(lambda: open_editor(window) is not None, timeout=3000)
    editor = open_editor(window)
    editor.selectAll()
    qtbot.keyClicks(editor, name)
    qtbot.keyClick(editor, Qt.Key.Key_Return)
    settle()


def test_rename_by_double_click_in_a_view_in_the_table_and_by_f2(window, qtbot):
    load_grids(window)
    st = window.state
    st.add_marker(gidx(2, 2, 6), gidx(3, 1, 4))
    st.add_marker(gidx(6, 4, 6), gidx(8, 3, 4))
    st.select(None)
    settle()
    # a double click on a marker in a view opens its name's editor
    qtbot.mouseDClick(window.left.widget, Qt.MouseButton.LeftButton, pos=pixel(window.left, gidx(6, 4, 6)))
    settle()
    type_name(qtbot, window, "knee front left")
    assert [m.name for m in st.markers] == ["", "knee front left"]
    # a double click on the name cell of the table
    table = window.markers_panel.table
    rect = table.visualRect(window.markers_panel.model.index(0, 1))
    qtbot.mouseClick(table.viewport(), Qt.MouseButton.LeftButton, pos=rect.center())
    qtbot.mouseDClick(table.viewport(), Qt.MouseButton.LeftButton, pos=rect.center())
    type_name(qtbot, window, "nose")
    assert [m.name for m in st.markers] == ["nose", "knee front left"]
    # F2 after clicking a marker in a view
    click(qtbot, window.right, pixel(window.right, gidx(8, 3, 4)))
    assert st.selected == 1
    window.act["rename"].trigger()                            # F2 (real keys: test_keys_in_a_fresh_session)
    settle()
    type_name(qtbot, window, "hoof front left")
    assert [m.name for m in st.markers] == ["nose", "hoof front left"]
    window.act["undo"].trigger()
    assert [m.name for m in st.markers] == ["nose", "knee front left"]
    # names are not cut: the name column fits the longest name, the tooltip has it whole
    model = window.markers_panel.model
    fm = table.fontMetrics()
    assert table.columnWidth(1) >= fm.horizontalAdvance("knee front left")
    assert model.data(model.index(1, 1), Qt.ItemDataRole.ToolTipRole).startswith("knee front left\n")
    # F2 with nothing selected is disabled: it does nothing
    st.select(None)
    window.errors.clear()
    window.statusBar().clearMessage()
    window.act["rename"].trigger()
    assert not window.act["rename"].isEnabled() and window.statusBar().currentMessage() == ""


# -- labels -------------------------------------------------------------------------------------------
def label_state(view):
    """(texts drawn, their rectangles) in the last paint."""
    view.canvas.draw()
    view.canvas.widget.repaint()
    settle()
    ov = view.canvas.overlay
    return [ov.label_texts[i] for i, _ in ov.drawn], [r for _, r in ov.drawn]


def test_label_modes_and_labels_never_overlap(window, qtbot):
    load(window, sym_grid(16, 12), sym_grid(16, 12, scale=1.2))
    st, view = window.state, window.left
    n = (16 + 1) * (12 + 1)
    ids = np.random.default_rng(3).choice(n, 60, replace=False)
    for k, v in enumerate(ids[:30]):
        st.add_marker(int(v), int(v), f"m{k}")
    st.select(None)
    settle()
    assert st.view.label_mode == "auto"
    texts, rects = label_state(view)
    assert len(texts) > 10 and all(t.isdigit() for t in texts)      # auto, 30 markers: every number
    for k, v in enumerate(ids[30:]):
        st.add_marker(int(v), int(v))
    st.select(None)
    settle()
    assert label_state(view)[0] == []                                 # auto above 40: only selected/hovered
    click(qtbot, view, pixel(view, int(ids[3])))
    assert st.selected == 3 and label_state(view)[0] == ["3 m3"]     # the selected one, with its name
    move(qtbot, view, pixel(view, int(ids[5])) + QtCore.QPoint(2, 2))
    assert sorted(label_state(view)[0]) == ["3 m3", "5 m5"]          # and the hovered one
    # all: numbers everywhere, none overlapping another, the crowded ones skipped
    window.act["labels_all"].trigger()
    assert st.view.label_mode == "all"
    texts, rects = label_state(view)
    assert texts[:2] == ["3 m3", "5 m5"] and 20 < len(texts) < 60
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            assert not rects[i].intersects(rects[j]), (texts[i], texts[j])
    xy, drawn = view.canvas.label_positions()
    assert drawn.sum() == len(texts)
    window.act["labels_none"].trigger()
    assert label_state(view)[0] == []
    window.act["labels_selected"].trigger()
    assert sorted(label_state(view)[0]) == ["3 m3", "5 m5"]
    window.act["cycle_labels"].trigger()                             # Shift+M: the next mode
    assert st.view.label_mode == "none"
    window.act["labels_auto"].trigger()


# -- mirror ------------------------------------------------------------------------------------------
def test_mirror_onto_a_marker_warns_and_skips_it(window, qtbot, dialogs):
    load_grids(window)
    st, panel = window.state, window.markers_panel
    # source grid 8x6: vertex (i, j) mirrors to (8 - i, j); target 10x4: (10 - i, j)
    st.add_marker(gidx(2, 3, 6), gidx(1, 2, 4), "ear L")
    st.add_marker(gidx(6, 3, 6), gidx(7, 1, 4), "horn")           # where the mirror of "ear L" lands
    st.add_marker(gidx(1, 1, 6), gidx(2, 1, 4), "hoof L")
    settle()
    panel.table.clearSelection()
    panel.mirror_button.click()
    settle()
    assert [(m.source, m.target, m.name) for m in st.markers][3:] == [(gidx(7, 1, 6), gidx(8, 1, 4), "hoof R")]
    assert panel.warning.isVisibleTo(panel)
    text = panel.warning.text()
    assert f"marker 0 'ear L': its mirror lands on source vertex {gidx(6, 3, 6)}, which already carries " \
        "marker 1 'horn': skipped" in text
    assert "skipped" in window.statusBar().currentMessage()
    assert len({m.source for m in st.markers}) == len(st.markers)   # never two markers on a vertex
    st.add_marker(gidx(3, 5, 6), gidx(3, 3, 4))                      # the next edit clears the warning
    settle()
    assert not panel.warning.isVisibleTo(panel)


# -- view presets -------------------------------------------------------------------------------------
def direction(view):
    cam = view.plotter.renderer.GetActiveCamera()
    d = np.subtract(cam.GetPosition(), cam.GetFocalPoint())
    return d / np.linalg.norm(d), np.asarray(cam.GetViewUp())


def all_in_view(view) -> bool:
    view.canvas.draw()
    xy, ok = view.screen_points()
    return bool(ok.all())


def test_view_presets_and_frame_all_follows_the_pose(window, qtbot):
    load_grids(window)
    st = window.state
    for action, want, up in (("view_front", (0, 0, 1), (0, 1, 0)), ("view_side", (1, 0, 0), (0, 1, 0)),
                             ("view_top", (0, 1, 0), (0, 0, -1))):
        window.act[action].trigger()
        settle()
        for view in window.views.values():
            d, u = direction(view)
            np.testing.assert_allclose(d, want, atol=1e-9)
            np.testing.assert_allclose(u, up, atol=1e-9)
            assert all_in_view(view)
    # frame all frames the mesh as shown now (a pose moved it far away)
    window.act["view_front"].trigger()
    P = np.asarray(window.left.poly.points).copy()
    window.left.set_points(P + (30.0, 0.0, 0.0))
    assert not all_in_view(window.left)
    window.act["frame_all"].trigger()
    settle()
    assert all_in_view(window.left)
    c = (P.min(axis=0) + P.max(axis=0)) / 2 + (30.0, 0.0, 0.0)
    np.testing.assert_allclose(window.left.plotter.renderer.GetActiveCamera().GetFocalPoint(), c, atol=1e-6)
    window.left.set_points(P)
    # frame selected: each view centred close on its end of the selected marker
    st.add_marker(gidx(1, 1, 6), gidx(2, 3, 4))
    st.select(0)
    settle()
    window.act["frame_all"].trigger()
    far = {side: np.linalg.norm(np.subtract(*direction_points(v))) for side, v in window.views.items()}
    window.act["frame_selected"].trigger()
    settle()
    for side, view in window.views.items():
        pos, focal = direction_points(view)
        np.testing.assert_allclose(focal, view.poly.points[st.marker(0).vertex(side)], atol=1e-6)
        assert np.linalg.norm(pos - focal) < 0.5 * far[side]
    st.select(None)
    window.errors.clear()
    window.statusBar().clearMessage()
    window.act["frame_selected"].trigger()          # disabled with nothing selected: nothing happens
    assert not window.act["frame_selected"].isEnabled() and window.statusBar().currentMessage() == ""


def direction_points(view):
    cam = view.plotter.renderer.GetActiveCamera()
    return np.asarray(cam.GetPosition()), np.asarray(cam.GetFocalPoint())


def test_the_deformed_source_overlay_is_off_by_default():
    from dtviewer.app.state import ViewSettings

    assert ViewSettings().show_deformed is False
    assert ViewSettings.from_dict({"show_labels": False}).label_mode == "none"   # an older project
    assert ViewSettings.from_dict({"label_mode": "sideways"}).label_mode == "auto"


KEYS_PROBE = r"""
import sys, tempfile
sys.path.insert(0, "tests"); sys.path.insert(0, "tests/gui")
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest
app = QtWidgets.QApplication([])
from dtviewer.app.main_window import MainWindow
from test_editing import drag_probe
drag_probe(MainWindow, app)
"""


def drag_probe(MainWindow, app):
    """Real keys on a fresh window: F2 after clicking a marker opens its name editor, Esc drops a
    half-made pair and abandons a drag (printed for :func:`test_keys_in_a_fresh_session`)."""
    import tempfile

    win = MainWindow(state_dir=tempfile.mkdtemp())
    win.ask_on_close = False
    win.resize(1400, 820)
    win.show()
    win.activateWindow()
    QTest.qWaitForWindowActive(win)
    app.processEvents()
    load_grids(win)
    st, left = win.state, win.left
    st.add_marker(gidx(2, 2, 6), gidx(3, 1, 4))
    settle()
    QTest.mouseClick(left.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                     pixel(left, gidx(2, 2, 6)))
    settle()
    left.widget.setFocus()
    QTest.keyClick(left.widget, Qt.Key.Key_F2)
    settle()
    editor = open_editor(win)
    print("F2", st.selected == 0 and editor is not None)
    if editor is not None:
        QTest.keyClicks(editor, "nose")
        QTest.keyClick(editor, Qt.Key.Key_Return)
    settle()
    print("NAME", st.marker(0).name)
    st.pick("target", 5)
    left.widget.setFocus()
    QTest.keyClick(left.widget, Qt.Key.Key_Escape)
    settle()
    print("ESC-PICK", st.pending is None)
    start, end = pixel(left, gidx(2, 2, 6)), pixel(left, gidx(5, 4, 6))
    QTest.mousePress(left.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, start)
    for k in range(1, 7):
        QTest.mouseMove(left.widget, start + (end - start) * (k / 6))
        settle()
    moving = left.dragging
    QTest.keyClick(left.widget, Qt.Key.Key_Escape)
    QTest.mouseRelease(left.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, end)
    settle()
    print("ESC-DRAG", moving and st.marker(0).source == gidx(2, 2, 6))
    win.shutdown()


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
def test_keys_in_a_fresh_session(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24", sys.executable, "-c", KEYS_PROBE],
                          capture_output=True, text=True, timeout=240, cwd=root,
                          env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["F2", "True", "NAME", "nose", "ESC-PICK", "True", "ESC-DRAG", "True"], \
        proc.stdout + proc.stderr


# -- the verdict after a solve ------------------------------------------------------------------------
def test_the_verdict_in_words_and_the_worst_regions_with_their_centre_buttons(window, qtbot, demo):
    from dtviewer.app.correspondence_panel import VERDICT_STYLE
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.markers import Markers

    scene, corr = demo
    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    st.set_correspondence(corr)
    qtbot.waitUntil(lambda: st.result("distances") is not None and bool(panel.region_items), timeout=30000)
    settle()
    assert panel.verdict.isVisibleTo(panel) and panel.verdict.text().startswith("Good: ")
    assert panel.verdict_level == "good"
    # each region is listed in words, and its Centre button moves both cameras there
    fit = st.result("distances").value
    assert panel.region_items == fit.regions and len(panel.region_buttons()) == len(fit.regions)
    reg = panel.region_items[0]
    panel.region_buttons()[0].click()
    settle()
    for view, c in ((window.left, reg["source_center"]), (window.right, reg["target_center"])):
        np.testing.assert_allclose(view.plotter.renderer.GetActiveCamera().GetFocalPoint(), c, atol=1e-9)
    assert reg["name"] in window.statusBar().currentMessage()
    # selecting a region highlights it on both meshes
    panel.regions.setCurrentRow(0)
    settle()
    assert set(np.asarray(window.scene.highlighted["source"]).tolist()) == set(reg["source_vertices"])
    # five markers placed back to front (nose on the tail, front hooves on the hind ones): many
    # triangles flipped, the panel says so and what to do
    sel, perm = [0, 13, 15, 21, 7], [13, 0, 21, 15, 7]
    P = scene.markers.pairs
    few = Markers(np.c_[P[sel, 0], P[perm, 1]], names=[scene.markers.names[i] for i in sel])
    st.set_markers(few)
    bad = correspond(scene.source, scene.target, few)
    st.set_correspondence(bad)
    qtbot.waitUntil(lambda: st.result("distances") is not None, timeout=30000)
    settle()
    share = bad.report["flipped"] / scene.source.n_faces
    assert share > 0.10, share
    text = panel.verdict.text()
    assert panel.verdict_level == "poor" and text.startswith(f"Poor: {share * 100:.0f} % of the triangles are flipped")
    assert "add markers near" in text and text.endswith("then solve again")
    assert panel.verdict.styleSheet() == VERDICT_STYLE["poor"]
    # the same markers unnamed, the first one deleted (ids no longer rows): regions near a marker
    # are named by the id the table shows
    st.set_markers(Markers(few.pairs, names=[""] * len(few)))
    st.delete_markers([st.markers[0].id])
    ids = [m.id for m in st.markers]
    unnamed = correspond(scene.source, scene.target, st.to_markers())
    st.set_correspondence(unnamed)
    qtbot.waitUntil(lambda: st.result("distances") is not None, timeout=30000)
    settle()
    near = [r["name"] for r in st.result("distances").value.regions if r["name"].startswith("near ")]
    numbers = [int(w) for r in near for w in r.split(" ", 2)[2].split(", ")]
    assert near and all(r.startswith(("near marker ", "near markers ")) for r in near), near
    assert set(numbers) <= set(ids), (near, ids)
    # an edit makes it out of date: said, greyed
    st.add_marker(100, 100)
    settle()
    assert panel.verdict.text().startswith("out of date: ")
    st.clear()
