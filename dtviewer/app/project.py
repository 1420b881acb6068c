"""The project file: paths, markers, correspondence and view settings (JSON).

Current layout (version 5)::

    {"format": "dtviewer-project", "version": 5,
     "source": "horse.obj", "target": "camel.obj",       # relative to the project's folder
     "absolute": {"source": "/data/horse.obj", "target": "/data/camel.obj",   # the same paths, absolute,
                  "poses": ["/data/poses/"], "correspondence": "/data/horse-camel.corr.npz",
                  "rig": {"path": ..., "built_from": ...}},   # as they were when the project was saved:
                                 # a path missing relative to the folder (a project moved or copied
                                 # without its files) is taken from there, and a note says so; files
                                 # without it (written before it) use the relative paths only
     "poses": ["poses/"],                                 # files, folders, globs or an .npz
     "source_pose": null,        # or k: the source reference is pose k (0-based) of the poses
                                 # ("Use pose k as source reference"); "source" is then the
                                 # file the poses belong to
     "markers": [{"id": 0, "source": 750, "target": 3386, "name": "nose"}, ...],
     "correspondence": "horse-camel.corr.npz",          # or null
     "correspondence_sha256": "9f2c...",   # the file's SHA-256, when the project wrote it itself
                                 # (its <name>.corr.npz; the rig entry's "sha256" likewise): a
                                 # reopen that finds another file there does not use it
     "view": {"link_cameras": false, "color_mode": "plain", ...},
     "pins": [{"vertex": 1203, "mode": "reference"}, ...],   # timeline pins (target vertices)
     "transfer": {"unmatched_weight": 0.1},   # the transfer settings (TransferSettings)
     "solve": {"w_smooth": 1.0, "w_identity": 0.001, ...},   # the correspondence's solve settings
                                 # (CorrespondenceParams; optional: files without it, written
                                 # before it was stored, open with the correspondence's or the defaults)
     "rig": {"path": "face.rig.npz", "built_from": null,      # rig mode (optional): the target's
             "settings": {"objective": "edge", "bounded": false, "tikhonov": 0.0}}}   # rig and solve
                                 # settings; a rig built here also has the transfer settings it was
                                 # built with that are not the defaults ("keep_cuts": true,
                                 # "unmatched_weight": 1.0; a setting left out was its default) and
                                 # the fingerprint of the correspondence it went through
                                 # ("correspondence_fingerprint": [source hash, target hash, markers
                                 # hash, solve settings, triangle map hash], or null; older files
                                 # have none, or the first four only: compared by those)

Older layouts keep loading (:func:`migrate`):

- version 0 (no ``version`` key): ``source_mesh``, ``target_mesh``, ``pose_files``
  and ``marker_file`` (a path to a .cons/.json file);
- version 1: ``markers`` as ``[[source, target], ...]`` with ``marker_names``,
  no ``view``;
- version 2: no ``pins``;
- version 3: no ``source_pose``;
- version 4: no ``transfer`` (they get the defaults of version 5's first release: an
  ``unmatched_weight`` of 0.1).

Writes are atomic and strict JSON (:func:`dtviewer.core.atomic.atomic_write_json`); a save writes
the derived files and the project as one unit (:class:`dtviewer.core.atomic.StagedFiles`: all to
temporary files, then renamed, the project last).  Nothing here imports Qt.
"""

from __future__ import annotations

import glob
import os
import weakref
from dataclasses import dataclass, field
from pathlib import Path

from dtviewer.core.atomic import StagedFiles, atomic_write_json
from dtviewer.core.progress import Progress, Work

from .reading import Notice, prepare_display, read_mesh, read_poses, with_check_record
from .stamps import stamp_after, stamp_before, stamp_now
from .state import AppState, Marker, StateError, TransferSettings, ViewSettings, pose_reference
from dtviewer.core.errors import DtviewerError

FORMAT = "dtviewer-project"
VERSION = 5
SUFFIX = ".dtvproj"


class ProjectError(DtviewerError):
    """A project file that cannot be read; the message names the file."""


@dataclass
class Project:
    """A parsed project (paths absolute)."""

    source: Path | None = None
    target: Path | None = None
    poses: list[str] = field(default_factory=list)
    markers: list[Marker] = field(default_factory=list)
    correspondence: Path | None = None
    view: dict = field(default_factory=dict)
    pins: list = field(default_factory=list)      # [{"vertex": int, "mode": str}, ...]
    source_pose: int | None = None                # the source reference is this pose of the poses
    rig: dict | None = None                       # {"path", "built_from", "settings"} (paths absolute)
    transfer: dict = field(default_factory=dict)  # TransferSettings.to_dict()
    solve: dict | None = None                     # CorrespondenceParams.to_dict(); None: not stored
    correspondence_sha256: str | None = None      # the file's SHA-256 when the project wrote it itself
    version: int = VERSION
    marker_file: Path | None = None               # the file the markers were read from (version 0)
    #: {path used (str): (the entry as written, relative; where it was when the project was saved,
    #: absolute, or None for a file from before that record)}: what a message about a missing file names
    saved: dict = field(default_factory=dict)
    #: the notes of files found where they were when the project was saved, not beside it (:func:`_locate`)
    located: list = field(default_factory=list)


def _rel(path, base: Path) -> str | None:
    if path is None:
        return None
    path = Path(path).absolute()
    try:
        return Path(os.path.relpath(path, base)).as_posix()
    except ValueError:  # other drive on Windows
        return path.as_posix()


def _abs(text, base: Path) -> Path | None:
    if text in (None, ""):
        return None
    p = Path(str(text)).expanduser()
    # lexically, as :func:`_rel` made it (os.path.relpath), so "../x" is the x it was written for
    return p if p.is_absolute() else Path(os.path.normpath(base / p))


def _found(path: Path, pattern: bool = False) -> bool:
    """``path`` exists (or, a pose entry, matches files as a glob pattern)."""
    if path.exists():
        return True
    return pattern and any(c in str(path) for c in "*?[") and bool(glob.glob(str(path)))


def _other_file(here: Path, there: Path) -> bool:
    """Whether the files ``here`` and ``there`` both exist and hold other bytes (a project copied
    into a folder holding other files of its inputs' names, beside the ones it was saved with):
    their sizes differ, or, of one size, their first or last MiB (not the whole of two big meshes)."""
    try:
        if not (here.is_absolute() and there.is_absolute() and here.is_file() and there.is_file()) \
                or os.path.samefile(here, there):
            return False
        size = here.stat().st_size
        if size != there.stat().st_size:
            return True
        chunk = 1 << 20
        with open(here, "rb") as a, open(there, "rb") as b:
            if a.read(chunk) != b.read(chunk):
                return True
            if size > chunk:
                a.seek(max(chunk, size - chunk))
                b.seek(max(chunk, size - chunk))
                return a.read(chunk) != b.read(chunk)
    except OSError:
        return False
    return False


