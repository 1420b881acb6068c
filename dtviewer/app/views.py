"""A mesh view with vertex picking, hover, marker glyphs, labels and drags.

One :class:`MeshView` per mesh (source left, target right). It draws through a canvas
(:mod:`dtviewer.app.canvas`: the off-screen image by default, or pyvistaqt's GL widget) and
uses the canvas's pyvista plotter for actors, camera and picking; labels, marks and the colour
bar are the canvas's 2-D overlay (:mod:`dtviewer.app.overlay`), repainted without a new render.

**What a click picks** (:meth:`MeshView.pick_at`; the hover shows exactly that vertex): a marker
whose glyph is under the cursor (within :data:`MARKER_HIT` pixels, visible), else the *visible*
vertex nearest the cursor on screen within :data:`SNAP_PIXELS`, else the corner nearest the cursor
of the triangle under it.  Visible means that nothing of the mesh lies between the camera and the
vertex (a ray cast against the view's cell locator), so a click near an ear tip picks the ear tip,
not the forelock behind it nor a vertex on the far side.  The cell locator is built once per mesh
and rebuilt only when the displayed points change (a pose).

A left click that travels less than :data:`CLICK_SLOP` pixels between press and release is a
pick; anything longer is left to VTK as a rotation, except a press on a marker's glyph: dragging
it moves that end of the marker (``drag_moved`` while moving, ``drag_finished`` on release; Esc,
through :meth:`cancel_drag`, abandons it), and the camera stays still.

**Big meshes** (:mod:`dtviewer.app.proxy`): a mesh of more than ``proxy.PROXY_ABOVE`` triangles
gets an interaction proxy, built on a worker after the mesh is shown.  While the camera moves
(a drag or the wheel, on this view or on the view linked to it) or the shown pose changes (the
timeline), the view draws the proxy -- the pose's vertices mapped onto it -- and the full mesh
again once idle for ``proxy.IDLE_MS``.  Picking, hover, the glyphs and the labels always use
the full mesh's points.  :meth:`MeshView.set_preview` draws the proxy at points of its own (the
timeline's proxy-level approximation of a frame not solved yet): the full mesh keeps its points,
is not shown again when idle, and a click picks nothing, until the full frame's points come;
meanwhile what is drawn at the full mesh's points (the marker glyphs, the actors named in
:attr:`MeshView.anchored` -- the window's pins --, the labels and the marks) is hidden, since it
would float off the approximated surface, and it comes back with the full frame.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt, Signal
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import reference
from vtkmodules.vtkCommonDataModel import vtkStaticCellLocator
from vtkmodules.vtkRenderingCore import vtkCellPicker, vtkWindowToImageFilter

from ..core.meshio import VertexNormals, is_closed_outward
from . import colors, proxy as proxies
from .canvas import camera_projection, make_canvas
from .layout import FittedLabel
from .overlay import project
from .vtk_arrays import faces_to_vtk
from .worker import LatestJob

CLICK_SLOP = 4          # pixels of mouse travel that still count as a click
SNAP_PIXELS = 14        # a click picks the visible vertex nearest the cursor within this many pixels
MARKER_HIT = 9          # ... or the marker whose glyph is this close (selected glyphs are 16 px wide)

COMMITTED = (0.15, 0.45, 1.0)
PENDING = (1.0, 0.55, 0.0)
SELECTED = (0.1, 0.95, 0.3)
BACKGROUND = (0.16, 0.17, 0.20)
PREVIEW = (1.0, 0.62, 0.2)
MULTI_SAMPLES = int(__import__("os").environ.get("DTVIEWER_MSAA", "0"))
VIEW_DIRECTION = (0.55, 0.3, 1.0)     # default camera direction (from the focal point)
GLYPH_PIXELS = 10                     # marker glyph diameter on screen (selected/pending: 1.6x)


def _set_normals(poly: pv.PolyData, N: np.ndarray) -> None:
    """``poly``'s active point normals become ``N (n, 3)`` (in place when it has an array of that shape)."""
    pd = poly.point_data
    if "Normals" in pd and pd["Normals"].shape == N.shape:
        pd["Normals"][:] = N
        poly.GetPointData().GetNormals().Modified()
    else:
        pd["Normals"] = N
        pd.active_normals_name = "Normals"


