"""Export a transferred sequence.

Formats:

- ``obj`` / ``ply``: one file per frame, ``<name>.obj``, in the target
  reference's vertex order with its faces (normals optional); coordinates are
  float32 (OBJ prints 9 significant digits, which read back as exactly those
  float32 values; PLY stores binary float32);
- ``npz``: one ``sequence.npz`` with ``vertices (frames, n, 3)``,
  ``faces (m, 3)`` and ``names (frames,)`` (unicode, loadable without pickle);
- ``usd`` / ``usda``: one ``sequence.usdc`` (crate) / ``sequence.usda`` (text)
  with the target as a ``UsdGeom.Mesh`` whose points are time-sampled at
  ``fps`` (see :mod:`dtviewer.core.usd`; needs the ``[usd]`` extra);
- ``glb``: one ``sequence.glb`` (glTF 2.0 binary) holding the base mesh (the
  target reference), one morph target per frame (float32 ``POSITION`` deltas
  ``frame - base`` with the min/max the spec requires, optional ``NORMAL``
  deltas), the frame names in ``mesh.extras.targetNames`` and an animation
  named ``sequence`` whose ``weights`` channel has one key per frame at
  ``fps``.  With ``LINEAR`` interpolation (the default) key ``i`` is the
  one-hot weight of target ``i``, so playback shows frame ``i`` exactly at
  ``t = i / fps`` and blends adjacent frames linearly in between; ``STEP``
  holds each frame for ``1 / fps``.

:func:`write_glb_blendshapes` writes the subspace variant: the morph targets
are the target's blendshapes and the animation drives the solved weights.

A target's texture coordinates and materials (a :class:`~dtviewer.core.surface.Surface`, read with
its mesh) are written where the format holds them: OBJ ``vt``, ``f v/vt``, ``usemtl`` and
``mtllib`` (:func:`obj_surface_text`), PLY per-vertex ``u v`` (:func:`~dtviewer.core.meshio.write_ply`), glb
``TEXCOORD_0`` with the vertices split at UV seams (:func:`glb_split`) and a primitive per material
(:func:`glb_material_groups`: each a material of its name with the target's look, its images
embedded, :mod:`dtviewer.core.looks`; all sharing the vertex attributes and morph targets; the
target's face order in ``mesh.extras.faceRuns`` when they reorder it, :func:`face_runs`; a target
of one material without a look, or none, has one primitive, without; a target of several OBJ
objects a node and a mesh per object, :func:`glb_object_groups`), USD ``primvars:st`` and
material subsets with a ``UsdPreviewSurface`` each (a Mesh prim per OBJ object,
:func:`dtviewer.core.usd.usd_objects`), npz arrays.

Every file is written atomically, and nothing is overwritten unless
``force=True``: existing outputs are detected before anything is written.
An export is staged and moved into place as one unit
(:class:`~dtviewer.core.atomic.StagedOutput`), with its manifest last; no
frame is written with NaN, inf or a float32 overflow (:func:`check_frames`).
"""

from __future__ import annotations

import math
import os
import re
import struct
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .atomic import (FLOAT32_MAX, OutputError, StagedOutput, atomic_save_npz, atomic_write, check_storable,
                     json_text)
from .meshio import VertexNormals, face_run_order, obj_colour_fields, obj_face_text, vertex_normals, write_obj, write_ply
from .names import UnsafeNameError, safe_name, text_name, unique_names
from .surface import label_runs
from .progress import Progress, Work, run
from .up_axis import UP_AXES, check_up_axis as up_axis_checked  # noqa: F401 (UP_AXES: the export's too)

#: the smallest normal float32: a glTF scale below it is stored as 0 (or a denormal)
FLOAT32_TINY = float(np.finfo(np.float32).tiny)

FORMATS = ("obj", "ply", "npz", "glb", "usd", "usda")
#: the file each single-file format writes
_SEQUENCE_FILE = {"npz": "sequence.npz", "glb": "sequence.glb", "usd": "sequence.usdc", "usda": "sequence.usda"}
INTERPOLATIONS = ("LINEAR", "STEP")
#: the GLB node's rotation of a Z-up target: -90 degrees about X (x, y, z, w), which turns +Z to +Y
Z_UP_ROTATION = (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))

_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_UNSIGNED_SHORT = 5123
_UNSIGNED_INT = 5125
_FLOAT = 5126


class ExportError(OutputError):
    """Export refused (existing files without force, bad arguments)."""


def node_name(name, fallback: str) -> str:
    """The GLB node's name for a target named ``name`` (its file's stem): valid text
    (:func:`~dtviewer.core.names.text_name`), NFC, each run of control or format characters (a
    newline, a tab, a bidirectional override) made ``_``, no spaces at the ends, at most
    :data:`~dtviewer.core.names.MAX_LENGTH` characters (a longer name is cut and ends with 8 hex
    digits of its hash); ``fallback`` when nothing is left.  It is only a name in the JSON (the
    object's name in Blender), never part of a path."""
    import hashlib
    import unicodedata

    from .names import MAX_LENGTH

    out: list[str] = []
    for c in unicodedata.normalize("NFC", text_name(name)):
        if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):   # controls, formats
            if out[-1:] != ["_"]:
                out.append("_")
        else:
            out.append(c)
    text = "".join(out).strip(" ")
    if len(text) > MAX_LENGTH:
        digest = hashlib.sha256(text_name(name).encode("utf-8")).hexdigest()[:8]
        text = text[:MAX_LENGTH - 9].rstrip(" ") + "-" + digest
    return text if text.strip("_ ") else fallback


def check_up_axis(where: str, up_axis, error: type[Exception] | None = None) -> str:
    """``up_axis`` as ``"y"`` or ``"z"`` (either case), else ``error`` (default
    :class:`ExportError`) naming ``where`` (:func:`dtviewer.core.up_axis.check_up_axis`)."""
    return up_axis_checked(where, up_axis, error or ExportError)


def output_names(names: Sequence[str], fmt: str) -> list[str]:
    """The file names :func:`export_sequence` writes for frames ``names`` in ``fmt``.

    obj/ply: one file per frame named after it, made a safe file name
    (:func:`dtviewer.core.names.safe_name`: a frame name from a file never
    steers the output elsewhere) and unique (``-2``, ``-3`` ... added to repeats,
    never taking another frame's name); npz/glb/usd: one ``sequence.<suffix>``.
    """
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt in ("obj", "ply"):
        for i, name in enumerate(names):
            try:
                safe_name(name, fallback=None)
            except UnsafeNameError as exc:
                raise ExportError(f"frame {i + 1}: {exc} (frame names become the output file names)") \
                    from None
        return [f"{s}.{fmt}" for s in unique_names(names, fallback=None)]
    return [_SEQUENCE_FILE[fmt]]


def output_paths(outdir: str | os.PathLike, names: Sequence[str], fmt: str) -> list[Path]:
    """The files :func:`export_sequence` writes for ``names`` in ``fmt`` (see :func:`output_names`)."""
    outdir = Path(outdir)
    return [outdir / n for n in output_names(names, fmt)]


def check_frames(vertices: np.ndarray, names: Sequence[str], fmt: str,
                 reference: np.ndarray | None = None, faces: np.ndarray | None = None) -> None:
    """The one value check before an export writes anything: every frame must be finite and, for
    the float32 formats (obj, ply, usd, glb: also its morph deltas against ``reference``), within
    float32's range.  :class:`ExportError` names the first bad frame; nothing has been written.
    ``faces``: the precision warning measures the surface they use (see :func:`warn_precision`)."""
    V = np.asarray(vertices)
    float32 = fmt in ("obj", "ply", "glb", "usd", "usda")
    bad_frames = ~np.isfinite(V).all(axis=(1, 2))
    if bad_frames.any():
        i = int(np.flatnonzero(bad_frames)[0])
        raise ExportError(f"pose {names[i]!r} (frame {i + 1} of {len(V)}): the result has NaN or inf "
                          f"coordinates ({int(bad_frames.sum())} such frames); nothing was written. The "
                          "pose or the meshes are degenerate or far too large.")
    if not float32 or V.size == 0:
        return
    largest = np.abs(V).max(axis=(1, 2))
    big = largest
    if reference is not None and fmt == "glb":
        base32 = np.asarray(reference, np.float64).astype(np.float32).astype(np.float64)
        big = np.maximum(big, np.abs(V - base32[None]).max(axis=(1, 2)))
    over = big > FLOAT32_MAX
    if over.any():
        i = int(np.flatnonzero(over)[0])
        raise ExportError(f"pose {names[i]!r} (frame {i + 1} of {len(V)}): coordinates up to {big[i]:.3g} "
                          f"do not fit in float32 (largest {FLOAT32_MAX:.3g}), which {fmt} stores; nothing "
                          "was written. Check the scale of the pose, or export --format npz (float64).")
    warn_precision(V, names, fmt, largest, faces=faces)


#: float32 rounding, relative to a frame's bounding-box diagonal, above which an export warns
PRECISION_WARNING = 1e-5