#: what each path entry of a project is, in its notes
_WHAT = {"source": "source mesh", "target": "target mesh", "poses": "source poses", "correspondence":
         "correspondence", "rig": "rig", "built_from": "source rig"}


def _locate(text, there, base: Path, key: str, saved: dict, located: list) -> Path | None:
    """The file the entry ``text`` (relative to the project's folder ``base``) names: that path
    when it exists, else ``there`` (the absolute path the project recorded when it was saved) when
    that one exists -- a project moved or copied without its inputs -- with a note in ``located``
    saying so; else the relative one, which the reader then says is missing (``saved`` keeps both
    for that message)."""
    here = _abs(text, base)
    if here is None:
        return None
    pattern = key == "poses"
    if _found(here, pattern) or there is None:
        saved[str(here)] = (str(text), None if there is None else str(there))
        there = None if there is None else Path(os.path.normpath(Path(there).expanduser()))
        if there is not None and key != "built_from" and _other_file(here, there):
            located.append(f"the {_WHAT[key]} {Path(str(text)).name} was read from {here} (the project's path for "
                           f"it, '{text}', from its folder), which is another file than {there}, the one the project "
                           "was saved with, which is there too: if that one is meant, open the project from the "
                           "folder it was saved in")
        return here
    there = Path(os.path.normpath(Path(there).expanduser()))
    # (a relative one, hand-edited or another system's, would be looked up from the working folder)
    if there != here and there.is_absolute() and _found(there, pattern):
        saved[str(there)] = (str(text), str(there))
        if key != "built_from":          # a record of where a rig was built from, not read
            located.append(f"the {_WHAT[key]} {Path(str(text)).name} is not at {here} (the project's path for it, "
                           f"'{text}', from its folder), so it was read from {there}, where it was when the "
                           "project was saved; Save the project to refer to it from the project's new place")
        return there
    saved[str(here)] = (str(text), str(there))
    return here


def _absolute_entry(data: dict, path) -> dict:
    """The project's ``"absolute"`` entry checked: ``{key: absolute path or None}``, ``"poses"`` a list
    as long as the poses' (or None), ``"rig"`` ``{"path", "built_from"}``; ``{}`` without one."""
    entry = data.get("absolute")
    if entry is None:
        return {}
    bad = ProjectError(f"{path}: 'absolute' must be an object of absolute paths (strings or null) for 'source', "
                       "'target', 'poses' (one per pose entry), 'correspondence' and 'rig'; delete the entry to "
                       "open the project with its relative paths only.")
    if not isinstance(entry, dict):
        raise bad
    out = {}
    for key in ("source", "target", "correspondence"):
        value = entry.get(key)
        if value is not None and not isinstance(value, str):
            raise bad
        out[key] = value or None
    poses = entry.get("poses")
    wanted = data.get("poses") or []
    wanted = [wanted] if isinstance(wanted, str) else wanted
    if poses is not None and not (isinstance(poses, list) and len(poses) == len(wanted)
                                  and all(isinstance(p, str) for p in poses)):
        raise bad
    out["poses"] = poses
    rig = entry.get("rig")
    if rig is not None and not (isinstance(rig, dict) and all(rig.get(k) is None or isinstance(rig[k], str)
                                                              for k in ("path", "built_from"))):
        raise bad
    out["rig"] = rig or {}
    return out


class MissingInput(ProjectError):
    """A mesh of the project that is in none of the places the project knows for it
    (:func:`missing_input`): ``key`` ("source", "target" or "poses") and ``file``, the path tried,
    so that the window can offer to locate it (:func:`relocate`)."""

    def __init__(self, message: str, key: str = "", file: str = "") -> None:
        super().__init__(message)
        self.key, self.file = key, str(file)

    def __reduce__(self):
        return (type(self), (str(self), self.key, self.file))


def relocate(project: Project, located: dict) -> Project:
    """``project`` with the source or target mesh that was missing at ``path`` read from
    ``located[path]`` instead (a file the user located: :class:`MissingInput`), each with a note in
    ``project.located`` naming both; a later save refers to the located file."""
    for key in ("source", "target"):
        file = getattr(project, key)
        if file is not None and str(file) in located:
            chosen = Path(located[str(file)]).absolute()
            setattr(project, key, chosen)
            project.saved[str(chosen)] = project.saved.get(str(file), (str(file), None))
            project.located.append(f"the {_WHAT[key]} {Path(file).name} was missing, so it was read from {chosen}, "
                                   "the file you located; Save the project to refer to it there")
    return project


def missing_input(project: Project, key: str, file, where) -> ProjectError:
    """The error for the input ``file`` (the ``key`` entry: "source", "target" or "poses") of
    ``project`` that is in none of the places the project knows for it: the path from its folder,
    and where it was when it was saved (or, a file from before that record, that the path is
    relative to the project's folder, so a project moved without its files does not find them)."""
    if str(file) not in project.saved:          # a Project not read from a file
        return MissingInput(f"{file}: no such file; check the path.", key, file)
    text, there = project.saved[str(file)]
    what = _WHAT[key]
    if there is None and Path(text).is_absolute():
        return MissingInput(f"{where}: the {what} {file} is missing; put the file back there and open the "
                            "project again.", key, file)
    if there is None:
        return MissingInput(f"{where}: the {what} {file} is missing. The project names it relative to its own "
                            f"folder ('{text}'), so a project moved or copied without its files does not find them: "
                            f"put the file there, or open the project from the folder it was saved in.", key, file)
    return MissingInput(f"{where}: the {what} {Path(text).name} is missing: it is neither at {file} (the project's "
                        f"path for it, '{text}', from its folder) nor at {there}, where it was when the project was "
                        "saved; put the file back in one of those places and open the project again.", key, file)


def _missing_also(project: Project, file) -> str:
    """``" (nor at P, where it was when the project was saved)"``, for a missing ``file`` whose saved
    place ``P`` is another; else ``""``."""
    there = project.saved.get(str(file), (None, None))[1]
    return f" (nor at {there}, where it was when the project was saved)" if there and there != str(file) else ""


