"""Loading a session and recovering one, as Qt-free functions that return notes.

Every function takes the :class:`~dtviewer.app.state.AppState`, changes it through its methods
(so each load is one undo step) and returns ``(message, notes)`` for the status bar (a note the
user must act on, such as a project's file that was not loaded, is a :class:`~dtviewer.app.reading.Notice`); bad input
raises the user-facing error (:class:`dtviewer.core.errors.DtviewerError`, naming the file).
:func:`file_kind` tells what a dropped or opened file is.

Recovery: :func:`recovery_plan_iter` (long work, run on a worker: it reads and hashes the meshes)
compares an autosave record (:mod:`dtviewer.app.autosave`) with the meshes in the window and says
exactly what can be restored -- the whole session (meshes,
poses, markers, pins, view settings) when the window holds nothing of the user's, only the markers
and pins when the loaded meshes are the very ones they were made for (same content hash), or the
whole session *replacing* the loaded meshes, which the dialog then names.  On Yes,
:func:`recovery_poses_iter` (a worker too) reads the autosaved poses the plan left unread, and
:func:`apply_recovery` does it as one undo step, its transfer settings included (poses that cannot
be read: the rest, saying so).  The window is usable while the poses are read: what the user edits
meanwhile (:func:`recovery_edits`, :func:`edits_since`) is not replaced without asking
(:func:`over_edits_question`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from dtviewer.core.errors import DtviewerError, user_message
from dtviewer.core.meshio import MESH_SUFFIXES
from dtviewer.core.progress import Progress, Work

from .reading import Notice, read_mesh, read_poses, with_check_record
from .stamps import InputStamp, stamp_after, stamp_before, stamp_now
from .state import SIDES, AppState, Marker, Pin, Session, StateError, TransferSettings, ViewSettings, \
    mesh_fingerprint, pose_reference


class SessionError(DtviewerError):
    """A file that cannot be loaded into the session; the message names it and the fix."""


def _load_mesh(path):
    from dtviewer.core.thread_warnings import recorded_warnings

    with recorded_warnings() as caught:     # catch_warnings, or this thread's own on a worker
        mesh = read_mesh(path)
    return mesh, [str(w.message) for w in caught]


#: the inputs a session holds, in the order they are named and reloaded
INPUT_ROLES = ("source", "target", "poses", "markers", "correspondence", "rig")


def input_stamps(state: AppState) -> dict[str, "InputStamp"]:
    """``{role: InputStamp}`` of the inputs the session holds that were read from files
    (:mod:`dtviewer.app.stamps`): the source and target meshes, the source poses, the markers file
    they were loaded from, the correspondence's file (read or written) and the rig's."""
    res = state.shown("correspondence")
    held = {"source": state.source, "target": state.target, "poses": state.poses, "rig": state.rig}
    out = {role: getattr(obj, "file_stamp", None) for role, obj in held.items() if obj is not None}
    out["markers"] = state.markers_file
    out["correspondence"] = getattr(res, "stamp", None) if res is not None else None
    return {role: out[role] for role in INPUT_ROLES if out.get(role) is not None}


def changed_on_disk(state: AppState, leave_out=()) -> dict[str, object]:
    """``{role: file}`` of the inputs whose files changed on disk since they were read (a mesh,
    the markers file, the correspondence's, the rig's: its path; the poses: the list of the pose
    files that changed, or that their folder or glob gives or no longer gives): what the project
    or an export would name is not what was used.  The stat decides where it can, the content's
    digest where it cannot (:func:`dtviewer.app.stamps.changed`); ``leave_out``: files not to judge
    (the project's own files a save writes anew)."""
    skip = {os.path.abspath(p) for p in leave_out}
    out: dict[str, object] = {}
    for role, stamp in input_stamps(state).items():
        files = [f for f in stamp.changed_files() if os.path.abspath(f) not in skip]
        if files:
            out[role] = files if role == "poses" else stamp.name
    return out


def changed_on_disk_text(role: str, file) -> str:
    """What a file :func:`changed_on_disk` is, in words (``the target file /x/tgt.obj``)."""
    if role == "poses":
        names = ", ".join(str(f) for f in file[:3]) + (f" and {len(file) - 3} more" if len(file) > 3 else "")
        return f"the source poses' file{'s' if len(file) > 1 else ''} {names}"
    what = {"markers": "markers file", "correspondence": "correspondence file", "rig": "rig file"}.get(role,
                                                                                                  f"{role} file")
    return f"the {what} {file}"


def changed_on_disk_note(side: str, path) -> "Notice":
    """Save's note about a file :func:`changed_on_disk` (a dialog titled "Changed on disk")."""
    if side in ("source", "target"):
        return Notice(f"the {side} file {path} changed on disk after it was loaded: the project names that file, "
                      "which no longer holds the mesh used here, so reopening the project reads the new content and "
                      f"leaves out the correspondence made on the mesh used. Load the file again (File > Load {side}) "
                      "to work on its new content, or put the mesh used back in that file.", "Changed on disk")
    held = "the markers are kept in the project" if side == "markers" else \
        "the project names it, so reopening the project reads the new content"
    return Notice(f"{changed_on_disk_text(side, path)} changed on disk after it was loaded: {held}, not what is "
                  "used here. Reload it to work on its new content, or put what was loaded back.", "Changed on disk")


def reload_changed(state: AppState, changed: dict) -> tuple[str, list[str]]:
    """Read again the inputs of ``changed`` (:func:`changed_on_disk`) from their files, each as
    File > Load reads it (one undo step each), in :data:`INPUT_ROLES` order; the rig is reloaded by
    the window (its panel's loader).  Returns the message and the notes."""
    stamps = input_stamps(state)
    done, notes = [], []
    for role in INPUT_ROLES:
        if role not in changed or role == "rig" or role not in stamps:
            continue
        if role in ("source", "target"):
            _, more = load_reference(state, role, stamps[role].name)
        elif role == "poses":
            _, more = load_poses(state, list(state.pose_specs))
        elif role == "markers":
            _, more = load_markers(state, stamps[role].name)
        else:
            _, more = load_correspondence(state, stamps[role].name)
        done.append(role)
        notes += more
    return f"reloaded from disk: {', '.join(done) or 'nothing'}", notes


def load_reference(state: AppState, side: str, path, read=None) -> tuple[str, list[str]]:
    """Load the source or target reference mesh from ``path``; ``read``: what
    :func:`read_reference` gave for it already (read on a worker)."""
    mesh, notes = read if read is not None else _load_mesh(path)
    old = state.mesh(side)
    notes = list(notes) + state.set_mesh(side, mesh)
    kept = len(state.markers)
    if old is not None and old.n_vertices != mesh.n_vertices and kept:
        # another mesh: the markers' vertex numbers on this side are the previous mesh's
        notes.append(Notice(
            f"{kept} marker{'s were' if kept > 1 else ' was'} kept with {side} vertex numbers of the previous "
            f"{side} ({old.name}, {old.n_vertices} vertices); on {mesh.name} ({mesh.n_vertices} vertices) they "
            f"mark other places. Check them, or load the markers made for {mesh.name} (Markers > Load "
            f"markers); Ctrl+Z brings the previous {side} back with its markers.", "Markers kept"))
    return f"{side}: {mesh.name} ({mesh.n_vertices} vertices)", notes


def read_reference(path):
    """``(mesh, warnings)`` read from ``path``: the reading part of :func:`load_reference`, which
    touches no model (a worker's).  What the view computes before drawing it is computed here too
    (:func:`~dtviewer.app.reading.prepare_display`)."""
    from .reading import prepare_display

    mesh, notes = _load_mesh(path)
    return prepare_display(mesh), notes


def read_source_poses(specs, source, target) -> tuple:
    """``(poses, warnings)``: the poses of ``specs`` for ``source`` read and their files hashed (their
    :class:`~dtviewer.app.stamps.InputStamp`): the reading part of :func:`load_poses`, which touches
    no model (a worker's: the window reads them off its thread, the hashing with them)."""
    from dtviewer.core.thread_warnings import recorded_warnings

    specs = [str(s) for s in ([specs] if isinstance(specs, (str, os.PathLike)) else specs)]
    with recorded_warnings() as caught:      # catch_warnings, or this thread's own on a worker
        poses = read_poses(specs, source, target)   # a folder's target file is no pose
    # e.g. the source reference matched by a glob and left out of the frames
    return poses, [str(w.message) for w in caught]


def load_poses(state: AppState, specs, read=None) -> tuple[str, list[str]]:
    """Load the source poses of ``specs``; ``read``: what :func:`read_source_poses` gave for them
    already (read on a worker for the loaded source and target)."""
    if state.source is None:
        raise SessionError("Load the source reference before its poses (File > Load source).")
    specs = [str(s) for s in ([specs] if isinstance(specs, (str, os.PathLike)) else specs)]
    poses, notes = read if read is not None else read_source_poses(specs, state.source, state.target)
    state.set_poses(poses, specs)
    return f"{len(poses)} source poses loaded", list(notes)


def load_markers(state: AppState, path) -> tuple[str, list[str]]:
    from dtviewer.core.markers import load_markers as read

    from dtviewer.core.markers import MarkerWarning
    from dtviewer.core.thread_warnings import recorded_warnings

    if state.source is None or state.target is None:
        raise SessionError(f"{path}: load the source and the target before their markers.")
    begun = stamp_before(path)
    with recorded_warnings() as caught:   # a repeated name read numbered: said in the window, not on stderr
        markers = read(path, state.source, state.target)
    had = state.status("correspondence") == "current"
    state.set_markers(markers, file=stamp_after(begun))
    # the markers' own warnings (names read otherwise than the file has them) in a dialog
    notes = [Notice(str(w.message), "Markers renamed") if issubclass(w.category, MarkerWarning) else str(w.message)
             for w in caught]
    if had and state.status("correspondence") == "stale":
        notes.append("the correspondence is out of date (other markers): press Solve again")
    return f"{len(markers)} markers loaded from {Path(path).name}", notes


def save_markers(state: AppState, path) -> tuple[str, list[str]]:
    from dtviewer.core.markers import save_markers as write

    from .stamps import stamp_now

    write(path, state.to_markers())
    if state.markers_file is not None and os.path.abspath(state.markers_file.name) == os.path.abspath(path):
        state.markers_file = stamp_now(path)       # the file holds these markers now: no change on disk
    return f"{len(state.markers)} markers saved to {path}", []


def read_correspondence(path, source, target):
    """The correspondence file ``path`` read for the meshes ``source`` and ``target`` (another
    mesh's refused): the reading part of :func:`load_correspondence`, which touches no model (a
    worker's)."""
    from dtviewer.core.correspondence import load_correspondence as read

    begun = stamp_before(path)
    corr = read(path, source, target, None)
    corr.file_stamp = stamp_after(begun)
    return corr


def load_correspondence(state: AppState, path, corr=None) -> tuple[str, list[str]]:
    """Load a correspondence made for the loaded meshes (another mesh's is refused); ``corr``: what
    :func:`read_correspondence` gave for them already (read on a worker).

    Its solve settings become the panel's.  Made with other markers than the loaded ones, it is
    loaded *out of date* (shown greyed, used by neither the timeline nor the export) with a note
    saying so: loading the markers it was made with makes it current, Solve recomputes it from the
    current ones.  With no markers loaded it is used as it is (it is also current once the markers
    it was made with are loaded; editing markers makes it out of date)."""
    from dtviewer.core.correspondence import CorrespondenceParams

    if state.source is None or state.target is None:
        raise SessionError(f"{path}: load the source and the target before their correspondence.")
    if corr is None:
        corr = read_correspondence(path, state.source, state.target)
    from .project import note_read

    note_read(path)          # what it holds, should it become a project's own file
    notes = []
    try:
        state.set_correspondence_params(CorrespondenceParams.from_dict(corr.params), undoable=False)
    except (TypeError, ValueError):
        notes.append(f"{Path(path).name}: its solve settings are not valid; the panel keeps its own")
    aliases = [state.fingerprint("correspondence")] if not state.markers else []
    state.set_correspondence(corr, Path(path), aliases=aliases, stamp=getattr(corr, "file_stamp", None))
    name = Path(path).name
    if state.status("correspondence") == "stale":
        n = len(state.markers)
        notes.append(f"{name} was made with other markers than the {n} loaded, so it is out of date: it is "
                     "shown greyed and neither the timeline nor the export uses it. Load the markers it was made "
                     "with, or press Solve again (Ctrl+R) to recompute it from the current markers.")
        return f"correspondence loaded out of date: {len(corr.pairs)} triangle pairs", notes
    if aliases:
        notes.append("no markers are loaded: it is used as it is; load the markers it was made with to edit them "
                     "(other markers make it out of date)")
    return f"correspondence loaded: {len(corr.pairs)} triangle pairs", notes


@dataclass
class SaveCheck:
    """The pose check a correspondence saved now runs first (:func:`save_check`): the markers-only
    check of the default parameters (:func:`dtviewer.core.check_record.record_iter`) of exactly the
    meshes and markers the correspondence ``res`` was made for (their ``hashes`` are its own), when
    its file would otherwise record none.  The window runs it on a worker and fills in ``record``,
    or ``why`` there is none (the check cancelled, stopped or failed)."""

    res: object                      # the correspondence Result to save (the current one when asked)
    source: object
    target: object
    markers: object
    hashes: dict
    record: dict | None = None
    why: str = "it did not run"

    @property
    def triangles(self) -> int:
        return self.source.n_faces + self.target.n_faces

    def current(self, state: AppState) -> bool:
        """Whether the loaded meshes and markers are still the ones checked (their hashes the
        correspondence's): only then is the record written."""
        from dtviewer.core.check_record import hashes_of

        return (state.source is not None and state.target is not None and bool(state.markers)
                and hashes_of(state.source, state.target, state.to_markers()) == self.hashes)


def save_check(state: AppState) -> SaveCheck | None:
    """The pose check to run before the current correspondence is saved, or None: when its file
    records a trusted check without it (:func:`~dtviewer.app.reading.pose_check_record`: the Neutral
    pose panel's markers-only check of these inputs, or the file's own record), when there is no
    current correspondence, or when it was not made for the loaded meshes and markers (a file read
    without its markers: the check of other inputs would not be its record)."""
    from dtviewer.core.check_record import file_hashes, hashes_of

    from .reading import pose_check_record

    res = state.result("correspondence")
    if res is None or state.source is None or state.target is None or not state.markers:
        return None
    if pose_check_record(state, res.value) is not None:
        return None
    markers = state.to_markers()
    hashes = hashes_of(state.source, state.target, markers)
    if hashes != file_hashes(res.value):
        return None
    return SaveCheck(res, state.source, state.target, markers, hashes)


def save_correspondence(state: AppState, path, check: SaveCheck | None = None) -> tuple[str, list[str]]:
    """Save the current correspondence at ``path`` with its pose check record
    (:func:`~dtviewer.app.reading.with_check_record`).  ``check``: the :class:`SaveCheck` run for it
    (:func:`save_check`): the correspondence it was run for is saved (the one current when Save was
    asked), with the check's record only when the loaded meshes and markers are still the ones it
    checked; else without one, and the notes say why."""
    from dtviewer.core.check_record import KEY, verdict_word

    notes = []
    if check is None:
        res = state.result("correspondence")
        if res is None:
            raise SessionError("There is no correspondence to save: press Solve first."
                               if state.status("correspondence") == "none" else
                               "The correspondence is out of date (" + state.stale_reason() + "): press Solve "
                               "again before saving it.")
        corr = with_check_record(state, res.value)
    else:
        res, record, why = check.res, check.record, check.why
        if record is not None and not check.current(state):
            record, why = None, "the meshes or markers changed while it ran"
        report = {k: v for k, v in res.value.report.items() if k != KEY}
        if record is not None:
            report[KEY] = record
        else:
            notes.append(f"it records no pose check ({why}): `dtviewer transfer --correspondence` on it checks "
                         "the poses only when given --markers")
        corr = replace(res.value, report=report)
        if state.result("correspondence") is not res:
            notes.append("it is the correspondence as it was when Save was chosen; the one shown now is out of "
                         "date or another")
    corr.save(path)
    state.holds_file(res, path)
    rec = corr.report.get(KEY)
    said = f" (pose check: {verdict_word(rec)})" if check is not None and rec is not None else ""
    return f"correspondence saved to {path}{said}", notes


def read_project_iter(path, located: dict | None = None) -> Work:
    """The project file ``path`` and every file it names read and checked, as long work for a worker
    (:func:`dtviewer.app.project.read_inputs_iter`; its progress says which file): the reading part of
    :func:`open_project`, which touches no model, so the window's session stays whole (and current)
    until the project is read.  ``located``: {missing mesh's path: the file the user located for it}
    (:func:`dtviewer.app.project.relocate`)."""
    from .project import read_inputs_iter, read_project, relocate

    begun = stamp_before(path)
    read = yield from read_inputs_iter(relocate(read_project(path), located or {}), path)
    read.project_stamp = stamp_after(begun)         # what the window read: a later write is another's
    return read


def open_project(state: AppState, path, read=None) -> tuple[str, list[str]]:
    """Open the project ``path`` (replacing the session; the undo history starts anew); ``read``:
    what :func:`read_project_iter` gave for it already (read on a worker)."""
    from .project import apply_inputs, read_project, restore_state

    if read is not None:
        notes, stamp = apply_inputs(read, state), getattr(read, "project_stamp", None)
    else:
        begun = stamp_before(path)
        notes = restore_state(read_project(path), state, path)
        stamp = stamp_after(begun)
    state.project_stamp = stamp
    return f"project {Path(path).name} opened", notes


def project_changed_on_disk(state: AppState, path) -> bool:
    """Whether the project file ``path`` this window opened or last saved was written since by
    someone else (another window, a colleague, a version-control update): a save there replaces
    that version.  A file this window never read or wrote, or one gone since, is not asked about."""
    stamp = state.project_stamp
    if stamp is None or not os.path.exists(path) or os.path.abspath(stamp.name) != os.path.abspath(path):
        return False
    return bool(stamp.changed_files())


def save_project(state: AppState, path, told: bool = False, check: SaveCheck | None = None
                 ) -> tuple[str, list[str]]:
    """Save the session as the project ``path``; the notes name the inputs :func:`changed_on_disk`
    (the project's own files left out: the save writes them anew), each a dialog's
    :class:`~dtviewer.app.reading.Notice` unless ``told`` (the user was asked before the save and
    chose to save what was loaded: the status line only). ``check``: the :class:`SaveCheck` run for
    the correspondence the project writes beside it (:func:`~dtviewer.app.project.save_state`)."""
    from .project import own_files, save_state

    changed = changed_on_disk(state, own_files(path))      # before: the save rewrites its own files
    notes = save_state(path, state, check=check)
    state.project_stamp = stamp_now(path)           # the file holds this window's session now
    if check is not None and (check.record is None or not check.current(state)):
        why = check.why if check.record is None else "the meshes or markers changed while it ran"
        notes.append(f"its correspondence file records no pose check ({why})")
    said = [changed_on_disk_note(side, file) for side, file in changed.items()]
    return f"project saved to {path}", notes + ([str(n) for n in said] if told else said)


def open_demo(state: AppState, name: str = "creature") -> tuple[str, list[str]]:
    """A built-in demo as a new, clean session (nothing to undo, nothing to autosave)."""
    from dtviewer.demos import load_demo

    scene = load_demo(name)
    state.clear()
    state.set_mesh("source", scene.source)
    state.set_mesh("target", scene.target)
    state.set_poses(scene.poses, [str(scene.poses_path)])
    state.set_markers(scene.markers, "demo markers")
    state.undo_stack.clear()
    state.mark_clean()
    return (f"demo {name!r}: {len(scene.markers)} preset markers. Press Solve (Ctrl+R), then step through "
            "the poses (PgUp/PgDown)."), []


# ---------------------------------------------------------------------------
# file kinds


def file_kind(paths) -> str:
    """What ``paths`` (dropped or opened together) are: ``project``, ``markers``,
    ``correspondence``, ``rig`` (an .npz with ``neutral`` and ``basis``), ``poses`` or ``mesh``. Unknown kinds raise :class:`SessionError`."""
    paths = [Path(p) for p in paths]
    first = paths[0]
    suffix = first.suffix.lower()
    if suffix == ".dtvproj":
        return "project"
    if suffix in (".cons", ".json"):
        return "markers"
    if suffix == ".npz":
        from dtviewer.core.reading import npz_keys

        keys = npz_keys(first, SessionError)    # an empty or damaged archive is a one-line error
        if "pairs" in keys and "deformed" in keys:
            return "correspondence"
        return "rig" if "basis" in keys and "neutral" in keys else "poses"
    if first.is_dir() or len(paths) > 1:
        return "poses"
    if suffix in MESH_SUFFIXES:
        return "mesh"
    raise SessionError(f"{first}: unknown file kind {suffix or '(no suffix)'!r}; drop a mesh "
                       f"({', '.join(MESH_SUFFIXES)}), poses (.npz or a folder), markers "
                       "(.cons, .json), a correspondence (.npz) or a project (.dtvproj).")


# ---------------------------------------------------------------------------
# recovery


@dataclass
class RecoveryPlan:
    """What an autosave can restore into the current session.

    ``scope``: ``"session"`` (meshes, poses, markers, pins, view) or ``"markers"`` (markers and pins
    onto the loaded meshes, which are the ones they were made for); ``replaces``: the loaded meshes
    a session restore would replace (named in the dialog); ``text``: the dialog's question."""

    scope: str
    record: dict
    text: str
    replaces: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    changed: list[str] = field(default_factory=list)    # sides whose file changed (same vertex count)
    loaded: tuple | None = None     # (source, target, poses, origin) read from the files for the plan
    #: the autosaved correspondence and rig read from their files (:func:`_recorded_results`)
    results: dict = field(default_factory=dict)

    @property
    def poses_unread(self) -> bool:
        """A session restore whose poses the plan left unread (:func:`recovery_poses_iter` reads them)."""
        if self.scope != "session" or self.missing or self.loaded is None:
            return False
        source, _, poses, origin = self.loaded
        return poses is None and origin is None and source is not None and bool(self.record.get("poses"))


def _describe(record: dict) -> str:
    parts = []
    for side in SIDES:
        if record.get(side):
            parts.append(f"{side} {Path(record[side]).name}")
    if record.get("poses"):
        parts.append(f"the source poses ({', '.join(Path(p).name for p in record['poses'][:2])}"
                     f"{', ...' if len(record['poses']) > 2 else ''})")
    return ", ".join(parts)


def _counts(record: dict, left_out=()) -> str:
    n, p = len(record["markers"]) - len(left_out), len(record["pins"])
    return f"{n} marker{'s' if n != 1 else ''}" + (f" and {p} pin{'s' if p != 1 else ''}" if p else "")


def _strays(markers, source, target) -> list[tuple[int, str]]:
    """``(row, text)`` of the autosaved ``markers`` on a vertex no face of its mesh uses (not on the
    surface: Solve refuses them, :meth:`~dtviewer.core.markers.Markers.validate`), each said as the
    marker panel numbers it (0-based, with its name).  A restore leaves them out and says so: the
    rest of the work is kept, and those markers could never be used."""
    from dtviewer.core.markers import unused_vertices

    if source is None or target is None or not markers:
        return []
    out: dict[int, str] = {}
    for side, mesh in (("source", source), ("target", target)):
        idx = np.array([m.vertex(side) for m in markers], np.int64)
        if (idx >= mesh.n_vertices).any():
            continue                     # out of range: refused as before (validate), not left out here
        for k in np.flatnonzero(unused_vertices(mesh.vertices, mesh.faces, idx)).tolist():
            m = markers[k]
            name = f" {m.name!r}" if m.name else ""
            out.setdefault(k, f"marker {k}{name} (on {side} vertex {m.vertex(side)}, which no face of the "
                              f"{side} mesh uses)")
    return sorted(out.items())


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:]


