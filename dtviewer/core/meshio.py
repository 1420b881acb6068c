"""Mesh and pose-sequence loading, validation and writing.

Meshes are loaded through trimesh with ``process=False, maintain_order=True``:
trimesh's default processing merges and reorders vertices, which silently
breaks marker indices and the vertex correspondence between poses.

A mesh is a pair of arrays: ``vertices (n, 3) float64`` and
``faces (m, 3) int64`` (0-based).  Every error raised here is a
``ValueError`` (:class:`MeshError`) whose message names the file and says how to
fix the input.
"""

from __future__ import annotations

import glob
import os
import re
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from .errors import DtviewerError, DtviewerWarning
from .names import text_name
from .obj_text import (_OBJ_COMMENT, _UINT_TEXT, _fixed_width_floats, _parse_numbers, _word_starts, _words_per_line,
                       clean_obj, fan_triangles, obj_logical_lines)
from .thread_warnings import ignored_warnings, recorded_warnings
from .weld import weld

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf")


class MeshError(DtviewerError):
    """Bad mesh input. The message names the file and the fix."""


class MeshWarning(DtviewerWarning):
    """Input was usable but was changed or is suspicious (triangulated, degenerate...)."""


@dataclass
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64, 0-based vertex indices
    name : str, a display name (the file stem when loaded from a file)
    path : Path or None
    surface : what the file holds besides its shape, read with it (a
        :class:`dtviewer.core.surface.Surface`: texture coordinates, materials, vertex colours, and
        what no export carries), matched to ``faces``; None without (or not loaded from a file).
        The exports write it; nothing reads the file again.
    surface_read : ``surface`` is what the file holds, read with the mesh (:func:`load_mesh`; kept by
        :meth:`copy`).  A mesh made from arrays with a ``path`` and no ``surface`` has not had its file
        read: an export reads the attributes from ``path`` then, only when the file's vertices and
        triangles are this mesh's (:func:`path_surface`), else says they are not
        exported.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "mesh"
    path: Path | None = None
    notes: list[str] = field(default_factory=list)
    surface: object = field(default=None, repr=False, compare=False)
    surface_read: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def copy(self, vertices: np.ndarray | None = None, name: str | None = None) -> "Mesh":
        return Mesh(
            self.vertices.copy() if vertices is None else vertices,
            self.faces.copy(),
            self.name if name is None else name,
            self.path,
            surface=self.surface,          # of the same faces
            surface_read=self.surface_read,
        )


@dataclass
class PoseSequence:
    """Poses of one mesh: same faces and vertex order as its reference.

    Attributes
    ----------
    vertices : (frames, n, 3) float64
    names : list[str], one per frame (the file stem, or ``<npz stem>-0001`` for frame 1 of an npz)
    paths : list[Path | None], the file each frame came from

    Frames are numbered from 1 wherever a person reads them (viewer, command line, manifest's
    ``frame``); index ``i`` of the arrays is frame ``i + 1`` (:func:`frame_label`).  The source
    reference is never a frame number: it is "the reference".
    """

    vertices: np.ndarray
    names: list[str]
    paths: list[Path | None]

    def __len__(self) -> int:
        return int(self.vertices.shape[0])

    def label(self, index: int) -> str:
        """``"frame 3 of 10 (horse-03)"`` for array index 2."""
        return frame_label(index, self.names[index], len(self))


def frame_label(index: int, name: str | None = None, total: int | None = None) -> str:
    """How a frame is named to a person: array ``index`` 0 is ``"frame 1"``; with ``total``
    ``"frame 1 of 10"``; with ``name`` ``"frame 1 (horse-01)"``."""
    text = f"frame {int(index) + 1}" + (f" of {int(total)}" if total is not None else "")
    return text + (f" ({name})" if name else "")


def _label(path) -> str:
    return str(path) if path is not None else "<array>"


# ---------------------------------------------------------------------------
# validation


#: the largest coordinate accepted: float32's range, which the outputs store (beyond it the
#: products in the solvers overflow too)
MAX_COORDINATE = 3.4028234663852886e38


def check_coordinates(vertices: np.ndarray, where: str, what: str = "vertices") -> None:
    """Raise :class:`MeshError` unless every coordinate of ``vertices (..., 3)`` is finite and within
    float32's range (the outputs are float32; larger values overflow in the solve)."""
    V = np.asarray(vertices)
    if V.size == 0:
        return
    flat = V.reshape(-1, 3)
    bad = ~np.isfinite(flat).all(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)
        raise MeshError(f"{where}: {idx.size} {what} have non-finite coordinates (NaN or inf), "
                        f"first at vertex {idx[0] % max(V.shape[-2], 1) if V.ndim > 1 else idx[0]}; fix or "
                        "remove them in the file.")
    big = float(np.abs(flat).max())
    if big > MAX_COORDINATE:
        raise MeshError(f"{where}: coordinates up to {big:.3g} are beyond float32's range "
                        f"({MAX_COORDINATE:.3g}), which dtviewer computes and writes; scale the coordinates down.")


def validate_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    source: str | os.PathLike | None = None,
    *,
    allow_unreferenced: bool = True,
) -> list[str]:
    """Check a mesh and return a list of non-fatal notes.

    Raises :class:`MeshError` for: no vertices or no faces, wrong shapes,
    non-finite coordinates, face indices out of range, faces repeating a
    vertex.  Zero-area triangles and unreferenced vertices are not fatal (the
    solvers handle them); they are reported in the returned notes and as a
    :class:`MeshWarning`.

    Parameters
    ----------
    vertices : (n, 3) array
    faces : (m, 3) integer array
    source : the file the mesh came from, named in messages
    """
    where = _label(source)
    V = np.asarray(vertices)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or V.shape[0] == 0:
        raise MeshError(f"{where}: the mesh has no vertices (expected an (n, 3) array, got {V.shape}); "
                        "check that the file is a triangle mesh and not empty.")
    if F.ndim != 2 or F.shape[0] == 0:
        raise MeshError(f"{where}: the mesh has no faces ({V.shape[0]} vertices only, e.g. a point "
                        "cloud); dtviewer needs a triangle mesh.")
    if F.shape[1] != 3:
        raise MeshError(f"{where}: faces must be triangles, got {F.shape[1]} corners per face; "
                        "triangulate the mesh first.")
    if not np.issubdtype(F.dtype, np.integer):
        raise MeshError(f"{where}: face indices must be integers, got {F.dtype}.")
    if V.dtype.kind not in "fiu":
        raise MeshError(f"{where}: vertex coordinates must be real numbers, got {V.dtype}.")
    check_coordinates(V, where)
    n = V.shape[0]
    if F.min() < 0 or F.max() >= n:
        row = int(np.flatnonzero((F < 0).any(1) | (F >= n).any(1))[0])
        raise MeshError(f"{where}: face {row} uses vertex index {F[row].tolist()} but the mesh has "
                        f"only {n} vertices (valid 0..{n - 1}); the file is truncated or its "
                        "indices are off.")
    rep = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    notes: list[str] = []
    if rep.any():
        notes.append(f"{int(rep.sum())} faces repeat a vertex (collapsed triangles), first face "
                     f"{int(np.flatnonzero(rep)[0])}; they carry no deformation and are handled as "
                     "degenerate")
    from .gradients import degenerate_faces

    degenerate = degenerate_faces(V, F) & ~rep
    if degenerate.any():
        notes.append(f"{int(degenerate.sum())} zero-area triangles (first face "
                     f"{int(np.flatnonzero(degenerate)[0])}); dtviewer regularizes them so no NaN "
                     "reaches the output")
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    if not used.all():
        msg = _unused_note(V, used)
        if not allow_unreferenced:
            raise MeshError(f"{where}: {msg}. Remove them from the file.")
        notes.append(msg)
    seam = coincident_vertices(V, np.flatnonzero(used))
    if seam is not None:
        k, (i, j) = seam
        notes.append(f"{k} vertices lie exactly on another vertex without sharing its triangles (first "
                     f"vertex {j} on vertex {i}): the surface is cut there (split at UV or normal seams, or "
                     "between materials, as glTF and some exporters write meshes); the transfer and the "
                     "correspondence join such vertices for the solve (one unknown per position, the result "
                     "copied to every copy), so the file's vertex order is kept and the cut stays closed (a cut that "
                     "must open, such as lips modelled as a slit: --keep-cuts, Transfer(keep_cuts=True))")
    for note in notes:
        warnings.warn(f"{where}: {note}", MeshWarning, stacklevel=3)
    return notes


def _unused_note(V: np.ndarray, used: np.ndarray) -> str:
    """What becomes of the vertices no face uses: they keep their reference position, but those
    lying exactly on a used vertex are joined with it for the solve (:mod:`dtviewer.core.weld`,
    bitwise equal coordinates) and move with the surface."""
    unused = np.flatnonzero(~used)
    on_used, w = on_used_vertices(V, used, unused)
    alone, joined = unused[~on_used], unused[on_used]
    parts = [f"{len(unused)} vertices are not used by any face"]
    if len(alone):
        parts.append(f"{len(alone)} (first vertex {int(alone[0])}) keep their reference position, "
                     "moved only by each pose's placement (--anchor)")
    if len(joined):
        j = int(joined[0])
        i = int(np.flatnonzero(used & (w.inverse == w.inverse[j]))[0])
        parts.append(f"{len(joined)} {'more ' if len(alone) else ''}(first vertex {j}, on vertex {i}) are at "
                     "the exact position of a used vertex and move with it, as the transfer joins vertices at "
                     "one position (with --keep-cuts, Transfer(keep_cuts=True), they keep their reference "
                     "position too)")
    return parts[0] + ": " + "; ".join(parts[1:])


def on_used_vertices(vertices: np.ndarray, used: np.ndarray, idx: np.ndarray):
    """``(on (len(idx),) bool, weld or None)``: which of the vertices ``idx`` lie exactly on a vertex
    of ``used`` (a ``(n,)`` bool mask), their positions grouped as the solves weld them
    (:func:`dtviewer.core.weld.weld`, bitwise equal coordinates), and that weld (None when no two
    vertices share a position: then none is on another)."""
    idx = np.asarray(idx, np.int64).reshape(-1)
    w = weld(np.asarray(vertices))
    if w is None:
        return np.zeros(len(idx), bool), None
    return np.bincount(w.inverse[used], minlength=w.n_welded)[w.inverse[idx]] > 0, w


def coincident_vertices(vertices: np.ndarray, among: np.ndarray | None = None
                        ) -> tuple[int, tuple[int, int]] | None:
    """``(count, (i, j))``: how many of the vertices ``among`` (default all) sit exactly on another
    of them (each duplicate counted once; ``j`` the first such, on ``i``), or ``None`` when none
    does.  Positions are grouped as the solves weld them (:func:`dtviewer.core.weld.weld`)."""
    V = np.asarray(vertices, np.float64)
    idx = np.arange(len(V)) if among is None else np.asarray(among, np.int64)
    if among is not None and (idx[1:] < idx[:-1]).any():
        idx = np.sort(idx)                                  # copies counted in vertex order
    w = weld(V if among is None else V[idx])
    if w is None:
        return None
    j = int(np.argmax(w.keep[w.inverse] != np.arange(len(idx))))   # the first copy after its position's first
    return len(idx) - w.n_welded, (int(idx[w.keep[w.inverse[j]]]), int(idx[j]))


# ---------------------------------------------------------------------------
# loading


_OBJ_ZERO_INDEX = re.compile(rb"(?m)^[ \t]*f[ \t](?:[^\n]*?[ \t])?-?0+(?=[/ \t\r\n]|$)")


def scan_obj(data: bytes, path) -> tuple[int, int]:
    """``(v lines, f lines)`` of an OBJ file's bytes; raises :class:`MeshError` for a face using
    vertex index 0 (OBJ indices start at 1: the file was written 0-based and would be misread).

    Independent of the parser, so it stays when the OBJ parser is replaced.
    """
    nv = data.count(b"\nv ") + data.count(b"\nv\t") + (data[:2] in (b"v ", b"v\t"))
    nf = data.count(b"\nf ") + data.count(b"\nf\t") + (data[:2] in (b"f ", b"f\t"))
    m = _OBJ_ZERO_INDEX.search(data)
    if m is not None:
        line = data.count(b"\n", 0, m.start()) + 1
        text = data[m.start():m.end() + 20].split(b"\n")[0].decode("utf-8", "replace").strip()
        raise MeshError(f"{path}: line {line} ({text!r}) uses vertex index 0, but OBJ indices start at 1: "
                        "the file looks 0-based. Write it with 1-based indices (add 1 to every face index).")
    return nv, nf


def _ply_header(fh, size: int, path) -> tuple[int | None, int | None]:
    """(vertices, faces) declared by a PLY header; :class:`MeshError` when the file is too small
    for them (truncated, or a header that would make the reader allocate far too much)."""
    sizes = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
             "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
             "double": 8, "float64": 8}
    elements: list[list] = []      # [name, count, min bytes per record]
    binary = False
    for _ in range(10000):
        line = fh.readline(4096)
        if not line:
            break
        words = line.split()
        if words[:1] == [b"end_header"]:
            break
        if words[:1] == [b"format"] and len(words) > 1:
            binary = words[1].startswith(b"binary")
        elif words[:1] == [b"element"] and len(words) >= 3:
            try:
                elements.append([words[1], int(words[2]), 0])
            except ValueError:
                return None, None
        elif words[:1] == [b"property"] and elements and len(words) >= 3:
            if words[1] == b"list" and len(words) >= 5:
                rec = sizes.get(words[2].decode("ascii", "replace"), 1) if binary else 2
            else:
                rec = sizes.get(words[1].decode("ascii", "replace"), 1) if binary else 2
            elements[-1][2] += rec
    header = fh.tell()
    counts = {e[0]: e[1] for e in elements}
    if any(e[1] < 0 for e in elements):
        raise MeshError(f"{path}: the PLY header declares a negative element count; the file is damaged.")
    need = sum(e[1] * max(e[2], 1) for e in elements) - (0 if binary else 1)
    if need > size - header:
        raise MeshError(f"{path}: the PLY header declares {counts.get(b'vertex', 0)} vertices and "
                        f"{counts.get(b'face', 0)} faces, at least {need} bytes of data, but the file has "
                        f"{size - header}; it is truncated or its header is wrong.")
    return counts.get(b"vertex"), counts.get(b"face")


def _declared_counts(path: Path, data: bytes) -> tuple[int | None, int | None]:
    """(vertex records, face records) as the file's bytes ``data`` state them: the OFF/PLY header
    (an OBJ's lines are counted by :func:`scan_obj`).  ``None`` where the format does not say (STL,
    glTF) or the file is odd.  Raises :class:`MeshError` for a header declaring more than the file
    holds."""
    import io

    suffix = path.suffix.lower()
    try:
        size = len(data)
        with io.BytesIO(data) as fh:
            if suffix == ".ply":
                return _ply_header(fh, size, path)
            if suffix == ".off":
                for _ in range(1000):
                    words = fh.readline(4096).split(b"#")[0].split()
                    if words and words[0].upper().endswith(b"OFF"):
                        words = words[1:]
                    if len(words) >= 2:
                        nv, nf = int(words[0]), int(words[1])
                        if nv < 0 or nf < 0 or 5 * nv + 7 * nf > size:
                            raise MeshError(f"{path}: the OFF header declares {nv} vertices and {nf} faces, "
                                            f"more than the file's {size} bytes can hold; it is truncated or "
                                            "its header is wrong.")
                        return nv, nf
    except MeshError:
        raise
    except (ValueError, IndexError):
        pass
    return None, None


def load_mesh(path: str | os.PathLike, *, validate: bool = True, join_stl_corners: bool = True) -> Mesh:
    """Load a triangle mesh, keeping the file's vertex order.

    Supported: OBJ, PLY, OFF, STL, GLB/glTF (a scene's meshes are joined in
    the file's node order, placed by their node transforms, with a warning).  Polygons with more than three corners are
    triangulated, with a :class:`MeshWarning`, the same way in every format: polygon by polygon in
    file order, each a fan from its first corner (:func:`fan_triangles`).

    Returns
    -------
    Mesh with ``vertices (n, 3) float64`` and ``faces (m, 3) int64``.

    Raises
    ------
    MeshError (a ValueError) naming the file: missing, unreadable, unknown
    format, or failing :func:`validate_mesh`.
    """
    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: no such file; check the path.")
    if path.is_dir():
        raise MeshError(f"{path}: is a folder, expected a mesh file ({', '.join(MESH_SUFFIXES)}).")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"{path}: unknown mesh format {suffix or '(no suffix)'!r}; "
                        f"use one of {', '.join(MESH_SUFFIXES)}.")
    not_regular = f"{path}: is not a regular file (a device or a pipe?); give a mesh file."
    if not path.is_file():
        raise MeshError(not_regular)
    # read once, by the descriptor checked: a path made a pipe after the check above would block
    try:
        data = _read_regular(path, not_regular)
    except OSError as exc:
        raise MeshError(f"{path}: cannot be read ({exc.strerror or exc}); check the path and the file's "
                        "permissions.") from None
    if suffix == ".ply":
        data = _ply_lf_header(data)       # header lines ending with CR alone: LF, in place
    from . import surface as attributes

    obj_text = None
    if suffix == ".obj":
        info: dict = {}
        fast, obj_text = _parse_obj_text(data, info=info)
        if fast is not None:
            V, F, ftext = fast
            polygons = ftext.count(b"\n") + (not ftext.endswith(b"\n"))
            return _read_mesh(path, V, F, [_triangulated(polygons, len(F))] if len(F) > polygons else [],
                              validate, attributes.obj_attributes(path, obj_text, F, len(V), info))
    gltf = None
    if suffix in (".glb", ".gltf"):
        read, gltf = _read_gltf(path, data)
        if read is not None:
            V, F, parts, unread, found = read
            notes = list(unread)
            if len(parts) > 1:
                shown = ", ".join(parts[:8]) + (f" and {len(parts) - 8} more" if len(parts) > 8 else "")
                notes.append(f"{len(parts)} meshes were joined into one, in the file's node order, each "
                             f"placed by its node's transform: {shown}")
            return _read_mesh(path, V, F, notes, validate, attributes.gltf_attributes(path, len(V), F, found))
    # the files the fast readers leave: OBJ indices and PLY/OFF headers are checked first
    declared_v, declared_f = scan_obj(obj_text, path) if obj_text is not None else _declared_counts(path, data)
    own = None
    if suffix in (".ply", ".off"):        # read once, in file order (trimesh reads what these leave)
        try:
            own = (_read_ply_polygons if suffix == ".ply" else _read_off_polygons)(path, data)
        except _Damaged as exc:           # refused, even when trimesh would read something from it
            raise MeshError(f"{path}: the {suffix[1:].upper()} data does not match its header: {exc}; "
                            "the file is truncated or damaged.") from None
    elif obj_text is not None:            # the OBJ lines the fast reader leaves: line by line
        own = _read_obj_lines(obj_text, path)
    if own is not None:
        V, counts, corners = own
        F = fan_triangles(counts, corners) if (counts != 3).any() else corners.reshape(-1, 3)
        declared_f = len(counts)          # the polygons read (an OBJ face may span lines: 'f \\')
    else:
        V, F = _trimesh_read(path, suffix, gltf, data)
    notes: list[str] = []
    if suffix == ".stl" and len(V) and join_stl_corners:
        V, F, msg = _merge_stl_corners(V, F)
        if msg:
            notes.append(msg)
    if declared_f is not None and len(F) > declared_f:
        notes.append(_triangulated(declared_f, len(F)))
    surface = None
    if suffix == ".obj":
        surface = attributes.obj_attributes(path, obj_text, F, len(V))
    elif suffix == ".ply":
        surface = attributes.ply_attributes(path, data, len(V), F)
    elif suffix in (".glb", ".gltf"):        # read by trimesh: its vertex order is not the accessors'
        surface = attributes.gltf_unmatched(path, len(V), F, gltf[0] if gltf else data)
    return _read_mesh(path, V, F, notes, validate, surface)


