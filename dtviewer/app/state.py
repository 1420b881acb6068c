"""The viewer's document model (Qt-free): inputs, derived results, undo, typed events.

Nothing here imports Qt or VTK, so every edit an artist can make in the window is testable in
milliseconds.  Widgets observe the model through :attr:`AppState.events` (a psygnal
:class:`StateEvents` group) and change it only through its methods.

**Inputs** are the meshes (source and target reference), the source poses, the markers, the
pins and the transfer settings (:class:`TransferSettings`: how target triangles the map does not
reach are treated); the view settings (:class:`ViewSettings`) are saved with them but change no
result.  Every input edit is a :class:`Command` on the :class:`UndoStack` (markers, pins and
transfer settings one by one; loading a mesh, poses or a recovered session as one
:class:`SessionEdit`).

**Derived results** (the correspondence, the neutral-pose check, the fit distances, the transfer's
factorization) are stored with the *fingerprint* of the inputs they were made from
(:meth:`AppState.fingerprint`): for the correspondence the SHA-256 content hashes of both meshes
and of the marker pairs, the same the correspondence file carries.  A result whose fingerprint is
not the current one is *out of date* (:meth:`AppState.status`): it is kept, so that an undo that
brings its inputs back makes it current again, but it is never handed out as current:
``state.correspondence`` is the current correspondence or None, ``state.shown("correspondence")``
the one to show and save: the current one, else the newest out-of-date one (for the panel that
says "out of date -- Solve again").  The current one need not be the newest: an undo can make an
older one current again, or a file loaded during a solve stays current when the solve, made for
the inputs before the load, ends.  ``state.latest(kind)`` (the newest, whatever its state) is for
tests only.

Events (psygnal signals; callbacks may take the arguments or none):

``meshes``            source, target or poses changed
``markers``           the marker list changed (add, delete, rename, move, load)
``pending``           the half-picked marker (one end clicked) changed
``selection``         the selected marker changed
``pins``              the pinned target vertices changed
``transfer``          the transfer settings changed
``solve_settings``    the correspondence's solve settings (``state.correspondence_params``) changed
``correspondence``    the shown correspondence (:meth:`AppState.shown`: another one current after an
                      undo, too), its status or why it is out of date changed
``results(kind)``     a derived result was stored or its status changed
``view(name)``        a view setting changed (``name`` is the ViewSettings field)
``pose``              the shown pose (``view.pose_index``) changed
``rig``               the target's rig or its solve settings changed (rig mode)
``dirty``             the unsaved-changes flag may have changed
``new_session``       the model was cleared for another session (a project or the demo opened):
                      ``session_id`` is new, and work started for the previous one must not land
                      here (:class:`dtviewer.app.worker.LatestJob` cancels it); emitted first

**Rig mode** (Face2Face): ``state.rig`` is the target's blendshape rig (a
:class:`dtviewer.core.subspace.TargetBasis`, with ``rig_origin`` saying where it came from),
``state.rig_settings`` the subspace solve's options (:class:`dtviewer.app.rig_session.RigSettings`)
and ``view.rig_display`` what the target view shows (``rig``, ``free`` or ``both``).  The rig
session (a derived result of kind ``"rig"``) is fingerprinted by the transfer's inputs, the rig and
the settings: changing the objective, the bounds or the Tikhonov weight makes it out of date.
Loading, building or unloading the rig is one undo step (:class:`SetRig`); a new target that
unloads the rig does so in the same step as its load, so an undo brings both back.
"""

from __future__ import annotations

import itertools
import os
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
from psygnal import Signal, SignalGroup

from dtviewer.core.errors import DtviewerError
from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh, PoseSequence
from dtviewer.core.transfer import UNMATCHED_WEIGHT, check_unmatched_weight

SIDES = ("source", "target")
PIN_MODES = ("reference", "follow")
RESULT_KINDS = ("correspondence", "check", "distances", "transfer", "rig")
RIG_DISPLAYS = ("rig", "free", "both")
KEEP_RESULTS = 4          # results kept per kind (newest first): undo can make an older one current


class StateError(DtviewerError):
    """An edit that cannot be made; the message says why and what to do."""


class StateEvents(SignalGroup):
    """The model's typed events (see the module docstring)."""

    meshes = Signal()
    markers = Signal()
    pending = Signal()
    selection = Signal()
    pins = Signal()
    transfer = Signal()
    solve_settings = Signal()
    correspondence = Signal()
    results = Signal(str)
    view = Signal(str)
    pose = Signal()
    rig = Signal()
    dirty = Signal()
    new_session = Signal()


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
# pins


@dataclass(frozen=True)
class Pin:
    """Target vertex ``vertex`` held in ``mode`` (``"reference"`` or ``"follow"``)."""

    vertex: int
    mode: str = "reference"

    def __post_init__(self) -> None:
        if self.mode not in PIN_MODES:
            raise StateError(f"pin mode {self.mode!r}: choose one of {', '.join(PIN_MODES)}")

    def to_dict(self) -> dict:
        return {"vertex": int(self.vertex), "mode": self.mode}

    @classmethod
    def from_dict(cls, data, where="project") -> "Pin":
        try:
            return cls(int(data["vertex"]), str(data.get("mode", "reference")))
        except (KeyError, TypeError, AttributeError):
            raise StateError(f"{where}: a pin needs an integer 'vertex' (and a mode "
                             f"{' or '.join(PIN_MODES)}), got {data!r}") from None


