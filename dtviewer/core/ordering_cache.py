"""Fill-reducing orderings computed once per sparsity pattern and kept on disk.

A sparse Cholesky factorization first orders the unknowns to keep its factor small.  METIS's
nested dissection gives a big mesh's system a smaller factor than AMD (0.77-0.87x the entries
from 175 k triangles on) and so faster solves, but its analysis costs 5-7x AMD's, which one
factorization does not repay.  The ordering depends only on the matrix's pattern, which is the
same every time one target is set up (the command line, the viewer's timeline, every batch
worker of every clip of one character), so it is computed once and kept here:

- **Key**: the SHA-256 of the pattern (the size, the lower triangle's column pointers and row
  indices, as little-endian int32 or int64), the ordering method and the versions of the
  libraries that compute it (scikit-sparse, CHOLMOD, METIS, AMD as loaded); a change of any of
  them is another file.  :func:`pattern_key`.
- **Where**: ``orderings/`` in :func:`dtviewer.core.cache_folder.root`: ``$DTVIEWER_CACHE`` (the
  variable the built-in demos' cache uses; a relative one or one starting with ``~`` resolved
  once, against the folder the process started in), else the platform's user cache folder
  (``$XDG_CACHE_HOME/dtviewer`` or ``~/.cache/dtviewer`` on Linux, ``~/Library/Caches/dtviewer``
  on macOS, ``%LOCALAPPDATA%\\dtviewer\\Cache`` on Windows).  On a cluster, point
  ``$DTVIEWER_CACHE`` at a shared folder and every worker uses the orderings any of them computed.  ``$DTVIEWER_ORDERING_CACHE=off`` (or ``0``, ``no``,
  ``false``) turns the cache off: the orderings are computed every time, nothing is read or written.
- **Files**: one ``<key>.npz`` (compressed, at most 4 bytes per unknown) holding the permutation
  and the key it was made for; written with :func:`dtviewer.core.atomic.atomic_save_npz` (a
  temporary file renamed into place), so a reader sees a complete file or none, and two processes that
  compute the same ordering at once (two batch workers) each rename a complete file over the
  other's.  Read with ``np.load(..., allow_pickle=False)``.
- **Bounded**: the folder's orderings take at most ``$DTVIEWER_ORDERING_CACHE_SIZE`` (bytes, or
  with a ``K``/``M``/``G``/``T`` suffix; default 1 G; ``0``: no bound).  Each kept file's use
  time is its modification time, which a read refreshes as it opens the file; after a file is
  written the least recently used are removed until the rest fit (:func:`evict`), never the one
  just written nor one used in the last :data:`EVICT_GRACE` seconds (10 minutes: over NFS, a
  file removed by another host breaks a read of it in progress).  A file used since the folder
  was looked at is passed over, and only files named as this cache names them are counted or
  removed.  On one machine removing a file another process is reading does not break its read
  (it holds the file open; POSIX keeps an open file's data), and one about to open it finds none
  and computes the ordering: the eviction, like the cache, only ever costs time.
- **Temporary files**: a writer killed mid-write (SIGKILL, the out-of-memory killer, a host that
  died) leaves its ``.<key>.npz.<writer>.part``.  After each write those of the folder are removed
  (:func:`remove_stale_parts`): this host's whose writer no longer runs at once, and any host's
  (or one that names no writer) last written more than :data:`PART_AGE` seconds ago (a day; a
  write takes seconds).  Another host's recent one is left: its pid means nothing here.
- **Trust**: a file is used only when it holds this key, a permutation of exactly ``n`` indices;
  anything else (corrupt, truncated, another pattern's, another format; not a regular file, such
  as a FIFO, whose read could wait forever; declaring more bytes than a permutation of ``n``
  indices takes, so a small file cannot unpack into gigabytes) is ignored with a logged
  warning, the ordering computed again and the file replaced.  A file that cannot be read or
  written (permissions, a full disk) is also a logged warning, never a failed factorization: the
  cache only ever saves time.  And whatever the cache holds, the factor is a factorization of
  the given matrix: a wrong ordering could cost fill, never accuracy.

:func:`ordering` is the one entry point (:class:`dtviewer.core.linalg.Factor` calls it).
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import stat
from pathlib import Path
from typing import Callable

import numpy as np

from . import cache_folder

log = logging.getLogger(__name__)

#: the variable naming the cache's root folder (shared with the built-in demos' cache)
ENV_ROOT = cache_folder.ENV_ROOT
#: the variable that turns the ordering cache off (``off``, ``0``, ``no``, ``false``)
ENV_SWITCH = "DTVIEWER_ORDERING_CACHE"
#: bump when the file's layout or the key's make-up changes
FORMAT = 1
#: the arrays a file holds
_NAMES = {"perm", "key"}
#: the variable bounding the size of the kept orderings (bytes, or K/M/G/T; 0: no bound)
ENV_SIZE = "DTVIEWER_ORDERING_CACHE_SIZE"
#: the bound without the variable: about 370 orderings of the 2.8 M-triangle camel's 1.4 M
#: unknowns (2.8 MB each), thousands of smaller targets'
DEFAULT_SIZE = 1 << 30
#: seconds since its last use in which a file is never evicted, whatever the bound: on a folder
#: shared over NFS a file another host removes breaks that host's read of it (ESTALE), and another
#: host's use reaches this one's view of the file's time late (attribute caching, up to a minute);
#: a read takes well under a second
EVICT_GRACE = 600.0
#: a kept ordering's file name: its key (SHA-256 hex) and ``.npz``
_FILE = re.compile(r"^[0-9a-f]{64}\.npz$")
#: the temporary file of one (:func:`dtviewer.core.atomic.atomic_write`'s, with or without its writer)
_PART = re.compile(r"^\.[0-9a-f]{64}\.npz\.[^/]+\.part$")
#: seconds after its last write from which a temporary file is removed whatever its host
PART_AGE = 86400.0


def enabled() -> bool:
    """Whether the cache is on (``$DTVIEWER_ORDERING_CACHE`` not ``off``/``0``/``no``/``false``)."""
    return os.environ.get(ENV_SWITCH, "").strip().lower() not in ("off", "0", "no", "false")


def size_limit() -> int:
    """The bound on the kept orderings' bytes: ``$DTVIEWER_ORDERING_CACHE_SIZE``, else
    :data:`DEFAULT_SIZE`; 0 for no bound.  A value that is not a size is a logged warning and the
    default."""
    from .memory import _parse_size

    text = os.environ.get(ENV_SIZE, "").strip()
    if not text:
        return DEFAULT_SIZE
    try:
        return _parse_size(text)
    except ValueError:
        log.warning("ordering cache: $%s=%r is not a size (e.g. 2G, 500M, or 0 for no bound); "
                    "keeping at most %d bytes", ENV_SIZE, text, DEFAULT_SIZE)
        return DEFAULT_SIZE


def user_cache_root() -> Path:
    """The platform's user cache folder for dtviewer (not created)."""
    return cache_folder.platform_root()