def warn_precision(vertices: np.ndarray, names: Sequence[str], fmt: str,
                   largest: np.ndarray | None = None, *, faces: np.ndarray | None = None) -> None:
    """A :class:`~dtviewer.core.errors.DtviewerWarning` when storing the frames as float32 (obj, ply,
    glb, usd) rounds them by more than :data:`PRECISION_WARNING` of their size: a mesh far from
    the origin for its size (float32 keeps about 7 significant digits of each coordinate).
    ``largest (frames,)``, each frame's largest absolute coordinate, when the caller has it
    (:func:`check_frames` and :meth:`FrameWriter.submit` compute it for their range check).
    ``faces (m, 3)``: the frames are measured on the vertices they use, as every size in dtviewer
    is (a vertex no face uses, far from the mesh, made the diagonal large and hid the rounding)."""
    import warnings

    from .errors import DtviewerWarning

    V = np.asarray(vertices)
    if fmt not in ("obj", "ply", "glb", "usd", "usda") or V.size == 0:
        return
    box = None
    if faces is not None:
        used = np.zeros(V.shape[1], bool)
        used[np.asarray(faces, np.int64).ravel()] = True
        if used.any() and not used.all():
            box = _used_box(V, used)           # not V[:, used]: a copy of every frame
            largest = np.maximum(box[1].max(axis=1), -box[0].min(axis=1))    # of the used vertices
    if largest is None:
        big = np.maximum(V.max(axis=(1, 2)), -V.min(axis=(1, 2)))  # (frames,), contiguous reductions
    else:
        big = np.asarray(largest, np.float64)
    rounding = np.spacing(big.astype(np.float32)).astype(np.float64) / 2
    if box is None:
        # a lower bound of each frame's diagonal, the distance between two vertices far apart in the
        # first frame: when even it keeps the rounding under the limit, no frame needs its bounding
        # box (whose per-axis reductions cost more than the rest of this check)
        a, b = int(np.argmin(V[0, :, 0])), int(np.argmax(V[0, :, 0]))
        apart = np.linalg.norm(V[:, a] - V[:, b], axis=1)
        if (rounding <= PRECISION_WARNING * apart).all():
            return
        box = V.min(axis=1), V.max(axis=1)                         # (frames, 3)
    lo, hi = box
    diag = np.linalg.norm(hi - lo, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(diag > 0, rounding / diag, 0.0)
    i = int(np.argmax(share))
    if share[i] > PRECISION_WARNING:
        warnings.warn(f"{fmt} output, pose {names[i]!r}: coordinates reach {big[i]:.6g} on a mesh "
                      f"{diag[i]:.3g} across, and {fmt} stores float32, which rounds them by up to "
                      f"{rounding[i]:.2g} ({100 * share[i]:.2g} % of the mesh's size). Export --format npz "
                      "(float64), or move the meshes near the origin.", DtviewerWarning, stacklevel=3)


#: bytes of frames :func:`_used_box` copies at a time
_BOX_CHUNK = 1 << 24


def _used_box(V: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)``, each ``(frames, 3)``: every frame's bounding box over the vertices ``used``
    marks (the same values as ``V[:, used].min(axis=1)`` and ``.max(axis=1)``), taken a few frames at
    a time, so at most about :data:`_BOX_CHUNK` bytes are copied at once, not the whole sequence."""
    rows = np.flatnonzero(used)
    step = max(1, _BOX_CHUNK // max(1, len(rows) * 3 * V.itemsize))
    lo = np.empty((len(V), 3), V.dtype)
    hi = np.empty((len(V), 3), V.dtype)
    for s in range(0, len(V), step):
        X = V[s:s + step, rows]
        lo[s:s + step] = X.min(axis=1)
        hi[s:s + step] = X.max(axis=1)
    return lo, hi


def export_sequence(outdir: str | os.PathLike | StagedOutput, vertices: np.ndarray, faces: np.ndarray,
                    names: Sequence[str], fmt: str = "obj", *, force: bool = False,
                    normals: bool = False, fps: float = 24.0, reference: np.ndarray | None = None,
                    interpolation: str = "LINEAR", blendshapes=None,
                    meters_per_unit: float = 1.0, name: str | None = None,
                    up_axis: str = "y", surface=None) -> Work[list[Path]]:
    """Write ``vertices (frames, n, 3)`` with ``faces (m, 3)`` as ``fmt`` into ``outdir``.

    A generator: yields :class:`Progress` records (one per file for obj/ply,
    one per morph target for glb) and returns the list of final paths.

    ``outdir`` is a folder, or a :class:`~dtviewer.core.atomic.StagedOutput`
    the caller commits with its manifest (the files land in its staging
    folder).  Given a folder, the export is staged and committed here, and the
    folder's previous ``manifest.json`` is removed: write the new one with
    :func:`write_manifest`.  Everything is validated before the first write
    (:func:`check_frames`: no NaN, no float32 overflow); existing outputs (and a
    manifest) raise :class:`ExportError` unless ``force``; the folder is locked
    against a second writer.

    ``fps``, ``reference``, ``interpolation`` and ``meters_per_unit`` are used by ``glb``:
    ``reference (n, 3)`` is the base mesh (pass the target reference; default
    frame 0), the morph targets are ``frame - reference``, the animation has
    one key per frame at ``fps``; the node is scaled by ``meters_per_unit`` (glTF's unit is the
    metre) when it is not 1, and turned by :data:`Z_UP_ROTATION` when ``up_axis`` is ``"z"``
    (glTF is +Y up; the vertices are written as they are); the node is named after ``name`` (the
    target's, see :func:`node_name`; default the file stem).

    ``usd``/``usda`` use ``fps``, ``reference`` (the default points),
    ``meters_per_unit``, ``up_axis`` (the stage's ``upAxis``), ``name`` (the root prim's, made a valid identifier;
    default the file stem) and ``blendshapes`` (a
    :class:`dtviewer.core.usd.BlendShapes`: the rig and its weights, written
    as a UsdSkel binding beside the points).

    ``surface``: the target's :class:`~dtviewer.core.surface.Surface` (texture coordinates,
    materials), written where the format holds them (see :func:`obj_surface_text`,
    :func:`glb_split`, :func:`dtviewer.core.usd.usd_sequence_iter`, :func:`~dtviewer.core.meshio.write_ply`; npz:
    ``uv``, ``uv_faces``, ``materials``, ``face_materials``); what it cannot hold is the caller's
    to warn about (:meth:`~dtviewer.core.surface.Surface.warn_unexported`).
    """
    V = np.asarray(vertices, np.float64)
    if V.ndim != 3 or V.shape[2] != 3:
        raise ExportError(f"vertices must be (frames, n, 3), got {V.shape}")
    if len(names) != len(V):
        raise ExportError(f"{len(names)} names for {len(V)} frames")
    if len(V) == 0:     # an empty export would be a folder, or a sequence.npz, that no reader takes
        raise ExportError("no frames to export; nothing was written. Give at least one pose.")
    names = [text_name(s) for s in names]     # names are data in npz, glb and usd: valid text
    files = output_names(names, fmt)
    folder = outdir.folder if isinstance(outdir, StagedOutput) else Path(outdir)
    up_axis = check_up_axis(str(folder), up_axis)
    F = np.asarray(faces, np.int64)
    if F.ndim != 2 or F.shape[1] != 3 or (F.size and (F.min() < 0 or F.max() >= V.shape[1])):
        raise ExportError(f"faces must be (m, 3) triangles indexing the {V.shape[1]} vertices, got {F.shape}"
                          + (f" with indices {F.min()}..{F.max()}" if F.size else ""))
    base = None
    if fmt == "glb":   # validate everything (check_frames included) before creating the folder
        base = V[0] if reference is None else np.asarray(reference, np.float64)
        _sequence_glb_iter(folder / files[0], base, F, V, list(names), fps, normals, interpolation,
                           meters_per_unit=meters_per_unit, up_axis=up_axis, name=name, surface=surface).close()
    elif fmt in ("usd", "usda"):
        from .usd import usd_sequence_iter

        check_frames(V, names, fmt, faces=F)
        # validates (and checks usd-core is installed) before creating the folder
        usd_sequence_iter(Path("sequence") / files[0], F, V, list(names), fps, reference=reference,
                          normals=normals, blendshapes=blendshapes, meters_per_unit=meters_per_unit,
                          name=name, up_axis=up_axis, surface=surface).close()
    else:
        check_frames(V, names, fmt, faces=F)
    args = (files, V, F, names, fmt, normals, fps, base, interpolation, reference, blendshapes,
            meters_per_unit, name, up_axis, _matched(surface, F, V.shape[1]), folder)
    if isinstance(outdir, StagedOutput):
        yield from _write_sequence(outdir, *args)
        return [outdir.final(f) for f in files]
    with StagedOutput(outdir, files, force=force, manifest=MANIFEST, error=ExportError) as out:
        yield from _write_sequence(out, *args)
        out.commit(None)
        return [out.final(f) for f in files]


def _matched(surface, F: np.ndarray, n: int):
    """``surface`` when it is of these faces (None: none given)."""
    if surface is None:
        return None
    if surface.n_vertices != n or (surface.faces is not None and not np.array_equal(surface.faces, F)):
        raise ExportError(f"{surface.path}: its texture coordinates and materials are of another mesh "
                          f"({surface.n_vertices} vertices) than the one exported ({n})")
    return surface


def _write_sequence(out: StagedOutput, files: list[str], V, F, names, fmt, normals, fps, base,
                    interpolation, reference, blendshapes, meters_per_unit, name, up_axis, surface=None,
                    folder=None) -> Work[None]:
    if fmt == "glb":
        yield from _sequence_glb_iter(out.path(files[0]), base, F, V, list(names), fps, normals, interpolation,
                                      meters_per_unit=meters_per_unit, up_axis=up_axis, name=name, checked=True,
                                      surface=surface)
    elif fmt in ("usd", "usda"):
        from .usd import usd_sequence_iter

        yield from usd_sequence_iter(out.path(files[0]), F, V, list(names), fps, reference=reference,
                                     normals=normals, blendshapes=blendshapes, meters_per_unit=meters_per_unit,
                                     name=name or Path(files[0]).stem, up_axis=up_axis, surface=surface,
                                     folder=folder)
    elif fmt in ("obj", "ply"):
        frame = _FrameFiles(F, V.shape[1], fmt, normals, surface, folder)
        for i, (fname, X) in enumerate(zip(files, V)):
            frame.write(out.path(fname), X)
            yield Progress("export", i + 1, len(files), fname)
    else:
        atomic_save_npz(out.path(files[0]), vertices=V, faces=F, names=np.asarray(list(names), dtype=str),
                        **_npz_surface(surface))
        yield Progress("export", 1, 1, files[0])


def _npz_surface(surface) -> dict:
    """The npz arrays of the target's texture coordinates and materials (none without)."""
    out = {}
    if surface is not None and surface.uv is not None:
        out["uv"] = np.asarray(surface.uv, np.float64)                # (k, 2), v up (OBJ's convention)
        out["uv_faces"] = np.asarray(surface.uv_faces, np.int64)      # (m, 3) each corner's row of uv
    if surface is not None and surface.face_materials is not None:
        out["materials"] = np.asarray(list(surface.materials), dtype=str).reshape(-1)
        out["face_materials"] = np.asarray(surface.face_materials, np.int64)   # -1: no usemtl yet
    if surface is not None and surface.face_groups is not None:
        out["groups"] = np.asarray(list(surface.groups), dtype=str).reshape(-1)
        out["face_groups"] = np.asarray(surface.face_groups, np.int64)         # -1: no g yet
    if surface is not None and surface.face_objects is not None:
        out["objects"] = np.asarray(list(surface.objects), dtype=str).reshape(-1)   # one per o line
        out["face_objects"] = np.asarray(surface.face_objects, np.int64)       # -1: no o yet
    if surface is not None and surface.face_smoothing is not None:
        out["smoothing_groups"] = np.asarray(list(surface.smoothing), dtype=str).reshape(-1)
        out["face_smoothing"] = np.asarray(surface.face_smoothing, np.int64)   # -1: no s yet
    if surface is not None and surface.colours is not None:
        out["colours"] = np.asarray(surface.colours, np.float64)             # (n, 3) rgb or (n, 4) rgba
    return out


def obj_surface_text(faces: np.ndarray, surface, normals: bool, folder: Path | None) -> bytes:
    """The lines after the vertices (and normals) of an OBJ frame of a target with ``surface``:
    ``mtllib`` naming the target's material libraries by their path relative to the output
    ``folder`` (:func:`~dtviewer.core.surface.mtllib_reference`: nothing is copied or written
    beside them, and no name from the file says where anything is written), its texture
    coordinates as ``vt`` lines (float32, ``%.9g``: read back exactly), then the faces as
    ``f v/vt`` (``f v/vt/vn`` with normals, the normal's index the vertex's) in face order, an
    ``o`` line (the file's objects), a ``g`` line (face groups), an ``s`` line (smoothing groups)
    and a ``usemtl`` line before each run of faces of one object, group, smoothing group and
    material (each object's own again after its ``o``), the file's ``l`` / ``p`` elements where
    they were among the faces, in their objects; names as :func:`obj_line_name` makes them.
    ``surface`` None: the faces as
    :func:`~dtviewer.core.meshio.obj_face_text` writes them."""
    from .meshio import g9_fields, join_fields, format_int
    from .surface import mtllib_reference

    F = np.asarray(faces, np.int64)
    if surface is None or (surface.uv is None and surface.face_materials is None and surface.face_groups is None
                           and not surface.mtllibs and surface.face_objects is None
                           and surface.face_smoothing is None and not surface.elements):
        return obj_face_text(F, normals)
    parts = []
    for mtl in surface.mtllibs if folder is not None else ():
        ref = mtllib_reference(mtl, folder)
        if ref is not None:
            parts.append(b"mtllib " + ref.encode("utf-8", "surrogateescape") + b"\n")
    if surface.uv is not None:
        uv32 = np.asarray(surface.uv, np.float32)
        G = g9_fields(uv32.ravel()).reshape(len(uv32), 2, -1)
        parts.append(join_fields(b"vt ", [G[:, 0], G[:, 1]]))
    D = format_int((F + 1).ravel()).reshape(len(F), 3, -1)
    if surface.uv is not None:
        T = format_int((np.asarray(surface.uv_faces, np.int64) + 1).ravel()).reshape(len(F), 3, -1)
        slash = np.broadcast_to(np.frombuffer(b"/", np.uint8), (len(F), 1))
        fields = [np.concatenate([D[:, k], slash, T[:, k]] + ([slash, D[:, k]] if normals else []), axis=1)
                  for k in range(3)]
    elif normals:
        slash = np.broadcast_to(np.frombuffer(b"//", np.uint8), (len(F), 2))
        fields = [np.concatenate([D[:, k], slash, D[:, k]], axis=1) for k in range(3)]
    else:
        fields = [D[:, 0], D[:, 1], D[:, 2]]
    # an o line (object), a g line (face group), an s line (smoothing group) and a usemtl line
    # (material) before each run of faces where they change; each object's own g, s and usemtl again
    # after its o line, as the OBJ exporters write them; l and p elements where they were among the faces
    keys = [(np.asarray(K, np.int64), names, word) for K, names, word in
            ((surface.face_groups, surface.groups, b"g "), (surface.face_smoothing, surface.smoothing, b"s "),
             (surface.face_materials, surface.materials, b"usemtl "))
            if K is not None]
    O = None if surface.face_objects is None else np.asarray(surface.face_objects, np.int64)
    m = len(F)
    change = np.zeros(m, bool)
    if m:
        change[0] = True
    for K in [K for K, _, _ in keys] + ([O] if O is not None else []):
        change[1:] |= K[1:] != K[:-1]
    elements = list(surface.elements)
    for _, _, at, _ in elements:
        if at < m:
            change[at] = True
    starts = np.flatnonzero(change)
    ends = np.r_[starts[1:], m].astype(np.int64)
    state: dict = {"o": -1, "keys": [None] * len(keys)}     # what the lines written so far set

    def object_line(k: int) -> None:
        if k != state["o"]:
            parts.append(b"o " + obj_line_name(surface.objects[k]) + b"\n")
            state["o"], state["keys"] = k, [None] * len(keys)

    def element_lines(at: int) -> None:
        while elements and elements[0][2] == at:
            kind, idx, _, k = elements.pop(0)
            if k >= 0:
                object_line(k)
            parts.append(kind.encode() + b" " + b" ".join(b"%d" % (int(i) + 1) for i in idx) + b"\n")

    for a, b in zip(starts, ends):
        element_lines(int(a))
        if O is not None and O[a] >= 0:
            object_line(int(O[a]))
        for j, (K, names, word) in enumerate(keys):
            if K[a] != state["keys"][j] and K[a] >= 0:
                parts.append(word + obj_line_name(names[K[a]]) + b"\n")
            state["keys"][j] = K[a]
        parts.append(join_fields(b"f ", [f[a:b] for f in fields]))
    element_lines(m)
    return b"".join(parts)


def obj_line_name(name: str) -> bytes:
    """A name read from a target OBJ (an object's, a group's, a material's) as the rest of an OBJ
    line: its UTF-8 with each run of line breaks, tabs and other control characters made ``_``, so
    the line stays one line of that name.  The name is text inside the file only: it never says
    where anything is written."""
    out = re.sub(r"[\x00-\x1f\x7f\u0085\u2028\u2029]+", "_", name).strip(" ")
    return out.encode("utf-8", "surrogateescape")


class _FrameFiles:
    """Writes one obj/ply file per frame of one topology (the face lines and the normals' incidence
    built once for all frames); safe to call from several threads at once."""

    def __init__(self, faces: np.ndarray, n_vertices: int, fmt: str, normals: bool, surface=None,
                 folder: Path | None = None) -> None:
        self.F, self.fmt = faces, fmt
        self.normals = VertexNormals(faces, n_vertices) if normals else None   # one topology, every frame
        # the same for every frame: the face lines (and the target's mtllib, vt, usemtl lines)
        self.faces_text = obj_surface_text(faces, surface, normals, folder) if fmt == "obj" else None
        self.uv = surface.vertex_uv() if fmt == "ply" and surface is not None else None
        C = None if surface is None else surface.colours
        # colours: PLY's red green blue (alpha) properties; OBJ's v x y z r g b, for a target that has them
        self.colours = C if fmt == "ply" or (C is not None and surface.colours_obj) else None
        self.colours_8bit = surface is not None and surface.colours_8bit
        self.colour_text = (obj_colour_fields(C) if fmt == "obj" and self.colours is not None else None)

    def write(self, path: Path, X: np.ndarray) -> None:
        N = self.normals(X) if self.normals is not None else None
        # OBJ: round to float32 first, so the 9 significant digits write_obj
        # prints read back as exactly these float32 values (a float64 printed
        # with %.9g may land one float32 ulp away); PLY stores float32 anyway.
        if self.fmt == "obj":
            write_obj(path, X.astype(np.float32), self.F, N, faces_text=self.faces_text, colour_fields=self.colour_text)
        else:
            write_ply(path, X, self.F, N, uv=self.uv, colours=self.colours, colours_8bit=self.colours_8bit)


class FrameWriter:
    """Writes the obj/ply frames of an export into a :class:`~dtviewer.core.atomic.StagedOutput`
    on worker threads while the caller computes the next ones (formatting a frame's text is numpy
    work that runs beside the other threads; syncing a file to disk waits on the disk alone).

    ::

        writer = FrameWriter(out, names, faces, "obj", n_vertices)
        try:
            for i, X in solved_frames:          # (n, 3) each, final once handed over
                writer.submit(i, X)
            paths = yield from writer.finish(V)  # every frame (n_frames, n, 3)
        finally:
            writer.close()

    The files are byte for byte those of :func:`export_sequence`.  A frame is written only once it
    passes :func:`check_frames`' test (finite, within float32's range); after a frame that does not,
    nothing more is written, and :meth:`finish` raises :func:`check_frames`' error over all the
    frames, the same as :func:`export_sequence`'s, before waiting for any file.  :meth:`finish`
    yields ``Progress("export", ...)`` per file in frame order (writing any frame not submitted) and
    re-raises the first failed write in frame order; :meth:`close` (always call it, also on
    errors and cancellation) drops the frames not started and waits for those being written, so
    that nothing writes into the staging folder once it is left.
    """

    WORKERS = 2

    def __init__(self, out: StagedOutput, names: Sequence[str], faces: np.ndarray, fmt: str,
                 n_vertices: int, *, normals: bool = False, workers: int | None = None, surface=None) -> None:
        from .meshio import _tables

        if fmt not in ("obj", "ply"):
            raise ExportError(f"FrameWriter writes obj or ply frames, not {fmt!r}")
        self.out, self.names, self.fmt = out, list(names), fmt
        self.files = output_names(self.names, fmt)
        F = np.asarray(faces, np.int64)
        self._frame = _FrameFiles(F, int(n_vertices), fmt, normals, _matched(surface, F, int(n_vertices)),
                                  out.folder)
        _tables()                          # the formatting tables, built before the threads share them
        self._pool = _Threads(max(1, min(workers or self.WORKERS, os.cpu_count() or 1)), "dtviewer-export")
        self._futures: dict = {}
        self._largest: dict[int, float] = {}       # each submitted frame's largest |coordinate|
        self._stopped = False

    def submit(self, i: int, X: np.ndarray) -> None:
        """Queue frame ``i`` (``(n, 3)``; not modified afterwards) for writing."""
        if self._stopped:
            return
        X = np.asarray(X, np.float64)
        big = float(np.abs(X).max()) if X.size else 0.0
        if not np.isfinite(big) or big > FLOAT32_MAX:      # NaN and inf make the largest non-finite
            self._stopped = True           # finish() reports it, as check_frames does
            return
        self._largest[i] = big
        self._futures[i] = self._pool.submit(self._write, i, X)

    def _write(self, i: int, X: np.ndarray) -> None:
        if self._stopped:
            return
        try:
            self._frame.write(self.out.path(self.files[i]), X)
        except BaseException:
            self._stopped = True           # a failed write (a full disk...) starts no other
            raise

    def finish(self, vertices: np.ndarray) -> Work[list[Path]]:
        """Check every frame, wait for (or write) each file in order; return the final paths."""
        V = np.asarray(vertices, np.float64)
        if len(V) != len(self.files):
            raise ExportError(f"{len(self.files)} names for {len(V)} frames")
        if self._stopped or len(self._futures) != len(V):     # else every frame passed submit's test
            check_frames(V, self.names, self.fmt, faces=self._frame.F)
        else:
            warn_precision(V, self.names, self.fmt, np.array([self._largest[i] for i in range(len(V))]),
                           faces=self._frame.F)
        for i, fname in enumerate(self.files):
            future = self._futures.pop(i, None)
            if future is None:
                self._frame.write(self.out.path(fname), V[i])
            else:
                future.result()
            yield Progress("export", i + 1, len(self.files), fname)
        return [self.out.final(f) for f in self.files]

    def close(self) -> None:
        """Drop the frames not started and wait for the ones being written."""
        self._stopped = True               # the queued frames are skipped
        self._pool.shutdown()


class _Job:
    """One call run on a :class:`_Threads` worker; :meth:`result` waits for it and re-raises."""

    __slots__ = ("call", "args", "done", "error")

    def __init__(self, call, args) -> None:
        self.call, self.args, self.error = call, args, None
        self.done = threading.Event()

    def run(self) -> None:
        try:
            self.call(*self.args)
        except BaseException as exc:   # noqa: BLE001 - handed to result()
            self.error = exc
        finally:
            self.done.set()

    def result(self) -> None:
        self.done.wait()
        if self.error is not None:
            raise self.error


class _Threads:
    """A few worker threads taking calls in order (what the writer needs of a thread pool, without
    importing concurrent.futures and logging at every command's start)."""

    def __init__(self, workers: int, name: str) -> None:
        import queue

        self._queue = queue.SimpleQueue()
        self._threads = [threading.Thread(target=self._work, name=f"{name}_{i}", daemon=True) for i in range(workers)]
        for t in self._threads:
            t.start()

    def _work(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            job.run()

    def submit(self, call, *args) -> _Job:
        job = _Job(call, args)
        self._queue.put(job)
        return job

    def shutdown(self) -> None:
        """Wait for the queued calls (callers make them return at once to drop them) and the threads."""
        for _ in self._threads:
            self._queue.put(None)
        for t in self._threads:
            t.join()
        self._threads = []


MANIFEST = "manifest.json"


def manifest_data(outputs: Sequence[os.PathLike | str], names: Sequence[str], *,
                  source, target, correspondence=None, anchor: str = "centroid",
                  output_format: str = "obj", fps: float = 24.0,
                  source_paths: Sequence | None = None, indices: Sequence[int] | None = None,
                  extra: dict | None = None) -> dict:
    """The manifest of an exported sequence (see :func:`write_manifest`) as a JSON-able dict."""
    outputs = [Path(p) for p in outputs]
    names = [text_name(s) for s in names]
    srcs = list(source_paths) if source_paths is not None else [None] * len(names)
    idx = list(indices) if indices is not None else list(range(len(names)))
    # "frame" is the number the viewer and the command line show (1 for the first pose), "index" the
    # source pose's position in the sequence (0-based)
    # paths are recorded as text: a path that is not valid UTF-8 keeps U+FFFD for its undecodable
    # bytes, as strict JSON readers refuse the lone surrogates Python holds them as
    frames = [{"frame": int(i) + 1, "index": int(i), "source_pose": text_name(src) if src else name, "name": name,
               "output": str(outputs[min(k, len(outputs) - 1)].name)}
              for k, (i, name, src) in enumerate(zip(idx, names, srcs))]
    manifest = {"format": "dtviewer-transfer", "version": 1, "source": text_name(source),
                "target": text_name(target), "correspondence": text_name(correspondence) if correspondence else None,
                "anchor": anchor, "output_format": output_format, "fps": fps, "frames": frames}
    manifest.update(extra or {})
    return manifest


def write_manifest(outdir: str | os.PathLike, outputs: Sequence[os.PathLike], names: Sequence[str], *,
                   source, target, correspondence=None, anchor: str = "centroid",
                   output_format: str = "obj", fps: float = 24.0,
                   source_paths: Sequence | None = None, indices: Sequence[int] | None = None,
                   extra: dict | None = None) -> Path:
    """Write ``<outdir>/manifest.json`` (atomically) describing an exported sequence.

    Written last by the exporters, so a folder without a manifest is an
    incomplete (cancelled or failed) export.  ``outputs`` are the files
    written (one per frame, or one for npz/glb), ``names (frames,)`` the frame
    names, ``source_paths`` the source pose files (None entries fall back to
    the name), ``indices`` each frame's source pose index (default 0..),
    ``extra`` more top-level keys.  Returns the manifest's path.

    A :class:`~dtviewer.core.atomic.StagedOutput` writes the manifest itself
    (:meth:`~dtviewer.core.atomic.StagedOutput.commit` with :func:`manifest_data`).
    """
    from .atomic import atomic_write_json

    manifest = manifest_data(outputs, names, source=source, target=target, correspondence=correspondence,
                             anchor=anchor, output_format=output_format, fps=fps, source_paths=source_paths,
                             indices=indices, extra=extra)
    manifest.setdefault("files", sorted({Path(p).name for p in outputs} | {
        e for e in (extra or {}).get("extras", []) if isinstance(e, str)}))
    path = Path(outdir) / MANIFEST
    atomic_write_json(path, manifest, indent=1)
    return path


# ---------------------------------------------------------------------------
# glTF 2.0 binary (GLB) with morph targets


def write_glb_sequence(path: str | os.PathLike, reference: np.ndarray, faces: np.ndarray,
                       vertices: np.ndarray, names: Sequence[str], fps: float = 24.0, *,
                       normals: bool = False, interpolation: str = "LINEAR",
                       sparse: bool | str = "auto", meters_per_unit: float = 1.0, up_axis: str = "y",
                       name: str | None = None) -> Path:
    """Write a transferred sequence as one GLB, atomically (overwrites ``path``).

    ``reference (n, 3)`` is the base mesh, ``faces (m, 3)``, ``vertices
    (frames, n, 3)`` the frames; one morph target per frame holds
    ``frame - float32(reference)`` (float32), named by ``names (frames,)`` in
    ``mesh.extras.targetNames``; the animation plays the frames at ``fps``; ``meters_per_unit``
    (the length of one unit of the meshes) other than 1 scales the node, as glTF's unit is the metre;
    ``up_axis`` ``"z"`` (a Z-up target) turns the node by :data:`Z_UP_ROTATION`, as glTF is +Y up;
    ``name`` (the target's) names the node (:func:`node_name`; default the file stem).
    """
    F = np.asarray(faces, np.int64)
    gen = _sequence_glb_iter(Path(path), np.asarray(reference, np.float64), F,
                             np.asarray(vertices, np.float64), list(names), fps, normals,
                             interpolation, sparse, meters_per_unit=meters_per_unit, up_axis=up_axis,
                             name=name)
    run(gen)
    return Path(path)


def write_glb_blendshapes(path: str | os.PathLike, neutral: np.ndarray, faces: np.ndarray,
                          basis: np.ndarray, weights: np.ndarray, names: Sequence[str],
                          target_names: Sequence[str], fps: float = 24.0, *,
                          normals: bool = False, interpolation: str = "LINEAR",
                          sparse: bool | str = "auto", meters_per_unit: float = 1.0,
                          up_axis: str = "y", name: str | None = None, surface=None) -> Path:
    """Write a blendshape rig and its animation as one GLB, atomically (overwrites ``path``).

    Parameters
    ----------
    neutral : (n, 3) base mesh
    faces : (m, 3)
    basis : (K, n, 3) blendshape deltas (``blendshape_k - neutral``), the morph targets
    weights : (frames, K) solved weights, one animation key per frame at ``fps``
    names : (frames,) frame names, stored in ``animations[0].extras.frameNames``
    target_names : (K,) blendshape names, stored in ``mesh.extras.targetNames``
    normals : also write base normals and per-target normal deltas
    interpolation : "LINEAR" (weights interpolate between keys) or "STEP"
    sparse : "auto" stores a target as a sparse accessor when that is smaller
        (blendshapes that move few vertices), True always, False never
    meters_per_unit : the length of one unit of the meshes; other than 1 it scales the node
        (glTF's unit is the metre)
    up_axis : "y" or "z" (a Z-up target: the node is turned by :data:`Z_UP_ROTATION`, glTF is +Y up)
    name : the target's name, the node's (:func:`node_name`; default the file stem)
    surface : the target's :class:`~dtviewer.core.surface.Surface`: its texture coordinates as
        ``TEXCOORD_0`` (vertices split at UV seams, :func:`glb_split`)
    """
    V0 = np.asarray(neutral, np.float64)
    F = np.asarray(faces, np.int64)
    B = np.asarray(basis, np.float64)
    W = np.asarray(weights, np.float64)
    where = str(path)
    _check_base(where, V0, F)
    if B.ndim != 3 or B.shape[1:] != V0.shape:
        raise ExportError(f"{where}: basis must be (K, {len(V0)}, 3) deltas, got {B.shape}")
    if W.ndim != 2 or W.shape[1] != B.shape[0]:
        raise ExportError(f"{where}: weights must be (frames, {B.shape[0]}), got {W.shape}")
    if len(target_names) != B.shape[0]:
        raise ExportError(f"{where}: {len(target_names)} target names for {B.shape[0]} blendshapes")
    if len(names) != W.shape[0]:
        raise ExportError(f"{where}: {len(names)} frame names for {W.shape[0]} frames")
    check_storable(B, f"{where}: the blendshapes", float32=True)
    check_storable(W, f"{where}: the weights", float32=True)
    targets = (B[k] for k in range(B.shape[0]))
    normal_targets = None
    if normals:
        N0 = _unit_normals(V0, F)
        shape_normals = VertexNormals(F, len(V0))
        normal_targets = (_normal_delta(shape_normals(V0 + B[k]), N0) for k in range(B.shape[0]))
    gen = _glb_iter(Path(path), V0, F, targets, B.shape[0], [str(s) for s in target_names],
                    W, [str(s) for s in names], fps, interpolation, sparse, normals, normal_targets,
                    meters_per_unit, up_axis, name, surface)
    run(gen)
    return Path(path)


def _check_base(where: str, V0: np.ndarray, F: np.ndarray) -> None:
    if V0.ndim != 2 or V0.shape[1] != 3 or len(V0) == 0:
        raise ExportError(f"{where}: the base mesh must be (n, 3) vertices, got {V0.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise ExportError(f"{where}: faces must be (m, 3) triangles, got {F.shape}")
    if F.min() < 0 or F.max() >= len(V0):
        raise ExportError(f"{where}: face indices must be in 0..{len(V0) - 1}, got {F.min()}..{F.max()}")
    check_storable(V0, f"{where}: the base mesh", float32=True)


def _sequence_glb_iter(path: Path, base: np.ndarray, F: np.ndarray, V: np.ndarray,
                       names: list[str], fps: float, normals: bool, interpolation: str,
                       sparse: bool | str = "auto", *, meters_per_unit: float = 1.0, up_axis: str = "y",
                       name: str | None = None, checked: bool = False, surface=None) -> Work[Path]:
    """Validate, then return the generator writing the sequence GLB (``checked``: the frames already
    passed :func:`check_frames`, whose precision warning is not given twice)."""
    where = str(path)
    if V.ndim != 3 or V.shape[1:] != base.shape:
        raise ExportError(f"{where}: frames must be (frames, n, 3) with the reference's n vertices; "
                          f"got frames {V.shape} and reference {base.shape}")
    _check_base(where, base, F)
    if not checked:
        check_frames(V, names if len(names) == len(V) else [str(i + 1) for i in range(len(V))], "glb", base,
                     faces=F)
    if len(names) != len(V):
        raise ExportError(f"{where}: {len(names)} names for {len(V)} frames")
    # deltas against the float32 base actually stored, so base + delta is the
    # frame up to float32 rounding of the delta alone (not of the coordinates)
    base32 = base.astype(np.float32).astype(np.float64)
    targets = (X - base32 for X in V)
    normal_targets = None
    if normals:
        N0 = _unit_normals(base, F)
        frame_normals = VertexNormals(F, len(base))
        normal_targets = (_normal_delta(frame_normals(X), N0) for X in V)
    return _glb_iter(path, base, F, targets, len(V), [str(s) for s in names], np.eye(len(V), dtype=np.float32),
                     [str(s) for s in names], fps, interpolation, sparse, normals, normal_targets,
                     meters_per_unit, up_axis, name, surface)


def _normal_delta(N: np.ndarray, N0: np.ndarray) -> np.ndarray:
    """The morph target's normal delta from the base's unit normals ``N0`` to a frame's normals
    ``N``: zero where the frame has no normal (a vertex no face uses, or whose faces all collapse),
    so base + delta stays a unit normal at every vertex of every frame."""
    D = N - N0
    D[~N.any(axis=1)] = 0.0
    return D


def _unit_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Vertex normals with unit length everywhere (+z for isolated vertices), as glTF requires."""
    N = vertex_normals(V, F)
    N[np.linalg.norm(N, axis=1) == 0] = (0.0, 0.0, 1.0)
    return N


def _glb_iter(path: Path, base: np.ndarray, F: np.ndarray, targets, n_targets: int,
              target_names: list[str], weights: np.ndarray, frame_names: list[str], fps: float,
              interpolation: str, sparse: bool | str, normals: bool, normal_targets,
              meters_per_unit: float = 1.0, up_axis: str = "y", name: str | None = None,
              surface=None) -> Work[Path]:
    """Check the animation arguments, then (lazily) build and write the GLB."""
    where = str(path)
    interp = str(interpolation).upper()
    if interp not in INTERPOLATIONS:
        raise ExportError(f"{where}: interpolation {interpolation!r}; choose LINEAR or STEP")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ExportError(f"{where}: fps must be a number, got {fps!r}") from None
    if not math.isfinite(fps) or fps <= 0:
        raise ExportError(f"{where}: fps must be a positive number, got {fps}")
    if sparse not in (True, False, "auto"):
        raise ExportError(f"{where}: sparse must be True, False or 'auto', got {sparse!r}")
    try:
        scale = float(meters_per_unit)
    except (TypeError, ValueError):
        raise ExportError(f"{where}: meters per unit must be a number, got {meters_per_unit!r}") from None
    if not (math.isfinite(scale) and scale > 0):
        raise ExportError(f"{where}: meters per unit must be a positive number, got {scale}")
    if not FLOAT32_TINY <= scale <= FLOAT32_MAX:    # 1e39 was "must be positive"; 1e-46 a scale of 0
        raise ExportError(f"{where}: meters per unit {scale:g} does not fit glTF's node scale, a 32-bit float "
                          f"({FLOAT32_TINY:.3g} to {FLOAT32_MAX:.3g}); choose a value in that range")
    rotation = list(Z_UP_ROTATION) if check_up_axis(where, up_axis) == "z" else None
    if n_targets == 0:
        raise ExportError(f"{where}: nothing to write (no frames / blendshapes)")
    times = _key_times(where, weights.shape[0], fps)
    matched = _matched(surface, F, len(base))
    split = glb_split(matched)
    node = path.stem if name is None else node_name(name, path.stem)
    groups, objects = glb_object_groups(matched, node)
    colours = surface.colours if glb_colour_width(surface) else None
    nv = len(base) if split is None else len(split[0])
    smallest = glb_bytes(nv, len(F), 0, weights.shape[0], n_targets, normals, split is not None,
                         glb_colour_width(surface)) + glb_json_bytes(nv, n_targets, frame_names, target_names,
                                                                     normals, split is not None,
                                                                     glb_colour_width(surface), matched)
    if smallest > GLB_MAX_BYTES:
        raise ExportError(f"{where}: {weights.shape[0]} frames of {n_targets} morph targets take "
                          f"{smallest / 2**30:.1f} GiB before any morph target's data, and a GLB holds at "
                          f"most 4 GiB; nothing was written. {GLB_ADVICE}")
    return _glb_build(path, base, F, targets, n_targets, [text_name(s) for s in target_names], weights,
                      [text_name(s) for s in frame_names], fps, times, interp, sparse, normals, normal_targets,
                      scale, rotation, node, split, colours, groups, objects)


def glb_material_groups(surface) -> list[tuple[str | None, np.ndarray, object]] | None:
    """The GLB's primitives of a target with materials: ``(material name, or None for the faces
    before the first ``usemtl``; its faces (k,), in the target's order; its
    :class:`~dtviewer.core.looks.Look` or None)`` per material, in the order of their first face;
    None for a target of one material without a look, or none (one primitive without a material,
    as before)."""
    if surface is None or surface.face_materials is None or not surface.glb_materials():
        return None
    M = np.asarray(surface.face_materials, np.int64)
    looks = surface.material_looks()       # materials are numbered in the order of their first face
    return [(None if k < 0 else text_name(surface.materials[k]), faces, None if k < 0 else looks[k])
            for k, faces in label_runs(M, first=False)]


def glb_object_groups(surface, node: str):
    """``(primitives, objects)`` of the GLB of a target with ``surface``: ``primitives`` as
    :func:`glb_material_groups` gives them (None: one primitive without a material); ``objects``
    None, or for a target whose faces are of several OBJ objects (``o``,
    :meth:`~dtviewer.core.surface.Surface.several_objects`) one ``(name, [primitive, ...])`` per
    object that has faces, in the order of their first face (the faces before the first ``o``
    named ``node``, the target's, as OBJ importers name them after the file), the primitives then
    one per material of each object (in the order of its first face in the object; without
    materials one per object), object after object."""
    groups = glb_material_groups(surface)
    if surface is None or not surface.several_objects():
        return groups, None
    O = np.asarray(surface.face_objects, np.int64)
    M = None if groups is None else np.asarray(surface.face_materials, np.int64)
    looks = None if groups is None else surface.material_looks()
    pieces, objects = [], []
    for k, faces in label_runs(O):           # the faces grouped by object once (not a scan per object)
        name = node if k < 0 else node_name(surface.objects[k], f"object {k + 1}")
        at = len(pieces)
        if M is None:
            pieces.append((None, faces, None))
        else:
            for j, rows in label_runs(M[faces]):
                pieces.append((None if j < 0 else text_name(surface.materials[j]), faces[rows],
                               None if j < 0 else looks[j]))
        objects.append((name, list(range(at, len(pieces)))))
    return pieces, objects


def glb_colour_width(surface) -> int:
    """The components of the GLB's ``COLOR_0`` of a target with ``surface`` (3 or 4), 0 without: none,
    or values outside 0..1, which glTF's colours cannot hold (warned,
    :meth:`~dtviewer.core.surface.Surface.warn_unexported`)."""
    C = None if surface is None else surface.colours
    if C is None or not (np.isfinite(C).all() and C.min(initial=0.0) >= 0.0 and C.max(initial=0.0) <= 1.0):
        return 0
    return int(C.shape[1])


def glb_split(surface) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The GLB's vertices of a target with texture coordinates: ``(source (N,), faces (m, 3),
    texcoord (N, 2) float32)``, or None (no texture coordinates).

    glTF's ``TEXCOORD_0`` is one coordinate per vertex, so a vertex whose corners have different
    ones (a UV seam) is split, as every engine and DCC exporter does: vertex ``i`` of the target
    stays vertex ``i``, each further coordinate of a vertex is a copy appended after the target's
    vertices (``source[j]``: the target vertex of GLB vertex ``j``), with that vertex's position,
    morph deltas and normals (:meth:`~dtviewer.core.surface.Surface.split`); the faces use the
    copies.  ``texcoord`` is ``(u, 1 - v)``: glTF's origin is the image's top left."""
    if surface is None or surface.uv is None:
        return None
    vertex_uv = surface.vertex_uv()
    if vertex_uv is not None:
        source, faces, uv = np.arange(surface.n_vertices), np.asarray(surface.faces, np.int64), vertex_uv
    else:
        source, faces, uv = surface.split()
    tex = np.empty((len(uv), 2), np.float32)
    tex[:, 0] = uv[:, 0]
    tex[:, 1] = 1.0 - np.asarray(uv[:, 1], np.float64)
    return source, faces, tex


#: the largest GLB: its header stores the file's length as an unsigned 32-bit integer
GLB_MAX_BYTES = 2**32 - 1
GLB_ADVICE = "Export the frames in several runs, or --format usd or obj (no size limit)."


def glb_bytes(n_vertices: int, n_faces: int, dense_targets: int, frames: int, n_targets: int,
              normals: bool, texcoords: bool = False, colours: int = 0, images: int = 0) -> int:
    """The binary payload of a GLB dtviewer writes (without its JSON, a few KiB) of ``n_vertices``
    GLB vertices (the target's and its copies at UV seams, :func:`glb_split`) with
    ``dense_targets`` morph targets stored dense (the others take no bytes when they move no
    vertex): the base positions (and normals, ``TEXCOORD_0`` with ``texcoords``, ``COLOR_0`` of
    ``colours`` float components), the indices,
    the targets, the animation's times and its ``frames x n_targets`` weights (one-hot frames: the
    weights grow with frames squared), and ``images`` bytes of the materials' images."""
    def pad(k: int) -> int:
        return k + (-k % 4)

    per_vertex = 12 * (2 if normals else 1)
    index = 2 if n_vertices < 65535 else 4
    return (per_vertex * n_vertices + (8 * n_vertices if texcoords else 0) + 4 * colours * n_vertices
            + pad(index * 3 * n_faces)
            + dense_targets * per_vertex * n_vertices + 4 * frames + 4 * frames * n_targets + images)


def glb_vertex_count(n_vertices: int, surface=None) -> int:
    """The vertices of the GLB of a target of ``n_vertices`` with ``surface``: its own, and one copy
    per further texture coordinate of a vertex at a UV seam (:func:`glb_split`)."""
    split = glb_split(surface)
    return n_vertices if split is None else len(split[0])


def glb_json_bytes(n_vertices: int, n_targets: int, frame_names: Sequence[str], target_names: Sequence[str],
                   normals: bool, texcoords: bool, colours: int, surface=None) -> int:
    """The bytes the JSON and the chunk headers of a GLB dtviewer writes surely take (a lower bound:
    a file that fits is never refused by it): of ``n_vertices`` GLB vertices, ``n_targets`` morph
    targets named ``target_names``, frames named ``frame_names``, with a primitive per material
    of each object and a mesh per object of ``surface`` (:func:`glb_object_groups`).  Every
    primitive lists every morph target (``{"POSITION":k,"NORMAL":k}``, its accessors' numbers known
    from the attributes and primitives before them) and every mesh has a weight (``0.0``) and a
    name per target: a target of 100 objects over 10,000 frames holds about 20 MB of them.  Each
    target's accessors are counted at their least (``componentType``, ``count``, ``type``, the
    position's ``min``/``max``), the frames' and targets' names as JSON strings; the rest of the
    JSON (buffer views, numbers written in full) is not."""
    groups, objects = glb_object_groups(surface, "") if surface is not None else (None, None)
    primitives = 1 if groups is None else len(groups)
    meshes = 1 if objects is None else len(objects)
    per = 2 if normals else 1                       # each target's accessors
    first = 1 + int(normals) + int(texcoords) + int(colours > 0) + primitives   # the first target's
    k = np.arange(first, first + per * n_targets, per, dtype=np.int64)
    digits = int(np.char.str_len(k.astype(str)).sum())
    if normals:
        digits += int(np.char.str_len((k + 1).astype(str)).sum())
    entries = digits + n_targets * (len('{"POSITION":}') + (len(',"NORMAL":') if normals else 0))
    targets = len('"targets":[]') + entries + max(n_targets - 1, 0)
    weights = len('"weights":[]') + 4 * n_targets - 1
    def listed(names) -> int:          # a JSON list of the names, each at its shortest (UTF-8, not \u escapes)
        return sum(len(json_text(text_name(t), "", ensure_ascii=False).encode("utf-8")) + 1 for t in names) + 1

    names_text = len('"targetNames":') + listed(target_names)
    frames_text = len('"frameNames":') + listed(frame_names)
    count = len(str(n_vertices))
    accessor = len('{"componentType":5126,"normalized":false,"count":,"type":"VEC3"},') + count
    min_max = len(',"max":[0.0,0.0,0.0],"min":[0.0,0.0,0.0]')
    accessors = n_targets * (accessor + min_max + (accessor if normals else 0))
    return 28 + primitives * targets + meshes * (weights + names_text) + frames_text + accessors


def check_glb_size(where: str, n_vertices: int, n_faces: int, frames: int, normals: bool, surface=None,
                   names: Sequence[str] | None = None) -> None:
    """Refuse, before any work, a sequence GLB of ``frames`` frames (each a dense morph target) that
    does not fit in a GLB's 4 GiB; ``surface``: the target's attributes, whose texture coordinates
    add ``TEXCOORD_0`` and the vertices' copies at UV seams (:func:`glb_split`), which every frame's
    morph target holds too, and whose materials' images are embedded; its objects and materials
    (a mesh per object, a primitive per material of each) with the frames' ``names`` make the
    JSON, counted too (:func:`glb_json_bytes`: each primitive lists every frame's morph target)."""
    n = glb_vertex_count(n_vertices, surface)
    texcoords = surface is not None and surface.uv is not None
    images = surface.glb_image_bytes() if surface is not None and surface.face_materials is not None else 0
    size = glb_bytes(n, n_faces, frames, frames, frames, normals, texcoords, glb_colour_width(surface), images)
    names = [str(i + 1) for i in range(frames)] if names is None else list(names)
    json_bytes = glb_json_bytes(n, frames, names, names, normals, texcoords, glb_colour_width(surface), surface)
    size += json_bytes
    if size > GLB_MAX_BYTES:
        copies = f" ({n - n_vertices} more copied at UV seams)" if n > n_vertices else ""
        if images >= size / 100:         # the images matter to the size
            copies += f" and {images / 2**20:.1f} MiB of material images"
        if json_bytes >= size / 100:     # the JSON matters: a mesh per object lists every frame
            copies += f" and {json_bytes / 2**20:.1f} MiB of JSON"
            if surface is not None and surface.several_objects():
                copies += " (each object's primitives list every frame's morph target)"
        raise ExportError(f"{where}: {frames} frames of a {n_vertices}-vertex mesh{copies}"
                          f"{' with normals' if normals else ''} take {size / 2**30:.1f} GiB as a GLB, "
                          f"which holds at most 4 GiB; nothing was written. {GLB_ADVICE}")


def _key_times(where: str, frames: int, fps: float) -> np.ndarray:
    """The animation's key times ``i / fps`` as float32, strictly increasing as glTF requires."""
    with np.errstate(over="ignore"):
        times = (np.arange(frames, dtype=np.float64) / fps).astype("<f4")
    if not (np.isfinite(times).all() and (np.diff(times) > 0).all()):
        raise ExportError(f"{where}: fps {fps:g} gives key times (frame / fps, stored as float32 in glTF) "
                          "that are not finite and strictly increasing; nothing was written. Give a usual "
                          "fps (24, 30, 60).")
    return times


def _glb_build(path, base, F, targets, n_targets, target_names, weights, frame_names, fps, times,
               interp, sparse, normals, normal_targets, scale, rotation=None, node=None, split=None,
               colours=None, groups=None, objects=None) -> Work[Path]:
    import pygltflib as g

    b = _Blob()
    # split: a target with texture coordinates (glb_split): the GLB's vertices are source's
    source = None if split is None else split[0]
    base_normals = _unit_normals(base, F) if normals else None   # the target's, before any split
    seam_extras = {}
    if split is not None:
        if len(source) > len(base):   # the copies made at UV seams, after the target's vertices
            seam_extras = {"targetVertices": len(base), "seamCopiesOf": source[len(base):].tolist()}
        base, F = base[source], split[1]
    n = len(base)
    seam_extras.update(face_runs(groups, F))
    attrs = g.Attributes(POSITION=b.vec3(base, min_max=True))
    if normals:
        attrs.NORMAL = b.vec3(base_normals if source is None else base_normals[source])
    if split is not None:
        attrs.TEXCOORD_0 = b.add(np.ascontiguousarray(split[2], "<f4"), "VEC2", _FLOAT, target=_ARRAY_BUFFER)
    if colours is not None:          # the target's vertex colours, each copy at a seam its vertex's
        C = np.asarray(colours, np.float64)
        attrs.COLOR_0 = b.add(np.ascontiguousarray(C if source is None else C[source], "<f4"),
                              "VEC4" if C.shape[1] == 4 else "VEC3", _FLOAT, target=_ARRAY_BUFFER)
    index_type = _UNSIGNED_SHORT if n < 65535 else _UNSIGNED_INT
    index_dtype = "<u2" if index_type == _UNSIGNED_SHORT else "<u4"
    # one primitive per material (groups), sharing the vertex attributes and morph targets
    indices = [b.add(np.ascontiguousarray((F if faces is None else F[faces]).ravel(), index_dtype), "SCALAR",
                     index_type, target=_ELEMENT_ARRAY_BUFFER) for faces in ([None] if groups is None else
                                                                            [g[1] for g in groups])]
    morphs = []
    normal_iter = iter(normal_targets) if normal_targets is not None else None
    for k, D in enumerate(targets):
        t = g.Attributes(POSITION=b.vec3(D if source is None else D[source], min_max=True, sparse=sparse))
        if normal_iter is not None:
            ND = next(normal_iter)
            t.NORMAL = b.vec3(ND if source is None else ND[source], sparse=sparse)
        morphs.append(t)
        yield Progress("export", k + 1, n_targets + 1, f"morph target {target_names[k]}")
    # delete_empty_keys in pygltflib drops None attributes (NORMAL, TEXCOORD_0, ...)
    materials, material_list, looks = None, None, None
    if groups is not None:      # a material per group, by its name; faces before any usemtl: none
        number: dict[str, int] = {}        # each material once (objects' primitives may share one)
        group_looks = []
        for m, _, look in groups:
            if m is not None and m not in number:
                number[m] = len(number)
                group_looks.append(look)
        names = list(number)
        material_list = [g.Material(name=m) for m in names]
        materials = [None if m is None else number[m] for m, _, _ in groups]
        if any(look is not None for look in group_looks):
            looks = _glb_looks(b, group_looks, names, split is not None, path)
    t_acc = b.add(times, "SCALAR", _FLOAT, min_max=True)
    w_acc = b.add(np.ascontiguousarray(weights, "<f4").ravel(), "SCALAR", _FLOAT)

    def document(targets, zeros, names) -> str:
        """The glTF JSON, each primitive's morph targets ``targets``, each mesh's ``weights``
        ``zeros`` and ``extras.targetNames`` ``names``."""
        primitives = [g.Primitive(attributes=attrs, indices=i, mode=g.TRIANGLES, targets=targets,
                                  material=None if materials is None else materials[k])
                      for k, i in enumerate(indices)]
        # glTF's unit is the metre: meshes in another unit are scaled by the node (as it is, float64);
        # glTF is +Y up: a Z-up target's node turns +Z to +Y (the vertices are as they are)
        top = dict(name=path.stem if node is None else node, scale=[scale] * 3 if scale != 1.0 else None,
                   rotation=rotation)
        if objects is None:
            nodes = [g.Node(mesh=0, **top)]
            meshes = [g.Mesh(name=path.stem, weights=zeros, extras={"targetNames": names, **seam_extras},
                             primitives=primitives)]
        else:
            # an OBJ's objects: a node and a mesh each (the objects Blender and engines list), children of
            # the target's node (its scale and rotation), their primitives sharing the vertex attributes
            # and morph targets; the target's vertex and face order in the target node's extras
            kids = list(range(1, len(objects) + 1))
            nodes = [g.Node(children=kids, extras={"objectNodes": kids, **seam_extras}, **top)]
            nodes += [g.Node(mesh=j, name=label) for j, (label, _) in enumerate(objects)]
            meshes = [g.Mesh(name=label, weights=zeros, extras={"targetNames": names},
                             primitives=[primitives[k] for k in pieces]) for label, pieces in objects]
        gltf = g.GLTF2(
            asset=g.Asset(version="2.0", generator="dtviewer"),
            scene=0,
            scenes=[g.Scene(nodes=[0], name="dtviewer")],
            nodes=nodes,
            meshes=meshes,
            animations=[g.Animation(
                name="sequence",
                samplers=[g.AnimationSampler(input=t_acc, output=w_acc, interpolation=interp)],
                # every object's weights play the one animation (the frames are the target's)
                channels=[g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=j, path="weights"))
                          for j in ([0] if objects is None else range(1, len(objects) + 1))],
                extras={"frameNames": list(frame_names), "fps": fps})],
            materials=material_list or [],
            accessors=b.accessors,
            bufferViews=b.views,
            buffers=[g.Buffer(byteLength=b.size)],
        )
        return gltf.gltf_to_json(separators=(",", ":"), indent=None)

    # the GLB container (glTF 2.0, section 4.4), written part by part: the JSON chunk padded with
    # spaces so the BIN chunk starts 4-byte aligned, the BIN chunk (its views already padded)
    doc = _glb_json(document, morphs, n_targets, list(target_names), len(indices),
                    1 if objects is None else len(objects), str(path))
    if looks is not None:       # the materials' looks as the target has them, their images in the buffer
        import json

        tree = json.loads(doc)
        tree.update({k: v for k, v in looks.items() if v})
        tree["buffers"][0]["byteLength"] = b.size
        doc = json_text(tree, str(path), separators=(",", ":"), ensure_ascii=False)
    doc = doc.encode("utf-8")
    doc += b" " * (-len(doc) % 4)
    total = 12 + 8 + len(doc) + 8 + b.size
    if total > GLB_MAX_BYTES:
        raise ExportError(f"{path}: the GLB would take {total / 2**30:.1f} GiB, and a GLB holds at most 4 GiB; "
                          f"nothing was written. {GLB_ADVICE}")
    with atomic_write(path, "wb") as fh:
        fh.write(struct.pack("<4sII", b"glTF", 2, total))
        fh.write(struct.pack("<I4s", len(doc), b"JSON"))
        fh.write(doc)
        fh.write(struct.pack("<I4s", b.size, b"BIN\0"))
        for part in b.parts:
            fh.write(part)
    yield Progress("export", n_targets + 1, n_targets + 1, path.name)
    return path