def _left_out_text(strays: list[str]) -> str:
    return (f"{'; '.join(strays)} {'is' if len(strays) == 1 else 'are'} not on the surface, so Solve could not "
            f"match {'it' if len(strays) == 1 else 'them'}: {'it is' if len(strays) == 1 else 'they are'} left "
            "out, the other markers restored")


def recovery_plan_iter(record: dict | None, source, target, user_session: bool) -> Work[RecoveryPlan | None]:
    """What ``record`` can restore into a window holding the meshes ``source`` and ``target``
    (None: none), as long work for a worker: it hashes the loaded meshes and reads and hashes the
    autosaved session's files (seconds on million-triangle meshes), yielding ``Progress("recovery",
    ...)`` between those steps, and returns the plan (None: nothing to offer).  ``user_session``: the
    window holds meshes the user asked for (command line, a project), not an empty window or the
    untouched demo.  Nothing here touches the model: the window asks once the plan is there."""
    from dtviewer.core.thread_warnings import capture

    if not record:
        return None
    yield Progress("recovery", 0, 3, "comparing the autosave with the meshes loaded now")
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(record.get("time", 0)))
    head = f"Unsaved work was autosaved at {when}: {_counts(record)}"
    hashes = [record.get("source_hash"), record.get("target_hash")]
    loaded = [mesh_fingerprint(source), mesh_fingerprint(target)]
    if user_session and all(loaded) and loaded == hashes:
        strays = [text for _, text in _strays(record["markers"], source, target)]
        left = (_sentence(_left_out_text(strays)) + ".\n\n") if strays else ""
        return RecoveryPlan("markers", record,
                            f"{head}, made on the meshes loaded now ({source.name}, "
                            f"{target.name}).\n\n{left}Restore the {_counts(record, strays)} onto them? (The "
                            "meshes and poses stay as they are; Undo takes it back.)")
    missing = [record[s] for s in SIDES if record.get(s) and not Path(record[s]).exists()]
    missing += [p for p in record.get("poses", []) if not any(Path(x).exists() for x in [p])
                and "*" not in p]
    if any(record.get(s) is None for s in SIDES):
        missing.append("a mesh that came from no file")
    meshes = {"source": source, "target": target}
    replaces = [f"the {s} {meshes[s].name}" for s in SIDES if user_session and meshes[s] is not None]
    text = f"{head}, on {_describe(record) or 'meshes from no file'}.\n\n"
    loaded, changed, notes = None, [], []
    if not missing:
        yield Progress("recovery", 1, 3, "reading the autosaved session's files")
        # the files as they are now, compared with the content the markers were made on; their
        # warnings stay this thread's (capture), the reading is all that is wanted of them
        try:        # the poses only when the source is one of them (read on Yes otherwise)
            loaded = capture(_recorded_inputs, (record,), {"poses": record.get("source_pose") is not None})[0]
        except (DtviewerError, OSError) as exc:
            missing.append(f"its files cannot be read now ({exc})")
    if loaded is not None:
        yield Progress("recovery", 2, 3, "comparing the files with the autosaved content")
        for side, mesh in zip(SIDES, loaded[:2]):
            want = record.get(f"{side}_hash")
            if mesh is None or not want or mesh_fingerprint(mesh) == want:
                continue
            n_then = record.get(f"n_{side}")
            name = Path(record[side]).name
            if n_then is not None and int(n_then) == mesh.n_vertices and \
                    all(m.vertex(side) < mesh.n_vertices for m in record["markers"]):
                changed.append(side)
                notes.append(f"the {side} file {name} changed since the session was autosaved (it still has "
                             f"{mesh.n_vertices} vertices)")
            else:
                missing.append(f"the {side} file {name} changed since the session was autosaved "
                               f"({mesh.n_vertices} vertices now, {n_then} then), so the markers' vertex "
                               "numbers do not fit it")
    if missing:
        text += "It cannot be restored: " + "; ".join(f"{m} is missing" if m.startswith("/") else m
                                                      for m in missing) + "."
        return RecoveryPlan("session", record, text, replaces, missing)
    if changed:
        text += ("; ".join(notes).capitalize() + ". The markers and pins are vertex numbers: they can be restored onto "
                 "the file as it is now, but check that they still sit where they should.\n\n")
    strays = [text for _, text in _strays(record["markers"], *loaded[:2])]
    if strays:
        text += _sentence(_left_out_text(strays)) + ".\n\n"
    results, said = capture(_recorded_results, (record, *loaded[:2]))[0]
    text += _settings_said(record) + (f"\n\n{said}" if said else "") + \
        "\n\nRestore that session (meshes, poses, markers, pins, view settings)?"
    if replaces:
        text += " It replaces " + " and ".join(replaces) + " loaded now; Undo brings them back."
    return RecoveryPlan("session", record, text, replaces, changed=changed, loaded=loaded, results=results)