def migrate(data: dict, path) -> dict:
    """Bring any known project layout to the current one (relative paths kept)."""
    if not isinstance(data, dict):
        raise ProjectError(f"{path}: not a dtviewer project (expected a JSON object).")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ProjectError(f"{path}: format {fmt!r} is not a dtviewer project; open it with the "
                           "matching File menu entry.")
    version = data.get("version", 0)
    if not isinstance(version, int) or isinstance(version, bool) or version < 0:
        raise ProjectError(f"{path}: bad version {version!r}.")
    if version > VERSION:
        raise ProjectError(f"{path}: project version {version} is newer than this dtviewer "
                           f"(reads up to {VERSION}); update dtviewer.")
    data = dict(data)
    if version == 0:
        poses = data.get("pose_files") or []
        if not isinstance(poses, (str, list)):
            raise ProjectError(f"{path}: 'pose_files' must be a path or a list of paths.")
        data = {"source": data.get("source_mesh"), "target": data.get("target_mesh"),
                "poses": [poses] if isinstance(poses, str) else list(poses),
                "marker_file": data.get("marker_file"), "correspondence": data.get("correspondence"),
                "version": 1}
    if data.get("version") == 1:
        pairs = data.get("markers") or []
        names = data.get("marker_names") or [""] * len(pairs)
        if not isinstance(pairs, list) or not isinstance(names, list):
            raise ProjectError(f"{path}: 'markers' and 'marker_names' must be lists.")
        if len(names) != len(pairs):
            raise ProjectError(f"{path}: {len(names)} marker names for {len(pairs)} markers.")
        try:
            if not all(isinstance(p, list) and len(p) == 2 and all(_is_index(v) for v in p) for p in pairs):
                raise ValueError
            markers = [{"id": i, "source": int(s), "target": int(t), "name": str(n)}
                       for i, ((s, t), n) in enumerate(zip(pairs, names))]
        except (TypeError, ValueError, OverflowError):
            raise ProjectError(f"{path}: markers must be [source, target] integer pairs.") from None
        data = {"source": data.get("source"), "target": data.get("target"),
                "poses": data.get("poses") or [], "markers": markers,
                "marker_file": data.get("marker_file"),
                "correspondence": data.get("correspondence"), "view": {}, "version": 2}
    if data.get("version") == 2:
        data = {**data, "pins": [], "version": 3}
    if data.get("version") == 3:
        data = {**data, "source_pose": None, "version": 4}
    if data.get("version") == 4:
        data = {**data, "transfer": {"unmatched_weight": 0.1}, "version": 5}
    data["format"] = FORMAT
    return data


#: vertex indices are below this (far beyond any mesh, well within int64)
_MAX_INDEX = 2 ** 53


def _is_index(v) -> bool:
    """An integer (or integral number) usable as a vertex index or an id."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and \
        0 <= v < _MAX_INDEX and v == int(v)


def _check_types(data: dict, path) -> None:
    """The JSON types of the top-level entries (a ProjectError naming the entry, never a crash)."""
    for key in ("source", "target", "correspondence", "marker_file"):
        if data.get(key) is not None and not isinstance(data[key], str):
            raise ProjectError(f"{path}: '{key}' must be a path (a string) or null.")
    poses = data.get("poses")
    if poses is not None and not isinstance(poses, str) and not (
            isinstance(poses, list) and all(isinstance(p, str) for p in poses)):
        raise ProjectError(f"{path}: 'poses' must be a list of paths (strings).")
    if data.get("view") is not None and not isinstance(data["view"], dict):
        raise ProjectError(f"{path}: 'view' must be an object of view settings.")


def settings_record(state: AppState) -> dict:
    """The settings a project file and an autosave keep, as they write them: ``{"transfer": the
    transfer settings, "solve": the correspondence's solve settings}`` (JSON objects)."""
    return {"transfer": state.transfer_settings.to_dict(), "solve": state.correspondence_params.to_dict()}


def read_solve_settings(solve, where) -> dict | None:
    """The ``"solve"`` entry of a project file or an autosave (``where``) validated: the solve
    settings' dict, or None when absent; anything else refused naming ``where``."""
    if solve is None:
        return None
    from dtviewer.core.correspondence import CorrespondenceParams

    if not isinstance(solve, dict):
        raise ProjectError(f"{where}: 'solve' must be an object of the correspondence's solve settings.")
    try:
        return CorrespondenceParams.from_dict(solve).validate().to_dict()
    except (DtviewerError, TypeError) as exc:
        raise ProjectError(f"{where}: 'solve': {exc}") from None


def read_project(path) -> Project:
    """Parse a project file of any known version (paths made absolute)."""
    from dtviewer.core.reading import read_json

    path = Path(path)
    if not path.exists():
        raise ProjectError(f"{path}: no such project file.")
    # byte cap, nesting depth, NaN/Infinity: a ProjectError, never a crash
    data = read_json(path, ProjectError, "project")
    original = data.get("version", 0) if isinstance(data, dict) else 0
    data = migrate(data, path)
    _check_types(data, path)
    base = path.absolute().parent
    saved_at, saved, located = _absolute_entry(data, path), {}, []

    def at(key, text, there):
        return _locate(text, there, base, key, saved, located)

    markers = []
    items = data.get("markers") or []
    if not isinstance(items, list):
        raise ProjectError(f"{path}: 'markers' must be a list.")
    for i, item in enumerate(items):
        try:
            values = [item.get("id", i), item["source"], item["target"]]
            if not all(_is_index(v) for v in values):
                raise ValueError
            markers.append(Marker(*(int(v) for v in values), str(item.get("name", "") or "")))
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError):
            raise ProjectError(f"{path}: marker {i} needs integer 'source' and 'target' vertex indices "
                               "(0-based, non-negative).") from None
    first = {}
    for i, m in enumerate(markers):      # an id names one marker (selection, Delete, rename act on it)
        if m.id in first:
            raise ProjectError(f"{path}: marker {i} has the id {m.id} of marker {first[m.id]}; give each "
                               "marker its own 'id' (or remove every 'id': the markers are then numbered in order).")
        first[m.id] = i
    if data.get("marker_file"):
        from dtviewer.core.markers import load_markers

        loaded = load_markers(_abs(data["marker_file"], base))
        markers = [Marker(i, int(s), int(t), n)
                   for i, ((s, t), n) in enumerate(zip(loaded.pairs.tolist(), loaded.names))]
    poses = data.get("poses") or []
    if isinstance(poses, str):
        poses = [poses]
    pins = data.get("pins") or []
    if not isinstance(pins, list):
        raise ProjectError(f"{path}: 'pins' must be a list.")
    for i, item in enumerate(pins):
        if not isinstance(item, dict) or not isinstance(item.get("vertex"), int) or \
                not _is_index(item["vertex"]) or item.get("mode", "reference") not in ("reference", "follow"):
            raise ProjectError(f"{path}: pin {i} needs an integer 'vertex' and a mode 'reference' or "
                               "'follow'.")
    source_pose = data.get("source_pose")
    if source_pose is not None and (not isinstance(source_pose, int) or isinstance(source_pose, bool)
                                    or source_pose < 0 or not poses or not data.get("source")):
        raise ProjectError(f"{path}: 'source_pose' must be null or the index (from 0) of one of the "
                           "source poses, with 'source' and 'poses' given.")
    rig = data.get("rig")
    if rig is not None:
        if not isinstance(rig, dict) or not isinstance(rig.get("settings", {}), dict):
            raise ProjectError(f"{path}: 'rig' must be an object with 'path', 'built_from' and 'settings'.")
        try:                              # the transfer settings and correspondence it was built with
            built_with = TransferSettings.build_record(rig)
        except StateError as exc:
            raise ProjectError(f"{path}: {exc}") from None
        there = saved_at.get("rig", {})
        rig = {"path": at("rig", rig.get("path"), there.get("path")),
               "built_from": at("built_from", rig.get("built_from"), there.get("built_from")),
               "settings": rig.get("settings") or {}, **built_with,
               **({"sha256": _sha256_entry(rig["sha256"], path, "'rig' 'sha256'")} if "sha256" in rig else {})}
    corr_sha = data.get("correspondence_sha256")
    if corr_sha is not None:
        corr_sha = _sha256_entry(corr_sha, path, "'correspondence_sha256'")
    try:
        transfer = TransferSettings.from_dict(data.get("transfer"), str(path)).to_dict()
    except StateError as exc:
        raise ProjectError(str(exc)) from None
    solve = read_solve_settings(data.get("solve"), path)
    pose_there = saved_at.get("poses") or [None] * len(poses)
    return Project(source=at("source", data.get("source"), saved_at.get("source")),
                   target=at("target", data.get("target"), saved_at.get("target")),
                   poses=[str(at("poses", p, q)) for p, q in zip(poses, pose_there)], markers=markers,
                   correspondence=at("correspondence", data.get("correspondence"), saved_at.get("correspondence")), saved=saved, located=located,
                   view=data.get("view") or {}, pins=[dict(p) for p in pins], source_pose=source_pose,
                   rig=rig, transfer=transfer, solve=solve, version=int(original), correspondence_sha256=corr_sha,
                   marker_file=_abs(data.get("marker_file"), base) if data.get("marker_file") else None)


