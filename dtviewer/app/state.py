"""Plain-Python model of the viewer: meshes, markers, selection, undo/redo.

Nothing here imports Qt or VTK, so every edit an artist can make in the
window is testable in milliseconds.  Widgets observe the state through
:meth:`AppState.subscribe` and change it only through its methods; every
marker edit is a :class:`Command` on the :class:`UndoStack`.

Events emitted (callbacks take no arguments):

``"meshes"``          source, target or poses changed
``"markers"``         the marker list changed (add, delete, rename, move, load)
``"pending"``         the half-picked marker (one end clicked) changed
``"selection"``       the selected marker changed
``"correspondence"``  a correspondence was solved, loaded or dropped
``"dirty"``           the unsaved-changes flag may have changed
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh, PoseSequence
from dtviewer.core.errors import DtviewerError

SIDES = ("source", "target")


class StateError(DtviewerError):
    """An edit that cannot be made; the message says why and what to do."""


@dataclass
class Marker:
    """One marker pair. ``id`` is stable across edits (shown in the table and the glyph labels)."""

    id: int
    source: int
    target: int
    name: str = ""

    def vertex(self, side: str) -> int:
        return self.source if side == "source" else self.target


# ---------------------------------------------------------------------------
# undo / redo


class Command:
    """An undoable edit of an :class:`AppState`."""

    text = "edit"

    def do(self, state: "AppState") -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def undo(self, state: "AppState") -> None:  # pragma: no cover - interface
        raise NotImplementedError


class UndoStack:
    """Linear undo history with a clean index (the state of the last save)."""

    def __init__(self) -> None:
        self._done: list[Command] = []
        self._undone: list[Command] = []
        self._clean: int | None = 0

    def push(self, cmd: Command, state: "AppState") -> None:
        cmd.do(state)
        self._done.append(cmd)
        self._undone.clear()
        if self._clean is not None and self._clean > len(self._done) - 1:
            self._clean = None  # the saved state can no longer be reached

    def undo(self, state: "AppState") -> Command | None:
        if not self._done:
            return None
        cmd = self._done.pop()
        cmd.undo(state)
        self._undone.append(cmd)
        return cmd

    def redo(self, state: "AppState") -> Command | None:
        if not self._undone:
            return None
        cmd = self._undone.pop()
        cmd.do(state)
        self._done.append(cmd)
        return cmd

    @property
    def can_undo(self) -> bool:
        return bool(self._done)

    @property
    def can_redo(self) -> bool:
        return bool(self._undone)

    @property
    def undo_text(self) -> str:
        return self._done[-1].text if self._done else ""

    @property
    def redo_text(self) -> str:
        return self._undone[-1].text if self._undone else ""

    def set_clean(self) -> None:
        self._clean = len(self._done)

    @property
    def is_clean(self) -> bool:
        return self._clean == len(self._done)

    def clear(self) -> None:
        self._done.clear()
        self._undone.clear()
        self._clean = 0


class AddMarkers(Command):
    def __init__(self, markers: list[Marker], text: str = "add marker") -> None:
        self.markers = markers
        self.text = text

    def do(self, state):
        for m in self.markers:
            state._insert(Marker(m.id, m.source, m.target, m.name))

    def undo(self, state):
        for m in self.markers:
            state._remove(m.id)


class DeleteMarkers(Command):
    def __init__(self, markers: list[tuple[int, Marker]]) -> None:
        self.markers = markers  # (row, marker) in ascending row order
        self.text = "delete marker" if len(markers) == 1 else f"delete {len(markers)} markers"

    def do(self, state):
        for _, m in self.markers:
            state._remove(m.id)

    def undo(self, state):
        for row, m in self.markers:
            state._insert(Marker(m.id, m.source, m.target, m.name), row)


class RenameMarker(Command):
    def __init__(self, marker_id: int, old: str, new: str) -> None:
        self.id, self.old, self.new = marker_id, old, new
        self.text = "rename marker"

    def do(self, state):
        state.marker(self.id).name = self.new

    def undo(self, state):
        state.marker(self.id).name = self.old


class MoveMarker(Command):
    def __init__(self, marker_id: int, side: str, old: int, new: int) -> None:
        self.id, self.side, self.old, self.new = marker_id, side, old, new
        self.text = f"move marker ({side})"

    def _set(self, state, v):
        setattr(state.marker(self.id), self.side, int(v))

    def do(self, state):
        self._set(state, self.new)

    def undo(self, state):
        self._set(state, self.old)


class ReplaceMarkers(Command):
    def __init__(self, old: list[Marker], new: list[Marker], text: str = "load markers") -> None:
        self.old, self.new, self.text = old, new, text

    def _put(self, state, items):
        state.markers = [Marker(m.id, m.source, m.target, m.name) for m in items]
        state._next_id = max([m.id for m in state.markers] + [state._next_id - 1]) + 1

    def do(self, state):
        self._put(state, self.new)

    def undo(self, state):
        self._put(state, self.old)


# ---------------------------------------------------------------------------
# mirror


def symmetry_plane(vertices: np.ndarray, axis: str | int | None = None) -> tuple[np.ndarray, float]:
    """The mirror plane of a mesh symmetric about an axis-aligned plane.

    Parameters
    ----------
    vertices : (n, 3)
    axis : "x", "y", "z" (or 0, 1, 2) for the plane's normal; None picks the
        axis whose reflection maps the vertices closest onto themselves.

    Returns
    -------
    normal (3,) unit vector and offset ``d`` with the plane ``normal . p = d``.
    The offset is the mean coordinate along the normal (on the plane for a
    symmetric vertex set).
    """
    from scipy.spatial import cKDTree

    V = np.asarray(vertices, np.float64)
    if isinstance(axis, str):
        axis = "xyz".index(axis.lower())
    candidates = [axis] if axis is not None else [0, 1, 2]
    tree = cKDTree(V) if len(candidates) > 1 else None
    best, best_err = candidates[0], np.inf
    sample = V[:: max(1, len(V) // 2000)]
    for a in candidates:
        if tree is None:
            break
        d = V[:, a].mean()
        R = sample.copy()
        R[:, a] = 2 * d - R[:, a]
        err = float(np.mean(tree.query(R)[0]))
        if err < best_err:
            best, best_err = a, err
    normal = np.zeros(3)
    normal[best] = 1.0
    return normal, float(V[:, best].mean())


def reflect(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Reflect ``points (k, 3)`` about the plane ``normal . p = offset``."""
    P = np.asarray(points, np.float64)
    dist = P @ normal - offset
    return P - 2 * dist[..., None] * normal


