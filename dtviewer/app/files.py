"""One file-dialog helper over a table of file kinds.

:data:`KINDS` says, per kind, the dialog (open one file, open several, a folder, save), its title,
its filter and the suffix a saved name gets when it does not end in it (:func:`saved_name`);
:func:`ask` shows it and returns the chosen path(s), or None when cancelled.  A dialog starts in the project's folder
(:func:`start_folder`), and a save proposes a name made from the meshes (:func:`default_name`:
``pony-camel.dtvproj``); an export goes to ``<target>-transfer`` beside the project
(:func:`export_folder`).  The window maps each kind to a loader of
:mod:`dtviewer.app.session`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from PySide6 import QtWidgets

from dtviewer.core.meshio import MESH_SUFFIXES

MESHES = "Meshes (" + " ".join(f"*{s}" for s in MESH_SUFFIXES) + ");;All files (*)"
POSES = "Poses (" + " ".join(f"*{s}" for s in MESH_SUFFIXES) + " *.npz);;All files (*)"
MARKERS = "Markers (*.json *.cons);;All files (*)"
PROJECT = "dtviewer project (*.dtvproj);;All files (*)"
CORRESPONDENCE = "Correspondence (*.npz);;All files (*)"


@dataclass(frozen=True)
class FileKind:
    mode: str            # open | open_many | folder | save
    title: str
    filter: str = ""
    suffix: str = ""     # added to a saved name that does not end in it (or in one of ``also``)
    also: tuple = ()     # other suffixes a saved name may end in


def saved_name(kind: str, path: str) -> str:
    """The name a save of ``kind`` writes for the ``path`` chosen: ``path`` when it ends in the
    kind's suffix (or another it accepts, any case), else ``path`` + the suffix: ``horse-camel.v2``
    is saved as ``horse-camel.v2.dtvproj`` (a project named otherwise is not opened as one by
    File > Recent or a drop), ``camel-reference.obj`` as ``camel-reference.obj.dtvproj``."""
    k = KINDS[kind]
    if not k.suffix or Path(path).suffix.lower() in (k.suffix,) + tuple(k.also):
        return path
    return path + k.suffix


KINDS = {
    "source": FileKind("open", "Load source reference", MESHES),
    "target": FileKind("open", "Load target reference", MESHES),
    "poses": FileKind("open_many", "Load source poses", POSES),
    "pose_folder": FileKind("folder", "Folder of source poses"),
    "markers": FileKind("open", "Load markers", MARKERS),
    "save_markers": FileKind("save", "Save markers", MARKERS, ".json", (".cons", ".txt")),
    "correspondence": FileKind("open", "Load correspondence", CORRESPONDENCE),
    "save_correspondence": FileKind("save", "Save correspondence", CORRESPONDENCE, ".npz"),
    "project": FileKind("open", "Open project", PROJECT),
    "save_project": FileKind("save", "Save project", PROJECT, ".dtvproj"),
    "screenshot": FileKind("save", "Save screenshot", "PNG (*.png)", ".png"),
}


def start_folder(state, kind: str, recent=()) -> Path:
    """Where the dialog of ``kind`` starts: the project's folder; else, to open a file, the folder of
    the loaded source or target; else the folder of the most recent file; else the working folder.
    (A save never starts in the folder of the meshes: that is often a shared, read-only data folder.)"""
    if getattr(state, "project_path", None):
        return Path(state.project_path).resolve().parent
    if KINDS[kind].mode != "save":
        for mesh in (state.source, state.target):
            if mesh is not None and mesh.path is not None and Path(mesh.path).parent.is_dir():
                return Path(mesh.path).resolve().parent
    for item in recent:
        if Path(item).parent.is_dir():
            return Path(item).parent
    return Path.cwd()


def stem(state) -> str:
    """A name made from the meshes for the files of a session: ``pony-camel`` (source-target),
    ``camel`` with one mesh, ``dtviewer`` with none (made safe as a file name)."""
    from dtviewer.core.names import safe_name

    names = [m.name.split("@")[0] for m in (state.source, state.target) if m is not None and m.name]
    return safe_name("-".join(dict.fromkeys(names)) or "dtviewer")


_DEFAULT_NAMES = {"save_project": "{stem}.dtvproj", "save_markers": "{stem}-markers.json",
                  "save_correspondence": "{stem}-correspondence.npz", "screenshot": "{stem}.png"}


def default_name(state, kind: str) -> str:
    """The name a save dialog of ``kind`` proposes (the project's own name when saving it again)."""
    if kind == "save_project" and getattr(state, "project_path", None):
        return Path(state.project_path).name
    pattern = _DEFAULT_NAMES.get(kind)
    return pattern.format(stem=stem(state)) if pattern else ""


def export_folder(state) -> Path:
    """Where an export goes by default: ``<target>-transfer`` in the project's folder (else the
    working folder)."""
    base = Path(state.project_path).resolve().parent if getattr(state, "project_path", None) else Path.cwd()
    from dtviewer.core.names import safe_name

    name = state.target.name.split("@")[0] if state.target is not None else "dtviewer"
    return base / f"{safe_name(name)}-transfer"


def ask(parent, kind: str, folder: str, name: str = ""):
    """Show the dialog of ``kind`` starting in ``folder`` (a save proposing ``name``): a path, a list
    (open_many) or None."""
    k = KINDS[kind]
    D = QtWidgets.QFileDialog
    if k.mode == "open":
        path, _ = D.getOpenFileName(parent, k.title, folder, k.filter)
    elif k.mode == "open_many":
        paths, _ = D.getOpenFileNames(parent, k.title, folder, k.filter)
        return paths or None
    elif k.mode == "folder":
        path = D.getExistingDirectory(parent, k.title, folder)
        return [path] if path else None
    else:
        path, _ = D.getSaveFileName(parent, k.title, str(Path(folder) / name) if name else folder, k.filter)
        if path and saved_name(kind, path) != path:
            path = saved_name(kind, path)
            if Path(path).exists() and not replace_ok(parent, path):
                return None          # the dialog asked about the name typed, not this one
    return path or None


def replace_ok(parent, path) -> bool:
    """Ask whether to replace the existing ``path`` (a save's name with its suffix added)."""
    B = QtWidgets.QMessageBox.StandardButton
    answer = QtWidgets.QMessageBox.question(parent, "Replace file?", f"{Path(path).name} already exists in "
                                            f"{Path(path).parent}. Replace it?", B.Yes | B.No, B.No)
    return answer == B.Yes


def changed_on_disk_question(changed: dict, doing: str, verb: str) -> str:
    """The question :func:`ask_changed_on_disk` asks about the inputs ``changed`` (``{role: file}``,
    :func:`dtviewer.app.session.changed_on_disk`) before ``doing`` ("saving the project", whose
    ``verb`` is "save")."""
    from .session import changed_on_disk_text

    items = [changed_on_disk_text(role, file) for role, file in changed.items()]
    return (f"Before {doing}: {'; '.join(items)} changed on disk after {'it was' if len(items) == 1 else 'they were'} "
            "loaded. What is used here is what was loaded, not the new content, so the result would name files "
            f"that no longer hold it. Reload {'it' if len(items) == 1 else 'them'} (then check the work and "
            f"{verb} again), {verb} what was loaded anyway (it says which files changed), or cancel.")


def ask_changed_on_disk(parent, changed: dict, doing: str, verb: str) -> str:
    """Ask what to do about the inputs ``changed`` on disk before ``doing`` (its ``verb``):
    ``"reload"``, ``"anyway"`` (the button "Save anyway", for ``verb`` "save") or ``"cancel"``."""
    B = QtWidgets.QMessageBox
    box = B(B.Icon.Warning, "Changed on disk", changed_on_disk_question(changed, doing, verb), B.StandardButton.Cancel,
            parent)
    reload = box.addButton("Reload", B.ButtonRole.AcceptRole)
    go = box.addButton(f"{verb.capitalize()} anyway", B.ButtonRole.DestructiveRole)
    box.setDefaultButton(reload)
    box.exec()
    clicked = box.clickedButton()
    return "reload" if clicked is reload else "anyway" if clicked is go else "cancel"


# ---------------------------------------------------------------------------
# what a dropped folder is: the target's rig or source poses


def _names(paths, most: int = 3) -> str:
    names = [q.name for q in paths]
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")


def folder_kind(state, folder, side: str | None = None) -> tuple[str, str, list | None]:
    """Whether a folder of meshes is the target's rig (as ``dtviewer transfer --target-basis`` and
    *Load rig* read it: one mesh per blendshape, an optional ``neutral`` mesh, the target's
    vertices) or source poses (the source's vertices), from the vertex counts of all its meshes.
    The loaded source's and target's own files in it (a data folder such as the paper's:
    ``horse-reference.obj``, ``horse-01.obj`` ... ``camel-reference.obj``) are neither poses nor
    blendshapes and are left out.

    Returns ``(kind, why, files)``: ``kind`` is ``"rig"``, ``"poses"`` or ``"ask"`` (its meshes fit
    both the source and the target; ``side``, the view it was dropped on, is the question's
    default); ``files`` the pose files to load instead of the folder when the references' own files
    were left out (else None). A folder whose meshes are not all of one kind (some the source's,
    some the target's or neither's), or a rig dropped before its target, raises
    :class:`SessionError` in one line naming the meshes."""
    from dtviewer.core.meshio import load_mesh, pose_folder_files

    from .session import SessionError

    p = Path(folder)
    src, tgt = state.source, state.target
    # as the poses reader lists a folder: hidden files (._frame_1.obj) skipped, the references aside
    meshes, own = pose_folder_files(p, (src, tgt), suffixes=MESH_SUFFIXES, check=False)
    neutral = [q for q in meshes if q.stem.lower() == "neutral"]
    shapes = [q for q in meshes if q.stem.lower() != "neutral"]
    left_out = f" ({_names(own)}, the loaded meshes' own files, left out)" if own else ""
    if not shapes:
        if own:
            raise SessionError(f"{p}: it holds no meshes besides the loaded meshes' own files ({_names(own)}): "
                               "neither source poses nor a rig.")
        return "poses", "no meshes besides a neutral", None   # .npz poses, or nothing: the poses reader says so
    counts = {q: load_mesh(q, validate=False).n_vertices for q in neutral + shapes}
    fit_source = [q for q in shapes if src is not None and counts[q] == src.n_vertices]
    fit_target = [q for q in shapes if tgt is not None and counts[q] == tgt.n_vertices]
    where = f" (dropped on the {side} view)" if side else ""
    if neutral:
        n = counts[neutral[0]]
        if tgt is None:
            raise SessionError(f"{p}: a rig ({neutral[0].name} and {len(shapes)} blendshapes); load the "
                               "target before its rig.")
        others = [q for q in shapes if q not in fit_target]
        if n == tgt.n_vertices and not others:
            return "rig", f"{neutral[0].name} and {len(shapes)} blendshapes of the target's {n} vertices", None
        if n != tgt.n_vertices:
            raise SessionError(f"{p}: a rig ({neutral[0].name}) of a {n}-vertex mesh but the target has "
                               f"{tgt.n_vertices}" + ("; it is the source's rig: use Rig > Build from source rig"
                                                      if src is not None and n == src.n_vertices
                                                      else "; load the rig of this target") + ".")
        raise SessionError(f"{p}: a rig ({neutral[0].name}) of the target's {n} vertices, but {_names(others)} "
                           f"{'has' if len(others) == 1 else 'have'} {counts[others[0]]}; a rig's folder holds "
                           "only the target's blendshapes.")
    both = len(fit_source) == len(fit_target) == len(shapes)
    if both:
        return "ask", f"its meshes have {counts[shapes[0]]} vertices, as the source and the target do{where}", None
    if len(fit_source) == len(shapes):
        return "poses", f"{len(shapes)} meshes of the source's {src.n_vertices} vertices{left_out}", \
            ([str(q) for q in pose_folder_files(p, (src, tgt))[0]] if own else None)   # one file per pose
    if len(fit_target) == len(shapes):
        return "rig", f"{len(shapes)} blendshapes of the target's {tgt.n_vertices} vertices", None
    if src is None and not fit_target and len(set(counts[q] for q in shapes)) == 1:
        return "poses", f"meshes of {counts[shapes[0]]} vertices", None   # no source yet: the poses loader says so
    # not all of one kind: say which meshes fit what
    parts = []
    only_source = [q for q in fit_source if q not in fit_target]
    only_target = [q for q in fit_target if q not in fit_source]
    neither = [q for q in shapes if q not in fit_source and q not in fit_target]
    if only_source:
        parts.append(f"{len(only_source)} of the source's {src.n_vertices} vertices ({_names(only_source)})")
    if only_target:
        parts.append(f"{len(only_target)} of the target's {tgt.n_vertices} vertices ({_names(only_target)})")
    if neither:
        counted = sorted(set(counts[q] for q in neither))
        parts.append(f"{len(neither)} of {' or '.join(map(str, counted))} vertices ({_names(neither)}), fitting "
                     "neither the source" + (f" ({src.n_vertices})" if src is not None else " (none loaded)")
                     + " nor the target" + (f" ({tgt.n_vertices})" if tgt is not None else " (none loaded)"))
    raise SessionError(f"{p}{where}: its meshes are not all of one kind: " + "; ".join(parts)
                       + f"{left_out}. A folder of source poses holds only the source's poses, a rig's only the "
                       "target's blendshapes: drop the files themselves (select them), or put them in a folder "
                       "of their own.")


def ask_rig_or_poses(parent, folder, why: str, side: str | None = None) -> str | None:
    """Ask whether ``folder`` is the target's rig or the source poses: ``"rig"``, ``"poses"`` or None.
    The default answer is the kind of the view it was dropped on (``side``; the rig elsewhere)."""
    box = QtWidgets.QMessageBox(parent)
    box.setWindowTitle("Rig or poses?")
    box.setIcon(QtWidgets.QMessageBox.Icon.Question)
    box.setText(f"{Path(folder).name}: {why}. Load it as the target's blendshape rig or as source poses?")
    rig = box.addButton("Target rig", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
    poses = box.addButton("Source poses", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
    box.addButton(QtWidgets.QMessageBox.StandardButton.Cancel)
    box.setDefaultButton(poses if side == "source" else rig)
    box.exec()
    clicked = box.clickedButton()
    return "rig" if clicked is rig else "poses" if clicked is poses else None


def drop_kind(parent, state, paths, side: str | None = None) -> tuple[str | None, list]:
    """What dropped ``paths`` are (:func:`dtviewer.app.session.file_kind`), a single folder told
    apart as the target's rig or source poses (:func:`folder_kind`, asking when both fit; ``side``:
    the view it was dropped on). Returns ``(kind, paths)``: the paths to load (a folder's pose files
    without the loaded meshes' own files); kind None when the user cancelled."""
    from .session import file_kind

    kind = file_kind(paths)
    if kind == "poses" and len(paths) == 1 and Path(paths[0]).is_dir():
        kind, why, files = folder_kind(state, paths[0], side)
        if kind == "ask":
            kind = ask_rig_or_poses(parent, paths[0], why, side)
        elif files is not None:
            paths = [Path(f) for f in files]
    return kind, paths