def _sha256_entry(value, path, what: str) -> str:
    """A recorded SHA-256 (64 hexadecimal digits), or a ProjectError naming the entry."""
    if not isinstance(value, str) or len(value) != 64 or any(c not in "0123456789abcdef" for c in value):
        raise ProjectError(f"{path}: {what} must be the file's SHA-256 (64 hexadecimal digits), got {value!r}; "
                           "delete the entry to open the project without the check.")
    return value


def write_project(path, project: Project) -> None:
    """Write ``project`` atomically, paths relative to the project's folder, and the same paths
    absolute (``"absolute"``: where a project moved or copied without its files finds them)."""
    path = Path(path)
    base = path.absolute().parent

    def absolute(p):
        return None if p is None else Path(p).absolute().as_posix()

    data = {"format": FORMAT, "version": VERSION,
            "source": _rel(project.source, base), "target": _rel(project.target, base),
            "poses": [_rel(p, base) for p in project.poses],
            "absolute": {"source": absolute(project.source), "target": absolute(project.target),
                         "poses": [absolute(p) for p in project.poses],
                         "correspondence": absolute(project.correspondence),
                         **({"rig": {"path": absolute(project.rig.get("path")),
                                     "built_from": absolute(project.rig.get("built_from"))}}
                            if project.rig is not None else {})},
            "source_pose": project.source_pose,
            "markers": [{"id": m.id, "source": m.source, "target": m.target, "name": m.name}
                        for m in project.markers],
            "correspondence": _rel(project.correspondence, base),
            "view": dict(project.view),
            "pins": [{"vertex": int(p["vertex"]), "mode": str(p.get("mode", "reference"))}
                     for p in project.pins],
            "transfer": TransferSettings.from_dict(project.transfer or None).to_dict()}
    if project.correspondence is not None and project.correspondence_sha256:
        data["correspondence_sha256"] = project.correspondence_sha256   # what a reopen expects of it
    if project.solve is not None:
        data["solve"] = dict(project.solve)
    if project.rig is not None:
        data["rig"] = {"path": _rel(project.rig.get("path"), base),
                       "built_from": _rel(project.rig.get("built_from"), base),
                       "settings": dict(project.rig.get("settings") or {}),
                       **TransferSettings.build_record(project.rig),   # how it was built
                       **({"sha256": project.rig["sha256"]} if project.rig.get("sha256") else {})}
    atomic_write_json(path, data, indent=1)


#: the suffixes of the derived files a project writes beside itself (``<name>.corr.npz``,
#: ``<name>.rig.npz`` for ``<name>.dtvproj``)
CORR_SUFFIX, RIG_SUFFIX = ".corr.npz", ".rig.npz"


def own_files(project_path) -> list[Path]:
    """The derived files a save of the project ``project_path`` owns and writes anew when they
    changed since (:func:`correspondence_path_for`, :func:`rig_path_for`)."""
    return [correspondence_path_for(project_path), rig_path_for(project_path)]


def correspondence_path_for(project_path) -> Path:
    """Where an unsaved correspondence is written beside the project: the project's own file."""
    p = Path(project_path)
    return p.with_name(p.stem + CORR_SUFFIX)


def rig_path_for(project_path) -> Path:
    """Where a rig built in the viewer (no file of its own) is written beside the project: the
    project's own file."""
    p = Path(project_path)
    return p.with_name(p.stem + RIG_SUFFIX)


def _same_file(a, b) -> bool:
    a, b = Path(os.path.abspath(a)), Path(os.path.abspath(b))
    if a == b:
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def another_projects_file(file, own) -> bool:
    """True when ``file`` is a derived file of another project than the one whose own file of that
    kind is ``own`` (:func:`correspondence_path_for`, :func:`rig_path_for`: ``<name>.corr.npz`` or
    ``<name>.rig.npz``).

    The rule is the name: a ``<name>.corr.npz`` or ``<name>.rig.npz`` is the file the project
    ``<name>.dtvproj`` beside it wrote for itself, and that project rewrites it whenever it is saved
    (a new solve, a rebuilt rig).  A project saved under another name (Save As) therefore never
    refers to it: it writes its own.  A file of any other name (one the user saved or loaded from
    elsewhere) is nobody's derived file and stays referenced where it is."""
    suffix = CORR_SUFFIX if Path(own).name.endswith(CORR_SUFFIX) else RIG_SUFFIX
    name = Path(file).name
    return name.endswith(suffix) and len(name) > len(suffix) and not _same_file(file, own)


