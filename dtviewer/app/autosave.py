"""Session autosave (crash recovery) and the recent-files list (Qt-free).

Both live in the per-user state folder: ``$DTVIEWER_STATE_DIR``, else
``$XDG_STATE_HOME/dtviewer``, else ``~/.local/state/dtviewer``.

The autosave holds the whole session's inputs -- the mesh and pose files, the SHA-256 content hash
of each mesh, the markers, the pins, the view settings and the project path -- and is rewritten
atomically shortly after an edit, only while there are unsaved changes: an untouched session (a
demo just opened, a project just loaded) writes none.  It is removed on a clean save or close.
When it is still there at start-up, :mod:`dtviewer.app.session` works out what can be recovered
(the whole session, or only the markers and pins onto the very meshes they were made for) and the
window asks.  An :class:`Autosave` deletes or overwrites only the file it wrote itself, or one
whose work the user restored (:meth:`Autosave.adopt`): a previous session's autosave that was not
restored (a file missing or changed, a failed restore, no offer) is *held* at this session's first
autosave (renamed ``session-autosave-held-<time>.json``), never removed by this session's saves or
clean exit, offered again at the next start, and removed only once restored or discarded by the
user (:meth:`Autosave.discard`).  ``--screenshot`` runs use neither file (:class:`Autosave` and :class:`RecentFiles`
with ``enabled=False``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from dtviewer.core.atomic import OutputError, atomic_write_json
from dtviewer.core.errors import state_dir

from .state import AppState, Marker, mesh_fingerprint

AUTOSAVE_FORMAT = "dtviewer-autosave"
AUTOSAVE_VERSION = 2
MAX_RECENT = 10


def _path(p) -> str | None:
    return str(Path(p).absolute()) if p else None


class Autosave:
    """The autosave file of the session (see the module docstring)."""

    def __init__(self, folder: Path | None = None, enabled: bool = True) -> None:
        self.enabled = enabled
        self.folder = Path(folder) if folder is not None else state_dir()
        self.path = self.folder / "session-autosave.json"
        self._mine = False      # the file at self.path holds this session's work (written or adopted)

    def write(self, state: AppState) -> Path | None:
        """Save ``state``'s inputs; removes the file when there is nothing unsaved to recover."""
        if not self.enabled:
            return None
        if not state.dirty or (not state.markers and not len(state.pins)):
            self.clear()
            return None
        origin = state.source_origin
        source_file = origin[1] if origin is not None else (state.source.path if state.source is not None else None)
        data = {"format": AUTOSAVE_FORMAT, "version": AUTOSAVE_VERSION, "time": time.time(),
                "source": _path(source_file), "source_pose": origin[0] if origin is not None else None,
                "target": _path(state.target.path) if state.target is not None else None,
                "poses": [str(p) for p in state.pose_specs],
                "source_hash": mesh_fingerprint(state.source), "target_hash": mesh_fingerprint(state.target),
                "n_source": state.source.n_vertices if state.source is not None else None,
                "n_target": state.target.n_vertices if state.target is not None else None,
                "project": _path(state.project_path),
                "markers": [{"id": m.id, "source": m.source, "target": m.target, "name": m.name}
                            for m in state.markers],
                "pins": [p.to_dict() for p in state.pins],
                "transfer": state.transfer_settings.to_dict(),
                "view": {k: v for k, v in state.view.to_dict().items() if k != "cameras"}}
        if not self._mine:
            self._hold_previous()
        try:
            atomic_write_json(self.path, data)
        except (OSError, OutputError):
            return None  # autosave must never get in the way
        self._mine = True
        return self.path

    def held(self) -> list[Path]:
        """The held autosaves (see the module docstring), newest first."""
        return sorted(self.folder.glob("session-autosave-held-*.json"), reverse=True)

    def read(self) -> dict | None:
        """The record to offer: the session's autosave, else the newest held one (``markers`` as
        :class:`Marker` list, ``file`` the file it was read from), or None if absent/unreadable."""
        if not self.enabled:
            return None
        for path in [self.path] + self.held():
            data = self._read(path)
            if data is not None:
                data["file"] = str(path)
                return data
        return None

    def _hold_previous(self) -> Path | None:
        """A previous session's autosave, not restored: out of this session's way, kept. Returns
        the held file, None when there was none (or it could not be moved)."""
        if self.path.exists():
            held = self.folder / f"session-autosave-held-{time.time_ns():020d}.json"
            try:
                self.path.replace(held)
            except OSError:
                return None
            return held
        return None

    def hold(self, record: dict) -> Path:
        """Keep ``record``'s work for a later session (its files are missing now): a previous
        session's autosave is held now (``record["file"]`` follows it). Returns the file it is in."""
        path = Path(record.get("file") or "")
        if self.enabled and path == self.path and not self._mine:
            held = self._hold_previous()
            if held is not None:
                record["file"] = str(held)
                return held
        return path

    def adopt(self, record: dict, state: AppState) -> None:
        """``record``'s work was restored into ``state``: its file is this session's autosave now."""
        if not self.enabled:
            return
        if Path(record.get("file") or "") == self.path:
            self._mine = True
        else:
            self.write(state)          # the restored work is autosaved before its held file goes
            self.discard(record)

    def discard(self, record: dict) -> None:
        """Remove ``record``'s file: the user chose not to restore it."""
        path = Path(record.get("file") or "")
        if not self.enabled or path.parent != self.folder:
            return
        try:
            path.unlink()
        except OSError:
            pass

    def _read(self, path: Path) -> dict | None:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if data.get("format") != AUTOSAVE_FORMAT or data.get("version") != AUTOSAVE_VERSION:
                return None
            data["markers"] = [Marker(int(m["id"]), int(m["source"]), int(m["target"]),
                                      str(m.get("name", ""))) for m in data["markers"]]
            data["pins"] = [dict(p) for p in data.get("pins") or []]
            data["poses"] = [str(p) for p in data.get("poses") or []]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None
        return data if data["markers"] or data["pins"] else None

    def clear(self) -> None:
        """Remove this session's autosave (saved, or a clean exit); a previous session's autosave
        that was not restored stays."""
        if not self.enabled or not self._mine:
            return
        try:
            self.path.unlink()
        except OSError:
            pass


class RecentFiles:
    """Most recently opened files, newest first, stored as JSON in the state folder."""

    def __init__(self, folder: Path | None = None, enabled: bool = True) -> None:
        self.enabled = enabled
        self.path = (Path(folder) if folder is not None else state_dir()) / "recent.json"

    def list(self) -> list[str]:
        if not self.enabled:
            return []
        try:
            items = json.loads(self.path.read_text(encoding="utf-8"))
            return [str(x) for x in items if isinstance(x, str)][:MAX_RECENT]
        except (OSError, ValueError, TypeError):
            return []

    def add(self, path) -> list[str]:
        if not self.enabled:
            return []
        p = str(Path(path).absolute())
        items = [p] + [x for x in self.list() if x != p]
        items = items[:MAX_RECENT]
        try:
            atomic_write_json(self.path, items, indent=0)
        except (OSError, OutputError):
            pass
        return items
