"""The one error path: user-facing errors, internal errors, warnings.

Every error caused by the user's input (a bad file, a bad option, markers that
cannot work, an output that cannot be written) is a :class:`DtviewerError`, a
``ValueError`` subclass whose message names the file and says how to fix it.
The module-specific errors (``MeshError``, ``MarkerError``,
``CorrespondenceError``, ...) derive from it.  :func:`report` sorts any
exception into one of the two kinds, and the command line, the viewer's error
dialog and its workers all use it:

- a :class:`DtviewerError`, or an ``OSError`` naming a file (permission denied,
  disk full, ...: the environment, not a bug), is *user-facing*: one line
  (:func:`user_message`), exit code 2;
- anything else is an *internal error*: the traceback is appended to the
  error log (``errors.log`` in the state folder, :func:`log_internal_error`),
  the user sees one line naming that file, exit code 70.  A numpy bug is never reported as bad
  input, and bad input never shows a traceback.

Warnings the user should see are :class:`DtviewerWarning` (``MeshWarning``
derives from it); their message starts with the file they are about.

Qt-free and numpy-free: imported by the command line before anything heavy.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

#: exit codes of the command line
EXIT_OK = 0
EXIT_USER = 2
EXIT_INTERNAL = 70       # EX_SOFTWARE (sysexits.h)
EXIT_INTERRUPTED = 130   # 128 + SIGINT
EXIT_TERMINATED = 143    # 128 + SIGTERM

#: the internal-error log is rotated (to errors.log.1) beyond this size
MAX_LOG_BYTES = 4 << 20


class DtviewerError(ValueError):
    """Bad input. The message names the file (or option) and the fix."""


class DtviewerWarning(UserWarning):
    """Input was usable but was changed or is suspicious; the message starts with the file."""


def warning_filters() -> None:
    """Set the warning filters under which the commands and the batch's tasks report warnings (call
    it inside a ``warnings.catch_warnings()``, which restores the filters after): every warning
    each time it is raised (whoever reports them says a repeated text once), deprecations left out
    (they are for the developers of the libraries, not for the user)."""
    import warnings

    warnings.simplefilter("always")
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    warnings.filterwarnings("ignore", category=PendingDeprecationWarning)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) or SIGTERM: stop, clean up temporary files, exit 130 / 143."""

    def __init__(self, signum: int = 2) -> None:
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


#: interrupts held back by :func:`uninterruptible` (main thread only): nesting depth, signal
_held = {"depth": 0, "signum": None}


@contextlib.contextmanager
def uninterruptible():
    """Hold Ctrl-C / SIGTERM back while the body runs (e.g. a lock taken but not yet recorded, a
    staging folder made but not yet remembered, the renames of a commit), so a clean-up never
    misses what the body made; a signal that arrived meanwhile is raised as :class:`Interrupted`
    when the outermost block ends. Only the main thread is held (signal handlers run there)."""
    main = threading.current_thread() is threading.main_thread()
    if main:
        _held["depth"] += 1
    try:
        yield
    finally:
        if main:
            _held["depth"] -= 1
            if _held["depth"] == 0 and _held["signum"] is not None:
                signum, _held["signum"] = _held["signum"], None
                raise Interrupted(signum)


def interrupt(signum: int) -> None:
    """What a signal handler calls: raise :class:`Interrupted` now, or when the current
    :func:`uninterruptible` block ends."""
    if _held["depth"] > 0 and threading.current_thread() is threading.main_thread():
        _held["signum"] = _held["signum"] or signum
        return
    raise Interrupted(signum)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


#: what to do about an OSError, by errno
_OS_FIXES = {
    errno.ENOSPC: "no space left on the device; free some space or write to another disk",
    errno.EDQUOT: "the disk quota is exceeded; free some space or write to another disk",
    errno.EFBIG: ("the file would be larger than this process may write (the shell's file-size limit, "
                  "`ulimit -f`, or the file system's largest file, 4 GiB on FAT32); raise the limit, or "
                  "write to another disk"),
    errno.EACCES: "permission denied; choose a folder you can write to, or change its permissions",
    errno.EPERM: "operation not permitted; choose a folder you can write to, or change its permissions",
    errno.EROFS: "the file system is read-only; choose another output folder",
    errno.ENOENT: "no such file or folder; check the path",
    errno.ENOTDIR: "a part of the path is a file, not a folder; check the path",
    errno.EISDIR: "is a folder; give a file name",
    errno.ENAMETOOLONG: "the name is too long; choose a shorter path",
    errno.EEXIST: "already exists",
    errno.EIO: "input/output error (the disk or network share failed); check the device and retry",
    errno.EMFILE: "too many open files; close other programs and retry",
    errno.ETXTBSY: "the file is in use; close the program using it and retry",
}


def os_error_message(exc: OSError, path: str | os.PathLike | None = None) -> str:
    """``<file>: <what happened and the fix>`` for an ``OSError``.

    ``path`` is the file the user knows (the final output, not a hidden
    temporary file); default: the error's own ``filename``.
    """
    where = os.fspath(path) if path is not None else getattr(exc, "filename", None)
    what = _OS_FIXES.get(exc.errno or -1) or (exc.strerror or str(exc) or type(exc).__name__)
    if exc.errno == errno.EEXIST and getattr(exc, "filename", None):
        what = _in_the_way(os.fspath(exc.filename)) or what
    return _one_line(f"{where}: {what}" if where else what)