class PinList:
    """The pinned target vertices, in order; ``changed`` fires after every edit.

    Owned by an :class:`AppState`, every edit is an undoable command (``commit``); on its own
    (tests, scripts) edits apply directly."""

    changed = Signal()

    def __init__(self, commit: Callable[[list, list, str], None] | None = None) -> None:
        self.pins: list[Pin] = []
        self._commit = commit

    def _set(self, new: list[Pin], text: str) -> None:
        if new == self.pins:
            return
        if self._commit is not None:
            self._commit(list(self.pins), list(new), text)
        else:
            self._apply(new)

    def _apply(self, new: list[Pin]) -> None:
        self.pins = list(new)
        self.changed.emit()

    def __len__(self) -> int:
        return len(self.pins)

    def __iter__(self):
        return iter(self.pins)

    def vertices(self) -> list[int]:
        return [p.vertex for p in self.pins]

    def find(self, vertex: int) -> int:
        """Row of the pin on ``vertex``, -1 for none."""
        for i, p in enumerate(self.pins):
            if p.vertex == vertex:
                return i
        return -1

    def add(self, vertex: int, mode: str = "reference") -> Pin:
        vertex = int(vertex)
        if self.find(vertex) >= 0:
            raise StateError(f"target vertex {vertex} is already pinned")
        pin = Pin(vertex, mode)
        self._set(self.pins + [pin], "pin vertex")
        return pin

    def toggle(self, vertex: int, mode: str = "reference") -> bool:
        """Pin ``vertex`` (True) or unpin it when already pinned (False)."""
        row = self.find(vertex)
        if row >= 0:
            self._set(self.pins[:row] + self.pins[row + 1:], "unpin vertex")
            return False
        self.add(vertex, mode)
        return True

    def remove(self, vertices: Iterable[int]) -> int:
        drop = {int(v) for v in vertices}
        new = [p for p in self.pins if p.vertex not in drop]
        n = len(self.pins) - len(new)
        self._set(new, "remove pins")
        return n

    def set_mode(self, vertex: int, mode: str) -> None:
        row = self.find(vertex)
        if row < 0:
            raise StateError(f"target vertex {vertex} is not pinned")
        new = list(self.pins)
        new[row] = Pin(new[row].vertex, mode)
        self._set(new, "pin mode")

    def replace(self, pins: Iterable[Pin], text: str = "replace pins") -> None:
        new = list(pins)
        if len({p.vertex for p in new}) != len(new):
            raise StateError("a target vertex is pinned twice")
        self._set(new, text)

    def clear(self) -> None:
        self.replace([], "clear pins")


# ---------------------------------------------------------------------------
# transfer settings


@dataclass(frozen=True)
class TransferSettings:
    """How the timeline and the export solve the transfer (as ``dtviewer transfer``'s options).

    ``unmatched_weight``: the identity term's weight on target triangles the correspondence does
    not reach (``--unmatched-weight``; 0: no equation for them).  ``keep_cuts``: the target's
    coincident vertices stay apart in the solve, so a slit such as closed lips can open
    (``--keep-cuts``; saved only when on, so a project without it reads and writes as before)."""

    unmatched_weight: float = UNMATCHED_WEIGHT
    keep_cuts: bool = False

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "unmatched_weight", check_unmatched_weight(self.unmatched_weight))
        except DtviewerError as exc:
            raise StateError(str(exc)) from None
        if not isinstance(self.keep_cuts, bool):
            raise StateError(f"keep_cuts must be true or false, got {self.keep_cuts!r}")

    def to_dict(self) -> dict:
        return {"unmatched_weight": self.unmatched_weight, **({"keep_cuts": True} if self.keep_cuts else {})}

    def non_defaults(self) -> dict:
        """The settings that differ from the defaults, by field name ({} for the defaults): how a rig
        built with them records them in its origin (and the project), so a rig built with the
        defaults reads as before."""
        default = TransferSettings()
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) != getattr(default, f.name)}

    @classmethod
    def recorded_in(cls, origin: dict, where: str = "the rig's build settings") -> "TransferSettings":
        """The settings recorded in ``origin`` by :meth:`non_defaults` (a field left out: its default)."""
        return cls.from_dict({k: origin[k] for k in cls.__dataclass_fields__ if k in origin}, where)

    @classmethod
    def build_record(cls, origin: dict, where: str = "the rig's build record") -> dict:
        """What a rig built here was built for, as ``origin`` (its origin, or the project's rig entry)
        records it (:meth:`AppState.rig_build_record`): the settings that are not the defaults, and
        the correspondence it went through (``"correspondence_fingerprint"``, a list of texts or None:
        :meth:`AppState.built_through`; left out by older records, which are then compared by settings
        alone, or without its last entry, the map's hash, by the correspondence's inputs alone)."""
        record = cls.recorded_in(origin, where).non_defaults()
        if "correspondence_fingerprint" in origin:
            fp = origin["correspondence_fingerprint"]
            if fp is not None and (not isinstance(fp, list) or not all(isinstance(x, str) for x in fp)):
                raise StateError(f"{where}: 'correspondence_fingerprint' must be null or a list of texts, "
                                 f"got {fp!r}")
            record["correspondence_fingerprint"] = None if fp is None else list(fp)
        return record

    LABELS = {"unmatched_weight": "unmatched w", "keep_cuts": "keep cuts open"}   # as the timeline's boxes

    def changes_since(self, old: "TransferSettings") -> str:
        """The settings that differ from ``old``, each with its old value and the new one:
        ``unmatched w 0.1 (now 1)``; "" when none does."""
        def say(v):
            return ("on" if v else "off") if isinstance(v, bool) else f"{v:g}"

        return ", ".join(f"{self.LABELS.get(f.name, f.name)} {say(getattr(old, f.name))} (now {say(getattr(self, f.name))})"
                         for f in fields(self) if getattr(old, f.name) != getattr(self, f.name))

    @classmethod
    def from_dict(cls, data, where: str = "project") -> "TransferSettings":
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise StateError(f"{where}: the transfer settings must be an object such as "
                             f"{{\"unmatched_weight\": 0.1}}, got {data!r}")
        try:
            return cls(**{k: v for k, v in data.items() if k in cls.__dataclass_fields__})
        except StateError as exc:
            raise StateError(f"{where}: {exc}") from None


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
    """Replace all markers; ``files``: (old, new) stamp of the markers file they were loaded from
    (:attr:`AppState.markers_file`)."""

    def __init__(self, old: list[Marker], new: list[Marker], text: str = "load markers", files=(None, None)) -> None:
        self.old, self.new, self.text, self.files = old, new, text, files

    def _put(self, state, items, file):
        state.markers = [Marker(m.id, m.source, m.target, m.name) for m in items]
        state._next_id = max([m.id for m in state.markers] + [state._next_id - 1]) + 1
        state.markers_file = file

    def do(self, state):
        self._put(state, self.new, self.files[1])

    def undo(self, state):
        self._put(state, self.old, self.files[0])


class ReplacePins(Command):
    def __init__(self, old: list[Pin], new: list[Pin], text: str) -> None:
        self.old, self.new, self.text = old, new, text

    def do(self, state):
        state.pins._apply(self.new)

    def undo(self, state):
        state.pins._apply(self.old)


@dataclass
class Session:
    """The inputs of a session, as one value (what a :class:`SessionEdit` swaps)."""

    source: Mesh | None = None
    target: Mesh | None = None
    poses: PoseSequence | None = None
    pose_specs: list = field(default_factory=list)
    source_origin: tuple | None = None
    markers: list = field(default_factory=list)
    pins: list = field(default_factory=list)
    rig: object = None               # the target's rig (TargetBasis) or None
    rig_origin: dict | None = None
    markers_file: object = None      # the stamp of the markers file the markers were loaded from


