"""Marker pairs: source vertex <-> target vertex.

Two file formats:

- ``.cons`` (the public C implementation of Sumner & Popovic): the first line
  is the number of pairs, then one ``source, target`` pair per line, both
  0-based vertex indices.  ``#`` starts a comment to the end of its line
  (a whole line or after a pair); blank lines are skipped.  A marker's name is
  kept as its pair's comment, a JSON string (``12, 40  # "left ear"``), read
  back as its name; other comments are comments.  Markers without names are
  written without comments, as before.
- ``.json`` (dtviewer's own)::

      {"format": "dtviewer-markers", "version": 1,
       "markers": [{"source": 750, "target": 3386, "name": "nose"}, ...]}

  ``name`` is optional.  Names that repeat are numbered on reading (the second
  ``nose`` is read as ``nose (2)``), with a :class:`MarkerWarning`.

In both formats a vertex index (and the ``.cons`` pair count) is a whole number,
written ``300`` or, as some exporters write it, ``300.0`` (any number whose
value is whole); ``300.5``, NaN or infinity are refused naming the line or
the marker.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write, atomic_write_json
from .errors import DtviewerError, DtviewerWarning
from . import reading
from .meshio import on_used_vertices

JSON_FORMAT = "dtviewer-markers"
#: vertex indices are below this (far beyond any mesh, well within int64)
MAX_INDEX = 2 ** 53


class MarkerError(DtviewerError):
    """Bad marker input; the message names the file and the fix."""


class MarkerWarning(DtviewerWarning):
    """Marker input that was read, but changed (repeated names numbered)."""


def _whole_number(text: str) -> int | None:
    """The whole number ``text`` writes (``300``, ``300.0``, ``3e2``), else None (``300.5``, ``nan``)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        x = float(text)
    except ValueError:
        return None
    return int(x) if math.isfinite(x) and x == math.floor(x) else None


def number_repeated_names(names: list[str]) -> tuple[list[str], list[tuple[int, int, str]]]:
    """``names`` with each repeat of a name numbered: the first keeps it, the next become
    ``name (2)``, ``name (3)`` ..., skipping every name another marker has.  Names are compared
    without surrounding blanks (as regions are named after them); unnamed (``""``) markers are not
    repeats.  Returns the names and, per renamed marker, ``(first marker, marker, new name)``."""
    keys = [str(n).strip() for n in names]
    reserved = set(keys)
    first: dict[str, int] = {}
    taken: set[str] = set()
    out, renamed = list(names), []
    for i, key in enumerate(keys):
        if not key:
            continue
        if key not in first:
            first[key] = i
            taken.add(key)
            continue
        k = 2
        while f"{key} ({k})" in taken or f"{key} ({k})" in reserved:
            k += 1
        out[i] = f"{key} ({k})"
        taken.add(out[i])
        renamed.append((first[key], i, out[i]))
    return out, renamed


