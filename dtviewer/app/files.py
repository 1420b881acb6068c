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


# ---------------------------------------------------------------------------
# what a dropped folder is: the target's rig or source poses


def folder_kind(state, folder) -> tuple[str, str]:
    """Whether a folder of meshes is the target's rig (as ``dtviewer transfer --target-basis`` and
    *Load rig* read it: one mesh per blendshape, an optional ``neutral`` mesh, the target's
    vertices) or source poses (the source's vertices). Returns ``(kind, why)``: ``kind`` is
    ``"rig"``, ``"poses"`` or ``"ask"`` (its meshes fit both the source and the target); a folder
    that fits neither, or a rig dropped before its target, raises :class:`SessionError` in one line."""
    from dtviewer.core.meshio import load_mesh, natural_sorted

    from .session import SessionError

    p = Path(folder)
    meshes = natural_sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in MESH_SUFFIXES)
    neutral = [q for q in meshes if q.stem.lower() == "neutral"]
    shapes = [q for q in meshes if q.stem.lower() != "neutral"]
    if not shapes:
        return "poses", "no meshes besides a neutral"     # .npz poses, or nothing: the poses reader says so
    n = load_mesh(shapes[0], validate=False).n_vertices
    src, tgt = state.source, state.target
    fits_source = src is not None and src.n_vertices == n
    fits_target = tgt is not None and tgt.n_vertices == n
    if neutral:
        if tgt is None:
            raise SessionError(f"{p}: a rig ({neutral[0].name} and {len(shapes)} blendshapes); load the "
                               "target before its rig.")
        if fits_target:
            return "rig", f"{neutral[0].name} and {len(shapes)} blendshapes of the target's {n} vertices"
        raise SessionError(f"{p}: a rig ({neutral[0].name}) of a {n}-vertex mesh but the target has "
                           f"{tgt.n_vertices}" + ("; it is the source's rig: use Rig > Build from source rig"
                                                  if fits_source else "; load the rig of this target") + ".")
    if fits_target and fits_source:
        return "ask", f"its meshes have {n} vertices, as the source and the target do"
    if fits_target:
        return "rig", f"{len(shapes)} blendshapes of the target's {n} vertices"
    if fits_source or src is None:
        return "poses", f"meshes of the source's {n} vertices"     # no source yet: the poses loader says so
    raise SessionError(f"{p}: its meshes have {n} vertices; the source has {src.n_vertices}"
                       + (f" and the target {tgt.n_vertices}" if tgt is not None else "")
                       + ": they are neither the source's poses nor the target's rig.")


def ask_rig_or_poses(parent, folder, why: str) -> str | None:
    """Ask whether ``folder`` is the target's rig or the source poses: ``"rig"``, ``"poses"`` or None."""
    box = QtWidgets.QMessageBox(parent)
    box.setWindowTitle("Rig or poses?")
    box.setIcon(QtWidgets.QMessageBox.Icon.Question)
    box.setText(f"{Path(folder).name}: {why}. Load it as the target's blendshape rig or as source poses?")
    rig = box.addButton("Target rig", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
    poses = box.addButton("Source poses", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
    box.addButton(QtWidgets.QMessageBox.StandardButton.Cancel)
    box.setDefaultButton(rig)
    box.exec()
    clicked = box.clickedButton()
    return "rig" if clicked is rig else "poses" if clicked is poses else None


def drop_kind(parent, state, paths) -> str | None:
    """What dropped ``paths`` are (:func:`dtviewer.app.session.file_kind`), a single folder told
    apart as the target's rig or source poses (:func:`folder_kind`, asking when both fit); None when
    the user cancelled."""
    from .session import file_kind

    kind = file_kind(paths)
    if kind == "poses" and len(paths) == 1 and Path(paths[0]).is_dir():
        kind, why = folder_kind(state, paths[0])
        if kind == "ask":
            kind = ask_rig_or_poses(parent, paths[0], why)
    return kind
