"""What a target's materials look like reaches the GLB and the USD file.

An OBJ's ``.mtl``: ``Kd`` is ``baseColorFactor``'s colour, ``d`` / ``Tr`` its alpha, ``map_Kd``
``baseColorTexture`` with the image's bytes in the GLB's buffer, ``metallicFactor`` 0, ``Pr`` / ``Pm``
as they are, ``Ks`` / ``Ns`` said not carried.  A glTF target's materials are written as the file
has them (factors, textures, samplers), their images' bytes the same.  USD: a ``UsdPreviewSurface``
per material subset.  A texture whose file is missing, or is not a PNG or JPEG, is one warning line
and its material is written without it.  Every GLB passes the Khronos validator, every USD file
Pixar's checks.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.export import export_sequence
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from dtviewer.core.transfer_export import target_surface
from test_export_uv import glb_parts, png_bytes, write_scene


def export(target, out: Path, fmt="glb"):
    """Export two frames of ``target`` (a loaded mesh) as the transfer does: the surface warned
    about first; returns the warning lines that say something is not exported."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        surface = target_surface(target, None, fmt)
        V = np.stack([target.vertices, target.vertices + 0.125])
        run(export_sequence(out, V, target.faces, ["a", "b"], fmt, surface=surface, force=True))
    return [str(w.message) for w in caught if "not exported" in str(w.message)]


def validated(path: Path, allow=()) -> None:
    """0 errors, and no warnings but those of the codes ``allow``."""
    from test_export import validate

    report = validate([path])[path]
    warned = [m["code"] for m in report["issues"]["messages"] if m["severity"] == 1]
    assert report["issues"]["numErrors"] == 0 and set(warned) <= set(allow), report["issues"]


def image_bytes(path: Path, doc: dict, image: int) -> bytes:
    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    blob = data[20 + n + 8:]
    view = doc["bufferViews"][doc["images"][image]["bufferView"]]
    return blob[view.get("byteOffset", 0):view.get("byteOffset", 0) + view["byteLength"]]


MTL = ("newmtl left\nKd 0.25 0.5 0.75\nmap_Kd skin.png\n"
       "newmtl right\nKd 0 1 0\nd 0.5\nPr 0.375\nPm 0.125\n"
       "newmtl trim\nKd 0.5 0.5 0.5\nTr 0.25\nKs 0.5 0.5 0.5\nNs 40\n")


@pytest.fixture()
def scene(tmp_path):
    write_scene(tmp_path)
    (tmp_path / "grid mats.mtl").write_text(MTL)
    return tmp_path


def test_obj_materials_reach_the_glb_with_their_colours_and_texture(scene):
    tgt = load_mesh(scene / "tgt.obj")
    said = export(tgt, scene / "out")
    # Ks / Ns have no well-defined mapping to metallic-roughness: said, one line
    assert len(said) == 1 and "material properties are not exported" in said[0] and "'trim'" in said[0]
    assert "Ks / Ns" in said[0]
    path = scene / "out" / "sequence.glb"
    validated(path)
    doc, _ = glb_parts(path)
    assert doc["materials"] == [
        {"name": "left", "pbrMetallicRoughness": {"baseColorFactor": [0.25, 0.5, 0.75, 1.0], "metallicFactor": 0.0,
                                                  "baseColorTexture": {"index": 0}}},
        {"name": "right", "pbrMetallicRoughness": {"baseColorFactor": [0.0, 1.0, 0.0, 0.5], "metallicFactor": 0.125,
                                                   "roughnessFactor": 0.375}, "alphaMode": "BLEND"},
        {"name": "trim", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 0.75], "metallicFactor": 0.0},
         "alphaMode": "BLEND"}]
    assert doc["textures"] == [{"source": 0}]
    assert doc["images"][0]["mimeType"] == "image/png"
    assert image_bytes(path, doc, 0) == (scene / "skin.png").read_bytes()
    assert [p["material"] for p in doc["meshes"][0]["primitives"]] == [0, 1, 2]


