"""Reading untrusted files at the boundary: byte caps, JSON depth, ``.npz`` checked before loading.

Every reader of a file the user passes goes through these functions, so a bad
file is always the reader's user-facing error (a
:class:`~dtviewer.core.errors.DtviewerError` subclass, passed as ``error``)
naming the file and the fix, never an ``EOFError``, ``MemoryError``,
``RecursionError`` or ``OverflowError``:

- :func:`read_text` takes at most ``max_bytes`` (a marker path pointing at
  ``/dev/zero`` stops at the cap) and must be UTF-8;
- :func:`read_json` refuses ``NaN``/``Infinity`` (not JSON) and nesting too deep
  to parse;
- :func:`load_npz` opens the archive without pickle and reads each array's
  header first: object arrays are refused, the declared shape must match the
  stored bytes, and the arrays must fit in memory, before anything is
  allocated; an empty, truncated or non-zip file is the reader's error;
- :func:`real_array`, :func:`index_array` and :func:`string_list` check an
  array's kind (complex, object, bool, text are refused where numbers are
  expected; indices must be integers within int64).
"""

from __future__ import annotations

import json
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import DtviewerError, os_error_message

#: the most a text input (markers, .cons, project) may hold
MAX_TEXT_BYTES = 64 << 20


def _where(path) -> str:
    return os.fspath(path)


def _open_error(exc: OSError, path, error: type[DtviewerError], what: str) -> DtviewerError:
    return error(f"cannot read the {what}: {os_error_message(exc, path)}.")


def read_bytes(path: str | os.PathLike, error: type[DtviewerError], what: str,
               max_bytes: int = MAX_TEXT_BYTES) -> bytes:
    """At most ``max_bytes`` of ``path``; a longer input is ``error`` (the file is not a ``what``)."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a folder, expected a {what} file.")
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise _open_error(exc, path, error, what) from None
    if len(data) > max_bytes:
        raise error(f"{path}: is larger than {max_bytes >> 20} MiB, far too large for a {what} file; "
                    "check the path.")
    return data


def read_text(path: str | os.PathLike, error: type[DtviewerError], what: str,
              max_bytes: int = MAX_TEXT_BYTES) -> str:
    """UTF-8 text of ``path`` (a byte-order mark is dropped), at most ``max_bytes``."""
    data = read_bytes(path, error, what, max_bytes)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: is not UTF-8 text (byte {exc.start}); a {what} file is text: save it "
                    "as UTF-8.") from None


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def parse_json(text: str, where: str, error: type[DtviewerError], what: str):
    """``json.loads`` that raises ``error`` (naming ``where``) for invalid JSON, ``NaN``/``Infinity``,
    numbers too long to convert and nesting too deep."""
    try:
        return json.loads(text, parse_constant=_no_constant)
    except RecursionError:
        raise error(f"{where}: nested too deeply to be a {what} file.") from None
    except ValueError as exc:   # json.JSONDecodeError, int digits limit, NaN/Infinity
        raise error(f"{where}: not a readable {what} file: not valid JSON ({' '.join(str(exc).split())}).") \
            from None


def read_json(path: str | os.PathLike, error: type[DtviewerError], what: str,
              max_bytes: int = MAX_TEXT_BYTES):
    """The JSON value in ``path`` (see :func:`read_text`, :func:`parse_json`)."""
    return parse_json(read_text(path, error, what, max_bytes), _where(path), error, what)


# ---------------------------------------------------------------------------
# .npz


def memory_bytes() -> int:
    """The machine's physical memory in bytes (a generous cap when it cannot be read)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 1 << 40


#: what numpy, zipfile and zlib raise for a damaged archive
_NPZ_ERRORS = (OSError, EOFError, ValueError, KeyError, IndexError, TypeError, struct.error, zlib.error,
               zipfile.BadZipFile, NotImplementedError, OverflowError, UnicodeDecodeError, MemoryError)


def _member_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo):
    """``(shape, dtype, data bytes declared by the zip)`` of one ``.npy`` member, from its header."""
    from numpy.lib import format as npformat

    with zf.open(info) as fh:
        version = npformat.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = npformat.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, _, dtype = npformat.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unknown .npy version {version}")
        header = fh.tell()
    return shape, dtype, info.file_size - header