def folder() -> Path | None:
    """The folder the orderings are kept in (``orderings`` in :func:`cache_folder.root`:
    ``$DTVIEWER_CACHE`` resolved, or the user cache's), or None when the cache is off."""
    if not enabled():
        return None
    return cache_folder.root() / "orderings"


_versions: list[str] = []


#: the libraries that compute the orderings, by the start of their file names (``libamd.so.2.4.6``,
#: ``libmetis.so.5.1.0``): a name only holding one of them (Mesa's ``libdrm_amdgpu.so.1``, loaded
#: once a window draws) is not one of them
_SOLVER_LIBRARY = re.compile(r"lib(?:cholmod|metis|amd|camd|colamd|ccolamd|suitesparseconfig)(?:\.so|[-.]\d|\.dylib|\.dll)")


def solver_libraries(maps_lines) -> list[str]:
    """The file names, sorted, of the ordering's libraries among the mapped files of
    ``maps_lines`` (lines of ``/proc/self/maps``)."""
    names = {Path(line.split()[-1]).name for line in maps_lines if ".so" in line}
    return sorted(n for n in names if _SOLVER_LIBRARY.match(n))


def library_versions() -> str:
    """The versions of what computes the orderings, as loaded in this process: scikit-sparse's, and
    the file names of the CHOLMOD, METIS, AMD, CAMD and COLAMD libraries it loaded (they carry the
    full version, ``libcholmod.so.3.0.14``; where the process's mappings cannot be read, CHOLMOD's
    own version)."""
    if not _versions:
        parts = []
        try:
            from importlib.metadata import version

            parts.append(f"scikit-sparse {version('scikit-sparse')}")
        except Exception:  # noqa: BLE001 - no metadata: the rest still tells versions apart
            parts.append("scikit-sparse ?")
        try:
            import sksparse.cholmod  # noqa: F401 - its libraries loaded, to be named

            with open("/proc/self/maps") as fh:
                names = solver_libraries(fh)
            parts += names or [_cholmod_version()]
        except (OSError, ImportError):
            parts.append(_cholmod_version())
        _versions.append("; ".join(parts))
    return _versions[0]