def test_trimesh_and_pygltflib_read_the_factors_and_the_image(scene):
    trimesh = pytest.importorskip("trimesh")
    import pygltflib

    tgt = load_mesh(scene / "tgt.obj")
    export(tgt, scene / "out")
    path = scene / "out" / "sequence.glb"
    gltf = pygltflib.GLTF2.load_binary(str(path))
    assert [m.pbrMetallicRoughness.baseColorFactor for m in gltf.materials] == [
        [0.25, 0.5, 0.75, 1.0], [0.0, 1.0, 0.0, 0.5], [0.5, 0.5, 0.5, 0.75]]
    view = gltf.bufferViews[gltf.images[0].bufferView]
    blob = gltf.binary_blob()
    assert blob[view.byteOffset:view.byteOffset + view.byteLength] == (scene / "skin.png").read_bytes()
    loaded = trimesh.load(path, process=False)
    by_name = {g.visual.material.name: g.visual.material for g in loaded.geometry.values()}
    np.testing.assert_array_equal(by_name["left"].baseColorFactor, [64, 128, 191, 255])   # trimesh: uint8
    image = by_name["left"].baseColorTexture
    assert image is not None and image.size == (2, 2)
    import io

    from PIL import Image
    np.testing.assert_array_equal(np.asarray(image.convert("RGBA")),
                                  np.asarray(Image.open(io.BytesIO((scene / "skin.png").read_bytes())).convert("RGBA")))


@pytest.mark.parametrize("kind", ["missing", "text", "fifo", "tga", "png signature only", "truncated png",
                                  "jpeg without a frame"])
def test_a_texture_that_cannot_be_embedded_is_one_line_and_the_material_without_it(scene, kind):
    """Also an image that starts as a PNG or JPEG but is damaged (the Khronos validator refuses a
    GLB holding one): no header after the PNG's signature, a PNG cut short (no end chunk), a
    JPEG whose segments end before its frame header."""
    if kind == "png signature only":
        (scene / "skin.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(40))
    elif kind == "truncated png":
        (scene / "skin.png").write_bytes(png_bytes()[:-5])
    elif kind == "jpeg without a frame":
        (scene / "skin.png").write_bytes(b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00"
                                         + b"\xff\xdb\x00\x43" + bytes(20))
    elif kind == "missing":
        (scene / "skin.png").unlink()
    elif kind == "text":
        (scene / "skin.png").write_text("not an image\n")
    elif kind == "fifo":
        (scene / "skin.png").unlink()
        os.mkfifo(scene / "skin.png")
    else:
        (scene / "grid mats.mtl").write_text(MTL.replace("skin.png", "skin.tga"))
        (scene / "skin.tga").write_bytes(b"\0\0\2" + bytes(15))
    tgt = load_mesh(scene / "tgt.obj")
    said = [s for s in export(tgt, scene / "out") if "Ks / Ns" not in s]
    assert len(said) == 1 and said[0].startswith(f"{scene / 'tgt.obj'}: material textures are not exported (")
    assert "of material 'left'" in said[0] and "the materials showing it are written without it" in said[0]
    path = scene / "out" / "sequence.glb"
    validated(path)
    doc, _ = glb_parts(path)
    assert doc["materials"][0] == {"name": "left", "pbrMetallicRoughness": {"baseColorFactor": [0.25, 0.5, 0.75, 1.0],
                                                                            "metallicFactor": 0.0}}
    assert "images" not in doc and "textures" not in doc


def test_a_texture_path_reads_only_an_image_and_writes_nothing_beside_it(scene, tmp_path_factory):
    """A map_Kd naming a file elsewhere (absolute, or up the tree) is read when it is a PNG or JPEG;
    a file that is not (a key, a text) is never put into the GLB; nothing is written anywhere but
    the output folder's files."""
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    secret = elsewhere / "id_key"
    secret.write_bytes(b"-----BEGIN PRIVATE KEY-----\n")
    (elsewhere / "up.png").write_bytes(png_bytes(seed=3))
    rel = os.path.relpath(elsewhere / "up.png", scene)
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", f"map_Kd {rel}")
                                         + f"newmtl unused\nmap_Kd {secret}\n")
    before = {p: p.stat().st_mtime_ns for p in [*scene.rglob("*"), *elsewhere.rglob("*")]}
    tgt = load_mesh(scene / "tgt.obj")
    export(tgt, scene / "out")
    path = scene / "out" / "sequence.glb"
    doc, _ = glb_parts(path)
    assert image_bytes(path, doc, 0) == (elsewhere / "up.png").read_bytes()
    assert b"PRIVATE KEY" not in path.read_bytes()
    after = {p for p in [*scene.rglob("*"), *elsewhere.rglob("*")]}
    assert after - set(before) == {scene / "out", *(scene / "out" / f for f in ("sequence.glb",))}
    assert all(p.stat().st_mtime_ns == t for p, t in before.items())

    # a material that names the key as its texture: refused, said
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", f"map_Kd {secret}"))
    said = export(load_mesh(scene / "tgt.obj"), scene / "out2")
    assert any("is not a PNG or JPEG image" in s for s in said)
    assert b"PRIVATE KEY" not in (scene / "out2" / "sequence.glb").read_bytes()


