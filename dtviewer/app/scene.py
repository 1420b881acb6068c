"""What the two views show, drawn from the document model.

:class:`Scene` observes the model's events and draws: the meshes, the marker glyphs (coalesced to
one redraw per event-loop pass) and their labels (the view's label mode), the shown pose and its
transfer (through the timeline's :class:`~dtviewer.app.timeline.PlaybackController`), the
deformed-source overlay, the colouring (:func:`dtviewer.app.colors.coloring` with the *current*
correspondence and its fit, with the heatmap's colour bar on both views), the pins, the ghost
target, the highlighted regions (the check's, the fit's), the linked cameras and the view presets.
A result that is out of date is never drawn: the views fall back to plain colours and the source
reference's transfer is not shown.

The fit of a current correspondence (:func:`dtviewer.core.quality.fit_details_iter`: distances on
both meshes, flipped triangles, the worst regions) is measured once per correspondence as a
:class:`~dtviewer.app.worker.LatestJob` and stored as the model's ``distances`` result: the heatmap
and the correspondence panel's worst regions read it.

**Hover and drag feedback** (:meth:`Scene.hover`, :meth:`Scene.drag`): the vertex a click would pick
gets a ring; over a marker, both of its ends get one (the click selects it) and its label shows in
the "selected and hovered" label mode; a dragged marker end shows where it would land (or, red, that
the vertex there is taken).  All of it is the views' 2-D overlay: no 3-D frame is rendered for it.
The camera moves only when asked (the table, F, the presets), never after a pick.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from PySide6 import QtCore

from . import colors
from .state import StateError
from .views import CameraLink
from .vtk_arrays import faces_to_vtk
from .worker import LatestJob

PIN_COLOR = (1.0, 0.85, 0.1)
REGION_COLOR = (1.0, 0.2, 0.25)
GHOST_COLOR = (0.75, 0.78, 0.85)
GHOST_OPACITY = 0.22


class Scene(QtCore.QObject):
    """Draws the model onto the source (left) and target (right) views."""

    status = QtCore.Signal(str)
    failed = QtCore.Signal(str, object)

    def __init__(self, state, left, right, playback, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.left, self.right = left, right
        self.views = {"source": left, "target": right}
        self.playback = playback
        self.link = CameraLink(left, right)
        self.previewing = False
        self._shown = {"source": None, "target": None}
        self._pins_poly: pv.PolyData | None = None
        self._ghost_for = None
        self.highlighted: dict[str, np.ndarray] = {}
        self.hovered: tuple[str, int] | None = None      # (side, vertex) under the cursor
        self.hovered_marker: int | None = None
        self.dragged: tuple[str, int, int] | None = None  # (side, marker id, vertex it would land on)
        self.distances = LatestJob("distances", self, session=state)
        self.distances.finished.connect(self._distances_done)
        self.distances.failed.connect(lambda f: self.failed.emit("Heatmap", f))
        self._distance_fp = None
        self._markers_timer = QtCore.QTimer(self)
        self._markers_timer.setSingleShot(True)
        self._markers_timer.timeout.connect(self.refresh_markers_now)
        self._source_render_timer = QtCore.QTimer(self)   # see show_pose
        self._source_render_timer.setSingleShot(True)
        self._source_render_timer.timeout.connect(lambda: self.left.render())
        from .mesh_facts import MeshFacts

        self.facts = MeshFacts.of(state)       # the closed-surface test, once per mesh (a big one's on a worker)
        for view in self.views.values():
            view.facts = self.facts
            self.facts.ready.connect(view.facts_ready)
            view.anchored |= {"pins", "check-region"}     # at the full mesh's points: hidden in a preview
            view.set_smooth_shading(state.view.smooth_shading)
            view.set_back_face_culling(state.view.cull_back_faces)
        playback.frameDrawn.connect(lambda i: self._target_points_changed())
        playback.frameDrawn.connect(lambda i: self._render_waiting_source())
        # while the target previews a frame, the source view keeps its proxy too (full frames together)
        playback.previewDrawn.connect(lambda i: left.hold_full(True))
        playback.previewDrawn.connect(lambda i: self._render_waiting_source())   # rig mode's comes later
        playback.frameDrawn.connect(lambda i: left.hold_full(False))
        playback.previewEnded.connect(lambda: left.hold_full(False))
        ev = state.events
        ev.meshes.connect(self.meshes_changed)
        ev.markers.connect(self.refresh_markers)
        ev.pending.connect(self.refresh_markers)
        ev.selection.connect(self._selection_changed)
        ev.correspondence.connect(self.correspondence_changed)
        ev.pins.connect(self.pins_changed)
        ev.transfer.connect(self.transfer_settings_changed)
        ev.pose.connect(lambda: self.show_pose(state.view.pose_index))
        ev.view.connect(self.view_changed)

    # -- model events -----------------------------------------------------------
    def meshes_changed(self) -> None:
        st = self.state
        for side, view in self.views.items():
            mesh = st.mesh(side)
            if self._shown[side] is not mesh:
                self._shown[side] = mesh
                view.set_mesh(mesh)
                if self.hovered is not None and self.hovered[0] == side:
                    self.hovered = None          # that vertex was on the mesh replaced
                if self.dragged is not None and self.dragged[0] == side:
                    self.dragged = None
        if st.view.link_cameras:
            self.link.set(True)
        self.playback.reset()
        if st.source is not None:
            self.show_pose(st.view.pose_index)
        self.apply_colors()
        self.update_ghost()
        self._pins_poly = None
        self.update_pins()
        self.refresh_markers()

    def correspondence_changed(self) -> None:
        self.playback.reset()
        self.apply_colors()
        self.update_overlay()
        self.request_distances()        # the fit: the heatmap and the worst regions
        st = self.state
        shown = self._shown["source"] is st.source and self._shown["target"] is st.target
        if shown and st.source is not None and st.view.pose_index >= 0:
            self.show_pose(st.view.pose_index)     # transfer (or untransfer) the shown pose

    def pins_changed(self) -> None:
        """A new pin set: one new factorization (on the worker), then the shown pose again."""
        self._pins_poly = None
        self.playback.reset()
        if self.state.source is not None and self._shown["target"] is self.state.target:
            self.show_pose(self.state.view.pose_index)
        self.update_pins()

    def transfer_settings_changed(self) -> None:
        """New transfer settings: one new factorization (on the worker), then the shown pose again;
        the unmatched-triangles colouring's line names the weight."""
        self.playback.reset()
        if self.state.source is not None and self._shown["target"] is self.state.target:
            self.show_pose(self.state.view.pose_index)
        if self.state.view.color_mode == "unmatched":
            self.apply_colors()

    def view_changed(self, name: str) -> None:
        v = self.state.view
        if name == "link_cameras":
            self.link.set(v.link_cameras)
        elif name in ("show_markers", "label_mode"):
            self.refresh_markers()
        elif name == "smooth_shading":
            for view in self.views.values():
                view.set_smooth_shading(v.smooth_shading)
            if self.playback.session is not None:
                self.playback.session.want_normals = v.smooth_shading   # computed with each frame
        elif name == "cull_back_faces":
            for view in self.views.values():
                view.set_back_face_culling(v.cull_back_faces)
        elif name == "show_deformed":
            self.update_overlay()
        elif name == "color_mode":
            self.apply_colors()
        elif name == "ghost_target":
            self.update_ghost()

    def _selection_changed(self) -> None:
        # never a camera move here: a pick selects too (the table asks for centring itself)
        self.refresh_markers()

    # -- markers ----------------------------------------------------------------
    def refresh_markers(self) -> None:
        """Redraw the marker glyphs once, on the next event-loop pass (edits coalesce)."""
        if not self._markers_timer.isActive():
            self._markers_timer.start(0)

    def refresh_markers_now(self) -> None:
        self._markers_timer.stop()
        st = self.state
        moving = st.repick[0] if st.repick is not None else None
        for side, view in self.views.items():
            if st.mesh(side) is None:
                continue
            items = []
            for m in st.markers:
                kind = "selected" if m.id == st.selected else "committed"
                if m.id == moving and st.repick[1] == side:
                    kind = "pending"
                items.append((m.vertex(side), m.id, kind))
            if st.pending is not None and st.pending[0] == side:
                items.append((st.pending[1], -1, "pending"))
            view.set_markers(items, labels=False, visible=st.view.show_markers)
        self._sync_hover()
        self.update_labels()
        self._update_marks()

    def _sync_hover(self) -> None:
        """The hovered marker after an edit: the marker on the hovered vertex now (it may have
        been deleted, undone or moved away while the cursor stayed)."""
        st = self.state
        owner = None
        if self.hovered is not None:
            side, v = self.hovered
            mesh = st.mesh(side)
            if mesh is None or not 0 <= v < mesh.n_vertices:
                self.hovered = None
            else:
                owner = st.owner(side, v)
        self.hovered_marker = owner.id if owner is not None else None

    def label_mode(self) -> str:
        """The label mode in effect: ``all``, ``selected`` (selected and hovered) or ``none``."""
        st = self.state
        return st.view.labels_for(len(st.markers)) if st.view.show_markers else "none"

    def update_labels(self) -> None:
        """The labels of the label mode: every marker's number (the selected and hovered ones with
        their names, boxed, placed first), or only the selected and hovered ones, or none."""
        st = self.state
        mode = self.label_mode()
        for side, view in self.views.items():
            if st.mesh(side) is None:
                continue
            items = []
            if mode != "none":
                for m in st.markers:
                    rank = 0 if m.id == st.selected else 1 if m.id == self.hovered_marker else 2
                    if rank == 2 and mode == "selected":
                        continue
                    text = f"{m.id} {m.name}".strip() if rank < 2 else str(m.id)
                    items.append((m.vertex(side), text, rank, rank < 2))
                if st.pending is not None and st.pending[0] == side:
                    items.append((st.pending[1], "?", 0, True))
            view.set_marker_labels(items)

    # -- hover and drag ---------------------------------------------------------------
    def hover(self, side: str, vertex: int) -> None:
        """The cursor is over ``vertex`` of ``side`` (-1: over nothing): ring the vertex a click
        would pick, and both ends of a marker there."""
        st = self.state
        self.hovered = (side, vertex) if vertex >= 0 else None
        owner = st.owner(side, vertex) if vertex >= 0 and st.mesh(side) is not None else None
        marker = owner.id if owner is not None else None
        if marker != self.hovered_marker:
            self.hovered_marker = marker
            self.update_labels()             # the hovered marker's label (named, boxed)
        self._update_marks()

    def drag(self, side: str, vertex: int, to: int) -> None:
        """The end of the marker on ``vertex`` of ``side`` is being dragged onto ``to`` (-1: over
        nothing); ``vertex`` -1 ends the drag's feedback."""
        st = self.state
        owner = st.owner(side, vertex) if vertex >= 0 else None
        self.dragged = (side, owner.id, to) if owner is not None else None
        self._update_marks()

    def _update_marks(self) -> None:
        st = self.state
        marks = {side: [] for side in self.views}
        if self.dragged is not None:
            side, mid, to = self.dragged
            if to >= 0:
                other = st.owner(side, to)
                marks[side].append((to, "refused" if other is not None and other.id != mid else "drag"))
            try:
                m = st.marker(mid)
                other_side = "target" if side == "source" else "source"
                marks[other_side].append((m.vertex(other_side), "partner"))
            except Exception:  # noqa: BLE001 - the marker went away (undo): no feedback
                pass
        elif self.hovered is not None:
            side, v = self.hovered
            if self.hovered_marker is not None:
                m = st.marker(self.hovered_marker)
                marks[side].append((v, "hover-marker"))
                other_side = "target" if side == "source" else "source"
                if st.mesh(other_side) is not None:
                    marks[other_side].append((m.vertex(other_side), "partner"))
            else:
                marks[side].append((v, "hover"))
        for side, view in self.views.items():
            view.set_marks(marks[side])

    # -- cameras: presets ---------------------------------------------------------------
    def view_preset(self, name: str) -> None:
        """Both views from the ``front``, the ``side`` or the ``top``, each framing its mesh as shown."""
        for view in self.views.values():
            view.view_preset(name)
            if self.state.view.link_cameras:
                break                      # one camera: the source view's framing
        if self.state.view.link_cameras:
            self.frame_all()

    def frame_all(self) -> None:
        """Frame the meshes as they are shown now (the current pose and its transfer)."""
        if self.state.view.link_cameras:
            pts = [np.asarray(v.points) for v in self.views.values() if v.poly is not None]
            if pts:
                self.left.frame_points(np.concatenate(pts))
                self.right.render()
            return
        for view in self.views.values():
            view.frame_all()

    def frame_selected(self) -> None:
        """Come close to the selected marker: each view centres on its end and frames its
        neighbourhood (a tenth of the mesh's size)."""
        st = self.state
        if st.selected is None:
            raise StateError("select a marker first (click it, or pick a row of the marker table)")
        m = st.marker(st.selected)
        for side, view in self.views.items():
            if view.poly is None:
                continue
            P = np.asarray(view.points)
            size = 0.1 * float(np.linalg.norm(np.ptp(P, axis=0)))
            view.frame_points(P[m.vertex(side)][None], least=size)
            if st.view.link_cameras:
                break

    def suppress_labels(self, on: bool) -> None:
        for view in self.views.values():
            view.suppress_labels(on)

    def center_selected(self) -> None:
        st = self.state
        if st.selected is None:
            return
        m = st.marker(st.selected)
        self.left.center_on(m.source)
        if not st.view.link_cameras:
            self.right.center_on(m.target)

    # -- poses --------------------------------------------------------------------
    def show_pose(self, index: int) -> None:
        """Show source pose ``index`` (-1: the reference) and, with a current correspondence, its
        transfer: at once when cached, else when the worker has solved it (only the newest request
        is drawn). The source view waits for an uncached transfer so that both poses appear
        together; a fallback timer bounds the wait."""
        st = self.state
        if st.source is None:
            return
        index = index if st.poses is not None and 0 <= index < len(st.poses) else -1
        self.playback.reset()
        waiting = False
        if st.target is not None:
            if index < 0 or st.correspondence is None:
                self.playback.cancel_wanted()
                self.right.set_points(st.target.vertices)
                self._target_points_changed()
            else:
                waiting = (not self.playback.show(index) and self.playback.active
                           and self.playback.preview != index)      # a preview is drawn: both now
        pair = self.playback.normals(index) if index >= 0 and st.correspondence is not None else None
        self.left.set_points(st.source.vertices if index < 0 else st.poses.vertices[index],
                             render=not waiting, normals=None if pair is None else pair[1])
        if waiting:
            self._source_render_timer.start(250)
        else:
            self._source_render_timer.stop()
        self.update_overlay()

    def _render_waiting_source(self) -> None:
        if self._source_render_timer.isActive():
            self._source_render_timer.stop()
            self.left.render()

    def _target_points_changed(self) -> None:
        self.update_pins()

    # -- overlay and colours ----------------------------------------------------
    def draw_preview(self, vertices) -> None:
        """The deformed source of a running solve over the target (None: the solve is over)."""
        if vertices is None:
            self.previewing = False
            self.update_overlay()
            return
        if self.state.source is None:
            return
        self.previewing = True
        view = self.right
        if view.overlay is not None and view.overlay.n_points == len(vertices):
            view.set_overlay(vertices, visible=True)
        else:
            view.set_overlay(vertices, self.state.source.faces, visible=True)

    def update_overlay(self) -> None:
        st = self.state
        corr = st.correspondence
        if self.previewing:
            return
        if corr is None or st.source is None or st.view.pose_index >= 0:
            self.right.set_overlay(None)
        else:
            self.right.set_overlay(corr.deformed, st.source.faces, visible=st.view.show_deformed)

    def apply_colors(self) -> None:
        """Colour both meshes by the colour mode (:func:`dtviewer.app.colors.coloring`); the
        heatmap's colour bar on the views it colours, none otherwise."""
        st = self.state
        mode = st.view.color_mode
        fit = None
        if mode == "heatmap" and st.correspondence is not None and st.target is not None:
            res = st.result("distances")
            if res is not None:
                fit = res.value
            else:
                self.request_distances()
        left, right, message = colors.coloring(mode, st.source, st.target, st.correspondence, fit,
                                               st.transfer_settings.unmatched_weight)
        for view, spec in ((self.left, left), (self.right, right)):
            if view.poly is not None:
                view.set_colors(spec["mode"], point_rgb=spec.get("point_rgb"), cell_rgb=spec.get("cell_rgb"))
            view.set_colorbar(spec.get("colorbar"))
        if message:
            self.status.emit(message)
        self.refresh_markers()

    def request_distances(self) -> None:
        """Measure the fit of the current correspondence (once per correspondence, on a worker)."""
        st = self.state
        corr, src, tgt = st.correspondence, st.source, st.target
        if corr is None or src is None or tgt is None or st.result("distances") is not None:
            return
        fp = st.fingerprint("distances")
        if fp == self._distance_fp and self.distances.busy:
            return
        from dtviewer.core.quality import fit_details_iter

        # regions near an unnamed marker are named by its id, as the markers table shows it
        markers = st.to_markers()
        markers.names = [m.name or f"marker {m.id}" for m in st.markers]
        self._distance_fp = fp
        self.distances.start(lambda: fit_details_iter(src, tgt, corr.deformed, corr.pairs, markers))

    def _distances_done(self, d) -> None:
        self.state.store("distances", d, self._distance_fp)
        if self.state.result("distances") is not None and self.state.view.color_mode == "heatmap":
            self.apply_colors()

    # -- pins, ghost, highlighted region ------------------------------------------
    def update_pins(self) -> None:
        """Draw the pins at the target view's current points (in place when the set is unchanged)."""
        view, pins = self.right, self.state.pins
        if view.poly is None or not len(pins) or self.state.target is not view.mesh:
            if "pins" in view.plotter.actors:
                view.plotter.remove_actor("pins", render=False)
                view.render()
            self._pins_poly = None
            return
        idx = np.asarray(pins.vertices(), np.int64)
        pts = np.asarray(view.points)[idx]
        if self._pins_poly is not None and "pins" in view.plotter.actors and self._pins_poly.n_points == len(idx):
            self._pins_poly.points[:] = pts
            self._pins_poly.GetPoints().Modified()
            self._pins_poly.Modified()
        else:
            self._pins_poly = pv.PolyData(pts.copy())
            view.plotter.add_mesh(self._pins_poly, name="pins", color=PIN_COLOR, point_size=13,
                                  render_points_as_spheres=True, pickable=False, reset_camera=False,
                                  render=False)
        view.render()

    def update_ghost(self) -> None:
        """Draw (or remove) the translucent target reference in the target view."""
        view = self.right
        tgt = self.state.target
        want = self.state.view.ghost_target and tgt is not None and view.poly is not None
        present = "ghost" in view.plotter.actors
        if not want:
            if present:
                view.plotter.remove_actor("ghost", render=False)
                view.render()
            self._ghost_for = None
            return
        if present and self._ghost_for is tgt:
            return
        ghost = pv.PolyData(tgt.vertices.copy(), faces_to_vtk(tgt.faces))
        view.plotter.add_mesh(ghost, name="ghost", color=GHOST_COLOR, opacity=GHOST_OPACITY,
                              pickable=False, reset_camera=False, render=False, lighting=True,
                              smooth_shading=False)
        self._ghost_for = tgt
        view.render()

    def highlight(self, regions: dict) -> None:
        """Mark ``{"source": ids, "target": ids}`` on both views (empty: clear)."""
        self.highlighted = dict(regions)
        for side, view in self.views.items():
            if "check-region" in view.plotter.actors:
                view.plotter.remove_actor("check-region", render=False)
            idx = regions.get(side)
            if idx is not None and len(idx) and view.poly is not None:
                cloud = pv.PolyData(np.asarray(view.points)[np.asarray(idx, np.int64)].copy())
                view.plotter.add_mesh(cloud, name="check-region", color=REGION_COLOR, point_size=6,
                                      render_points_as_spheres=True, pickable=False,
                                      reset_camera=False, render=False)
            view.render()

    # -- cameras ---------------------------------------------------------------------
    def cameras(self) -> dict:
        return {side: view.camera() for side, view in self.views.items() if view.poly is not None}

    def restore_cameras(self, data: dict) -> None:
        for side, view in self.views.items():
            if isinstance(data, dict) and isinstance(data.get(side), dict) and view.poly is not None:
                view.set_camera(data[side])

    def shutdown(self) -> None:
        self._markers_timer.stop()
        self._source_render_timer.stop()
        self.distances.shutdown()
        self.facts.shutdown()
