"""What a target file holds besides its shape, for the export: texture coordinates, materials,
vertex colours, its own normals.

The exports write the target's vertices and faces as :func:`dtviewer.core.meshio.load_mesh` reads
them, and the rest of the file as the same reading found it: ``load_mesh`` gives the
:class:`Surface` of the file's bytes with the mesh (``Mesh.surface``: :func:`obj_attributes`,
:func:`ply_attributes`, :func:`gltf_attributes`), matched to its faces corner by corner; nothing
reads the file again at export, so a file changed or replaced since gives nothing of another mesh.
Nothing is parsed for a file that holds none of it (an OBJ's lines as the mesh reader found them
are looked at; a plain OBJ's coordinates and corners are read in bulk from them, :func:`_obj_bulk`):

- OBJ: ``vt`` texture coordinates with their per-corner indices (``f v/vt``, ``f v/vt/vn``; a
  seam gives one vertex several coordinates), polygons triangulated as the reader triangulates
  them; the ``usemtl`` material of each face and the ``mtllib`` libraries; colours after a
  vertex's x y z (``v x y z r g b``); normals given per corner (``f v//vn`` whose normal index is
  not the same for every corner of a vertex: hard edges, custom normals);
- PLY: per-vertex texture coordinates (``u v``, ``s t``, ``texture_u texture_v``,
  ``texture_s texture_t``), colours (``red green blue``), normals (``nx ny nz``);
- glTF / GLB: ``TEXCOORD_0`` of every mesh the reader reads, in its vertex order (its glTF reader
  reads them beside the positions), ``COLOR_0``, materials and ``NORMAL``.

Texture coordinates are kept as the OBJ, PLY and USD conventions have them (``v`` up, the origin
at the image's bottom left); glTF's ``TEXCOORD_0`` has the origin at the top left and is stored
``(u, 1 - v)`` (read and written so).

What an export format cannot hold is warned about, one :class:`~dtviewer.core.errors.DtviewerWarning`
per kind, ``<target file>: ... are not exported (...)`` (:meth:`Surface.warn_unexported`), and
so is a target file whose attributes cannot be read (a layout this reader does not take, or
corners without texture coordinates).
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
    objects, face_objects : the OBJ's objects, one name per ``o`` line in file order (a name may
        repeat: each line starts an object, as OBJ importers take it), and each face's index into
        them (-1 before the first)
    smoothing, face_smoothing : the OBJ's smoothing groups (``s`` lines: ``0``, ``off``, ``1``...),
        as ``groups``
    elements : the OBJ's line and point elements (``l``, ``p``) in file order, each ``(keyword,
        0-based vertices (k,), the triangles before it, its object: index into objects, -1)``
    mtllibs : the material libraries the file names (resolved against its folder; those found)
    missing_mtllibs : the names of material libraries the file names that are not found
    colours : (n, 3) or (n, 4) float64 vertex colours (red, green, blue, and alpha with 4), as the
        file gives them with integers scaled to 0..1 (no colour space is converted), or None
    colours_8bit : the file stores them as bytes (a PLY's ``uchar``): a PLY export writes bytes
        again, the same ones
    colours_obj : they are OBJ's ``v x y z r g b``: an OBJ export writes them so too
    lost : ``{kind: why}`` what the file holds that no export carries (kind: "normals",
        "materials", ...), warned about by every export
    looks : each of ``materials``' appearance, a :class:`~dtviewer.core.looks.Look` or None (a
        glTF's materials, read with the mesh; an OBJ's from its ``mtllibs``, read when first asked,
        :meth:`material_looks`)
    """

    path: Path
    n_vertices: int
    uv: np.ndarray | None = None
    uv_faces: np.ndarray | None = None
    materials: list[str] = field(default_factory=list)
    face_materials: np.ndarray | None = None
    groups: list[str] = field(default_factory=list)
    face_groups: np.ndarray | None = None
    objects: list[str] = field(default_factory=list)
    face_objects: np.ndarray | None = None
    smoothing: list[str] = field(default_factory=list)
    face_smoothing: np.ndarray | None = None
    elements: list = field(default_factory=list)
    mtllibs: list[Path] = field(default_factory=list)
    missing_mtllibs: list[str] = field(default_factory=list)
    lost: dict[str, str] = field(default_factory=dict)
    faces: np.ndarray | None = field(default=None, repr=False)
    colours: np.ndarray | None = field(default=None, repr=False)
    colours_8bit: bool = False
    colours_obj: bool = False
    per_vertex: bool = False          # uv given per vertex by the file (PLY, glTF): uv_faces is faces
    looks: list | None = field(default=None, repr=False)   # each material's Look (None: not known)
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
        for note in dict.fromkeys(self.look_notes(fmt)):
            warnings.warn(f"{self.path}: {note}", DtviewerWarning, stacklevel=stacklevel + 1)
        return lost

    def look_notes(self, fmt: str) -> list[str]:
        """What the exports that show the materials' textures (GLB, USD) say of them besides what
        they leave out: which file an ambiguous ``map_Kd`` name was taken as
        (:attr:`~dtviewer.core.looks.Look.notes`)."""
        if fmt not in ("glb", "usd", "usda") or self.uv is None or self.face_materials is None:
            return []
        return [note for _, look in self.used_looks() for note in look.notes]

    def _format_lost(self, fmt: str) -> dict[str, str]:
        lost = {}
        if self.colours is not None and fmt == "glb" and not _unit(self.colours):
            lost["vertex colours"] = ("some are outside 0..1, which glTF's COLOR_0 holds; export ply, usd or npz to "
                                      "keep them")
        if self.colours is not None and fmt == "obj" and not self.colours_obj:
            lost["vertex colours"] = ("OBJ has no standard vertex colours (its 'v x y z r g b' extension is written "
                                      "for a target that has it); export ply, glb, usd or npz to keep them")
        elif self.colours is not None and fmt == "obj" and self.colours.shape[1] == 4:
            lost["vertex colours' alpha"] = "OBJ's 'v x y z r g b' has none; export ply, glb, usd or npz to keep it"
        if self.uv is not None:
            if fmt == "ply" and self.vertex_uv() is None:
                lost["texture coordinates"] = ("they differ between the corners of a vertex at UV seams, and a "
                                               "PLY vertex holds one; export obj, usd or glb to keep them")
        if self.face_materials is not None and (fmt == "ply" or (fmt == "glb" and not self.glb_materials())):
            lost["materials"] = (("a PLY file has no materials" if fmt == "ply" else "the GLB has one primitive, without materials")
                                 + "; "
                                 "export obj (usemtl and mtllib) or usd (material subsets) to keep them")
        if self.face_groups is not None and len(set(self.face_groups.tolist())) > 1 and fmt not in ("obj", "npz"):
            lost["face groups"] = ("OBJ's g groups have no place in " + ("a GLB" if fmt == "glb" else "USD" if
                                   fmt.startswith("usd") else "a PLY file") + "; export obj or npz to keep them")
        lost.update(self._obj_structure_lost(fmt))
        if self.face_materials is not None and fmt != "ply":
            lost.update(self.look_problems(fmt))
        if self.missing_mtllibs and fmt == "obj":
            lost["material libraries"] = (f"{', '.join(repr(m) for m in self.missing_mtllibs)} named by its "
                                          "mtllib are not found beside it; the OBJ files name the materials "
                                          "(usemtl) without them")
        elif self.missing_mtllibs and self.face_materials is not None and fmt in ("glb", "usd", "usda"):
            lost["material looks"] = (f"{', '.join(repr(m) for m in self.missing_mtllibs)} named by its mtllib "
                                      "are not found beside it; the materials are written by name only, without "
                                      "the colours and textures they would give")
        return lost

    def several_objects(self) -> bool:
        """Whether its faces are of more than one OBJ object (``o``; the faces before the first are
        one of their own)."""
        return self.face_objects is not None and len(np.unique(self.face_objects)) > 1

    def several_smoothing(self) -> bool:
        """Whether its faces are of more than one smoothing group (``s``; none given is one)."""
        return self.face_smoothing is not None and len(np.unique(self.face_smoothing)) > 1

    def _obj_structure_lost(self, fmt: str) -> dict[str, str]:
        """What of an OBJ's objects, smoothing groups and line and point elements ``fmt`` does not
        carry (OBJ carries them all; npz the objects and smoothing groups; a GLB and USD the objects)."""
        if fmt == "obj":
            return {}
        where = ("a GLB" if fmt == "glb" else "USD" if fmt.startswith("usd") else "an npz" if fmt == "npz"
                 else "a PLY file")
        lost = {}
        if self.several_objects() and fmt == "ply":     # a GLB has a node and mesh per object, USD a Mesh prim
            lost["OBJ objects (o)"] = "a PLY file holds one mesh; export obj, glb, usd or npz to keep them"
        if self.several_smoothing() and fmt != "npz":
            lost["OBJ smoothing groups (s)"] = (f"{where} has no smoothing groups (--normals writes smooth "
                                                "normals); export obj or npz to keep them")
        if self.elements:
            lost["OBJ line and point elements (l, p)"] = (f"only the target's triangles are written to {where}; "
                                                          "export obj to keep them")
        return lost

    def material_looks(self) -> list:
        """Each of :attr:`materials`' :class:`~dtviewer.core.looks.Look`, None for one without
        (an OBJ's ``usemtl`` that no ``.mtl`` of its ``mtllib`` defines); an OBJ's libraries are
        read the first time this is asked."""
        if self.looks is None:
            from .looks import mtl_looks

            self.looks = mtl_looks(self.mtllibs, self.materials) if self.mtllibs else [None] * len(self.materials)
        return self.looks

    def used_looks(self):
        """``(material index, Look)`` of the materials some face uses that have a look."""
        if self.face_materials is None:
            return []
        used = set(np.unique(self.face_materials).tolist())
        return [(k, look) for k, look in enumerate(self.material_looks()) if look is not None and k in used]

    def glb_image_bytes(self) -> int:
        """The bytes of the images a GLB of it embeds (each once, padded to 4 bytes)."""
        if self.uv is None:
            return 0
        seen: dict = {}
        for _, look in self.used_looks():
            for tex in look.textures:
                if tex.image.identity() not in seen and tex.image.problem() is None:
                    size = tex.image.size()
                    seen[tex.image.identity()] = size + (-size % 4)
        return sum(seen.values())

    def glb_materials(self) -> bool:
        """Whether a GLB writes materials: its faces are of several materials, or a material has a
        look (colour, texture); else one primitive without a material, as without materials."""
        return self.several_materials() or bool(self.used_looks())

    def look_problems(self, fmt: str) -> dict[str, str]:
        """``{kind: why}`` of what the material looks hold that ``fmt`` does not carry: textures
        whose image is missing or not a PNG or JPEG (the material is written without), what a look
        itself leaves out, glTF's textures in USD (which references image files: only a file on
        disk is referenced)."""
        if fmt not in ("glb", "usd", "usda", "obj"):
            return {}
        looks = self.used_looks()
        out: dict[str, str] = {}
        if fmt == "obj":
            if looks and not self.mtllibs:    # a glTF's materials: an OBJ names them, without a .mtl
                out["material looks"] = ("an OBJ file names its materials (usemtl) and the target has no .mtl "
                                         "to name; export glb or usd to keep their colours and textures")
            return out
        left = [why for _, look in looks for why in look.lost]
        bad, inside = [], []
        for _, look in looks:
            for tex in look.textures:
                if self.uv is None:
                    continue
                if fmt != "glb" and tex is not look.base_texture():
                    # USD's UsdPreviewSurface here shows the base colour texture only
                    if tex.image.label not in inside:
                        inside.append(tex.image.label)
                    continue
                why = tex.image.problem()
                if why is None and fmt != "glb" and tex.image.path is not None:    # (held ones: written beside)
                    from .looks import asset_path_problem

                    why = asset_path_problem(tex.image.path)
                if why is not None and why not in bad:
                    bad.append(why)
        if looks and self.uv is None and any(look.textures for _, look in looks):
            out["material textures"] = ("the target has no texture coordinates to show them with; the materials "
                                        "are written with their colours")
        if bad:
            out["material textures"] = "; ".join(bad) + ("; the materials showing them are written without them"
                                                         if len(bad) > 1 else
                                                         "; the materials showing it are written without it")
        if inside:
            out["material textures other than the base colour's"] = (
                ", ".join(inside) + ": the USD material (a UsdPreviewSurface) shows the base colour texture "
                "only; export glb to keep them")
        if left:
            out["material properties"] = "; ".join(left)
        return out

    def several_materials(self) -> bool:
        """Whether its faces are of more than one material (the faces before the first ``usemtl``
        are a group of their own): a GLB has a primitive per material then."""
        return self.face_materials is not None and len(np.unique(self.face_materials)) > 1

    def carried(self) -> list[str]:
        """The kinds of attributes it holds that an export can carry (texture coordinates,
        materials, face groups, vertex colours), as the warnings name them."""
        kinds = []
        if self.uv is not None:
            kinds.append("texture coordinates")
        if self.face_materials is not None:
            kinds.append("materials")
        if self.face_groups is not None and len(set(self.face_groups.tolist())) > 1:
            kinds.append("face groups")
        if self.several_objects():
            kinds.append("OBJ objects (o)")
        if self.several_smoothing():
            kinds.append("OBJ smoothing groups (s)")
        if self.elements:
            kinds.append("OBJ line and point elements (l, p)")
        if self.colours is not None:
            kinds.append("vertex colours")
        return kinds

    def manifest(self, fmt: str) -> dict:
        """What the export carried, for its manifest's ``surface`` key."""
        out: dict = {}
        if self.uv is not None and not (fmt == "ply" and self.vertex_uv() is None):
            out["texture_coordinates"] = "per vertex" if self.vertex_uv() is not None else "per corner"
        if self.face_materials is not None and (fmt in ("obj", "usd", "usda", "npz")
                                                or (fmt == "glb" and self.glb_materials())):
            out["materials"] = list(self.materials)
        if self.face_groups is not None and fmt in ("obj", "npz"):
            out["groups"] = list(self.groups)
        if self.face_objects is not None and (fmt in ("obj", "npz") or (fmt in ("glb", "usd", "usda")
                                                                        and self.several_objects())):
            out["objects"] = list(self.objects)
        if self.face_smoothing is not None and fmt in ("obj", "npz"):
            out["smoothing_groups"] = list(self.smoothing)
        if self.elements and fmt == "obj":
            out["elements"] = {k: sum(e[0] == k for e in self.elements) for k in ("l", "p")
                               if any(e[0] == k for e in self.elements)}
        if self.colours is not None and (fmt != "obj" or self.colours_obj) and (fmt != "glb" or _unit(self.colours)):
            out["vertex_colours"] = "rgba" if self.colours.shape[1] == 4 and fmt != "obj" else "rgb"
        return out


