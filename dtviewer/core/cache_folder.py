"""dtviewer's user cache folder, the one place ``$DTVIEWER_CACHE`` is read.

The kept fill-reducing orderings (:mod:`dtviewer.core.ordering_cache`, ``<root>/orderings/``) and
the built-in demos generated for an installed copy (:mod:`dtviewer.demos`, ``<root>/demo/``) live
under :func:`root`: ``$DTVIEWER_CACHE`` when set, else the platform's user cache folder
(``$XDG_CACHE_HOME/dtviewer`` or ``~/.cache/dtviewer`` on Linux, ``~/Library/Caches/dtviewer`` on
macOS, ``%LOCALAPPDATA%\\dtviewer\\Cache`` on Windows).

``$DTVIEWER_CACHE`` may be relative or start with ``~``: it is resolved once, the same way for
every reader, with ``~`` expanded and a relative path taken against the folder the process
started in (the working directory when this module was imported), never the working directory
of the moment.  The resolved, absolute path is then put back into the environment (:func:`root`
does, and the command line calls it first), so the processes started from here
(a batch's workers, the viewer's solver process, a factorization process) read the same folder
whatever their own working directory.  A relative ``$XDG_CACHE_HOME`` is ignored, as its
specification says.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: the variable naming the cache's root folder
ENV_ROOT = "DTVIEWER_CACHE"


def _cwd() -> str | None:
    try:
        return os.getcwd()
    except OSError:              # the working directory was removed
        return None


#: the folder the process started in (its working directory when this module was imported)
START_DIR: str | None = _cwd()

#: ``$DTVIEWER_CACHE`` as set -> the folder it resolved to (each value resolved once)
_resolved: dict[str, Path] = {}


def platform_root() -> Path:
    """The platform's user cache folder for dtviewer (not created)."""
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "dtviewer"
    if os.name == "nt":
        base = os.environ.get("LOCALAPPDATA")
        return (Path(base) if base else Path.home() / "AppData" / "Local") / "dtviewer" / "Cache"
    xdg = os.environ.get("XDG_CACHE_HOME")
    xdg_path = Path(xdg).expanduser() if xdg else None
    if xdg_path is None or not xdg_path.is_absolute():
        xdg_path = Path.home() / ".cache"
    return xdg_path / "dtviewer"


def resolve(value: str, start: str | os.PathLike | None = None) -> Path:
    """``value`` (a ``$DTVIEWER_CACHE``) as an absolute folder: ``~`` expanded, a relative path
    taken against ``start`` (default :data:`START_DIR`; where no folder is known, the working
    directory's; kept relative only when none can be had)."""
    p = Path(value).expanduser()
    if p.is_absolute():
        return p
    base = start if start is not None else (START_DIR or _cwd())
    return Path(base) / p if base is not None else p


def root() -> Path:
    """The cache's root folder (not created): ``$DTVIEWER_CACHE`` resolved (:func:`resolve`, once
    per value), else :func:`platform_root`.  A ``$DTVIEWER_CACHE`` that was relative or began with
    ``~`` is replaced in the environment by the absolute folder it names, so the processes started
    from this one, in any working directory, read the same folder."""
    value = os.environ.get(ENV_ROOT)
    if not value:
        return platform_root()
    got = _resolved.get(value)
    if got is None:
        got = _resolved[value] = resolve(value)
        _resolved.setdefault(str(got), got)
    if value != str(got) and got.is_absolute():
        os.environ[ENV_ROOT] = str(got)
    return got