def _recorded_results(record: dict, source, target) -> tuple[dict, str]:
    """The autosaved correspondence and rig read from their files for the meshes ``source`` and
    ``target`` (:func:`dtviewer.app.autosave.results_record`), and the question's sentence on them:
    ``({"correspondence": (corr, path), "rig": (rig, origin), "rig_settings": settings}, text)``.
    One that cannot be read (gone, for other meshes) is left out and the sentence says so; a
    correspondence solved and never saved has no file, and the question says so too."""
    from dtviewer.core.subspace import load_target_basis

    from .rig_session import RigSettings

    results, restored, not_restored = {}, [], []
    corr = record.get("correspondence")
    if isinstance(corr, dict):
        path = corr.get("path")
        if not path:
            not_restored.append("the correspondence solved in that session was never saved to a file: press Solve "
                                "(Ctrl+R) again after the restore")
        elif source is not None and target is not None:
            try:
                results["correspondence"] = (read_correspondence(path, source, target), Path(path))
                restored.append(f"its correspondence ({Path(path).name})")
            except (DtviewerError, OSError) as exc:
                not_restored.append(f"its correspondence {path} cannot be read now ({user_message(exc)}): press "
                                    "Solve (Ctrl+R) again after the restore")
    rig = record.get("rig")
    if isinstance(rig, dict) and target is not None:
        try:
            settings = RigSettings.from_dict(rig.get("settings"), "autosave")
        except DtviewerError:
            settings = RigSettings()
        path = rig.get("path")
        again = "load or build it again (File > Load target rig, File > Build target rig)"
        if not path:
            not_restored.append(f"the rig built in that session was never saved to a file: {again}")
        else:
            try:
                begun = stamp_before(path)             # what the file holds: told if it changes later
                basis = load_target_basis(path, target)
                basis.file_stamp = stamp_after(begun)
                origin = {"path": str(path)}
                if rig.get("built_from"):
                    origin["built_from"] = str(rig["built_from"])
                    origin.update(TransferSettings.build_record(rig))
                results["rig"], results["rig_settings"] = (basis, origin), settings
                s = settings
                restored.append(f"its rig ({Path(path).name}: {s.objective} objective"
                                f"{', bounded [0, 1]' if s.bounded else ''}"
                                f"{f', Tikhonov {_exact(s.tikhonov)}' if s.tikhonov else ''})")
            except (DtviewerError, ValueError, OSError) as exc:
                not_restored.append(f"its rig {path} cannot be read now ({user_message(exc)}): {again}")
    said = []
    if restored:
        said.append("It restores " + " and ".join(restored) + ".")
    if not_restored:
        said.append("Not restored: " + "; ".join(not_restored) + ".")
    return results, " ".join(said)