class MeshView(QtWidgets.QWidget):
    """A titled 3-D view of one mesh.

    Signals
    -------
    vertex_clicked(int): a click (not a drag) on the vertex :meth:`pick_at` gives
        (``click_modifiers`` holds the click's keyboard modifiers)
    vertex_double_clicked(int): a double click on a marker's glyph (its vertex)
    hovered(int): the vertex a click would pick now, -1 for none
    proxy_ready(): the interaction proxy of a big mesh was built (:attr:`proxy`)
    drag_moved(int, int): a marker end being dragged: (its vertex, the vertex it would land on or -1)
    drag_finished(int, int): the drag ended: (its vertex, where it lands; -1: abandoned)
    """

    vertex_clicked = Signal(int)
    vertex_double_clicked = Signal(int)
    hovered = Signal(int)
    drag_moved = Signal(int, int)
    drag_finished = Signal(int, int)
    proxy_ready = Signal()

    def __init__(self, side: str, parent=None, canvas: str | None = None) -> None:
        super().__init__(parent)
        self.side = side
        # a long mesh name must not widen the view (and so the window): the title shortens to fit
        self.title = FittedLabel(side.capitalize())
        self.title.setStyleSheet("font-weight: bold; padding: 2px 6px;")
        # no MSAA: with software GL (Mesa llvmpipe) it multiplies the cost of every frame
        # one headlight instead of pyvista's five-light kit: each light costs per-pixel shading
        # work, and under software OpenGL the kit made every frame ~35 % slower
        # the canvas (see canvas.py): ``canvas.widget`` takes the events, ``plotter`` draws
        self.canvas = make_canvas(canvas, self, multi_samples=MULTI_SAMPLES)
        self.plotter = self.canvas.plotter
        self.widget = self.canvas.widget
        self.presented = self.canvas.presented
        self.plotter.add_light(pv.Light(light_type="headlight", intensity=1.0))
        self.widget.setAcceptDrops(False)     # drops go to the main window
        self.plotter.set_background(BACKGROUND)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(0)
        layout.addWidget(self.title)
        layout.addWidget(self.widget, 1)
        self.mesh = None
        self.poly: pv.PolyData | None = None
        self.actor = None
        self.overlay: pv.PolyData | None = None
        self.overlay_actor = None
        self._points = None              # displayed vertex coordinates (n, 3)
        self._used = None                # the vertices the mesh's faces use (_on_surface), or None
        self._locator = None
        self._picker = vtkCellPicker()
        self._picker.SetTolerance(0.0005)
        self._picker.PickFromListOn()
        self._press = None
        self.click_modifiers = Qt.KeyboardModifier.NoModifier
        self._last_hover = -2
        self._drag: dict | None = None      # {"vertex", "start", "moved", "to"} while dragging a marker
        self._marker_vertices = np.zeros(0, np.int64)   # vertices that carry a glyph (pickable first)
        self._label_vertices = np.zeros(0, np.int64)    # the labels' vertices (they follow a pose)
        self._marks: list[tuple[int, str]] = []          # (vertex, kind) of the overlay's marks
        self._screen: tuple | None = None                # (key, (n, 2) pixels, (n,) ok) of the points
        self._points_version = 0
        self.canvas.overlay.visible_fn = self.visible_points
        self._render_timer = QtCore.QTimer(self)
        self._render_timer.setSingleShot(True)
        self._render_timer.timeout.connect(self.render_now)
        self.color_mode = "plain"
        self._colors = (None, None)        # (point_rgb, cell_rgb) of the shown colouring
        self._marker_state = None
        self._marker_key = None
        self._glyph_sets: list = []
        self._has_labels = False
        self._labels_suppressed = False
        self._cull = True                  # the window's "hide back faces of closed meshes"
        self._smooth = False               # the window's "smooth shading": per-vertex normals
        self._normals: tuple | None = None  # (faces array, VertexNormals) of the shown topology
        self._ready_normals = None          # (points version, normals) prepared where the mesh was read
        self._normals_at = -1              # the points version the "Normals" array was made for
        self._closed_for = (None, False)   # (faces array, is_closed_outward) of the shown mesh
        self.facts = None                   # a MeshFacts giving is_closed_outward once per mesh (or None)
        self.widget.installEventFilter(self)
        self.widget.setMouseTracking(True)
        # the interaction proxy of a big mesh (see the module docstring)
        self.proxy_above: int | None = None      # None: proxy.PROXY_ABOVE
        self.proxy: proxies.Proxy | None = None
        self._proxy_poly: pv.PolyData | None = None
        self._proxy_actor = None
        self._proxy_normals = None
        self.proxy_shown = False
        self.previewing = False                  # the proxy shows an approximation (set_preview)
        # actors drawn at the full mesh's points: hidden while a preview is drawn (the owner of an
        # actor of its own at those points, such as the pins, adds its name)
        self.anchored: set[str] = {"markers", "selected-markers"}
        self._held = False                       # hold_full: the full mesh waits for a partner's frame
        self._pending = None                     # the points the hidden full mesh has yet to take
        self._pending_normals = None             # (normals or None,): its normals are due too
        self._interacting = False
        self.partner: "MeshView | None" = None   # the view whose camera is linked to this one
        self._proxy_job = LatestJob("proxy", self)
        self._proxy_job.finished.connect(self._proxy_ready)
        self._proxy_job.failed.connect(lambda f: None)   # no proxy: the full mesh is drawn throughout
        self._proxy_for = None
        self._idle_timer = QtCore.QTimer(self)
        self._idle_timer.setSingleShot(True)
        self._idle_timer.timeout.connect(self.show_full)
        style = self.canvas.interactor_style()
        if style is not None:
            style.AddObserver("StartInteractionEvent", lambda *_: self._set_interacting(True))
            style.AddObserver("EndInteractionEvent", lambda *_: self._set_interacting(False))
        self.plotter.render_window.AddObserver("StartEvent", self._before_render)

    # -- mesh -----------------------------------------------------------------
    def set_mesh(self, mesh, reset_camera: bool = True) -> None:
        """Show ``mesh`` (a core Mesh) or clear the view when None."""
        self.mesh = mesh
        self.plotter.renderer.clear_actors()
        self.canvas.set_labels(None)
        self._has_labels = False
        self.actor = self.overlay_actor = None
        self.overlay = None
        self._locator = None
        self._used = None
        self._drop_proxy()
        self._marker_key = self._marker_state = None
        self._marker_vertices = self._label_vertices = np.zeros(0, np.int64)
        self._marks = []
        self._drag = None
        self._last_hover = -2
        self._points_version += 1
        self.canvas.overlay.set_marks([])
        self.canvas.overlay.set_colorbar(None)
        if mesh is None:
            self.poly = None
            self._points = None
            self.title.setText(self.side.capitalize())
            self.render()
            return
        name = f"{self.side.capitalize()}: {mesh.name}"      # the counts go first when it is too narrow
        self.title.set_texts(f"{name}  ({mesh.n_vertices} vertices, {mesh.n_faces} triangles)",
                             f"{name}  ({mesh.n_faces} triangles)", name, keep=f"{self.side.capitalize()}: ")
        # what a worker prepared of it where it was read (reading.prepare_display), taken once: its
        # faces in VTK's layout, its normals operator and the reference's normals
        self._ready_normals = None
        ready = mesh.__dict__.pop("display", None)
        if ready is not None and not (ready[0] is mesh.faces and ready[1] is mesh.vertices):
            ready = None                           # prepared for other arrays
        self.poly = pv.PolyData(mesh.vertices.copy(), faces_to_vtk(mesh.faces) if ready is None else ready[2])
        if ready is not None:
            self._normals = (mesh.faces, ready[3])
            self._ready_normals = (self._points_version, ready[4])
        self._points = self.poly.points
        big = proxies.wants_proxy(mesh.n_faces, self.proxy_above)
        if big and self._closed_for[0] is not mesh.faces and self.facts is None:
            # the closed-surface test (0.3 s at a million triangles) runs with the proxy's build;
            # the back faces are drawn until it is known
            self._closed_for = (mesh.faces, False)
        self.set_colors("plain")
        if reset_camera:
            self.reset_camera()
        self.render()
        if big:
            V, F = mesh.vertices, mesh.faces
            self._proxy_for = mesh
            test = self.facts is None          # else the model's MeshFacts test it (once per mesh)
            self._proxy_job.start(lambda: proxies.build_proxy_iter(V, F, closed_test=test))

    def set_points(self, vertices: np.ndarray, render: bool = True,
                   normals: np.ndarray | None = None) -> None:
        """Move the displayed vertices (a pose) in place; ``render=False`` leaves the redraw to the
        caller (to present two views together). ``normals (n, 3)``: the pose's vertex normals when
        already known (smooth shading computes them otherwise)."""
        if self.poly is None:
            return
        new = np.asarray(vertices, np.float32 if self.poly.points.dtype == np.float32 else np.float64)
        if (normals is None and not self.previewing and new.shape == self.poly.points.shape
                and np.array_equal(new, self._points)):
            if render:                   # the same points (the reference shown again): nothing to
                self.render()            # recompute (normals, locator), nor a proxy to show
            return
        self._set_previewing(False)           # the full mesh's points again (a frame, the reference)
        self._locator = None
        self._points_version += 1
        if self._proxy_actor is not None and new.shape == self.poly.points.shape:
            # a new pose of a big mesh: its proxy now; the full mesh takes the points when it is
            # picked on, and its normals when it is shown again
            self._points = new = new.copy()    # kept: the caller's array may change later
            self._pending, self._pending_normals = new, (normals,)
            self._show_proxy()
            self._idle_timer.start(proxies.IDLE_MS)
            self._update_proxy_points()
        else:
            self._pending = self._pending_normals = None
            self._take_points(new)
            self._take_normals(normals)
        if self._marker_state is not None or len(self._label_vertices) or self._marks:
            self._move_markers()
        if render:
            self.render()

    def set_colors(self, mode: str, point_rgb: np.ndarray | None = None,
                   cell_rgb: np.ndarray | None = None) -> None:
        """Colour the mesh: ``plain``, per-vertex ``point_rgb (n, 3)`` or per-face ``cell_rgb (m, 3)``
        (floats in [0, 1])."""
        if self.poly is None:
            return
        self.color_mode = mode
        kwargs = dict(name="mesh", reset_camera=False, render=False, smooth_shading=False, show_scalar_bar=False,
                      pickable=True, specular=0.15, ambient=0.15)
        if point_rgb is not None:
            self.poly.point_data["rgb"] = (np.clip(point_rgb, 0, 1) * 255).astype(np.uint8)
            self.actor = self.plotter.add_mesh(self.poly, scalars="rgb", rgb=True, preference="point",
                                               **kwargs)
        elif cell_rgb is not None:
            self.poly.cell_data["rgb"] = (np.clip(cell_rgb, 0, 1) * 255).astype(np.uint8)
            self.actor = self.plotter.add_mesh(self.poly, scalars="rgb", rgb=True, preference="cell",
                                               **kwargs)
        else:
            color = colors.PLAIN_SOURCE if self.side == "source" else colors.PLAIN_TARGET
            self.actor = self.plotter.add_mesh(self.poly, color=color, scalars=None, **kwargs)
        self._picker.InitializePickList()
        self._picker.AddPickList(self.actor)
        self._colors = (point_rgb, cell_rgb)
        self._apply_culling(proxy=False)
        self._apply_shading(proxy=False)
        self._make_proxy_actor()         # takes the full actor's culling and shading
        self.render()

    # -- shading --------------------------------------------------------------
    def set_smooth_shading(self, on: bool) -> None:
        """Per-vertex normals, interpolated (``on``), or one normal per triangle (faceted). Smooth
        normals are recomputed for every pose (about 3 ms for the camel's 22k vertices)."""
        self._smooth = bool(on)
        self._apply_shading()
        self.render()

    def smooth_shading(self) -> bool:
        """Whether the mesh is drawn with interpolated vertex normals now."""
        return self.actor is not None and self.actor.GetProperty().GetInterpolation() != 0

    def _apply_shading(self, proxy: bool = True) -> None:
        """The shading of the full mesh's actor, and (``proxy``) of the proxy's."""
        if self.poly is None or self.actor is None:
            return
        prop = self.actor.GetProperty()
        if self._smooth:
            if self._pending_normals is None:    # else they come with the full mesh's next frame
                self._update_normals()
            prop.SetInterpolationToGouraud()
        else:
            if "Normals" in self.poly.point_data:
                self.poly.point_data.remove("Normals")
            prop.SetInterpolationToFlat()
        if proxy and self._proxy_actor is not None:
            self._update_proxy_normals()
            self._proxy_actor.GetProperty().SetInterpolation(prop.GetInterpolation())

    def _take_points(self, new: np.ndarray) -> None:
        """The full mesh's points become ``new``."""
        self.poly.points[:] = new
        self.poly.GetPoints().Modified()
        self.poly.Modified()
        self._points = self.poly.points

    def _take_normals(self, normals: np.ndarray | None) -> None:
        """The full mesh's normals for its points (``normals``, or computed) when shading smoothly."""
        if self._smooth and self.actor is not None:
            self._update_normals(normals)

    def _flush_pending(self, normals: bool = True) -> None:
        """Give the full mesh the points of the last pose shown on the proxy, and (``normals``) its
        normals: a pick needs the points only, drawing the full mesh both."""
        if self._pending is not None:
            new, self._pending = self._pending, None
            self._take_points(new)
        if normals and self._pending_normals is not None:
            (given,), self._pending_normals = self._pending_normals, None
            self._take_normals(given)

    @property
    def points(self) -> np.ndarray | None:
        """The shown vertex coordinates ``(n, 3)`` of the full mesh (the current pose)."""
        return self._points

    def _update_normals(self, N: np.ndarray | None = None) -> None:
        ready, self._ready_normals = self._ready_normals, None
        if (N is None or np.shape(N) != (self.mesh.n_vertices, 3)) and ready is not None \
                and ready[0] == self._points_version:
            N = ready[1]                 # the reference's, computed where the mesh was read
        if N is None or np.shape(N) != (self.mesh.n_vertices, 3):
            if self._normals_at == self._points_version and "Normals" in self.poly.point_data:
                return                   # computed for these points already (a new colouring)
            F = self.mesh.faces
            if self._normals is None or self._normals[0] is not F:
                self._normals = (F, VertexNormals(F, self.mesh.n_vertices))
            N = self._normals[1](np.asarray(self._points))
        _set_normals(self.poly, N)
        self._normals_at = self._points_version

    # -- back faces -----------------------------------------------------------
    def closed_surface(self) -> bool:
        """Whether the shown mesh is closed and faces outward (computed once per topology)."""
        if self.mesh is None:
            return False
        F = self.mesh.faces
        if self._closed_for[0] is not F:
            if self.facts is not None:     # the model's facts: a big mesh's from a worker
                known = self.facts.closed(self.mesh)
                if known is None:
                    return False           # not known yet: back faces drawn (facts_ready applies it)
                self._closed_for = (F, known)
            else:
                self._closed_for = (F, is_closed_outward(self.mesh.vertices, F))
        return self._closed_for[1]

    def facts_ready(self) -> None:
        """The model's facts of a big mesh arrived: the back faces are skipped if it is closed."""
        if self.mesh is not None and self._closed_for[0] is not self.mesh.faces and self.closed_surface():
            self._apply_culling()
            self.render()

    def culling(self) -> bool:
        """Whether the mesh's back faces are skipped now."""
        return self.actor is not None and bool(self.actor.GetProperty().GetBackfaceCulling())

    def set_back_face_culling(self, on: bool) -> None:
        """Skip back faces when ``on`` and the mesh is closed: the same picture from outside the
        mesh for about a third less work per frame under software OpenGL."""
        self._cull = bool(on)
        self._apply_culling()
        self.render()

    def _apply_culling(self, proxy: bool = True) -> None:
        """The back-face culling of the full mesh's actor, and (``proxy``) of the proxy's."""
        on = self._cull and self.closed_surface()
        for actor in (self.actor, self._proxy_actor if proxy else None):
            if actor is not None:
                actor.GetProperty().SetBackfaceCulling(on)

    # -- the interaction proxy (big meshes) -------------------------------------
    @property
    def idle(self) -> bool:
        """No proxy being built and the full mesh shown (what a still view draws)."""
        return not self.proxy_shown and not self._proxy_job.busy

    def shown_actor(self):
        """The mesh actor drawn now: the proxy's while interacting, else the full mesh's."""
        return self._proxy_actor if self.proxy_shown else self.actor

    def _drop_proxy(self) -> None:
        self._proxy_job.drop()
        self._idle_timer.stop()
        self.proxy = self._proxy_poly = self._proxy_actor = self._proxy_normals = None
        self._proxy_for = None
        self.proxy_shown = False
        self._set_previewing(False)
        self._pending = self._pending_normals = None

    def _proxy_ready(self, proxy) -> None:
        if self.mesh is None or self._proxy_for is not self.mesh or proxy is None:
            return
        if proxy.closed is not None and self._closed_for[0] is self.mesh.faces:
            self._closed_for = (self.mesh.faces, proxy.closed)
            self._apply_culling()       # no new frame for it: seen from outside, the picture is the same
        if not proxy.n_faces:
            return
        self.proxy = proxy
        self._proxy_poly = pv.PolyData(proxy.points(self._points).astype(np.float64),
                                       faces_to_vtk(proxy.faces))
        self._proxy_normals = VertexNormals(proxy.faces, proxy.n_vertices)
        self._update_proxy_normals()
        self._make_proxy_actor()        # takes the full actor's culling and shading
        if self._interacting:
            self._show_proxy()
        self.proxy_ready.emit()

    def _make_proxy_actor(self) -> None:
        """(Re)make the proxy's actor with the full mesh's colouring; hidden unless interacting."""
        if self._proxy_poly is None or self.actor is None:
            return
        px, poly = self.proxy, self._proxy_poly
        point_rgb, cell_rgb = self._colors
        kwargs = dict(name="mesh-proxy", reset_camera=False, render=False, smooth_shading=False,
                      show_scalar_bar=False, pickable=False, specular=0.15, ambient=0.15)
        if point_rgb is not None:
            poly.point_data["rgb"] = (np.clip(px.point_colors(point_rgb), 0, 1) * 255).astype(np.uint8)
            actor = self.plotter.add_mesh(poly, scalars="rgb", rgb=True, preference="point", **kwargs)
        elif cell_rgb is not None:
            rgb = px.colors_from_cells(self.mesh.faces, np.clip(cell_rgb, 0, 1))
            poly.point_data["rgb"] = (rgb * 255).astype(np.uint8)
            actor = self.plotter.add_mesh(poly, scalars="rgb", rgb=True, preference="point", **kwargs)
        else:
            color = colors.PLAIN_SOURCE if self.side == "source" else colors.PLAIN_TARGET
            if "rgb" in poly.point_data:
                poly.point_data.remove("rgb")
            actor = self.plotter.add_mesh(poly, color=color, scalars=None, **kwargs)
        self._proxy_actor = actor
        actor.GetProperty().SetInterpolation(self.actor.GetProperty().GetInterpolation())
        actor.GetProperty().SetBackfaceCulling(self.actor.GetProperty().GetBackfaceCulling())
        actor.SetVisibility(self.proxy_shown)
        self.actor.SetVisibility(not self.proxy_shown)

    def _update_proxy_points(self) -> None:
        """The proxy's points for the shown ones, and its normals."""
        poly = self._proxy_poly
        if poly is None:
            return
        poly.points[:] = self.proxy.points(self._points)
        poly.GetPoints().Modified()
        poly.Modified()
        self._update_proxy_normals()

    def _update_proxy_normals(self) -> None:
        """The proxy's normals for its points, when shading smoothly."""
        poly = self._proxy_poly
        if poly is not None and self._smooth:
            _set_normals(poly, self._proxy_normals(np.asarray(poly.points, np.float64)))

    def set_preview(self, proxy_points: np.ndarray, render: bool = True) -> bool:
        """Draw the proxy at ``proxy_points (p, 3)`` -- an approximation of a pose that is not solved
        yet (the timeline's proxy-level transfer) -- until the full mesh's points come
        (:meth:`set_points`) or :meth:`end_preview`.  The full mesh keeps its points (picking,
        glyphs, exports see the last full frame) and is not shown again when idle meanwhile; a
        click picks nothing while the preview is drawn.  False (nothing drawn) without a proxy."""
        poly = self._proxy_poly
        if poly is None or np.shape(proxy_points) != (self.proxy.n_vertices, 3):
            return False
        poly.points[:] = proxy_points
        poly.GetPoints().Modified()
        poly.Modified()
        self._update_proxy_normals()
        self._set_previewing(True)
        self._idle_timer.stop()
        self._show_proxy()
        if render:
            self.render()
        return True

    def end_preview(self) -> None:
        """The preview's pose will not be solved (the inputs changed): the full mesh's own points
        again, drawn when idle."""
        if not self.previewing:
            return
        self._set_previewing(False)
        if self._proxy_poly is not None and self._points is not None:
            self._update_proxy_points()
        self._idle_timer.start(proxies.IDLE_MS)

    def _set_previewing(self, on: bool) -> None:
        """A preview starts (``on``) or ends: the labels and marks, drawn at the full mesh's points,
        are hidden while it is drawn and shown again after (the glyphs and the :attr:`anchored`
        actors follow at the next render, :meth:`_before_render`)."""
        on = bool(on)
        if on == self.previewing:
            return
        self.previewing = on
        self.canvas.show_labels(not (self._labels_suppressed or on))
        P = np.asarray(self._points) if self._points is not None else np.zeros((0, 3))
        self.canvas.overlay.set_marks([] if on else [(P[v], k) for v, k in self._marks if v < len(P)])
        self.canvas.refresh_overlay()

    def hold_full(self, on: bool) -> None:
        """While ``on`` the full mesh is not drawn again when idle (the proxy stays): the source view
        waits so while the target view previews a frame, and both show full frames together (its
        render would also slow the target's solve).  Released: the full mesh after the idle delay."""
        on = bool(on)
        if on == self._held:
            return
        self._held = on
        if not on and self.proxy_shown and not self._interacting and not self.previewing:
            self._idle_timer.start(proxies.IDLE_MS)

    def _show_proxy(self) -> None:
        if self._proxy_actor is None or self.proxy_shown:
            return
        self.proxy_shown = True
        self._proxy_actor.SetVisibility(True)
        self.actor.SetVisibility(False)

    def show_full(self) -> None:
        """Draw the full mesh again (the view is idle); renders when the proxy was shown."""
        self._idle_timer.stop()
        if not self.proxy_shown:
            return
        if self._interacting or self.previewing or self._held:
            return                          # still dragging, or a preview: its full frame comes
        self._flush_pending()
        self.proxy_shown = False
        if self._proxy_actor is not None:
            self._proxy_actor.SetVisibility(False)
        if self.actor is not None:
            self.actor.SetVisibility(True)
        self.render()

    def _set_interacting(self, on: bool, from_partner: bool = False) -> None:
        """The camera is being dragged (``on``) or was released: the proxy while it moves."""
        self._interacting = bool(on)
        if not on and self.proxy_shown and not self.previewing:
            self._idle_timer.start(proxies.IDLE_MS)
        if self.partner is not None and not from_partner:
            self.partner._set_interacting(on, from_partner=True)

    def _before_render(self, *_) -> None:
        """A frame is about to be drawn: while the camera is dragged, draw the proxy; while a preview
        is drawn, not the actors at the full mesh's points (:attr:`anchored`)."""
        actors = self.plotter.actors
        for name in self.anchored:
            actor = actors.get(name)
            if actor is not None and bool(actor.GetVisibility()) == self.previewing:
                actor.SetVisibility(not self.previewing)
        if self._interacting and self._proxy_actor is not None:
            self._show_proxy()
            if not self.previewing:
                self._idle_timer.start(proxies.IDLE_MS)

    # -- overlay (the deformed source drawn over the target) ----------------
    def set_overlay(self, vertices: np.ndarray | None, faces: np.ndarray | None = None,
                    visible: bool = True) -> None:
        """Show ``vertices (k, 3)`` with ``faces`` as a wireframe overlay; update in place when
        only the vertices change. None removes it."""
        if vertices is None:
            if self.overlay_actor is not None:
                self.plotter.remove_actor(self.overlay_actor, render=False)
                self.render()
            self.overlay = self.overlay_actor = None
            return
        V = np.asarray(vertices)
        if self.overlay is not None and faces is None and self.overlay.n_points == len(V):
            self.overlay.points[:] = V
            self.overlay.GetPoints().Modified()
            self.overlay.Modified()
        else:
            if faces is None:
                raise ValueError("faces are needed for a new overlay")
            self.overlay = pv.PolyData(V.copy(), faces_to_vtk(faces))
            self.overlay_actor = self.plotter.add_mesh(
                self.overlay, name="overlay", color=PREVIEW, style="wireframe", opacity=0.55,
                line_width=1, pickable=False, reset_camera=False, lighting=False, render=False)
        self.overlay_actor.SetVisibility(bool(visible))
        self.render()

    # -- markers --------------------------------------------------------------
    def set_markers(self, items: list[tuple[int, int, str]], labels: bool = True,
                    visible: bool = True) -> None:
        """Draw markers: ``items`` of (vertex, number, kind) with kind committed|pending|selected.
        ``labels``: number every glyph (the window sets its own labels with
        :meth:`set_marker_labels` instead).

        The glyphs are built here, when the markers change; when only the displayed points move
        (a pose), :meth:`set_points` moves them in place instead."""
        key = (tuple(items), labels, visible)
        if self._marker_state is not None and key == self._marker_key:
            return                    # nothing changed on this side: no redraw
        self._marker_key = key
        self._marker_state = (items, labels, visible)
        for name in [k for k in self.plotter.actors if k.split("-")[0] in ("markers", "selected")]:
            self.plotter.remove_actor(name, render=False)
        self._glyph_sets = []
        self._marker_vertices = np.array([v for v, _, _ in items] if visible else [], np.int64)
        if labels or not items or not visible:
            self.set_marker_labels([(v, str(num) if num >= 0 else "?", 0, False) for v, num, _ in items]
                                   if labels and visible else [])
        if self.poly is None or not items or not visible:
            self.render()
            return
        ids = np.array([v for v, _, _ in items], np.int64)
        pts = np.asarray(self._points)[ids]
        color = {"committed": COMMITTED, "pending": PENDING, "selected": SELECTED}
        rgb = np.array([color[k] for _, _, k in items])
        big = np.array([k != "committed" for _, _, k in items])
        ratio = self.widget.devicePixelRatioF()
        for mask, name, pixels in ((~big, "markers", GLYPH_PIXELS), (big, "selected-markers", 1.6 * GLYPH_PIXELS)):
            if not mask.any():
                continue
            # shaded point sprites (one vertex per marker) rather than sphere meshes: the same look
            # for a fraction of the geometry, which is what a software rasterizer pays for
            glyphs = pv.PolyData(pts[mask].copy())
            glyphs.point_data["rgb"] = (rgb[mask] * 255).astype(np.uint8)
            self.plotter.add_mesh(glyphs, scalars="rgb", rgb=True, name=name, pickable=False,
                                  reset_camera=False, show_scalar_bar=False, render=False,
                                  style="points", point_size=pixels * ratio, render_points_as_spheres=True)
            self._glyph_sets.append((glyphs, ids[mask]))
        self.render()

    def set_marker_labels(self, items: list[tuple[int, str, int, bool]]) -> None:
        """The labels: ``(vertex, text, rank, emphasis)`` each (rank: placement order, lower first;
        emphasis: boxed, and drawn even when the vertex is hidden). Repaints the overlay only."""
        if self.poly is None or not items:
            self._label_vertices = np.zeros(0, np.int64)
            self.canvas.set_labels(None)
        else:
            self._label_vertices = np.array([v for v, _, _, _ in items], np.int64)
            self.canvas.set_labels(np.asarray(self._points)[self._label_vertices], [t for _, t, _, _ in items],
                                   [r for _, _, r, _ in items], [e for _, _, _, e in items])
            self.canvas.show_labels(not (self._labels_suppressed or self.previewing))
        self.canvas.refresh_overlay()

    def set_marks(self, marks: list[tuple[int, str]]) -> None:
        """Rings and discs at vertices: ``(vertex, kind)`` (:data:`dtviewer.app.overlay.MARK_KINDS`);
        repaints the overlay only."""
        marks = [(int(v), k) for v, k in marks if self._points is not None and 0 <= int(v) < len(self._points)]
        if marks == self._marks:
            return
        self._marks = marks
        P = np.asarray(self._points) if self._points is not None else np.zeros((0, 3))
        self.canvas.overlay.set_marks([] if self.previewing else [(P[v], k) for v, k in marks])
        self.canvas.refresh_overlay()

    def marks(self) -> list[tuple[int, str]]:
        return list(self._marks)

    def set_colorbar(self, bar) -> None:
        """Show the colour bar ``bar`` (:class:`dtviewer.app.colors.ColorBar`) or none."""
        if bar is not self.canvas.overlay.colorbar:
            self.canvas.overlay.set_colorbar(bar)
            self.canvas.refresh_overlay()

    def colorbar(self):
        return self.canvas.overlay.colorbar

    def _move_markers(self) -> None:
        """Follow the displayed points: move the glyphs, labels and marks in place (no rebuild)."""
        P = np.asarray(self._points, np.float64)
        for glyphs, ids in self._glyph_sets:
            glyphs.points[:] = P[ids]
            glyphs.GetPoints().Modified()
            glyphs.Modified()
        if len(self._label_vertices):
            self.canvas.move_labels(P[self._label_vertices])
        if self._marks and not self.previewing:
            self.canvas.overlay.set_marks([(P[v], k) for v, k in self._marks])

    def suppress_labels(self, on: bool) -> None:
        """Hide the marker labels for a while (playback, slider drags). The glyphs stay."""
        self._labels_suppressed = bool(on)
        self.canvas.show_labels(not (on or self.previewing))
        self.canvas.refresh_overlay()

    # -- camera ---------------------------------------------------------------
    def reset_camera(self) -> None:
        """A three-quarter view from +z (y up), framing the mesh."""
        if self.poly is None:
            return
        self.plotter.view_vector(VIEW_DIRECTION, viewup=(0.0, 1.0, 0.0), render=False)
        self.plotter.reset_camera(bounds=self.poly.bounds, render=False)
        self.plotter.renderer.GetActiveCamera().Zoom(1.3)   # reset frames the bounding sphere: loose
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()

    #: view presets: (direction from the focal point to the camera, view up)
    PRESETS = {"front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), "side": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
               "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0))}

    def view_preset(self, name: str) -> None:
        """Look from the ``front`` (+z), the ``side`` (+x) or the ``top`` (+y), framing the mesh as
        it is shown now."""
        if self.poly is None:
            return
        direction, up = self.PRESETS[name]
        self.plotter.view_vector(direction, viewup=up, render=False)
        self.frame_all()

    def frame_all(self) -> None:
        """Frame the mesh as it is shown now (the current pose, not the reference), keeping the
        camera's direction."""
        if self.poly is None:
            return
        self.frame_points(np.asarray(self._points))

    def frame_points(self, points: np.ndarray, least: float = 0.0) -> None:
        """Centre on ``points (k, 3)`` and come as close as fits them in the view (their bounding
        sphere, at least ``least`` across), keeping the camera's direction."""
        P = np.asarray(points, np.float64).reshape(-1, 3)
        if not len(P):
            return
        lo, hi = P.min(axis=0), P.max(axis=0)
        pad = np.maximum(0.0, least - (hi - lo)) / 2
        lo, hi = lo - pad, hi + pad
        self.plotter.reset_camera(bounds=[lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]], render=False)
        self.plotter.renderer.GetActiveCamera().Zoom(1.3)   # reset frames the bounding sphere: loose
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()

    def camera(self) -> dict:
        """The camera as plain numbers (saved in the project)."""
        cam = self.plotter.renderer.GetActiveCamera()
        return {"position": list(cam.GetPosition()), "focal_point": list(cam.GetFocalPoint()),
                "view_up": list(cam.GetViewUp()), "view_angle": float(cam.GetViewAngle()),
                "parallel_scale": float(cam.GetParallelScale()),
                "parallel": bool(cam.GetParallelProjection())}

    def set_camera(self, data: dict) -> bool:
        """Restore :meth:`camera`'s numbers; False (camera unchanged) when they are not valid."""
        try:
            pos, fp, up = (np.asarray(data[k], float).reshape(3) for k in ("position", "focal_point", "view_up"))
            angle = float(data.get("view_angle", 30.0))
            scale = float(data.get("parallel_scale", 1.0))
        except (KeyError, TypeError, ValueError):
            return False
        if not (np.isfinite(pos).all() and np.isfinite(fp).all() and np.isfinite(up).all()) \
                or np.linalg.norm(pos - fp) == 0 or np.linalg.norm(up) == 0 or not 0 < angle < 180:
            return False
        cam = self.plotter.renderer.GetActiveCamera()
        cam.SetPosition(*pos)
        cam.SetFocalPoint(*fp)
        cam.SetViewUp(*up)
        cam.SetViewAngle(angle)
        cam.SetParallelScale(scale)
        cam.SetParallelProjection(bool(data.get("parallel", False)))
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()
        return True

    def center_on(self, vertex: int) -> None:
        """Move the camera focal point onto ``vertex`` (keeping its direction and distance)."""
        if self._points is None:
            return
        self.center_on_point(self._points[vertex])

    def center_on_point(self, point) -> None:
        """Move the camera focal point onto world ``point (3,)`` (keeping direction and distance)."""
        if self._points is None:
            return
        cam = self.plotter.renderer.GetActiveCamera()
        p = np.asarray(point, float)
        fp = np.asarray(cam.GetFocalPoint())
        pos = np.asarray(cam.GetPosition())
        cam.SetFocalPoint(*p)
        cam.SetPosition(*(pos + p - fp))
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()

    def render(self) -> None:
        """Schedule one render on the event loop (many edits coalesce into a single frame). Each
        call moves it behind the work already queued (such as the scene's coalesced marker
        redraw), so that work lands in the same frame instead of costing another."""
        self._render_timer.start(0)

    def render_now(self) -> None:
        """Render at once (when the view is on screen)."""
        self._render_timer.stop()
        if not getattr(self.plotter, "_closed", True) and self.plotter.render_window is not None \
                and self.widget.isVisible():
            self.canvas.draw()

    # -- picking --------------------------------------------------------------
    def _ensure_locator(self) -> None:
        self._flush_pending(normals=False)    # the pick is on the full mesh's points (not its normals)
        if self._locator is None and self.poly is not None:
            loc = vtkStaticCellLocator()
            loc.SetDataSet(self.poly)
            loc.BuildLocator()
            self._locator = loc
            self._picker.RemoveAllLocators()
            self._picker.AddLocator(loc)

    def to_display(self, x: float, y: float) -> tuple[float, float]:
        """Qt widget coordinates -> VTK display coordinates (origin bottom-left, device pixels)."""
        ratio = self.widget.devicePixelRatioF()
        return x * ratio, (self.widget.height() - y - 1) * ratio

    def from_world(self, point) -> QtCore.QPoint:
        """The widget pixel showing world ``point`` (for tests and tooltips)."""
        ren = self.plotter.renderer
        ren.SetWorldPoint(*np.asarray(point, float), 1.0)
        ren.WorldToDisplay()
        dx, dy, _ = ren.GetDisplayPoint()
        ratio = self.widget.devicePixelRatioF()
        return QtCore.QPoint(int(round(dx / ratio)), int(round(self.widget.height() - 1 - dy / ratio)))

    def pick_vertex(self, x: float, y: float) -> int:
        """The corner nearest (on screen) to widget pixel (x, y) of the triangle under it; -1 for none
        (the fallback of :meth:`pick_at`)."""
        if self.poly is None or self.actor is None:
            return -1
        self._ensure_locator()
        dx, dy = self.to_display(x, y)
        hidden = not self.actor.GetVisibility()
        if hidden:                  # the proxy is shown: the picker skips hidden actors
            self.actor.SetVisibility(True)
        try:
            hit = self._picker.Pick(dx, dy, 0, self.plotter.renderer)
        finally:
            if hidden:
                self.actor.SetVisibility(False)
        if not hit:
            return -1
        cell = self._picker.GetCellId()
        if cell < 0 or cell >= self.mesh.n_faces:
            return -1
        corners = self.mesh.faces[cell]
        xy, ok = self.screen_points()
        d = np.linalg.norm(xy[corners] - (x, y), axis=1)
        return int(corners[int(np.argmin(np.where(ok[corners], d, np.inf)))]) if ok[corners].any() else int(corners[0])

    def screen_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Widget pixels ``(n, 2)`` of the displayed vertices with the current camera, and which are
        in front of it and inside the view ``(n,)`` (cached per camera, points and size)."""
        cam = self.plotter.renderer.GetActiveCamera()
        w, h = self.plotter.render_window.GetSize()
        key = (cam.GetMTime(), self._points_version, w, h, self.widget.height())
        if self._screen is None or self._screen[0] != key:
            matrix, viewport = camera_projection(self.plotter.renderer, w, h)
            xy, ok = project(np.asarray(self._points), matrix, viewport, self.widget.devicePixelRatioF(),
                             self.widget.height())
            self._screen = (key, xy, ok)
        return self._screen[1], self._screen[2]

    def _eye(self, points: np.ndarray) -> np.ndarray:
        """Where the ray to each of ``points (k, 3)`` starts: the camera (or, in parallel projection,
        far back along the view direction)."""
        cam = self.plotter.renderer.GetActiveCamera()
        if cam.GetParallelProjection():
            far = 2.0 * (float(np.linalg.norm(np.ptp(np.asarray(self._points), axis=0))) + cam.GetDistance())
            return points - np.asarray(cam.GetDirectionOfProjection()) * far
        return np.broadcast_to(np.asarray(cam.GetPosition(), np.float64), points.shape)

    def visible_points(self, points: np.ndarray) -> np.ndarray:
        """``(k,)``: whether nothing of the mesh lies between the camera and each of ``points (k, 3)``
        (points on the surface, such as vertices; a ray cast against the cell locator)."""
        P = np.asarray(points, np.float64).reshape(-1, 3)
        out = np.ones(len(P), bool)
        if self.poly is None or not len(P):
            return out
        self._ensure_locator()
        eyes = self._eye(P)
        t, x, pc, sub, cell = reference(0.0), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], reference(0), reference(0)
        ends = eyes + (P - eyes) * (1.0 - 1e-4)
        for i in range(len(P)):
            if self._locator.IntersectWithLine(eyes[i].tolist(), ends[i].tolist(), 0.0, t, x, pc, sub, cell):
                out[i] = False
        return out

    def _nearest_visible(self, candidates: np.ndarray, x: float, y: float, radius: float) -> int:
        """The visible vertex of ``candidates`` nearest to widget pixel (x, y) within ``radius``; -1."""
        if not len(candidates):
            return -1
        xy, ok = self.screen_points()
        d = np.linalg.norm(xy[candidates] - (x, y), axis=1)
        near = np.flatnonzero(ok[candidates] & (d <= radius))
        if not near.size:
            return -1
        P = np.asarray(self._points)
        for j in near[np.argsort(d[near], kind="stable")]:
            v = int(candidates[j])
            if self.visible_points(P[v][None])[0]:
                return v
        return -1

    def marker_at(self, x: float, y: float) -> int:
        """The vertex of the visible marker glyph under widget pixel (x, y), -1 for none."""
        if self.poly is None or not len(self._marker_vertices):
            return -1
        return self._nearest_visible(self._marker_vertices, x, y, MARKER_HIT)

    def pick_at(self, x: float, y: float, markers: bool = True) -> int:
        """The vertex a click at widget pixel (x, y) picks (see the module docstring); -1 for none.
        ``markers=False`` ignores the marker glyphs (where a dragged marker end lands)."""
        if self.poly is None or self.actor is None or self.previewing:
            return -1                       # nothing is picked on a preview (an approximation)
        if markers:
            v = self.marker_at(x, y)
            if v >= 0:
                return v
        xy, ok = self.screen_points()
        box = ok & (np.abs(xy[:, 0] - x) <= SNAP_PIXELS) & (np.abs(xy[:, 1] - y) <= SNAP_PIXELS)
        box &= self._on_surface()          # a vertex no face uses is not drawn, nor a marker's place
        v = self._nearest_visible(np.flatnonzero(box), x, y, SNAP_PIXELS)
        return v if v >= 0 else self.pick_vertex(x, y)

    def _on_surface(self) -> np.ndarray:
        """``(n,)``: the vertices a face uses (worked out once per mesh: set_mesh forgets it)."""
        if self._used is None:
            self._used = np.zeros(self.mesh.n_vertices, bool)
            self._used[np.asarray(self.mesh.faces).ravel()] = True
        return self._used

    # -- mouse ------------------------------------------------------------------
    @property
    def dragging(self) -> bool:
        """A marker end is being dragged (moved past the click slop)."""
        return self._drag is not None and self._drag["moved"]

    def cancel_drag(self) -> bool:
        """Abandon a marker drag (Esc); True when there was one."""
        if self._drag is None:
            return False
        drag, self._drag = self._drag, None
        if drag["moved"]:
            self.drag_finished.emit(drag["vertex"], -1)
        return True

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt API
        et = event.type()
        E = QtCore.QEvent.Type
        left = Qt.MouseButton.LeftButton
        if et == E.MouseButtonPress and event.button() == left:
            pos = event.position()
            self._press = pos
            if event.modifiers() == Qt.KeyboardModifier.NoModifier:
                v = self.marker_at(pos.x(), pos.y())
                if v >= 0:                 # a press on a marker: a click selects it, a drag moves it
                    self._drag = {"vertex": v, "start": pos, "moved": False, "to": v}
                    return True            # the camera stays still
        elif et == E.MouseButtonDblClick and event.button() == left:
            pos = event.position()
            v = self.marker_at(pos.x(), pos.y())
            if v >= 0:
                self._drag = None
                self._press = None
                self.vertex_double_clicked.emit(v)
                return True
        elif et == E.MouseMove and self._drag is not None:
            if event.buttons() & left:
                pos = event.position()
                drag = self._drag
                if not drag["moved"] and (pos - drag["start"]).manhattanLength() > CLICK_SLOP:
                    drag["moved"] = True
                if drag["moved"]:
                    to = self.pick_at(pos.x(), pos.y(), markers=False)
                    if to != drag["to"] or to < 0:
                        drag["to"] = to
                        self.drag_moved.emit(drag["vertex"], to)
            return True
        elif et == E.MouseButtonRelease and event.button() == left:
            start, self._press = self._press, None
            pos = event.position()
            if self._drag is not None:
                drag, self._drag = self._drag, None
                if not drag["moved"]:
                    self.click_modifiers = event.modifiers()
                    self.vertex_clicked.emit(drag["vertex"])
                else:
                    to = self.pick_at(pos.x(), pos.y(), markers=False)
                    self.drag_finished.emit(drag["vertex"], to)
                return True
            if start is not None and (pos - start).manhattanLength() <= CLICK_SLOP:
                vertex = self.pick_at(pos.x(), pos.y())
                if vertex >= 0:
                    self.click_modifiers = event.modifiers()
                    self.vertex_clicked.emit(vertex)
        elif et == E.MouseMove and not event.buttons():
            pos = event.position()
            # at once, not on a timer: the ring must follow the cursor within a frame
            self._emit_hover(self.pick_at(pos.x(), pos.y()))
        elif et == E.Leave:
            self._emit_hover(-1)
        elif et in (E.KeyPress, E.KeyRelease):
            # VTK's own keys ('q' exit, 'w' wireframe, '3' stereo, ...) would fight the window's
            # shortcuts and can break software GL: keys are the window's business.
            event.ignore()
            return True
        return False

    def _emit_hover(self, vertex: int) -> None:
        if vertex != self._last_hover:
            self._last_hover = vertex
            self.hovered.emit(vertex)

    @property
    def hover_vertex(self) -> int:
        """The vertex the cursor is over (what a click would pick), -1 for none."""
        return max(self._last_hover, -1)

    # -- images ---------------------------------------------------------------
    def image(self) -> np.ndarray:
        """The rendered view as an (h, w, 3) uint8 array (top row first)."""
        self._render_timer.stop()
        self.canvas.draw()
        w2i = vtkWindowToImageFilter()
        w2i.SetInput(self.plotter.render_window)
        w2i.SetInputBufferTypeToRGB()
        w2i.ReadFrontBufferOff()
        w2i.Update()
        img = w2i.GetOutput()
        w, h, _ = img.GetDimensions()
        arr = vtk_to_numpy(img.GetPointData().GetScalars()).reshape(h, w, -1)
        return np.ascontiguousarray(arr[::-1, :, :3])

    def close_view(self) -> None:
        self._render_timer.stop()
        self._idle_timer.stop()
        self._proxy_job.shutdown()
        self.canvas.close_canvas()


class CameraLink:
    """Links the cameras of two views (one camera shared; each render follows the other) or
    unlinks them (the right view gets its own copy of the shared camera)."""

    def __init__(self, left: MeshView, right: MeshView) -> None:
        self.left, self.right = left, right
        self._observer = None
        self._busy = False

    @property
    def linked(self) -> bool:
        return self.right.plotter.renderer.GetActiveCamera() is self.left.plotter.renderer.GetActiveCamera()

    def set(self, on: bool) -> None:
        from vtkmodules.vtkRenderingCore import vtkCamera

        left, right = self.left.plotter.renderer, self.right.plotter.renderer
        shared = left.GetActiveCamera()
        if self._observer is not None:
            shared.RemoveObserver(self._observer)
            self._observer = None
        self.left.partner = self.right if on else None
        self.right.partner = self.left if on else None
        if on:
            right.SetActiveCamera(shared)

            def sync(*_):
                if self._busy:
                    return
                self._busy = True
                try:
                    right.ResetCameraClippingRange()
                    left.ResetCameraClippingRange()
                    self.right.render()
                    self.left.render()
                finally:
                    self._busy = False

            self._observer = shared.AddObserver("ModifiedEvent", sync)
            sync()
        elif right.GetActiveCamera() is shared:
            cam = vtkCamera()
            cam.DeepCopy(shared)
            right.SetActiveCamera(cam)
            self.right.render()

    def reset(self) -> None:
        """Reset both cameras (linked: one view framing both meshes)."""
        if self.linked:
            bounds = [v.poly.bounds for v in (self.left, self.right) if v.poly is not None]
            if bounds:
                b = np.array(bounds)
                merged = [b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max(), b[:, 4].min(),
                          b[:, 5].max()]
                self.left.plotter.reset_camera(bounds=merged, render=False)
                self.left.render()
                self.right.render()
            return
        for v in (self.left, self.right):
            v.reset_camera()


def numpy_to_qimage(arr: np.ndarray) -> QtGui.QImage:
    arr = np.ascontiguousarray(arr[:, :, :3], dtype=np.uint8)
    h, w, _ = arr.shape
    img = QtGui.QImage(arr.data, w, h, 3 * w, QtGui.QImage.Format.Format_RGB888)
    return img.copy()
