"""Write a transferred sequence as USD (Pixar's ``usd-core``, the optional extra ``[usd]``).

One layer per sequence, crate (binary) for ``.usdc`` and ``.usd``, text for
``.usda``.  Its stage declares ``upAxis`` (``"Y"``, or ``"Z"`` for a Z-up target: the points
are written as they are, clients turn the stage by it), ``metersPerUnit``,
``timeCodesPerSecond = framesPerSecond = fps`` and start/end time codes
``0 .. frames - 1``: frame ``i`` of the sequence is time code ``i``.

Layout (``<T>`` is the target's name made a valid identifier)::

    /<T>                  SkelRoot, the default prim; extent per time sample
      Mesh                UsdGeom.Mesh: faces, the target reference as the default
                          points, subdivisionScheme "none", frame names in
                          ``dtviewer:frameNames``
        variantSet "deformation" (rig mode only, see below)

A target of several OBJ objects (``o``) has a Mesh prim per object instead of ``Mesh``, named
after it (:func:`usd_objects`): its points, faces, primvars and material subsets, with
``dtviewer:targetVertices`` / ``dtviewer:targetFaces`` giving the target's order back.

Plain transfer: ``Mesh.points`` (and ``normals`` with ``normals=True``,
interpolation "vertex") and ``extent`` hold one time sample per frame.

Rig mode (a :class:`BlendShapes` given): a variant set ``deformation`` on the
root chooses between

- ``points`` (the default selection): the solved meshes as time samples, as
  above, which every USD consumer plays;
- ``blendshapes``: a UsdSkel blend-shape binding: the rig's blendshapes as
  ``UsdSkel.BlendShape`` prims under the mesh (offsets, sparse ``pointIndices``
  when that is smaller, ``normalOffsets`` with ``normals=True``), a Skeleton
  whose ``UsdSkel.Animation`` keys ``blendShapeWeights`` once per frame, the
  mesh bound to them with ``SkelBindingAPI``; the mesh's own points stay the
  rig's neutral.  Both variants give the same vertices at every frame (to
  float32 rounding).

Having both in one file without a variant would deform twice (blendshapes on
top of points that are already posed).

USD writes the layer into a hidden staging folder beside the output (on its disk), and it is renamed
into place (:func:`dtviewer.core.atomic.move_into_place`), so a reader never sees a partial file and
the disk needs room for the layer once.  The staging folder (``.<file>.<pid>-<random>.usd-part``,
holding the marker file :data:`PART_MARKER`) is removed after the rename; one left by a killed process is removed by the next write into that
folder, or by :func:`tidy_usd_parts` (only folders with the marker of a process that no longer runs,
holding nothing but what dtviewer puts there).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .atomic import FLOAT32_MAX, atomic_write, move_into_place
from .atomic import process_start as _process_start, writer_runs as _writer_runs   # the writers' record
from .errors import DtviewerError
from .meshio import VertexNormals
from .names import text_name, unique_identifiers, usd_identifier
from .progress import Progress, Work
from .up_axis import check_up_axis

#: file suffixes written as USD, and which are text
SUFFIXES = (".usdc", ".usda", ".usd")

MISSING = ("USD output needs Pixar's usd-core, which is not installed: install dtviewer with the "
           "[usd] extra (pip install 'dtviewer[usd]'), or choose another format.")


#: the file inside a USD staging folder naming its writer: "<pid> <start time>"
PART_MARKER = "dtviewer-usd-part"
#: a staging folder's name: ``.<output file name>.<pid>-<random>.usd-part``
_PART_NAME = re.compile(r"^\..+\.(\d+)-[^.]+\.usd-part$")
#: everything a staging folder holds
_PART_FILES = {PART_MARKER, "layer.usda", "layer.usdc"}


def tidy_usd_parts(folder: str | os.PathLike) -> list[Path]:
    """Remove the USD staging folders in ``folder`` that a killed dtviewer left; returns them.

    A folder is removed only when it is dtviewer's own staging: a real folder (not a link) named
    ``.<file>.<pid>-<random>.usd-part``, holding the marker :data:`PART_MARKER` whose pid is the
    name's, of a process that no longer runs (or whose pid now belongs to a later process), and
    nothing but the marker and the layer file.  Anything else is left as it is."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for part in entries:
        m = _PART_NAME.match(part.name)
        if m is None or part.is_symlink() or not part.is_dir():
            continue
        marker = part / PART_MARKER
        try:
            if marker.is_symlink() or not marker.is_file():
                continue
            fields = marker.read_text(encoding="ascii").split()
            names = {p.name for p in part.iterdir()}
        except (OSError, UnicodeError):
            continue
        if len(fields) not in (1, 2) or fields[0] != m.group(1) or not names <= _PART_FILES:
            continue
        if _writer_runs(int(fields[0]), fields[1] if len(fields) == 2 else ""):
            continue
        try:
            for name in names - {PART_MARKER}:
                (part / name).unlink()
            marker.unlink()
            part.rmdir()
        except OSError:
            continue
        removed.append(part)
    return removed