#: stand-ins for the lists every primitive and mesh repeats (see _glb_json): numbers no GLB holds
_JSON_STAND_INS = (7318926405512983011, 7318926405512983012, 7318926405512983013)


def _glb_json(document, morphs: list, n_targets: int, target_names: list[str], n_primitives: int,
              n_meshes: int, where: str) -> str:
    """The GLB's JSON ``document(targets, weights, target names)`` of ``morphs``, ``n_targets``
    zero weights and ``target_names``: pygltflib's text, made with a stand-in for each of these
    lists (every primitive holds the morph targets, every mesh the weights and names: an OBJ's
    thousands of objects over thousands of frames are millions of entries, which pygltflib
    copies one Python object at a time) and each stand-in then replaced by the list's text,
    written once: the same text (json_text's json.dumps, as pygltflib's, of what pygltflib makes
    of them).  A document whose stand-ins are not each where they stand (a number in it equal to
    one) is made whole by pygltflib."""
    import pygltflib as g

    entries = g.delete_empty_keys({"targets": [dict(t.__dict__) for t in morphs]})["targets"]
    texts = [json_text(x, where, separators=(",", ":")) for x in (entries, [0.0] * n_targets, target_names)]
    t, w, n = _JSON_STAND_INS
    doc = document([t], [w], [n])
    keys = [(f'"targets":[{t}]', n_primitives), (f'"weights":[{w}]', n_meshes), (f'"targetNames":[{n}]', n_meshes)]
    if all(doc.count(key) == count for key, count in keys) and not any(
            str(x) in doc.replace(key, "") for x, (key, _) in zip(_JSON_STAND_INS, keys)):
        for (key, _), text in zip(keys, texts):
            doc = doc.replace(key, key.split(":", 1)[0] + ":" + text)
        return doc
    return document(morphs, [0.0] * n_targets, target_names)