def _in_the_way(name: str) -> str | None:
    """What an "already exists" error's ``name`` is, and the fix (None: nothing there to name)."""
    if os.path.islink(name) and not os.path.exists(name):
        return (f"is a symbolic link to {os.readlink(name)!r}, which does not exist; remove the link "
                "or choose another path")
    if os.path.isdir(name):
        return "a folder of that name is in the way; remove it or choose another path"
    if os.path.lexists(name):
        return "a file of that name is in the way; remove it or choose another path"
    return None


def user_message(exc: BaseException) -> str:
    """The one-line message for a user-facing error (no traceback, no type name unless empty)."""
    if isinstance(exc, OSError) and not isinstance(exc, DtviewerError) and getattr(exc, "filename", None):
        return os_error_message(exc)
    msg = _one_line(str(exc))
    return msg or type(exc).__name__


def is_user_error(exc: BaseException) -> bool:
    """True for errors the user can fix: a :class:`DtviewerError`, or an ``OSError`` naming a file."""
    if isinstance(exc, DtviewerError):
        return True
    return isinstance(exc, OSError) and bool(getattr(exc, "filename", None))


# ---------------------------------------------------------------------------
# internal errors


def state_dir() -> Path:
    """The per-user state folder: ``$DTVIEWER_STATE_DIR``, else ``$XDG_STATE_HOME/dtviewer``, else
    ``~/.local/state/dtviewer`` (the autosave, the recent files and the error logs live there)."""
    env = os.environ.get("DTVIEWER_STATE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_STATE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".local" / "state") / "dtviewer"


def _details(exc: BaseException, context: str | None) -> str:
    import platform
    import traceback

    from dtviewer import __version__

    lines = [f"dtviewer {__version__} internal error, {time.strftime('%Y-%m-%d %H:%M:%S')}",
             f"python {sys.version.split()[0]} on {platform.platform()}",
             f"command: {' '.join(sys.argv)}"]
    if context:
        lines.append(f"while: {context}")
    lines.append("")
    lines += traceback.format_exception(type(exc), exc, exc.__traceback__)
    return "\n".join(line.rstrip("\n") for line in lines) + "\n"


def log_path() -> Path:
    """The internal-error log: ``$DTVIEWER_LOG``, else ``errors.log`` in :func:`state_dir` (the
    command line and the viewer append to the same file)."""
    env = os.environ.get("DTVIEWER_LOG")
    return Path(env) if env else state_dir() / "errors.log"


def append_log(details: str, context: str = "dtviewer") -> Path:
    """Append one internal error's ``details`` (its traceback) to :func:`log_path`; returns the path.

    The log is kept below :data:`MAX_LOG_BYTES` by moving the older entries to ``errors.log.1``.
    Raises ``OSError`` when the log cannot be written (:func:`log_internal_error` does not)."""
    path = log_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        if path.stat().st_size > MAX_LOG_BYTES:
            os.replace(path, path.with_name(path.name + ".1"))
    except FileNotFoundError:
        pass
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {context}: internal error\n")
        fh.write(details.rstrip() + "\n")
    return path


@dataclass
class ErrorReport:
    """What to show for an exception.

    Attributes
    ----------
    internal : False for a user-facing error, True for an internal error (a bug)
    message : the one line to show (for an internal error it names the log file)
    exit_code : 2 (user-facing) or 70 (internal)
    log_path : the log file holding the traceback (internal errors; None if it could not be written)
    details : the full text written to the log (for a "copy details" button; "" for user errors)
    """

    internal: bool
    message: str
    exit_code: int
    log_path: Path | None = None
    details: str = ""


def log_internal_error(exc: BaseException, context: str | None = None) -> ErrorReport:
    """Append ``exc``'s traceback to the error log (:func:`log_path`) and return the report whose
    one-line ``message`` names the log (never raises).

    ``context`` says what was being done ("export", "solve", ...); it goes into the log.
    """
    details = _details(exc, context)
    what = "ran out of memory" if isinstance(exc, MemoryError) else \
        f"{type(exc).__name__}: {_one_line(str(exc))[:200]}".rstrip(": ")
    try:
        path = append_log(details, f"dtviewer {context}" if context else "dtviewer")
        where = f"the details are in {path}; please report it with that file"
    except Exception as log_exc:  # noqa: BLE001 - reporting must never fail
        path = None
        where = f"the details could not be saved ({user_message(log_exc)})"
    message = f"internal error ({what}); {where}."
    return ErrorReport(True, message, EXIT_INTERNAL, path, details)


def report(exc: BaseException, context: str | None = None) -> ErrorReport:
    """Sort ``exc`` into a user-facing error (one line, exit 2) or an internal one (logged, exit 70).

    The command line prints ``dtviewer: error: <message>``; the viewer shows the message in a
    dialog (with ``details`` behind a "copy details" button for internal errors).
    """
    if is_user_error(exc):
        return ErrorReport(False, user_message(exc), EXIT_USER)
    return log_internal_error(exc, context)


def child_error_message(exc: BaseException) -> tuple:
    """What a child process sends its parent for ``exc``: ``("error", exc or None, traceback text,
    summary)``, the exception itself when it pickles (it can travel), else None and its text does."""
    import pickle
    import traceback

    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        pickle.dumps(exc)
        sent = exc
    except Exception:  # noqa: BLE001 - an exception that cannot travel: its text does
        sent = None
    return ("error", sent, tb, f"{type(exc).__name__}: {exc}")