def _triangulated(faces: int, triangles: int) -> str:
    return (f"faces with more than three corners were triangulated ({faces} faces in the file became "
            f"{triangles} triangles)")


def path_surface(path, vertices: np.ndarray, faces: np.ndarray, *, stacklevel: int = 2) -> Surface | None:
    """The attributes of the file ``path`` for a mesh that was not read from it by
    :func:`load_mesh` (a :class:`Mesh` made from arrays with a ``path``): the file is read now, and its attributes are this mesh's only when the file's
    vertices and triangles, as ``load_mesh`` reads them, are ``vertices (n, 3)`` (to 1e-6 of their
    bounding box diagonal) and ``faces (m, 3)``.  A file that holds some that are not this mesh's,
    or that cannot be read, gives None and one warning line naming what is not exported; a file
    that holds none, or no file at ``path``, gives None without a word."""
    from .surface import _ATTRIBUTE_SUFFIXES, _UNREAD, _join

    path = Path(path)
    if path.suffix.lower() not in _ATTRIBUTE_SUFFIXES or not path.is_file():
        return None                       # no file there (a name only): nothing is known of attributes
    try:
        with recorded_warnings():         # what reading the shape says was said when it was made
            read = load_mesh(path, validate=False)
    except (ValueError, OSError) as exc:  # MeshError: gone, unreadable, damaged
        warnings.warn(f"{path}: {_UNREAD} are not exported (the mesh was not read from the file, which "
                      f"cannot be read now: {exc}); load the target from its file and export",
                      DtviewerWarning, stacklevel=stacklevel + 1)
        return None
    surface = read.surface
    if surface is None:
        return None
    V, F = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    why = None
    if read.vertices.shape != V.shape:
        why = f"it has {read.n_vertices} vertices, the mesh {len(V)}"
    elif read.faces.shape != F.shape or not np.array_equal(read.faces, F):
        why = (f"its {read.n_faces} triangles are not the mesh's" if read.faces.shape == F.shape else
               f"it has {read.n_faces} triangles, the mesh {len(F)}")
    else:
        size = float(np.linalg.norm(np.ptp(V, axis=0))) if len(V) else 0.0
        apart = float(np.abs(read.vertices - V).max(initial=0.0))
        if not apart <= 1e-6 * (size or 1.0):
            why = f"its vertices are not the mesh's (up to {apart:.3g} apart)"
    if why is None:
        return surface
    kinds = surface.carried() or list(surface.lost)
    if kinds:
        verb = "is" if len(kinds) == 1 and kinds[0].endswith("library") else "are"
        warnings.warn(f"{path}: {_join(kinds)} {verb} not exported (the mesh given with this file is not the "
                      f"file's: {why}; it changed since, or the mesh was edited; load the target from its "
                      "file and export)", DtviewerWarning, stacklevel=stacklevel + 1)
    return None


def _read_mesh(path: Path, V: np.ndarray, F: np.ndarray, notes: list[str], validate: bool,
               surface=None) -> Mesh:
    """The :class:`Mesh` a reader read: each of its ``notes`` (what it changed in the file's mesh)
    warned as a :class:`MeshWarning` naming the file, raised at :func:`load_mesh`'s caller, then
    the validation's notes added; ``surface``: its attributes, read from the same bytes."""
    for msg in notes:
        warnings.warn(f"{path}: {msg}", MeshWarning, stacklevel=3)
    if validate:
        notes = notes + validate_mesh(V, F, path)
    return Mesh(V, F, name=text_name(path.stem), path=path, notes=notes, surface=surface, surface_read=True)


_GLTF_TYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_GLTF_NORMALIZED = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


#: glTF extensions the reader applies: quantized attributes (normalized or plain integers, the
#: node's transform dequantizing them) and instances (each a copy of the node's mesh)
_GLTF_APPLIED = frozenset({"KHR_mesh_quantization", "EXT_mesh_gpu_instancing"})

#: glTF extensions that change no position, triangle or placement of the meshes read (materials,
#: textures, lights, cameras, metadata): a file requiring them is read as it is
_GLTF_HARMLESS = frozenset({
    "KHR_texture_transform", "KHR_texture_basisu", "EXT_texture_webp", "EXT_texture_avif", "MSFT_texture_dds",
    "KHR_lights_punctual", "EXT_lights_image_based", "KHR_materials_variants", "KHR_xmp_json_ld", "KHR_xmp",
    "KHR_techniques_webgl", "EXT_mesh_features", "EXT_structural_metadata", "CESIUM_primitive_outline",
    "KHR_animation_pointer"})


def _gltf_extension_read(name: str) -> bool:
    """Whether a glTF file requiring extension ``name`` is read as it shows: the reader applies it
    (:data:`_GLTF_APPLIED`) or it changes nothing read (:data:`_GLTF_HARMLESS`; every material
    extension, ``KHR_materials_*``).  Compressed meshes are refused before this is asked; any other
    extension may move or hide what is read, so a file requiring it is refused (as glTF says a reader
    must refuse one whose required extensions it does not support)."""
    return name in _GLTF_APPLIED or name in _GLTF_HARMLESS or name.startswith(("KHR_materials_", "ADOBE_materials_"))