def _exact(v) -> str:
    """A number as short as it reads back exactly (``5e-05``, ``123.456789``), as the panel shows it."""
    return f"{v:g}" if float(f"{v:g}") == float(v) else repr(float(v))


def _settings_said(record: dict) -> str:
    """The solve and transfer settings a session restore brings back, named with their values as the
    Correspondence panel and the timeline show them (or why the solve settings are not restored)."""
    from .project import ProjectError, read_solve_settings

    try:
        transfer = TransferSettings.from_dict(record.get("transfer"), "autosave") \
            if record.get("transfer") is not None else None
    except StateError:
        transfer = None
    moved = (f"; its transfer settings: unmatched w {_exact(transfer.unmatched_weight)}, Keep cuts open "
             f"{'on' if transfer.keep_cuts else 'off'}") if transfer is not None else ""
    try:
        solve = read_solve_settings(record.get("solve"), "autosave")
    except ProjectError as exc:
        return f"Its solve settings cannot be read ({exc}): the ones shown now stay{moved}."
    if solve is None:
        return f"The autosave has no solve settings (an earlier version's): the ones shown now stay{moved}."
    steps = ", ".join(_exact(w) for w in solve["w_closest"])
    return (f"It restores its solve settings: w smooth {_exact(solve['w_smooth'])}, w identity "
            f"{_exact(solve['w_identity'])}, w closest steps {steps}, map threshold {_exact(solve['map_threshold'])}, "
            f"'Big sources: fit a decimated copy first' {'on' if solve['coarse_above'] > 0 else 'off'}{moved}.")