#: the kind said when a file's attributes cannot be read at all
_UNREAD = "its texture coordinates and materials, if it has any,"

#: the formats whose files hold attributes the exports carry
_ATTRIBUTE_SUFFIXES = (".obj", ".ply", ".glb", ".gltf")


def _join(kinds: list[str]) -> str:
    return kinds[0] if len(kinds) == 1 else ", ".join(kinds[:-1]) + " and " + kinds[-1]


def _guarded(path: Path, n: int, F: np.ndarray, read) -> Surface | None:
    """``read()``'s :class:`Surface` of the mesh's triangles ``F``; a layout the attribute reader
    does not take (the mesh reader read the file) gives a Surface whose ``lost`` says so, which
    the export warns about: the mesh is loaded, its attributes are not exported."""
    try:
        surface = read()
    except _Unmatched as exc:
        surface = Surface(path, n, lost={exc.kind: str(exc)})
    except (ValueError, IndexError, KeyError, TypeError, OverflowError, struct.error, UnicodeError) as exc:
        surface = Surface(path, n, lost={_UNREAD: f"they cannot be read: {type(exc).__name__}: {exc}"})
    if surface is not None:
        surface.faces = F
        if surface.uv is not None and surface.per_vertex:
            surface.uv_faces = F
    return surface