def _gltf_matrix(node: dict) -> np.ndarray:
    """A glTF node's local transform (``matrix``, or translation @ rotation @ scale)."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T
    M = np.eye(4)
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    M[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    M[:3, :3] *= np.asarray(node.get("scale", (1.0, 1.0, 1.0)), np.float64)[None, :]
    M[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return M


def _read_gltf(path: Path, data: bytes) -> tuple[tuple[np.ndarray, np.ndarray, list[str], list[str]] | None,
                                                 tuple[bytes, dict[str, bytes]]]:
    """``(what :func:`_read_gltf_document` read of the file's bytes ``data``, or None, what was read
    from disk)``: None (trimesh reads it, or says what is wrong) for a document whose JSON is not
    shaped as glTF says (a number where an object belongs, a missing key...) or that this reader
    leaves to trimesh.  What was read is ``(the file's bytes, its buffers' files' bytes by uri)``,
    all trimesh is given: it opens no file itself (a path checked here could be another file, or a
    pipe, by the time it opened it)."""
    files: dict[str, bytes] = {}
    try:
        return _read_gltf_document(path, data, files), (data, files)
    except MeshError:
        raise
    except (LookupError, TypeError, ValueError, AttributeError):
        return None, (data, files)


def _read_regular(file: Path, refusal: str, length: int | None = None,
                  short: str | None = None) -> bytes:
    """The bytes of ``file`` (its first ``length`` when given), read from one descriptor opened
    without waiting (``O_NONBLOCK``: opening a pipe would wait for a writer, forever) and checked by
    that descriptor (``fstat``): the file read is the file checked, even when the path is made a
    pipe or a device between a check by name and the open.  :class:`MeshError` ``refusal`` for
    what is not a regular file (a device such as ``/dev/zero`` would fill the memory, a pipe would
    never end), ``short`` (formatted with ``size``) for one holding fewer than ``length`` bytes;
    OSError when it cannot be opened or read."""
    import stat

    fd = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
                 | getattr(os, "O_BINARY", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise MeshError(refusal)
        if length is not None and info.st_size < length:
            raise MeshError((short or refusal).format(size=info.st_size))
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        return fh.read() if length is None else fh.read(length)


#: a URI's scheme (``data:``, ``file:``, ``http:``; also a Windows drive, ``C:``)
_URI_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def _gltf_buffer_file(path: Path, index: int, buffer: dict) -> tuple[Path, int | None] | None:
    """``(file, byteLength)`` of a glTF buffer stored in a file of its own, checked before it is
    opened; None for a buffer without a file (the GLB's own chunk, a ``data:`` URI).  The URI
    must be a path relative to the .gltf's folder (it may go up, ``../shared/body.bin``: a file is
    only read, and only as many bytes as the buffer declares): no scheme (``file:``, ``http:``) and
    not absolute; :func:`_read_gltf_buffer` checks the file it opens.  :class:`MeshError` naming
    the file and the buffer."""
    uri = buffer.get("uri")
    if uri is None or uri.startswith("data:"):
        return None
    from urllib.parse import unquote

    name = unquote(uri)
    where = f"{path}: its buffer {index} ({uri!r})"
    if _URI_SCHEME.match(name) or Path(name).is_absolute() or name.startswith(("\\", "/")):
        raise MeshError(f"{where} is not a path relative to the .gltf; keep the .bin file next to the "
                        ".gltf (its uri the file's name), or export a .glb.")
    length = buffer.get("byteLength")
    if length is not None and (not isinstance(length, int) or isinstance(length, bool) or length < 0):
        raise MeshError(f"{where} declares byteLength {length!r}, not a byte count; the file is damaged.")
    return path.parent / name, length


def _read_gltf_buffer(path: Path, index: int, uri: str, file: Path, length: int | None) -> bytes:
    """The first ``length`` bytes (all when None) of the file of buffer ``index`` (``uri``, checked
    by :func:`_gltf_buffer_file`), opened once and checked by what was opened (:func:`_read_regular`):
    a regular file (not a device or a pipe, which would never end) holding at least the buffer's
    ``byteLength``.  :class:`MeshError` naming the file and the buffer."""
    where = f"{path}: its buffer {index} ({uri!r})"
    try:
        data = _read_regular(file, f"{where} is not a regular file (a device or a pipe?); give the .bin "
                             "file the exporter wrote, or export a .glb.", length,
                             f"{where} holds {{size}} bytes, fewer than the buffer's byteLength {length}; "
                             "the .bin file is truncated or belongs to another export.")
    except OSError:
        raise MeshError(f"{where} cannot be read; keep the .bin file next to the .gltf, or export a "
                        ".glb.") from None
    if length is not None and len(data) != length:
        raise MeshError(f"{where} ended before its byteLength {length}; the .bin file is truncated.")
    return data


def _read_gltf_document(path: Path, data: bytes, files: dict[str, bytes]
                        ) -> tuple[np.ndarray, np.ndarray, list[str], list[str]] | None:
    """Vertices, triangles and the names of the meshes joined, of a glTF/GLB file's default scene:
    every mesh a node of the scene uses, in the file's node order (depth first, children in their
    listed order), placed by its node's world transform (whose negative determinant, a mirror, makes
    the triangles' front clockwise, as glTF says: their corners are read reversed, ``a c b``); positions stored as normalized integers
    (KHR_mesh_quantization) are scaled back to [-1, 1] or [0, 1] as the format says.  The last item
    lists what the file holds that is not read (morph targets, skins, animations).  ``None``
    for what this reader leaves to trimesh (non-triangle primitives, a required extension
    other than quantization); sparse accessors are applied here (trimesh reads their base values only).
    ``data`` is the file's bytes; ``files`` gets the bytes of the buffers' files, by uri, for
    trimesh."""
    import base64
    import json

    chunks: list[bytes] = []
    try:
        if data[:4] == b"glTF":
            at = 12
            while at + 8 <= len(data):
                n, kind = struct.unpack_from("<II", data, at)
                chunks.append((kind, data[at + 8:at + 8 + n]))
                at += 8 + n
            doc = json.loads(next(c for k, c in chunks if k == 0x4E4F534A))
            glb_bin = next((c for k, c in chunks if k == 0x004E4942), None)
        else:
            doc = json.loads(data.decode("utf-8-sig"))
            glb_bin = None
    except (ValueError, StopIteration, struct.error):
        return None
    compressed = sorted(set(doc.get("extensionsRequired", []) + doc.get("extensionsUsed", []))
                        & {"KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression"})
    if compressed:                    # trimesh reads such meshes as zeros (with a log line)
        raise MeshError(f"{path}: its meshes are compressed ({', '.join(compressed)}), which dtviewer does "
                        "not decode; export the glTF without mesh compression.")
    # the buffers' files are checked and read here, once, for trimesh too (for what this reader
    # leaves): a path to a device or a pipe would never end.  Each buffer gets its own byteLength
    # of its file (buffers may share a file); trimesh gets the longest read of each file
    checked = [_gltf_buffer_file(path, i, b) for i, b in enumerate(doc.get("buffers", []))]
    read: dict[tuple[str, int | None], bytes] = {}        # by (uri, byteLength)
    for i, (b, file) in enumerate(zip(doc.get("buffers", []), checked)):
        if file is not None and (b["uri"], file[1]) not in read:
            got = read[b["uri"], file[1]] = _read_gltf_buffer(path, i, b["uri"], *file)
            if b["uri"] not in files or len(got) > len(files[b["uri"]]):
                files[b["uri"]] = got
    unknown = sorted(e for e in doc.get("extensionsRequired", []) if not _gltf_extension_read(e))
    if unknown:                       # glTF: a reader must refuse what it does not support of these
        s_ = "s" if len(unknown) > 1 else ""
        raise MeshError(f"{path}: requires the glTF extension{s_} {', '.join(unknown)}, which dtviewer does not "
                        f"read (it may change the meshes' shape or placement, so reading without it could be "
                        f"silently wrong); export the glTF without {'them' if s_ else 'it'}.")
    buffers: list[bytes | None] = []
    for b, file in zip(doc.get("buffers", []), checked):
        uri = b.get("uri")
        if uri is None:
            buffers.append(glb_bin)
        elif file is None:
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append(read[uri, file[1]])
    views, accessors = doc.get("bufferViews", []), doc.get("accessors", [])

    def damaged(index: int, what: str) -> MeshError:
        return MeshError(f"{path}: accessor {index} {what}; the file is truncated or damaged.")

    def stored(index: int, view_index: int, offset: int, dt: np.dtype, count: int, comps: int,
               strided: bool = True) -> np.ndarray:
        """``count`` rows of ``comps`` values of type ``dt`` of buffer view ``view_index`` from
        ``offset`` in it (at the view's byteStride when ``strided``), within the view and its buffer."""
        view = views[view_index]
        buf = buffers[view.get("buffer", 0)]
        stride = (view.get("byteStride") if strided else None) or dt.itemsize * comps
        start = view.get("byteOffset", 0) + offset
        extent = stride * max(count - 1, 0) + dt.itemsize * comps
        if buf is None or count < 0 or offset < 0 or start + extent > len(buf):
            raise damaged(index, "reaches past the end of its buffer")
        if offset + extent > view.get("byteLength", offset + extent):
            raise damaged(index, "reaches past the end of its buffer view")
        return np.ndarray((count, comps), dt, buffer=buf, offset=start, strides=(stride, dt.itemsize))

    def accessor(index: int, comps: int) -> np.ndarray:
        """The values of an accessor, its sparse substitutions applied (on its buffer view's values,
        or on zeros without one, as glTF says), normalized integers scaled back."""
        acc = accessors[index]
        dt = np.dtype(_GLTF_TYPES[acc["componentType"]])
        count = int(acc["count"])
        if "bufferView" in acc:
            out = stored(index, acc["bufferView"], acc.get("byteOffset", 0), dt, count, comps)
        elif "sparse" in acc:
            out = np.zeros((max(count, 0), comps), dt)
        else:
            raise LookupError                 # no values at all: trimesh says what is wrong
        if "sparse" in acc:
            sparse = acc["sparse"]
            n = int(sparse["count"])
            ind, val = sparse["indices"], sparse["values"]
            at = stored(index, ind["bufferView"], ind.get("byteOffset", 0),
                        np.dtype(_GLTF_TYPES[ind["componentType"]]), n, 1, strided=False).reshape(-1)
            if ind["componentType"] not in (5121, 5123, 5125) or (
                    n and (at.min() < 0 or at.max() >= count or (np.diff(at.astype(np.int64)) <= 0).any())):
                raise damaged(index, "has sparse indices that are not increasing indices of its values")
            out = out.copy()
            out[at] = stored(index, val["bufferView"], val.get("byteOffset", 0), dt, n, comps, strided=False)
        out = out.astype(np.float64) if dt.kind == "f" or acc.get("normalized") else out.astype(np.int64)
        if acc.get("normalized") and dt.kind in "iu":
            out = np.maximum(out / _GLTF_NORMALIZED[acc["componentType"]], -1.0)
        return out

    nodes, meshes = doc.get("nodes", []), doc.get("meshes", [])

    def leave() -> None:
        """None (trimesh reads the file), unless a node is instanced: trimesh would read one copy."""
        inst = next((n for n in nodes if "EXT_mesh_gpu_instancing" in (n.get("extensions") or {})), None)
        if inst is not None:
            raise MeshError(f"{path}: node {inst.get('name') or nodes.index(inst)!r} is instanced "
                            "(EXT_mesh_gpu_instancing) and the file has primitives dtviewer's glTF reader does not "
                            "read (not triangles, or with extensions of their own), which would be read as one "
                            "copy; export with the instances realized (applied) and as triangles.")
        return None

    def instances(i: int, node: dict) -> list[np.ndarray] | None:
        """The local transforms (T @ R @ S) of an instanced node's copies, in its accessors' order,
        or None for a node without EXT_mesh_gpu_instancing."""
        ext = (node.get("extensions") or {}).get("EXT_mesh_gpu_instancing")
        if ext is None:
            return None
        where = f"{path}: node {node.get('name') or i!r} has instance attributes (EXT_mesh_gpu_instancing)"
        try:                          # (not left to trimesh, which would read one copy)
            attrs = ext["attributes"]
            counts = {int(accessors[a]["count"]) for a in attrs.values()}
            n = next(iter(counts))
            t = accessor(attrs["TRANSLATION"], 3) if "TRANSLATION" in attrs else np.zeros((n, 3))
            q = accessor(attrs["ROTATION"], 4) if "ROTATION" in attrs else np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
            sc = accessor(attrs["SCALE"], 3) if "SCALE" in attrs else np.ones((n, 3))
        except MeshError:
            raise
        except (LookupError, TypeError, ValueError, AttributeError, StopIteration):
            raise MeshError(f"{where} that are not accessors of instances; the file is damaged.") from None
        if len(counts) != 1:
            raise MeshError(f"{where} of different counts {sorted(counts)}; the file is damaged.")
        return [_gltf_matrix({"translation": t[j].tolist(), "rotation": q[j].tolist(), "scale": sc[j].tolist()})
                for j in range(n)]

    scenes = doc.get("scenes", [])
    roots = scenes[doc.get("scene", 0)].get("nodes", []) if scenes else range(len(nodes))
    parts_v, parts_f, names = [], [], []
    parts_uv: list[np.ndarray | None] = []       # each part's TEXCOORD_0 and COLOR_0 (None: none)
    parts_colour: list[np.ndarray | None] = []
    parts_material: list[np.ndarray] = []        # each part's faces' glTF material (-1: none)
    parts_uv_faces: list[np.ndarray | None] = []  # a part's triangles' rows of its uv (None: its own)
    parts_object: list[np.ndarray] = []          # each part's faces' object (a dtviewer GLB's objects; -1: none)
    object_names: list[str] = []
    unread_attributes: dict[str, str] = {}
    morphs, skinned, instanced = 0, [], []
    normals, materials = False, bool(doc.get("materials"))

    def attribute(prim: dict, name: str, widths: tuple[int, ...], count: int) -> np.ndarray | None:
        """A primitive's ``TEXCOORD_0`` or ``COLOR_0`` (float: normalized integers scaled back), None
        without; one that cannot be read is said (:data:`unread_attributes`), not refused: the
        shape does not need it."""
        index = prim["attributes"].get(name)
        if index is None:
            return None
        kind = "texture coordinates" if name == "TEXCOORD_0" else "vertex colours"
        try:
            acc = accessors[index]
            width = {"VEC2": 2, "VEC3": 3, "VEC4": 4}.get(acc.get("type"))
            if width not in widths:
                raise ValueError(f"its type is {acc.get('type')!r}")
            A = accessor(index, width)
            if len(A) != count:
                raise ValueError(f"{len(A)} of them for {count} positions")
            if A.dtype.kind != "f":
                raise ValueError("they are integers that are not normalized")
            return A
        except (MeshError, LookupError, TypeError, ValueError, AttributeError) as exc:
            unread_attributes.setdefault(kind, f"its {name} (accessor {index}) cannot be read: {exc}")
            return None

    offset = 0
    stack = [(r, np.eye(4)) for r in reversed(list(roots))]
    seen = set()
    while stack:
        i, parent = stack.pop()
        if i in seen:
            continue
        seen.add(i)
        node = nodes[i]
        M = parent @ _gltf_matrix(node)
        mesh = _gltf_objects_mesh(node, nodes, meshes)     # a dtviewer GLB's objects: its target, one mesh
        joined = mesh is not None
        if mesh is None and "mesh" in node:
            mesh = meshes[node["mesh"]]
        if mesh is not None:
            prims = []
            shared = {}           # primitives of one mesh sharing their vertices (one per material): one part
            counts: list[list[tuple[int, int]]] = []     # each part's (primitive, its triangles)
            for k, prim in enumerate(mesh.get("primitives", [])):
                if prim.get("mode", 4) != 4 or "POSITION" not in prim.get("attributes", {}) or \
                        not all(_gltf_extension_read(e) for e in prim.get("extensions") or {}):
                    return leave()
                attrs = prim["attributes"]
                key = (attrs["POSITION"], attrs.get("TEXCOORD_0"), attrs.get("COLOR_0"))
                P = prims[shared[key]][0] if key in shared else accessor(attrs["POSITION"], 3)
                if "indices" in prim:
                    T = accessor(prim["indices"], 1).reshape(-1)
                else:
                    T = np.arange(len(P))
                if T.size % 3 or (T.size and (T.min() < 0 or T.max() >= len(P))):
                    raise MeshError(f"{path}: mesh {mesh.get('name', node.get('mesh'))!r} has indices that "
                                    "are not triangles of its vertices; the file is damaged.")
                mat = prim.get("material")
                mats = np.full(T.size // 3, mat if isinstance(mat, int) and not isinstance(mat, bool) else -1,
                               np.int64)
                if key in shared:     # its triangles after the others' of those vertices
                    j = shared[key]   # (joined once after the loop: a GLB of thousands of objects'
                    prims[j][1].append(T.reshape(-1, 3))    # primitives is not a copy per primitive)
                    prims[j][4].append(mats)
                    counts[j].append((k, T.size // 3))
                    normals |= "NORMAL" in attrs
                    materials |= prim.get("material") is not None
                    continue
                shared[key] = len(prims)
                counts.append([(k, T.size // 3)])
                prims.append((P, [T.reshape(-1, 3)], attribute(prim, "TEXCOORD_0", (2,), len(P)),
                              attribute(prim, "COLOR_0", (3, 4), len(P)), [mats]))
                morphs += len(prim.get("targets", []))
                normals |= "NORMAL" in prim["attributes"]
                materials |= prim.get("material") is not None
            prims = [(P, T[0] if len(T) == 1 else np.concatenate(T), uv, colour,
                      mats[0] if len(mats) == 1 else np.concatenate(mats)) for P, T, uv, colour, mats in prims]
            prims, order = _gltf_target_order(mesh, prims, counts)
            objects = None                # a dtviewer GLB's objects: each face's (its primitive's node)
            if joined and len(prims) == 1:
                labels = np.repeat(np.asarray(mesh["objects"], np.int64) + len(object_names),
                                   [c for _, c in counts[0]])
                objects = labels if order is None else labels[order]
                object_names += mesh["object_names"]
            label = node.get("name") or mesh.get("name") or f"node {i}"
            copies = instances(i, node)
            if copies is not None:
                instanced.append((label, len(copies)))
            # an instanced node's copies one after another (instance 1's primitives, then 2's...),
            # each placed by its instance's transform, then by the node's
            for j, Mj in enumerate([M] if copies is None else [M @ C for C in copies]):
                mirrored = np.linalg.det(Mj[:3, :3]) < 0      # a mirroring node: its front faces are clockwise
                for k, (P, T, uv, colour, mats, uv_faces) in enumerate(prims):
                    parts_material.append(mats)
                    parts_object.append(np.full(len(T), -1, np.int64) if objects is None else objects)
                    parts_uv_faces.append(None if uv_faces is None else uv_faces[:, [0, 2, 1]] if mirrored else uv_faces)
                    parts_uv.append(uv)
                    parts_colour.append(colour)
                    parts_v.append(P @ Mj[:3, :3].T + Mj[:3, 3])
                    parts_f.append((T[:, [0, 2, 1]] if mirrored else T) + offset)
                    offset += len(P)
                    name = label if len(prims) == 1 else f"{label} (primitive {k})"
                    names.append(name if copies is None else f"{name} (instance {j + 1} of {len(copies)})")
            if "skin" in node and label not in skinned:
                skinned.append(label)
        if not joined:                 # (a joined node's children are its mesh)
            stack.extend((c, M) for c in reversed(node.get("children", [])))
    if not parts_v:
        return leave()
    unread = []
    if instanced:
        shown = ", ".join(f"{label!r} ({n} instances)" for label, n in instanced[:4])
        unread.append(f"{'its node' if len(instanced) == 1 else 'its nodes'} {shown}"
                      f"{f' and {len(instanced) - 4} more' if len(instanced) > 4 else ''} "
                      f"{'is' if len(instanced) == 1 else 'are'} instanced (EXT_mesh_gpu_instancing): each instance "
                      "was read as a copy of the mesh placed by the instance's transform and then the node's, the "
                      "copies one after another in the instances' order")
    if morphs:
        unread.append(f"its meshes have {morphs} morph target(s) (shape keys), which are not read: the base "
                      "shape is. To use the shapes or an animation's frames as poses, export one file per "
                      "frame or an .npz")
    if skinned:
        unread.append(f"{', '.join(skinned[:4])} {'is' if len(skinned) == 1 else 'are'} skinned: the mesh is "
                      "read in its bind pose, not posed by its skeleton. Export with the armature applied "
                      "(one file per pose)")
    if doc.get("animations") and not morphs and not skinned:
        unread.append("its animation is not played: the meshes are read at their nodes' static transforms. "
                      "Export one file per frame")
    found = {"uv": parts_uv, "colours": parts_colour, "normals": normals, "materials": materials,
             "unread": unread_attributes, "face_materials": np.concatenate(parts_material),
             "uv_faces": parts_uv_faces}
    if object_names:
        found["objects"], found["face_objects"] = object_names, np.concatenate(parts_object)
    if materials:
        from .looks import gltf_looks

        try:
            found["looks"] = gltf_looks(path, doc, buffers, views)
        except (LookupError, TypeError, ValueError, AttributeError) as exc:
            unread_attributes.setdefault("material looks", f"they cannot be read: {exc}")
    return np.concatenate(parts_v), np.concatenate(parts_f).astype(np.int64), names, unread, found


def _gltf_objects_mesh(node: dict, nodes: list, meshes: list) -> dict | None:
    """The one mesh of a dtviewer GLB of a target of several OBJ objects (see
    :func:`dtviewer.core.export.glb_object_groups`): the target's node, without a mesh, whose
    ``extras.objectNodes`` are its children, each a node of a mesh only (no transform, no children)
    whose primitives all share one set of vertices: their primitives one after another, with the
    target node's name and extras (its ``faceRuns``, ``seamCopiesOf``), read as the target they were
    written from.  None for any other node: a file edited since is read as it holds it."""
    extras = node.get("extras")
    if "mesh" in node or not isinstance(extras, dict) or "objectNodes" not in extras:
        return None
    kids = node.get("children")
    if not isinstance(kids, list) or not kids or extras["objectNodes"] != kids:
        return None
    prims, objects, names = [], [], []
    for c in kids:
        if not _whole(c) or c >= len(nodes) or not isinstance(nodes[c], dict):
            return None
        child = nodes[c]
        if set(child) - {"mesh", "name", "extras"} or not _whole(child.get("mesh")) or child["mesh"] >= len(meshes):
            return None
        more = meshes[child["mesh"]].get("primitives") if isinstance(meshes[child["mesh"]], dict) else None
        if not isinstance(more, list) or not all(isinstance(p, dict) for p in more):
            return None
        objects += [len(names)] * len(more)
        names.append(str(child.get("name", f"object {len(names) + 1}")))
        prims += more
    keys = {(a.get("POSITION"), a.get("TEXCOORD_0"), a.get("COLOR_0")) if isinstance(a, dict) else None
            for a in (p.get("attributes") for p in prims)}
    if len(keys) != 1 or None in keys:
        return None
    return {"name": node.get("name"), "primitives": prims, "extras": extras, "objects": objects,
            "object_names": names}


def _whole(x, low: int = 0) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= low


def triangles_digest(T: np.ndarray) -> str:
    """The digest a dtviewer GLB's ``extras.faceRunsOf`` holds of its primitives' triangles ``T
    (k, 3)`` one primitive after another (BLAKE2b-128 of them as little-endian int64, hex)."""
    import hashlib

    return hashlib.blake2b(np.ascontiguousarray(T, "<i8").tobytes(), digest_size=16).hexdigest()


def face_run_order(extras, counts: list[tuple[int, int]], T: np.ndarray) -> np.ndarray | None:
    """The target's face order from a dtviewer GLB mesh's ``extras`` (``faceRuns``: ``[[primitive,
    count], ...]``, see :func:`dtviewer.core.export.face_runs`): indices into the triangles ``T``
    of the primitives ``counts`` (``(primitive, its triangles)`` each, in the order they are
    concatenated into ``T``); None when the runs do not fit them exactly (not a list of pairs of
    whole numbers, counts of at least 1, each primitive's summing to its triangles), or the
    triangles are not those the runs were written for (``faceRunsOf``, :func:`triangles_digest`:
    a tool that reordered or re-indexed the triangles and kept the extras): such a file is read as
    it holds it."""
    runs = extras.get("faceRuns") if isinstance(extras, dict) else None
    if runs is None:
        return None
    if extras.get("faceRunsOf") != triangles_digest(T):
        return None
    own = dict(counts)                        # primitive -> its triangles
    if len(own) != len(counts):
        return None
    try:
        pairs = [(int(k), int(c)) for k, c in runs if _whole(k) and _whole(c, 1)]
        complete = bool(pairs) and len(pairs) == len(runs)
    except (TypeError, ValueError):
        return None
    taken: dict[int, int] = {}
    for k, c in pairs:
        taken[k] = taken.get(k, 0) + c
    if not complete or taken != own:
        return None
    nxt, at = {}, 0
    for k, c in counts:
        nxt[k] = at
        at += c
    order = []
    for k, c in pairs:
        order.append(np.arange(nxt[k], nxt[k] + c))
        nxt[k] += c
    return np.concatenate(order)


def _gltf_target_order(mesh: dict, prims: list, counts: list) -> tuple[list, np.ndarray | None]:
    """A mesh's parts (``(positions, triangles, uv, colours, materials)`` each) with the order of
    the target dtviewer exported it from given back, when its ``extras`` say it and fit exactly:
    ``faceRuns`` (``[[primitive, count], ...]``: the target's faces are ``count`` next triangles
    of that primitive, then the next run's...; written when a primitive per material reordered
    them) puts the triangles in the target's order, and ``targetVertices`` / ``seamCopiesOf``
    (the copies of vertices made at UV seams, appended after the target's ``n``) join each copy
    back into its vertex when the copy's position (and colour) is exactly its vertex's: the
    target's ``n`` vertices, its triangles, each corner's texture coordinate kept
    (``uv_faces``).  A mesh of more than one part, or extras that do not fit, are read as the
    file holds them.  Each part gets a sixth item, its triangles' rows of its uv (None: per
    vertex); with the parts, the order the runs gave (indices into the part's triangles as the
    primitives hold them; None: none applied)."""
    out = [(*p, None) for p in prims]
    extras = mesh.get("extras")
    if not isinstance(extras, dict) or len(prims) != 1:
        return out, None
    P, T, uv, colour, mats, _ = out[0]
    order = face_run_order(extras, counts[0], T)
    if order is not None:
        T, mats = T[order], mats[order]
    n, copies = extras.get("targetVertices"), extras.get("seamCopiesOf")
    if _whole(n, 1) and isinstance(copies, list) and all(_whole(c) for c in copies) and n + len(copies) == len(P):
        src = np.asarray(copies, np.int64)
        if (not len(src) or src.max() < n) and np.array_equal(P[n:], P[src]) and (
                colour is None or np.array_equal(colour[n:], colour[src])):
            uv_faces = T if uv is not None else None
            full = np.concatenate([np.arange(n), src])
            return [(P[:n], full[T], uv, None if colour is None else colour[:n], mats, uv_faces)], order
    return [(P, T, uv, colour, mats, None)], order


#: why an STL pose must hold the reference's triangles in its order, and what to do
_STL_WHY = ("an STL stores each triangle's corners without vertex numbers, so a pose's vertices are known only "
            "through the reference's triangles, in their order, with their corners in their order; matching the "
            "corners to the reference's vertices any other way (by the mesh's shape) can pick the wrong vertex "
            "(a quad split on its other diagonal holds the triangles of the quad turned by one corner and split "
            "as the reference, their corners turned; a symmetric mesh matches itself turned), so it is not guessed.")
_STL_FIX = ("Export the poses as OBJ, PLY or glTF, which keep the vertex numbers (their polygons may be split "
            "another way), or as STL from the reference mesh triangulated as dtviewer reads it (triangulate the "
            "reference, save it as the reference, and export its poses without reordering the triangles).")


def _stl_pose(path: Path, reference: Mesh) -> Mesh:
    """A pose stored as STL, its vertices taken through the reference's faces: STL keeps each
    triangle's corners on their own, in the order of the triangles, so vertex ``v`` of the pose is
    the corner where ``v`` first appears in the reference's faces (whatever format the reference
    is in).  Joining corners by position instead would join two vertices that touch in this pose
    (lips closed, a hand on a hip) and change the vertex count.  Every corner of a vertex must be at
    the same position, else the triangles are not the reference's, in its order."""
    raw = load_mesh(path, validate=False, join_stl_corners=False)
    Fr = reference.faces
    if raw.n_faces != len(Fr):
        raise MeshError(f"{path}: has {raw.n_faces} triangles but the reference {_label(reference.path)} has "
                        f"{len(Fr)}; {_STL_WHY} {_STL_FIX}")
    corners = raw.vertices[raw.faces].reshape(-1, 3)          # (3 m, 3) in the triangles' order
    flat = Fr.ravel()
    first = np.full(reference.n_vertices, -1, np.int64)
    first[flat[::-1]] = np.arange(len(flat) - 1, -1, -1)     # each vertex's first corner
    unused = first < 0
    V = np.where(unused[:, None], reference.vertices, corners[np.maximum(first, 0)])
    apart = np.flatnonzero((corners != V[flat]).any(axis=1))
    if len(apart):
        k = int(apart[0])
        w = weld(corners)
        joined = len(corners) if w is None else w.n_welded
        used = len(np.unique(flat))
        hint = (f" (its corners join into {joined} vertices at distinct positions, as many as the reference uses: "
                "most likely the reference's mesh with its polygons split into triangles another way, or its "
                "triangles or their corners in another order)" if joined == used else "")
        raise MeshError(f"{path}: triangle {k // 3} puts vertex {int(flat[k])} of the reference at "
                        f"{corners[k].tolist()}, an earlier triangle at {V[flat[k]].tolist()}: the triangles are "
                        f"not the reference's in its order{hint}; {_STL_WHY} {_STL_FIX}")
    return Mesh(V, Fr, name=text_name(path.stem), path=path)


def _merge_stl_corners(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, str | None]:
    """An STL's triangles with their corners shared: STL stores each triangle's three corners on
    their own (no vertex list, no connectivity), so corners at exactly the same position are made one
    vertex, numbered in the order they first appear.  Without this a surface is a heap of loose
    triangles, which no smoothness term connects."""
    w = weld(V)                                             # grouped by position as the solves weld
    if w is None:
        return V, F, None
    return (V[w.keep], w.faces(F), f"STL stores each triangle's corners separately: its {len(V)} corners were "
            f"joined into {w.n_welded} vertices where their positions are equal (numbered in the order they "
            "first appear), so that the triangles form one surface")


def _trimesh_read(path: Path, suffix: str, gltf: tuple[bytes, dict[str, bytes]] | None = None,
                  data: bytes | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, faces)`` as trimesh reads the file; :class:`MeshError` naming the file when it
    cannot.  ``gltf``: a glTF's bytes and its buffers' files' bytes by uri (:func:`_read_gltf`),
    which trimesh reads from memory, opening no file; ``data``: the file's bytes, likewise (read
    from ``path`` when None).  trimesh's log records (a traceback for what
    it tried first, "failed to extract face_normals" of a valid STL) are not printed: a logger of
    its own without a handler went to Python's last-resort handler, stderr; an application that
    configures logging still gets them."""
    import io
    import logging

    import trimesh

    log = logging.getLogger("trimesh")
    if not any(isinstance(h, logging.NullHandler) for h in log.handlers):
        log.addHandler(logging.NullHandler())
    try:
        with ignored_warnings():     # not catch_warnings: it would silence every thread (a Dask worker's)
            if gltf is not None:
                from trimesh.resolvers import ZipResolver

                data, resolver = gltf[0], ZipResolver(gltf[1])
            else:
                data, resolver = path.read_bytes() if data is None else data, None
                if suffix == ".off" and b"#" in data:   # OFF comments run from '#' to the end of the
                    data = _OBJ_COMMENT.sub(b"", data)  # line, also after a record
            loaded = trimesh.load(io.BytesIO(data), file_type=suffix[1:], resolver=resolver, process=False,
                                  maintain_order=True)
    except IndexError as exc:
        raise MeshError(f"{path}: a face uses a vertex index beyond the vertex list ({exc}); the file "
                        "is truncated or its indices are off.") from None
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshError(f"{path}: could not be read as {suffix[1:].upper()} ({exc}); "
                        "check that the file is a valid mesh.") from None
    try:
        return _trimesh_arrays(loaded, path)
    except MeshError:
        raise
    except Exception as exc:  # what trimesh parsed is inconsistent (e.g. a vertex with 2 coordinates)
        raise MeshError(f"{path}: could not be read as {suffix[1:].upper()} ({' '.join(str(exc).split())}); "
                        "check that every vertex has three coordinates and the file is a valid mesh.") from None


def _trimesh_arrays(loaded, path) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (n, 3) float64, faces (m, 3) int64)`` of what trimesh loaded (a scene's geometries
    concatenated in file order)."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)] if loaded.geometry else []
        if not geoms:
            raise MeshError(f"{path}: the file holds no triangle mesh (no vertices or no faces); "
                            "check that it is a non-empty triangle mesh.")
        offsets = np.cumsum([0] + [len(g.vertices) for g in geoms])
        V = np.concatenate([g.vertices for g in geoms])
        F = np.concatenate([g.faces + o for g, o in zip(geoms, offsets)])
    elif isinstance(loaded, trimesh.Trimesh):
        V, F = np.asarray(loaded.vertices), np.asarray(loaded.faces)
    else:
        raise MeshError(f"{path}: holds a {type(loaded).__name__}, not a triangle mesh "
                        "(point clouds and lines cannot be deformed).")
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"{path}: the vertices read have shape {V.shape}, not (n, 3); check that every "
                        "vertex has three coordinates.")
    if F.size and (F.ndim != 2 or F.shape[1] != 3 or F.dtype.kind not in "iu"):
        raise MeshError(f"{path}: the faces read have shape {F.shape} ({F.dtype}), not (m, 3) integer "
                        "indices; check the face records.")
    F = F.astype(np.int64) if F.size else np.zeros((0, 3), np.int64)
    return V, F


def _checked_polygons(counts: list, corners: list, n_vertices: int):
    """``(counts, corners)`` as arrays, or None when a polygon has fewer than three corners or a
    corner is not a vertex (the caller then leaves the file to the reader that reports it)."""
    try:
        counts_a = np.asarray(counts, np.int64)
        corners_a = np.asarray(corners, np.int64)
    except OverflowError:                 # an index beyond int64 is beyond the vertices
        return None
    if not len(counts_a) or counts_a.min() < 3 or corners_a.min() < 0 or corners_a.max() >= n_vertices:
        return None
    return counts_a, corners_a


#: numbers a ``v`` line may hold: x y z, then w (a rational weight) or r g b colours, or both
_OBJ_VERTEX_NUMBERS = (3, 4, 6, 7)


def _read_obj_lines(text: bytes, path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(vertices (n, 3) float64, corner counts, 0-based corners)`` of a cleaned OBJ text (see
    :func:`clean_obj`), read line by line: the reader of the files the fast one leaves
    (polygons, colours, lines it does not take), and the reference it is tested against.

    Each ``v`` line is one vertex: x y z, optionally followed by w or by r g b colours (which are
    not read); each ``f`` (or the old ``fo``) line is one polygon of three or more corners, each
    corner's vertex its first number (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``, in any mix; a
    negative one is relative, ``-1`` the last vertex before the face); a line ending with ``\\``
    continues on the next; other lines (texture coordinates, normals,
    groups, materials, lines, curves) do not change the mesh.  :class:`MeshError` naming the file and
    the line for a line it cannot read exactly: a vertex of another count of numbers, a face of fewer
    than three corners, a corner that is not a vertex, a vertex or face line whose keyword is
    written in another case (``F``, ``V``: OBJ's keywords are lower case, and read as an unknown
    keyword, as other readers do, the face or vertex would silently be left out)."""
    vertices: list[list[float]] = []
    counts: list[int] = []
    corners: list[int] = []
    face_lines: list[int] = []
    unknown: dict[bytes, int] = {}          # lines of keywords OBJ does not have, by keyword
    cased = None                            # the first line of a mesh keyword in other case ('F')

    def refuse(no: int, line: bytes, what: str, fix: str):
        shown = line.decode("utf-8", "replace").strip()
        shown = shown if len(shown) <= 80 else shown[:77] + "..."
        return MeshError(f"{path}: line {no} ({shown!r}) {what}; {fix}.")

    for no, line in obj_logical_lines(text):
        words = line.split()
        if not words:
            continue
        key = words[0]
        if key == b"v":
            try:
                xyz = [float(w) for w in words[1:]]
            except ValueError:
                raise refuse(no, line, "is a vertex with a word that is not a number",
                             "fix the line (a vertex is 'v x y z')") from None
            if len(xyz) not in _OBJ_VERTEX_NUMBERS:
                raise refuse(no, line, f"is a vertex with {len(xyz)} numbers, not x y z (optionally "
                             "followed by w or by r g b colours)",
                             "fix the line: read as it is, it would move coordinates into the wrong vertex")
            vertices.append(xyz[:3])
        elif key in (b"f", b"fo"):
            try:
                idx = [int(w.split(b"/", 1)[0]) for w in words[1:]]
            except ValueError:
                raise refuse(no, line, "is a face with a corner whose vertex index is not a whole number",
                             "fix the line (a face is 'f v1 v2 v3 ...', each corner v, v/vt, v//vn or "
                             "v/vt/vn)") from None
            if len(idx) < 3:
                raise refuse(no, line, f"is a face of {len(idx)} corner{'s' * (len(idx) != 1)}, fewer than "
                             "three", "remove the line or give the face its corners")
            if min(idx) < 0:                # relative: -1 is the last vertex before the face line
                k = min(idx)
                if len(vertices) + 1 + k < 1:
                    raise refuse(no, line, f"uses vertex {k}, counted back from the face, but only "
                                 f"{len(vertices)} vertices come before it",
                                 "the file is truncated or its indices are off")
                idx = [len(vertices) + 1 + c if c < 0 else c for c in idx]
            counts.append(len(idx))
            corners.extend(idx)
            face_lines.append(no)
        elif key not in _OBJ_KEYWORDS:
            unknown[key] = unknown.get(key, 0) + 1
            if key.lower() in _OBJ_MESH_KEYWORDS and cased is None:
                cased = (no, line)
    if not vertices or not counts:
        raise MeshError(_no_obj_mesh(path, len(vertices), len(counts), unknown))
    if cased is not None:                   # 'F' next to 'f' lines: the reader would leave it out
        no, line = cased
        key = line.split()[0].decode("utf-8", "replace")
        what, others = ("vertex", "vertices") if key.lower() == "v" else ("face", "faces")
        raise refuse(no, line, f"is a {key!r} line, a keyword OBJ does not have (its keywords are lower "
                     f"case, and the file's other {others} are {key.lower()!r} lines): read as it is, "
                     f"this {what} would be left out of the mesh", f"write {key.lower()!r} for {key!r}")
    V = np.array(vertices, np.float64)
    try:
        C = np.array(corners, np.int64)
        wrong = np.flatnonzero((C < 1) | (C > len(V)))
        bad = int(wrong[0]) if len(wrong) else None
    except OverflowError:                   # an index beyond int64 is beyond the vertices
        bad = next(k for k, c in enumerate(corners) if not 1 <= c <= len(V))
    if bad is not None:
        face = int(np.searchsorted(np.cumsum(counts), bad, side="right"))
        no = face_lines[face]
        raise refuse(no, text.split(b"\n")[no - 1], f"uses vertex {corners[bad]}, but the file has {len(V)} vertices",
                     "the file is truncated or its indices are off")
    return V, np.array(counts, np.int64), C - 1


#: the keywords of the lines that make the mesh; one written in other case (``F``, ``V``) is refused
_OBJ_MESH_KEYWORDS = frozenset((b"v", b"f", b"fo"))

#: the keywords of OBJ's lines (geometry, free-form, grouping, display); a line of another keyword
#: does not change the mesh, but is named when the file holds no mesh
_OBJ_KEYWORDS = frozenset(b"v vt vn vp f fo l p g o s mg usemtl mtllib usemap maplib cstype deg bmat step "
                          b"curv curv2 surf parm trim hole scrv sp end con bevel c_interp d_interp lod "
                          b"shadow_obj trace_obj ctech stech call csh".split())


def _no_obj_mesh(path, n_vertices: int, n_faces: int, unknown: dict[bytes, int]) -> str:
    """The refusal of an OBJ text without vertices or faces, naming the lines of unknown keywords
    that may hold them (``F`` for ``f``: OBJ's keywords are lower case)."""
    missing = [(what, k) for what, k, n in (("vertices", "v", n_vertices), ("faces", "f", n_faces)) if not n]
    msg = (f"{path}: the file holds no triangle mesh (no {' and no '.join(w for w, _ in missing)}: "
           f"no {' or '.join(repr(k) for _, k in missing)} lines)")
    if not unknown:
        return msg + "; check that it is a non-empty triangle mesh."
    seen = sorted(unknown.items(), key=lambda kv: -kv[1])
    shown = ", ".join(f"{n} {k.decode('utf-8', 'replace')[:20]!r} line{'s' * (n != 1)}" for k, n in seen[:5])
    msg += f"; the file has {shown}{f' and lines of {len(seen) - 5} more keywords' if len(seen) > 5 else ''}"
    cased = sorted({k.decode("utf-8", "replace") for k in unknown if k.lower() in (b"v", b"f")})
    if cased:
        fix = " and ".join(f"'{k.lower()}' for '{k}'" for k in cased)
        return msg + f"; OBJ keywords are lower case: write {fix}."
    return msg + ", keywords OBJ does not have; check that the file is an OBJ mesh (faces are 'f' lines, vertices 'v' lines)."


class _Damaged(MeshError):
    """A PLY or OFF file's data does not add up to what its header declares."""


_PLY_TYPES = {b"char": "i1", b"int8": "i1", b"uchar": "u1", b"uint8": "u1", b"short": "i2", b"int16": "i2",
              b"ushort": "u2", b"uint16": "u2", b"int": "i4", b"int32": "i4", b"uint": "u4", b"uint32": "u4",
              b"float": "f4", b"float32": "f4", b"double": "f8", b"float64": "f8"}


_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}

#: the list properties of a PLY ``face`` element that hold its corners
_PLY_CORNERS = (b"vertex_indices", b"vertex_index")


#: the PLY header's last line (not the words in a comment before it)
_PLY_END_HEADER = re.compile(rb"(?m)^end_header[ \t\r]*$")

#: a PLY header whose lines end with CR alone, to its ``end_header`` line's CR
_PLY_CR_HEADER = re.compile(rb"ply[ \t]*\r[^\n]*?\rend_header[ \t]*\r")


def _ply_lf_header(data: bytes) -> bytes:
    """A PLY file's bytes with a header whose lines end with CR alone (an old Mac file's; the PLY
    description has "carriage-return terminated lines") given LF line ends instead, byte for byte in
    place (the body, binary or ascii, untouched, and starting where it did: right after the CR of
    ``end_header``, also when its first byte is a LF); the same object otherwise."""
    if data.startswith(b"\xef\xbb\xbf"):
        return data[:3] + _ply_lf_header(data[3:]) if data[3:6] == b"ply" else data
    m = _PLY_CR_HEADER.match(data) if data[:3] == b"ply" and data[3:4] in b" \t\r" else None
    if m is None:
        return data
    return data[:m.end()].replace(b"\r", b"\n") + data[m.end():]


def _read_ply_polygons(path: Path, data: bytes | None = None):
    """``(vertices (n, 3) float64, corner counts, corners)`` of a PLY file's ``vertex`` element and
    its ``face`` element's ``vertex_indices`` lists, in file order; None when the file is not that
    plain case (the caller then leaves it to trimesh, which reports it); :class:`_Damaged` when its
    data does not add up to its header.  Whole elements are read at once (:func:`_ply_lists`)."""
    try:
        data = path.read_bytes() if data is None else data
        if data.startswith(b"\xef\xbb\xbf"):        # a text editor's byte order mark
            data = data[3:]
        header_end = _PLY_END_HEADER.search(data) if data.startswith(b"ply") else None
        if header_end is None:
            return None
        end = header_end.start()
        body_start = data.index(b"\n", end) + 1
        fmt, elements = None, []
        for line in data[:end].split(b"\n")[1:]:
            w = line.split()
            if not w or w[0] in (b"comment", b"obj_info"):
                continue
            if w[0] == b"format":
                fmt = w[1]
            elif w[0] == b"element":
                elements.append((w[1], int(w[2]), []))
            elif w[0] == b"property":
                if w[1] == b"list":
                    elements[-1][2].append((w[4], _PLY_TYPES[w[2]], _PLY_TYPES[w[3]]))
                else:
                    elements[-1][2].append((w[2], None, _PLY_TYPES[w[1]]))
            else:
                return None
        names = [e[0] for e in elements]
        if b"vertex" not in names or b"face" not in names:
            return None
        order = {b"binary_little_endian": "<", b"binary_big_endian": ">"}.get(fmt)
        if order is None and fmt != b"ascii":
            return None
        if any(p[0] in _PLY_CORNERS and ((p[1] or "")[:1] == "f" or p[2][0] == "f")
               for p in elements[names.index(b"face")][2]):
            return None                                     # float indices: trimesh's reading stands
    except (ValueError, KeyError, IndexError, OSError):
        return None
    try:
        body = data[body_start:]
        # the units the records are counted in: the body's bytes, or the ascii body's numbers
        units = np.frombuffer(body, np.uint8) if order is not None else np.fromstring(body, np.float64, sep=" ")
        pos = 0
        V = counts = corners = None
        for name, count, props in elements:
            if count < 0:
                return None
            label = name.decode("ascii", "replace")
            if all(p[1] is None for p in props):           # fixed-size records
                if order is None:
                    k = len(props)
                    rows = units[pos:pos + count * k]
                    if rows.size != count * k:
                        raise _Damaged(f"the {label} records end early")
                    rows = rows.reshape(count, k)
                    column = {p[0]: (rows[:, i], p[2]) for i, p in enumerate(props)}
                else:
                    dtype = np.dtype([(p[0].decode("ascii", "replace") + f"_{i}", order + p[2])
                                      for i, p in enumerate(props)])
                    if pos + count * dtype.itemsize > len(body):
                        raise _Damaged(f"the {label} records end early")
                    rows = np.frombuffer(body, dtype, count, pos)
                    column = {p[0]: (rows[dtype.names[i]], None) for i, p in enumerate(props)}
                pos += count * (len(props) if order is None else dtype.itemsize)
                if name == b"vertex":
                    if not all(c in column for c in (b"x", b"y", b"z")):
                        return None
                    # ascii numbers are stored as their declared type would hold them (float32...)
                    V = np.empty((count, 3))
                    for j, (c, t) in enumerate(column[k] for k in (b"x", b"y", b"z")):
                        V[:, j] = c if t is None else c.astype(t)
                continue
            wanted = _PLY_CORNERS if name == b"face" else (b"x", b"y", b"z") if name == b"vertex" else ()
            lists, pos = _ply_lists(units, body, pos, count, props, order, label, want=wanted)
            if name == b"vertex":             # a vertex with list properties (per-vertex lists)
                if not all(c in lists and not isinstance(lists[c], tuple) for c in (b"x", b"y", b"z")):
                    return None
                types = {p[0]: p[2] for p in props if p[1] is None}
                V = np.empty((count, 3))
                for j, c in enumerate((b"x", b"y", b"z")):
                    V[:, j] = lists[c] if order is not None else lists[c].astype(types[c])
            if name == b"face":
                key = next((k for k in _PLY_CORNERS if k in lists), None)
                if key is None:
                    return None
                counts, corners = lists[key]
        if V is None or counts is None:
            return None
        if pos != len(units):
            raise _Damaged(f"{'values' if order is None else 'bytes'} {pos} are what the header declares, "
                           f"but the data has {len(units)}")
    except _Damaged:
        raise
    except (ValueError, IndexError, OverflowError, struct.error) as exc:
        raise _Damaged(f"its values cannot be read as the header declares them ({' '.join(str(exc).split())})") from None
    checked = _checked_polygons(counts, corners, len(V))
    return None if checked is None else (V, *checked)


def _ply_lists(units: np.ndarray, body: bytes, pos: int, count: int, props: list, order: str | None,
               label: str, want: Sequence[bytes] = ()) -> tuple[dict, int]:
    """``({name: (counts int64, values int64)} for the list properties named in ``want``, and
    {name: values} for its scalar properties named in ``want`` (of their declared type; ascii:
    float64), end)`` of the ``count`` records of a PLY element with list properties, starting at
    ``pos`` of ``units`` (the body's bytes as uint8, ``order`` its byte order; or, ``order`` None,
    the ascii body's numbers).  When every record's lists have the first record's lengths (all triangles, all
    quads) the element is one structured array; else the records' starts are found by one pass
    over the list counts alone, and the values are taken from ``units`` all at once."""
    binary = order is not None

    def size(t: str) -> int:
        return np.dtype(t).itemsize if binary else 1

    def read(at: np.ndarray, t: str) -> np.ndarray:
        """The values of type ``t`` at the unit offsets ``at``."""
        if not binary:
            return units[at]
        dt = np.dtype(order + t)
        return units[at[:, None] + np.arange(dt.itemsize)].view(dt).reshape(-1)

    def whole(v: np.ndarray, what: str) -> np.ndarray:
        """``v`` as a flat int64 array; ascii numbers must be whole (beyond int64 they are clipped,
        still out of range)."""
        if binary:
            out = np.empty(v.shape, np.int64)
            out[...] = v                      # one pass, whatever the strides and byte order
            return out.reshape(-1)
        if not (np.isfinite(v).all() and (v == np.trunc(v)).all()):
            raise _Damaged(f"a {label} record's {what} is not a whole number")
        return np.clip(v, -2.0 ** 62, 2.0 ** 62).astype(np.int64)

    # a record: fixed properties, then for each list its length and its values; gaps[l] are the
    # units from the end of list l - 1 (or the record's start) to list l's length; a scalar is at
    # (the list it follows, -1 for the record's start; its units after that list's end)
    lists, gaps, fixed = [], [], 0
    scalars: dict = {}
    for name, ctype, itype in props:
        if ctype is None:
            if name in want and name not in scalars:
                scalars[name] = (len(lists) - 1, fixed, itype)
            fixed += size(itype)
        else:
            lists.append((name, ctype, itype))
            gaps.append(fixed)
            fixed = 0
    tail = fixed
    out: dict = {}
    if count == 0:
        empty = {n: np.zeros(0, order + t if binary else np.float64) for n, (_, _, t) in scalars.items()}
        return {**{n: (np.zeros(0, np.int64), np.zeros(0, np.int64)) for n, _, _ in lists if n in want},
                **empty}, pos
    # the first record's list lengths
    p, first = pos, []
    for g, (_, ctype, itype) in zip(gaps, lists):
        p += g
        n = int(whole(read(np.array([p]), ctype), "list length")[0])
        if n < 0:
            raise _Damaged(f"a {label} record has a list of {n} values")
        first.append(n)
        p += size(ctype) + n * size(itype)
    rec = p + tail - pos
    if pos + count * rec <= len(units):
        # every record like the first? (then the records are a plain array of them)
        if binary:
            fields, k = [], 0
            for i, (name, ctype, itype) in enumerate(props):
                if ctype is None:
                    fields.append((f"f{i}", order + itype))
                else:
                    fields += [(f"n{i}", order + ctype), (f"v{i}", order + itype, (first[k],))]
                    k += 1
            rows = np.frombuffer(body, np.dtype(fields), count, pos)
            lengths = [rows[f"n{i}"] for i, p_ in enumerate(props) if p_[1] is not None]
            values = [rows[f"v{i}"] for i, p_ in enumerate(props) if p_[1] is not None]
        else:
            rows = units[pos:pos + count * rec].reshape(count, rec)
            lengths, values, at = [], [], 0
            for g, n, (_, ctype, itype) in zip(gaps, first, lists):
                at += g
                lengths.append(rows[:, at])
                values.append(rows[:, at + 1:at + 1 + n])
                at += 1 + n
        if all((c == n).all() for c, n in zip(lengths, first)):
            for (name, _, _), n, v in zip(lists, first, values):
                if name in want:
                    out[name] = (np.full(count, n, np.int64), whole(v if binary else v.reshape(-1), "index"))
            if binary:                         # each scalar: its field of the records
                field = {p_[0]: f"f{i}" for i, p_ in reversed(list(enumerate(props))) if p_[1] is None}
                out.update({name: rows[field[name]] for name in scalars})
            elif scalars:                      # each scalar's column: the same in every record
                ends = np.cumsum([g + 1 + n for g, n in zip(gaps, first)])
                for name, (after, offset, _) in scalars.items():
                    out[name] = rows[:, (0 if after < 0 else int(ends[after])) + offset]
            return out, pos + count * rec
    # records of different lengths: each record's start from the previous one's list lengths
    sizes = [(size(ctype), size(itype)) for _, ctype, itype in lists]
    if binary:
        getters = [(lambda q: body[q]) if ctype == "u1" else
                   (lambda q, u=struct.Struct(order + _STRUCT[ctype]).unpack_from: u(body, q)[0])
                   for _, ctype, _ in lists]
    else:
        flat = units[pos:].tolist()
        getters = [lambda q: int(flat[q - pos])] * len(lists)
    starts = [[0] * count for _ in lists]
    if len(lists) == 1:                                    # the usual face element, in one addition a record
        (g,), ((cs, isz),), (get,), (at,) = gaps, sizes, getters, starts
        step = cs + tail + g
        p = pos + g
        if binary and lists[0][1] == "u1":
            for k in range(count):
                at[k] = p
                p += step + isz * body[p]
        else:
            for k in range(count):
                at[k] = p
                p += step + isz * get(p)
        end = p - g
    else:
        p = pos
        for k in range(count):
            for at, g, (cs, isz), get in zip(starts, gaps, sizes, getters):
                p += g
                at[k] = p
                p += cs + isz * get(p)
            p += tail
        end = p
    if end > len(units):
        raise _Damaged(f"the {label} records end early")
    for name, (after, offset, itype) in scalars.items():
        if after < 0:                                     # from the record's start
            at = np.asarray(starts[0], np.int64) - gaps[0] + offset
        else:                                             # from the end of the list before it
            cs, isz = sizes[after]
            first_at = np.asarray(starts[after], np.int64)
            at = first_at + cs + isz * whole(read(first_at, lists[after][1]), "list length") + offset
        out[name] = read(at, itype)
    for at, (name, ctype, itype), (cs, isz) in zip(starts, lists, sizes):
        at = np.asarray(at, np.int64)
        n = whole(read(at, ctype), "list length")
        if (n < 0).any():
            raise _Damaged(f"a {label} record has a list of {int(n.min())} values")
        if name not in want:
            continue
        # the values' units: a running sum of +1 at each list's first value and -1 after its last
        begin = at + cs - pos
        mark = np.zeros(end - pos + 1, np.int8)
        mark[begin] += 1
        mark[begin + n * isz] -= 1
        inside = np.cumsum(mark[:-1], dtype=np.int8).view(bool)
        v = units[pos:end][inside]
        out[name] = (n, whole(v.view(order + itype) if binary else v, "index"))
    return out, end


#: the bytes ``bytes.split`` separates words at, and those ``bytes.splitlines`` ends lines at
_BLANK = np.zeros(256, bool)
_BLANK[list(b" \t\n\r\x0b\x0c")] = True
_LINE_END = np.zeros(256, bool)
_LINE_END[list(b"\n\r")] = True


#: the OFF keywords whose vertex lines start with x y z: OFF with texture coordinates, colours or
#: normals after them (Geomview's ST, C, N prefixes; 4OFF's homogeneous and nOFF's n-dimensional
#: vertices are trimesh's)
_OFF_KEYWORD = re.compile(rb"^(?:ST)?C?N?OFF$", re.IGNORECASE)


def _read_off_polygons(path: Path, data: bytes | None = None):
    """``(vertices (n, 3) float64, corner counts, corners)`` of an OFF file, faces in file order;
    None when the file is not the plain case (the caller then leaves it to trimesh, which reports
    it); :class:`_Damaged` when its data does not add up to its header.  The file's numbers are read
    at once, and every record (non-blank line) is found by where its words start."""
    try:
        data = path.read_bytes() if data is None else data
        if data.startswith(b"\xef\xbb\xbf"):         # a text editor's byte order mark
            data = data[3:]
        if b"#" in data:
            data = _OBJ_COMMENT.sub(b"", data)
        a = np.frombuffer(data, np.uint8)
        blank = _BLANK[a]
        starts = np.flatnonzero(~blank & np.concatenate(([True], blank[:-1])))     # each word's first byte
        if not len(starts):
            return None
        first_end = int(starts[0]) + int(np.argmax(np.append(blank[starts[0]:], True)))
        if not _OFF_KEYWORD.match(data[starts[0]:first_end]):
            return None
        # the record (line) of each word, and each record's words
        line = np.searchsorted(np.flatnonzero(_LINE_END[a]), starts)
        new_record = np.concatenate(([True], line[1:] != line[:-1]))
        words = np.diff(np.append(np.flatnonzero(new_record), len(starts)))
        try:
            numbers = np.fromstring(data[first_end:], np.float64, sep=" ")  # every word after 'OFF'
        except ValueError:
            numbers = None
        if numbers is None or len(numbers) != len(starts) - 1:
            head = data[first_end:first_end + 4096].split()
            if len(head) >= 2 and min(int(head[0]), int(head[1])) >= 0:       # (else the header is not OFF's)
                raise _Damaged("a record is not numbers")
            return None
        counts_record = 0 if words[0] > 1 else 1                  # the counts follow OFF, or on the next line
        at = np.cumsum(words) - words - 1                          # each record's first number
        nv, nf = numbers[at[counts_record] + (counts_record == 0):][:2]
        if not (nv == int(nv) >= 0 and nf == int(nf) >= 0):
            return None
        nv, nf = int(nv), int(nf)
    except _Damaged:
        raise
    except (ValueError, IndexError, OverflowError, OSError):
        return None
    first = counts_record + 1
    if len(words) < first + nv + nf:
        # fewer lines than records: the records are not one per line (a whole file on one line).
        # OFF's vertices are free-format numbers; a face's colour runs to the end of its line, so
        # faces sharing a line are read only when they have no colour: every number then is one
        # the header's counts and the faces' corner counts account for
        keyword = data[starts[0]:first_end].upper()
        free = _off_free_format(numbers, nv, nf) if keyword == b"OFF" else None
        if free is None:
            raise _Damaged(f"it has {len(words) - first} vertex and face lines, fewer than the header's {nv + nf}, "
                           f"and its numbers are not exactly {nv} vertices (x y z) and {nf} faces (a corner count "
                           "and the corners, no colours) after the header's three counts")
        V, n, corners = free
        checked = _checked_polygons(n, corners, nv)
        return None if checked is None else (V, *checked)
    vw, fw = words[first:first + nv], words[first + nv:first + nv + nf]
    va, fa = at[first:first + nv], at[first + nv:first + nv + nf]
    if (vw < 3).any():
        k = int(np.flatnonzero(vw < 3)[0])
        raise _Damaged(f"vertex line {k + 1} has {int(vw[k])} numbers, fewer than three")
    V = numbers[va[:, None] + np.arange(3)].reshape(nv, 3)
    n = numbers[fa]
    if not (np.isfinite(n).all() and (n == np.trunc(n)).all() and (n >= 0).all()):
        raise _Damaged("a face line does not start with its number of corners")
    short = fw < 1 + n
    n = n.astype(np.int64) if not short.any() else n
    if short.any():
        k = int(np.flatnonzero(short)[0])
        raise _Damaged(f"face line {k + 1} has {int(fw[k]) - 1} corners, fewer than its {int(n[k])}")
    corners = numbers[np.repeat(fa + 1, n) + np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)]
    if not (np.isfinite(corners).all() and (corners == np.trunc(corners)).all()):
        raise _Damaged("a face's corner is not a whole number")
    checked = _checked_polygons(n, np.clip(corners, -2.0 ** 62, 2.0 ** 62).astype(np.int64), nv)
    return None if checked is None else (V, *checked)


def _off_free_format(numbers: np.ndarray, nv: int, nf: int):
    """``(vertices (nv, 3), corner counts, corners)`` of an OFF file's numbers after its keyword read
    as a stream, records not one per line: the three counts (vertices, faces, edges), ``3 nv``
    coordinates, then each face's corner count and corners, with nothing left over (no colours: a
    face's colour would run to the end of its line); None when they do not add up so."""
    vals = numbers[3 + 3 * nv:]
    if len(numbers) < 3 + 3 * nv or nf > len(vals) or not (np.isfinite(vals).all() and (vals == np.trunc(vals)).all()):
        return None
    V = numbers[3:3 + 3 * nv].reshape(nv, 3)
    k = int(vals[0]) if len(vals) else 0
    if k >= 0 and len(vals) == nf * (k + 1) and (nf == 0 or (vals[::k + 1] == k).all()):   # every face of k corners
        corners = vals.reshape(nf, k + 1)[:, 1:].reshape(-1)
        return V, np.full(nf, k, np.int64), np.clip(corners, -2.0 ** 62, 2.0 ** 62).astype(np.int64)
    counts, pos, total = np.empty(nf, np.int64), 0, len(vals)
    starts = np.empty(nf, np.int64)
    for i in range(nf):
        if pos >= total or not 0 <= vals[pos] < total - pos:
            return None
        counts[i], starts[i] = int(vals[pos]), pos + 1
        pos += 1 + counts[i]
    if pos != total:
        return None
    at = np.repeat(starts, counts) + np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    return V, counts, np.clip(vals[at], -2.0 ** 62, 2.0 ** 62).astype(np.int64)


def _read_obj_fast(path: Path, known_faces: tuple[bytes, np.ndarray] | None = None):
    """:func:`parse_obj_fast` of a file; None when it cannot be read that way (trimesh reads it,
    and reports read errors)."""
    try:
        data = _read_regular(path, "not a regular file")      # (load_mesh then says what it is)
    except (OSError, MeshError):
        return None
    return _parse_obj_text(data, known_faces)[0]


def _parse_obj_text(data: bytes, known_faces: tuple[bytes, np.ndarray] | None = None, info: dict | None = None):
    """``(parse_obj_fast's result or None, the text the slow reader should read)``.  Lines may
    end with LF, CRLF or (old Mac files) CR alone.  The plain case is parsed as it is (the fast parser refuses everything :func:`clean_obj` changes, so the
    cleaning is paid only by the files that need it)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if b"\r" in data and b"\n" not in data:       # old Mac line ends (CR alone)
        data = data.replace(b"\r", b"\n")
    fast = parse_obj_fast(data, known_faces, info)
    if fast is not None:
        return fast, data
    cleaned = clean_obj(data)
    fast = parse_obj_fast(cleaned, known_faces, info) if cleaned is not data else None
    return fast, cleaned


def as_mesh(obj, name: str = "mesh") -> Mesh:
    """A :class:`Mesh` from a Mesh, a path, or a ``(vertices, faces)`` pair."""
    if isinstance(obj, Mesh):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return load_mesh(obj)
    V, F = obj
    validate_mesh(V, F, name)
    return Mesh(V, F, name=name)


def _natural_key(text: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", text)]


def natural_sorted(paths: Iterable[Path]) -> list[Path]:
    """Sort paths so that ``pose-2`` comes before ``pose-10``."""
    return sorted(paths, key=lambda p: _natural_key(p.name))


def pose_spec_expands(spec: str | os.PathLike) -> bool:
    """Whether a pose argument names many files (:func:`expand_pose_paths` lists them): a folder, or
    a pattern (``*``, ``?``, ``[``) that is no existing path; a path that exists is that file, even
    when its name holds those characters (``walk [final].obj``).  The one rule for which poses were
    matched rather than named: a reference's own file is left out of those only."""
    p = Path(spec)
    return p.is_dir() or (not os.path.lexists(p) and any(ch in str(spec) for ch in "*?["))


def expand_pose_paths(specs: Sequence[str | os.PathLike]) -> list[Path]:
    """Expand pose arguments: files (kept in the given order), folders and globs
    (each expanded in natural order).  A path that exists is that file or folder, even when it
    holds ``*``, ``?`` or ``[`` (``walk [final].obj``); only a path that does not is a pattern.
    A folder gives its mesh and ``.npz`` files but not hidden ones (a name starting with ``.``, as a
    glob's ``*`` leaves them out): a folder copied from a Mac holds ``._frame_1.obj``, AppleDouble
    metadata beside each file, and ``.DS_Store``, which are no poses.

    Raises MeshError when a folder or glob matches no mesh file.
    """
    out: list[Path] = []
    for spec in specs:
        p = Path(spec)
        if not pose_spec_expands(spec):
            out.append(p)
        elif p.is_dir():
            found = _folder_files(p, MESH_SUFFIXES + (".npz",))
            if not found:
                raise MeshError(f"{p}: the folder holds no mesh files ({', '.join(MESH_SUFFIXES)}).")
            out += found
        else:
            found = natural_sorted(Path(q) for q in glob.glob(str(spec)))
            if not found:
                hint = ("; in a pattern [ ] match one character of those between them: write [[] for a "
                        "'[' in a name" if "[" in str(spec) else "")
                raise MeshError(f"{spec}: no such file, and as a pattern it matches no file{hint}.")
            out += found
    return out


def _folder_files(folder: Path, suffixes: Sequence[str]) -> list[Path]:
    """A folder's files of ``suffixes``, in natural order, hidden ones (a name starting with ``.``:
    ``._frame_1.obj``, ``.DS_Store``) left out, as a glob's ``*`` leaves them out.  A link to a
    missing file (a share not mounted, a file moved) is refused naming it, not left out: the
    sequence (or the rig) would silently lack that frame (or blendshape)."""
    listed = [q for q in folder.iterdir() if q.suffix.lower() in suffixes and not q.name.startswith(".")]
    for q in natural_sorted(listed):
        if q.is_symlink() and not q.exists():
            raise MeshError(f"{q}: is a link to {os.readlink(q)}, which does not exist (a share not mounted, a "
                            "file moved?); restore that file, or remove the link if it is no longer wanted.")
    return natural_sorted(q for q in listed if q.is_file())


def pose_folder_files(folder: str | os.PathLike, references: Iterable = (), item: str = "pose",
                      suffixes: Sequence[str] = MESH_SUFFIXES + (".npz",),
                      check: bool = True) -> tuple[list[Path], list[Path]]:
    """The files of a folder of poses (or of blendshapes: ``item``), as :func:`load_poses` reads a
    folder: files of ``suffixes`` in natural order, hidden ones (``._frame_1.obj``, ``.DS_Store``)
    left out, and the ``references``' own files (meshes or paths; None for none) set aside.

    Returns ``(files, own)``: the pose files and the references' own files found in the folder.
    With ``check``, the pose files must be one sequence, each pose in one file (raises
    :class:`MeshError` naming the files: two files of one name, or an ``.npz`` beside meshes).
    An empty list is no error here: each reader says what an empty folder is."""
    refs = [getattr(r, "path", r) for r in references if r is not None]
    listed = _folder_files(Path(folder), suffixes)
    own = [q for q in listed if any(_same_file(q, r) for r in refs)]
    files = [q for q in listed if q not in own]
    if check:
        _one_file_per_pose(files, folder, True, item)
    return files, own


def _one_file_per_pose(found: list[Path], spec, folder: bool, item: str = "pose") -> None:
    """The files a folder or a glob (``spec``) matched, when they are one sequence: each pose in one
    file.  Two files of one name (``frame_3.obj`` and a stale ``frame_3.ply`` of another take) would
    be two frames named ``frame_3``, and an ``.npz`` beside mesh files (a cache, another take's
    sequence) its frames added to theirs: neither is a sequence a person meant, so both are refused
    (:class:`MeshError`, naming the files) rather than guessed at."""
    where = f"{spec}: the folder holds" if folder else f"{spec}: the pattern matches"
    npz = [q for q in found if q.suffix.lower() == ".npz"]
    if npz and len(npz) < len(found):
        meshes = [q for q in found if q.suffix.lower() != ".npz"]
        fix = "move the .npz out of the folder" if folder else "narrow the pattern to the mesh files"
        raise MeshError(f"{where} both a pose sequence .npz ({_names(npz)}) and pose mesh files "
                        f"({_names(meshes)}); the poses are one or the other: {fix} (pass an .npz on its "
                        "own to use it).")
    by_stem: dict[str, list[Path]] = {}
    for q in found:
        by_stem.setdefault(_stem_key(q.stem), []).append(q)
    twice = next((qs for qs in by_stem.values() if len(qs) > 1), None)
    if twice is not None:
        others = "the other" if len(twice) == 2 else "the others"
        fix = f"move {others} out of the folder" if folder else f"narrow the pattern, or move {others} out"
        frames, whole = ("frames", "sequence") if item == "pose" else (f"{item}s", "set")
        stems = list(dict.fromkeys(q.stem for q in twice))
        if len(stems) > 1:          # frame_1.obj and Frame_1.obj: named in a fixed order (by code point)
            twice = sorted(twice, key=lambda q: q.name)
            stems = list(dict.fromkeys(q.stem for q in twice))
            raise MeshError(f"{where} {_names(twice)}: {len(twice)} files whose names differ only by case "
                            f"({', '.join(repr(t) for t in stems)}), which a case-insensitive file system (macOS, "
                            f"Windows) holds as one file, and whose order in the {whole} would be a guess; keep "
                            f"the one of this {whole} and {fix}.")
        raise MeshError(f"{where} {_names(twice)}: {len(twice)} files of the one {item} {twice[0].stem!r}, which "
                        f"would be {len(twice)} {frames} of that name; keep the one of this {whole} and {fix}.")


def _stem_key(stem: str) -> str:
    """A file name as a case-insensitive file system compares it: ``Frame_1`` is ``frame_1`` (and a
    name's composed and decomposed accents, ``é`` and ``e`` + U+0301, are one, as macOS stores them)."""
    import unicodedata

    return unicodedata.normalize("NFC", stem).casefold()


def _names(paths: list[Path], most: int = 3) -> str:
    """``a.obj, b.obj, c.obj and 4 more``: the names of some files, for a message."""
    names = [q.name for q in paths]
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return (", ".join(names[:most]) + more) if more or len(names) < 2 else \
        ", ".join(names[:-1]) + " and " + names[-1]


def _same_file(a, b) -> bool:
    try:
        return a is not None and b is not None and os.path.samefile(a, b)
    except OSError:
        return False


def pose_paths(specs: Sequence[str | os.PathLike], reference: Mesh | str | os.PathLike,
               target: Mesh | str | os.PathLike | None = None) -> list[Path]:
    """The pose files :func:`load_poses` reads for ``specs``, refused as it refuses them (a folder
    or a glob of no mesh files, or of only the references' own files; two files of one pose; an
    ``.npz`` beside mesh files), from the references' paths alone (meshes or paths), reading no
    pose and warning of nothing: a check to make before a costly step (a solver's factorization)."""
    return _without_reference(specs, reference, target, warn=False)


def _without_reference(specs: Sequence[str | os.PathLike], reference: Mesh | str | os.PathLike,
                       target: Mesh | str | os.PathLike | None = None, warn: bool = True) -> list[Path]:
    """The pose files of ``specs`` (:func:`expand_pose_paths`), never silently the reference itself.

    The source reference's own file matched by a folder or a glob (``horse-*.obj`` next to
    ``horse-reference.obj``) is not a pose: it is left out, with a warning, so that frame 1 is the
    first real pose; so is the ``target``'s own file (the paper's folder holds
    ``camel-reference.obj`` beside the horse's poses).  The source's, named explicitly, is kept (the
    user asked for it), with a warning that this frame is the reference.  Raises
    :class:`MeshError` when nothing but the references is left.  The references are meshes or
    their paths; ``warn=False`` says nothing of the files left out or kept.
    """
    ref_path, tgt_path = getattr(reference, "path", reference), getattr(target, "path", target)
    out: list[Path] = []
    dropped: list[str] = []
    left: dict[str, Path] = {}          # the references' files left out
    for spec in specs:
        found = expand_pose_paths([spec])
        expanded = pose_spec_expands(spec)
        roles = ["source" if _same_file(p, ref_path) else
                 "target" if expanded and _same_file(p, tgt_path) else None
                 for p in found]
        if expanded:                     # a folder's or a glob's files, the references aside: one sequence
            _one_file_per_pose([p for p, what in zip(found, roles) if what is None], spec, Path(spec).is_dir())
        for p, what in zip(found, roles):
            if what is None:
                out.append(p)
            elif expanded:
                dropped.append(str(spec))
                left[what] = ref_path if what == "source" else tgt_path
                if warn:
                    warnings.warn(f"{p.name}: the {what} reference, matched by {spec}; it is not a pose, so it "
                                  "was left out of the frames (name the file on its own to keep it)",
                                  MeshWarning, stacklevel=3)
            else:
                out.append(p)
                if warn:
                    warnings.warn(f"{p}: this pose is the source reference itself; it is kept as a frame "
                                  "without any deformation", MeshWarning, stacklevel=3)
    if dropped and not out:
        refs = " and the ".join(f"{what} reference {_label(path)}" for what, path in left.items())
        raise MeshError(f"{', '.join(dict.fromkeys(dropped))}: matches only the {refs}; pass the pose files.")
    return out


def load_npz_poses(path: str | os.PathLike, n_vertices: int | None = None) -> PoseSequence:
    """Poses from an ``.npz`` holding a ``(frames, n, 3)`` array.

    The array is taken from key ``vertices`` (or ``poses``, or the only array
    in the file) and must hold real numbers, at least one frame, finite and
    within float32's range.  An optional ``names`` array of strings, one per
    frame, names the frames (each must be usable as a file name once made safe:
    :func:`dtviewer.core.names.safe_name`).  Loaded without pickle, checked
    before loading (:func:`dtviewer.core.reading.load_npz`).
    """
    from .names import UnsafeNameError, safe_name
    from .reading import load_npz, real_array, string_list

    path = Path(path)
    data = load_npz(path, MeshError, "poses file", "save the poses with numpy.savez(path, vertices=...)")
    keys = list(data)
    key = next((k for k in ("vertices", "poses") if k in keys),
               next(iter(k for k in keys if k != "names"), None) if len([k for k in keys if k != "names"]) == 1
               else None)
    if key is None:
        raise MeshError(f"{path}: holds arrays {keys}; name the pose array 'vertices' (frames, n, 3).")
    V = real_array(data[key], str(path), MeshError, key)
    if V.ndim != 3 or V.shape[2] != 3:
        raise MeshError(f"{path}: pose array {key!r} has shape {V.shape}; expected (frames, n, 3).")
    if len(V) == 0:
        raise MeshError(f"{path}: pose array {key!r} holds no frames (shape {V.shape}); save at least one.")
    if n_vertices is not None and V.shape[1] != n_vertices:
        raise MeshError(f"{path}: poses have {V.shape[1]} vertices but the reference has "
                        f"{n_vertices}; poses must share the reference's vertices and order.")
    bad = ~np.isfinite(V).all(axis=(1, 2))
    if bad.any():
        raise MeshError(f"{path}: {frame_label(int(np.flatnonzero(bad)[0]))} has non-finite coordinates (NaN or inf).")
    check_coordinates(V, str(path), "pose vertices")
    if "names" in data:
        names = [text_name(n) for n in string_list(data["names"], str(path), MeshError, "names")]
        if len(names) != len(V):
            raise MeshError(f"{path}: 'names' has {len(names)} entries for {len(V)} frames; give one name "
                            "per frame, or leave 'names' out.")
        for i, name in enumerate(names):
            try:
                safe_name(name, fallback=None)
            except UnsafeNameError as exc:
                raise MeshError(f"{path}: {frame_label(i)}: {exc} Frame names become output file names.") from None
    else:
        names = [text_name(f"{path.stem}-{i + 1:04d}") for i in range(len(V))]   # frame 1 is -0001
    return PoseSequence(V, names, [path] * len(V))


def _winding_rows(F: np.ndarray) -> np.ndarray:
    """Each triangle rotated to start at its smallest corner, its winding kept (``[c, a, b]`` with
    ``a`` smallest is ``[a, b, c]``): two rows are one triangle when equal."""
    k = np.argmin(F, axis=1)[:, None]
    return np.take_along_axis(F, (k + np.arange(3)) % 3, axis=1)


def _distinct(x: np.ndarray) -> np.ndarray:
    """The sorted distinct values of an int64 array (``np.unique``'s result, by a sort: its hash
    path is many times slower on such keys)."""
    x = np.sort(x)
    return x[np.concatenate(([True], x[1:] != x[:-1]))] if len(x) else x


def _polygons_of(F: np.ndarray, other: np.ndarray, n: int):
    """The polygons the triangles ``F`` tile, given ``other``, the sorted distinct undirected edge
    keys of the other triangulation: triangles joined across their edges ``other`` lacks (the
    diagonals only ``F`` draws).  Returns ``(polygon of each boundary half-edge, its directed
    key)``, or None when a polygon is not one split into triangles: such a diagonal must join two
    triangles wound alike, and a polygon of ``t`` triangles must be bounded by ``t + 2`` half-edges
    through ``t + 2`` vertices, none inside (so a renumbering, whose edges are all new, is one
    region with no boundary, and no polygon)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = np.int64(n)
    u, v = F.ravel(), F[:, [1, 2, 0]].ravel()
    key = np.minimum(u, v) * n + np.maximum(u, v)
    at = np.minimum(np.searchsorted(other, key), len(other) - 1)
    h = np.flatnonzero(other[at] != key)                  # the diagonals only F draws
    h = h[np.argsort(key[h], kind="stable")]
    if len(h) % 2:
        return None
    a, b = h[0::2], h[1::2]
    ka = key[a]
    if not (np.array_equal(ka, key[b]) and (np.diff(ka) > 0).all()
            and np.array_equal(u[a], v[b]) and np.array_equal(v[a], u[b])):
        return None                    # a diagonal of one triangle, of three, or between windings
    t = len(F)
    joined = coo_matrix((np.ones(len(a)), (a // 3, b // 3)), shape=(t, t))
    count, label = connected_components(joined, directed=False)
    triangles = np.bincount(label, minlength=count)
    edge = np.ones(3 * t, bool)
    edge[h] = False
    edge = np.flatnonzero(edge)
    where = label[edge // 3]
    corners = _distinct(np.repeat(label, 3) * n + u)        # (polygon, vertex) pairs
    on_edge = _distinct(where * n + u[edge])
    if not (np.array_equal(np.bincount(where, minlength=count), triangles + 2)
            and np.array_equal(np.bincount(corners // n, minlength=count), triangles + 2)
            and np.array_equal(np.bincount(on_edge // n, minlength=count), triangles + 2)):
        return None
    return where, u[edge] * n + v[edge]


def same_polygons(faces: np.ndarray, reference: np.ndarray, n_vertices: int) -> bool:
    """Whether the triangles ``faces`` are the triangles ``reference`` of the same vertices, up to
    the order of the triangles, where each begins, and how each polygon was split into triangles
    (a quad ``a b c d`` as ``a b c, c d a`` or as ``a b d, b c d``): the same polygons, with the
    same winding.  A pose's positions are all that is read from it, so a pose exported with the
    reference's polygons triangulated another way is the reference's mesh; a pose whose vertices
    were renumbered, or whose faces are other faces or wound the other way, is not.

    The triangles both hold are set aside; the others must tile, on either side, polygons whose
    diagonals the other side lacks (:func:`_polygons_of`), the same polygons: each bounded by the
    same directed edges on both sides."""
    if faces.shape != reference.shape:
        return False
    m, n = len(faces), np.int64(n_vertices)
    rows = np.concatenate([_winding_rows(faces), _winding_rows(reference)])
    if int(n) ** 3 < 2 ** 63:                               # a triangle as one number: one sort
        code = (rows[:, 0] * n + rows[:, 1]) * n + rows[:, 2]
        order = np.argsort(code)
        new_row = code[order][1:] != code[order][:-1]
    else:
        order = np.lexsort(rows.T[::-1])
        new_row = (rows[order][1:] != rows[order][:-1]).any(axis=1)
    group = np.cumsum(np.concatenate(([True], new_row))) - 1
    of = np.empty(2 * m, np.int64)
    of[order] = group                                       # each row's distinct triangle
    differ = np.bincount(of[:m], minlength=group[-1] + 1) != np.bincount(of[m:], minlength=group[-1] + 1)
    A, B = rows[:m][differ[of[:m]]], rows[m:][differ[of[m:]]]
    if len(A) != len(B):
        return False
    if not len(A):
        return True
    keys = [_distinct((np.minimum(X, X[:, [1, 2, 0]]) * n + np.maximum(X, X[:, [1, 2, 0]])).ravel())
            for X in (faces, reference)]
    pa, pb = _polygons_of(A, keys[1], n), _polygons_of(B, keys[0], n)
    if pa is None or pb is None:
        return False
    (ra, ea), (rb, eb) = pa, pb
    oa, ob = np.argsort(ea, kind="stable"), np.argsort(eb, kind="stable")
    if not np.array_equal(ea[oa], eb[ob]) or (np.diff(ea[oa]) == 0).any():
        return False
    # the same edges bound the same polygons: each polygon of one side meets one of the other's
    pairs = _distinct(ra[oa] * np.int64(len(B)) + rb[ob])
    return len(pairs) == ra.max() + 1 == rb.max() + 1


def load_poses(specs: Sequence[str | os.PathLike] | str | os.PathLike, reference: Mesh,
               target: Mesh | None = None, item: str = "pose") -> PoseSequence:
    """Load a pose sequence of ``reference``.

    ``specs`` is a list of files, folders or globs (see :func:`expand_pose_paths`)
    or a single ``.npz`` with a ``(frames, n, 3)`` array.  Every pose must have
    the reference's vertex count and exactly its faces.  The reference's own file and the
    ``target``'s, matched by a folder or a glob, are left out with a warning.  ``item`` is what
    the messages call one file (``"blendshape"`` for a folder rig).

    Returns
    -------
    PoseSequence with ``vertices (frames, n, 3)``.
    """
    if isinstance(specs, (str, os.PathLike)):
        specs = [specs]
    paths = _without_reference(specs, reference, target)
    if not paths:
        raise MeshError("no pose files given; pass files, a folder, a glob or an .npz.")
    frames: list[np.ndarray] = []
    names: list[str] = []
    where: list[Path | None] = []
    known_faces = None       # (face text, faces) of an OBJ pose already checked against the reference
    resplit = None           # faces of a pose already found to be the reference's polygons split otherwise
    told = set(reference.notes)  # what the reference's loading already said: not repeated per pose
    for p in paths:
        if p.suffix.lower() == ".npz":
            seq = load_npz_poses(p, reference.n_vertices)
            frames += list(seq.vertices)
            names += seq.names
            where += seq.paths
            continue
        fast = _read_obj_fast(p, known_faces) if p.suffix.lower() == ".obj" and p.is_file() else None
        if fast is not None:
            mesh = Mesh(fast[0], fast[1], name=text_name(p.stem), path=p)
        elif p.suffix.lower() == ".stl":
            mesh = _stl_pose(p, reference)
        else:
            with recorded_warnings() as caught:      # this thread's only, on a Dask worker too
                mesh = load_mesh(p, validate=False)
            for w in caught:
                text = str(w.message)
                if not (issubclass(w.category, MeshWarning) and text.startswith(f"{p}: ")
                        and text[len(f"{p}: "):] in told):
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if mesh.n_vertices != reference.n_vertices:
            raise MeshError(f"{p}: has {mesh.n_vertices} vertices but the reference "
                            f"{_label(reference.path)} has {reference.n_vertices}; a {item} must be "
                            "the reference mesh moved, with the same vertices in the same order.")
        if mesh.faces is not reference.faces and not np.array_equal(mesh.faces, reference.faces) \
                and not (resplit is not None and np.array_equal(mesh.faces, resplit)):
            if not same_polygons(mesh.faces, reference.faces, reference.n_vertices):
                if mesh.faces.shape != reference.faces.shape:
                    what = f"{mesh.n_faces} faces vs {reference.n_faces}"
                else:
                    row = int(np.flatnonzero((mesh.faces != reference.faces).any(1))[0])
                    what = f"face {row} is {mesh.faces[row].tolist()} vs {reference.faces[row].tolist()}"
                raise MeshError(f"{p}: its faces differ from the reference's ({what}); export {item}s "
                                "with the reference's topology and vertex order.")
            resplit = mesh.faces      # the reference's polygons split another way: the next poses' too
        check_coordinates(mesh.vertices, str(p))
        if fast is not None:
            known_faces = (fast[2], reference.faces)
        frames.append(mesh.vertices)
        names.append(text_name(p.stem))   # a name, not a path: valid text for every output
        where.append(p)
    if not frames:
        raise MeshError(f"{', '.join(map(str, specs))}: no poses found; pass mesh files, a folder, a glob or "
                        "an .npz with at least one frame.")
    seq = PoseSequence(np.stack(frames), names, where)
    scrambled = scrambled_message(seq, reference, item)
    if scrambled is not None:               # said instead of another unit: its edges are chords
        warnings.warn(scrambled, MeshWarning, stacklevel=2)
    else:
        _warn_other_unit(seq, reference, item)
    return seq


#: how far a pose's size may be from its reference's before it is said to be in another unit: a
#: pose moves the reference's vertices, and its edges keep their lengths (the median ratio of an
#: edge's length in a pose to the reference's is 1.0000 in each of the paper's 10 horse poses, 1.69
#: for a whole tube stretched 2x, its volume kept); a unit mismatch scales every edge by the factor
#: (2.54 inches to centimetres, 10, 12, 100, 1000)
UNIT_BAND = 2.0

#: at most this many edges measured per pose (evenly spread): a median, cheap on any mesh
_SIZE_EDGES = 1024


def _edge_ratios(vertices: np.ndarray, reference: Mesh) -> np.ndarray | None:
    """``(frames, e)``: the ratio of each of about ``_SIZE_EDGES`` of the reference's edges (evenly
    spread; edges of length 0 left out) in each pose to its length in the reference; None when
    the reference has no edge of nonzero length."""
    F = reference.faces
    h = np.arange(0, F.size, max(1, F.size // _SIZE_EDGES))    # half-edge 3 t + k: corner k to k + 1
    u, v = F.ravel()[h], F[:, [1, 2, 0]].ravel()[h]
    rest = np.linalg.norm(reference.vertices[u] - reference.vertices[v], axis=1)
    keep = rest > 0
    if not keep.any():
        return None
    u, v, rest = u[keep], v[keep], rest[keep]
    return np.stack([np.linalg.norm(P[u] - P[v], axis=1) / rest for P in vertices]) if len(vertices) else \
        np.zeros((0, len(rest)))


def pose_scales(vertices: np.ndarray, reference: Mesh) -> np.ndarray:
    """``(frames,)``: each pose's size relative to the reference's, the median over the
    reference's edges (about ``_SIZE_EDGES`` of them, evenly spread; edges of length 0 left
    out) of the ratio of an edge's length in the pose to its length in the reference: 1 for a
    pose that bends, turns or moves the mesh, whatever its bounding box does, and ``k`` exactly
    for the reference scaled by ``k``.  NaN when the reference has no edge of nonzero length."""
    ratios = _edge_ratios(vertices, reference)
    if ratios is None:
        return np.full(len(vertices), np.nan)
    return np.median(ratios, axis=1)


#: a pose whose edges' length ratios to the reference's spread more than this much (the 90th
#: percentile over the 10th) looks not to hold the reference's vertices in its order.  A pose bends
#: and stretches its edges little, and a unit changes them all by one factor: the paper's horse
#: poses spread 1.18-1.33, the horse in centimetres likewise, a tube stretched 2x with its volume
#: kept 2.83; the same vertices in another order turn edges into chords across the mesh (the
#: camel or a horse pose renumbered: 16-19; a tenth of the camel's vertices swapped: 107)
SCRAMBLED_SPREAD = 10.0
#: ... over the edges longer than this fraction of the pose's median ratio (shorter ones collapsed)
COLLAPSED = 0.01


def scrambled_poses(vertices: np.ndarray, reference: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(spread, off)``: for each pose the spread of its edges' length ratios to the reference's
    (the 90th percentile over the 10th, over the sampled edges of :func:`pose_scales` the pose does
    not collapse: :data:`COLLAPSED`), and the indices of the poses beyond :data:`SCRAMBLED_SPREAD` (vertices not in the reference's order)."""
    ratios = _edge_ratios(vertices, reference)
    if ratios is None or not ratios.size:
        return np.ones(len(vertices)), np.zeros(0, np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = ratios / np.median(ratios, axis=1, keepdims=True)
        # edges a pose collapses (a part scaled to nothing to hide it) say nothing of the order
        rel = np.where(rel > COLLAPSED, rel, np.nan)
        lo, hi = np.nanpercentile(rel, [10, 90], axis=1) if np.isfinite(rel).any() else (np.ones(2), np.ones(2))
        spread = np.where(np.isfinite(hi / lo), hi / lo, 1.0)
    return spread, np.flatnonzero(spread > SCRAMBLED_SPREAD)


def scrambled_message(seq: "PoseSequence", reference: Mesh, item: str = "pose") -> str | None:
    """The warning for poses whose vertices look out of the reference's order
    (:func:`scrambled_poses`), or None.  Such a pose has the reference's vertex count (and, from an
    ``.npz``, no faces to compare), and its transfer is noise; its edges' median ratio is a chord's
    to an edge's, so without this it was said to be in another unit.  A warning, not a refusal:
    a pose that shrinks a large part of the mesh to a few per cent spreads its edges as much."""
    spread, off = scrambled_poses(seq.vertices, reference)
    if not len(off):
        return None
    i = int(off[0])
    path = seq.paths[i]
    where = f"{path}: {seq.label(i)}" if path is not None and path.suffix.lower() == ".npz" else _label(path)
    more = "" if len(off) == 1 else f" ({len(off)} of the {len(seq)} {item}s, this one first)"
    return (f"{where}: its vertices look out of the reference {_label(reference.path)}'s order{more}: its edges' "
            f"lengths to the reference's spread {spread[i]:.3g} times (the 90th percentile over the 10th), where "
            f"a {item} bends and stretches its edges little and a unit scales them all alike (at most "
            f"{SCRAMBLED_SPREAD:g}); unless the {item} shrinks a large part of the mesh to almost nothing, its "
            f"transfer is noise: export the {item}s keeping the reference's vertex order.")


def _times(factor: float) -> str:
    """``100 times as long as`` / ``1/100 as long as``: a size ratio for a person."""
    return f"{factor:.4g} times as long as" if factor >= 1 else f"1/{1 / factor:.4g} as long as"


def other_unit(seq: PoseSequence, reference: Mesh, item: str = "pose") -> tuple[np.ndarray, np.ndarray, str | None]:
    """``(scales, off, message)``: each pose's :func:`pose_scales`, the indices of those beyond
    :data:`UNIT_BAND` either way (poses that look exported in another unit), and the one warning
    that says so (None when none is)."""
    scale = pose_scales(seq.vertices, reference)
    off = np.flatnonzero((scale > UNIT_BAND) | (scale < 1 / UNIT_BAND))
    if not len(off):
        return scale, off, None
    i = int(off[0])
    f = float(scale[i])
    path = seq.paths[i]
    where = f"{path}: {seq.label(i)}" if path is not None and path.suffix.lower() == ".npz" else _label(path)
    which = "" if len(seq) == 1 else \
        f"; {len(off)} of the {len(seq)} {item}s" + (", this one first" if len(off) > 1 else "")
    return scale, off, (f"{where}: its edges are {_times(f)} the reference {_label(reference.path)}'s (the median "
                        f"ratio of their lengths{which}): a {item} keeps the reference's size within {UNIT_BAND:g} "
                        f"times, so the {item}s look exported in another unit; export them in the reference's "
                        f"unit (scale by {1 / f:.4g}).")


def _warn_other_unit(seq: PoseSequence, reference: Mesh, item: str = "pose") -> None:
    """One :class:`MeshWarning` when poses are not the reference's size (:func:`other_unit`): poses
    exported in centimetres for a reference in metres transfer to a character 100 times its size,
    without any other sign."""
    message = other_unit(seq, reference, item)[2]
    if message is not None:
        warnings.warn(message, MeshWarning, stacklevel=3)


# ---------------------------------------------------------------------------
# writing


def write_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              normals: np.ndarray | None = None, header: str | None = None,
              faces_text: bytes | None = None, colour_fields: list[np.ndarray] | None = None) -> None:
    """Write a triangle mesh as OBJ, atomically, in the given vertex order.

    ``vertices (n, 3)``, ``faces (m, 3)`` 0-based, optional ``normals (n, 3)``
    per vertex (written as ``f v//vn``).  Coordinates use ``%.9g`` (formatted vectorized,
    :func:`obj_vertex_text`): float32 input reads back exactly; float64 input reads back within
    5e-10 relative, which can be one float32 ulp off after rounding to float32 (round to float32
    first for exactness).  ``faces_text``: the face lines already formatted by
    :func:`obj_face_text` for these faces (a sequence of frames shares them).  ``colour_fields``:
    vertex colours as :func:`obj_colour_fields` formats them, written after each vertex's x y z
    (``v x y z r g b``).
    """
    from .atomic import atomic_write, check_storable

    check_storable(vertices, f"{path}: the vertices", float32=True)
    if normals is not None:
        check_storable(normals, f"{path}: the normals", float32=True)
    parts = []
    if header:
        parts += [f"# {line}\n".encode() for line in header.splitlines()]
    parts.append(obj_vertex_text(vertices, colour_fields=colour_fields))
    if normals is not None:
        N = np.asarray(normals, np.float64)
        parts.append((("vn %.6g %.6g %.6g\n" * len(N)) % tuple(N.ravel().tolist())).encode())
    parts.append(faces_text if faces_text is not None else obj_face_text(faces, normals is not None))
    with atomic_write(path, "wb") as fh:
        fh.write(b"".join(parts))


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              normals: np.ndarray | None = None, uv: np.ndarray | None = None,
              colours: np.ndarray | None = None, colours_8bit: bool = False) -> None:
    """Write a binary little-endian PLY atomically (float32 vertices, int32 faces); ``uv (n, 2)``,
    when given, are per-vertex texture coordinates (float32 ``u`` and ``v`` after x y z and the
    normals); ``colours (n, 3 or 4)`` 0..1, vertex colours after them (``red green blue`` and
    ``alpha``): ``uchar`` (``round(255 c)``) with ``colours_8bit`` and values 0..1, else float32."""
    from .atomic import atomic_write, check_storable

    check_storable(vertices, f"{path}: the vertices", float32=True)
    if normals is not None:
        check_storable(normals, f"{path}: the normals", float32=True)
    V = np.asarray(vertices, np.float32)
    F = np.asarray(faces, np.int32)
    cols = [V]
    props = ["property float x", "property float y", "property float z"]
    if normals is not None:
        props += ["property float nx", "property float ny", "property float nz"]
        cols.append(np.asarray(normals, np.float32))
    if uv is not None:
        props += ["property float u", "property float v"]
        cols.append(np.asarray(uv, np.float32))
    vert = np.ascontiguousarray(np.concatenate(cols, axis=1) if len(cols) > 1 else V, "<f4")
    if colours is not None:
        C = np.asarray(colours, np.float64)
        byte = colours_8bit and C.min(initial=0.0) >= 0.0 and C.max(initial=0.0) <= 1.0
        names = ["red", "green", "blue", "alpha"][:C.shape[1]]
        props += [f"property {'uchar' if byte else 'float'} {c}" for c in names]
        rec = np.zeros(len(V), [("f", "<f4", (vert.shape[1],)), ("c", "u1" if byte else "<f4", (C.shape[1],))])
        rec["f"] = vert
        rec["c"] = np.rint(C * 255.0) if byte else C
        vert = rec
    header = "\n".join(["ply", "format binary_little_endian 1.0", f"element vertex {len(V)}", *props,
                        f"element face {len(F)}", "property list uchar int vertex_indices",
                        "end_header"]) + "\n"
    face_rec = np.zeros(len(F), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["idx"] = F
    with atomic_write(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(vert.tobytes())
        fh.write(face_rec.tobytes())


def write_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
               normals: np.ndarray | None = None) -> None:
    """Write OBJ or PLY by suffix, atomically."""
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        write_obj(path, vertices, faces, normals)
    elif suffix == ".ply":
        write_ply(path, vertices, faces, normals)
    else:
        raise MeshError(f"{path}: can write .obj or .ply, not {suffix!r}.")


class VertexNormals:
    """Area-weighted unit vertex normals for one topology, many poses.

    ``VertexNormals(faces (m, 3), n_vertices)`` builds the vertex-face incidence once; calling it
    with ``vertices (n, 3)`` returns the normals ``(n, 3)`` (zero for isolated vertices): the face
    normals' cross products summed per vertex by one sparse product. For a pose sequence that
    is several times faster than :func:`vertex_normals`, which rebuilds everything per call.
    """

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        import scipy.sparse as sp

        self.faces = np.asarray(faces, np.int64)
        m = len(self.faces)
        self.n_vertices = int(n_vertices)
        self._corners = [np.ascontiguousarray(self.faces[:, k]) for k in range(3)]
        self._incidence = sp.csr_matrix(
            (np.ones(3 * m), (self.faces.ravel(), np.repeat(np.arange(m), 3))), shape=(self.n_vertices, m))

    def __call__(self, vertices: np.ndarray) -> np.ndarray:
        V = np.asarray(vertices, np.float64)
        if V.shape != (self.n_vertices, 3):
            raise ValueError(f"vertices have shape {V.shape}; this topology has {self.n_vertices} vertices")
        # the cross product of the edges a->b, a->c, one coordinate at a time (contiguous gathers:
        # about twice as fast as np.cross on gathered rows)
        f0, f1, f2 = self._corners
        x, y, z = (np.ascontiguousarray(V[:, k]) for k in range(3))
        ax, ay, az = x[f0], y[f0], z[f0]
        bx, by, bz = x[f1] - ax, y[f1] - ay, z[f1] - az
        cx, cy, cz = x[f2] - ax, y[f2] - ay, z[f2] - az
        fn = np.empty((len(f0), 3))
        fn[:, 0] = by * cz - bz * cy
        fn[:, 1] = bz * cx - bx * cz
        fn[:, 2] = bx * cy - by * cx
        N = self._incidence @ fn
        length = np.sqrt(np.einsum("ij,ij->i", N, N))[:, None]
        return np.divide(N, length, out=np.zeros_like(N), where=length > 0)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(n, 3)``; zero for isolated vertices (one-shot
    :class:`VertexNormals`)."""
    V = np.asarray(vertices, np.float64)
    return VertexNormals(faces, len(V))(V)


def surface_points(mesh: Mesh) -> np.ndarray:
    """The vertices ``(k, 3)`` the faces of ``mesh`` use, in index order: what its size, centre and
    bounding box are measured on (a vertex no face uses, left over in many exported files, is not
    part of the surface).  ``mesh.vertices`` itself when every vertex is used."""
    used = np.zeros(mesh.n_vertices, bool)
    used[mesh.faces.ravel()] = True
    return mesh.vertices if used.all() else mesh.vertices[used]


def bbox_diagonal(vertices: np.ndarray) -> float:
    """Length of the axis-aligned bounding-box diagonal of ``vertices (n, 3)``."""
    V = np.asarray(vertices)
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def is_closed_outward(vertices: np.ndarray, faces: np.ndarray, max_open_fraction: float = 0.002) -> bool:
    """True when no back face of the surface ``(vertices (n, 3), faces (m, 3))`` can be seen from
    outside it, so a renderer may skip back faces (backface culling) without changing the picture.

    That holds for a closed, consistently oriented surface whose faces point outward (positive
    signed volume). Scanned meshes often have a few defects: up to ``max_open_fraction`` of the
    edges may be boundary, non-manifold or inconsistently oriented (tiny holes, whose far side then
    shows the background instead of the inner wall). An open surface such as a face mask is not
    closed: its back faces are visible.
    """
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    if len(F) == 0:
        return False
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = np.int64(max(len(V), 1))
    lo, hi = directed.min(axis=1), directed.max(axis=1)
    forward = directed[:, 0] < directed[:, 1]
    key = lo * n + hi
    _, inverse, uses = np.unique(key, return_inverse=True, return_counts=True)
    n_forward = np.bincount(inverse, forward.astype(np.int64), minlength=len(uses))
    # a good edge is used twice, once in each direction
    bad = (uses != 2) | (n_forward != 1)
    if bad.mean() > max_open_fraction:
        return False
    volume = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0
    return bool(volume > 0.0)


# ---------------------------------------------------------------------------
# fast OBJ text: vectorized parsing and formatting of the common case

#: first bytes of the OBJ lines the fast reader knows (anything else goes to trimesh): vertex data
#: (v, vn, vt, vp), faces, comments, objects and groups, smoothing, materials, empty lines
_OBJ_FIRST = np.zeros(256, bool)
_OBJ_FIRST[list(b"vf#ogsum\r\n")] = True


def _obj_lines(arr: np.ndarray, kind: int, starts: np.ndarray, ends: np.ndarray, first: np.ndarray,
               second: np.ndarray) -> tuple[bytes, int]:
    """The bytes of the lines ``"<kind> ..."`` (``kind`` followed by a space or tab), their
    keyword blanked, joined; and their count."""
    sel = (first == kind) & ((second == 32) | (second == 9))
    count = int(sel.sum())
    if not count:
        return b"", 0
    s, e = starts[sel], ends[sel]
    if count == 1 or (s[1:] == e[:-1] + 1).all():          # one block of consecutive lines
        text = arr[s[0]:e[-1]].copy()
        text[s - s[0]] = 32
        return text.tobytes(), count
    mark = np.zeros(len(arr) + 1, np.int64)
    np.add.at(mark, s, 1)
    np.add.at(mark, e, -1)
    keep = np.cumsum(mark[:-1]) > 0
    keep[e[e < len(arr)]] = True                            # each line's newline separates it
    out = arr.copy()
    out[s] = 32
    return out[keep].tobytes(), count


def _words_of_lines(words_at: tuple[np.ndarray, np.ndarray], lines: int) -> tuple[np.ndarray, np.ndarray]:
    """``(where each word (:func:`_word_starts` of a text) of ``lines`` newline-separated lines
    starts, each line's word count)``, vectorized: the general case of :func:`_words_per_line`
    (polygons of any sizes, a face of fewer corners)."""
    arr, starts = words_at
    line = np.searchsorted(np.flatnonzero(arr == 10), starts)     # the newlines before each word
    return starts, np.bincount(line, minlength=lines)[:lines] if len(line) else np.zeros(lines, np.int64)


#: the bytes of a face text the fast reader takes: digits, blanks, the corners' slashes and the
#: minus of relative indices
_FACE_TEXT = _UINT_TEXT.copy()
_FACE_TEXT[[ord("/"), ord("-")]] = True


def _corner_vertices(text: bytes, corner_starts: np.ndarray) -> np.ndarray | None:
    """The vertex index of each face corner, the digits at each of ``corner_starts`` up to a blank
    or a ``/`` (``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``, which may differ from corner to corner),
    negative for a relative index (``-1``), read all corners at once; None when the text holds
    anything but digits, blanks and slashes and minus signs each starting a corner's number, or a
    corner does not start with its vertex index (at most 18 digits)."""
    arr = np.frombuffer(text, np.uint8)
    if not _FACE_TEXT[arr].all():
        return None
    arr = np.frombuffer(text + b" ", np.uint8)           # a blank after the last digit
    minus = np.flatnonzero(arr == 45) if b"-" in text else ()
    if len(minus):
        if minus[0] == 0:
            return None
        before, after = arr[minus - 1], arr[minus + 1] - np.uint8(48)
        if not (((before <= 32) | (before == 47)) & (after <= 9)).all():
            return None                                  # a minus inside a number, or alone
        negative = arr[corner_starts] == 45
        corner_starts = corner_starts + negative
    value = arr[corner_starts].astype(np.int64) - 48
    if value.min() < 0 or value.max() > 9:
        return None                                      # a corner that starts with '/'
    going = np.arange(len(corner_starts))                # the numbers that may have more digits
    for j in range(1, 19):
        d = arr[corner_starts[going] + j] - np.uint8(48)  # digits 0..9; anything else wraps above
        more = d <= 9
        going = going[more]
        if not len(going):
            if len(minus):
                np.negative(value, out=value, where=negative)
            return value
        value[going] = value[going] * 10 + d[more]
    return None                                          # more than 18 digits


def parse_obj_fast(data: bytes, known_faces: tuple[bytes, np.ndarray] | None = None, info: dict | None = None
                   ) -> tuple[np.ndarray, np.ndarray, bytes] | None:
    """Vertices ``(n, 3)``, triangles ``(m, 3)`` (0-based) and the raw text of the face lines of an
    OBJ file's bytes, parsed with vectorized numpy; ``None`` when the file is not the plain case
    (vertex colours or ``w``, zero or out-of-range indices, a face of fewer than three corners,
    free-form geometry, lines starting with blanks or continued with ``\\``, comments at the end
    of a line...), which the caller then reads line by line (:func:`_read_obj_lines`).  Vertices are
    in file order.  Every line is checked, not only the totals: each ``v`` line holds three
    numbers, each ``f`` line three or more corners, and each corner's vertex is its first number
    whatever its form (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``, which may differ from corner to
    corner, as in a file of several objects written with and without texture coordinates); a
    relative index (``-1``) is the last vertex before the face line.  Polygons (quads, n-gons,
    mixed) are fanned by :func:`fan_triangles` from the per-line corner counts, exactly as the
    line reader fans them.

    ``known_faces = (face text, faces)`` from an earlier file: when this file's face lines are the
    same bytes (and use no relative index, whose vertex depends on the lines before), its faces
    are those (a pose sequence shares its reference's), without parsing.

    ``info``: a dict that a parse of the faces fills with what it found of the lines (their bytes
    ``arr``, each line's ``starts``, ``first`` and ``second`` bytes, the face text ``ftext``, its
    corners' ``corner_starts`` and the polygons' corner ``counts``, None for triangles), which
    :func:`dtviewer.core.surface.obj_attributes` reads the rest of the file from without a
    second pass over its bytes."""
    arr = np.frombuffer(data, np.uint8)
    if not len(arr) or b"\\" in data:                  # a line continued on the next: line by line
        return None
    nl = np.flatnonzero(arr == 10)
    starts = np.concatenate([[0], nl + 1])
    ends = np.concatenate([nl, [len(arr)]])
    keep = starts < len(arr)
    starts, ends = starts[keep], ends[keep]
    first = arr[starts]
    second = np.full(len(starts), 10, np.uint8)               # a line's second byte (a newline past the end)
    inside = starts + 1 < len(arr)
    second[inside] = arr[starts[inside] + 1]
    if not _OBJ_FIRST[first].all():
        return None
    blank = (second == 32) | (second == 9)
    if not (blank | (first != ord("f"))).all() or not (blank | np.isin(second, list(b"ntp")) | (first != ord("v"))).all():
        return None                                          # e.g. the old "fo" faces
    vtext, nv = _obj_lines(arr, ord("v"), starts, ends, first, second)
    ftext, nf = _obj_lines(arr, ord("f"), starts, ends, first, second)
    if not nv or not nf:
        return None
    # every line is checked, not only the totals: a vertex line with two numbers next to one with
    # four, or a quad next to a two-corner face, add up to the right counts but shift every number
    # after them into the wrong vertex or corner
    V = _fixed_width_floats(vtext, nv)        # checks each line's three numbers itself
    if V is None:
        if _words_per_line(_word_starts(vtext), 3, nv) is None:
            return None                       # colours, w, a short line...: the careful reader's
        V = _parse_numbers(vtext, np.float64)
    if V is None or V.size != 3 * nv:
        return None
    relative = b"-" in ftext
    if known_faces is not None and ftext == known_faces[0] and not relative:
        return V.reshape(-1, 3), known_faces[1], ftext
    counts = None                             # all triangles
    words = _word_starts(ftext)               # found once, for triangles or polygons
    corners = _words_per_line(words, 3, nf)
    if corners is None:                       # polygons: each line's corner count
        corners, counts = _words_of_lines(words, nf)
        if counts.min() < 3:
            return None                       # a face of fewer corners: refused by the line reader
    C = _corner_vertices(ftext, corners)      # v, v/vt, v//vn or v/vt/vn, each corner its own
    if C is None or C.size != len(corners):
        return None
    if relative and C.min() < 0:              # -1 is the last vertex before the face line
        face = (first == ord("f")) & blank
        before = np.searchsorted(starts[(first == ord("v")) & blank], starts[face])
        before = np.repeat(before, 3 if counts is None else counts)
        C = np.where(C < 0, before + 1 + C, C)
    if C.min() < 1 or C.max() > nv:
        return None
    C = C - 1
    if info is not None:
        info.update(arr=arr, starts=starts, ends=ends, first=first, second=second, ftext=ftext, corner_starts=corners,
                    counts=counts, n_vertices=nv, relative=relative)
    if counts is None or not (counts != 3).any():
        return V.reshape(-1, 3), C.reshape(-1, 3), ftext
    return V.reshape(-1, 3), fan_triangles(counts, C), ftext


def _digit_table(width: int) -> np.ndarray:
    """ASCII digits of 0 .. 10**width - 1, zero-padded: ``(10**width, width)`` uint8."""
    n = np.arange(10 ** width)
    return (48 + (n[:, None] // 10 ** np.arange(width - 1, -1, -1)[None, :]) % 10).astype(np.uint8)


_TABLES: dict = {}


def _tables():
    """Digit tables and the ``%.9g`` layouts (built once, published in one step: frames are
    formatted on several threads)."""
    if not _TABLES:
        t = {"d5": _digit_table(5), "d4": _digit_table(4), "d2": _digit_table(2)}
        # source columns of one value: digits 0-8, '.', 'e', exponent sign, two exponent digits, '0', NUL
        DOT, E, ES, E1, E2, ZERO, NUL = 9, 10, 11, 12, 13, 14, 15
        layouts = np.full((14, 9, 15), NUL, np.int64)
        for case in range(14):                  # 0..12: exponent -4..8 (positional), 13: scientific
            for last in range(9):               # index of the last significant (non-zero) digit
                if case == 13:
                    cols = [0] + ([DOT] + list(range(1, last + 1)) if last else []) + [E, ES, E1, E2]
                else:
                    e = case - 4
                    if e >= 0:
                        cols = list(range(e + 1)) + ([DOT] + list(range(e + 1, last + 1)) if last > e else [])
                    else:
                        cols = [ZERO, DOT] + [ZERO] * (-e - 1) + list(range(last + 1))
                layouts[case, last, :len(cols)] = cols
        t["g9"] = layouts
        int_layouts = np.full((10, 9), 9, np.int64)          # by digit count: the last k of 9 digits
        for k in range(1, 10):
            int_layouts[k, :k] = np.arange(9 - k, 9)
        t["int"] = int_layouts
        t["d4w"] = np.ascontiguousarray(t["d4"]).view(np.uint32).ravel()   # four digits as one word
        # 10.0 ** k for k = 0 .. 308, by the same power function as an array of exponents gets
        # (the scaling looks them up instead of raising 10 to a power per value)
        t["p10"] = 10.0 ** np.arange(309, dtype=np.int64)
        _TABLES.update(t)
    return _TABLES


def _nine_digits(M: np.ndarray) -> np.ndarray:
    """``(N, 9)`` ASCII digits of integers ``0 <= M < 10**9``, zero-padded."""
    t = _tables()
    return np.concatenate([np.take(t["d5"], M // 10000, axis=0), np.take(t["d4"], M % 10000, axis=0)], axis=1)


def _by_layout(out: np.ndarray, src: np.ndarray, key: np.ndarray, layouts: np.ndarray, offset: int) -> None:
    """``out[i, offset:] = src[i, layouts[key[i]]]``, one group of rows per layout present (a few)."""
    for k in np.flatnonzero(np.bincount(key, minlength=len(layouts))):
        rows = np.flatnonzero(key == k)
        cols = layouts[k]
        out[rows, offset:offset + len(cols)] = np.take(src, rows, axis=0)[:, cols]


def format_g9(values: np.ndarray) -> np.ndarray:
    """``"%.9g"`` of each of ``values (N,)`` (finite float32 values, or float64 the caller rounded
    to float32; magnitudes within 1e-99 .. 1e99), vectorized: an ``(N, 16)`` uint8 array of ASCII
    characters, 0 where unused.

    The text is byte for byte that of ``"%.9g" % v`` (correctly rounded: the value is scaled by an
    exact power of ten, exact for float32 input in the positional range; halfway cases round to
    even); 9 significant digits read back as exactly the float32 value.
    """
    v = np.asarray(values, np.float64).ravel()
    M, e, zero = _g9_decimal(v)
    return _g9_layout(v, M, e, zero)


def _g9_decimal(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nine significant digits ``M`` (``10**8 <= M < 10**9``, 0 for zero) and the decimal
    exponent ``e`` of each of ``v (N,)`` (``|v|`` rounds to ``M * 10**(e - 8)``), and where ``v`` is 0."""
    a = np.abs(v)
    zero = a == 0
    safe = np.where(zero, 1.0, a)
    e = np.floor(np.log10(safe)).astype(np.int64)
    p10 = _tables()["p10"]
    for _ in range(3):
        k = 8 - e
        scaled = np.where(k >= 0, safe * p10[np.clip(k, 0, 308)], safe / p10[np.clip(-k, 0, 308)])
        M = np.rint(scaled).astype(np.int64)
        high, low = M >= 1_000_000_000, M < 100_000_000
        if not (high.any() or low.any()):
            break
        # log10 was off by one near a power of ten, or rounding carried into a tenth digit
        e = e + high - low
    over = M >= 1_000_000_000
    M = np.where(over, M // 10, M)
    e = np.where(zero, 0, e + over)
    M = np.where(zero, 0, M)
    return M, e, zero


def _g9_layout(v: np.ndarray, M: np.ndarray, e: np.ndarray, zero: np.ndarray) -> np.ndarray:
    """:func:`format_g9`'s ``(N, 16)`` text of the values ``v`` with digits ``M`` and exponents ``e``."""
    N = len(v)
    D = _nine_digits(M)
    last = np.where(zero, 0, 8 - np.argmax(D[:, ::-1] != 48, axis=1))
    t = _tables()
    ea = np.minimum(np.abs(e), 99)
    src = np.empty((N, 16), np.uint8)
    src[:, :9] = D
    src[:, 9], src[:, 10], src[:, 14], src[:, 15] = 46, 101, 48, 0     # '.', 'e', '0', NUL
    src[:, 11] = np.where(e < 0, 45, 43)                               # exponent sign
    src[:, 12:14] = np.take(t["d2"], ea, axis=0)
    case = np.where((e >= -4) & (e < 9), e + 4, 13)
    out = np.zeros((N, 16), np.uint8)
    out[:, 0] = np.where(np.signbit(v), 45, 0)
    _by_layout(out, src, case * 9 + last, t["g9"].reshape(-1, 15), 1)
    return out


#: powers of ten as int64, 10**0 .. 10**12
_P10 = 10 ** np.arange(13, dtype=np.int64)


def _twelve_digits(M: np.ndarray, t: dict) -> np.ndarray:
    """``(N, 12)`` ASCII digits of integers ``0 <= M < 10**12``, zero-padded (three gathers of four
    digits each, as 32-bit words)."""
    d4 = t["d4w"]
    words = np.empty((len(M), 3), np.uint32)
    high = M // 100_000_000
    low = (M - high * 100_000_000).astype(np.int32)            # < 10**8: 32-bit arithmetic
    mid = low // 10_000
    np.take(d4, high, out=words[:, 0])
    np.take(d4, mid, out=words[:, 1])
    np.take(d4, low - mid * 10_000, out=words[:, 2])
    return words.view(np.uint8)


def g9_fields(values: np.ndarray) -> np.ndarray:
    """The ``"%.9g"`` text of each of ``values`` (as :func:`format_g9` takes them) as an ``(N, w)``
    uint8 array whose non-zero bytes, in order, are the text (the zeros may be anywhere): the
    same bytes as :func:`format_g9`'s rows, built faster for the usual case.

    A value printed positionally (decimal exponent -4 .. 8, the coordinates of most meshes) is
    laid out in fixed columns, without a per-value gather: the sign, the integer part's digits
    (leading zeros blank, the units digit always shown), the point and the fraction's digits
    (trailing zeros blank; no point when none is left); the few others get :func:`format_g9`'s
    text in the first 16 columns.
    """
    v = np.asarray(values, np.float64).ravel()
    N = len(v)
    M, e, zero = _g9_decimal(v)
    positional = (e >= -4) & (e < 9)
    sci = None if positional.all() else np.flatnonzero(~positional)
    ep = np.where(positional, e, 0)
    n_int = max(int(ep.max(initial=0)) + 1, 1)                 # integer digits needed (e + 1)
    n_frac = min(12, 8 - int(ep.min(initial=8)))                # fraction digits 9 digits can reach
    width = max(1 + n_int + 1 + n_frac, 16 if sci is not None else 0)
    out = np.zeros((N, width), np.uint8)
    out[:, 0] = np.where(np.signbit(v), 45, 0)
    t = _tables()
    # integer part I and fraction digits F (12 of them: weights 10**-1 .. 10**-12) of M * 10**(e - 8)
    if n_int == 1 and int(ep.max(initial=-1)) < 0:           # |v| < 1 throughout: no integer digit
        I = np.zeros(N, np.int64)
        F = M * _P10[4 + ep]
    else:
        I = np.where(ep >= 0, M // _P10[np.clip(8 - ep, 0, 8)], 0)
        F = (M - I * _P10[np.clip(8 - ep, 0, 12)]) * _P10[4 + ep]
    if n_int == 1:                                              # |v| < 10: the units digit alone
        out[:, 1] = 48 + I
    else:
        ID = _twelve_digits(I, t)[:, 12 - n_int:]
        shown = np.arange(9 - n_int, 9)[None, :] >= (8 - np.maximum(ep, 0))[:, None]
        out[:, 1:1 + n_int] = ID * shown
    if n_frac:
        FD = _twelve_digits(F, t)[:, :n_frac]
        # a digit is kept up to the last non-zero one; the point when any is left
        n_kept = n_frac - np.argmax(FD[:, ::-1] != 48, axis=1)
        n_kept[F == 0] = 0
        out[:, 1 + n_int] = np.where(n_kept > 0, 46, 0)
        out[:, 2 + n_int:2 + n_int + n_frac] = FD * (np.arange(n_frac)[None, :] < n_kept[:, None])
    if sci is not None:
        out[sci] = 0
        out[sci, :16] = _g9_layout(v[sci], M[sci], e[sci], zero[sci])
    return out


def format_int(values: np.ndarray) -> np.ndarray:
    """``"%d"`` of integers ``0 <= values < 10**9`` (``(N,)``): an ``(N, 9)`` uint8 array, 0 where unused."""
    v = np.asarray(values, np.int64).ravel()
    D = np.zeros((len(v), 10), np.uint8)
    D[:, :9] = _nine_digits(v)
    count = np.where(v == 0, 1, 9 - np.argmax(D[:, :9] != 48, axis=1))
    out = np.zeros((len(v), 9), np.uint8)
    _by_layout(out, D, count, _tables()["int"], 0)
    return out


def join_fields(prefix: bytes, fields: list[np.ndarray], sep: bytes = b" ") -> bytes:
    """One line per row: ``prefix`` then the fields (``(N, w)`` uint8 arrays, 0 = unused)
    separated by ``sep``, then a newline; the unused bytes removed."""
    N = len(fields[0])
    parts = [np.broadcast_to(np.frombuffer(prefix, np.uint8), (N, len(prefix)))]
    for i, f in enumerate(fields):
        if i:
            parts.append(np.broadcast_to(np.frombuffer(sep, np.uint8), (N, len(sep))))
        parts.append(f)
    parts.append(np.full((N, 1), ord("\n"), np.uint8))
    block = np.concatenate(parts, axis=1).ravel()
    return block[block != 0].tobytes()


def _g9_safe(A: np.ndarray) -> bool:
    """Whether :func:`g9_fields` formats every value of ``A`` (finite, of exponents it takes)."""
    A = np.abs(np.asarray(A, np.float64))
    return bool(np.isfinite(A).all() and not (A.size and (A.max() >= 1e99 or A[A > 0].min(initial=1.0) < 1e-99)))


def obj_colour_fields(colours: np.ndarray) -> list:
    """The r g b of ``colours (n, 3 or 4)`` (alpha left out: OBJ's ``v x y z r g b`` has none), float32
    ``%.9g``, for :func:`obj_vertex_text`, formatted once for every frame: ``(n, w)`` uint8 fields,
    or one list of texts per row for values :func:`g9_fields` does not take."""
    C = np.asarray(colours, np.float64)[:, :3].astype(np.float32)
    if not _g9_safe(C):
        return ["%.9g %.9g %.9g" % tuple(r) for r in C.astype(np.float64).tolist()]
    G = g9_fields(C.ravel()).reshape(len(C), 3, -1)
    return [G[:, 0], G[:, 1], G[:, 2]]


def obj_vertex_text(vertices: np.ndarray, prefix: bytes = b"v ", colour_fields: list | None = None) -> bytes:
    """``"v %.9g %.9g %.9g\\n"`` for every row of ``vertices (n, 3)`` (float32 values), vectorized;
    with ``colour_fields`` (:func:`obj_colour_fields`) ``"v x y z r g b"``."""
    V = np.asarray(vertices)
    texts = colour_fields is not None and isinstance(colour_fields[0], str)
    if not _g9_safe(V) or texts:
        # never the case for exports (checked finite float32); keep %-formatting's text
        rows = np.asarray(V, np.float64).tolist()
        if colour_fields is None:
            line = prefix.decode() + "%.9g %.9g %.9g\n"
            return ((line * len(V)) % tuple(x for r in rows for x in r)).encode()
        colour = colour_fields if texts else [b" ".join(bytes(f[i][f[i] != 0]) for f in colour_fields).decode()
                                              for i in range(len(V))]
        return "".join(prefix.decode() + "%.9g %.9g %.9g " % tuple(r) + c + "\n" for r, c in zip(rows, colour)).encode()
    G = g9_fields(V.ravel()).reshape(len(V), 3, -1)
    return join_fields(prefix, [G[:, 0], G[:, 1], G[:, 2]] + list(colour_fields or []))


def obj_face_text(faces: np.ndarray, with_normals: bool = False) -> bytes:
    """``"f a b c\\n"`` (or ``"f a//a b//b c//c\\n"``) lines of 0-based ``faces (m, 3)``, 1-based."""
    F = np.asarray(faces, np.int64) + 1
    D = format_int(F.ravel()).reshape(len(F), 3, -1)
    if not with_normals:
        return join_fields(b"f ", [D[:, 0], D[:, 1], D[:, 2]])
    slash = np.broadcast_to(np.frombuffer(b"//", np.uint8), (len(F), 2))
    fields = [np.concatenate([D[:, k], slash, D[:, k]], axis=1) for k in range(3)]
    return join_fields(b"f ", fields)