def face_runs(groups, F: np.ndarray) -> dict:
    """``{"faceRuns": [[primitive, count], ...], "faceRunsOf": digest}``, the mesh's extras that
    give the target's face order back from its primitives (one per material,
    :func:`glb_material_groups`): the target's faces ``F (m, 3)`` (as written: the seams' copies
    in) are ``count`` faces of ``primitive`` (its next ones), then the next run's...;
    ``faceRunsOf`` the :func:`~dtviewer.core.meshio.triangles_digest` of the primitives'
    triangles, so the runs are applied only to the triangles they were written for.  Empty when
    the primitives' faces one after another are already the target's order (the materials' faces
    in runs, in the order of their first face), as without materials."""
    from .meshio import triangles_digest

    if groups is None:
        return {}
    m = len(F)
    order = np.concatenate([group[1] for group in groups])
    if np.array_equal(order, np.arange(m)):
        return {}
    label = np.empty(m, np.int64)
    for k, group in enumerate(groups):
        label[group[1]] = k
    starts = np.flatnonzero(np.r_[True, label[1:] != label[:-1]])
    counts = np.diff(np.r_[starts, m])
    return {"faceRuns": [[int(label[a]), int(c)] for a, c in zip(starts, counts)],
            "faceRunsOf": triangles_digest(F[order])}


