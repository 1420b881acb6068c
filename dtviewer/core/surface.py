"""What a target file holds besides its shape, for the export: texture coordinates, materials,
vertex colours, its own normals.

The exports write the target's vertices and faces as :func:`dtviewer.core.meshio.load_mesh` reads
them; :func:`read_surface` reads the rest of the target file once per export (the file's bytes
are first looked at for the lines or properties that hold any of it: nothing is parsed when there
is none) and gives a :class:`Surface` matched to those faces, corner by corner:

- OBJ: ``vt`` texture coordinates with their per-corner indices (``f v/vt``, ``f v/vt/vn``; a
  seam gives one vertex several coordinates), polygons triangulated as the reader triangulates
  them; the ``usemtl`` material of each face and the ``mtllib`` libraries; colours after a
  vertex's x y z (``v x y z r g b``); normals given per corner (``f v//vn`` whose normal index is
  not the same for every corner of a vertex: hard edges, custom normals);
- PLY: per-vertex texture coordinates (``u v``, ``s t``, ``texture_u texture_v``,
  ``texture_s texture_t``), colours (``red green blue``), normals (``nx ny nz``);
- glTF / GLB: ``TEXCOORD_0`` of a file of one mesh (its primitives in order), ``COLOR_0``,
  materials and ``NORMAL``.

Texture coordinates are kept as the OBJ, PLY and USD conventions have them (``v`` up, the origin
at the image's bottom left); glTF's ``TEXCOORD_0`` has the origin at the top left and is stored
``(u, 1 - v)`` (read and written so).

What an export format cannot hold is warned about, one :class:`~dtviewer.core.errors.DtviewerWarning`
per kind, ``<target file>: ... are not exported (...)`` (:meth:`Surface.warn_unexported`), and
so is a target file whose attributes cannot be matched to the mesh read (changed since it was
read, or corners without texture coordinates).
"""

from __future__ import annotations

import itertools
import json
import os
import re
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DtviewerWarning