@dataclass
class Markers:
    """Marker pairs.

    Attributes
    ----------
    pairs : (k, 2) int64, columns (source vertex, target vertex), 0-based
    names : list[str] of length k ("" when unnamed)
    """

    pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    names: list[str] = field(default_factory=list)
    #: the file the markers were read from (:func:`load_markers`), for what is said of them; None
    #: for markers made otherwise (the viewer's, picked by hand).  Not part of their identity.
    path: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        try:
            pairs = np.asarray(self.pairs)
            if pairs.dtype.kind == "f" and pairs.size and not (np.isfinite(pairs).all()
                                                               and (pairs == np.round(pairs)).all()):
                raise TypeError
            if pairs.dtype.kind not in "iuf" and pairs.size:
                raise TypeError
            if pairs.size and np.abs(pairs.astype(np.float64)).max() > MAX_INDEX:
                raise OverflowError
            self.pairs = pairs.astype(np.int64).reshape(-1, 2)
        except (TypeError, ValueError, OverflowError):
            raise MarkerError(f"marker pairs must be (k, 2) integer vertex indices below {MAX_INDEX:.0e}, "
                              f"got {np.asarray(self.pairs, dtype=object).shape}") from None
        if not self.names:
            self.names = [""] * len(self.pairs)
        if len(self.names) != len(self.pairs):
            raise MarkerError(f"{len(self.names)} names for {len(self.pairs)} marker pairs")
        self.names = [str(n) for n in self.names]

    def __len__(self) -> int:
        return int(self.pairs.shape[0])

    @property
    def source(self) -> np.ndarray:
        """(k,) source vertex indices."""
        return self.pairs[:, 0]

    @property
    def target(self) -> np.ndarray:
        """(k,) target vertex indices."""
        return self.pairs[:, 1]

    def copy(self) -> "Markers":
        return Markers(self.pairs.copy(), list(self.names), self.path)

    def validate(self, n_source, n_target, where: str | os.PathLike | None = None) -> "Markers":
        """Raise :class:`MarkerError` on out-of-range indices, a vertex used twice on one side, or
        (when ``n_source`` / ``n_target`` is the mesh, not only its vertex count) a marker on a
        vertex no face uses.

        ``n_source``, ``n_target``: each the vertex count, or the mesh (anything with
        ``vertices`` and ``faces``).  A vertex no face uses is not on the surface: the fit would
        hold the source there (a stray point bends the whole map), so it is refused, unless it lies
        exactly on a used vertex (joined with it for the solves, :mod:`dtviewer.core.weld`)."""
        label = str(where) if where is not None else "markers"
        for col, side, mesh in ((0, "source", n_source), (1, "target", n_target)):
            n = int(mesh) if not hasattr(mesh, "faces") else int(len(mesh.vertices))
            idx = self.pairs[:, col]
            bad = np.flatnonzero((idx < 0) | (idx >= n))
            if bad.size:
                k = int(bad[0])
                counts = [int(m) if not hasattr(m, "faces") else int(len(m.vertices)) for m in (n_source, n_target)]
                swapped = bool(len(self.pairs)) and bool((self.pairs[:, 0] < counts[1]).all()
                                                         and (self.pairs[:, 1] < counts[0]).all())
                why = ("every index fits the other mesh: the columns are probably (target, source); write "
                       "each pair as source, target" if swapped else
                       "the markers belong to other meshes, or the file is 1-based (.cons is 0-based)")
                raise MarkerError(f"{label}: marker {k} uses {side} vertex {int(idx[k])}, but the {side} "
                                  f"mesh has {n} vertices (valid 0..{n - 1}); {why}.")
            uniq, counts = np.unique(idx, return_counts=True)
            if (counts > 1).any():
                v = int(uniq[counts > 1][0])
                rows = np.flatnonzero(idx == v).tolist()
                raise MarkerError(f"{label}: {side} vertex {v} is used by markers {rows}; each vertex may "
                                  "carry one marker: delete the duplicates.")
            if hasattr(mesh, "faces"):
                stray = np.flatnonzero(unused_vertices(mesh.vertices, mesh.faces, idx))
                if stray.size:
                    k = int(stray[0])
                    name = f" {self.names[k]!r}" if self.names[k] else ""
                    more = f" (and {stray.size - 1} more marker(s))" if stray.size > 1 else ""
                    raise MarkerError(f"{label}: marker {k}{name} is on {side} vertex {int(idx[k])}{more}, "
                                      f"which no face of the {side} mesh uses: it is not on the surface, "
                                      "so it cannot be matched (the fit would be pulled to it); move the "
                                      "marker to a vertex of the surface, or delete it.")
        return self