_SIDE_WORDS = [("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT")]
_SIDE_TOKEN = re.compile(r"(?<![A-Za-z0-9])([LlRr])(?![A-Za-z0-9])")


def mirror_name(name: str) -> str:
    """``left_eye`` -> ``right_eye``, ``brow.L`` -> ``brow.R``; other names get `` (mirror)``."""
    if not name:
        return ""
    out = name
    for a, b in _SIDE_WORDS:
        out = re.sub(f"{a}|{b}", lambda m: b if m.group(0) == a else a, out)
    if out == name:
        out = _SIDE_TOKEN.sub(lambda m: {"L": "R", "R": "L", "l": "r", "r": "l"}[m.group(1)], name)
    return out if out != name else f"{name} (mirror)"


# ---------------------------------------------------------------------------
# the state


@dataclass
class ViewSettings:
    """View options saved in the project file."""

    link_cameras: bool = False
    show_markers: bool = True
    show_labels: bool = True
    color_mode: str = "plain"     # plain | field | heatmap | unmatched
    show_deformed: bool = True    # the deformed source over the target
    cull_back_faces: bool = True  # skip back faces of closed meshes (same picture, faster)
    smooth_shading: bool = True   # interpolated vertex normals (False: faceted)
    mirror_axis: str = "auto"     # auto | x | y | z
    pose_index: int = -1          # -1: the source reference

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, data: dict | None) -> "ViewSettings":
        out = cls()
        for key, value in (data or {}).items():
            if hasattr(out, key) and isinstance(value, type(getattr(out, key))):
                setattr(out, key, value)
        return out


def pose_reference(source: Mesh, poses: PoseSequence, k: int) -> Mesh:
    """Source pose ``k`` as a reference mesh (the source's faces, no file), named
    ``<source>@<pose name>``."""
    base = source.name.split("@")[0]
    return Mesh(poses.vertices[k].copy(), source.faces, name=f"{base}@{poses.names[k]}", path=None)


