"""Session autosave (crash recovery) and the recent-files list (Qt-free).

Both live in the per-user state folder: ``$DTVIEWER_STATE_DIR``, else
``$XDG_STATE_HOME/dtviewer``, else ``~/.local/state/dtviewer``.

The autosave holds the whole session's inputs -- the mesh and pose files, the SHA-256 content hash
of each mesh, the markers, the pins, the view settings and the project path (with the digest of the
project file as the window read or saved it) -- and is rewritten atomically shortly after an edit,
only while there are unsaved changes: an untouched session (a demo just opened, a project just
loaded) writes none.  It is removed on a clean save or close.
Each session writes its own file, ``session-autosave-<start time>-<pid>-<n>.json``, recording the
process that writes it: a session's saves and clean exit delete only that file, never another
window's.  At start-up the autosaves of sessions that did not close cleanly (their file is still
there and their process is gone; older versions' ``session-autosave.json`` and
``session-autosave-held-*.json`` too) are offered, the newest first: :mod:`dtviewer.app.session`
works out what can be recovered (the whole session, or only the markers and pins onto the very
meshes they were made for) and the window asks.  One that is not restored (a file missing or
changed, a failed restore, no offer) stays, offered again at the next start, and is removed only
once restored or discarded by the user (:meth:`Autosave.discard`); a running window's autosave is
never offered to another.  ``--screenshot`` runs use neither file (:class:`Autosave` and :class:`RecentFiles`
with ``enabled=False``).
"""

from __future__ import annotations

import itertools
import json
import os
import time
from pathlib import Path

from dtviewer.core.atomic import OutputError, atomic_write_json
from dtviewer.core.errors import state_dir

from .project import settings_record
from .state import AppState, Marker, mesh_fingerprint

AUTOSAVE_FORMAT = "dtviewer-autosave"
AUTOSAVE_VERSION = 2
MAX_RECENT = 10


def _path(p) -> str | None:
    return str(Path(p).absolute()) if p else None