# ---------------------------------------------------------------------------
# a glTF target's materials

def gltf_target(path: Path, images: list[bytes]) -> dict:
    """A GLB of two quads, each its own primitive and material, with TEXCOORD_0 (and TEXCOORD_1);
    returns its JSON."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], "<f4")
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], "<f4")
    I = np.array([0, 1, 2, 2, 3, 0], "<u2")
    parts, views = [], []

    def view(raw: bytes, target=None) -> int:
        at = sum(len(p) for p in parts)
        parts.append(raw + b"\0" * (-len(raw) % 4))
        views.append({"buffer": 0, "byteOffset": at, "byteLength": len(raw), **({"target": target} if target else {})})
        return len(views) - 1

    accessors = []
    for k in range(2):
        Vk = (V + [2.0 * k, 0, 0]).astype("<f4")
        accessors += [{"bufferView": view(Vk.tobytes(), 34962), "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": Vk.min(0).tolist(), "max": Vk.max(0).tolist()},
                      {"bufferView": view(uv.tobytes(), 34962), "componentType": 5126, "count": 4, "type": "VEC2"},
                      {"bufferView": view(I.tobytes(), 34963), "componentType": 5123, "count": 6, "type": "SCALAR"}]
    image_entries = [{"bufferView": view(data), "mimeType": "image/png"} for data in images]
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0, "name": "a"}, {"mesh": 1, "name": "b"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 3 * k, "TEXCOORD_0": 3 * k + 1, "TEXCOORD_1": 3 * k + 1},
                                    "indices": 3 * k + 2, "material": 1 - k}]} for k in range(2)],
        "materials": [
            {"name": "metal", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.8, 0.7, 1.0], "metallicFactor": 0.75,
                                                       "roughnessFactor": 0.25,
                                                       "metallicRoughnessTexture": {"index": 1}},
             "emissiveFactor": [0.5, 0.25, 0.0], "extensions": {"KHR_materials_emissive_strength":
                                                                {"emissiveStrength": 2.0}}, "doubleSided": True},
            {"name": "skin", "pbrMetallicRoughness": {"baseColorFactor": [1.0, 0.5, 0.25, 0.625],
                                                      "baseColorTexture": {"index": 0}},
             "normalTexture": {"index": 1, "scale": 0.5}, "occlusionTexture": {"index": 0, "texCoord": 1},
             "alphaMode": "MASK", "alphaCutoff": 0.375}],
        "textures": [{"source": 0, "sampler": 0}, {"source": 1}],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33648}],
        "images": image_entries, "extensionsUsed": ["KHR_materials_emissive_strength"],
        "accessors": accessors, "bufferViews": views,
    }
    blob = b"".join(parts)
    doc["buffers"] = [{"byteLength": len(blob)}]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + len(blob))
                     + struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob)
    return doc


def test_a_gltf_targets_materials_are_written_as_it_has_them(tmp_path):
    images = [png_bytes(seed=1), png_bytes(4, 2, seed=2)]
    doc = gltf_target(tmp_path / "t.glb", images)
    # a normal texture without TANGENT: glTF clients generate the tangents (MikkTSpace), the validator
    # warns so; the target has none to carry
    tangents = ("MESH_PRIMITIVE_GENERATED_TANGENT_SPACE",)
    validated(tmp_path / "t.glb", tangents)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tgt = load_mesh(tmp_path / "t.glb")
    assert tgt.surface.materials == ["skin", "metal"]          # in the order of their first face
    said = export(tgt, tmp_path / "out")
    # the occlusion texture of TEXCOORD_1 is not carried: said
    assert len(said) == 1 and "occlusionTexture of material 'skin'" in said[0] and "TEXCOORD_1" in said[0]
    path = tmp_path / "out" / "sequence.glb"
    validated(path, tangents)
    out, _ = glb_parts(path)
    skin, metal = doc["materials"][1], doc["materials"][0]
    want_skin = {k: v for k, v in skin.items() if k != "occlusionTexture"}
    assert out["materials"][0] == {**want_skin, "pbrMetallicRoughness": {**skin["pbrMetallicRoughness"],
                                                                         "baseColorTexture": {"index": 0}},
                                   "normalTexture": {"index": 1, "scale": 0.5}}
    assert out["materials"][1] == {**metal, "pbrMetallicRoughness": {**metal["pbrMetallicRoughness"],
                                                                     "metallicRoughnessTexture": {"index": 1}}}
    assert out["textures"] == [{"source": 0, "sampler": 0}, {"source": 1}]
    assert out["samplers"] == doc["samplers"]
    assert out["extensionsUsed"] == ["KHR_materials_emissive_strength"]
    assert [image_bytes(path, out, k) for k in range(2)] == images
    assert [p["material"] for p in out["meshes"][0]["primitives"]] == [0, 1]

    # read back as a target and written again: the same materials and image bytes
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = load_mesh(path)
    export(again, tmp_path / "again")
    twice, _ = glb_parts(tmp_path / "again" / "sequence.glb")
    assert twice["materials"] == out["materials"] and twice["textures"] == out["textures"]
    assert [image_bytes(tmp_path / "again" / "sequence.glb", twice, k) for k in range(2)] == images


# ---------------------------------------------------------------------------
# USD

def test_usd_binds_a_preview_surface_per_material_subset(scene):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdShade

    import usdcheck

    tgt = load_mesh(scene / "tgt.obj")
    said = export(tgt, scene / "out", "usda")
    assert len(said) == 1 and "Ks / Ns" in said[0]
    path = scene / "out" / "sequence.usda"
    assert usdcheck.check(path) == {"": []}
    stage = Usd.Stage.Open(str(path))
    want = {"left": ((0.25, 0.5, 0.75), 1.0, 0.0, 1.0), "right": ((0.0, 1.0, 0.0), 0.5, 0.125, 0.375),
            "trim": ((0.5, 0.5, 0.5), 0.75, 0.0, 1.0)}
    mesh = stage.GetPrimAtPath("/sequence/Mesh")
    subsets = UsdShade.MaterialBindingAPI(mesh).GetMaterialBindSubsets()
    assert sorted(s.GetPrim().GetName() for s in subsets) == sorted(want)
    for subset in subsets:
        name = subset.GetPrim().GetName()
        material = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial()[0]
        assert material.GetPrim().GetName() == name
        shader = UsdShade.Shader(stage.GetPrimAtPath(f"/sequence/Materials/{name}/PreviewSurface"))
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        colour, opacity, metallic, roughness = want[name]
        assert tuple(shader.GetInput("diffuseColor").Get()) == pytest.approx(colour, abs=0)
        assert shader.GetInput("opacity").Get() == opacity
        assert shader.GetInput("metallic").Get() == metallic
        assert shader.GetInput("roughness").Get() == roughness
    # left's colour is its texture, scaled by Kd, reading the mesh's st
    left = UsdShade.Shader(stage.GetPrimAtPath("/sequence/Materials/left/PreviewSurface"))
    source = left.GetInput("diffuseColor").GetConnectedSources()[0][0]
    texture = UsdShade.Shader(source.source.GetPrim())
    assert texture.GetIdAttr().Get() == "UsdUVTexture" and source.sourceName == "rgb"
    asset = texture.GetInput("file").Get()
    assert Path(asset.resolvedPath) == (scene / "skin.png").resolve()
    assert tuple(texture.GetInput("scale").Get()) == (0.25, 0.5, 0.75, 1.0)
    reader = UsdShade.Shader(texture.GetInput("st").GetConnectedSources()[0][0].source.GetPrim())
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2" and reader.GetInput("varname").Get() == "st"
    assert not (scene / "out" / "skin.png").exists()       # referenced, not copied


def test_the_glbs_size_counts_its_images(scene):
    """The size a GLB is checked against before the solve (``glb_bytes``) holds the images'
    bytes: it is the BIN chunk's length of the file written."""
    (scene / "skin.png").write_bytes(png_bytes(64, 32, seed=5))
    tgt = load_mesh(scene / "tgt.obj")
    export(tgt, scene / "out")
    assert_checked_size_holds_the_image(scene / "out" / "sequence.glb", tgt, scene / "skin.png")