class UsdError(DtviewerError):
    """USD output refused: usd-core missing, bad arguments."""


def require_pxr():
    """Import and return the ``pxr`` package, or raise :class:`UsdError` naming the ``[usd]`` extra.

    The import holds Ctrl-C / SIGTERM back until it ends (:func:`~dtviewer.core.errors.uninterruptible`),
    then raises it: pxr's loader runs Python code from C++ (its plugins' registration) and turns
    an exception raised there into a printed warning, so a signal taken inside it was lost (the run
    went on to its end, exit 0, tracebacks on screen)."""
    from .errors import uninterruptible

    with uninterruptible():
        try:
            import pxr
            from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt  # noqa: F401  (the modules used here)
        except ImportError:
            raise UsdError(MISSING) from None
    return pxr


@dataclass
class BlendShapes:
    """A blendshape rig and its solved weights, for the ``blendshapes`` variant.

    Attributes
    ----------
    neutral : (n, 3) the rig's neutral (the target reference)
    basis : (K, n, 3) blendshape deltas ``shape_k - neutral``
    names : (K,) blendshape names (made valid identifiers, unique, when written)
    weights : (frames, K) solved weights, one time sample per frame
    """

    neutral: np.ndarray
    basis: np.ndarray
    names: Sequence[str]
    weights: np.ndarray


def write_usd_sequence(path: str | os.PathLike, faces: np.ndarray, vertices: np.ndarray,
                       names: Sequence[str], fps: float = 24.0, *, reference: np.ndarray | None = None,
                       normals: bool = False, blendshapes: BlendShapes | None = None,
                       meters_per_unit: float = 1.0, name: str | None = None, up_axis: str = "y") -> Path:
    """Write ``vertices (frames, n, 3)`` with ``faces (m, 3)`` as one USD layer (atomically; overwrites).

    ``reference (n, 3)`` is the default (un-animated) points, default frame 0;
    ``names (frames,)`` the frame names; ``name`` the root prim's name (default
    the file stem), made a valid identifier; ``up_axis`` ``"y"`` or ``"z"`` the stage's ``upAxis``.
    See the module docstring.
    """
    from .progress import run

    return run(usd_sequence_iter(path, faces, vertices, names, fps, reference=reference, normals=normals,
                                 blendshapes=blendshapes, meters_per_unit=meters_per_unit, name=name,
                                 up_axis=up_axis))


