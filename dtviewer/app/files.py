"""One file-dialog helper over a table of file kinds.

:data:`KINDS` says, per kind, the dialog (open one file, open several, a folder, save), its title,
its filter and the suffix added to a saved name without one; :func:`ask` shows it and returns the
chosen path(s), or None when cancelled.  The window maps each kind to a loader of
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
    suffix: str = ""     # added to a saved name that has none


KINDS = {
    "source": FileKind("open", "Load source reference", MESHES),
    "target": FileKind("open", "Load target reference", MESHES),
    "poses": FileKind("open_many", "Load source poses", POSES),
    "pose_folder": FileKind("folder", "Folder of source poses"),
    "markers": FileKind("open", "Load markers", MARKERS),
    "save_markers": FileKind("save", "Save markers", MARKERS, ".json"),
    "correspondence": FileKind("open", "Load correspondence", CORRESPONDENCE),
    "save_correspondence": FileKind("save", "Save correspondence", CORRESPONDENCE, ".npz"),
    "project": FileKind("open", "Open project", PROJECT),
    "save_project": FileKind("save", "Save project", PROJECT, ".dtvproj"),
    "screenshot": FileKind("save", "Save screenshot", "PNG (*.png)", ".png"),
}


def ask(parent, kind: str, folder: str):
    """Show the dialog of ``kind`` starting in ``folder``: a path, a list (open_many) or None."""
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
        path, _ = D.getSaveFileName(parent, k.title, folder, k.filter)
        if path and k.suffix and not Path(path).suffix:
            path += k.suffix
    return path or None
