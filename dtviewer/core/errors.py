"""The one user-facing error class.

Every error caused by the user's input (a bad file, a bad option, markers that
cannot work) is a :class:`DtviewerError`, a ``ValueError`` subclass whose
message names the file and says how to fix it.  The module-specific errors
(``MeshError``, ``MarkerError``, ``CorrespondenceError``, ...) derive from it.
The command line turns it into one line and exit code 2, the viewer into a
dialog; any other exception is an internal error.
"""

from __future__ import annotations


class DtviewerError(ValueError):
    """Bad input. The message names the file (or option) and the fix."""


def user_message(exc: BaseException) -> str:
    """The one-line message for a user-facing error (no traceback, no type name unless empty)."""
    msg = str(exc).strip()
    if isinstance(exc, OSError) and getattr(exc, "filename", None) and exc.strerror:
        msg = f"{exc.filename}: {exc.strerror}"
    if not msg:
        msg = type(exc).__name__
    return " ".join(msg.split())