def _input_files(state: AppState, origin):
    """(what, path) of every file a project of ``state`` refers to: the meshes, the pose files (a
    glob's matches), the correspondence, the rig and the source rig it was built from."""
    import glob

    source = origin[1] if origin is not None else (state.source.path if state.source is not None else None)
    target = state.target.path if state.target is not None else None
    for what, file in (("source mesh", source), ("target mesh", target)):
        if file is not None:
            yield what, file
    for spec in state.pose_specs if state.poses is not None else ():
        for file in (glob.glob(spec) if glob.has_magic(spec) else [spec]):
            yield "source pose", file
    res = state.shown("correspondence")
    if res is not None and res.path is not None:
        yield "correspondence", res.path
    for key, what in (("path", "rig"), ("built_from", "source rig")):
        if state.rig is not None and (state.rig_origin or {}).get(key):
            yield what, state.rig_origin[key]


#: the rig each rig file was last written with, or read into, by a save or a reopen (weakly): an
#: undo back to an earlier rig brings its origin's path back, a file a later rig was saved to since
_RIG_FILES: dict[str, weakref.ref] = {}


def _file_key(path) -> str:
    return os.path.realpath(path)


def _holds_rig(path, rig) -> bool:
    """Whether the rig file ``path`` holds ``rig``: False only when a save or a reopen put another
    rig there (a file written or read outside, such as a rig the user loaded, is taken as it is)."""
    ref = _RIG_FILES.get(_file_key(path))
    return ref is None or ref() is rig


def file_sha256(path) -> str:
    """SHA-256 (hex) of the bytes of the file at ``path``."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: the SHA-256 of each derived file a save wrote or a reopen checked, with the file's (size, mtime,
#: inode) then: a save that keeps the file records it without reading it again, and writes the file
#: anew when it changed since (it no longer holds what the window shows)
_FILE_SHA: dict[str, tuple[tuple, str]] = {}


def _signature(path) -> tuple:
    st = os.stat(path)
    return (st.st_size, st.st_mtime_ns, st.st_ino)


def _note_sha(path, sha: str, signature: tuple | None = None) -> None:
    """Note ``sha`` as what ``path`` holds, with the file's signature now (or ``signature``: the one
    it had when it was hashed, which a rename keeps)."""
    try:
        _FILE_SHA[_file_key(path)] = (signature or _signature(path), sha)
    except OSError:
        _FILE_SHA.pop(_file_key(path), None)


def note_read(path) -> None:
    """Note what the derived file at ``path`` holds as it was just read (File > Load correspondence,
    Load target rig): should it become a project's own file, a save finds out whether it changed
    since, and writes what the window shows instead of recording another file's hash."""
    try:
        _note_sha(path, file_sha256(path))
    except OSError:
        _FILE_SHA.pop(_file_key(path), None)


def _own_file_sha(path) -> str | None:
    """The SHA-256 of the project's own derived file ``path`` that a save keeps: None when it changed
    since this process wrote or checked it (or is gone), so the save writes it anew; one never
    written or read here (loaded from the project's folder) is taken as it is."""
    try:
        sig = _signature(path)
    except OSError:
        return None
    known = _FILE_SHA.get(_file_key(path))
    if known is None:
        sha = file_sha256(path)
        _FILE_SHA[_file_key(path)] = (sig, sha)
        return sha
    return known[1] if known[0] == sig else None


def _gone_or_replaced(path) -> bool:
    """Whether the file ``path`` a result came from (loaded, or saved there) is gone, or changed
    since this process read or wrote it: it no longer holds what the window shows, so a project
    that referred to it would reopen without it, or with another one."""
    try:
        sig = _signature(path)
    except OSError:
        return True
    known = _FILE_SHA.get(_file_key(path))
    return known is not None and known[0] != sig


def _not_as_saved(path, sha: str | None) -> bool:
    """Whether the derived file ``path`` is not the one the project recorded (``sha``: its SHA-256 at
    the save; None: no record, an older project or a file the project did not write).  A missing or
    unreadable file is not judged here (the load says so).  The file used is noted as read here,
    record or not, so a save that keeps it finds out whether it changed since (a file replaced
    after an older project's open is then written anew, not recorded as the project's)."""
    try:
        actual = file_sha256(path)
    except OSError:
        return False
    if sha and actual != sha:
        return True
    _note_sha(path, actual)
    return False


#: why a derived file is not the one its project recorded, as the reopen says it
_CHANGED = ("it was written after the project, by a save that did not finish or by another program; "
            "its content is not the one the project recorded")


def _writes_own(corr_path, own) -> tuple[bool, str | None]:
    """Whether a project saved with its own correspondence file ``own`` writes the correspondence
    now held at ``corr_path`` there (never saved, another project's own file, or ``own`` changed
    since it was written or read here), and ``own``'s SHA-256 when it is that unchanged file."""
    corr_sha = _own_file_sha(corr_path) if corr_path is not None and _same_file(corr_path, own) else None
    write = corr_path is None or another_projects_file(corr_path, own) or \
        (_same_file(corr_path, own) and corr_sha is None) or _gone_elsewhere(corr_path, own)
    return write, corr_sha


def _gone_elsewhere(path, own) -> bool:
    """Whether ``path``, a derived file loaded from elsewhere (not the project's ``own``), is gone
    or changed since it was loaded or saved (:func:`_gone_or_replaced`): the save writes its own."""
    return path is not None and not _same_file(path, own) and _gone_or_replaced(path)


def writes_correspondence(path, state: AppState) -> bool:
    """Whether :func:`save_state` at ``path`` writes the current correspondence beside the project
    (its own ``<name>.corr.npz``): what a pose check run before the save would go into."""
    res = state.result("correspondence")
    return res is not None and _writes_own(res.path, correspondence_path_for(path))[0]