def obj_attributes(path, text: bytes, faces: np.ndarray, n_vertices: int, info: dict | None = None
                   ) -> Surface | None:
    """The attributes of an OBJ file whose mesh :func:`~dtviewer.core.meshio.load_mesh` read from
    ``text`` (its bytes as the mesh reader took them), matched to its ``faces``; None when it has
    none.  ``info``: what :func:`~dtviewer.core.meshio.parse_obj_fast` found of the lines (the
    plain file: its vt lines and corners read in bulk, nothing scanned again)."""
    path, F = Path(path), np.asarray(faces, np.int64)
    surface = _guarded(path, n_vertices, F, lambda: _read_obj(path, text, F, n_vertices, info))
    free = _obj_free_form(text, info)
    if free is not None:
        if surface is None:
            surface = Surface(path, n_vertices, faces=F)
        surface.lost[FREE_FORM] = free
    return surface


#: the kind said of an OBJ's free-form geometry, which no export carries
FREE_FORM = "OBJ free-form curves and surfaces (cstype, curv, curv2, surf...)"
#: the keywords of OBJ's free-form geometry (its vertices, attributes, elements and body statements)
_FREE_FORM_KEYWORDS = (b"cstype", b"curv", b"curv2", b"surf", b"parm", b"trim", b"hole", b"vp", b"deg", b"bmat",
                       b"step", b"scrv", b"sp", b"end", b"con", b"ctech", b"stech", b"bsp", b"bzp", b"cdc", b"cdp",
                       b"res")
#: those that say a file has free-form geometry (``end``, ``sp``... only in a free-form body)
_FREE_FORM_SIGNS = (b"cstype", b"curv", b"curv2", b"surf", b"parm", b"trim", b"hole", b"vp", b"deg", b"bmat",
                    b"step", b"bsp", b"bzp", b"cdc", b"cdp")
#: the first bytes of their lines
_FREE_FORM_FIRST = np.zeros(256, bool)
_FREE_FORM_FIRST[list(b"cstphvdber")] = True