def usd_sequence_iter(path: str | os.PathLike, faces: np.ndarray, vertices: np.ndarray,
                      names: Sequence[str], fps: float = 24.0, *, reference: np.ndarray | None = None,
                      normals: bool = False, blendshapes: BlendShapes | None = None,
                      meters_per_unit: float = 1.0, name: str | None = None,
                      up_axis: str = "y", surface=None, folder: str | os.PathLike | None = None) -> Work[Path]:
    """Validate (before anything is written), then return the generator writing the layer.

    ``surface``: the target's :class:`~dtviewer.core.surface.Surface`: its texture coordinates as
    the mesh's ``primvars:st`` (``texCoord2f[]``; interpolation ``vertex`` when each vertex has one
    coordinate, else ``faceVarying`` with ``primvars:st:indices``, one per face corner in
    ``faceVertexIndices``' order), its materials as ``UsdShade.Material`` prims under
    ``/<T>/Materials`` (named after them; empty, to be filled in) bound to ``GeomSubset`` s of the
    mesh's faces (family ``materialBind``, one per material, named after it); a material with a
    look (:meth:`~dtviewer.core.surface.Surface.material_looks`: an OBJ's ``.mtl``, a glTF's
    material) gets a ``UsdPreviewSurface`` of its colour (``diffuseColor``, ``opacity``,
    ``metallic``, ``roughness`` as glTF's factors) and its base colour texture as a ``UsdUVTexture``
    reading ``st`` (``UsdPrimvarReader_float2``), scaled by the colour as glTF and MTL multiply them,
    the image referenced by its path relative to ``folder`` (where the file ends up; default its
    own folder): nothing is copied.

    Yields one :class:`Progress` per frame and one for the file; returns its path.
    """
    path = Path(path)
    where = str(path)
    if path.suffix.lower() not in SUFFIXES:
        raise UsdError(f"{where}: a USD file name ends with .usdc, .usda or .usd")
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    if V.ndim != 3 or V.shape[2] != 3 or len(V) == 0 or V.shape[1] == 0:
        raise UsdError(f"{where}: frames must be (frames, n, 3) with at least one frame, got {V.shape}")
    n = V.shape[1]
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0 or F.min() < 0 or F.max() >= n:
        raise UsdError(f"{where}: faces must be (m, 3) triangles indexing the {n} vertices")
    base = V[0] if reference is None else np.asarray(reference, np.float64)
    if base.shape != (n, 3):
        raise UsdError(f"{where}: the reference has shape {base.shape}, the frames {V.shape[1:]}")
    if not (np.isfinite(V).all() and np.isfinite(base).all()):
        raise UsdError(f"{where}: frames hold NaN or inf; nothing was written")
    if max(np.abs(V).max(), np.abs(base).max()) > FLOAT32_MAX:   # USD's points are float32
        raise UsdError(f"{where}: coordinates beyond float32's range ({FLOAT32_MAX:.3g}), which USD's points "
                       "store; nothing was written. Check the scale, or export npz (float64).")
    if len(names) != len(V):
        raise UsdError(f"{where}: {len(names)} names for {len(V)} frames")
    try:
        fps = float(fps)
        meters_per_unit = float(meters_per_unit)
    except (TypeError, ValueError):
        raise UsdError(f"{where}: fps and meters per unit must be numbers") from None
    if not (math.isfinite(fps) and fps > 0):
        raise UsdError(f"{where}: fps must be a positive number, got {fps}")
    if not (math.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise UsdError(f"{where}: meters per unit must be a positive number, got {meters_per_unit}")
    axis = check_up_axis(where, up_axis, UsdError)
    if blendshapes is not None:
        _check_blendshapes(where, blendshapes, n, len(V))
    if surface is not None and (surface.n_vertices != n or (surface.faces is not None
                                                            and not np.array_equal(surface.faces, F))):
        raise UsdError(f"{where}: the texture coordinates and materials of {surface.path} are of another mesh")
    require_pxr()
    return _build(path, F, V, base, [text_name(s) for s in names], fps, normals, blendshapes, meters_per_unit,
                  usd_identifier(name if name is not None else path.stem, "sequence"), axis, surface,
                  Path(folder) if folder is not None else path.parent)


def _check_blendshapes(where: str, bs: BlendShapes, n: int, frames: int) -> None:
    B = np.asarray(bs.basis)
    W = np.asarray(bs.weights)
    if np.asarray(bs.neutral).shape != (n, 3):
        raise UsdError(f"{where}: the rig's neutral must be ({n}, 3), got {np.asarray(bs.neutral).shape}")
    if B.ndim != 3 or B.shape[1:] != (n, 3) or len(B) == 0:
        raise UsdError(f"{where}: the rig's basis must be (K, {n}, 3) deltas, got {B.shape}")
    if W.shape != (frames, len(B)):
        raise UsdError(f"{where}: weights must be ({frames}, {len(B)}), got {W.shape}")
    if len(bs.names) != len(B):
        raise UsdError(f"{where}: {len(bs.names)} blendshape names for {len(B)} blendshapes")
    if not (np.isfinite(B).all() and np.isfinite(W).all() and np.isfinite(bs.neutral).all()):
        raise UsdError(f"{where}: the rig or its weights hold NaN or inf; nothing was written")
    if max(np.abs(B).max(), np.abs(W).max()) > FLOAT32_MAX:     # offsets and weights are float32
        raise UsdError(f"{where}: the rig's offsets or weights go beyond float32's range ({FLOAT32_MAX:.3g}), "
                       "which USD stores; nothing was written")


def _vec3f(X: np.ndarray):
    from pxr import Vt

    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(X, np.float32))