def unused_vertices(vertices: np.ndarray, faces: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``(len(idx),)`` bool: which of the vertices ``idx`` no face uses and that do not lie exactly on
    a vertex a face uses (such a copy is joined with it for the solves, :mod:`dtviewer.core.weld`)."""
    idx = np.asarray(idx, np.int64).reshape(-1)
    n = len(vertices)
    used = np.zeros(n, bool)
    F = np.asarray(faces).reshape(-1)
    used[F[(F >= 0) & (F < n)]] = True
    out = ~used[idx]
    if out.any():
        out &= ~on_used_vertices(vertices, used, idx)[0]
    return out


def read_cons(path: str | os.PathLike) -> Markers:
    """Read a ``.cons`` file (count line, then ``source, target`` 0-based pairs; ``#`` comments)."""
    path = Path(path)
    text = reading.read_text(path, MarkerError, ".cons marker")
    # (line number in the file, the line as written, its content before any '#', the comment after it)
    lines = [(no, ln.strip(), ln.split("#", 1)[0].strip(), ln.split("#", 1)[1].strip() if "#" in ln else "")
             for no, ln in enumerate(text.splitlines(), start=1)]
    lines = [ln for ln in lines if ln[2]]
    if not lines:
        raise MarkerError(f"{path}: is empty; a .cons file starts with the number of pairs.")
    no, raw, body, _ = lines[0]
    count = _whole_number(body)
    if count is None:
        raise MarkerError(f"{path}: line {no} {raw[:80]!r} should be the number of pairs, a whole number "
                          "(the first line that is not blank or a comment).")
    pairs, names = [], []
    for no, raw, body, comment in lines[1:]:
        parts = body.replace(",", " ").split()
        if len(parts) != 2:
            raise MarkerError(f"{path}: line {no} {raw[:80]!r} is not 'source, target' (two whole numbers; "
                              "'#' starts a comment).")
        pair = tuple(_whole_number(v) for v in parts)
        bad = next((v for v, n in zip(parts, pair) if n is None), None)
        if bad is not None:
            raise MarkerError(f"{path}: line {no} {raw[:80]!r}: {bad[:40]!r} is not a whole number; vertex "
                              "indices are whole numbers (300 or 300.0): correct the line.")
        if not all(0 <= v < MAX_INDEX for v in pair):
            raise MarkerError(f"{path}: line {no} {raw[:80]!r}: vertex indices are 0-based and "
                              "non-negative; this one cannot be a vertex of any mesh.")
        pairs.append(pair)
        names.append(_comment_name(comment))
    if len(pairs) != count:
        raise MarkerError(f"{path}: the first line says {count} pairs but {len(pairs)} follow; "
                          "fix the count.")
    return _named(path, pairs, names)


def _comment_name(comment: str) -> str:
    """The name a pair's comment holds (a JSON string, as :func:`write_cons` writes it), else ""."""
    if not comment.startswith('"'):
        return ""
    try:
        name = json.loads(comment)
    except ValueError:
        return ""
    return name if isinstance(name, str) else ""


def write_cons(path: str | os.PathLike, markers: Markers) -> None:
    """Write a ``.cons`` file atomically; a marker's name is its pair's comment, a JSON string on
    one line (``12, 40  # "left ear"``), which :func:`read_cons` reads back (no comment without a name)."""
    from .atomic import json_text

    def line(s, t, name):
        return f"{s}, {t}  # {json_text(name, str(path))}\n" if name else f"{s}, {t}\n"

    with atomic_write(path) as fh:
        fh.write(f"{len(markers)}\n")
        fh.write("".join(line(s, t, name) for (s, t), name in zip(markers.pairs.tolist(), markers.names)))


def read_json(path: str | os.PathLike) -> Markers:
    """Read dtviewer's JSON marker format."""
    path = Path(path)
    data = reading.read_json(path, MarkerError, "marker")
    if isinstance(data, dict):
        fmt, version = data.get("format"), data.get("version")
        if fmt is not None and fmt != JSON_FORMAT:
            raise MarkerError(f"{path}: its \"format\" is {fmt!r}, not {JSON_FORMAT!r}: it is not a dtviewer "
                              "marker file; pass the marker file (or remove the field).")
        if version is not None and not (isinstance(version, int) and not isinstance(version, bool)
                                        and version <= 1):
            raise MarkerError(f"{path}: marker format version {version!r}; this dtviewer reads version 1 "
                              "(the file was written by a newer one): update dtviewer, or save the markers "
                              "as version 1.")
    items = data.get("markers") if isinstance(data, dict) else data
    if not isinstance(items, list):
        raise MarkerError(f"{path}: expected an object with a 'markers' list.")
    pairs, names = [], []
    for i, item in enumerate(items):
        try:
            s, t = item["source"], item["target"]
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (s, t)):
                raise TypeError
        except (KeyError, TypeError):
            raise MarkerError(f"{path}: marker {i} needs integer 'source' and 'target' vertex "
                              "indices.") from None
        for key, v in (("source", s), ("target", t)):
            if isinstance(v, float) and not (math.isfinite(v) and v == math.floor(v)):
                raise MarkerError(f"{path}: marker {i} has {key!r} {v!r}, which is not a whole number; vertex "
                                  "indices are whole numbers (300 or 300.0): correct the entry.")
        if not all(0 <= v < MAX_INDEX for v in (s, t)):
            raise MarkerError(f"{path}: marker {i} uses vertex {s if not 0 <= s < MAX_INDEX else t}: vertex "
                              "indices are 0-based and non-negative; this one cannot be a vertex of any mesh.")
        pairs.append((int(s), int(t)))
        name = item.get("name", "")
        names.append(name if isinstance(name, str) else ("" if name is None else json.dumps(name)))
    return _named(path, pairs, names)


def _named(path, pairs: list, names: list[str]) -> Markers:
    """The markers read from ``path``, repeated names numbered (with a :class:`MarkerWarning`)."""
    names, renamed = number_repeated_names(names)
    if renamed:
        said = "; ".join(f"markers {a} and {b} are both named {names[a].strip()!r}: marker {b} is read as {n!r}"
                         for a, b, n in renamed[:3])
        more = f"; and {len(renamed) - 3} more" if len(renamed) > 3 else ""
        warnings.warn(f"{path}: {said}{more} (names must tell markers apart: "
                      "dtviewer check names regions after them); rename them in the file to choose other names.",
                      MarkerWarning, stacklevel=3)
    return Markers(np.array(pairs, np.int64).reshape(-1, 2), names)


def write_json(path: str | os.PathLike, markers: Markers) -> None:
    """Write dtviewer's JSON marker format atomically."""
    items = []
    for (s, t), name in zip(markers.pairs.tolist(), markers.names):
        item = {"source": s, "target": t}
        if name:
            item["name"] = name
        items.append(item)
    atomic_write_json(path, {"format": JSON_FORMAT, "version": 1, "markers": items}, indent=1)


def load_markers(path: str | os.PathLike, n_source=None, n_target=None) -> Markers:
    """Read ``.cons`` or ``.json`` by suffix; validate against the meshes (or their vertex counts)
    if given (:meth:`Markers.validate`)."""
    path = Path(path)
    if not path.exists():
        raise MarkerError(f"{path}: no such marker file; check the path.")
    suffix = path.suffix.lower()
    if suffix == ".json":
        markers = read_json(path)
    elif suffix in (".cons", ".txt"):
        markers = read_cons(path)
    else:
        raise MarkerError(f"{path}: unknown marker format {suffix!r}; use .cons or .json.")
    if n_source is not None and n_target is not None:
        markers.validate(n_source, n_target, path)
    markers.path = str(path)
    return markers


def save_markers(path: str | os.PathLike, markers: Markers) -> None:
    """Write ``.cons`` or ``.json`` by suffix, atomically."""
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        write_json(path, markers)
    elif suffix in (".cons", ".txt"):
        write_cons(path, markers)
    else:
        raise MarkerError(f"{path}: unknown marker format {suffix!r}; use .cons or .json.")