def _recorded_inputs(rec: dict, poses: bool = True) -> tuple:
    """The autosaved session's meshes and poses read from their files: (source, target, poses, origin).
    ``poses`` False: the poses are left unread (None) unless the source is one of them."""
    source = _load_mesh(rec["source"])[0] if rec.get("source") else None
    target = _load_mesh(rec["target"])[0] if rec.get("target") else None
    poses = _recorded_poses(rec, source, target) if poses or rec.get("source_pose") is not None else None
    origin = None
    k = rec.get("source_pose")
    if k is not None and poses is not None and 0 <= int(k) < len(poses):
        origin = (int(k), Path(rec["source"]))
        source = pose_reference(source, poses, int(k))
    return source, target, poses, origin


def _recorded_poses(rec: dict, source, target=None):
    return read_poses(rec["poses"], source, target) if rec.get("poses") and source is not None else None


def recovery_poses_iter(plan: RecoveryPlan) -> Work[RecoveryPlan]:
    """The plan with the autosaved poses it left unread (:attr:`RecoveryPlan.poses_unread`) read from
    their files, as long work for a worker (seconds for many frames of a big mesh): the user has
    answered Yes, the window restores the returned plan on the GUI thread.  A file that cannot be
    read now raises (the window restores the rest and says so)."""
    from dtviewer.core.thread_warnings import capture

    if not plan.poses_unread:
        return plan
    yield Progress("recovery", 0, 1, f"restoring the session: reading the autosaved poses ({_pose_names(plan.record)})")
    source, target, _, origin = plan.loaded
    poses = capture(_recorded_poses, (plan.record, source, target))[0]
    return replace(plan, loaded=(source, target, poses, origin))