def save_state(path, state: AppState, pins=None, check=None) -> list[str]:
    """Save the state as a project at ``path``; an in-memory correspondence is saved beside it
    (``<name>.corr.npz``). An out-of-date correspondence made for these meshes is saved too (it
    reopens out of date); one made for other meshes is left out. ``pins``: default the state's.
    A mesh without a file (other than the source reference taken from the loaded poses) raises
    :class:`ProjectError` and nothing is written. Every file is written to a temporary file first and
    renamed into place only when all are written, the project last: a failure leaves every file as
    it was (and the state unsaved). Marks the state clean. Returns notes. ``check``: the
    :class:`~dtviewer.app.session.SaveCheck` run before the save; its record goes into the
    correspondence written when it was run for that correspondence and the loaded meshes and
    markers are still the ones it checked."""
    path = Path(path)
    notes = []
    origin = state.source_origin if (state.poses is not None and state.pose_specs) else None
    source = state.source
    if source is not None and source.path is None and origin is None and "@" in (source.name or ""):
        # a source pose taken as the reference (state.pose_reference: "<source>@<pose>"), of poses no
        # longer loaded: the project would reopen without its source and poses. Refused, nothing written
        raise ProjectError(f"{path}: not saved: the source reference {source.name!r} (a pose of source poses "
                           "that are no longer loaded) has no file, so the "
                           "project cannot store it; load the source from its file, or take a pose of the loaded "
                           "source poses as the source reference (Neutral pose dock), then save again.")
    for side in ("source", "target"):
        # a mesh the window shows that has no file (a script's, a test's): the project refers to
        # meshes by file, so it would reopen without it. Refused, nothing written
        mesh = state.mesh(side)
        if mesh is not None and mesh.path is None and not (side == "source" and origin is not None):
            raise ProjectError(f"{path}: not saved: the {side} mesh {mesh.name!r} has no file, so the project "
                               f"cannot store it and would reopen without it; save the mesh to a file first and "
                               f"load it from that file (File > Load {side}...), then save again.")
    for what, file in _input_files(state, origin):
        if _same_file(file, path):
            raise ProjectError(f"{path}: not saved: it is the project's {what} file, which the project would "
                               f"replace; choose another name (a project's ends in {SUFFIX}).")
    res = state.shown("correspondence")      # the current one (an undo can make an older one current)
    if res is not None and state.status("correspondence") == "stale":
        if res.fingerprint[:2] != state.fingerprint("correspondence")[:2]:
            notes.append("the correspondence was made for other meshes; it is not stored in the project")
            res = None
        else:
            notes.append(f"the correspondence is out of date ({state.stale_reason('correspondence', res)}); it is "
                         "saved as such: press Solve to recompute it")
    # every file is written to a temporary file beside its final one first, the project last, and
    # only then renamed into place: a failure (disk full, permission denied) changes none of them.
    # The project records the SHA-256 of the derived files it wrote, so a reopen tells a file that
    # is not the one it was saved with (a rename that failed half way, a file replaced since)
    corr_path = corr_sha = None
    # the signature (size, mtime, inode) of each derived file written, as it was hashed: the rename
    # keeps it, so a file another program puts there after the commit is not noted as this one
    corr_written = rig_written = None
    rig = rig_origin = None
    with StagedFiles() as staged:
        if res is not None:
            corr_path, own = res.path, correspondence_path_for(path)
            # never saved, another project's own <name>.corr.npz (a Save As), or this project's own
            # file changed since (its sha None), or a file loaded from elsewhere that is gone or changed
            # since: written beside this project as its own file (that project rewrites its file when
            # it is saved after a new solve)
            write, corr_sha = _writes_own(corr_path, own)
            if write and corr_path is not None and _gone_elsewhere(corr_path, own):
                notes.append(f"{corr_path} is gone or changed since it was loaded or saved: the correspondence "
                             f"shown is saved with the project, as {Path(own).name}")
            if write:
                corr_path, written = own, staged.path(own)
                made = check.record if check is not None and check.res is res and check.current(state) else None
                with_check_record(state, res.value, made).save(written)     # with its pose check record
                corr_sha, corr_written = file_sha256(written), _signature(written)
        if state.rig is not None:
            rig_origin = dict(state.rig_origin or {})
            rig_file, own = rig_origin.get("path"), rig_path_for(path)
            rig_sha = None
            if rig_file is not None and _same_file(rig_file, own) and _holds_rig(rig_file, state.rig):
                rig_sha = _own_file_sha(rig_file)
            # built in the viewer, or another project's own <name>.rig.npz (a Save As): the rig shown is
            # written beside this project as its own file (that project rewrites its file when it is saved)
            # ... or this project's own file holding another rig now (an undo back to an earlier one), or
            # changed since it was written or read here
            gone = _gone_elsewhere(rig_file, own)
            if gone:
                notes.append(f"{rig_file} is gone or changed since it was loaded: the rig shown is saved with "
                             f"the project, as {Path(own).name}")
            if rig_file is None or another_projects_file(rig_file, own) or not _holds_rig(rig_file, state.rig) or \
                    gone or (_same_file(rig_file, own) and rig_sha is None):
                rig_file, written = own, staged.path(own)
                state.rig.save(written)
                rig_sha, rig_written = file_sha256(written), _signature(written)
            rig = {"path": rig_file, "built_from": rig_origin.get("built_from"),
                   "settings": state.rig_settings.to_dict(),
                   **(TransferSettings.build_record(rig_origin) if rig_origin.get("built_from") else {}),
                   **({"sha256": rig_sha} if rig_sha else {})}
        source_path = state.source.path if state.source is not None else None
        pins = state.pins if pins is None else pins
        project = Project(source=origin[1] if origin is not None else source_path,
                          target=state.target.path if state.target is not None else None,
                          source_pose=origin[0] if origin is not None else None,
                          poses=list(state.pose_specs), markers=list(state.markers),
                          correspondence=corr_path, correspondence_sha256=corr_sha,
                          view=state.view.to_dict(),
                          pins=[p.to_dict() if hasattr(p, "to_dict") else dict(p) for p in pins], rig=rig,
                          **settings_record(state))
        write_project(staged.path(path), project)     # beside the project: the same relative paths
        staged.commit()                               # the derived files first, the project last
    if corr_written:
        state.holds_file(res, corr_path)     # another kept one saved there before (undo) forgets it
        _note_sha(corr_path, corr_sha, corr_written)
    if rig_written:
        _RIG_FILES[_file_key(rig["path"])] = weakref.ref(state.rig)
        state.rig_origin = {**rig_origin, "path": str(rig["path"])}
        state.rig.file_stamp = stamp_now(rig["path"])      # what the rig's file holds now: this rig
        _note_sha(rig["path"], rig["sha256"], rig_written)
    state.project_path = path
    state.mark_clean()
    return notes