def assert_checked_size_holds_the_image(path, tgt, image_path):
    """The GLB at ``path`` (``tgt``'s 2-frame export) has the BIN chunk the size check before the
    solve (``glb_bytes``) counts, the image at ``image_path`` embedded once, padded to 4 bytes."""
    from dtviewer.core.export import glb_bytes, glb_vertex_count

    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    bin_length = struct.unpack("<I", data[20 + n:24 + n])[0]
    image = len(image_path.read_bytes())
    assert tgt.surface.glb_image_bytes() == image + (-image % 4)
    N = glb_vertex_count(tgt.n_vertices, tgt.surface)
    assert bin_length == glb_bytes(N, tgt.n_faces, 2, 2, 2, False, True, 0, tgt.surface.glb_image_bytes())


def test_a_gltfs_image_files_are_read_relative_to_it_and_only_so(tmp_path):
    """A .gltf's images in files of their own: a path relative to the .gltf (up the tree too) is
    read and embedded; an absolute path or a URI is not followed (said, the material without it)."""
    images = [png_bytes(seed=6), png_bytes(3, 3, seed=7)]
    doc = gltf_target(tmp_path / "t.glb", images)
    data = (tmp_path / "t.glb").read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    blob = data[20 + n + 8:]
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "t.bin").write_bytes(blob)
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "skin 1.png").write_bytes(images[0])
    doc["buffers"] = [{"byteLength": len(blob), "uri": "t.bin"}]
    doc["images"] = [{"uri": "../shared/skin%201.png"}, {"uri": str(tmp_path / "shared" / "skin 1.png")}]
    (tmp_path / "model" / "t.gltf").write_text(json.dumps(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tgt = load_mesh(tmp_path / "model" / "t.gltf")
    said = export(tgt, tmp_path / "out")
    textures = [s for s in said if "material textures are not exported" in s]
    assert textures == [f"{tmp_path / 'model' / 't.gltf'}: material textures are not exported "
                        f"({str(tmp_path / 'shared' / 'skin 1.png')!r} (image 1) is not a path relative to the .gltf "
                        "(an absolute path or a URI is not followed); the materials showing it are written without "
                        "it)"]
    out, _ = glb_parts(tmp_path / "out" / "sequence.glb")
    assert len(out["images"]) == 1
    assert image_bytes(tmp_path / "out" / "sequence.glb", out, 0) == images[0]
    assert "normalTexture" not in out["materials"][0] and "metallicRoughnessTexture" not in \
        out["materials"][1]["pbrMetallicRoughness"]


def test_usd_references_a_texture_whose_name_holds_a_hash(scene):
    """OBJ's mtllib cannot name a file with '#' (a comment), USD's asset path can: the texture of
    ``skin #2.png`` is referenced, resolving to the file."""
    pytest.importorskip("pxr")
    from pxr import Usd, UsdShade

    (scene / "skin #2.png").write_bytes(png_bytes(seed=9))
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", "map_Kd skin #2.png"))
    import usdcheck

    export(load_mesh(scene / "tgt.obj"), scene / "out", "usda")
    assert usdcheck.check(scene / "out" / "sequence.usda") == {"": []}
    stage = Usd.Stage.Open(str(scene / "out" / "sequence.usda"))
    texture = UsdShade.Shader(stage.GetPrimAtPath("/sequence/Materials/left/diffuseTexture"))
    assert Path(texture.GetInput("file").Get().resolvedPath) == (scene / "skin #2.png").resolve()


def test_usd_references_a_texture_whose_name_holds_an_at_sign(scene):
    """An '@' ends a USD asset path written between single '@', not one between '@@@' (as pxr writes
    one holding an '@'): the texture of ``skin@2x.png`` is referenced, resolving to the file."""
    pytest.importorskip("pxr")
    from pxr import Usd, UsdShade

    (scene / "skin@2x.png").write_bytes(png_bytes(seed=5))
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", "map_Kd skin@2x.png"))
    import usdcheck

    for fmt in ("usda", "usd"):
        said = export(load_mesh(scene / "tgt.obj"), scene / fmt, fmt)
        assert not any("material textures" in s for s in said), said
        path = next((scene / fmt).glob("sequence.usd*"))
        assert usdcheck.check(path) == {"": []}
        stage = Usd.Stage.Open(str(path))
        texture = UsdShade.Shader(stage.GetPrimAtPath("/sequence/Materials/left/diffuseTexture"))
        assert Path(texture.GetInput("file").Get().resolvedPath) == (scene / "skin@2x.png").resolve()
    # '@@@' no asset path holds: said, the material written without it
    (scene / "skin@@@.png").write_bytes(png_bytes(seed=6))
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", "map_Kd skin@@@.png"))
    said = export(load_mesh(scene / "tgt.obj"), scene / "three", "usda")
    assert len([s for s in said if "material textures" in s and "'@@@'" in s]) == 1, said
    stage = Usd.Stage.Open(str(scene / "three" / "sequence.usda"))
    assert not stage.GetPrimAtPath("/sequence/Materials/left/diffuseTexture").IsValid()


def test_one_image_file_named_by_several_materials_is_embedded_once(scene):
    """Three materials of the .mtl name one file (by two paths and a link): the GLB holds its bytes
    once, the three textures showing that image, and the size checked before the solve counts it once."""
    (scene / "maps").mkdir()
    os.symlink(scene / "skin.png", scene / "maps" / "linked.png")
    (scene / "grid mats.mtl").write_text("newmtl left\nmap_Kd skin.png\nnewmtl right\nmap_Kd maps/../skin.png\n"
                                         "newmtl trim\nmap_Kd maps/linked.png\n")
    tgt = load_mesh(scene / "tgt.obj")
    assert export(tgt, scene / "out") == []
    path = scene / "out" / "sequence.glb"
    validated(path)
    doc, _ = glb_parts(path)
    assert len(doc["images"]) == 1 and image_bytes(path, doc, 0) == (scene / "skin.png").read_bytes()
    assert [doc["textures"][m["pbrMetallicRoughness"]["baseColorTexture"]["index"]]["source"]
            for m in doc["materials"]] == [0, 0, 0]
    assert_checked_size_holds_the_image(path, tgt, scene / "skin.png")


def test_a_gltf_materials_nan_is_left_out_not_a_failed_export(tmp_path):
    """Python's JSON reads NaN and Infinity (some tools write them), which a GLB's JSON cannot hold:
    the member holding one (a material's extras, a sampler) is left out, said, and the GLB written."""
    gltf_target(tmp_path / "t.glb", [png_bytes(seed=1), png_bytes(4, 2, seed=2)])
    data = (tmp_path / "t.glb").read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    doc["materials"][0]["extras"] = {"weight": float("nan")}
    doc["samplers"][0]["wrapS"] = float("inf")
    text = json.dumps(doc).encode()
    assert b"NaN" in text and b"Infinity" in text
    text += b" " * (-len(text) % 4)
    rest = data[20 + n:]
    (tmp_path / "t.glb").write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + len(rest))
                                     + struct.pack("<I4s", len(text), b"JSON") + text + rest)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tgt = load_mesh(tmp_path / "t.glb")
    said = export(tgt, tmp_path / "out")
    assert len(said) == 1 and "the extras of material 'metal' (it holds NaN or infinity" in said[0] \
        and "the sampler of the baseColorTexture of material 'skin'" in said[0], said
    path = tmp_path / "out" / "sequence.glb"
    validated(path, ("MESH_PRIMITIVE_GENERATED_TANGENT_SPACE",))
    out, _ = glb_parts(path)
    metal = next(m for m in out["materials"] if m["name"] == "metal")
    assert "extras" not in metal and metal["extensions"] == doc["materials"][0]["extensions"]
    assert "samplers" not in out