class SetRig(Command):
    """Load, build or unload the target's rig: one undo step (the rig results stay kept, so an undo
    that brings the rig back makes them current again)."""

    def __init__(self, old: tuple, new: tuple, text: str) -> None:
        self.old, self.new, self.text = old, new, text

    def do(self, state):
        state.rig, state.rig_origin = self.new

    def undo(self, state):
        state.rig, state.rig_origin = self.old


class SetSettings(Command):
    """Replace one settings object of the state (the attribute ``attribute``) by another."""

    attribute = ""

    def __init__(self, old, new) -> None:
        self.old, self.new = old, new

    def do(self, state):
        setattr(state, self.attribute, self.new)

    def undo(self, state):
        setattr(state, self.attribute, self.old)


class SetTransferSettings(SetSettings):
    attribute, text = "transfer_settings", "transfer settings"


class SetRigSettings(SetSettings):
    """The subspace solve's options (objective, bounded, tikhonov)."""

    attribute, text = "rig_settings", "rig settings"


class SetSolveSettings(SetSettings):
    attribute, text = "correspondence_params", "solve settings"


def solve_settings_key(params) -> str:
    """A correspondence's solve settings (a :class:`~dtviewer.core.correspondence.CorrespondenceParams`
    or its dict, as the correspondence file stores it) as the text its fingerprint holds."""
    import json

    from dtviewer.core.correspondence import CorrespondenceParams

    if isinstance(params, dict):
        params = CorrespondenceParams.from_dict(params)
    return json.dumps(params.to_dict(), sort_keys=True)


class SessionEdit(Command):
    """A change of meshes or poses (with the markers and pins it drops): one undo step.
    ``transfer``, ``project``: (old, new) transfer settings and project path swapped in the same step
    (a recovered session's: its settings, and the project it is the unsaved work of)."""

    def __init__(self, old: Session, new: Session, text: str, transfer: tuple | None = None,
                 project: tuple | None = None) -> None:
        self.old, self.new, self.text, self.transfer, self.project = old, new, text, transfer, project

    def do(self, state):
        state._put_session(self.new)
        if self.transfer is not None:
            state.transfer_settings = self.transfer[1]
        if self.project is not None:
            state.project_path = self.project[1]

    def undo(self, state):
        state._put_session(self.old)
        if self.transfer is not None:
            state.transfer_settings = self.transfer[0]
        if self.project is not None:
            state.project_path = self.project[0]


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
    """View options saved in the project file (change them with :meth:`AppState.set_view`)."""

    link_cameras: bool = False
    show_markers: bool = True
    label_mode: str = "auto"      # auto | all | selected | none (auto: all up to LABELS_ALL_UP_TO markers)
    color_mode: str = "plain"     # plain | field | heatmap | unmatched
    show_deformed: bool = False   # the deformed source over the target (it hides the target)
    cull_back_faces: bool = True  # skip back faces of closed meshes (same picture, faster)
    smooth_shading: bool = True   # interpolated vertex normals (False: faceted)
    mirror_axis: str = "auto"     # auto | x | y | z
    center_on_selection: bool = True   # selecting a marker in the table centres the cameras on it
    ghost_target: bool = False    # the target reference drawn translucent under a transferred pose
    rig_display: str = "rig"      # rig mode: the rig's result, the free transfer, or both (ghost)
    pose_index: int = -1          # -1: the source reference
    cameras: dict = field(default_factory=dict)   # {"source": {"position": [..], ...}, "target": ...}

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict | None) -> "ViewSettings":
        out = cls()
        data = dict(data or {})
        if data.get("show_labels") is False and "label_mode" not in data:
            data["label_mode"] = "none"        # a project from before the label modes
        for key, value in data.items():
            if hasattr(out, key) and isinstance(value, type(getattr(out, key))) and \
                    (key not in _CHOICES or value in _CHOICES[key]):
                setattr(out, key, value)
        return out

    def labels_for(self, n_markers: int) -> str:
        """The label mode in effect with ``n_markers`` markers: ``all``, ``selected`` (the selected
        and the hovered marker) or ``none``."""
        if self.label_mode == "auto":
            return "all" if n_markers <= LABELS_ALL_UP_TO else "selected"
        return self.label_mode


COLOR_MODES = ("plain", "field", "heatmap", "unmatched")
MIRROR_AXES = ("auto", "x", "y", "z")
LABEL_MODES = ("auto", "all", "selected", "none")
LABELS_ALL_UP_TO = 40      # "auto" labels every marker up to this many, then the selected and hovered
_CHOICES = {"color_mode": COLOR_MODES, "mirror_axis": MIRROR_AXES, "rig_display": RIG_DISPLAYS,
            "label_mode": LABEL_MODES}


def pose_reference(source: Mesh, poses: PoseSequence, k: int) -> Mesh:
    """Source pose ``k`` as a reference mesh (the source's faces, no file), named
    ``<source>@<pose name>``."""
    base = source.name.split("@")[0]
    return Mesh(poses.vertices[k].copy(), source.faces, name=f"{base}@{poses.names[k]}", path=None)


# -- fingerprints -------------------------------------------------------------

_tokens = itertools.count(1)


def token(obj) -> int:
    """A number unique to ``obj`` for this process (meshes and poses are never changed in place)."""
    if obj is None:
        return 0
    tok = getattr(obj, "_dt_token", None)
    if tok is None:
        tok = next(_tokens)
        object.__setattr__(obj, "_dt_token", tok)
    return tok


def mesh_fingerprint(mesh: Mesh | None) -> str | None:
    """The mesh's content hash (:func:`dtviewer.core.correspondence.mesh_hash`), computed once."""
    if mesh is None:
        return None
    fp = getattr(mesh, "_dt_hash", None)
    if fp is None:
        from dtviewer.core.correspondence import mesh_hash

        fp = mesh_hash(mesh.vertices, mesh.faces)
        object.__setattr__(mesh, "_dt_hash", fp)
    return fp


def map_fingerprint(corr) -> str:
    """SHA-256 (hex) of a correspondence's triangle map (its ``pairs``), computed once per object:
    two maps of the same inputs (the same fingerprint) with other pairs transfer differently."""
    fp = getattr(corr, "_dt_map_hash", None)
    if fp is None:
        import hashlib

        pairs = np.ascontiguousarray(np.asarray(corr.pairs).reshape(-1, 2), dtype="<i8")
        h = hashlib.sha256(b"dtviewer-map\0")
        h.update(np.asarray(pairs.shape, "<i8").tobytes())
        h.update(pairs.tobytes())
        fp = h.hexdigest()
        object.__setattr__(corr, "_dt_map_hash", fp)
    return fp


