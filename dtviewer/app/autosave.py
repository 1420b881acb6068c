"""Marker autosave (crash recovery) and the recent-files list.

Both live in the per-user state folder: ``$DTVIEWER_STATE_DIR``, else
``$XDG_STATE_HOME/dtviewer``, else ``~/.local/state/dtviewer``.  The
autosave file is rewritten atomically after marker edits and removed on a
clean save or close; when it is still there at start-up the window offers to
recover it.  Qt-free.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from dtviewer.core.atomic import atomic_write

from .state import AppState, Marker

AUTOSAVE_FORMAT = "dtviewer-autosave"
MAX_RECENT = 10


def state_dir() -> Path:
    env = os.environ.get("DTVIEWER_STATE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_STATE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".local" / "state") / "dtviewer"


class Autosave:
    """The autosave file of the markers and the mesh paths they belong to."""

    def __init__(self, folder: Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else state_dir()
        self.path = self.folder / "markers-autosave.json"

    def write(self, state: AppState) -> Path | None:
        """Save ``state``'s markers (and mesh/project paths); removes the file when there are none."""
        if not state.markers:
            self.clear()
            return None
        data = {"format": AUTOSAVE_FORMAT, "version": 1, "time": time.time(),
                "source": str(state.source.path) if state.source is not None and state.source.path else None,
                "target": str(state.target.path) if state.target is not None and state.target.path else None,
                "n_source": state.source.n_vertices if state.source is not None else None,
                "n_target": state.target.n_vertices if state.target is not None else None,
                "project": str(state.project_path) if state.project_path else None,
                "markers": [{"id": m.id, "source": m.source, "target": m.target, "name": m.name}
                            for m in state.markers]}
        try:
            with atomic_write(self.path) as fh:
                json.dump(data, fh)
        except OSError:
            return None  # autosave must never get in the way
        return self.path

    def read(self) -> dict | None:
        """The saved record (with ``markers`` as :class:`Marker` list), or None if absent/unreadable."""
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            if data.get("format") != AUTOSAVE_FORMAT:
                return None
            data["markers"] = [Marker(int(m["id"]), int(m["source"]), int(m["target"]),
                                      str(m.get("name", ""))) for m in data["markers"]]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None
        return data if data["markers"] else None

    def clear(self) -> None:
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
        except OSError:
            pass


class RecentFiles:
    """Most recently opened files, newest first, stored as JSON in the state folder."""

    def __init__(self, folder: Path | None = None) -> None:
        self.path = (Path(folder) if folder is not None else state_dir()) / "recent.json"

    def list(self) -> list[str]:
        try:
            items = json.loads(self.path.read_text(encoding="utf-8"))
            return [str(x) for x in items if isinstance(x, str)][:MAX_RECENT]
        except (OSError, ValueError, TypeError):
            return []

    def add(self, path) -> list[str]:
        p = str(Path(path).absolute())
        items = [p] + [x for x in self.list() if x != p]
        items = items[:MAX_RECENT]
        try:
            with atomic_write(self.path) as fh:
                json.dump(items, fh, indent=0)
        except OSError:
            pass
        return items