def _obj_free_form(text: bytes, info: dict | None = None) -> str | None:
    """Why an OBJ text's free-form geometry (curves and surfaces: ``cstype``, ``curv``, ``curv2``,
    ``surf``, ``parm``, ``trim``, ``hole``, ``vp``, ``deg``, ``bmat``, ``step``... lines) is not
    exported, with its count; None for a text without.  The text is the mesh reader's (no comment,
    no indent); its lines' first bytes are looked at in bulk (``info``: the fast reader's, else
    found here), and only the lines that may be free-form are split.  The mesh readers read
    polygons (``f``) only and pass these lines over."""
    if info and "first" in info:
        starts, first, second = info["starts"], info["first"], info["second"]
    else:
        arr = np.frombuffer(text, np.uint8)
        starts = np.r_[0, np.flatnonzero(arr == 10) + 1]
        starts = starts[starts < len(arr)]
        first = arr[starts]
        second = arr[np.minimum(starts + 1, len(arr) - 1)] if len(arr) else first
    blank = (second == 32) | (second == 9)
    maybe = _FREE_FORM_FIRST[first] & ~((first == 118) & (second != 112)) & ~((first == 115) & blank)
    at = np.flatnonzero(maybe)
    if not len(at):
        return None
    found = []
    for k in np.asarray(starts)[at].tolist():
        word = text[k:k + 8].split(None, 1)
        if word and word[0] in _FREE_FORM_KEYWORDS:
            found.append(word[0])
    if not any(k in _FREE_FORM_SIGNS for k in found):
        return None
    elements = sum(k in (b"curv", b"curv2", b"surf") for k in found)
    kinds = ", ".join(dict.fromkeys(k.decode() for k in found))
    return (f"its {len(found)} free-form line{'' if len(found) == 1 else 's'} ({kinds}), {elements} "
            f"curve or surface element{'' if elements == 1 else 's'}, are passed over: dtviewer reads and writes "
            "polygonal faces (f) only; convert the curves and surfaces to a mesh and export the target again "
            "to keep them")


def ply_attributes(path, data: bytes, n_vertices: int, faces: np.ndarray) -> Surface | None:
    """The attributes of a PLY file of ``n_vertices`` whose mesh was read from its bytes ``data``
    (per-vertex texture coordinates, colours); None when it has none."""
    path, F = Path(path), np.asarray(faces, np.int64)
    return _guarded(path, n_vertices, F, lambda: _read_ply(path, data, n_vertices))


def _unit(C: np.ndarray) -> bool:
    """Whether every value of ``C`` is within 0..1 (what glTF's ``COLOR_0`` holds)."""
    return bool(np.isfinite(C).all() and C.min(initial=0.0) >= 0.0 and C.max(initial=0.0) <= 1.0)


class _Unmatched(Exception):
    """The file's attributes do not match the mesh read from it."""

    def __init__(self, kind: str, why: str) -> None:
        super().__init__(why)
        self.kind = kind


# ---------------------------------------------------------------------------
# OBJ

_OBJ_COLOUR_LINE = re.compile(rb"(?m)^[ \t]*v(?:[ \t]+[^ \t\r\n#]+){6}")


def _obj_more(data: bytes) -> bool:
    """Whether an OBJ file's bytes may hold texture coordinates, materials or vertex colours
    (``vt``, ``usemtl``, ``mtllib``, a first ``v`` line of more than four numbers): a few scans
    of the bytes, without a parse."""
    if b"vt" in data and re.search(rb"(?m)^[ \t]*vt[ \t]", data):
        return True
    if b"usemtl" in data or b"mtllib" in data:
        return True
    if re.search(rb"(?m)^[ \t]*[olps][ \t]", data):               # objects, elements, smoothing groups
        return True
    # a v line of six numbers or more (x y z r g b), anywhere: the files read line by line only
    return _OBJ_COLOUR_LINE.search(data) is not None




def _read_obj(path: Path, text: bytes, F: np.ndarray, n: int, info: dict | None = None) -> Surface | None:
    from .obj_text import fan_triangles, clean_obj

    read = _obj_bulk(info) if info else None
    if read is _NOTHING:
        return None
    if read is None:
        if not _obj_more(text):
            # at most normals: one per vertex (f v//v, the usual) is what --normals writes again; only
            # normals given per corner (hard edges: another count of vn lines than of v lines) are
            # looked at further
            n_vn = text.count(b"\nvn ") + text.startswith(b"vn ")
            if not n_vn or n_vn == text.count(b"\nv ") + text.startswith(b"v "):
                return None
        text = clean_obj(text)
        words = _obj_lines_fast(text)
        if words is None:
            words = _obj_lines(text)
        (n_v, uv, face_words, face_at, poly_material, poly_group, materials, groups, libraries, colours,
         more) = words
        if not face_words:
            return None
        corners = _obj_corners(face_words, face_at)
        if corners is None:
            return None                    # the mesh reader refused or read this otherwise
        counts, v_corners, vt_corners, vn_corners = corners
        if int(counts.min()) < 3:
            return None
        Fv = fan_triangles(np.asarray(counts, np.int64), np.asarray(v_corners, np.int64) - 1)
    else:
        (n_v, uv, counts, vt_corners, vn_corners, poly_material, poly_group, materials, groups, libraries,
         colours, more) = read
        Fv = F                             # the corners the mesh's triangles were read from
    has_vt = np.add.reduceat(vt_corners > 0, np.cumsum(counts) - counts) == counts
    with_vt, without_vt = int(has_vt.sum()), int((~has_vt).sum())
    with_vn = int((vn_corners > 0).sum())
    counts_a = np.asarray(counts, np.int64)
    if n_v != n or not np.array_equal(Fv, F):
        kinds = "texture coordinates and materials" if len(uv) or materials else "the file's attributes"
        raise _Unmatched(kinds, "the faces this reader reads them for are not the mesh's triangles (a layout "
                         "it reads otherwise)")
    s = Surface(path, n)
    if isinstance(colours, str):
        s.lost["vertex colours"] = colours
    elif colours is not None and colours is not False:
        s.colours = np.asarray(colours, np.float64).reshape(n, 3)
        s.colours_obj = True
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
    _obj_objects(s, more, counts_a, n)
    for raw in libraries:
        found = _mtllib_files(path.parent, raw)
        if found is None:
            s.missing_mtllibs.append(raw.decode("utf-8", "replace"))
        else:
            s.mtllibs += [f for f in found if f not in s.mtllibs]
    if (s.uv is None and s.face_materials is None and s.face_groups is None and not s.lost and not s.mtllibs
            and not s.missing_mtllibs and s.colours is None and s.face_objects is None
            and s.face_smoothing is None and not s.elements):
        return None
    return s


