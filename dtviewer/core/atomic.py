"""Atomic outputs: single files, whole output folders, exclusive locks, storable values.

- :func:`atomic_write` writes one file: a temporary file in the same folder,
  then a rename.  A reader never sees a half-written file under the final
  name: either the old content, or the complete new one.  A failure (disk
  full, permission denied) is an :class:`OutputError` naming the final file and
  the fix, never the hidden temporary name; the temporary file is removed
  (also on Ctrl-C and SIGTERM, which the command line turns into an
  exception).  The temporary file's name records its writer
  (``.<name>.<pid>-<start>-<random>.part``, :func:`part_writer`): one that a
  killed process left (SIGKILL, the out-of-memory killer, a crash) is removed by
  the next write of the same file, and a live writer's never is.
- :class:`StagedOutput` writes a set of files into a folder as one unit: the
  files go to a hidden staging folder inside it and are moved into place only
  when all of them are written; the previous manifest is removed before the
  first file moves and the new one is moved in last.  So a folder with a
  manifest is always one complete, consistent export, whatever happens: a
  kill, a failure, a ``--force`` rerun.  Leftovers of killed runs (staging
  folders, ``.part`` files of the planned names) are removed by the next run.
- :class:`OutputLock` is an exclusive lock on an output (a folder or a file),
  held from the existence check to the last rename: a second writer is refused
  at once with a message saying who holds it.
- :func:`check_storable` refuses NaN, inf and values that overflow float32
  before anything is written; :func:`json_text` (and :func:`atomic_write_json`)
  is the one way data becomes JSON for a file or the standard output, and
  refuses NaN and inf the same way (JSON cannot hold them: every reader,
  dtviewer's included, rejects the file).
- :class:`StagedFiles` writes a few files in any folders as one unit: all to
  temporary files first, then renamed into place (a project and its derived files).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import time
from pathlib import Path
from typing import IO, Iterable, Iterator

from .errors import DtviewerError, os_error_message, uninterruptible

try:  # POSIX; without it (Windows) outputs are not locked
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

#: the largest finite float32 (OBJ, PLY, GLB store float32 coordinates)
FLOAT32_MAX = 3.4028234663852886e38
#: prefix of the staging folder inside an output folder
STAGING_PREFIX = ".dtviewer-staging-"
#: the lock file of an output folder (inside it); a file output's is ``.<name>.lock`` beside it
FOLDER_LOCK = ".dtviewer.lock"


class OutputError(DtviewerError):
    """An output cannot be written; the message names the file and the fix."""

    def __init__(self, message: str, errno: int | None = None) -> None:
        super().__init__(message)
        self.errno = errno


class OutputBusy(OutputError):
    """Another dtviewer process is writing the same output."""


def _as_output_error(exc: OSError, path) -> OutputError:
    return OutputError(os_error_message(exc, path), exc.errno)


# ---------------------------------------------------------------------------
# one file

#: :func:`atomic_write`'s temporary file: ``.<name>.<pid>-<start>-<random>.part`` (the writer's pid
#: and start time, :func:`process_start`, empty where there is no /proc, followed by its
#: :func:`host_tag`; names without the tag, of an earlier dtviewer, are judged on this host)
_PART_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)-(?P<start>\d*(?:h[0-9a-f]{8})?)-[^.]+\.part$")


def process_start(pid: int) -> str:
    """The process's start time (clock ticks since boot, from /proc; "" where there is no /proc):
    with the pid, it tells a process from a later one that got the same pid."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[19].decode()
    except (OSError, IndexError):
        return ""


def _host_name() -> str:
    """This machine's name, as an output's lock records its holder (a folder on a filesystem
    shared by several hosts: the pid alone names no process on the reader's machine)."""
    import socket

    return socket.gethostname() or "unknown host"


def host_tag() -> str:
    """``h`` and 8 hex digits of this machine's name: a temporary file's writer is judged on the
    machine that wrote it only (a folder shared by a cluster's hosts holds other hosts' writes)."""
    import hashlib

    return "h" + hashlib.blake2b(_host_name().encode("utf-8", "replace"), digest_size=4).hexdigest()


def writer_runs(pid: int, start: str) -> bool:
    """Whether process ``pid`` that started at ``start`` (see :func:`process_start`; a temporary
    file's name adds the writer's :func:`host_tag`) still runs.  A writer on another host is taken
    to run: its pid says nothing here, and removing its temporary file would fail its write."""
    ticks, _, host = start.partition("h")
    if host and "h" + host != host_tag():
        return True
    start = ticks
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:              # another user's process: it runs
        return True
    return not start or process_start(pid) in ("", start)