def _cholmod_version() -> str:
    try:
        import ctypes
        import ctypes.util

        name = ctypes.util.find_library("cholmod")
        lib = ctypes.CDLL(name) if name else None
        v = (ctypes.c_int * 3)()
        lib.cholmod_version(v)
        return "cholmod {}.{}.{}".format(*v)
    except Exception:  # noqa: BLE001 - unknown: the key says so
        return "cholmod ?"


def _index_bytes(a: np.ndarray, wide: bool) -> memoryview:
    return memoryview(np.ascontiguousarray(a, "<i8" if wide else "<i4")).cast("B")


def pattern_key(L, method: str) -> str:
    """The key of the ordering ``method`` of the symmetric matrix whose lower triangle is ``L``
    (CSC, canonical: sorted row indices, no duplicates): SHA-256 hex of the format, the method,
    :func:`library_versions`, the size and the pattern's arrays (the values are not read)."""
    n = L.shape[0]
    wide = max(n, L.nnz) >= 2**31
    h = hashlib.sha256()
    h.update(f"dtviewer ordering {FORMAT}\0{method}\0{library_versions()}\0{n}\0{L.nnz}\0".encode())
    h.update(_index_bytes(L.indptr, wide))
    h.update(_index_bytes(L.indices, wide))
    return h.hexdigest()


def path_for(key: str, where: Path | None = None) -> Path | None:
    """The file of ``key`` in ``where`` (default :func:`folder`); None when the cache is off."""
    where = folder() if where is None else where
    return None if where is None else where / f"{key}.npz"