def _obj_objects(s: Surface, more: dict, counts: np.ndarray, n: int) -> None:
    """The objects (``o``), smoothing groups (``s``) and line and point elements (``l``, ``p``) an
    OBJ reader found (``more``, :func:`_obj_more_state`) on ``s``, polygons' values given to their
    triangles (``counts``: each polygon's corners); elements whose vertices are not all among the
    ``n`` are said not exported (``s.lost``)."""
    if more["poly_object"] is not None:
        s.objects = list(more["objects"])
        s.face_objects = np.repeat(np.asarray(more["poly_object"], np.int64), counts - 2)
    if more["poly_smooth"] is not None:
        s.smoothing = list(more["smoothing"])
        s.face_smoothing = np.repeat(np.asarray(more["poly_smooth"], np.int64), counts - 2)
    if not more["elements"]:
        return
    before = np.concatenate([[0], np.cumsum(counts - 2)])         # the triangles before each polygon
    elements = []
    for kind, idx, polygons, obj, no, textured in more["elements"]:
        if idx is None or not idx or min(idx) < 1 or max(idx) > n:
            s.lost["OBJ line and point elements (l, p)"] = (
                f"line {no} is not 'l v1 v2 ...' or 'p v1 ...' of the file's {n} vertices; fix the line")
            return
        if textured:
            s.lost["texture coordinates of OBJ line elements (l v/vt)"] = (
                f"line {no} gives some; the OBJ files write each element's vertices (l v1 v2 ...)")
        elements.append((kind, np.asarray(idx, np.int64) - 1, int(before[polygons]), obj))
    s.elements = elements


#: :func:`_obj_bulk`'s answer for a file with nothing besides its shape
_NOTHING = object()


def _keyword_text(arr: np.ndarray, starts: np.ndarray, ends: np.ndarray, sel: np.ndarray, width: int) -> bytes:
    """The lines ``sel`` of a text (its bytes ``arr``, each line's ``starts`` and ``ends``), their
    first ``width`` bytes (the keyword) blanked, joined by their newlines (none after the last)."""
    s, e = starts[sel], ends[sel]
    if len(s) == 1 or (s[1:] == e[:-1] + 1).all():          # one block of consecutive lines
        out = arr[s[0]:e[-1]].copy()
        for k in range(width):
            out[s - s[0] + k] = 32
        return out.tobytes()
    mark = np.zeros(len(arr) + 1, np.int64)
    np.add.at(mark, s, 1)
    np.add.at(mark, e, -1)
    keep = np.cumsum(mark[:-1]) > 0
    keep[e[:-1]] = True                                     # each line's newline separates it
    out = arr.copy()
    for k in range(width):
        out[s + k] = 32
    return out[keep].tobytes()


def _indices_after(arr: np.ndarray, at: np.ndarray) -> np.ndarray | None:
    """The whole numbers whose digits start at each of ``at`` in the bytes ``arr`` (0 where no digit
    is: an index not given, ``v//vn``), each ending at a blank or a ``/``; None for anything else."""
    value = np.zeros(len(at), np.int64)
    going = np.arange(len(at))
    for j in range(19):
        d = arr[at[going] + j] - np.uint8(48)
        more = d <= 9
        ended = going[~more]
        stop = arr[at[ended] + j]
        if not ((stop <= 32) | (stop == 47)).all():
            return None
        going = going[more]
        if not len(going):
            return value
        value[going] = value[going] * 10 + d[more]
    return None


def _obj_bulk(info: dict):
    """What :func:`_read_obj` takes of a plain OBJ file (one
    :func:`~dtviewer.core.meshio.parse_obj_fast` read: ``info``), from the lines and corners it
    found, in bulk: ``(v lines, texture coordinates, corner counts, each corner's vt and vn (0: none),
    each polygon's material and group, the materials and groups by name, the mtllib lines, False)``;
    :data:`_NOTHING` for a file without texture coordinates, materials, groups or normals other than
    one per vertex (a few comparisons of the lines' first bytes); None for a file this leaves to the
    line reader (relative indices, vt lines of several widths, a corner of more slashes)."""
    from .obj_text import _fixed_width_floats, _parse_numbers, _word_starts, _words_per_line

    arr, starts, ends, first, second = info["arr"], info["starts"], info["ends"], info["first"], info["second"]
    nv = info["n_vertices"]
    vline = first == 118
    vt = vline & (second == 116)
    vn = vline & (second == 110)
    # usemtl, g, mtllib, o, s (and other keywords of these first bytes, told apart by _obj_groups)
    special = np.flatnonzero((first == 117) | (first == 103) | (first == 109) | (first == 111) | (first == 115))
    n_vt, n_vn = int(vt.sum()), int(vn.sum())
    if not n_vt and not len(special) and (not n_vn or n_vn == nv):
        return _NOTHING
    at = starts[vt | vn] + 2                             # the byte after each vt / vn keyword
    third = arr[np.minimum(at, len(arr) - 1)]
    if info["relative"] or not (((third == 32) | (third == 9)) & (at < len(arr))).all():
        return None
    uv: np.ndarray = np.zeros((0, 2))
    if n_vt:
        text = _keyword_text(arr, starts, ends, vt, 2)
        W = _fixed_width_floats(text, n_vt, 2)
        if W is not None:
            uv = W.reshape(-1, 2)
        else:
            words = _word_starts(text)
            width = len(words[1]) // n_vt
            if width not in (2, 3) or _words_per_line(words, width, n_vt) is None:
                return None
            W = _parse_numbers(text, np.float64)
            if W is None or W.size != width * n_vt:
                return None
            uv = W.reshape(-1, width)[:, :2]
    ftext, corners, counts = info["ftext"], info["corner_starts"], info["counts"]
    n_faces = int((first == 102).sum())
    counts = np.full(n_faces, 3, np.int64) if counts is None else np.asarray(counts, np.int64)
    farr = np.frombuffer(ftext + b"  ", np.uint8)
    vt_c = np.zeros(len(corners), np.int64)
    vn_c = np.zeros(len(corners), np.int64)
    slash = np.flatnonzero(farr == 47)
    if len(slash):
        # the slashes before each corner (a corner starts with its vertex's digits): the first slash
        # of corner i is slash number before[i], and it has before[i + 1] - before[i] of them
        before = np.cumsum(farr == 47, dtype=np.int64)[corners]
        per = np.diff(np.append(before, len(slash)))
        if per.max() > 2:
            return None
        first_slash = before
        one = per >= 1
        got = _indices_after(farr, slash[first_slash[one]] + 1)
        if got is None:
            return None
        vt_c[one] = got
        two = per == 2
        got = _indices_after(farr, slash[first_slash[two] + 1] + 1)
        if got is None:
            return None
        vn_c[two] = got
    face_lines = np.flatnonzero(first == 102)
    material, group, materials, groups, libraries, more = _obj_groups(
        ((i, arr[starts[i]:ends[i]].tobytes()) for i in special.tolist()), face_lines)
    return (nv, uv, counts, vt_c, vn_c, material, group, materials, groups, libraries, None, more)


