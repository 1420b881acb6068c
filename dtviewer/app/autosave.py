"""Session autosave (crash recovery) and the recent-files list (Qt-free).

Both live in the per-user state folder: ``$DTVIEWER_STATE_DIR``, else
``$XDG_STATE_HOME/dtviewer``, else ``~/.local/state/dtviewer``.

The autosave holds the whole session's inputs -- the mesh and pose files, the SHA-256 content hash
of each mesh, the markers, the pins, the view settings and the project path -- and is rewritten
atomically shortly after an edit, only while there are unsaved changes: an untouched session (a
demo just opened, a project just loaded) writes none.  It is removed on a clean save or close.
When it is still there at start-up, :mod:`dtviewer.app.session` works out what can be recovered
(the whole session, or only the markers and pins onto the very meshes they were made for) and the
window asks.  ``--screenshot`` runs use neither file (:class:`Autosave` and :class:`RecentFiles`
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
        try:
            atomic_write_json(self.path, data)
        except (OSError, OutputError):
            return None  # autosave must never get in the way
        return self.path

    def read(self) -> dict | None:
        """The saved record (``markers`` as :class:`Marker` list), or None if absent/unreadable."""
        if not self.enabled:
            return None
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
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
        if not self.enabled:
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