def _pose_names(record: dict) -> str:
    specs = record.get("poses") or []
    return ", ".join(Path(p).name for p in specs[:2]) + (", ..." if len(specs) > 2 else "")


def recovery_edits(state: AppState) -> tuple:
    """What a restore replaces besides the meshes and poses (the markers, the pins, the transfer
    settings, the rig), as it is now: taken when the user answers Yes, compared by
    :func:`edits_since` when the restore lands (the window is usable while the poses are read)."""
    return (tuple((m.id, m.source, m.target, m.name) for m in state.markers), tuple(state.pins),
            state.transfer_settings, (state.rig, dict(state.rig_origin or {})))


def edits_since(state: AppState, then: tuple) -> str:
    """What the user edited since :func:`recovery_edits` gave ``then``: ``"the markers and the pins"``,
    "" when nothing (an edit undone meanwhile is no edit)."""
    def changed(name, a, b) -> bool:
        return (a[0] is not b[0] or a[1] != b[1]) if name == "the rig" else a != b   # the rig: the very one

    names = ("the markers", "the pins", "the transfer settings", "the rig")
    what = [name for name, a, b in zip(names, then, recovery_edits(state)) if changed(name, a, b)]
    return " and ".join([", ".join(what[:-1]), what[-1]]) if len(what) > 1 else (what[0] if what else "")