def kept(path: Path | None) -> bool:
    """Whether a regular file is at ``path`` (a kept ordering's file; its contents are not
    checked); False, never an error, for none, the cache off (None), or a path that cannot be
    looked at (a folder without search permission on the way, a name too long)."""
    if path is None:
        return False
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def read(path: Path, key: str, n: int) -> np.ndarray | None:
    """The permutation kept in ``path`` for ``key``, a permutation of ``range(n)`` (int64); None
    when there is no file, and None with a logged warning when the file is not such a one
    (unreadable, corrupt, truncated, another key's or length, not a permutation)."""
    try:
        fh = _open_regular(path)
    except (FileNotFoundError, NotADirectoryError):        # none kept (or no folder for one)
        return None
    except _NotRegular as exc:
        return _ignored(path, f"it is not a regular file ({exc})")
    except Exception as exc:  # noqa: BLE001 - any damage: recomputed, never trusted
        return _ignored(path, f"it cannot be read ({type(exc).__name__}: {exc})")
    _used(path)        # before the read: an evictor elsewhere sees the file in use
    # a permutation of n indices takes at most 8 n bytes (int64), the key a few hundred: a file or
    # member declaring more is not one of this cache's, and is not decompressed into memory
    limit = 8 * n + _SLACK
    try:
        with fh:
            size = os.fstat(fh.fileno()).st_size
            if size > limit:
                return _ignored(path, f"it holds {size:,} bytes, more than an ordering of {n:,} unknowns")
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                return _ignored(path, "it is not an .npz archive")
            with z:
                names = set(z.files)
                if names != _NAMES:
                    return _ignored(path, f"it holds {sorted(names)}, not {sorted(_NAMES)}")
                declared = sum(info.file_size for info in z.zip.infolist())
                if declared > limit:
                    return _ignored(path, f"its arrays take {declared:,} bytes, more than an ordering of "
                                          f"{n:,} unknowns")
                stored = z["key"]
                perm = z["perm"]
    except Exception as exc:  # noqa: BLE001 - any damage: recomputed, never trusted
        return _ignored(path, f"it cannot be read ({type(exc).__name__}: {exc})")
    if stored.shape != () or str(stored) != key:
        return _ignored(path, "it was written for another matrix or library (its key differs)")
    if perm.ndim != 1 or perm.dtype.kind not in "iu":
        return _ignored(path, f"its permutation is {perm.dtype} of shape {perm.shape}")
    if len(perm) != n:
        return _ignored(path, f"its permutation has {len(perm):,} entries, the matrix {n:,} unknowns")
    perm = perm.astype(np.int64)
    if n and (perm.min() < 0 or perm.max() >= n):
        return _ignored(path, "its permutation has indices out of range")
    seen = np.zeros(n, bool)
    seen[perm] = True
    if not seen.all():
        return _ignored(path, "its permutation repeats indices")
    return perm


def _used(path: Path) -> None:
    """Set ``path``'s modification time, its use time for :func:`evict`, to now (where it can be
    set: a file of another user's in a shared folder may not let us, and then keeps its own)."""
    try:
        os.utime(path)
    except OSError:
        pass


def evict(where: Path, keep: Path | None = None, limit: int | None = None,
          grace: float | None = None) -> list[Path]:
    """Remove the least recently used orderings in ``where`` (oldest modification time first) until
    the others take at most ``limit`` bytes (default :func:`size_limit`; 0: none removed), never
    ``keep`` (the file just written) nor a file used in the last ``grace`` seconds (default
    :data:`EVICT_GRACE`).  Only regular files named ``<key>.npz`` are counted or removed; one whose
    modification time changed since the folder was listed (read or written again meanwhile by
    another process) is passed over, one already gone counts as removed.  Returns the files
    removed; errors are passed over (the cache only ever saves time)."""
    import time

    limit = size_limit() if limit is None else limit
    if not limit:
        return []
    recent = time.time_ns() - int(1e9 * (EVICT_GRACE if grace is None else grace))
    files = []
    try:
        with os.scandir(where) as entries:
            for e in entries:
                if not _FILE.match(e.name):
                    continue
                try:
                    st = e.stat(follow_symlinks=False)
                except OSError:
                    continue
                if stat.S_ISREG(st.st_mode):
                    files.append((st.st_mtime_ns, e.name, st.st_size))
    except OSError:
        return []
    total = sum(size for _, _, size in files)
    removed = []
    for mtime, name, size in sorted(files):
        if total <= limit:
            break
        if mtime > recent or (keep is not None and name == keep.name):
            continue
        p = where / name
        try:
            if os.lstat(p).st_mtime_ns != mtime:       # used since it was listed: the newest now
                continue
            p.unlink()
        except FileNotFoundError:                      # another process removed it
            total -= size
            continue
        except OSError:
            continue
        total -= size
        removed.append(p)
    if removed:
        log.info("ordering cache: removed %d least recently used file(s) from %s to keep it within %d "
                 "bytes", len(removed), where, limit)
    return removed