def _obj_groups(special, face_lines: np.ndarray):
    """``(material (f,), group (f,), materials, groups, libraries, more)`` of an OBJ's ``usemtl`` /
    ``g`` / ``mtllib`` / ``o`` / ``s`` lines ``special`` (``(line number, line bytes)`` in order; lines of
    other keywords are passed over) for its faces on the lines ``face_lines (f,)``: each face's
    material and group index (-1 before the first), the names by index (first use first), the
    ``mtllib`` references; ``more``: :func:`_obj_more_state` of the objects and smoothing groups."""
    materials: dict[str, int] = {}
    groups: dict[str, int] = {}
    smoothing: dict[str, int] = {}
    objects: list[str] = []                # one per o line, in file order (a name may repeat)
    libraries: list[bytes] = []
    material_at, group_at = [], []         # (line, index) where each usemtl / g line sets its value
    object_at, smooth_at = [], []
    for i, line in special:
        words = line.split(None, 1)
        key = words[0] if words else b""
        rest = words[1].strip() if len(words) > 1 else b""
        if key == b"usemtl":
            material_at.append((i, materials.setdefault(rest.decode("utf-8", "replace"), len(materials))))
        elif key == b"g":
            group_at.append((i, groups.setdefault(rest.decode("utf-8", "replace"), len(groups))))
        elif key == b"mtllib" and rest:
            libraries.append(rest)
        elif key == b"o":
            object_at.append((i, len(objects)))
            objects.append(rest.decode("utf-8", "replace"))
        elif key == b"s":
            smooth_at.append((i, smoothing.setdefault(rest.decode("utf-8", "replace"), len(smoothing))))

    def per_face(at):
        if not at:
            return np.full(len(face_lines), -1, np.int64)
        where = np.searchsorted(np.array([i for i, _ in at]), face_lines) - 1
        values = np.array([v for _, v in at] + [-1], np.int64)       # -1: before the first
        return values[where]

    more = _obj_more_state(per_face(object_at) if objects else None, objects,
                           per_face(smooth_at) if smoothing else None, list(smoothing), [])
    return per_face(material_at), per_face(group_at), materials, groups, libraries, more


#: the first two bytes of the OBJ lines :func:`_obj_groups` reads (a bare ``g``, ``o``, ``s``: its whole line)
_OBJ_STATE_HEADS = frozenset((b"us", b"g ", b"g\t", b"g", b"g\r", b"mt", b"o ", b"o\t", b"s ", b"s\t"))
#: the first two bytes of OBJ's point and line elements
_OBJ_ELEMENT_HEADS = frozenset((b"l ", b"l\t", b"p ", b"p\t"))


def _obj_more_state(poly_object, objects, poly_smooth, smoothing, elements) -> dict:
    """What an OBJ reader found besides materials and groups: each polygon's object (the index of
    the ``o`` line before it, -1 before the first; None without) and the objects' names, one per
    ``o`` line; each polygon's smoothing group (``s``) and their values; the ``l`` / ``p`` elements
    ``(keyword, 1-based vertex indices, the polygons before it, its object)``."""
    return {"poly_object": poly_object, "objects": objects, "poly_smooth": poly_smooth, "smoothing": smoothing,
            "elements": elements}


def _obj_lines(text: bytes):
    """What :func:`_read_obj` takes of a cleaned OBJ text, line by line (continued lines, relative
    indices, any layout): ``(v lines, texture coordinates, each face's corner words, the v, vt and
    vn lines before each face, each face's material and group, the materials and groups by name,
    the mtllib lines, whether vertices have colours)``."""
    from .obj_text import obj_logical_lines

    n_v = n_vt = n_vn = 0
    uv: list[tuple[float, float]] = []
    poly_material: list[int] = []
    poly_group: list[int] = []
    groups: dict[str, int] = {}
    group = -1
    materials: dict[str, int] = {}
    libraries: list[bytes] = []
    current = -1
    rows: list = []                                # each v line's r g b words (None: none)
    face_words: list[list[bytes]] = []
    face_at: list[tuple[int, int, int]] = []       # the v, vt and vn lines before each face line
    objects: list[str] = []
    poly_object: list[int] = []
    smoothing: dict[str, int] = {}
    poly_smooth: list[int] = []
    smooth = -1
    elements: list = []
    for i, line in obj_logical_lines(text):
        words = line.split()
        if not words:
            continue
        key = words[0]
        if key == b"v":
            n_v += 1
            rows.append(words[4:7] if len(words) == 7 else None)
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
            poly_object.append(len(objects) - 1)
            poly_smooth.append(smooth)
        elif key == b"usemtl":
            name = line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else ""
            current = materials.setdefault(name, len(materials))
        elif key == b"g":
            name = line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else ""
            group = groups.setdefault(name, len(groups))
        elif key == b"mtllib" and len(words) > 1:
            libraries.append(line.split(None, 1)[1].strip())
        elif key == b"o":
            objects.append(line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else "")
        elif key == b"s":
            name = line.split(None, 1)[1].strip().decode("utf-8", "replace") if len(words) > 1 else ""
            smooth = smoothing.setdefault(name, len(smoothing))
        elif key in (b"l", b"p"):
            try:
                idx = [int(w.split(b"/", 1)[0]) for w in words[1:]]
                idx = [c if c > 0 else n_v + 1 + c for c in idx]      # relative: -1 the last vertex before
            except ValueError:
                idx = None                                           # said by _read_obj
            elements.append((key.decode(), idx, len(face_words), len(objects) - 1, i, b"/" in line))
    more = _obj_more_state(poly_object if objects else None, objects, poly_smooth if smoothing else None,
                           list(smoothing), elements)
    return (n_v, uv, face_words, face_at, poly_material, poly_group, materials, groups, libraries,
            _obj_colours(rows), more)