@dataclass
class ProjectInputs:
    """What the files of a project hold, read and checked (:func:`read_inputs_iter`, on a worker)
    before anything replaces the window's session (:func:`apply_inputs`, on the GUI thread): the
    meshes, poses, pins, the correspondence and the rig, and the notes about what was left out."""

    project: Project
    path: object = None
    source: object = None
    target: object = None
    poses: object = None
    origin: tuple | None = None
    pins: list = field(default_factory=list)
    corr: object = None
    rig: object = None                     # the target's rig read from the project's rig file
    rig_settings: object = None
    notes: list = field(default_factory=list)


def _read_steps(project: Project) -> list[tuple[str, str]]:
    """(what, file name) of each file :func:`read_inputs_iter` reads, in its order."""
    steps = [(what, Path(p).name) for what, p in (("the source", project.source), ("the target", project.target))
             if p]
    if project.poses and project.source:
        names = [Path(p).name for p in project.poses]
        steps.append(("the source poses", ", ".join(names[:2]) + (", ..." if len(names) > 2 else "")))
    if project.correspondence is not None and project.source and project.target:
        steps.append(("the correspondence", Path(project.correspondence).name))
    if project.rig is not None and project.rig.get("path") and project.target:
        steps.append(("the rig", Path(project.rig["path"]).name))
    return steps


def read_inputs_iter(project: Project, path=None) -> Work[ProjectInputs]:
    """Read and check the files ``project`` names, as long work for a worker (seconds on
    million-triangle meshes), yielding ``Progress("project", ...)`` before each file; nothing here
    touches a model.  Meshes and poses that fail to load raise their error (naming the file), and
    so do markers or pins out of range; a correspondence made for other meshes, or a correspondence
    or rig file that is missing, cannot be read or is not the one saved, is left out with a note
    (a :class:`~dtviewer.app.reading.Notice` for the ones the window shows in a dialog)."""
    from dtviewer.core.markers import Markers
    from dtviewer.core.thread_warnings import recorded_warnings
    import numpy as np

    from .state import Pin, mesh_fingerprint

    where = path or "project"
    read = ProjectInputs(project, path)
    read.notes += project.located       # inputs read from where they were when the project was saved
    for key, file in (("source", project.source), ("target", project.target)):
        if file is not None and not _found(Path(file)):
            raise missing_input(project, key, file, where)
    for spec in project.poses if project.source else ():
        if not _found(Path(spec), pattern=True):
            raise missing_input(project, "poses", spec, where)
    steps = iter(enumerate(_read_steps(project)))
    total = len(_read_steps(project)) + 1
    name = Path(path).name if path is not None else "project"

    def step():
        k, (what, file) = next(steps)
        return Progress("project", k, total, f"opening {name}: reading {what} ({file})")

    with recorded_warnings() as caught:      # catch_warnings, or this thread's own on a worker
        if project.source:
            yield step()
            read.source = prepare_display(read_mesh(project.source))
        if project.target:
            yield step()
            read.target = prepare_display(read_mesh(project.target))
        if project.poses and read.source is not None:
            yield step()
            read.poses = read_poses(project.poses, read.source, read.target)
    read.notes += [str(w.message) for w in caught]
    source, target, poses = read.source, read.target, read.poses
    if project.source_pose is not None and source is not None:
        k = project.source_pose
        if poses is None or k >= len(poses):
            raise ProjectError(f"{where}: 'source_pose' {k} names pose {k + 1}, but the source has "
                               f"{0 if poses is None else len(poses)} poses; fix the poses or set it to null.")
        read.origin = (k, project.source)
        source = read.source = pose_reference(source, poses, k)
    if source is not None and target is not None and project.markers:
        core = Markers(np.array([[m.source, m.target] for m in project.markers]).reshape(-1, 2),
                       [m.name for m in project.markers])
        core.validate(source.n_vertices, target.n_vertices, where)
        _refuse_stray_markers(project, core.pairs, source, target, where)
    pins = [Pin.from_dict(p, str(where)) for p in project.pins]
    bad = [p for p in pins if target is None or p.vertex >= target.n_vertices]
    notes = read.notes
    if bad:
        notes.append(f"{len(bad)} pins skipped: beyond the target's vertices")
        pins = [p for p in pins if p not in bad]
    read.pins = pins
    if project.correspondence is not None:
        if source is None or target is None:
            notes.append("the correspondence needs both meshes; skipped")
        else:
            yield step()
            read.corr = _read_correspondence(project, source, target, notes)
    if project.rig is not None:
        from .rig_session import RigSettings

        read.rig_settings = RigSettings.from_dict(project.rig.get("settings"), str(where))
        if project.rig.get("path"):
            if target is None:
                notes.append("the rig needs the target; skipped")
            else:
                yield step()
                read.rig = _read_rig(project.rig, target, notes, project)
    yield Progress("project", total - 1, total, f"opening {name}: comparing the meshes with the saved work")
    mesh_fingerprint(source), mesh_fingerprint(target)     # hashed here, not on the GUI thread
    return read


def _read_correspondence(project: Project, source, target, notes: list):
    """The project's correspondence read for ``source`` and ``target``, or None with a note."""
    from dtviewer.core.correspondence import load_correspondence

    corr = None
    try:
        # markers not checked here: one made with other markers is restored out of date
        begun = stamp_before(project.correspondence)
        corr = load_correspondence(project.correspondence, source, target, None)
        corr.file_stamp = stamp_after(begun)
    except (ValueError, OSError) as exc:
        changed = [side for side in ("source", "target") if f"made for another {side} mesh" in str(exc)]
        if changed:
            # said in a dialog (an "out of date" note): the project's map is gone until solved again
            mesh = source if changed[0] == "source" else target
            notes.append(f"the saved correspondence {Path(project.correspondence).name} is out of date and "
                         f"was not loaded: the {changed[0]} mesh {mesh.path or mesh.name} changed since it "
                         "was made; press Solve (Ctrl+R) to compute it again")
        elif not Path(project.correspondence).exists():
            notes.append(Notice(f"the project's correspondence {project.correspondence} is missing"
                                f"{_missing_also(project, project.correspondence)}, so the project opened without it (the markers are loaded): put the file back "
                                "there and open the project again, or press Solve (Ctrl+R) to compute "
                                "it again"))
        else:
            notes.append(Notice(f"the project's correspondence {project.correspondence} could not be "
                                f"loaded, so the project opened without it: {exc}; press Solve (Ctrl+R) "
                                "to compute it again"))
    if corr is not None and _not_as_saved(project.correspondence, project.correspondence_sha256):
        corr = None            # readable, for these meshes, but not the map the project saved
        notes.append(Notice(f"the project's correspondence {project.correspondence} is not the file the "
                            f"project was saved with ({_CHANGED}), so the project opened without it (the "
                            "markers are loaded): press Solve (Ctrl+R) to compute it again, or load the "
                            "file with File > Load correspondence if it is the one wanted"))
    return corr