def _glb_looks(b: "_Blob", looks: list, names: list[str], texcoords: bool, path: Path) -> dict:
    """The GLB's ``materials``, ``textures``, ``images`` and ``samplers`` of the primitives'
    ``looks`` (one per material named ``names``; None: a material of its name only): each look's
    material JSON as the target has it, its textures' references renumbered, each image's bytes
    added to the buffer once (a buffer view, with its ``mimeType``).  Without texture coordinates
    (``texcoords``) no texture is written; an image that cannot be read is left out with its
    texture reference (warned before the export, :meth:`~dtviewer.core.surface.Surface.look_problems`;
    here too when it went missing since)."""
    import copy
    import warnings

    from .errors import DtviewerWarning

    materials, textures, images, samplers = [], [], [], []
    image_index: dict = {}                  # by the Image's identity (a file's real path)
    sampler_index: dict[str, int] = {}
    for name, look in zip(names, looks):
        if look is None:
            materials.append({"name": name})
            continue
        mat = copy.deepcopy(look.material)
        mat["name"] = name
        for parent, key, info in list(_look_slots(mat)):
            holder = mat[parent] if parent else mat
            tex = look.textures[info["index"]]
            k = image_index.get(tex.image.identity())
            if k is None and texcoords and tex.image.problem() is None:     # else warned before the export
                try:
                    data = tex.image.read()
                except (OSError, ValueError) as exc:
                    warnings.warn(f"{path}: the texture {tex.image.label} is not exported ({exc}); its material "
                                  "is written without it", DtviewerWarning, stacklevel=4)
                    data = None
                if data is not None:
                    from .looks import image_type

                    k = image_index[tex.image.identity()] = len(images)
                    images.append({"bufferView": b.view(np.frombuffer(data, np.uint8)), "mimeType": image_type(data)})
            if k is None:
                del holder[key]
                continue
            entry = {"source": k}
            if tex.sampler:
                sk = repr(sorted(tex.sampler.items()))
                if sk not in sampler_index:
                    sampler_index[sk] = len(samplers)
                    samplers.append(tex.sampler)
                entry["sampler"] = sampler_index[sk]
            if entry not in textures:
                textures.append(entry)
            info["index"] = textures.index(entry)
        if not mat.get("pbrMetallicRoughness"):
            mat.pop("pbrMetallicRoughness", None)
        materials.append(mat)
    used = sorted({e for m in materials for e in (m.get("extensions") or {})})
    out = {"materials": materials, "textures": textures, "images": images, "samplers": samplers}
    if used:
        out["extensionsUsed"] = used
    return out