def has_coincident_vertices(mesh: Mesh | None) -> bool:
    """Whether two vertices of ``mesh`` share one position (a mesh cut at seams, lips modelled as a
    slit: :func:`dtviewer.core.weld.weld` joins them), computed once per mesh.  Only then does
    'Keep cuts open' (``keep_cuts``) change a transfer."""
    if mesh is None:
        return False
    copies = getattr(mesh, "_dt_copies", None)
    if copies is None:
        from dtviewer.core.weld import weld

        copies = weld(mesh.vertices) is not None
        object.__setattr__(mesh, "_dt_copies", copies)
    return copies


def rig_fits(rig, mesh: Mesh | None) -> bool:
    """True when ``rig``'s neutral is ``mesh``: the same vertices, to the rig loader's tolerance
    (:data:`dtviewer.core.subspace.NEUTRAL_RTOL` of the bounding-box diagonal)."""
    from dtviewer.core.subspace import neutral_deviation

    if mesh is None or rig.neutral.shape != mesh.vertices.shape:
        return False
    dev, tol = neutral_deviation(rig.neutral, mesh)
    return dev <= tol


@dataclass
class Result:
    """A derived result and the fingerprint of the inputs it was made from."""

    kind: str
    value: object
    fingerprint: tuple
    path: object = None          # the file it was read from or saved to (correspondence)
    aliases: tuple = ()          # other fingerprints it is current for (see AppState.store)
    stamp: object = None         # its file's stamp then (dtviewer.app.stamps.InputStamp)