def restore_state(project: Project, state: AppState, path=None) -> list[str]:
    """Load everything ``project`` names into ``state`` (replacing it; the undo history starts
    anew): :func:`read_inputs_iter` run here, then :func:`apply_inputs`.  The window reads on a
    worker instead (:meth:`~dtviewer.app.handlers.Handlers.open_project`)."""
    from dtviewer.core.progress import run

    return apply_inputs(run(read_inputs_iter(project, path)), state)


def apply_inputs(read: ProjectInputs, state: AppState) -> list[str]:
    """Make what :func:`read_inputs_iter` read the model's session (replacing it; the undo history
    starts anew); returns the notes.  A correspondence made with other markers or solve settings
    is restored out of date (the panel offers to solve again)."""
    project, path, corr = read.project, read.path, read.corr
    where = path or "project"
    notes = list(read.notes)
    state.clear()
    state.source, state.target = read.source, read.target
    state.source_origin = read.origin
    if read.poses is not None:
        state.poses, state.pose_specs = read.poses, list(project.poses)
    state.markers = [Marker(m.id, m.source, m.target, m.name) for m in project.markers]
    state._next_id = max([m.id for m in state.markers] + [-1]) + 1
    state.pins.pins = list(read.pins)
    state.transfer_settings = TransferSettings.from_dict(project.transfer or None, str(where))
    state.view = ViewSettings.from_dict(project.view)
    if state.poses is None or not -1 <= state.view.pose_index < len(state.poses):
        state.view.pose_index = -1
    from dtviewer.core.correspondence import CorrespondenceParams

    if project.solve is not None:      # the settings as they were saved (read_project validated them)
        state.correspondence_params = CorrespondenceParams.from_dict(project.solve).validate()
    if corr is not None:
        if project.solve is None:
            try:     # a project without them: the solve settings the correspondence was made with
                state.correspondence_params = CorrespondenceParams.from_dict(corr.params).validate()
            except (TypeError, ValueError):
                notes.append("the correspondence's solve settings are not valid; the defaults are shown")
        state.store("correspondence", corr, AppState.correspondence_fingerprint(corr), project.correspondence,
                    stamp=getattr(corr, "file_stamp", None))
        if state.status("correspondence") == "stale":
            from .state import solve_settings_key

            try:
                same = solve_settings_key(corr.params) == solve_settings_key(state.correspondence_params)
            except (TypeError, ValueError):
                same = False
            what = "other markers" if same else "other solve settings"
            notes.append(f"the saved correspondence was made with {what}: it is out of date; "
                         "press Solve (Ctrl+R) to recompute it")
    if project.rig is not None:
        _apply_rig(project.rig, read, state)
    state.project_path = Path(path) if path is not None else None
    state.mark_clean()
    state.emit("meshes", "markers", "pending", "selection", "pins", "transfer", "solve_settings", "pose", "dirty")
    state._announce_correspondence(force=True)
    for name in ViewSettings().to_dict():
        state.events.view.emit(name)
    return notes


def _refuse_stray_markers(project: Project, pairs, source, target, where) -> None:
    """Raise :class:`ProjectError` for a marker on a vertex no face of its mesh uses (not on the
    surface: Solve refuses it, :meth:`~dtviewer.core.markers.Markers.validate`), naming the project,
    the marker (0-based, as the marker panel numbers them, with its name) and where to fix it."""
    import numpy as np

    from dtviewer.core.markers import unused_vertices

    for col, side, mesh in ((0, "source", source), (1, "target", target)):
        stray = np.flatnonzero(unused_vertices(mesh.vertices, mesh.faces, pairs[:, col]))
        if not stray.size:
            continue
        k = int(stray[0])
        m = project.markers[k]
        name = f" {m.name!r}" if m.name else ""
        more = f" (and {stray.size - 1} more marker(s))" if stray.size > 1 else ""
        mesh_name = f" {Path(mesh.path).name}" if getattr(mesh, "path", None) else ""
        held = f"its marker file {project.marker_file}" if project.marker_file else "the project's 'markers'"
        raise ProjectError(f"{where}: marker {k}{name} is on {side} vertex {int(pairs[k, col])}{more}, which no "
                           f"face of the {side} mesh{mesh_name} uses: it is not on the surface, so Solve could "
                           f"not match it; delete the marker from {held} (or give it a vertex of the surface) "
                           "and open the project again.")


def _read_rig(data: dict, target, notes: list, project: Project | None = None):
    """The project's rig read from its file for ``target`` (checked as the command line checks it),
    or None with a note when it cannot be loaded or is not the file the project saved."""
    from dtviewer.core.subspace import load_target_basis

    again = ("load or build the rig again (File > Load target rig, File > Build target rig)")
    try:
        begun = stamp_before(data["path"])
        rig = load_target_basis(data["path"], target)
        rig.file_stamp = stamp_after(begun)
    except (ValueError, OSError) as exc:
        if not Path(data["path"]).exists():
            notes.append(Notice(f"the project's rig {data['path']} is missing"
                                f"{_missing_also(project, data['path']) if project else ''}, "
                                "so the project opened without rig mode: put the file back there and open the project "
                                f"again, or {again}"))
        else:
            notes.append(Notice(f"the project's rig {data['path']} could not be loaded, so the project opened "
                                f"without rig mode: {exc}; {again}"))
        return None
    if _not_as_saved(data["path"], data.get("sha256")):    # a rig of this target, but not the one saved
        notes.append(Notice(f"the project's rig {data['path']} is not the file the project was saved with "
                            f"({_CHANGED}), so the project opened without rig mode: {again}"))
        return None
    return rig


def _apply_rig(data: dict, read: ProjectInputs, state: AppState) -> None:
    """Rig mode from the project's ``rig`` entry: the solve's settings, and the rig :func:`_read_rig`
    read (none: the project opens without rig mode, its note says why)."""
    state.rig_settings = read.rig_settings
    if read.rig is None:
        return
    state.rig = read.rig
    _RIG_FILES[_file_key(data["path"])] = weakref.ref(state.rig)
    state.rig_origin = {"path": str(data["path"])}
    if data.get("built_from"):
        state.rig_origin["built_from"] = str(data["built_from"])
        # the transfer settings and correspondence it was built with (state.rig_build_stale compares them)
        state.rig_origin.update(TransferSettings.build_record(data))
    state.events.rig.emit()