def session_edits(state: AppState) -> tuple:
    """Everything opening a project replaces, as it is now (the meshes and poses, then as
    :func:`recovery_edits`, the solve settings, the correspondence shown): taken when the open
    starts, compared by :func:`session_edits_since` once its files are read (the window is usable
    meanwhile)."""
    from .state import solve_settings_key

    return ((state.source, state.target, state.poses),) + recovery_edits(state) + (
        solve_settings_key(state.correspondence_params), state.shown("correspondence"))


def session_edits_since(state: AppState, then: tuple) -> str:
    """What the user changed since :func:`session_edits` gave ``then`` ("the markers and the pins"),
    "" when nothing (an edit undone meanwhile is no edit)."""
    def changed(k, a, b) -> bool:
        if k == 0:
            return any(x is not y for x, y in zip(a, b))
        if k == 4:
            return a[0] is not b[0] or a[1] != b[1]        # the rig: the very one
        return a is not b if k == 6 else a != b           # the correspondence shown: the very one

    names = ("the meshes or poses", "the markers", "the pins", "the transfer settings", "the rig",
             "the solve settings", "the correspondence")
    what = [name for k, (name, a, b) in enumerate(zip(names, then, session_edits(state))) if changed(k, a, b)]
    return " and ".join([", ".join(what[:-1]), what[-1]]) if len(what) > 1 else (what[0] if what else "")


def over_edits_question(edited: str) -> str:
    """The question asked when the autosaved poses are read and the user edited ``edited`` meanwhile."""
    return (f"While the autosaved poses were read, you edited {edited}. Restoring the autosaved session now "
            f"replaces those edits with the autosaved work (Undo brings them back).\n\nRestore it anyway? No keeps "
            "your edits, and the autosave, which is offered again at the next start.")