class AppState:
    """Everything the window shows, without any widget."""

    def __init__(self) -> None:
        self.source: Mesh | None = None
        self.target: Mesh | None = None
        self.poses: PoseSequence | None = None
        self.pose_specs: list[str] = []
        self.markers: list[Marker] = []
        self.pending: tuple[str, int] | None = None
        self.repick: tuple[int, str] | None = None     # (marker id, side) being moved
        self.selected: int | None = None
        self.correspondence = None                     # dtviewer.core.correspondence.Correspondence
        self.correspondence_path = None
        # (pose index, file of the original source) when the source reference is one of the source
        # poses ("Use pose k as source reference"): a project stores it as that pose, not as a file
        self.source_origin: tuple[int, object] | None = None
        self.view = ViewSettings()
        self.project_path = None
        self.undo_stack = UndoStack()
        self._next_id = 0
        self._other_dirty = False
        self._listeners: dict[str, list[Callable[[], None]]] = {}
        self._trees: dict[str, object] = {}
        self._planes: dict[tuple[str, str], tuple[np.ndarray, float]] = {}

    # -- events -------------------------------------------------------------
    def subscribe(self, event: str, fn: Callable[[], None]) -> None:
        self._listeners.setdefault(event, []).append(fn)

    def emit(self, *events: str) -> None:
        for event in events:
            for fn in list(self._listeners.get(event, [])):
                fn()

    # -- meshes -------------------------------------------------------------
    def mesh(self, side: str) -> Mesh | None:
        return self.source if side == "source" else self.target

    def set_mesh(self, side: str, mesh: Mesh | None) -> list[str]:
        """Replace the source or target reference. Markers out of range for the new
        mesh are dropped (the returned notes say so); the correspondence is dropped."""
        if side not in SIDES:
            raise StateError(f"unknown side {side!r}")
        notes: list[str] = []
        setattr(self, side, mesh)
        if side == "source":
            self.source_origin = None
        self._trees.pop(side, None)
        for key in [k for k in self._planes if k[0] == side]:
            self._planes.pop(key)
        if side == "source" and self.poses is not None and (
                mesh is None or self.poses.vertices.shape[1] != mesh.n_vertices):
            self.poses, self.pose_specs = None, []
            notes.append("the source poses were unloaded: they do not match the new source")
        if self.pending and self.pending[0] == side:
            self.pending = None
        if mesh is not None and self.markers:
            bad = [m for m in self.markers if m.vertex(side) >= mesh.n_vertices]
            if bad:
                old = list(self.markers)
                self.undo_stack.push(ReplaceMarkers(old, [m for m in old if m not in bad],
                                                    "drop markers"), self)
                notes.append(f"{len(bad)} markers were dropped: their {side} vertex is beyond the new "
                             f"mesh's {mesh.n_vertices} vertices")
        if self.correspondence is not None:
            self.correspondence = None
            self.correspondence_path = None
            notes.append("the correspondence was dropped: it belongs to the previous mesh")
            self.emit("correspondence")
        self._other_dirty = True
        self.emit("meshes", "markers", "pending", "dirty")
        return notes

    def use_pose_as_source(self, k: int) -> list[str]:
        """Make source pose ``k`` the source reference (the poses and markers stay: same topology;
        the correspondence is dropped). A saved project remembers it as pose ``k`` of the poses.
        Returns notes."""
        if self.source is None or self.poses is None:
            raise StateError("load the source and its poses first")
        if not 0 <= k < len(self.poses):
            raise StateError(f"pose {k + 1} does not exist: there are {len(self.poses)} source poses")
        origin = self.source_origin[1] if self.source_origin is not None else self.source.path
        notes = self.set_mesh("source", pose_reference(self.source, self.poses, k))
        self.source_origin = (int(k), origin) if origin is not None else None
        return notes

    def set_poses(self, poses: PoseSequence | None, specs: Iterable[str] = ()) -> None:
        if poses is not None:
            if self.source is None:
                raise StateError("load the source reference before its poses")
            if poses.vertices.shape[1] != self.source.n_vertices:
                raise StateError(f"the poses have {poses.vertices.shape[1]} vertices but the source has "
                                 f"{self.source.n_vertices}; load the poses of this source")
        self.poses = poses
        self.pose_specs = [str(s) for s in specs]
        self.source_origin = None      # a source taken from the previous poses no longer is "pose k"
        self.view.pose_index = -1
        self._other_dirty = True
        self.emit("meshes", "dirty")

    def kdtree(self, side: str):
        """A cKDTree over the side's reference vertices, built once per mesh."""
        from scipy.spatial import cKDTree

        if side not in self._trees:
            mesh = self.mesh(side)
            if mesh is None:
                raise StateError(f"no {side} mesh loaded")
            self._trees[side] = cKDTree(mesh.vertices)
        return self._trees[side]

    def nearest_vertex(self, side: str, point) -> int:
        return int(self.kdtree(side).query(np.asarray(point, float))[1])

    # -- markers ------------------------------------------------------------
    def marker(self, marker_id: int) -> Marker:
        for m in self.markers:
            if m.id == marker_id:
                return m
        raise StateError(f"no marker {marker_id}")

    def row_of(self, marker_id: int) -> int:
        for i, m in enumerate(self.markers):
            if m.id == marker_id:
                return i
        raise StateError(f"no marker {marker_id}")

    def _insert(self, m: Marker, row: int | None = None) -> None:
        if row is None:
            self.markers.append(m)
        else:
            self.markers.insert(row, m)
        self._next_id = max(self._next_id, m.id + 1)

    def _remove(self, marker_id: int) -> None:
        self.markers.pop(self.row_of(marker_id))
        if self.selected == marker_id:
            self.selected = None

    def owner(self, side: str, vertex: int) -> Marker | None:
        """The marker using ``vertex`` on ``side``, if any."""
        for m in self.markers:
            if m.vertex(side) == vertex:
                return m
        return None

    def _check_vertex(self, side: str, vertex: int, ignore: int | None = None) -> int:
        mesh = self.mesh(side)
        if mesh is None:
            raise StateError(f"load a {side} mesh first")
        vertex = int(vertex)
        if not 0 <= vertex < mesh.n_vertices:
            raise StateError(f"{side} vertex {vertex} is out of range (0..{mesh.n_vertices - 1})")
        other = self.owner(side, vertex)
        if other is not None and other.id != ignore:
            raise StateError(f"{side} vertex {vertex} already carries marker {other.id}"
                             f"{' ' + repr(other.name) if other.name else ''}; pick another vertex")
        return vertex

    def _push(self, cmd: Command, *events: str) -> None:
        self.undo_stack.push(cmd, self)
        self.emit("markers", *events, "dirty")

    def add_marker(self, source: int, target: int, name: str = "") -> Marker:
        s = self._check_vertex("source", source)
        t = self._check_vertex("target", target)
        m = Marker(self._next_id, s, t, name)
        self._push(AddMarkers([m]))
        return m

    def delete_markers(self, ids: Iterable[int]) -> int:
        rows = sorted((self.row_of(i), self.marker(i)) for i in set(ids))
        if not rows:
            return 0
        items = [(r, Marker(m.id, m.source, m.target, m.name)) for r, m in rows]
        self._push(DeleteMarkers(items), "selection")
        return len(items)

    def rename_marker(self, marker_id: int, name: str) -> None:
        m = self.marker(marker_id)
        if m.name != name:
            self._push(RenameMarker(marker_id, m.name, str(name)))

    def move_marker(self, marker_id: int, side: str, vertex: int) -> None:
        m = self.marker(marker_id)
        v = self._check_vertex(side, vertex, ignore=marker_id)
        if v != m.vertex(side):
            self._push(MoveMarker(marker_id, side, m.vertex(side), v))

    def set_markers(self, markers: Markers | list[Marker], text: str = "load markers") -> None:
        """Replace all markers (undoable). Validates against the loaded meshes."""
        if isinstance(markers, Markers):
            if self.source is not None and self.target is not None:
                markers.validate(self.source.n_vertices, self.target.n_vertices)
            items = [Marker(i, int(s), int(t), n)
                     for i, ((s, t), n) in enumerate(zip(markers.pairs.tolist(), markers.names))]
        else:
            items = [Marker(m.id, m.source, m.target, m.name) for m in markers]
        self.pending = None
        self.repick = None
        self.selected = None
        self._push(ReplaceMarkers(list(self.markers), items, text), "pending", "selection")

    def to_markers(self) -> Markers:
        """The markers as a core :class:`Markers`, in table order."""
        return Markers(np.array([[m.source, m.target] for m in self.markers], np.int64).reshape(-1, 2),
                       [m.name for m in self.markers])

    def select(self, marker_id: int | None) -> None:
        if marker_id is not None:
            self.marker(marker_id)
        if marker_id != self.selected:
            self.selected = marker_id
            self.emit("selection")

    # -- picking ------------------------------------------------------------
    def start_repick(self, marker_id: int, side: str) -> None:
        """The next click on ``side`` moves that end of the marker."""
        self.marker(marker_id)
        if side not in SIDES:
            raise StateError(f"unknown side {side!r}")
        self.repick = (marker_id, side)
        self.pending = None
        self.emit("pending")

    def cancel_pick(self) -> None:
        if self.pending is not None or self.repick is not None:
            self.pending = None
            self.repick = None
            self.emit("pending")

    def pick(self, side: str, vertex: int) -> str:
        """A click on ``vertex`` of ``side``; returns a status message.

        First click: the vertex is pending. A click on the other side commits the
        pair (an undoable add). A second click on the same side replaces the pending
        vertex. While re-picking, the click moves that marker's end.
        Raises :class:`StateError` for a vertex that already carries a marker.
        """
        if self.repick is not None:
            marker_id, rside = self.repick
            if side != rside:
                return f"click on the {rside} mesh to move marker {marker_id} (Esc cancels)"
            self.repick = None
            self.emit("pending")
            self.move_marker(marker_id, side, vertex)
            return f"moved marker {marker_id}'s {side} end to vertex {vertex}"
        vertex = self._check_vertex(side, vertex)
        if self.pending is None or self.pending[0] == side:
            self.pending = (side, vertex)
            self.emit("pending")
            other = "target" if side == "source" else "source"
            return f"{side} vertex {vertex} picked; now click its partner on the {other}"
        pside, pv = self.pending
        s, t = (pv, vertex) if pside == "source" else (vertex, pv)
        self.pending = None
        self.emit("pending")
        m = self.add_marker(s, t)
        self.select(m.id)
        return f"marker {m.id} added: source {s} <-> target {t}"

    # -- mirror -------------------------------------------------------------
    def plane(self, side: str) -> tuple[np.ndarray, float]:
        mesh = self.mesh(side)
        if mesh is None:
            raise StateError(f"load a {side} mesh first")
        axis = None if self.view.mirror_axis == "auto" else self.view.mirror_axis
        key = (side, self.view.mirror_axis)
        if key not in self._planes:
            self._planes[key] = symmetry_plane(mesh.vertices, axis)
        return self._planes[key]

    def mirror_partner(self, m: Marker) -> tuple[int, int]:
        """The (source, target) vertices nearest to the reflection of ``m``'s ends."""
        out = []
        for side in SIDES:
            normal, d = self.plane(side)
            p = reflect(self.mesh(side).vertices[m.vertex(side)], normal, d)
            out.append(self.nearest_vertex(side, p))
        return out[0], out[1]

    def mirror_markers(self, ids: Iterable[int] | None = None) -> tuple[list[Marker], list[str]]:
        """Add the mirrored partner of each marker (all when ``ids`` is None), as one undoable edit.

        A marker lying on the plane (its partner is itself) or whose partner
        vertex already carries a marker is skipped, with a note.
        Returns (added markers, notes).
        """
        chosen = [self.marker(i) for i in ids] if ids is not None else list(self.markers)
        added: list[Marker] = []
        notes: list[str] = []
        used = {side: {m.vertex(side) for m in self.markers} for side in SIDES}
        next_id = self._next_id
        for m in chosen:
            s, t = self.mirror_partner(m)
            if s == m.source or t == m.target:
                notes.append(f"marker {m.id} lies on the mirror plane")
                continue
            if s in used["source"] or t in used["target"]:
                notes.append(f"marker {m.id} already has a partner (vertex in use)")
                continue
            new = Marker(next_id, s, t, mirror_name(m.name))
            next_id += 1
            used["source"].add(s)
            used["target"].add(t)
            added.append(new)
        if added:
            self._push(AddMarkers(added, "mirror markers"))
        return added, notes

    # -- undo ---------------------------------------------------------------
    def undo(self) -> str | None:
        cmd = self.undo_stack.undo(self)
        if cmd is None:
            return None
        self._after_history()
        return cmd.text

    def redo(self) -> str | None:
        cmd = self.undo_stack.redo(self)
        if cmd is None:
            return None
        self._after_history()
        return cmd.text

    def _after_history(self) -> None:
        if self.selected is not None and all(m.id != self.selected for m in self.markers):
            self.selected = None
        if self.repick is not None and all(m.id != self.repick[0] for m in self.markers):
            self.repick = None
        self.emit("markers", "selection", "dirty")

    # -- correspondence -----------------------------------------------------
    def set_correspondence(self, corr, path=None) -> None:
        self.correspondence = corr
        self.correspondence_path = path
        self._other_dirty = True
        self.emit("correspondence", "dirty")

    # -- dirty --------------------------------------------------------------
    @property
    def dirty(self) -> bool:
        return self._other_dirty or not self.undo_stack.is_clean

    def mark_clean(self) -> None:
        self.undo_stack.set_clean()
        self._other_dirty = False
        self.emit("dirty")

    def clear(self) -> None:
        """Back to an empty state (File > New); subscribers stay."""
        listeners = self._listeners
        self.__init__()
        self._listeners = listeners
        self.emit("meshes", "markers", "pending", "selection", "correspondence", "dirty")