def _started(pid: int) -> str | None:
    """When process ``pid`` started (Linux: its start tick), None when unknown; with the pid it
    tells the writer of an autosave from a later process given the same pid."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _running(pid, started) -> bool:
    """Whether another process ``pid`` (started at ``started``) is still running."""
    if not isinstance(pid, int) or pid == os.getpid() or pid <= 0:
        return False            # this process's own earlier window is not running any more for us
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:             # e.g. another user's process: it exists
        pass
    return started is None or _started(pid) in (None, started)


_count = itertools.count()


def _project_digest(state: AppState) -> str | None:
    """The digest of the project file as this window opened or last saved it (its stamp's), None
    when unknown: a recovered session's Save over a project saved since by another asks first."""
    stamp, path = state.project_stamp, state.project_path
    if stamp is None or path is None or not stamp.files or os.path.abspath(stamp.name) != os.path.abspath(path):
        return None
    return stamp.files[0].digest


def results_record(state: AppState) -> dict:
    """The correspondence and the rig the session shows, as an autosave keeps them: by their files
    (``{"path": file or None}``: one solved or built here and never saved has none, and is not
    restored), the rig with its solve settings and, for a rig built here, what it was built for
    (as a project's ``"rig"`` entry).  A restore reads them back (:func:`dtviewer.app.session.recovery_plan_iter`):
    without them a recovered project's Save wrote it without its correspondence and its rig."""
    from .state import TransferSettings

    def on_disk(path) -> str | None:
        return _path(path) if path is not None and Path(path).exists() else None

    res = state.shown("correspondence")
    corr = {"path": on_disk(res.path)} if res is not None else None
    rig = None
    if state.rig is not None:
        origin = dict(state.rig_origin or {})
        rig = {"path": on_disk(origin.get("path")), "built_from": _path(origin.get("built_from")),
               "settings": state.rig_settings.to_dict(),
               **(TransferSettings.build_record(origin) if origin.get("built_from") else {})}
    return {"correspondence": corr, "rig": rig}


class Autosave:
    """The autosave file of the session (see the module docstring)."""

    def __init__(self, folder: Path | None = None, enabled: bool = True) -> None:
        self.enabled = enabled
        self.folder = Path(folder) if folder is not None else state_dir()
        self._pid = os.getpid()
        self._started = _started(self._pid)
        # this session's own file: no other session writes, overwrites or deletes it
        self.path = self.folder / f"session-autosave-{time.time_ns():020d}-{self._pid}-{next(_count)}.json"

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
                "pid": self._pid, "started": self._started,
                "source": _path(source_file), "source_pose": origin[0] if origin is not None else None,
                "target": _path(state.target.path) if state.target is not None else None,
                "poses": [str(p) for p in state.pose_specs],
                "source_hash": mesh_fingerprint(state.source), "target_hash": mesh_fingerprint(state.target),
                "n_source": state.source.n_vertices if state.source is not None else None,
                "n_target": state.target.n_vertices if state.target is not None else None,
                "project": _path(state.project_path), "project_digest": _project_digest(state),
                "markers": [{"id": m.id, "source": m.source, "target": m.target, "name": m.name}
                            for m in state.markers],
                "pins": [p.to_dict() for p in state.pins],
                **settings_record(state),        # the transfer and solve settings, as a project keeps them
                **results_record(state),         # the correspondence and the rig shown, by their files
                "view": {k: v for k, v in state.view.to_dict().items() if k != "cameras"}}
        try:
            atomic_write_json(self.path, data)
        except (OSError, OutputError):
            return None  # autosave must never get in the way
        return self.path

    def _others(self) -> list[tuple[float, Path, dict]]:
        """The autosaves of sessions that did not close cleanly (not this one's, not a running
        window's), newest first, as (time, file, record)."""
        found = []
        for path in self.folder.glob("session-autosave*.json"):
            if path == self.path:
                continue
            data = self._read(path)
            if data is not None and not _running(data.get("pid"), data.get("started")):
                t = data.get("time")
                found.append((float(t) if isinstance(t, (int, float)) else 0.0, path, data))
        return sorted(found, key=lambda x: (x[0], x[1].name), reverse=True)

    def held(self) -> list[Path]:
        """The autosaves on offer: other sessions' that did not close cleanly, newest first."""
        return [path for _, path, _ in self._others()]

    def read(self) -> dict | None:
        """The record to offer: this session's autosave, else the newest of the sessions that did
        not close cleanly (``markers`` as :class:`Marker` list, ``file`` the file it was read from),
        or None."""
        if not self.enabled:
            return None
        data = self._read(self.path)
        if data is not None:
            data["file"] = str(self.path)
            return data
        for _, path, data in self._others():
            data["file"] = str(path)
            return data
        return None

    def hold(self, record: dict) -> Path:
        """Keep ``record``'s work for a later session (its files are missing now): it stays in its
        file, which no other session deletes. Returns that file."""
        return Path(record.get("file") or "")

    def adopt(self, record: dict, state: AppState) -> None:
        """``record``'s work was restored into ``state``: it is in this session's autosave now."""
        if not self.enabled or Path(record.get("file") or "") == self.path:
            return
        self.write(state)          # the restored work is autosaved before its old file goes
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
        """Remove this session's autosave (saved, or a clean exit); another session's stays."""
        if not self.enabled:
            return
        try:
            self.path.unlink()
        except OSError:
            pass


class RecentFiles:
    """Most recently opened files, newest first, stored as JSON in the state folder, each with the
    role it was opened as (``source``, ``target``, ``poses``, ``markers``, ``project``; None for an
    entry of an older version, which stored paths only), so File > Open recent opens it as that."""

    ROLES = ("source", "target", "poses", "markers", "project")

    def __init__(self, folder: Path | None = None, enabled: bool = True) -> None:
        self.enabled = enabled
        self.path = (Path(folder) if folder is not None else state_dir()) / "recent.json"

    def entries(self) -> list[tuple[str, str | None]]:
        """``(path, role)`` of each recent file, newest first."""
        if not self.enabled:
            return []
        try:
            items = json.loads(self.path.read_text(encoding="utf-8"))
            out = []
            for x in items:
                if isinstance(x, str):
                    out.append((x, None))
                elif isinstance(x, dict) and isinstance(x.get("path"), str):
                    out.append((x["path"], x.get("role") if x.get("role") in self.ROLES else None))
            return out[:MAX_RECENT]
        except (OSError, ValueError, TypeError):
            return []

    def list(self) -> list[str]:
        return [p for p, _ in self.entries()]

    def add(self, path, role: str | None = None) -> list[str]:
        """Put ``path`` first, opened as ``role``."""
        if not self.enabled:
            return []
        p = str(Path(path).absolute())
        items = [(p, role)] + [(x, r) for x, r in self.entries() if x != p]
        items = items[:MAX_RECENT]
        try:
            atomic_write_json(self.path, [{"path": x, "role": r} for x, r in items], indent=0)
        except (OSError, OutputError):
            pass
        return [x for x, _ in items]