#: bytes an ordering's file holds beyond its permutation's (the .npy headers, the key, the zip's
#: directory: about 700 in all)
_SLACK = 1 << 16


class _NotRegular(Exception):
    pass


def _open_regular(path: Path):
    """``path`` opened for reading in binary, when it is a regular file (a FIFO, a device or a
    socket put where a file is kept is never read: reading one could wait forever or without end);
    :class:`_NotRegular` else, OSError as ``open``."""
    import stat

    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
                 | getattr(os, "O_BINARY", 0))
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise _NotRegular("a FIFO" if stat.S_ISFIFO(mode) else "a device, socket or folder")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        fh = os.fdopen(fd, "rb")
        fd = None
        return fh
    finally:
        if fd is not None:
            os.close(fd)


def _ignored(path: Path, why: str) -> None:
    log.warning("ordering cache: ignoring %s: %s; computing the ordering again and replacing the file",
                path, why)
    return None


def write(path: Path, key: str, perm: np.ndarray) -> bool:
    """Keep ``perm`` for ``key`` in ``path`` (atomically: a temporary file renamed over it); False
    with a logged warning when it cannot be written (the ordering is then just not kept)."""
    from .atomic import atomic_save_npz
    from .errors import DtviewerError

    n = len(perm)
    stored = np.ascontiguousarray(perm, "<i4" if n < 2**31 else "<i8")
    try:
        atomic_save_npz(path, perm=stored, key=np.array(key))
    except (OSError, DtviewerError) as exc:
        log.warning("ordering cache: could not keep the ordering in %s (%s); it is computed again "
                    "next time", path, exc)
        return False
    return True


def remove_stale_parts(where: Path, age: float | None = None) -> list[Path]:
    """Remove the temporary files of killed writers in ``where``: this host's whose writer no
    longer runs, and any (another host's, or one whose name records no writer) last written more
    than ``age`` seconds ago (default :data:`PART_AGE`).  Only regular files named as this cache's
    temporary files are looked at.  Returns the files removed; errors are passed over."""
    import time

    from .atomic import host_tag, part_writer, writer_runs

    old = time.time() - (PART_AGE if age is None else age)
    here = host_tag()
    removed = []
    try:
        with os.scandir(where) as entries:
            parts = [e for e in entries if _PART.match(e.name)]
    except OSError:
        return []
    for e in parts:
        try:
            st = e.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISREG(st.st_mode):
            continue
        stale = st.st_mtime < old
        writer = part_writer(e.name)
        if not stale and writer is not None and _FILE.match(writer[0]):
            _, pid, start = writer
            host = start.partition("h")[2]
            stale = bool(host) and "h" + host == here and not writer_runs(pid, start)
        if stale:
            try:
                os.unlink(e.path)
            except OSError:
                continue
            removed.append(Path(e.path))
    if removed:
        log.info("ordering cache: removed %d temporary file(s) of killed writers from %s", len(removed), where)
    return removed


def ordering(L, method: str, compute: Callable[[], np.ndarray], *, use_cache: bool = True
             ) -> tuple[np.ndarray, str]:
    """The fill-reducing permutation ``p (n,)`` (int64) of ``method`` for the symmetric matrix whose
    lower triangle is ``L`` (CSC, canonical), and how it was got: ``"read"`` (from the cache),
    ``"computed"`` (by ``compute()``, then kept) or ``"uncached"`` (computed; the cache off or
    ``use_cache`` False).  ``compute()`` returns the permutation."""
    where = folder() if use_cache else None
    if where is None:
        return np.asarray(compute(), np.int64), "uncached"
    key = pattern_key(L, method)
    path = path_for(key, where)
    perm = read(path, key, L.shape[0])
    if perm is not None:
        return perm, "read"
    perm = np.asarray(compute(), np.int64)
    if write(path, key, perm):
        evict(where, keep=path)
        remove_stale_parts(where)
    return perm, "computed"
