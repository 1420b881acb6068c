"""A GLB target's images are held in its buffer, and USD references image files: its base colour
images are written beside the USD layer (each once, atomically, named after the layer and a digest
of the bytes, never after a string of the file) and the UsdUVTexture references them, so usdview and
other clients show the texture.  Before, they were left out with a warning (export glb)."""

from __future__ import annotations

import hashlib
import json
import os
import struct
import warnings

import numpy as np
import pytest

pytest.importorskip("pxr")

from dtviewer.cli import main  # noqa: E402
from dtviewer.core.meshio import load_mesh  # noqa: E402
from test_export_uv import png_bytes  # noqa: E402
from test_gltf_looks import export, gltf_target  # noqa: E402


def held_name(layer: str, data: bytes) -> str:
    return f"{layer}.texture-{hashlib.blake2b(data, digest_size=16).hexdigest()}.png"


def rewrite_json(path, change) -> None:
    """The GLB ``path`` with its JSON changed by ``change(doc)``, its binary chunk as it was."""
    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    change(doc)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    rest = data[20 + n:]
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(js) + len(rest)) + struct.pack("<I4s", len(js), b"JSON")
                     + js + rest)


@pytest.fixture()
def target(tmp_path):
    images = [png_bytes(seed=21), png_bytes(4, 2, seed=22)]
    gltf_target(tmp_path / "t.glb", images)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mesh(tmp_path / "t.glb"), images


@pytest.mark.parametrize("fmt", ["usda", "usd"])
def test_the_base_colour_image_is_written_beside_the_layer_and_referenced(tmp_path, target, fmt):
    from pxr import Usd, UsdShade

    import usdcheck

    tgt, images = target
    said = export(tgt, tmp_path / "out", fmt)
    layer = "sequence.usda" if fmt == "usda" else "sequence.usdc"
    name = held_name(layer, images[0])
    assert sorted(os.listdir(tmp_path / "out")) == sorted([layer, name])
    assert (tmp_path / "out" / name).read_bytes() == images[0]
    # what USD's material does not show is said; the base colour image is not among it
    assert not [s for s in said if "held in" in s or "'skin'" in s and "baseColorTexture" in s]
    assert [s.split(" are not exported")[0].rsplit(": ", 1)[1] for s in said] == \
        ["material textures other than the base colour's", "material properties"]
    stage = Usd.Stage.Open(str(tmp_path / "out" / layer))
    texture = UsdShade.Shader(stage.GetPrimAtPath("/sequence/Materials/skin/diffuseTexture"))
    asset = texture.GetInput("file").Get()
    assert asset.path == "./" + name
    assert os.path.samefile(asset.resolvedPath, tmp_path / "out" / name)
    assert usdcheck.check(tmp_path / "out" / layer) == {"": []}


def test_the_transfer_lists_it_in_its_manifest_and_nothing_from_the_file_names_it(tmp_path):
    """An image entry named like a path (glTF's image ``name``) says nothing about where the file
    goes: the folder holds the layer, the image by its digest and the manifest, whose ``files`` list
    both."""
    images = [png_bytes(seed=31), png_bytes(4, 2, seed=32)]
    gltf_target(tmp_path / "t.glb", images)

    def names(doc):
        doc["images"][0]["name"] = "../../escape.png"
    rewrite_json(tmp_path / "t.glb", names)
    poses = tmp_path / "poses"
    poses.mkdir()
    (poses / "p1.glb").write_bytes((tmp_path / "t.glb").read_bytes())
    out = tmp_path / "out"
    assert main(["transfer", "--source", str(tmp_path / "t.glb"), "--target", str(tmp_path / "t.glb"),
                 "--poses", str(poses), "-o", str(out), "--format", "usda", "-q"]) == 0
    name = held_name("sequence.usda", images[0])
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["files"]) == sorted(["sequence.usda", name]) and (out / name).read_bytes() == images[0]
    assert sorted(os.listdir(out)) == sorted(["sequence.usda", name, "manifest.json"])
    assert sorted(os.listdir(tmp_path)) == ["out", "poses", "t.glb"]


def test_write_usd_sequence_writes_it_beside_the_file(tmp_path, target):
    from dtviewer.core.transfer_export import target_surface
    from dtviewer.core.usd import write_usd_sequence  # noqa: F401 (the public writer)
    from dtviewer.core.progress import run
    from dtviewer.core.usd import usd_sequence_iter

    tgt, images = target
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        surface = target_surface(tgt, None, "usda")
    path = tmp_path / "shot" / "walk.usda"
    path.parent.mkdir()
    V = np.stack([tgt.vertices, tgt.vertices + 0.5])
    run(usd_sequence_iter(path, tgt.faces, V, ["a", "b"], surface=surface))
    assert sorted(os.listdir(path.parent)) == sorted(["walk.usda", held_name("walk.usda", images[0])])