def _extent(X: np.ndarray):
    from pxr import Vt

    X32 = np.asarray(X, np.float32)
    return Vt.Vec3fArray.FromNumpy(np.stack([X32.min(axis=0), X32.max(axis=0)]))


def held_images(surface, layer: str) -> dict:
    """``{image identity: (file name, Image)}`` of the base colour images a USD layer named ``layer``
    shows that are held in the target file (a GLB's images, in its buffer: USD references image
    files, so they are written beside the layer): each image a PNG or JPEG that can be embedded,
    once, named ``<layer>.texture-<BLAKE2b-128 of its bytes, hex>.png`` (``.jpg``): the name is the
    layer's and the bytes' digest, nothing the file names, so no string in it says where a file is
    written.  Empty without texture coordinates (no texture is shown)."""
    import hashlib

    from .looks import image_type

    out: dict = {}
    if surface.uv is None or surface.face_materials is None:
        return out
    for _, look in surface.used_looks():
        tex = look.base_texture()
        if tex is None or tex.image.path is not None or tex.image.data is None or tex.image.problem() is not None:
            continue
        key = tex.image.identity()
        if key not in out:
            data = tex.image.read()
            suffix = ".png" if image_type(data[:16]) == "image/png" else ".jpg"
            digest = hashlib.blake2b(data, digest_size=16).hexdigest()
            out[key] = (f"{layer}.texture-{digest}{suffix}", tex.image)
    return out


def _author_surface(stage, root_path, mesh, surface, verts=None, faces=None) -> None:
    """The target's texture coordinates and vertex colours on ``mesh`` (see :func:`usd_sequence_iter`):
    a mesh of the target's vertices ``verts`` (None: all) and faces ``faces`` (None: all)."""
    from pxr import Sdf, UsdGeom, Vt

    if surface.uv is not None:
        primvar = UsdGeom.PrimvarsAPI(mesh.GetPrim())
        vertex_uv = surface.vertex_uv()
        if vertex_uv is not None:
            st = primvar.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
            st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(vertex_uv if verts is None else vertex_uv[verts],
                                                                np.float32)))
        else:
            st = primvar.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
            uv, T = surface.uv, np.asarray(surface.uv_faces, np.int64)
            if faces is not None:            # the object's corners' coordinates, each once
                rows, T = np.unique(T[faces].ravel(), return_inverse=True)
                uv = uv[rows]
            st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(uv, np.float32)))
            st.SetIndices(Vt.IntArray.FromNumpy(np.ascontiguousarray(T.ravel(), np.int32)))
    if surface.colours is not None:      # the target's vertex colours: displayColor (and displayOpacity)
        C = np.asarray(surface.colours, np.float64)
        if verts is not None:
            C = C[verts]
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(
            Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(C[:, :3], np.float32)))
        if C.shape[1] == 4:
            mesh.CreateDisplayOpacityPrimvar(UsdGeom.Tokens.vertex).Set(
                Vt.FloatArray.FromNumpy(np.ascontiguousarray(C[:, 3], np.float32)))


def _author_materials(stage, root_path, surface, folder: Path, held: dict) -> dict:
    """``{material index: (token, UsdShade.Material)}`` of the materials the target's faces use,
    under ``/<T>/Materials`` (see :func:`usd_sequence_iter`)."""
    from pxr import UsdGeom, UsdShade

    present = set(np.unique(np.asarray(surface.face_materials, np.int64)).tolist())
    used = [k for k in range(len(surface.materials)) if k in present]
    tokens = unique_identifiers([surface.materials[k] for k in used], "material")
    looks = root_path.AppendChild("Materials")
    UsdGeom.Scope.Define(stage, looks)
    appearance = surface.material_looks()
    out = {}
    for k, token in zip(used, tokens):
        material = UsdShade.Material.Define(stage, looks.AppendChild(token))
        material.GetPrim().SetCustomDataByKey("dtviewer:name", surface.materials[k])   # the file's name
        if appearance[k] is not None:
            _preview_surface(stage, material, appearance[k], surface.uv is not None, folder, held)
        out[k] = (token, material)
    return out