#: (pid, its start time) of this process, read once per process (a forked child reads its own)
_me: tuple[int, str] = (-1, "")


def _part_prefix(name: str) -> str:
    global _me
    pid = os.getpid()
    if _me[0] != pid:
        _me = (pid, process_start(pid) + host_tag())
    return f".{name}.{pid}-{_me[1]}-"


def part_writer(part: str | os.PathLike) -> tuple[str, int, str] | None:
    """``(output name, pid, start)`` of an :func:`atomic_write` temporary file's name, None for
    another name (one an older dtviewer made, without its writer)."""
    m = _PART_NAME.match(Path(part).name)
    return None if m is None else (m.group("name"), int(m.group("pid")), m.group("start"))


def _dead_parts(folder: Path, names: Iterable[str], *, unrecorded: bool) -> list[Path]:
    """The temporary files of :func:`atomic_write` for ``names`` in ``folder`` whose writer no longer
    runs (files, not links); with ``unrecorded`` also those whose name does not record a writer (an
    older dtviewer's: only a caller that holds the output's lock may take those)."""
    out = []
    for name in names:
        for p in folder.glob(f".{glob_escape(name)}.*.part"):
            if p.is_symlink() or not p.is_file():
                continue
            writer = part_writer(p)
            if writer is None or writer[0] != name:
                if unrecorded:
                    out.append(p)
            elif not writer_runs(writer[1], writer[2]):
                out.append(p)
    return out


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success rename it to ``path``.

    If the body raises (or the process is interrupted), the temporary file is
    removed and ``path`` is untouched.  ``mode`` is ``"w"`` (text, utf-8 by
    default) or ``"wb"``.  Errors writing, syncing or renaming are
    :class:`OutputError` naming ``path``.
    """
    path = Path(path)
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
        kwargs.setdefault("newline", "\n")
    if path.parent.name.startswith(STAGING_PREFIX):
        if not path.parent.is_dir():    # never made again: the output around it went with it
            raise OutputError(vanished_text(path.parent.parent))
    else:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _as_output_error(exc, exc.filename or path.parent) from None
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name.")
    if not path.parent.name.startswith(STAGING_PREFIX):     # a staging folder is its own writer's
        for stale in _dead_parts(path.parent, [path.name], unrecorded=False):
            with contextlib.suppress(OSError):
                stale.unlink()              # a killed writer's; a live one's is never among them
    tmp = None
    try:
        with uninterruptible():   # the temporary file exists only once its name is known
            try:
                fd, tmp = tempfile.mkstemp(prefix=_part_prefix(path.name), suffix=".part", dir=path.parent)
            except OSError as exc:
                raise _as_output_error(exc, path) from None
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is None:
            raise
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        # an OSError of the write itself (no file named, or the temporary one): name the output
        if isinstance(exc, OSError) and getattr(exc, "filename", None) in (None, tmp):
            raise _as_output_error(exc, path) from None
        raise


def vanished_text(folder: Path) -> str:
    """The error of an output whose folder (and the staging folder in it) was removed, moved or
    replaced while it was written: nothing of it was put in place."""
    return (f"{folder}: the output folder was removed, moved or replaced while the files were written; "
            "nothing was put in place. Leave the folder alone until the export ends, and export again.")


def move_into_place(written: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Move ``written``, a complete file another writer made (USD's layer export) in a folder on
    ``path``'s file system, to ``path`` by a rename: synced first, given the usual mode, the folder
    synced after.  A reader sees the old file or the new one; no copy is made, so the disk needs
    room for the file once.  Errors are :class:`OutputError` naming ``path``; on one, ``written``
    is left for its writer to remove."""
    written, path = Path(written), Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name.")
    try:
        with open(written, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(written, 0o666 & ~_UMASK)
        os.replace(written, path)
    except OSError as exc:
        raise _as_output_error(exc, path) from None
    _fsync_dir(path.parent)
    return path


def _dead_writers_beside_staged(folder: Path, name: str) -> list[Path]:
    """The temporary files that writers killed while writing a staged file of ``name`` (its
    :class:`StagedFiles` name) left beside it: :func:`atomic_write`'s own temporary of the staged
    one, ``..<name>.<pid>-<start>-<random>.part.<pid>-<start>-<random>.part``, which holds the
    partial bytes and which the final name's glob does not reach."""
    out = []
    for p in folder.glob(f"..{glob_escape(name)}.*.part"):
        writer = part_writer(p)
        staged = part_writer(writer[0]) if writer is not None else None
        if staged is None or staged[0] != name or p.is_symlink() or not p.is_file():
            continue
        if not writer_runs(writer[1], writer[2]):
            out.append(p)
    return out


class StagedFiles:
    """Several files, each in its own folder, written as one unit as far as the file system allows
    (a project and the derived files beside it)::

        with StagedFiles() as files:
            corr.save(files.path(corr_path))            # a temporary file beside each final one
            atomic_write_json(files.path(project_path), data)
            files.commit()                              # renamed into place, in the order asked

    :meth:`path` gives a temporary name beside the final file (:func:`atomic_write`'s name, so a
    killed writer's is removed by the next write of that file); nothing under a final name changes
    until :meth:`commit`, which renames every file into place (:func:`move_into_place`), in the order
    their paths were asked for: a failure before it (disk full, permission denied) leaves every
    final file as it was.  Leaving the ``with`` without a commit removes the temporary files, and an
    error naming one names its final file instead."""

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []      # (final, temporary)
        self.committed = False

    def path(self, final: str | os.PathLike) -> Path:
        """Where to write ``final`` until the commit."""
        final = Path(final)
        if final.is_dir():
            raise OutputError(f"{final}: is a folder; give a file name.")
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _as_output_error(exc, exc.filename or final.parent) from None
        name = final.name
        if len(name) > 80:
            # the file written there makes a temporary of its own beside it, whose name holds this
            # one: kept short, so the two fit the file system's 255 bytes
            import hashlib

            name = f"{name[:40]}~{hashlib.sha256(name.encode('utf-8', 'surrogateescape')).hexdigest()[:12]}"
        for stale in _dead_parts(final.parent, dict.fromkeys([final.name, name]), unrecorded=False) + \
                _dead_writers_beside_staged(final.parent, name):
            with contextlib.suppress(OSError):
                stale.unlink()              # a killed writer's; a live one's is never among them
        with uninterruptible():             # a temporary file made is a temporary file remembered
            try:
                fd, tmp = tempfile.mkstemp(prefix=_part_prefix(name), suffix=".part", dir=final.parent)
            except OSError as exc:
                raise _as_output_error(exc, final) from None
            os.close(fd)
            self._staged.append((final, Path(tmp)))
        return Path(tmp)

    def commit(self) -> None:
        """Rename every staged file into place, in the order of :meth:`path` (run to its end: an
        interrupt is raised after it)."""
        with uninterruptible():
            for final, tmp in self._staged:
                move_into_place(tmp, final)
            self.committed = True

    def __enter__(self) -> "StagedFiles":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if isinstance(exc, DtviewerError):
            text = str(exc)
            for final, tmp in self._staged:
                text = text.replace(str(tmp), str(final))
            if text != str(exc):
                exc.args = (text,) + exc.args[1:]
        with uninterruptible():
            for _, tmp in self._staged:
                with contextlib.suppress(OSError):
                    if tmp.exists() or tmp.is_symlink():
                        tmp.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: read once at import: os.umask can only be read by setting it, which is not thread-safe
_UMASK = _umask()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as fh:
        fh.write(data)


def atomic_save_npz(path: str | os.PathLike, **arrays) -> None:
    """``np.savez_compressed`` to ``path`` atomically (no object arrays, no NaN or inf)."""
    import numpy as np

    for key, value in arrays.items():
        a = np.asarray(value)
        if a.dtype == object:
            raise OutputError(f"{path}: refusing to store object array {key!r}")
        check_storable(a, f"{path}: array {key!r}")
    with atomic_write(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def check_storable(values, where: str, *, float32: bool = False) -> None:
    """Raise :class:`OutputError` if ``values`` hold NaN or inf, or (``float32``) magnitudes beyond
    float32's range (3.4e38), which would be written as inf.  Integer arrays always pass."""
    import numpy as np

    X = np.asarray(values)
    if X.dtype.kind not in "fc" or X.size == 0:
        return
    finite = np.isfinite(X)
    if not finite.all():
        raise OutputError(f"{where}: {int(X.size - finite.sum())} values are NaN or inf; nothing was "
                          "written. The inputs are degenerate or far too large.")
    if float32:
        big = float(np.abs(X).max())
        if big > FLOAT32_MAX:
            raise OutputError(f"{where}: values up to {big:.3g} do not fit in float32 (largest "
                              f"{FLOAT32_MAX:.3g}); nothing was written. Check the scale of the inputs, "
                              "or write a float64 format (npz).")


def json_text(obj, where: str, **kwargs) -> str:
    """``obj`` as strict JSON text (``json.dumps`` with :func:`json_default`; ``kwargs`` such as
    ``indent`` or ``sort_keys`` pass through).  NaN and inf are refused with an
    :class:`OutputError` naming ``where`` and the entry that holds one, before anything is written."""
    try:
        return json.dumps(obj, allow_nan=False, default=json_default, **kwargs)
    except ValueError:
        entry = _non_finite_entry(obj)
        if entry is None:
            raise
        raise OutputError(f"{where}: {entry} is NaN or inf, which JSON cannot hold; nothing was written. "
                          "The inputs are degenerate or far too large.") from None


def _non_finite_entry(obj, at: str = "the value"):
    """Where in ``obj`` (dicts, lists, numbers, numpy values) the first NaN or inf is, or None."""
    import numpy as np

    if isinstance(obj, dict):
        for k, v in obj.items():
            found = _non_finite_entry(v, f"{k!r}" if at == "the value" else f"{at}[{k!r}]")
            if found:
                return found
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            found = _non_finite_entry(v, f"{at}[{i}]")
            if found:
                return found
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            return at
    elif isinstance(obj, (float, np.floating)) and not np.isfinite(obj):
        return at
    return None


def atomic_write_json(path: str | os.PathLike, obj, **kwargs) -> None:
    """Write ``obj`` as strict JSON (:func:`json_text`, then a newline) to ``path`` atomically."""
    text = json_text(obj, str(path), **kwargs)
    with atomic_write(path) as fh:
        fh.write(text)
        fh.write("\n")


def json_default(o):
    """``json.dump(default=...)`` for numpy scalars and arrays and paths."""
    import numpy as np

    if isinstance(o, os.PathLike):
        return os.fspath(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


# ---------------------------------------------------------------------------
# locks


def _lock_path(target: Path, folder: bool) -> Path:
    return target / FOLDER_LOCK if folder else target.parent / f".{target.name}.lock"


class OutputLock:
    """An exclusive lock on an output: a folder (``folder=True``) or one file.

    ``acquire()`` (or ``with``) takes it without waiting: if another process
    holds it, :class:`OutputBusy` says which (pid, start time, command).  The
    lock is a ``flock`` on a small file (``<folder>/.dtviewer.lock``, or
    ``.<name>.lock`` beside a file), removed on release; one left by a killed
    process is not held (the kernel drops the lock) and is simply taken over.
    Creating it is also the first check that the output's folder is writable.
    """

    def __init__(self, target: str | os.PathLike, folder: bool) -> None:
        self.target = Path(target)
        self.path = _lock_path(self.target, folder)
        self._fd: int | None = None

    def acquire(self) -> "OutputLock":
        with uninterruptible():   # a lock file made is a lock file recorded (and so released)
            return self._acquire()

    def _acquire(self) -> "OutputLock":
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
            except OSError as exc:
                raise OutputError(f"{self.target}: cannot write there ("
                                  f"{os_error_message(exc, None)}).", exc.errno) from None
            if fcntl is None:  # pragma: no cover
                break
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = ""
                with contextlib.suppress(OSError):
                    holder = os.read(fd, 4096).decode("utf-8", "replace").strip()
                os.close(fd)
                raise OutputBusy(f"{self.target}: another dtviewer is writing this output "
                                 f"({' '.join(holder.split()) or 'unknown process'}); wait for it to "
                                 "finish, or choose another output.") from None
            # the file may have been removed by the previous holder between open and flock
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        import sys

        info = f"pid {os.getpid()} on {_host_name()}, since {time.strftime('%H:%M:%S')}: {' '.join(sys.argv)[:300]}\n"
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
            os.pwrite(fd, info.encode("utf-8", "replace"), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        with uninterruptible():
            with contextlib.suppress(OSError):
                os.unlink(self.path)   # while still holding it: a waiting opener re-checks the inode
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _stale_parts(folder: Path, names: Iterable[str]) -> list[Path]:
    """Temporary files of :func:`atomic_write` for ``names`` in ``folder`` left by killed runs
    (for a caller holding the output's lock: an older dtviewer's too, see :func:`_dead_parts`)."""
    return _dead_parts(folder, names, unrecorded=True)


def glob_escape(text: str) -> str:
    """``text`` with glob metacharacters escaped."""
    import glob

    return glob.escape(text)


@contextlib.contextmanager
def claim_output_file(path: str | os.PathLike, *, force: bool = False) -> Iterator[Path]:
    """Lock ``path`` (one output file) for writing it atomically inside the ``with``.

    Refuses at once (before any long work) when ``path`` exists and ``force`` is
    False, when it is a folder, when its folder cannot be written, or when
    another dtviewer is writing it; removes ``.part`` files a killed writer of
    ``path`` left.  Parent folders are created.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; give a file name.")
    if path.exists() and not force:
        raise OutputError(f"{path}: already exists; pass --force to overwrite, or choose another name.")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _as_output_error(exc, exc.filename or path.parent) from None
    with OutputLock(path, folder=False):
        if path.exists() and not force:   # created meanwhile by a writer that has finished
            raise OutputError(f"{path}: already exists; pass --force to overwrite, or choose another name.")
        for stale in _stale_parts(path.parent, [path.name]):
            with contextlib.suppress(OSError):
                stale.unlink()
        yield path


# ---------------------------------------------------------------------------
# a folder of outputs, written as one unit


def is_plain_name(name: str) -> bool:
    """True for a file name that stays in its folder: one component, not hidden, not ``..``."""
    return bool(name) and name == os.path.basename(name) and not name.startswith(".") and \
        "/" not in name and "\\" not in name and "\0" not in name


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _identity(path: Path) -> tuple[int, int]:
    """``(device, inode)`` of the folder ``path`` (not following a link in its place)."""
    st = os.lstat(path)
    return st.st_dev, st.st_ino


def missing_folders(folder: str | os.PathLike) -> list[Path]:
    """``folder`` and its parents that do not exist, innermost first: what writing into ``folder``
    makes (absolute paths)."""
    missing = []
    p = Path(folder).absolute()
    while not p.exists() and not p.is_symlink() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def remove_made_folders(made: Iterable[str | os.PathLike]) -> None:
    """Remove the folders of ``made`` (:func:`missing_folders`: innermost first) that are empty,
    up to the first that is not (an output was written in it, or another process put files in it
    meanwhile) and is kept with the ones around it; one already gone is passed over."""
    for d in made:
        try:
            os.rmdir(d)
        except FileNotFoundError:
            continue
        except OSError:             # not empty (or not removable): it and its parents stay
            break


class StagedOutput:
    """Write a set of files into ``folder`` as one unit, with ``manifest`` last.

    ::

        with StagedOutput(outdir, planned_names, force=args.force) as out:
            write_obj(out.path("walk-1.obj"), ...)        # into the staging folder
            ...
            out.commit({"format": ..., "frames": ...})    # files move in, the manifest last

    On entry (before any long work): the folder is created if needed and
    locked (:class:`OutputLock`), leftovers of killed runs are removed, and the
    planned names and the manifest must not exist unless ``force``.  Files are
    written under :meth:`path` in a staging folder inside ``folder`` (same file
    system, so moving them in is a rename).  :meth:`commit` removes the previous
    manifest, moves every staged file into place and moves the new manifest in
    last (with the list of its ``files``); other files in the folder are left
    alone.  Leaving the ``with``
    without a commit removes the staging folder: the folder keeps what it had,
    the previous export included.  A folder with a manifest is therefore always
    one complete export.  The folders entering made (the output folder and its
    missing parents) are removed again when they are left empty (a cancel, a
    failure): never one that existed before, nor one another process put files in.
    ``made`` gives them instead, for a caller tidying up after a killed writer
    that made them (:func:`missing_folders` before that writer started).
    ``replaced``: what becomes of the files of the export being replaced (its
    manifest's ``files``) that the new one does not write: ``"keep"`` leaves them
    and warns (one may be an input of this run), ``"remove"`` removes them after
    the new files are in (for a caller whose inputs cannot be in the folder: the
    batch).
    """

    def __init__(self, folder: str | os.PathLike, names: Iterable[str] = (), *, force: bool = False,
                 manifest: str | None = "manifest.json", error: type[OutputError] = OutputError,
                 made: Iterable[str | os.PathLike] | None = None, replaced: str = "keep") -> None:
        if replaced not in ("keep", "remove"):
            raise ValueError(f"replaced must be 'keep' or 'remove', not {replaced!r}")
        self.error = error   # raised for refused outputs (existing files, bad names)
        self.replaced = replaced
        self.folder = Path(folder)
        self.names = list(names)
        self.force = force
        self.manifest = manifest
        self.staging: Path | None = None
        self.committed = False
        self._lock = OutputLock(self.folder, folder=True)
        self._given_made = None if made is None else [Path(d) for d in made]
        self._made: list[Path] = []      # the folders this output made, innermost first
        self._identity: tuple | None = None   # (device, inode) of the folder and of its staging folder

    # -- entering: lock, clean, check ------------------------------------------
    def __enter__(self) -> "StagedOutput":
        folder = self.folder
        if folder.exists() and not folder.is_dir():
            raise self.error(f"{folder}: is a file, not a folder; choose an output folder.")
        for name in self.names:
            if not is_plain_name(name):
                raise self.error(f"{folder}: refusing output name {name!r} (not a plain file name).")
        self._made = missing_folders(folder) if self._given_made is None else self._given_made
        for attempt in range(3):
            try:
                folder.mkdir(parents=True, exist_ok=True)
                break
            except FileNotFoundError as exc:     # a parent just made was removed by another output
                if attempt < 2:                  # that failed and left it empty: make it again
                    continue
                remove_made_folders(self._made)
                raise _as_output_error(exc, exc.filename or folder) from None
            except OSError as exc:
                remove_made_folders(self._made)  # the parents made before the failing one
                raise _as_output_error(exc, exc.filename or folder) from None
        try:
            self._lock.acquire()
            self._clean_leftovers()
            self._check_existing()
            with uninterruptible():   # a staging folder made is a staging folder remembered
                try:
                    self.staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=folder))
                    self._identity = (_identity(folder), _identity(self.staging))
                except OSError as exc:
                    raise _as_output_error(exc, folder) from None
        except BaseException:
            self._leave()
            raise
        return self

    def _clean_leftovers(self) -> None:
        for p in self.folder.glob(glob_escape(STAGING_PREFIX) + "*"):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
        names = self.names + ([self.manifest] if self.manifest else [])
        for stale in _stale_parts(self.folder, names):
            with contextlib.suppress(OSError):
                stale.unlink()

    def _check_existing(self) -> None:
        names = self.names + ([self.manifest] if self.manifest else [])
        for name in names:
            p = self.folder / name
            if p.is_dir():
                raise self.error(f"{p}: is a folder, in the way of an output file; move it away.")
        existing = [self.folder / n for n in names if (self.folder / n).exists()]
        if existing and not self.force:
            raise self.error(f"{existing[0]}: already exists ({len(existing)} of the {len(names)} outputs "
                              "do); pass --force to overwrite, or choose another output folder.")

    # -- writing -------------------------------------------------------------
    def path(self, name: str) -> Path:
        """Where to write output ``name`` (a plain file name) until the commit."""
        if self.staging is None or self.committed:
            raise RuntimeError("StagedOutput.path() outside the with block")
        if not is_plain_name(name):
            raise OutputError(f"{self.folder}: refusing output name {name!r} (not a plain file name).")
        return self.staging / name

    def final(self, name: str) -> Path:
        """Where output ``name`` will be after the commit."""
        return self.folder / name

    def staged(self) -> list[str]:
        """Names of the complete files written so far (``.part`` files excluded)."""
        if self.staging is None:
            return []
        return sorted(p.name for p in self.staging.iterdir() if p.is_file() and is_plain_name(p.name)
                      and not p.name.endswith(".part") and p.name != self.manifest)

    # -- committing ----------------------------------------------------------
    def commit(self, manifest: dict | None = None) -> list[Path]:
        """Move the staged files into the folder, then write ``manifest`` (a JSON object, given a
        ``files`` list of every file of the export) last. Returns the final paths of the files, the
        planned ones in the planned order first."""
        if self.staging is None or self.committed:
            raise RuntimeError("StagedOutput.commit() outside the with block, or twice")
        # the commit runs to its end (an interrupt is raised after it): the folder gets the new
        # manifest over the complete set of files, not half of them
        with uninterruptible():
            files = self._commit(manifest)
        self.committed = True
        order = {n: i for i, n in enumerate(self.names)}   # the planned order first, then the others
        return [self.folder / n for n in sorted(files, key=lambda n: (order.get(n, len(order)), n))]

    def _check_whole(self, files: list[str]) -> None:
        """Refuse to commit when the output folder or the staging folder is not the one entered (removed,
        moved or replaced meanwhile: the files written before are gone) or a planned file is missing."""
        try:
            same = (_identity(self.folder), _identity(self.staging)) == self._identity
        except OSError:
            same = False
        missing = [n for n in self.names if n not in set(files)]
        if not same or missing:
            raise self.error(vanished_text(self.folder) if not same else
                             f"{self.folder}: {len(missing)} of the {len(self.names)} planned files were not "
                             f"written ({', '.join(missing[:4])}{', ...' if len(missing) > 4 else ''}); nothing "
                             "was put in place; export again.")

    def _commit(self, manifest: dict | None) -> list[str]:
        files = self.staged()
        self._check_whole(files)
        if manifest is not None and self.manifest:
            manifest = {**manifest, "files": files}
            text = json_text(manifest, str(self.folder / self.manifest), indent=1)
            with atomic_write(self.staging / self.manifest) as fh:
                fh.write(text + "\n")
        old = self.folder / self.manifest if self.manifest else None
        previous = self._previous_files(old, files) if old is not None else []
        if previous and self.replaced == "keep":
            import warnings

            from .errors import DtviewerWarning

            shown = ", ".join(previous[:6]) + (f" and {len(previous) - 6} more" if len(previous) > 6 else "")
            warnings.warn(f"{self.folder}: {len(previous)} file(s) of the export this one replaces are not "
                          f"part of the new one and were left in the folder ({shown}); the new manifest does "
                          "not list them: delete them if they are not wanted.", DtviewerWarning, stacklevel=4)
        try:
            if old is not None and (old.exists() or old.is_symlink()):
                old.unlink()           # from here on the folder is incomplete until the new manifest
                _fsync_dir(self.folder)
            for name in files:
                os.replace(self.staging / name, self.folder / name)
            _fsync_dir(self.folder)
            if manifest is not None and self.manifest:
                os.replace(self.staging / self.manifest, self.folder / self.manifest)
                _fsync_dir(self.folder)
            if self.replaced == "remove":
                for name in previous:
                    (self.folder / name).unlink(missing_ok=True)
        except OSError as exc:
            name = Path(exc.filename2 or exc.filename or self.folder).name if exc.filename else None
            raise _as_output_error(exc, self.folder / name if name else self.folder) from None
        return files

    def _previous_files(self, old: Path, files: list[str]) -> list[str]:
        """The files the folder's current manifest lists (the export being replaced: ``force``)
        that the new export does not write.  They would pass for part of the new export (a pose of
        an earlier, longer run among the new frames): the commit warns about them and leaves them
        (``replaced="keep"``: one may be an input of this run, a correspondence from the earlier
        export), or removes them (``replaced="remove"``)."""
        try:
            listed = json.loads(old.read_text(encoding="utf-8")).get("files", [])
        except (OSError, ValueError, AttributeError):
            return []
        keep = set(files) | {self.manifest}
        return [n for n in listed if isinstance(n, str) and is_plain_name(n) and n not in keep
                and not n.startswith(STAGING_PREFIX) and (self.folder / n).is_file()
                and not (self.folder / n).is_symlink()]

    # -- leaving -------------------------------------------------------------
    def _leave(self) -> None:
        with uninterruptible():
            self._clean_up()

    def _clean_up(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        self._lock.release()
        if not self.committed and self._folder_is_ours():
            remove_made_folders(self._made)      # only those left empty: nothing was written

    def _folder_is_ours(self) -> bool:
        """The output folder is the one entered, or gone (not one made again by someone else meanwhile)."""
        if self._identity is None:
            return True
        try:
            return _identity(self.folder) == self._identity[0]
        except OSError:
            return True

    def __exit__(self, exc_type, exc, tb) -> None:
        if isinstance(exc, DtviewerError) and self.staging is not None and str(self.staging) in str(exc):
            # name the output the user asked for, never the hidden staging folder
            exc.args = (str(exc).replace(str(self.staging), str(self.folder)),) + exc.args[1:]
        self._leave()