def load_npz(path: str | os.PathLike, error: type[DtviewerError], what: str,
             fix: str = "save plain arrays with numpy.savez") -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` (``{name: array}``), read without pickle and checked first.

    Raises ``error`` naming the file: missing, a folder, empty, not a zip, a
    member that is not a plain ``.npy`` array (object arrays need pickle), a
    header whose shape does not match the stored bytes (truncated or forged),
    or arrays larger than the machine's memory.
    """
    path = Path(path)
    if not path.exists():
        raise error(f"{path}: no such file; check the path.")
    if path.is_dir():
        raise error(f"{path}: is a folder, expected a {what} (.npz).")
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise _open_error(exc, path, error, what) from None
    if size == 0:
        raise error(f"{path}: is empty (0 bytes); it is not a {what}: write it again ({fix}).")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(6)
    except OSError as exc:
        raise _open_error(exc, path, error, what) from None
    if magic == b"\x93NUMPY":
        raise error(f"{path}: holds a single array (a .npy file), not named arrays; {fix}.")
    total = 0
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            for info in infos:
                if info.is_dir():
                    continue
                shape, dtype, stored = _member_header(zf, info)
                if dtype.hasobject:
                    raise error(f"{path}: array {info.filename!r} holds Python objects, which dtviewer "
                                f"never unpickles; {fix}.")
                count = 1
                for d in shape:
                    count *= int(d)
                need = count * dtype.itemsize
                if need != stored:
                    raise error(f"{path}: array {info.filename!r} declares shape {tuple(shape)} "
                                f"({need} bytes) but stores {stored} bytes; the file is damaged: write it "
                                "again.")
                total += need
    except DtviewerError:
        raise
    except PermissionError as exc:
        raise _open_error(exc, path, error, what) from None
    except _NPZ_ERRORS as exc:
        raise error(f"{path}: not a readable .npz ({' '.join(str(exc).split()) or type(exc).__name__}); "
                    f"{fix}.") from None
    if total > memory_bytes():
        raise error(f"{path}: its arrays need {total / 2**30:.1f} GiB, more than this machine's memory "
                    f"({memory_bytes() / 2**30:.1f} GiB).")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except _NPZ_ERRORS as exc:
        raise error(f"{path}: not a readable .npz ({' '.join(str(exc).split()) or type(exc).__name__}); "
                    f"{fix}.") from None


def npz_keys(path: str | os.PathLike, error: type[DtviewerError], what: str = ".npz file") -> list[str]:
    """The array names of an ``.npz`` without loading them (errors as :func:`load_npz`)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such file; check the path.")
    try:
        with zipfile.ZipFile(path) as zf:
            return [n[:-4] if n.endswith(".npy") else n for n in zf.namelist()]
    except _NPZ_ERRORS as exc:
        raise error(f"{path}: not a readable .npz ({' '.join(str(exc).split()) or type(exc).__name__}).") \
            from None


# ---------------------------------------------------------------------------
# array kinds


def real_array(a, where: str, error: type[DtviewerError], name: str) -> np.ndarray:
    """``a`` as float64; refuses complex, boolean, text and object arrays (``error`` naming
    ``where`` and array ``name``)."""
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        kind = {"c": "complex numbers", "b": "booleans", "U": "text", "S": "bytes", "O": "objects",
                "M": "dates", "m": "time spans", "V": "records"}.get(a.dtype.kind, str(a.dtype))
        raise error(f"{where}: array {name!r} holds {kind} ({a.dtype}); it must hold real numbers.")
    with np.errstate(over="ignore", invalid="ignore"):
        return a.astype(np.float64)


def index_array(a, where: str, error: type[DtviewerError], name: str) -> np.ndarray:
    """``a`` as int64; refuses anything but integers, and values beyond int64."""
    a = np.asarray(a)
    if a.dtype.kind not in "iu":
        raise error(f"{where}: array {name!r} holds {a.dtype} values; it must hold integer indices.")
    if a.dtype.kind == "u" and a.size and int(a.max()) > np.iinfo(np.int64).max:
        raise error(f"{where}: array {name!r} holds indices beyond int64.")
    return a.astype(np.int64)


def string_list(a, where: str, error: type[DtviewerError], name: str) -> list[str]:
    """A 1-D text array as a list of ``str`` (bytes are decoded as UTF-8)."""
    a = np.asarray(a)
    if a.dtype.kind not in "US" or a.ndim > 1:
        raise error(f"{where}: array {name!r} must be a 1-D array of strings, got {a.dtype} {a.shape}.")
    items = np.atleast_1d(a).tolist()
    try:
        return [s.decode("utf-8") if isinstance(s, bytes) else str(s) for s in items]
    except UnicodeDecodeError:
        raise error(f"{where}: array {name!r} holds bytes that are not UTF-8 text.") from None


def string_scalar(a, where: str, error: type[DtviewerError], name: str) -> str:
    """A 0-d text array (how ``np.savez`` stores a string) as ``str``."""
    a = np.asarray(a)
    if a.dtype.kind not in "US" or a.ndim != 0:
        raise error(f"{where}: {name!r} must be a string, got {a.dtype} {a.shape}.")
    value = a.item()
    try:
        return value.decode("utf-8") if isinstance(value, bytes) else str(value)
    except UnicodeDecodeError:
        raise error(f"{where}: {name!r} is not UTF-8 text.") from None