def _obj_colours(rows: list):
    """The vertex colours of OBJ ``v x y z r g b`` lines (each v line's r g b words, None for one
    without): ``(n, 3)`` float64, None when no line has them, or why they are not taken (some
    lines without)."""
    given = sum(r is not None for r in rows)
    if not given:
        return None
    if given < len(rows):
        return (f"{len(rows) - given} of its {len(rows)} vertices have none (v x y z, not v x y z r g b); give "
                "every vertex its colour")
    return np.array([float(x) for r in rows for x in r], np.float64).reshape(-1, 3)


def _obj_lines_fast(text: bytes):
    """:func:`_obj_lines` of the usual file (no continued line, no ``fo`` line, no relative
    index), with the lines sorted by keyword in bulk; None for another file."""
    if b"\\" in text or b"\nfo" in text or text.startswith(b"fo"):
        return None
    lines = text.split(b"\n")
    heads = [line[:2] for line in lines]
    if any(h in _OBJ_ELEMENT_HEADS for h in heads):
        return None                        # l / p elements: their relative indices, line by line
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
    colours = None
    if len(first_v.split()) >= 7 or _OBJ_COLOUR_LINE.search(text) is not None:
        colours = _obj_colours([(w[4:7] if len(w) == 7 else None) for w in
                                (lines[i].split() for i, h in enumerate(heads) if h == b"v " or h == b"v\t")])
    # a bare "g" line (no name: back to the unnamed group) is its whole line
    special = [i for i, h in enumerate(heads) if h in _OBJ_STATE_HEADS]
    material, group, materials, groups, libraries, more = _obj_groups(((i, lines[i]) for i in special),
                                                                      np.array(faces, np.int64))
    return (n_v, uv, face_words, None, material.tolist(), group.tolist(), materials, groups, libraries, colours,
            more)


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


def relative_reference(file, folder) -> str:
    """How a file written into ``folder`` names ``file``: its path relative to the folder, when that
    names the file both as the system reads it (``..`` taken after the links are followed) and as
    readers that shorten ``..`` first do (Blender; USD, from the layer's path as opened); else (an
    output folder or a file reached through a symbolic link, where the two differ) the file's
    absolute path without links; the path as given when there is no relative one (another drive)."""
    folder, whole = os.path.abspath(folder), os.path.abspath(file)
    real = os.path.realpath(whole)

    def names(rel: str) -> bool:
        return (os.path.realpath(os.path.join(folder, rel)) == real
                and os.path.realpath(os.path.normpath(os.path.join(folder, rel))) == real)

    try:
        rel = os.path.relpath(whole, folder)
    except ValueError:
        return str(file)
    if names(rel):
        return rel
    try:
        rel = os.path.relpath(real, os.path.realpath(folder))
    except ValueError:
        return real
    return rel if names(rel) else real


def mtllib_reference(mtl: Path, folder: Path) -> str | None:
    """The ``mtllib`` name an OBJ written into ``folder`` gives the material library ``mtl``: its
    path relative to the folder, with ``/`` (:func:`relative_reference`: absolute when no relative
    path names it from the folder both ways, or there is none); None when that text cannot be an
    OBJ line's name (a control character)."""
    rel = relative_reference(mtl, folder).replace(os.sep, "/")
    if any(ord(c) < 32 or c == "#" for c in rel):
        return None
    return rel


# ---------------------------------------------------------------------------
# PLY

#: a PLY's vertex colour properties: red green blue (and alpha)
_PLY_RGB = ((b"red", b"green", b"blue", b"alpha"), (b"r", b"g", b"b", b"a"),
            (b"diffuse_red", b"diffuse_green", b"diffuse_blue", b"diffuse_alpha"))
#: what a colour property of each type is divided by: 0..1 (floats as they are)
_PLY_COLOUR_SCALE = {"u1": 255.0, "u2": 65535.0, "f4": 1.0, "f8": 1.0}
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
    rgb = next((c for c in _PLY_RGB if all(x in names for x in c[:3])), None)
    s = Surface(path, n)
    if pair is None and rgb is None:
        return None
    # the vertex records: the element must be the first, of scalar properties (as writers make it)
    if elements[0] is not vertex or any(t is None for _, t in vertex[2]):
        why = "its vertex element is not the first or has list properties, which this reader does not take"
        for kind, there in (("texture coordinates", pair), ("vertex colours", rgb)):
            if there is not None:
                s.lost[kind] = why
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
    if rgb is not None:
        channels = [c for c in rgb if c in col]            # red green blue, and alpha when there is one
        types = {dict(vertex[2])[c] for c in channels}
        if len(types) == 1 and next(iter(types)) in _PLY_COLOUR_SCALE:
            t = next(iter(types))
            s.colours = np.stack([col[c].astype(np.float64) for c in channels], axis=1) / _PLY_COLOUR_SCALE[t]
            s.colours_8bit = t == "u1"
        else:
            s.lost["vertex colours"] = (f"their properties are of types {sorted(types)}; this reader takes uchar, "
                                        "ushort, float or double ones, all of one type")
    if pair is not None:
        uv = np.stack([col[pair[0]].astype(np.float64), col[pair[1]].astype(np.float64)], axis=1)
        s.uv = uv
        s.per_vertex = True
    return s