@dataclass
class Surface:
    """A target's attributes, matched to its ``faces (m, 3)`` of ``n_vertices`` vertices.

    Attributes
    ----------
    path : the target file
    uv : (k, 2) float64 texture coordinates (``v`` up), or None
    uv_faces : (m, 3) int64, each triangle corner's row of ``uv`` (None with ``uv``)
    materials : material names, in the order of their first face
    face_materials : (m,) int64, each face's index into ``materials``; -1 before the first
        ``usemtl`` (None: no materials)
    groups, face_groups : the OBJ's face groups (``g`` lines) and each face's index into them, as
        ``materials`` and ``face_materials``
    mtllibs : the material libraries the file names (resolved against its folder; those found)
    missing_mtllibs : the names of material libraries the file names that are not found
    lost : ``{kind: why}`` what the file holds that no export carries (kind: "vertex colours",
        "normals", ...), warned about by every export
    """

    path: Path
    n_vertices: int
    uv: np.ndarray | None = None
    uv_faces: np.ndarray | None = None
    materials: list[str] = field(default_factory=list)
    face_materials: np.ndarray | None = None
    groups: list[str] = field(default_factory=list)
    face_groups: np.ndarray | None = None
    mtllibs: list[Path] = field(default_factory=list)
    missing_mtllibs: list[str] = field(default_factory=list)
    lost: dict[str, str] = field(default_factory=dict)
    faces: np.ndarray | None = field(default=None, repr=False)
    per_vertex: bool = False          # uv given per vertex by the file (PLY, glTF): uv_faces is faces
    _vertex_uv: object = field(default=False, repr=False)
    _split: object = field(default=None, repr=False)

    @property
    def has_uv(self) -> bool:
        return self.uv is not None

    @property
    def has_materials(self) -> bool:
        return self.face_materials is not None

    def vertex_uv(self) -> np.ndarray | None:
        """``(n, 2)`` one texture coordinate per vertex, when every corner of each vertex has the
        same one (no seam; compared by value); None when a vertex has several (or no ``uv``).
        A vertex no face uses gets ``(0, 0)``."""
        if self._vertex_uv is False:
            self._vertex_uv = None
            if self.uv is not None and self.per_vertex:
                self._vertex_uv = self.uv
            elif self.uv is not None:
                corners = self.uv[self.uv_faces.ravel()]
                vertex = self.faces.ravel()
                out = np.zeros((self.n_vertices, 2))
                out[vertex] = corners
                if np.array_equal(out[vertex], corners):
                    self._vertex_uv = out
        return self._vertex_uv

    def corner_uv(self) -> np.ndarray:
        """``(m, 3, 2)`` each triangle corner's texture coordinate."""
        return self.uv[self.uv_faces]

    def split(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One vertex per distinct (vertex, texture coordinate) pair, as glTF needs (one
        ``TEXCOORD_0`` per vertex): ``(source (N,), faces (m, 3), uv (N, 2))``.  Vertex ``i < n``
        stays vertex ``i`` (with the texture coordinate of its first corner in face order); each
        other coordinate of a vertex (a seam) is a copy appended after the ``n``, in the order of
        its first corner; ``source[j]`` is the target vertex copy ``j`` is of."""
        if self._split is None:
            self._split = self._split_corners()
        return self._split

    def _split_corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        vertex = self.faces.ravel()
        corners = self.corner_uv().reshape(-1, 2)
        n = self.n_vertices
        # a corner's key: its vertex and the exact bits of its coordinate
        key = np.empty(len(vertex), dtype=[("v", "<i8"), ("u", "<f8"), ("w", "<f8")])
        key["v"], key["u"], key["w"] = vertex, corners[:, 0], corners[:, 1]
        uniq, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        order = np.argsort(first, kind="stable")          # the pairs in the order of their first corner
        rank = np.empty(len(order), np.int64)
        rank[order] = np.arange(len(order))
        pair_vertex = uniq["v"][order]
        # the first pair of each vertex keeps the vertex's index; the others are appended
        is_first = np.zeros(len(order), bool)
        _, first_of_vertex = np.unique(pair_vertex, return_index=True)
        is_first[first_of_vertex] = True
        index = np.empty(len(order), np.int64)
        index[is_first] = pair_vertex[is_first]
        extra = np.flatnonzero(~is_first)
        index[extra] = n + np.arange(len(extra))
        source = np.concatenate([np.arange(n), pair_vertex[extra]])
        uv = np.zeros((len(source), 2))
        uv[index] = np.stack([uniq["u"][order], uniq["w"][order]], axis=1)
        faces = index[rank[inverse]].reshape(-1, 3)
        return source, faces, uv

    def warn_unexported(self, fmt: str, *, also=(), stacklevel: int = 2) -> dict[str, str]:
        """Warn (one line per kind) what the target has that ``fmt`` (and the formats ``also``
        written beside it: a rig's GLB) does not carry; returns them."""
        lost = dict(self.lost)
        for other in also:
            if other != fmt:
                for kind, why in self._format_lost(other).items():
                    lost.setdefault(kind, why)
        lost.update(self._format_lost(fmt))
        for kind, why in lost.items():
            verb = "is" if kind.endswith("library") else "are"
            warnings.warn(f"{self.path}: {kind} {verb} not exported ({why})", DtviewerWarning,
                          stacklevel=stacklevel + 1)
        return lost

    def _format_lost(self, fmt: str) -> dict[str, str]:
        lost = {}
        if self.uv is not None:
            if fmt == "ply" and self.vertex_uv() is None:
                lost["texture coordinates"] = ("they differ between the corners of a vertex at UV seams, and a "
                                               "PLY vertex holds one; export obj, usd or glb to keep them")
        if self.face_materials is not None and fmt in ("ply", "glb"):
            lost["materials"] = (("a PLY file has no materials" if fmt == "ply" else "the GLB has one primitive, without materials")
                                 + "; "
                                 "export obj (usemtl and mtllib) or usd (material subsets) to keep them")
        if self.face_groups is not None and len(set(self.face_groups.tolist())) > 1 and fmt not in ("obj", "npz"):
            lost["face groups"] = ("OBJ's g groups have no place in " + ("a GLB" if fmt == "glb" else "USD" if
                                   fmt.startswith("usd") else "a PLY file") + "; export obj or npz to keep them")
        if self.missing_mtllibs and fmt == "obj":
            lost["material libraries"] = (f"{', '.join(repr(m) for m in self.missing_mtllibs)} named by its "
                                          "mtllib are not found beside it; the OBJ files name the materials "
                                          "(usemtl) without them")
        return lost

    def manifest(self, fmt: str) -> dict:
        """What the export carried, for its manifest's ``surface`` key."""
        out: dict = {}
        if self.uv is not None and not (fmt == "ply" and self.vertex_uv() is None):
            out["texture_coordinates"] = "per vertex" if self.vertex_uv() is not None else "per corner"
        if self.face_materials is not None and fmt in ("obj", "usd", "usda", "npz"):
            out["materials"] = list(self.materials)
        if self.face_groups is not None and fmt in ("obj", "npz"):
            out["groups"] = list(self.groups)
        return out


def read_surface(path, faces: np.ndarray, n_vertices: int, vertices: np.ndarray | None = None) -> Surface | None:
    """The attributes of the target file ``path`` matched to ``faces`` (as
    :func:`~dtviewer.core.meshio.load_mesh` read them); None when it has none (or no path).
    ``vertices``: the mesh's, which a PLY's per-vertex texture coordinates are matched to too (its
    x y z, to float32 rounding): a PLY written again with its vertices in another order has the
    same count.

    A file whose attributes cannot be matched to ``faces`` (it changed since the mesh was read,
    or its faces differ), cannot be read now, or whose attributes this reader cannot take, gives
    a warning and None: the export then carries only the shape."""
    if path is None:
        return None
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".obj", ".ply", ".glb", ".gltf"):
        return None
    F = np.asarray(faces, np.int64)
    try:
        data = path.read_bytes()
    except OSError as exc:
        warnings.warn(f"{path}: its texture coordinates and materials, if it has any, are not exported (the "
                      f"file cannot be read now: {exc.strerror or exc}); load it again and export",
                      DtviewerWarning, stacklevel=2)
        return None
    try:
        if suffix == ".obj":
            surface = _read_obj(path, data, F, n_vertices)
        elif suffix == ".ply":
            surface = _read_ply(path, data, n_vertices, vertices)
        elif suffix in (".glb", ".gltf"):
            surface = _read_gltf(path, data, n_vertices, F, vertices)
        else:
            return None
    except _Unmatched as exc:
        warnings.warn(f"{path}: {exc.kind} are not exported ({exc})", DtviewerWarning, stacklevel=2)
        return None
    except (ValueError, IndexError, KeyError, TypeError, OverflowError, struct.error, UnicodeError) as exc:
        # a layout this reader does not take (the mesh reader read the file): the shape is exported
        warnings.warn(f"{path}: its texture coordinates and materials, if it has any, are not exported (they "
                      f"cannot be read: {type(exc).__name__}: {exc})", DtviewerWarning, stacklevel=2)
        return None
    if surface is not None:
        surface.faces = F
        if surface.uv is not None and surface.per_vertex:
            surface.uv_faces = F
    return surface


class _Unmatched(Exception):
    """The file's attributes do not match the mesh read from it."""

    def __init__(self, kind: str, why: str) -> None:
        super().__init__(why)
        self.kind = kind


# ---------------------------------------------------------------------------
# OBJ

def _obj_more(data: bytes) -> bool:
    """Whether an OBJ file's bytes may hold texture coordinates, materials or vertex colours
    (``vt``, ``usemtl``, ``mtllib``, a first ``v`` line of more than four numbers): a few scans
    of the bytes, without a parse."""
    if b"vt" in data and re.search(rb"(?m)^[ \t]*vt[ \t]", data):
        return True
    if b"usemtl" in data or b"mtllib" in data:
        return True
    first = re.search(rb"(?m)^[ \t]*v[ \t][^\n]*", data)
    return first is not None and len(first.group(0).split(b"#")[0].split()) > 5




def _read_obj(path: Path, data: bytes, F: np.ndarray, n: int) -> Surface | None:
    from .meshio import fan_triangles, clean_obj

    if not _obj_more(data):
        # at most normals: one per vertex (f v//v, the usual) is what --normals writes again; only
        # normals given per corner (hard edges: another count of vn lines than of v lines) are
        # looked at further
        n_vn = data.count(b"\nvn ") + data.startswith(b"vn ")
        if not n_vn or n_vn == data.count(b"\nv ") + data.startswith(b"v "):
            return None
    text = clean_obj(data)
    read = _obj_lines_fast(text)
    if read is None:
        read = _obj_lines(text)
    (n_v, uv, face_words, face_at, poly_material, poly_group, materials, groups, libraries, colours) = read
    if not face_words:
        return None
    corners = _obj_corners(face_words, face_at)
    if corners is None:
        return None                    # the mesh reader refused or read this otherwise
    counts, v_corners, vt_corners, vn_corners = corners
    if int(counts.min()) < 3:
        return None
    has_vt = np.add.reduceat(vt_corners > 0, np.cumsum(counts) - counts) == counts
    with_vt, without_vt = int(has_vt.sum()), int((~has_vt).sum())
    with_vn = int((vn_corners > 0).sum())
    counts_a = np.asarray(counts, np.int64)
    Fv = fan_triangles(counts_a, np.asarray(v_corners, np.int64) - 1)
    if n_v != n or not np.array_equal(Fv, F):
        kinds = "texture coordinates and materials" if len(uv) or materials else "the file's attributes"
        raise _Unmatched(kinds, f"its faces are not those of the mesh read from it (it changed since?); "
                         "load it again and export")
    s = Surface(path, n)
    if colours:
        s.lost["vertex colours"] = "OBJ's 'v x y z r g b' belong to the reference's vertices; no export writes them"
    if with_vt and without_vt:
        s.lost["texture coordinates"] = (f"{without_vt} of its {len(counts)} faces have none (f v, not f v/vt); "
                                         "give every face its texture coordinates")
    elif with_vt:
        T = fan_triangles(counts_a, np.asarray(vt_corners, np.int64) - 1)
        if T.min() < 0 or T.max() >= len(uv):
            s.lost["texture coordinates"] = (f"a face uses texture coordinate {int(T.max()) + 1 if T.max() >= len(uv) else int(T.min()) + 1}"
                                             f" of {len(uv)}; fix its f lines")
        else:
            s.uv = np.asarray(uv, np.float64).reshape(-1, 2)
            s.uv_faces = T
    if with_vn:
        N = fan_triangles(counts_a, np.asarray(vn_corners, np.int64) - 1).ravel()
        V = Fv.ravel()
        given = N >= 0                                # a corner without a normal (f v, v/vt) is no hard edge
        first = np.full(n, -2, np.int64)
        first[V[given][::-1]] = N[given][::-1]        # each vertex's normal at its first corner that has one
        if not np.array_equal(first[V[given]], N[given]):
            s.lost["normals given per corner (hard edges)"] = (
                "they belong to the reference's shape; --normals writes each frame's own smooth normals")
    if groups:
        s.groups = list(groups)
        s.face_groups = np.repeat(np.asarray(poly_group, np.int64), counts_a - 2)
    if materials:
        s.materials = list(materials)
        s.face_materials = np.repeat(np.asarray(poly_material, np.int64), counts_a - 2)
    for raw in libraries:
        found = _mtllib_files(path.parent, raw)
        if found is None:
            s.missing_mtllibs.append(raw.decode("utf-8", "replace"))
        else:
            s.mtllibs += [f for f in found if f not in s.mtllibs]
    if (s.uv is None and s.face_materials is None and s.face_groups is None and not s.lost and not s.mtllibs
            and not s.missing_mtllibs):
        return None
    return s


def _obj_lines(text: bytes):
    """What :func:`_read_obj` takes of a cleaned OBJ text, line by line (continued lines, relative
    indices, any layout): ``(v lines, texture coordinates, each face's corner words, the v, vt and
    vn lines before each face, each face's material and group, the materials and groups by name,
    the mtllib lines, whether vertices have colours)``."""
    from .meshio import obj_logical_lines

    n_v = n_vt = n_vn = 0
    uv: list[tuple[float, float]] = []
    poly_material: list[int] = []
    poly_group: list[int] = []
    groups: dict[str, int] = {}
    group = -1
    materials: dict[str, int] = {}
    libraries: list[bytes] = []
    current = -1
    colours = False
    face_words: list[list[bytes]] = []
    face_at: list[tuple[int, int, int]] = []       # the v, vt and vn lines before each face line
    for i, line in obj_logical_lines(text):
        words = line.split()
        if not words:
            continue
        key = words[0]
        if key == b"v":
            n_v += 1
            if len(words) >= 7:
                colours = True
        elif key == b"vt":
            try:
                u = float(words[1])
                v = float(words[2]) if len(words) > 2 else 0.0
            except (ValueError, IndexError):
                raise _Unmatched("texture coordinates", f"line {i} ({line.decode('utf-8', 'replace')[:60]!r}) "
                                 "is not 'vt u v'") from None
            uv.append((u, v))
            n_vt += 1
        elif key == b"vn":
            n_vn += 1
        elif key in (b"f", b"fo"):
            face_words.append(words[1:])
            face_at.append((n_v, n_vt, n_vn))
            poly_material.append(current)
            poly_group.append(group)
        elif key == b"usemtl":
            name = line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else ""
            current = materials.setdefault(name, len(materials))
        elif key == b"g":
            name = line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else ""
            group = groups.setdefault(name, len(groups))
        elif key == b"mtllib" and len(words) > 1:
            libraries.append(line.split(None, 1)[1].strip())
    return (n_v, uv, face_words, face_at, poly_material, poly_group, materials, groups, libraries, colours)


def _obj_lines_fast(text: bytes):
    """:func:`_obj_lines` of the usual file (no continued line, no ``fo`` line, no relative
    index), with the lines sorted by keyword in bulk; None for another file."""
    if b"\\" in text or b"\nfo" in text or text.startswith(b"fo"):
        return None
    lines = text.split(b"\n")
    heads = [line[:2] for line in lines]
    faces = [i for i, h in enumerate(heads) if h == b"f " or h == b"f\t"]
    face_words = [lines[i].split()[1:] for i in faces]
    if any(b"-" in w for words in face_words for w in words):
        return None
    n_v = heads.count(b"v ") + heads.count(b"v\t")
    vt_lines = [lines[i][2:] for i, h in enumerate(heads) if h == b"vt"]
    numbers = b" ".join(vt_lines).split()
    uv: list = []
    if vt_lines:
        width = len(numbers) // len(vt_lines)
        if width not in (2, 3) or width * len(vt_lines) != len(numbers):
            return None
        try:
            uv = np.array(list(map(float, numbers)), np.float64).reshape(-1, width)[:, :2]
        except ValueError:
            return None
    first_v = next((lines[i] for i, h in enumerate(heads) if h == b"v " or h == b"v\t"), b"")
    colours = len(first_v.split()) >= 7
    # a bare "g" line (no name: back to the unnamed group) is its whole line
    special = [i for i, h in enumerate(heads) if h in (b"us", b"g ", b"g\t", b"g", b"g\r", b"mt")]
    materials: dict[str, int] = {}
    groups: dict[str, int] = {}
    libraries: list[bytes] = []
    material_at, group_at = [], []         # (line, index) where each usemtl / g line sets its value
    for i in special:
        words = lines[i].split(None, 1)
        key = words[0] if words else b""
        rest = words[1].strip() if len(words) > 1 else b""
        if key == b"usemtl":
            material_at.append((i, materials.setdefault(rest.decode("utf-8", "replace"), len(materials))))
        elif key == b"g":
            group_at.append((i, groups.setdefault(rest.decode("utf-8", "replace"), len(groups))))
        elif key == b"mtllib" and rest:
            libraries.append(rest)

    def per_face(at):
        if not at:
            return [-1] * len(faces)
        where = np.searchsorted(np.array([i for i, _ in at]), np.array(faces, np.int64)) - 1
        values = np.array([v for _, v in at] + [-1], np.int64)       # -1: before the first
        return values[where].tolist()

    return (n_v, uv, face_words, None, per_face(material_at), per_face(group_at), materials, groups,
            libraries, colours)


def _obj_corners(face_words: list[list[bytes]], face_at: list[tuple[int, int, int]]):
    """``(corner counts, v, vt, vn)`` of the faces' corner words (``v``, ``v/vt``, ``v//vn``,
    ``v/vt/vn``), 1-based, 0 for an index not given, relative (negative) ones resolved against the
    lines before their face (``face_at``); None for a corner that is not whole numbers.  A file
    whose corners are all of one form (each the same count of ``/``), without relative indices (the
    usual), is read in bulk."""
    counts = np.fromiter((len(w) for w in face_words), np.int64, len(face_words))
    flat = [c for w in face_words for c in w]
    joined = b" ".join(flat)
    k = flat[0].count(b"/") if flat else 0
    double = b"//" in joined
    if b"-" not in joined and k <= 2 and set(map(bytes.count, flat, itertools.repeat(b"/"))) <= {k} and (
            not double or joined.count(b"//") == len(flat)):
        fields = (joined.replace(b"//", b"/0/") if double else joined).replace(b"/", b" ").split()
        if len(fields) == (k + 1) * len(flat):
            try:
                A = np.array(list(map(int, fields)), np.int64).reshape(len(flat), k + 1)
            except ValueError:
                return None
            zero = np.zeros(len(flat), np.int64)
            return (counts, A[:, 0], A[:, 1] if k >= 1 else zero, A[:, 2] if k == 2 else zero)
    v, t, nrm = [], [], []
    for words, (n_v, n_vt, n_vn) in zip(face_words, face_at or [(0, 0, 0)] * len(face_words)):
        for c in words:
            parts = c.split(b"/")
            try:
                vi = int(parts[0])
                ti = int(parts[1]) if len(parts) > 1 and parts[1] else 0
                ni = int(parts[2]) if len(parts) > 2 and parts[2] else 0
            except ValueError:
                return None
            v.append(vi if vi > 0 else n_v + 1 + vi)
            t.append(ti if ti >= 0 else n_vt + 1 + ti)
            nrm.append(ni if ni >= 0 else n_vn + 1 + ni)
    return counts, np.array(v, np.int64), np.array(t, np.int64), np.array(nrm, np.int64)


def _mtllib_files(folder: Path, raw: bytes) -> list[Path] | None:
    """The files an ``mtllib`` line names, resolved against the OBJ's folder: the whole rest of the
    line as one name when that file exists (names with spaces), else each word; None when one is
    missing."""
    def find(name: bytes) -> Path | None:
        p = folder / os.fsdecode(name)
        return Path(os.path.abspath(p)) if p.is_file() else None

    whole = find(raw)
    if whole is not None:
        return [whole]
    found = [find(w) for w in raw.split()]
    return None if any(f is None for f in found) else found


def mtllib_reference(mtl: Path, folder: Path) -> str | None:
    """The ``mtllib`` name an OBJ written into ``folder`` gives the material library ``mtl``: its
    path relative to the folder, with ``/`` (absolute when there is none, another drive); None when
    that text cannot be an OBJ line's name (a control character)."""
    try:
        rel = os.path.relpath(mtl, os.path.abspath(folder))
    except ValueError:
        rel = str(mtl)
    rel = rel.replace(os.sep, "/")
    if any(ord(c) < 32 or c == "#" for c in rel):
        return None
    return rel


# ---------------------------------------------------------------------------
# PLY

_PLY_UV = ((b"u", b"v"), (b"s", b"t"), (b"texture_u", b"texture_v"), (b"texture_s", b"texture_t"))
_PLY_TYPES = {b"char": "i1", b"int8": "i1", b"uchar": "u1", b"uint8": "u1", b"short": "i2", b"int16": "i2",
              b"ushort": "u2", b"uint16": "u2", b"int": "i4", b"int32": "i4", b"uint": "u4", b"uint32": "u4",
              b"float": "f4", b"float32": "f4", b"double": "f8", b"float64": "f8"}


def _read_ply(path: Path, data: bytes, n: int, vertices: np.ndarray | None = None) -> Surface | None:
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    end = re.search(rb"(?m)^end_header[ \t\r]*$", data[:1 << 20])
    if not data.startswith(b"ply") or end is None:
        return None
    header = data[:end.start()].replace(b"\r", b"\n").split(b"\n")
    fmt, elements = None, []
    for line in header[1:]:
        w = line.split()
        if not w or w[0] in (b"comment", b"obj_info"):
            continue
        if w[0] == b"format" and len(w) > 1:
            fmt = w[1]
        elif w[0] == b"element" and len(w) > 2:
            elements.append((w[1], int(w[2]), []))
        elif w[0] == b"property" and elements:
            if w[1] == b"list":
                elements[-1][2].append((w[-1], None))
            elif w[1] in _PLY_TYPES:
                elements[-1][2].append((w[-1], _PLY_TYPES[w[1]]))
            else:
                return None
    vertex = next((e for e in elements if e[0] == b"vertex"), None)
    if vertex is None or vertex[1] != n:
        return None
    names = [p[0] for p in vertex[2]]
    pair = next((p for p in _PLY_UV if p[0] in names and p[1] in names), None)
    s = Surface(path, n)
    if all(c in names for c in (b"red", b"green", b"blue")) or all(c in names for c in (b"r", b"g", b"b")):
        s.lost["vertex colours"] = "no export writes the reference's colours"
    if pair is None:
        return s if s.lost else None
    # the vertex records: the element must be the first, of scalar properties (as writers make it)
    if elements[0] is not vertex or any(t is None for _, t in vertex[2]):
        s.lost["texture coordinates"] = "its vertex element is not the first or has list properties, which this reader does not take"
        return s
    body_start = data.index(b"\n", end.start()) + 1
    if fmt == b"ascii":
        rows = np.fromstring(data[body_start:], np.float64, sep=" ")
        k = len(names)
        if rows.size < n * k:
            return s if s.lost else None
        rows = rows[:n * k].reshape(n, k)
        col = {p: rows[:, i].astype(t) for i, (p, t) in enumerate(vertex[2])}
    else:
        order = {b"binary_little_endian": "<", b"binary_big_endian": ">"}.get(fmt)
        if order is None:
            return None
        dtype = np.dtype([(f"p{i}", order + t) for i, (_, t) in enumerate(vertex[2])])
        if body_start + n * dtype.itemsize > len(data):
            return None
        rec = np.frombuffer(data, dtype, n, body_start)
        col = {p: rec[f"p{i}"] for i, (p, _) in enumerate(vertex[2])}
    if vertices is not None and all(c in col for c in (b"x", b"y", b"z")):
        X = np.stack([col[c].astype(np.float64) for c in (b"x", b"y", b"z")], axis=1)
        V = np.asarray(vertices, np.float64)
        size = float(np.linalg.norm(np.ptp(V, axis=0))) if len(V) else 0.0
        if X.shape != V.shape or not (np.abs(X - V) <= 1e-6 * (size or 1.0)).all():
            raise _Unmatched("texture coordinates", "its vertices are not those of the mesh read from it (it "
                             "changed since?); load it again and export")
    uv = np.stack([col[pair[0]].astype(np.float64), col[pair[1]].astype(np.float64)], axis=1)
    s.uv = uv
    s.per_vertex = True
    return s


# ---------------------------------------------------------------------------
# glTF

def _read_gltf(path: Path, data: bytes, n: int, F: np.ndarray | None = None,
               vertices: np.ndarray | None = None) -> Surface | None:
    """``TEXCOORD_0`` of a glTF / GLB holding one mesh (its primitives one after another, as the
    mesh reader joins them); the kinds no export carries (COLOR_0, materials, NORMAL).  The
    coordinates are taken only when the file's triangles (and, given, its vertices) are ``F`` (and
    ``vertices``), as the mesh reader reads them now: a file replaced since with one of the same
    vertex count gives none, and says so."""
    blob = b""
    try:
        if data[:4] == b"glTF":
            length = struct.unpack("<I", data[12:16])[0]
            doc = json.loads(data[20:20 + length])
            at = 20 + length + (-length % 4)
            if len(data) >= at + 8 and data[at + 4:at + 8] == b"BIN\0":
                blen = struct.unpack("<I", data[at:at + 4])[0]
                blob = data[at + 8:at + 8 + blen]
        else:
            doc = json.loads(data.decode("utf-8-sig"))
    except (ValueError, struct.error, UnicodeError):
        return None
    if not isinstance(doc, dict):
        return None
    meshes = doc.get("meshes") or []
    prims = [p for m in meshes if isinstance(m, dict) for p in (m.get("primitives") or []) if isinstance(p, dict)]
    attrs = [p.get("attributes") or {} for p in prims]
    s = Surface(path, n)
    if any("COLOR_0" in a for a in attrs):
        s.lost["vertex colours"] = "COLOR_0 belongs to the reference's vertices; no export writes it"
    if any("NORMAL" in a for a in attrs):
        s.lost["normals"] = "they belong to the reference's shape; --normals writes each frame's own"
    if any(p.get("material") is not None for p in prims) or doc.get("materials"):
        s.lost["materials"] = "the exports do not carry glTF materials"
    if not any("TEXCOORD_0" in a for a in attrs):
        return s if s.lost else None
    why = None
    if len(meshes) != 1 or len(doc.get("nodes") or []) != 1:
        why = "the file holds more than one mesh or node; this reader takes TEXCOORD_0 of a file of one"
    elif not all("TEXCOORD_0" in a for a in attrs):
        why = "some of its primitives have none"
    else:
        try:
            parts = [_gltf_accessor(doc, blob, a["TEXCOORD_0"], path) for a in attrs]
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            parts, why = None, f"its TEXCOORD_0 cannot be read ({exc})"
        if parts is not None:
            uv = np.concatenate(parts).astype(np.float64)
            if uv.shape != (n, 2):
                why = f"it has {len(uv)} of them for the {n} vertices read"
            elif F is not None:
                _gltf_same_mesh(path, data, F, vertices)
            if why is None:
                uv[:, 1] = 1.0 - uv[:, 1]         # glTF's origin is the image's top left
                s.uv = uv
                s.per_vertex = True
    if why is not None:
        s.lost["texture coordinates"] = why
    return s


def _gltf_same_mesh(path: Path, data: bytes, F: np.ndarray, vertices: np.ndarray | None) -> None:
    """Raise :class:`_Unmatched` unless the glTF's bytes ``data`` give the mesh reader's triangles
    ``F`` (and ``vertices``, to float32 rounding of the bounding box)."""
    from .meshio import MeshError, _read_gltf as read_mesh

    try:
        read = read_mesh(path, data)[0]
    except MeshError:
        read = None
    if read is None:
        raise _Unmatched("texture coordinates", "its triangles cannot be compared with those of the mesh read "
                         "from it; load it again and export")
    V, T = read[0], read[1]
    if T.shape != F.shape or not np.array_equal(T, F):
        raise _Unmatched("texture coordinates", "its faces are not those of the mesh read from it (it changed "
                         "since?); load it again and export")
    if vertices is not None:
        W = np.asarray(vertices, np.float64)
        size = float(np.linalg.norm(np.ptp(W, axis=0))) if len(W) else 0.0
        if V.shape != W.shape or not (np.abs(V - W) <= 1e-6 * (size or 1.0)).all():
            raise _Unmatched("texture coordinates", "its vertices are not those of the mesh read from it (it "
                             "changed since?); load it again and export")


def _gltf_accessor(doc: dict, blob: bytes, index: int, path: Path) -> np.ndarray:
    a = doc["accessors"][index]
    if a.get("type") != "VEC2" or a.get("sparse") is not None:
        raise ValueError("not a plain VEC2 accessor")
    comp = {5126: ("<f4", None), 5121: ("u1", 255.0), 5123: ("<u2", 65535.0)}[a["componentType"]]
    view = doc["bufferViews"][a["bufferView"]]
    buffer = doc["buffers"][view["buffer"]]
    uri = buffer.get("uri")
    if uri is None:
        raw = blob
    elif uri.startswith("data:"):
        import base64

        raw = base64.b64decode(uri.split(",", 1)[1])
    else:
        from urllib.parse import unquote

        name = unquote(uri)
        if "/" in name or "\\" in name or name.startswith("."):
            raise ValueError("its buffer is not a file beside it")
        raw = (path.parent / name).read_bytes()
    dt = np.dtype(comp[0])
    stride = view.get("byteStride") or 2 * dt.itemsize
    start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
    count = a["count"]
    out = np.ndarray((count, 2), dt, raw, start, (stride, dt.itemsize)).copy()
    if comp[1] is not None:
        if not a.get("normalized"):
            raise ValueError("integer texture coordinates that are not normalized")
        out = out.astype(np.float32) / np.float32(comp[1])
    return out.astype(np.float32)