class AppState:
    """Everything the window shows, without any widget."""

    def __init__(self) -> None:
        self.events = StateEvents()
        self._init()

    def _init(self) -> None:
        self.source: Mesh | None = None
        self.target: Mesh | None = None
        self.poses: PoseSequence | None = None
        self.pose_specs: list[str] = []
        self.markers: list[Marker] = []
        self.markers_file = None     # the stamp of the file they were loaded from (dtviewer.app.stamps)
        self.pins = PinList(self._commit_pins)
        self.transfer_settings = TransferSettings()
        from dtviewer.core.correspondence import CorrespondenceParams

        self.correspondence_params = CorrespondenceParams()   # the solve settings (never mutated: replaced)
        self.pending: tuple[str, int] | None = None
        self.repick: tuple[int, str] | None = None     # (marker id, side) being moved
        self.selected: int | None = None
        # (pose index, file of the original source) when the source reference is one of the source
        # poses ("Use pose k as source reference"): a project stores it as that pose, not as a file
        self.source_origin: tuple[int, object] | None = None
        self.view = ViewSettings()
        self.project_path = None
        self.project_stamp = None       # the project file as this window read or wrote it (stamps.py)
        self.undo_stack = UndoStack()
        self._next_id = 0
        self._other_dirty = False
        self._results: dict[str, list[Result]] = {k: [] for k in RESULT_KINDS}
        self._corr_seen: tuple | None = None          # (shown result, status, reason) last announced
        self._revision = getattr(self, "_revision", 0) + 1    # bumped by every meshes/markers event
        self.session_id = getattr(self, "session_id", 0) + 1  # a new one for every clear (new session)
        self._corr_fp: tuple = (None, None)           # (cache key, fingerprint)
        self._trees: dict[str, object] = {}
        self._planes: dict[tuple[str, str], tuple[np.ndarray, float]] = {}
        from .rig_session import RigSettings

        self.rig = None                    # TargetBasis of the target (rig mode), or None
        self.rig_origin: dict | None = None   # {"path": file or folder} or {"built_from": source rig}
        self.rig_settings = RigSettings()

    # -- events -------------------------------------------------------------
    def emit(self, *events: str) -> None:
        """Emit the named events (in order). Input events also re-announce the correspondence when
        its status changed."""
        inputs = False
        if "meshes" in events or "markers" in events or "solve_settings" in events:
            self._revision += 1             # the correspondence fingerprint is computed anew
        for name in events:
            getattr(self.events, name).emit()
            inputs |= name in ("meshes", "markers", "pins", "solve_settings")
        if inputs:
            self._announce_correspondence()

    def _announce_correspondence(self, force: bool = False) -> None:
        """Emit ``correspondence`` when the shown correspondence (the current one, else the newest),
        its status or the reason it is out of date changed since the last announcement."""
        res = self.shown("correspondence")
        status = self.status("correspondence")
        seen = (res, status, self.stale_reason() if status == "stale" else "")
        old = self._corr_seen
        if force or old is None or old[0] is not res or old[1:] != seen[1:]:
            self._corr_seen = seen
            self.events.correspondence.emit()
            self.events.results.emit("correspondence")

    # -- view settings --------------------------------------------------------
    def set_view(self, **changes) -> None:
        """Change view settings; emits ``view(name)`` for each one that changed."""
        changed = []
        for name, value in changes.items():
            if not hasattr(self.view, name) or name in ("pose_index", "cameras"):
                raise StateError(f"unknown view setting {name!r}")
            if name in _CHOICES and value not in _CHOICES[name]:
                raise StateError(f"{name} {value!r}: choose one of {', '.join(_CHOICES[name])}")
            if isinstance(getattr(self.view, name), bool):
                value = bool(value)
            if getattr(self.view, name) != value:
                setattr(self.view, name, value)
                changed.append(name)
        if "mirror_axis" in changed:
            self._planes.clear()
        for name in changed:
            self.events.view.emit(name)

    def set_pose_index(self, index: int) -> None:
        """Show source pose ``index`` (-1: the reference). Out of range raises :class:`StateError`."""
        n = len(self.poses) if self.poses is not None else 0
        index = int(index)
        if not -1 <= index < n:
            raise StateError(f"pose {index + 1}: there are {n} source poses (0 is the reference)")
        self.view.pose_index = index
        self.events.pose.emit()

    # -- derived results ------------------------------------------------------
    def fingerprint(self, kind: str) -> tuple:
        """The fingerprint of the current inputs of a result ``kind`` (see the module docstring)."""
        if kind == "correspondence":
            # computed once per edit (the timeline asks for it on every frame)
            key = (self._revision, id(self.source), id(self.target), id(self.markers), len(self.markers),
                   id(self.correspondence_params))
            if self._corr_fp[0] != key:
                self._corr_fp = (key, (mesh_fingerprint(self.source), mesh_fingerprint(self.target),
                                       self._markers_fingerprint(), solve_settings_key(self.correspondence_params)))
            return self._corr_fp[1]
        corr = self.result("correspondence")
        corr_key = token(corr.value) if corr is not None else 0
        if kind == "distances":
            return (corr_key, token(self.target))
        if kind == "check":
            return (token(self.source), token(self.target), tuple((m.source, m.target) for m in self.markers),
                    corr_key, token(self.poses))
        if kind == "transfer":
            return (token(self.source), token(self.target), token(self.poses), corr_key, tuple(self.pins),
                    self.transfer_settings)
        if kind == "rig":
            return self.fingerprint("transfer") + (token(self.rig), self.rig_settings)
        raise StateError(f"unknown result kind {kind!r}")

    def markers_only_check_fingerprint(self) -> tuple:
        """The fingerprint a check of the current meshes and markers alone has (no correspondence,
        no source poses): the check a correspondence file's pose check record stands for."""
        return (token(self.source), token(self.target), tuple((m.source, m.target) for m in self.markers), 0, 0)

    def kept_result(self, kind: str, fingerprint: tuple) -> Result | None:
        """The kept result of ``kind`` made from the inputs with ``fingerprint``, current or not."""
        fp = tuple(fingerprint)
        return next((r for r in self._results[kind] if r.fingerprint == fp), None)

    def _markers_fingerprint(self) -> str:
        from dtviewer.core.correspondence import markers_hash

        pairs = np.array([[m.source, m.target] for m in self.markers], np.int64).reshape(-1, 2)
        return markers_hash(pairs)

    def store(self, kind: str, value, fingerprint: tuple | None = None, path=None, aliases=(), stamp=None) -> Result:
        """Keep a derived result made from the inputs with ``fingerprint`` (default: the current
        ones). The newest result of a kind comes first; older ones are kept for undo. ``aliases``:
        other fingerprints it is current for (a correspondence loaded without markers is current
        for the markers it was made with and for no markers)."""
        fp = self.fingerprint(kind) if fingerprint is None else tuple(fingerprint)
        res = Result(kind, value, fp, None, tuple(tuple(a) for a in aliases))
        kept = [r for r in self._results[kind] if r.value is not value]
        self._results[kind] = [res] + kept[:KEEP_RESULTS - 1]
        if path is not None:
            self.holds_file(res, path, stamp)
        if kind == "correspondence":
            self._announce_correspondence(force=True)
        else:
            self.events.results.emit(kind)
        return res

    def drop(self, kind: str) -> None:
        """Forget every result of ``kind``."""
        if self._results[kind]:
            self._results[kind] = []
            if kind == "correspondence":
                self._announce_correspondence(force=True)
            else:
                self.events.results.emit(kind)

    def result(self, kind: str) -> Result | None:
        """The result made from the current inputs, or None (never an out-of-date one)."""
        fp = self.fingerprint(kind)
        for res in self._results[kind]:
            if res.fingerprint == fp or fp in res.aliases:
                return res
        return None

    def latest(self, kind: str) -> Result | None:
        """The newest result of ``kind``, current or not (it need not be the current one: use
        :meth:`shown` to show or save a result)."""
        items = self._results[kind]
        return items[0] if items else None

    def holds_file(self, res: Result, path, stamp=None) -> None:
        """Note that the file at ``path`` now holds ``res`` (it was written or read there): every
        other kept result of its kind that claimed that file forgets it, so none of them is taken
        for the file's content later (e.g. an undone one saved in a project by its old path).
        ``stamp``: the file's stamp taken when it was read (:mod:`dtviewer.app.stamps`); without
        one (a file just written) it is stamped as it is now."""
        from .stamps import stamp_now

        res.stamp = stamp if stamp is not None and stamp.name == str(path) else stamp_now(path)
        here = Path(os.path.abspath(path))
        for other in self._results[res.kind]:
            if other is not res and other.path is not None and Path(os.path.abspath(other.path)) == here:
                other.path = None            # saved anew when it is saved again
                other.stamp = None           # and the file's later content is no change on disk of its
        res.path = Path(path)

    def shown(self, kind: str) -> Result | None:
        """The result of ``kind`` to show and save: the current one (which an undo can make an
        older one), else the newest out-of-date one, None when there is none."""
        res = self.result(kind)
        return res if res is not None else self.latest(kind)

    def status(self, kind: str) -> str:
        """``"none"`` (never computed), ``"current"`` or ``"stale"`` (made from other inputs)."""
        if not self._results[kind]:
            return "none"
        return "current" if self.result(kind) is not None else "stale"

    def stale_reason(self, kind: str = "correspondence", res: Result | None = None) -> str:
        """Which inputs changed since the shown result of ``kind`` (or ``res``) was made ("" when
        it is current)."""
        if res is None:
            res = self.shown(kind)
        if res is None or res is self.result(kind):
            return ""
        if kind != "correspondence":
            return "its inputs changed"
        now = self.fingerprint(kind)
        what = [name for name, a, b in zip(("the source", "the target", "the markers", "the solve settings"),
                                            res.fingerprint, now) if a != b]
        if not what:
            return "a newer correspondence was made for the same inputs"
        return (" and ".join([", ".join(what[:-1]), what[-1]]) if len(what) > 1 else what[0]) + " changed"

    # the correspondence: the current one only
    @property
    def correspondence(self):
        """The current correspondence (made for these meshes and markers), or None."""
        res = self.result("correspondence")
        return res.value if res is not None else None

    @correspondence.setter
    def correspondence(self, corr) -> None:
        self.set_correspondence(corr)

    @property
    def correspondence_path(self):
        res = self.result("correspondence")
        return res.path if res is not None else None

    @correspondence_path.setter
    def correspondence_path(self, path) -> None:
        res = self.result("correspondence")
        if res is not None:
            res.path = path

    @staticmethod
    def correspondence_fingerprint(corr) -> tuple | None:
        """The fingerprint of the inputs ``corr`` was made from: the hashes it carries and its solve
        settings (None for an object without them)."""
        hashes = tuple(getattr(corr, k, None) for k in ("source_hash", "target_hash", "markers_hash"))
        params = getattr(corr, "params", None)
        if not all(hashes) or not isinstance(params, dict):
            return None
        return hashes + (solve_settings_key(params),)

    def set_correspondence(self, corr, path=None, aliases=(), stamp=None) -> Result | None:
        """Store a correspondence and return its :class:`Result`. Its fingerprint is the hashes and
        solve settings it carries (a loaded or solved one); an object without them is taken as made
        for the current inputs. None drops them all."""
        res = None
        if corr is None:
            self.drop("correspondence")
        else:
            res = self.store("correspondence", corr, self.correspondence_fingerprint(corr), path, aliases, stamp)
        self._other_dirty = True
        self.emit("dirty")
        return res

    # -- the rig (rig mode) ---------------------------------------------------
    def rig_build_inputs(self) -> tuple:
        """The fingerprint of what a rig build starts from: the source, the target, the current
        correspondence, the loaded rig and the transfer settings (every one of which the build
        uses). A build that ends after one of them changed (another target, a new correspondence,
        a rig loaded, unloaded or undone meanwhile, another unmatched weight) is refused by
        :meth:`set_rig`."""
        corr = self.result("correspondence")
        return (token(self.source), token(self.target), token(corr.value) if corr is not None else 0,
                token(self.rig), self.transfer_settings)

    def rig_build_change(self, built_for: tuple) -> str:
        """What changed since a rig build started from ``built_for`` ("" when nothing did)."""
        what = [name for name, a, b in zip(("the source", "the target", "the correspondence", "the loaded rig",
                                             "the transfer settings"),
                                            built_for, self.rig_build_inputs()) if a != b]
        return " and ".join(what) + " changed" if what else ""

    def rig_built_with(self) -> TransferSettings | None:
        """The transfer settings the loaded rig was built with (None: a rig loaded, not built here)."""
        origin = self.rig_origin or {}
        return TransferSettings.recorded_in(origin) if self.rig is not None and "built_from" in origin else None

    def rig_correspondence(self) -> list | None:
        """The record of the correspondence a rig build goes through now (the current one), as the
        rig's origin and the project keep it (:meth:`built_through`); None when there is no current
        correspondence."""
        res = self.result("correspondence")
        return self.built_through(res.value, res.fingerprint) if res is not None else None

    @staticmethod
    def built_through(corr, fingerprint=None) -> list:
        """What a rig built through ``corr`` records of it: its fingerprint (``fingerprint``, default
        :meth:`correspondence_fingerprint`: the meshes', markers' hashes and the solve settings) and
        the hash of its triangle map (:func:`map_fingerprint`), so that another map of the same
        inputs (another file, one edited or solved otherwise) is another correspondence too."""
        fp = AppState.correspondence_fingerprint(corr) if fingerprint is None else fingerprint
        return list(fp) + [map_fingerprint(corr)]

    def rig_build_record(self) -> dict:
        """What a rig built now is built for, as its origin (and the project) records it: the
        transfer settings that are not the defaults and the correspondence it goes through
        (``"correspondence_fingerprint"``, :meth:`rig_correspondence`)."""
        return {**self.transfer_settings.non_defaults(), "correspondence_fingerprint": self.rig_correspondence()}

    def keep_cuts_matters(self) -> bool:
        """Whether 'Keep cuts open' changes the transfer (and a rig built) now: the target or the
        source has coincident vertices (:func:`has_coincident_vertices`; the transfer joins the
        source's copies too when it measures the source), else both settings give the same result."""
        return has_coincident_vertices(self.target) or has_coincident_vertices(self.source)

    def rig_build_stale(self) -> str:
        """Why the loaded rig is out of date ("" when it is not): it was built here for other
        inputs than the current ones (other transfer settings, another correspondence), so building
        it again gives another rig.  'Keep cuts open' counts only where it changes the rig
        (:meth:`keep_cuts_matters`: coincident vertices on the target or the source).  A rig loaded
        from a file has no such record, and one whose origin has no correspondence (an older
        project) is compared by its settings alone."""
        built = self.rig_built_with()
        if built is None:
            return ""
        if built.keep_cuts != self.transfer_settings.keep_cuts and not self.keep_cuts_matters():
            # no coincident vertices to keep apart: building again gives the same rig
            from dataclasses import replace

            built = replace(built, keep_cuts=self.transfer_settings.keep_cuts)
        why = []
        if built != self.transfer_settings:
            why.append("built with " + self.transfer_settings.changes_since(built))
        origin = self.rig_origin
        if "correspondence_fingerprint" in origin:
            then, now = origin["correspondence_fingerprint"], self.rig_correspondence()
            if then is not None and now is not None and len(then) == len(now) - 1:
                now = now[:-1]        # recorded before the map's hash (an older project): the inputs alone
            if then != now:
                if then is None:
                    why.append("built without a correspondence (there is one now)")
                else:
                    current = now if now is not None else list(self.fingerprint("correspondence"))
                    what = [name for name, a, b in zip(("source", "target", "markers", "solve settings"),
                                                        then, current) if a != b]
                    why.append("built through another correspondence" + (
                        f" (other {', other '.join(what)})" if what else
                        " (another triangle map of the same inputs)" if now is not None else ""))
        return "; ".join(why)

    def set_rig(self, rig, origin: dict | None = None, built_for: tuple | None = None) -> None:
        """Drive ``rig`` (a TargetBasis whose neutral is the target reference) in rig mode; None
        leaves rig mode. ``origin`` ({"path": ...} or {"built_from": ...}) is saved with the project.
        ``built_for``: the :meth:`rig_build_inputs` a build of ``rig`` started from; a rig built for
        other inputs (the target changed during the build) is refused, and so is a rig whose
        neutral is not the target reference."""
        if rig is not None:
            if self.target is None:
                raise StateError("load the target before its rig")
            if built_for is not None and tuple(built_for) != self.rig_build_inputs():
                raise StateError(f"the rig was built for other inputs ({self.rig_build_change(built_for)} "
                                 "while it was built); build it again")
            if rig.neutral.shape != self.target.vertices.shape:
                raise StateError(f"the rig has {len(rig.neutral)} vertices but the target has "
                                 f"{self.target.n_vertices}; load the rig of this target")
            if not rig_fits(rig, self.target):
                raise StateError(f"the rig's neutral is not the target {self.target.name!r} (it belongs to "
                                 "another mesh of the same topology); load or build the rig of this target")
        new = (rig, dict(origin) if (rig is not None and origin) else None)
        if rig is self.rig and new[1] == self.rig_origin:
            return
        text = "unload rig" if rig is None else ("build rig" if new[1] and "built_from" in new[1] else "load rig")
        self.undo_stack.push(SetRig((self.rig, self.rig_origin), new, text), self)
        self.events.rig.emit()
        self.emit("dirty")

    def set_rig_settings(self, **changes) -> None:
        """Change the subspace solve's options (objective, bounded, tikhonov): the rig results made
        with the old ones go out of date."""
        from dataclasses import replace

        new = replace(self.rig_settings, **changes)
        if new != self.rig_settings:
            self.undo_stack.push(SetRigSettings(self.rig_settings, new), self)
            self._announce_rig_settings()

    def _announce_rig_settings(self) -> None:
        self.events.rig.emit()
        self.events.results.emit("rig")
        self.emit("dirty")

    # -- meshes -------------------------------------------------------------
    def mesh(self, side: str) -> Mesh | None:
        return self.source if side == "source" else self.target

    def session(self) -> Session:
        """The current inputs as one value."""
        return Session(self.source, self.target, self.poses, list(self.pose_specs), self.source_origin,
                       [Marker(m.id, m.source, m.target, m.name) for m in self.markers], list(self.pins),
                       self.rig, dict(self.rig_origin) if self.rig_origin else None, self.markers_file)

    def _put_session(self, s: Session) -> None:
        for side in SIDES:
            if self.mesh(side) is not s.__dict__[side]:
                self._trees.pop(side, None)
                for key in [k for k in self._planes if k[0] == side]:
                    self._planes.pop(key)
        self.source, self.target, self.poses = s.source, s.target, s.poses
        self.pose_specs, self.source_origin = list(s.pose_specs), s.source_origin
        self.markers = [Marker(m.id, m.source, m.target, m.name) for m in s.markers]
        self.markers_file = s.markers_file
        self._next_id = max([m.id + 1 for m in self.markers] + [self._next_id])
        self.pins.pins = list(s.pins)
        rig_changed = self.rig is not s.rig
        self.rig, self.rig_origin = s.rig, (dict(s.rig_origin) if s.rig_origin else None)
        if rig_changed:
            self.events.rig.emit()
        if self.poses is None or not -1 <= self.view.pose_index < len(self.poses):
            self.view.pose_index = -1
        if self.pending and self.mesh(self.pending[0]) is None:
            self.pending = None
        if self.selected is not None and all(m.id != self.selected for m in self.markers):
            self.selected = None
        if self.repick is not None and all(m.id != self.repick[0] for m in self.markers):
            self.repick = None
        self.pins.changed.emit()

    def _edit_session(self, new: Session, text: str, transfer: TransferSettings | None = None,
                      project: Path | None = None) -> None:
        swap = (self.transfer_settings, transfer) if transfer is not None and transfer != self.transfer_settings \
            else None
        named = (self.project_path, project) if project is not None and project != self.project_path else None
        self.undo_stack.push(SessionEdit(self.session(), new, text, swap, named), self)
        self.emit("meshes", "markers", "pending", "selection", "pins", *(("transfer",) if swap else ()), "dirty")

    def set_mesh(self, side: str, mesh: Mesh | None) -> list[str]:
        """Replace the source or target reference (one undo step). Markers out of range for the
        new mesh are dropped, a new target drops the pins, poses that no longer fit the source are
        unloaded (the returned notes say so); the correspondence goes out of date."""
        if side not in SIDES:
            raise StateError(f"unknown side {side!r}")
        notes: list[str] = []
        new = self.session()
        setattr(new, side, mesh)
        if side == "source":
            new.source_origin = None
            if new.poses is not None and (mesh is None or new.poses.vertices.shape[1] != mesh.n_vertices):
                new.poses, new.pose_specs = None, []
                notes.append("the source poses were unloaded: they do not match the new source")
        if side == "target" and new.pins and mesh is not self.target:
            notes.append(f"{len(new.pins)} pins were removed: they belong to the previous target")
            new.pins = []
        if mesh is not None and new.markers:
            bad = [m for m in new.markers if m.vertex(side) >= mesh.n_vertices]
            if bad:
                new.markers = [m for m in new.markers if m not in bad]
                notes.append(f"{len(bad)} markers were dropped: their {side} vertex is beyond the new "
                             f"mesh's {mesh.n_vertices} vertices")
        if side == "target" and self.rig is not None and mesh is not self.target:
            if not self._rig_fits(mesh):
                notes.append("the rig was unloaded: it belongs to the previous target (Ctrl+Z brings both back)")
                new.rig, new.rig_origin = None, None
        if self.pending and self.pending[0] == side:
            self.pending = None
        had_corr = self.status("correspondence") == "current"
        self._edit_session(new, f"load {side}")
        if had_corr and self.status("correspondence") == "stale":
            notes.append("the correspondence is out of date (it was made for the previous mesh): "
                         "press Solve again")
        return notes

    def use_pose_as_source(self, k: int) -> list[str]:
        """Make source pose ``k`` the source reference (the poses and markers stay: same topology;
        the correspondence goes out of date). A saved project remembers it as pose ``k`` of the
        poses. Returns notes."""
        if self.source is None or self.poses is None:
            raise StateError("load the source and its poses first")
        if not 0 <= k < len(self.poses):
            raise StateError(f"pose {k + 1} does not exist: there are {len(self.poses)} source poses")
        origin = self.source_origin[1] if self.source_origin is not None else self.source.path
        new = self.session()
        new.source = pose_reference(self.source, self.poses, k)
        new.source_origin = (int(k), origin) if origin is not None else None
        had_corr = self.status("correspondence") == "current"
        self._edit_session(new, f"use pose {k + 1} as source reference")
        return ["the correspondence is out of date: press Solve again"] if had_corr else []

    def set_poses(self, poses: PoseSequence | None, specs: Iterable[str] = ()) -> None:
        """Load (or with None unload) the source poses (one undo step)."""
        if poses is not None:
            if self.source is None:
                raise StateError("load the source reference before its poses")
            if poses.vertices.shape[1] != self.source.n_vertices:
                raise StateError(f"the poses have {poses.vertices.shape[1]} vertices but the source has "
                                 f"{self.source.n_vertices}; load the poses of this source")
        new = self.session()
        new.poses, new.pose_specs = poses, [str(s) for s in specs]
        # a source taken from the previous poses is "pose k" of the new ones only if it is one of them
        new.source_origin = None
        if self.source_origin is not None and poses is not None:
            k = next((k for k, pose in enumerate(poses.vertices) if np.array_equal(pose, self.source.vertices)), None)
            new.source_origin = (k, self.source_origin[1]) if k is not None else None
        self.view.pose_index = -1
        self._edit_session(new, "load poses")

    def replace_session(self, new: Session, text: str, transfer: TransferSettings | None = None,
                        project: Path | None = None) -> None:
        """Swap every input at once (a recovered session): one undo step, with the transfer settings
        ``transfer`` and the project path ``project`` (None: kept as they are)."""
        if new.source is not None and new.poses is not None and \
                new.poses.vertices.shape[1] != new.source.n_vertices:
            raise StateError("the poses do not match the source")
        self.pending = self.repick = None
        if new.rig is None and self.rig is not None and self._rig_fits(new.target):
            new.rig, new.rig_origin = self.rig, self.rig_origin     # the rig of this very target stays
        self._edit_session(new, text, transfer, project)

    def _rig_fits(self, mesh) -> bool:
        """True when the loaded rig's neutral is ``mesh`` (see :func:`rig_fits`)."""
        if mesh is self.target:
            return True
        return rig_fits(self.rig, mesh)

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

    # -- pins -----------------------------------------------------------------
    def _commit_pins(self, old: list, new: list, text: str) -> None:
        tgt = self.target
        bad = [p for p in new if tgt is None or not 0 <= p.vertex < tgt.n_vertices]
        if bad:
            raise StateError(f"target vertex {bad[0].vertex} cannot be pinned: "
                             + ("load a target first" if tgt is None else
                                f"the target has {tgt.n_vertices} vertices"))
        self.undo_stack.push(ReplacePins(old, new, text), self)
        self.emit("pins", "dirty")

    # -- transfer settings ------------------------------------------------------
    def set_correspondence_params(self, params, undoable: bool = True) -> None:
        """Change the correspondence's solve settings (a validated
        :class:`~dtviewer.core.correspondence.CorrespondenceParams`; undoable). The correspondence
        made with other settings goes out of date (the panel says so; Solve recomputes); emits
        ``solve_settings``. ``undoable=False``: taken over from a loaded correspondence."""
        from dtviewer.core.correspondence import CorrespondenceParams

        if isinstance(params, dict):
            params = CorrespondenceParams.from_dict(params)
        try:
            params = CorrespondenceParams(**params.to_dict()).validate()   # a copy: never shared
        except DtviewerError as exc:
            raise StateError(str(exc)) from None
        if solve_settings_key(params) == solve_settings_key(self.correspondence_params):
            return
        if undoable:
            self.undo_stack.push(SetSolveSettings(self.correspondence_params, params), self)
        else:
            self.correspondence_params = params
            self._other_dirty = True
        self.emit("solve_settings", "dirty")

    def set_transfer_settings(self, **changes) -> None:
        """Change transfer settings (:class:`TransferSettings` fields; undoable). The transfer made
        with the old ones goes out of date; emits ``transfer``."""
        unknown = [k for k in changes if k not in TransferSettings.__dataclass_fields__]
        if unknown:
            raise StateError(f"unknown transfer setting {unknown[0]!r}")
        new = TransferSettings(**{**self.transfer_settings.to_dict(), **changes})
        if new == self.transfer_settings:
            return
        self.undo_stack.push(SetTransferSettings(self.transfer_settings, new), self)
        self.emit("transfer", "dirty")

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

    def set_markers(self, markers: Markers | list[Marker], text: str = "load markers", file=None) -> None:
        """Replace all markers (undoable). Validates against the loaded meshes. ``file``: the stamp
        of the markers file they were read from (:attr:`markers_file`; None: not from a file)."""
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
        self._push(ReplaceMarkers(list(self.markers), items, text, (self.markers_file, file)), "pending", "selection")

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
        vertex. While re-picking, the click moves that marker's end. A click on a vertex that
        carries a marker selects that marker (a half-made pick on the same side is dropped);
        with a pick pending on the other side it raises :class:`StateError` (the pending pick
        stays).
        """
        if self.repick is not None:
            marker_id, rside = self.repick
            if side != rside:
                return f"click on the {rside} mesh to move marker {marker_id} (Esc cancels)"
            self.repick = None
            self.emit("pending")
            self.move_marker(marker_id, side, vertex)
            return f"moved marker {marker_id}'s {side} end to vertex {vertex}"
        owner = self.owner(side, vertex) if self.mesh(side) is not None else None
        if owner is not None:
            if self.pending is not None and self.pending[0] != side:
                raise StateError(f"{side} vertex {vertex} already carries marker {owner.id}"
                                 f"{' ' + repr(owner.name) if owner.name else ''}: pick another vertex for "
                                 f"the partner of {self.pending[0]} vertex {self.pending[1]} (Esc cancels)")
            if self.pending is not None:
                self.pending = None
                self.emit("pending")
            self.select(owner.id)
            return (f"marker {owner.id}{' ' + repr(owner.name) if owner.name else ''} selected "
                    f"(source {owner.source} <-> target {owner.target}); drag an end to move it, Delete "
                    "removes it, F2 renames it")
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
        vertex already carries a marker is skipped, with a note naming that marker
        (the window shows the notes as a warning).
        Returns (added markers, notes).
        """
        chosen = [self.marker(i) for i in ids] if ids is not None else list(self.markers)
        added: list[Marker] = []
        notes: list[str] = []
        used = {side: {m.vertex(side) for m in self.markers} for side in SIDES}
        next_id = self._next_id
        def label(m: Marker) -> str:
            return f"marker {m.id}" + (f" {m.name!r}" if m.name else "")

        for m in chosen:
            s, t = self.mirror_partner(m)
            if s == m.source or t == m.target:
                notes.append(f"{label(m)} lies on the mirror plane: skipped")
                continue
            if s in used["source"] or t in used["target"]:
                side, v = ("source", s) if s in used["source"] else ("target", t)
                other = self.owner(side, v) or next((a for a in added if a.vertex(side) == v), None)
                notes.append(f"{label(m)}: its mirror lands on {side} vertex {v}, which already carries "
                             + (label(other) if other is not None else "a marker") + ": skipped")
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
        self._after_history(cmd)
        return cmd.text

    def redo(self) -> str | None:
        cmd = self.undo_stack.redo(self)
        if cmd is None:
            return None
        self._after_history(cmd)
        return cmd.text

    def _after_history(self, cmd: Command) -> None:
        if self.selected is not None and all(m.id != self.selected for m in self.markers):
            self.selected = None
        if self.repick is not None and all(m.id != self.repick[0] for m in self.markers):
            self.repick = None
        if isinstance(cmd, SessionEdit):
            self.emit("meshes", "markers", "pending", "selection", "pins", *(("transfer",) if cmd.transfer else ()),
                      "dirty")
        elif isinstance(cmd, ReplacePins):
            self.emit("pins", "dirty")
        elif isinstance(cmd, SetTransferSettings):
            self.emit("transfer", "dirty")
        elif isinstance(cmd, SetSolveSettings):
            self.emit("solve_settings", "dirty")
        elif isinstance(cmd, SetRig):
            self.events.rig.emit()
            self.emit("dirty")
        elif isinstance(cmd, SetRigSettings):
            self._announce_rig_settings()
        else:
            self.emit("markers", "selection", "dirty")

    # -- dirty --------------------------------------------------------------
    @property
    def dirty(self) -> bool:
        return self._other_dirty or not self.undo_stack.is_clean

    def mark_clean(self) -> None:
        self.undo_stack.set_clean()
        self._other_dirty = False
        self.emit("dirty")

    def clear(self) -> None:
        """Back to an empty state (File > New, a project or the demo opened); subscribers stay. A new
        session: ``new_session`` is emitted first, so the previous session's work is stopped before
        anything reacts to the empty state."""
        self._init()
        self.events.new_session.emit()
        self.events.rig.emit()
        self.emit("meshes", "markers", "pending", "selection", "pins", "transfer", "solve_settings", "pose", "dirty")
        self._announce_correspondence(force=True)
        for kind in RESULT_KINDS[1:]:
            self.events.results.emit(kind)
        for f in fields(ViewSettings):
            self.events.view.emit(f.name)