def _bind_materials(mesh, surface, materials: dict, faces=None, M=None) -> None:
    """``mesh``'s material subsets (family ``materialBind``): one per material its faces (the
    target's ``faces``; None: all) use, of its own face indices, bound to the material (in the
    order of ``materials``, the materials' numbers); ``M``: the target's face materials as int64
    (given once for all the objects)."""
    from pxr import UsdGeom, UsdShade, Vt

    from .surface import label_runs

    M = np.asarray(surface.face_materials, np.int64) if M is None else M
    if faces is not None:
        M = M[faces]
    binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    # its faces grouped by material once, by number (the order of materials' keys, ascending)
    for k, rows in label_runs(M, first=False):
        if k in materials:
            token, material = materials[k]
            subset = binding.CreateMaterialBindSubset(token, Vt.IntArray.FromNumpy(
                rows.astype(np.int32)), UsdGeom.Tokens.face)
            UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(material)
    binding.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.nonOverlapping)


def usd_objects(surface, F: np.ndarray, n: int, name: str) -> list[tuple[str, str | None, object, object]]:
    """The Mesh prims of a target: ``[("Mesh", None, None, None)]`` (one, of all its vertices and
    faces), or for a target whose faces are of several OBJ objects (``o``) one ``(prim name, the
    object's name, its vertices (the target's, in their order), its faces (the target's, in their
    order))`` per object that has faces, in the order of their first face (the faces before the
    first ``o`` named ``name``, the target's); the vertices no face uses go with the first object's.
    A vertex that faces of two objects use is a point of both."""
    if surface is None or not surface.several_objects():
        return [("Mesh", None, None, None)]
    from .surface import label_runs

    parts = []
    for k, faces in label_runs(surface.face_objects):     # the faces grouped by object once
        parts.append((name if k < 0 else surface.objects[k], faces, np.unique(F[faces])))
    stray = np.setdiff1d(np.arange(n), np.unique(F))
    if len(stray):
        label, faces, verts = parts[0]
        parts[0] = (label, faces, np.union1d(verts, stray))
    # Materials and Skel are the root's own children
    tokens = unique_identifiers(["Materials", "Skel"] + [label for label, _, _ in parts], "object")[2:]
    return [(token, label, verts, faces) for token, (label, faces, verts) in zip(tokens, parts)]


def _asset_reference(file: Path, folder: Path) -> str | None:
    """The asset path a USD layer written into ``folder`` gives ``file``: its path relative to the
    folder, with ``/`` (:func:`~dtviewer.core.surface.relative_reference`: absolute when no relative
    path names it from the folder both ways, or there is none); None when ``@@@`` (which ends
    an asset path written between ``@@@``, as one holding an ``@`` is: ``skin@2x.png``) or a
    control character is in it."""
    from .surface import relative_reference

    rel = relative_reference(file, folder).replace(os.sep, "/")
    if "@@@" in rel or any(ord(c) < 32 for c in rel):
        return None
    return rel


#: glTF's sampler wrap modes as UsdUVTexture's
_WRAP = {33071: "clamp", 33648: "mirror", 10497: "repeat"}