def apply_recovery(state: AppState, plan: RecoveryPlan, poses_unread: str | None = None) -> tuple[str, list[str]]:
    """Restore what ``plan`` says, as one undo step; the restored session is unsaved (dirty).
    ``poses_unread``: why the autosaved poses could not be read; the rest is restored without them
    (a note says so)."""
    from dtviewer.core.markers import Markers

    rec = plan.record
    if plan.missing:
        raise SessionError("the autosaved session cannot be restored: " + "; ".join(plan.missing))
    new = state.session()
    notes: list[str] = []
    if plan.scope == "session":
        source, target, poses, origin = plan.loaded if plan.loaded is not None else _recorded_inputs(rec)
        if poses_unread is not None:
            notes.append(f"the autosaved poses ({_pose_names(rec)}) could not be read ({poses_unread}): the "
                         "session was restored without them; load them again with File > Load source poses")
        elif plan.poses_unread:                       # not read for the plan (nor on a worker): read now
            poses = _recorded_poses(rec, source, target)
        for side, mesh in (("source", source), ("target", target)):
            want = rec.get(f"{side}_hash")
            if mesh is not None and want and mesh_fingerprint(mesh) != want:
                if side not in plan.changed:
                    raise SessionError(f"{rec[side]}: the file changed since the session was autosaved; the "
                                       f"markers were made for its earlier content, so nothing was restored.")
                notes.append(f"{rec[side]} changed since the session was autosaved: the markers and pins "
                             "were restored by vertex number onto it as it is now; check that they still sit "
                             "where they should")
        new = Session(source, target, poses, list(rec.get("poses") or []) if poses is not None else [], origin)
    markers = list(rec["markers"])
    strays = _strays(markers, new.source, new.target)
    if strays:                # not on the surface: Solve refuses them; the rest of the work is kept
        notes.append(_left_out_text([text for _, text in strays]))
        left = {k for k, _ in strays}
        markers = [m for k, m in enumerate(markers) if k not in left]
    if new.source is not None and new.target is not None:
        pairs = np.array([[m.source, m.target] for m in markers], np.int64).reshape(-1, 2)
        Markers(pairs).validate(new.source.n_vertices, new.target.n_vertices, "autosave")
    new.markers = [Marker(m.id, m.source, m.target, m.name) for m in markers]
    pins = [Pin.from_dict(p, "autosave") for p in rec["pins"]]
    new.pins = [p for p in pins if new.target is not None and p.vertex < new.target.n_vertices]
    if len(new.pins) != len(pins):
        notes.append(f"{len(pins) - len(new.pins)} pins skipped: beyond the target's vertices")
    # the autosaved transfer settings and the project the session is the unsaved work of: in the
    # restore's undo step (an Undo that left the project's name would have Save write the earlier
    # window over that project)
    transfer = project = None
    if plan.scope == "session" and rec.get("transfer") is not None:
        transfer = TransferSettings.from_dict(rec.get("transfer"), "autosave")
    if plan.scope == "session" and rec.get("project"):
        project = Path(rec["project"])
    if plan.scope == "session" and "rig" in plan.results:     # the rig in the restore's undo step
        new.rig, new.rig_origin = plan.results["rig"]
    state.replace_session(new, "recover session" if plan.scope == "session" else "recover markers", transfer,
                          project)
    if plan.scope == "session":
        if project is not None and rec.get("project_digest"):
            # the project as the crashed window had it: Save over a version saved since asks first (a
            # stat no file has: the content decides)
            from .stamps import FileStamp, InputStamp

            state.project_stamp = InputStamp(str(project), (FileStamp(str(project), (), str(rec["project_digest"])),))
        view = ViewSettings.from_dict(rec.get("view"))
        keep = {k: v for k, v in view.to_dict().items() if k not in ("pose_index", "cameras")}
        state.set_view(**keep)
        notes += _restore_solve_settings(state, rec)
        if "rig_settings" in plan.results and plan.results["rig_settings"] != state.rig_settings:
            state.set_rig_settings(**plan.results["rig_settings"].to_dict())     # an undo step of their own
        if "correspondence" in plan.results:
            corr, path = plan.results["correspondence"]
            from .project import note_read

            note_read(path)
            # out of date when the markers changed since it was made
            state.set_correspondence(corr, path, stamp=getattr(corr, "file_stamp", None))
    state._other_dirty = True
    state.emit("dirty")
    what = "session" if plan.scope == "session" else "markers"
    return f"recovered the {what}: {_counts(rec, strays)}", notes


def _restore_solve_settings(state: AppState, rec: dict) -> list[str]:
    """The autosave's solve settings made the model's (read as a project reads its own); notes when
    the autosave has none (written before they were kept) or they cannot be read."""
    from dtviewer.core.correspondence import CorrespondenceParams

    from .project import ProjectError, read_solve_settings

    try:
        solve = read_solve_settings(rec.get("solve"), "autosave")
    except ProjectError as exc:
        return [Notice(f"the solve settings were not restored ({exc}); the ones shown are this session's",
                       "Solve settings not restored")]
    if solve is None:
        return [Notice("the solve settings (w smooth, w identity, w closest steps, map threshold) were not in "
                       "the autosave (an earlier version's), so they were not restored: the ones shown are this "
                       "session's; set them again if you had changed them", "Solve settings not restored")]
    # undoable (a step of its own after the restore's, none when they are the ones shown)
    state.set_correspondence_params(CorrespondenceParams.from_dict(solve).validate())
    return []


def user_facing(exc: BaseException) -> bool:
    """True for errors whose message is for the user (bad input), False for internal errors."""
    return isinstance(exc, (DtviewerError, OSError, StateError))