def _look_slots(material: dict):
    from .looks import _TEXTURE_SLOTS

    for parent, key in _TEXTURE_SLOTS:
        holder = material.get(parent) if parent else material
        if isinstance(holder, dict) and isinstance(holder.get(key), dict):
            yield parent, key, holder[key]


class _Blob:
    """Accumulates 4-byte-aligned buffer views and their accessors for one GLB buffer."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.views: list = []
        self.accessors: list = []

    def view(self, data: np.ndarray, target: int | None = None) -> int:
        import pygltflib as g

        raw = np.ascontiguousarray(data).tobytes()
        self.views.append(g.BufferView(buffer=0, byteOffset=self.size, byteLength=len(raw), target=target))
        pad = -len(raw) % 4
        self.parts += [raw, b"\0" * pad]
        self.size += len(raw) + pad
        return len(self.views) - 1

    def add(self, data: np.ndarray, type_: str, component: int, *, target: int | None = None,
            min_max: bool = False) -> int:
        import pygltflib as g

        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[type_]
        flat = data.reshape(-1, width)
        acc = g.Accessor(bufferView=self.view(data, target), byteOffset=0, componentType=component,
                         count=len(flat), type=type_)
        if min_max:
            acc.min, acc.max = _min_max(flat)
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def vec3(self, X: np.ndarray, *, min_max: bool = False, sparse: bool | str = False) -> int:
        """A float32 VEC3 vertex attribute; ``sparse`` as in :func:`write_glb_blendshapes`."""
        import pygltflib as g

        X32 = np.ascontiguousarray(X, "<f4")
        n = len(X32)
        moved = np.flatnonzero(X32.any(axis=1))
        index_dtype, index_type = ("<u2", _UNSIGNED_SHORT) if n <= 65536 else ("<u4", _UNSIGNED_INT)
        sparse_bytes = len(moved) * (12 + np.dtype(index_dtype).itemsize)
        use_sparse = sparse is True or (sparse == "auto" and sparse_bytes < n * 12)
        if not use_sparse:
            return self.add(X32, "VEC3", _FLOAT, target=_ARRAY_BUFFER, min_max=min_max)
        acc = g.Accessor(bufferView=None, byteOffset=None, componentType=_FLOAT, count=n, type="VEC3")
        if len(moved):  # no moved vertex: an accessor without bufferView is all zeros
            acc.sparse = g.Sparse(
                count=len(moved),
                indices=g.AccessorSparseIndices(bufferView=self.view(moved.astype(index_dtype)),
                                                byteOffset=0, componentType=index_type),
                values=g.AccessorSparseValues(bufferView=self.view(X32[moved]), byteOffset=0))
        if min_max:
            acc.min, acc.max = _min_max(X32)
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def _min_max(flat: np.ndarray) -> tuple[list[float], list[float]]:
    """Per-component min and max, as the exact values stored (float32 or integer)."""
    return [v.item() for v in flat.min(axis=0)], [v.item() for v in flat.max(axis=0)]


# ---------------------------------------------------------------------------
# reading a GLB back (tests, and importing what dtviewer wrote)


@dataclass
class GlbMorphs:
    """What :func:`read_glb` finds in the first mesh primitive and first animation (the faces: of
    every primitive sharing its vertices, one per material, in the target's order when the mesh's
    ``faceRuns`` give it, else one primitive after another).

    Attributes
    ----------
    base : (n, 3) float32 POSITION of the base mesh
    faces : (m, 3) int64
    targets : (K, n, 3) float32 POSITION deltas, one per morph target
    normal_targets : (K, n, 3) float32 NORMAL deltas or None
    target_names : list[str] from ``mesh.extras.targetNames``
    times : (frames,) float32 key times of the weights animation
    weights : (frames, K) float32 keyed weights
    interpolation : "LINEAR" / "STEP" / "CUBICSPLINE"
    frame_names : list[str] from the animation's extras (may be empty)
    """

    base: np.ndarray
    faces: np.ndarray
    targets: np.ndarray
    normal_targets: np.ndarray | None
    target_names: list[str]
    times: np.ndarray
    weights: np.ndarray
    interpolation: str
    frame_names: list[str]

    def frames(self) -> np.ndarray:
        """Vertices at each key: ``base + sum_k weights[f, k] * targets[k]`` (frames, n, 3) float64."""
        return (self.base.astype(np.float64)[None]
                + np.einsum("fk,knc->fnc", self.weights.astype(np.float64), self.targets.astype(np.float64)))


def read_glb(path: str | os.PathLike) -> GlbMorphs:
    """Read a GLB's first mesh primitive (and the faces of the others sharing its vertices), its
    morph targets and first weights animation."""
    import pygltflib as g

    path = Path(path)
    try:
        gltf = g.GLTF2.load_binary(str(path))
    except Exception as exc:
        raise ExportError(f"{path}: not a readable GLB ({exc})") from None
    blob = gltf.binary_blob()

    def acc(i: int) -> np.ndarray:
        a = gltf.accessors[i]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[a.type]
        dtype = {_FLOAT: "<f4", _UNSIGNED_INT: "<u4", _UNSIGNED_SHORT: "<u2", 5121: "u1"}[a.componentType]

        def read(view: int, offset: int, count: int, dt: str, w: int) -> np.ndarray:
            v = gltf.bufferViews[view]
            if v.byteStride not in (None, np.dtype(dt).itemsize * w):
                raise ExportError(f"{path}: buffer view {view} is interleaved (byteStride {v.byteStride}), "
                                  "which read_glb does not read (dtviewer's GLB files are not)")
            start = (v.byteOffset or 0) + (offset or 0)
            return np.frombuffer(blob, dt, count * w, start).reshape(count, w)

        out = (read(a.bufferView, a.byteOffset, a.count, dtype, width).copy() if a.bufferView is not None
               else np.zeros((a.count, width), dtype))
        if a.sparse is not None:
            s = a.sparse
            idt = {_UNSIGNED_INT: "<u4", _UNSIGNED_SHORT: "<u2", 5121: "u1"}[s.indices.componentType]
            idx = read(s.indices.bufferView, s.indices.byteOffset, s.count, idt, 1).ravel()
            out[idx] = read(s.values.bufferView, s.values.byteOffset, s.count, dtype, width)
        return out

    mesh = gltf.meshes[0]
    prim = mesh.primitives[0]
    base = acc(prim.attributes.POSITION)
    extras = mesh.extras if isinstance(mesh.extras, dict) else {}
    prims = mesh.primitives
    top = gltf.nodes[0] if gltf.nodes else None
    if top is not None and top.mesh is None and isinstance(top.extras, dict) and "objectNodes" in top.extras:
        # an OBJ's objects: a mesh each, their primitives one after another, the order in the node's extras
        extras = top.extras
        prims = [p for c in top.children for p in gltf.meshes[gltf.nodes[c].mesh].primitives]
    # a target of several materials: a primitive per material, sharing the vertices; its faces
    parts = [(k, acc(p.indices).reshape(-1, 3).astype(np.int64)) for k, p in enumerate(prims)
             if p.attributes.POSITION == prim.attributes.POSITION]
    faces = np.concatenate([f for _, f in parts])
    order = face_run_order(extras, [(k, len(f)) for k, f in parts], faces) \
        if len(parts) == len(prims) else None
    if order is not None:                # the target's face order (see face_runs)
        faces = faces[order]
    targets = [t["POSITION"] if isinstance(t, dict) else t.POSITION for t in prim.targets or []]
    ntargets = [t.get("NORMAL") if isinstance(t, dict) else getattr(t, "NORMAL", None)
                for t in prim.targets or []]
    T = np.stack([acc(i) for i in targets]) if targets else np.zeros((0,) + base.shape, np.float32)
    NT = np.stack([acc(i) for i in ntargets]) if ntargets and all(i is not None for i in ntargets) else None
    names = list((mesh.extras or {}).get("targetNames", []))
    times = np.zeros(0, np.float32)
    W = np.zeros((0, len(T)), np.float32)
    interp, frame_names = "", []
    if gltf.animations:
        anim = gltf.animations[0]
        ch = next(c for c in anim.channels if c.target.path == "weights")
        smp = anim.samplers[ch.sampler]
        times = acc(smp.input).ravel()
        W = acc(smp.output).reshape(len(times), -1)
        interp = smp.interpolation or "LINEAR"
        frame_names = list((anim.extras or {}).get("frameNames", []))
    return GlbMorphs(base, faces, T, NT, names, times, W, interp, frame_names)