def _preview_surface(stage, material, look, texcoords: bool, folder: Path, held: dict) -> None:
    """``material``'s ``UsdPreviewSurface`` of ``look`` (see :func:`usd_sequence_iter`); ``held``:
    the images of the target file written beside the layer (:func:`held_images`)."""
    from pxr import Gf, Sdf, UsdShade

    path = material.GetPath()
    pbr = look.material.get("pbrMetallicRoughness") or {}
    r, g, b, a = look.base_colour()
    shader = UsdShade.Shader.Define(stage, path.AppendChild("PreviewSurface"))
    shader.CreateIdAttr("UsdPreviewSurface")
    colour = shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    colour.Set(Gf.Vec3f(r, g, b))
    opacity = shader.CreateInput("opacity", Sdf.ValueTypeNames.Float)
    opacity.Set(float(a))
    # glTF's factors, whose defaults (1, 1) are not UsdPreviewSurface's (0, 0.5)
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(float(pbr.get("metallicFactor", 1.0)))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(pbr.get("roughnessFactor", 1.0)))
    mode = look.material.get("alphaMode", "OPAQUE")
    if mode == "MASK":
        shader.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(float(look.material.get("alphaCutoff", 0.5)))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    tex = look.base_texture()
    if tex is None or not texcoords or tex.image.problem() is not None:
        return                          # said before the export (Surface.look_problems)
    if tex.image.path is None:          # held in the target file: written beside the layer
        if tex.image.identity() not in held:
            return
        ref = "./" + held[tex.image.identity()][0]
    else:
        ref = _asset_reference(Path(os.path.abspath(tex.image.path)), folder)
        if ref is None:
            return                      # said before the export (a name no asset path holds)
        if not ref.startswith(("../", "/")) and not re.match(r"^[A-Za-z]:", ref):
            ref = "./" + ref            # anchored to the layer, not looked up on a search path
    reader = UsdShade.Shader.Define(stage, path.AppendChild("stReader"))
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    texture = UsdShade.Shader.Define(stage, path.AppendChild("diffuseTexture"))
    texture.CreateIdAttr("UsdUVTexture")
    texture.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(ref))
    texture.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    texture.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(r, g, b, a))   # the factor multiplies
    texture.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    sampler = tex.sampler or {}
    for key, usd in (("wrapS", "wrapS"), ("wrapT", "wrapT")):
        texture.CreateInput(usd, Sdf.ValueTypeNames.Token).Set(_WRAP.get(sampler.get(key), "repeat"))
    colour.ConnectToSource(texture.ConnectableAPI(), "rgb")
    if mode in ("BLEND", "MASK"):       # the texture's alpha is the opacity then, as glTF's
        opacity.ConnectToSource(texture.ConnectableAPI(), "a")
    texture.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    texture.CreateOutput("a", Sdf.ValueTypeNames.Float)