def test_a_map_kd_names_its_file_as_the_line_has_it(scene):
    """Options skipped, the rest of the line is the file's name with its spaces as they are (two
    in a row, a tab), not its words joined by one space."""
    (scene / "skin  two\tthree.png").write_bytes(png_bytes(seed=4))
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", "map_Kd -s 1 1 1 -clamp on skin  two\tthree.png  "))
    tgt = load_mesh(scene / "tgt.obj")
    said = [s for s in export(tgt, scene / "out") if "material textures" in s]
    assert said == []
    path = scene / "out" / "sequence.glb"
    doc, _ = glb_parts(path)
    assert image_bytes(path, doc, 0) == (scene / "skin  two\tthree.png").read_bytes()


@pytest.mark.parametrize("fmt", ["glb", "usda"])
def test_a_material_library_not_found_is_said_by_the_glb_and_usd_exports(scene, fmt):
    """The OBJ's mtllib names a file that is not there: the looks it would give are not in the
    file, which says so (as the OBJ export does), and the materials are written by name."""
    (scene / "grid mats.mtl").unlink()
    tgt = load_mesh(scene / "tgt.obj")
    said = export(tgt, scene / "out", fmt)
    assert len(said) == 1 and "material looks are not exported ('grid mats.mtl' named by its mtllib are not " \
        "found beside it" in said[0], said


def test_a_png_with_bytes_after_its_end_chunk_is_embedded(scene):
    """Bytes after a PNG's end chunk (some tools append metadata) are not damage: glTF readers
    (the Khronos validator) take the image, so it is embedded, byte for byte the file's."""
    (scene / "skin.png").write_bytes(png_bytes(8, 8, seed=3) + b"appended by some tool")
    tgt = load_mesh(scene / "tgt.obj")
    assert not [s for s in export(tgt, scene / "out") if "material textures" in s]
    path = scene / "out" / "sequence.glb"
    validated(path)
    doc, _ = glb_parts(path)
    assert image_bytes(path, doc, 0) == (scene / "skin.png").read_bytes()