# ---------------------------------------------------------------------------
# glTF

def gltf_attributes(path, n_vertices: int, faces: np.ndarray, found: dict) -> Surface | None:
    """The attributes of a glTF / GLB whose mesh :func:`~dtviewer.core.meshio.load_mesh`'s glTF reader
    read, from what it ``found`` beside each part's positions, in its vertex order (every mesh of
    the scene, instances' copies included): ``uv`` and ``colours``, one array (or None: the part has
    none) per part; ``normals``, ``materials``: whether a primitive has them; ``unread``: ``{kind:
    why}`` for attributes that cannot be read.  None when it has none."""
    path, F = Path(path), np.asarray(faces, np.int64)

    def read() -> Surface | None:
        s = Surface(path, n_vertices)
        s.lost.update(found.get("unread") or {})
        uv, colours = found.get("uv") or [], found.get("colours") or []
        if any(c is not None for c in colours) and "vertex colours" not in s.lost:
            if not all(c is not None for c in colours):
                s.lost["vertex colours"] = "some of its primitives have no COLOR_0"
            else:
                width = max(c.shape[1] for c in colours)        # RGB parts beside RGBA ones: alpha 1
                C = np.concatenate([c if c.shape[1] == width else np.c_[c, np.ones(len(c))] for c in colours])
                if C.shape != (n_vertices, width):
                    raise ValueError(f"{len(C)} colours for the {n_vertices} vertices read")
                s.colours = C.astype(np.float64)
        if found.get("normals"):
            s.lost["normals"] = "they belong to the reference's shape; --normals writes each frame's own"
        M = found.get("face_materials")
        if M is not None and len(M) == len(F) and (M >= 0).any():
            _gltf_materials(s, np.asarray(M, np.int64), found.get("looks"))
        O = found.get("face_objects")
        if O is not None and len(O) == len(F) and (O >= 0).any():   # a dtviewer GLB's objects: its nodes
            s.objects, s.face_objects = list(found["objects"]), np.asarray(O, np.int64)
        if any(t is not None for t in uv) and "texture coordinates" not in s.lost:
            if not all(t is not None for t in uv):
                s.lost["texture coordinates"] = "some of its primitives have none"
            else:
                T = np.concatenate(uv).astype(np.float64)
                corners = found.get("uv_faces") or []
                if len(uv) == 1 and corners and corners[0] is not None:
                    # a dtviewer GLB's copies at UV seams joined back into their vertices: per corner
                    T[:, 1] = 1.0 - T[:, 1]
                    s.uv, s.uv_faces = T, np.asarray(corners[0], np.int64)
                    return s
                if T.shape != (n_vertices, 2):
                    raise ValueError(f"{len(T)} texture coordinates for the {n_vertices} vertices read")
                T[:, 1] = 1.0 - T[:, 1]         # glTF's origin is the image's top left
                s.uv = T
                s.per_vertex = True
        return s if (s.lost or s.uv is not None or s.colours is not None or s.face_materials is not None
                     or s.face_objects is not None) else None

    return _guarded(path, n_vertices, F, read)


def _gltf_materials(s: Surface, M: np.ndarray, looks) -> None:
    """A glTF's materials on ``s``: each face's glTF material ``M`` (-1: none) renumbered in the
    order of the faces' first use, named after the material (``material 3`` without a name; a
    name that repeats gets `` (2)``...), with its look."""
    given = M[M >= 0]
    order = given[np.sort(np.unique(given, return_index=True)[1])].tolist()     # by first face
    index = {k: i for i, k in enumerate(order)}
    all_looks = list(looks or [])
    taken: set[str] = set()
    for k in order:
        look = all_looks[k] if k < len(all_looks) else None
        base = (look.name if look is not None and look.name else f"material {k}")
        name, j = base, 2
        while name in taken:
            name, j = f"{base} ({j})", j + 1
        taken.add(name)
        s.materials.append(name)
    s.looks = [all_looks[k] if k < len(all_looks) else None for k in order]
    lookup = np.full(int(M.max()) + 2, -1, np.int64)
    for k, i in index.items():
        lookup[k] = i
    s.face_materials = lookup[M]


def gltf_unmatched(path, n_vertices: int, faces: np.ndarray, data: bytes) -> Surface | None:
    """The attributes of a glTF / GLB read by trimesh (what dtviewer's glTF reader leaves: primitives
    that are not triangles...), whose vertex order is not the accessors': said not exported."""
    try:
        if data[:4] == b"glTF":
            length = struct.unpack("<I", data[12:16])[0]
            doc = json.loads(data[20:20 + length])
        else:
            doc = json.loads(data.decode("utf-8-sig"))
        attrs = [p.get("attributes") or {} for m in doc.get("meshes") or [] for p in m.get("primitives") or []]
    except (ValueError, TypeError, AttributeError, struct.error, UnicodeError):
        return None
    s = Surface(Path(path), n_vertices, faces=np.asarray(faces, np.int64))
    why = "the file is read by trimesh (primitives that are not triangles), whose vertices are not in its accessors' order"
    if any(isinstance(a, dict) and "TEXCOORD_0" in a for a in attrs):
        s.lost["texture coordinates"] = why
    if any(isinstance(a, dict) and "COLOR_0" in a for a in attrs):
        s.lost["vertex colours"] = why
    return s if s.lost else None


def label_runs(labels: np.ndarray, first: bool = True) -> list[tuple[int, np.ndarray]]:
    """``[(label, its indices ascending), ...]`` of ``labels (m,)``, each label once, in the order of
    its first index (``first``) or of its value: what ``np.flatnonzero(labels == k)`` per label
    gives, from one stable sort (linear in ``m`` whatever the labels: thousands of OBJ objects or
    materials are not thousands of scans of every face)."""
    L = np.asarray(labels, np.int64)
    if not len(L):
        return []
    values, at, counts = np.unique(L, return_index=True, return_counts=True)
    order = np.argsort(L, kind="stable")    # grouped by value, each group's indices ascending
    ends = np.cumsum(counts)
    starts = ends - counts
    ranks = np.argsort(at, kind="stable") if first else range(len(values))
    return [(int(values[r]), order[starts[r]:ends[r]]) for r in ranks]