def _build(path: Path, F, V, base, names, fps, normals, bs, meters_per_unit, root_name,
           up_axis: str = "y", surface=None, folder: Path | None = None) -> Work[Path]:
    from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

    frames, n = V.shape[0], V.shape[1]
    layer = Sdf.Layer.CreateAnonymous(".usda")
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(frames - 1)
    layer.documentation = "Transferred pose sequence written by dtviewer"

    root_path = Sdf.Path("/" + root_name)
    root = UsdSkel.Root.Define(stage, root_path)
    stage.SetDefaultPrim(root.GetPrim())
    UsdGeom.ModelAPI.Apply(root.GetPrim())
    Usd.ModelAPI(root.GetPrim()).SetKind("component")
    frame_normals = VertexNormals(F, n) if normals else None
    held: dict = {}                      # images held in a glTF target: written beside the layer
    if surface is not None:
        held = held_images(surface, path.name)
    meshes = []                          # (UsdGeom.Mesh, its vertices: the target's; None: all)
    lookup = None                        # the target's vertex -> the object's point, one array for all
    for token, label, verts, faces in usd_objects(surface, F, n, root_name):
        mesh = UsdGeom.Mesh.Define(stage, root_path.AppendChild(token))
        if verts is None:
            Fm = F
        else:                            # an OBJ object: its faces, of its own points
            if lookup is None:
                lookup = np.full(n, -1, np.int64)
            lookup[verts] = np.arange(len(verts))
            Fm = lookup[F[faces]]
            lookup[verts] = -1           # cleared for the next object: each object costs its own size
            prim = mesh.GetPrim()
            prim.SetCustomDataByKey("dtviewer:name", label)     # the object's name in the file
            # the target's vertex of each point and face of each face: the target's order, read back
            for attr, values in (("dtviewer:targetVertices", verts), ("dtviewer:targetFaces", faces)):
                prim.CreateAttribute(attr, Sdf.ValueTypeNames.IntArray, custom=True,
                                     variability=Sdf.VariabilityUniform).Set(
                    Vt.IntArray.FromNumpy(np.ascontiguousarray(values, np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(Fm), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(Fm.ravel(), np.int32)))
        names_attr = mesh.GetPrim().CreateAttribute("dtviewer:frameNames", Sdf.ValueTypeNames.StringArray,
                                                    custom=True, variability=Sdf.VariabilityUniform)
        names_attr.Set(Vt.StringArray(names))
        if surface is not None:
            _author_surface(stage, root_path, mesh, surface, verts, faces)
        meshes.append((mesh, verts, faces))
    if surface is not None and surface.face_materials is not None:
        materials = _author_materials(stage, root_path, surface, folder or path.parent, held)
        M = np.asarray(surface.face_materials, np.int64)
        for mesh, _, faces in meshes:
            _bind_materials(mesh, surface, materials, faces, M)

    def author_geometry(rest, frames_to_sample):
        """Default points/extent/normals ``rest``, and time samples of ``frames_to_sample``.

        In rig mode this runs inside a variant: a default authored outside the
        variant would be a stronger opinion than the variant's time samples.
        """
        def part(X, verts):
            return X if verts is None else X[verts]

        N = frame_normals(rest) if normals else None
        attrs = []
        for mesh, verts, _ in meshes:
            attrs.append((mesh.CreatePointsAttr(_vec3f(part(rest, verts))),
                          mesh.CreateExtentAttr(_extent(part(rest, verts)))))
            if normals:
                mesh.CreateNormalsAttr(_vec3f(part(N, verts)))
                mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        root_extent = root.CreateExtentAttr(_extent(rest))
        for i, X in enumerate(frames_to_sample):
            N = frame_normals(X) if normals else None
            X32 = np.asarray(X, np.float32)          # rounded once, each object's points taken from it
            for (mesh, verts, _), (points, extent) in zip(meshes, attrs):
                P = part(X32, verts)
                points.Set(_vec3f(P), Usd.TimeCode(i))
                extent.Set(_extent(P), Usd.TimeCode(i))
                if normals:
                    mesh.GetNormalsAttr().Set(_vec3f(part(N, verts)), Usd.TimeCode(i))
            root_extent.Set(_extent(X32), Usd.TimeCode(i))
            yield Progress("export", i + 1, frames + 1, f"time code {i} ({names[i]})")

    if bs is None:
        yield from author_geometry(base, V)
    else:
        vset = root.GetPrim().GetVariantSets().AddVariantSet("deformation")
        vset.AddVariant("points")
        vset.AddVariant("blendshapes")
        vset.SetVariantSelection("blendshapes")
        with vset.GetVariantEditContext():
            for _ in author_geometry(np.asarray(bs.neutral, np.float64), ()):
                pass
            _author_blendshapes(stage, root, meshes, bs, frames, normals, frame_normals)
        vset.SetVariantSelection("points")
        with vset.GetVariantEditContext():
            yield from author_geometry(base, V)
        vset.SetVariantSelection("points")   # the default: what every consumer plays

    # the images a glTF target holds, beside the layer (each once, named by its digest)
    for name, image in dict(held.values()).items():
        with atomic_write(path.parent / name, "wb") as fh:
            fh.write(image.read())
    # beside the output, on its disk (not the system's temporary folder, often a small RAM disk);
    # marked with this process's pid, see _part_folder
    tmp = _part_folder(path)
    try:
        # USD picks the file format from the suffix: .usda text, .usdc / .usd crate
        suffix = path.suffix.lower()
        staging = Path(tmp) / ("layer" + (".usda" if suffix == ".usda" else ".usdc"))
        try:
            written = layer.Export(str(staging))
        except Exception as exc:    # pxr's Tf.ErrorException: the write failed (a full disk)
            reason = _usd_reason(exc)
            if "file too large" in reason.lower():    # EFBIG: a file-size limit, not a full disk
                import errno

                from .errors import os_error_message

                raise UsdError(f"{path}: USD could not write the layer ({reason}): "
                               f"{os_error_message(OSError(errno.EFBIG, reason))}") from None
            raise UsdError(f"{path}: USD could not write the layer ({reason}); free space on its "
                           "disk, or write to another.") from None
        if not written:
            raise UsdError(f"{path}: USD could not write the layer (is the disk full?); free space on its "
                           "disk, or write to another.")
        # renamed, not copied: the staging folder is on the output's file system, so the disk needs
        # room for the layer once (a copy took twice its size); the rename is the atomic step
        move_into_place(staging, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    yield Progress("export", frames + 1, frames + 1, path.name)
    return path


def _usd_reason(exc: BaseException) -> str:
    """The reason in a pxr error's text (its first error, "... : 'Error occurred writing file: No
    space left on device'"; those after it follow from it), without USD's internal file and line."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    text = lines[0] if lines else type(exc).__name__
    if " : " in text:
        text = text.rsplit(" : ", 1)[1]
    return text.strip(" '\"")[:300]


def _part_folder(path: Path) -> Path:
    """A new staging folder for ``path``'s layer beside it, with its marker; the stale ones of killed
    writers in that folder removed first (:func:`tidy_usd_parts`)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tidy_usd_parts(path.parent)
        pid = os.getpid()
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.{pid}-", suffix=".usd-part", dir=path.parent))
    except OSError as exc:
        raise UsdError(f"{path}: cannot write into its folder ({exc.strerror or exc}); choose a folder you "
                       "can write") from None
    try:
        with atomic_write(tmp / PART_MARKER) as fh:
            fh.write(f"{pid} {_process_start(pid)}\n")
    except BaseException:         # atomic_write's error names the file
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


def _author_blendshapes(stage, root, meshes, bs: BlendShapes, frames: int, normals: bool, frame_normals) -> None:
    """The UsdSkel binding (inside the ``blendshapes`` variant's edit context) of every mesh
    (``(UsdGeom.Mesh, its vertices: the target's, None: all, its faces)``) to one Skeleton."""
    from pxr import Usd, UsdSkel, Vt

    B = np.asarray(bs.basis, np.float64)
    W = np.asarray(bs.weights, np.float64)
    neutral = np.asarray(bs.neutral, np.float64)
    tokens = unique_identifiers(bs.names, "shape")
    root_path = root.GetPath()
    skel = UsdSkel.Skeleton.Define(stage, root_path.AppendChild("Skel"))
    skel.CreateJointsAttr(Vt.TokenArray([]))
    anim = UsdSkel.Animation.Define(stage, skel.GetPath().AppendChild("Anim"))
    anim.CreateBlendShapesAttr(Vt.TokenArray(tokens))
    weights_attr = anim.CreateBlendShapeWeightsAttr()
    for i in range(frames):
        weights_attr.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(W[i], np.float32)), Usd.TimeCode(i))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])

    n0 = frame_normals(neutral) if normals else None
    targets: list[list] = [[] for _ in meshes]
    for k, token in enumerate(tokens):
        # one blendshape's normal offsets at a time (a rig of many on a big mesh would not fit at once)
        Nk = np.asarray(frame_normals(neutral + B[k]) - n0, np.float32) if normals else None
        for j, (mesh, verts, _) in enumerate(meshes):
            shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(token))
            D = np.asarray(B[k] if verts is None else B[k][verts], np.float32)
            changed = D.any(axis=1)
            if normals:
                N = Nk if verts is None else Nk[verts]
                # a vertex next to the moved ones turns without moving: its normal offset counts too
                changed |= N.any(axis=1)
            moved = np.flatnonzero(changed)
            sparse = len(moved) * (16 + (12 if normals else 0)) < len(D) * (12 + (12 if normals else 0))
            if sparse:   # 12 bytes of offset (and of normal offset) + 4 of index per listed vertex
                shape.CreateOffsetsAttr(_vec3f(D[moved]))
                shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moved.astype(np.int32)))
            else:
                shape.CreateOffsetsAttr(_vec3f(D))
            if normals:
                shape.CreateNormalOffsetsAttr(_vec3f(N[moved] if sparse else N))
            targets[j].append(shape.GetPath())
    for (mesh, _, _), paths in zip(meshes, targets):
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
        binding.CreateBlendShapesAttr(Vt.TokenArray(tokens))
        binding.CreateBlendShapeTargetsRel().SetTargets(paths)
    # the posed extent per frame, so bounds are right while the blendshapes play
    extent = root.GetExtentAttr()
    for i in range(frames):
        X = neutral + np.tensordot(W[i], B, axes=1)
        extent.Set(_extent(X), Usd.TimeCode(i))
