"""Names taken from files, made safe to use as one path component or as a USD prim name.

A name read from a job file, a pose file or a rig (a character, a clip, a
blendshape) may hold anything: ``../..``, a slash, a drive letter, control
characters, a Windows device name, thousands of characters.  Nothing taken
from a file may steer where outputs go, so such a name is never joined to a
path as it is: every place that turns one into a file name calls
:func:`safe_name` (one harmless path component) or :func:`unique_names` (the
names of one folder, distinct also on case-insensitive filesystems).
:func:`usd_identifier` does the same for USD prim names.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata
from typing import Iterable

from .errors import DtviewerError

#: longest safe name, in characters
MAX_LENGTH = 80
#: longest safe name, in UTF-8 bytes: a path component holds 255 bytes on most filesystems, and an
#: output adds a suffix, a ``-N`` counter and the temporary name's
#: ``.<name>.<pid>-<start>-<8 random>.part`` (about 40 bytes)
MAX_BYTES = 160

_UNSAFE = re.compile(r"[^\w.\-+=@,]+", re.UNICODE)   # keep letters, digits, _ . - + = @ ,
_WINDOWS_DEVICES = {"con", "prn", "aux", "nul", *(f"com{i}" for i in range(10)), *(f"lpt{i}" for i in range(10))}


class UnsafeNameError(DtviewerError):
    """A name from a file with nothing usable as a file name (empty, only dots or separators)."""


def safe_name(name: object, fallback: str | None = "unnamed") -> str:
    """One path component for ``name``: the same name when it is already harmless.

    Unicode is NFC-normalized; every run of characters other than letters,
    digits and ``_ . - + = @ ,`` (separators, spaces, controls, ``:`` ...)
    becomes ``_``; leading dots and dashes are dropped (no ``..``, no hidden
    file, no option-like name); Windows device names (``con``, ``nul.txt``)
    get a ``_`` prefix; an empty result is ``fallback`` (with ``fallback=None``,
    :class:`UnsafeNameError`).  A name longer than :data:`MAX_LENGTH` characters
    or :data:`MAX_BYTES` bytes in UTF-8 (80 letters of some scripts take 320) is
    cut and ends with 8 hex digits of its hash, so two long names that differ
    only at the end stay different.
    """
    text = unicodedata.normalize("NFC", str(name))
    text = _UNSAFE.sub("_", text).lstrip(".-").rstrip(".")
    if not text.strip("_"):
        if fallback is None:
            raise UnsafeNameError(f"the name {str(name)[:60]!r} cannot be made a file name (nothing but dots, "
                                  "separators or spaces); rename it.")
        text = fallback
    if text.split(".")[0].lower() in _WINDOWS_DEVICES:
        text = "_" + text
    if len(text) > MAX_LENGTH or _nbytes(text) > MAX_BYTES:
        digest = hashlib.sha256(str(name).encode("utf-8", "surrogatepass")).hexdigest()[:8]
        head = text[:MAX_LENGTH - 9]
        while _nbytes(head) > MAX_BYTES - 9:
            head = head[:-1]
        text = head.rstrip(".") + "-" + digest
    return text


def _nbytes(text: str) -> int:
    return len(text.encode("utf-8", "surrogatepass"))


def unique_names(names: Iterable[object], fallback: str | None = "unnamed") -> list[str]:
    """:func:`safe_name` of each name, with ``-2``, ``-3`` ... added where two would clash.

    Clashes are found case-insensitively (``Walk`` and ``walk`` are one file
    on macOS and Windows), so the result is safe as file names in one folder.
    Deterministic, and a name unique as given is never changed: a numbered
    name skips every name another entry has (``p, p, p-2`` gives
    ``p, p-3, p-2``, not ``p, p-2, p-2-2``).
    """
    base = [safe_name(name, fallback) for name in names]
    reserved = {b.casefold() for b in base}
    out: list[str] = []
    taken: set[str] = set()
    for b in base:
        candidate, k = b, 1
        while candidate.casefold() in taken or (k > 1 and candidate.casefold() in reserved):
            k += 1
            candidate = f"{b}-{k}"
        taken.add(candidate.casefold())
        out.append(candidate)
    return out


_NOT_TEXT = re.compile("[\x00\ud800-\udfff]")


def text_name(name: object) -> str:
    """``name`` as valid Unicode text, for the outputs that store names as data (the manifest,
    glTF's ``targetNames``, USD's ``frameNames``, CSV rows): every lone surrogate, and NUL (which
    USD's C strings end at: ``a\\0b`` was stored as ``a``), becomes U+FFFD.

    A file name that is not valid UTF-8 (``pose-\\xff.obj`` on Linux) reaches Python with its
    undecodable bytes kept as surrogates U+DC80..U+DCFF, which no UTF-8 file can hold (USD and CSV
    writers fail on them) and which strict JSON readers refuse as ``\\udcff`` escapes.
    """
    return _NOT_TEXT.sub("\ufffd", str(name))


def usd_identifier(name: object, fallback: str = "unnamed") -> str:
    """A valid USD prim name (``[A-Za-z_][A-Za-z0-9_]*``) for ``name``.

    Letters with accents lose them (``é`` -> ``e``); any other character
    becomes ``_``; a leading digit gets a ``_`` prefix.
    """
    text = unicodedata.normalize("NFKD", str(name)).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^A-Za-z0-9_]+", "_", text)
    if len(text) > MAX_LENGTH:
        digest = hashlib.sha256(str(name).encode("utf-8", "surrogatepass")).hexdigest()[:8]
        text = text[:MAX_LENGTH - 9] + "_" + digest
    if not text.strip("_"):
        text = fallback
    if text[0].isdigit():
        text = "_" + text
    return text


def unique_identifiers(names: Iterable[object], fallback: str = "unnamed") -> list[str]:
    """:func:`usd_identifier` of each name, with ``_2``, ``_3`` ... added where two would clash."""
    out: list[str] = []
    taken: set[str] = set()
    for name in names:
        base = usd_identifier(name, fallback)
        candidate, k = base, 1
        while candidate in taken:
            k += 1
            candidate = f"{base}_{k}"
        taken.add(candidate)
        out.append(candidate)
    return out
