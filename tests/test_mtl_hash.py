"""``map_Kd skin.png # baked`` in a ``.mtl`` is ambiguous: MTL comments run from ``#`` to the end of
the line, and a file name may hold ``#``.  The name as written is used when that file exists, else
the part before the ``#`` when that one does; when both exist the name as written is used and one
warning line says so, when neither does the one warning line names both places.  Before, the name
was always taken whole, so a trailing comment lost the texture."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core.export import export_sequence
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from dtviewer.core.transfer_export import target_surface
from test_export_uv import glb_parts, png_bytes
from test_gltf_looks import MTL, image_bytes, scene  # noqa: F401 (scene: the fixture)


def export_all(target, out, fmt="glb"):
    """Export two frames as the transfer does (test_gltf_looks.export): ``(the lines saying
    something is not exported, the other lines naming a map_Kd)``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        surface = target_surface(target, None, fmt)
        V = np.stack([target.vertices, target.vertices + 0.125])
        run(export_sequence(out, V, target.faces, ["a", "b"], fmt, surface=surface, force=True))
    lines = [str(w.message) for w in caught]
    return ([s for s in lines if "not exported" in s],
            [s for s in lines if "not exported" not in s and "map_Kd" in s])


def with_line(scene, line: str):
    (scene / "grid mats.mtl").write_text(MTL.replace("map_Kd skin.png", line))


def test_a_trailing_comment_is_not_part_of_the_name(scene):
    with_line(scene, "map_Kd skin.png # baked in Substance")
    kept, said = export_all(load_mesh(scene / "tgt.obj"), scene / "out")
    assert [s for s in kept if "material textures" in s] == [] and said == []
    path = scene / "out" / "sequence.glb"
    doc, _ = glb_parts(path)
    assert image_bytes(path, doc, 0) == (scene / "skin.png").read_bytes()


def test_when_both_files_exist_the_name_as_written_is_shown_and_said(scene):
    (scene / "skin.png # v2").write_bytes(png_bytes(seed=11))
    assert (scene / "skin.png").read_bytes() != (scene / "skin.png # v2").read_bytes()
    with_line(scene, "map_Kd skin.png # v2")
    tgt = load_mesh(scene / "tgt.obj")
    kept, said = export_all(tgt, scene / "out")
    assert said == [f"{scene / 'tgt.obj'}: the texture of material 'left' (map_Kd in grid mats.mtl) names "
                    "'skin.png # v2', and both that file and 'skin.png' (the name before its '#', which the MTL "
                    "format makes a comment) are beside grid mats.mtl: 'skin.png # v2', the name as written, is "
                    "shown; rename one of them, or remove the comment, to say which"]
    path = scene / "out" / "sequence.glb"
    doc, _ = glb_parts(path)
    assert image_bytes(path, doc, 0) == (scene / "skin.png # v2").read_bytes()


def test_when_neither_exists_the_warning_names_both_places(scene):
    with_line(scene, "map_Kd gone.png # old")
    kept, _ = export_all(load_mesh(scene / "tgt.obj"), scene / "out")
    textures = [s for s in kept if "material textures" in s]
    assert textures == [f"{scene / 'tgt.obj'}: material textures are not exported ('gone.png # old' of material "
                        f"'left' (map_Kd in grid mats.mtl) is found neither at {scene / 'gone.png # old'} nor at "
                        f"{scene / 'gone.png'} (the name before its '#', which the MTL format makes a comment); the "
                        "materials showing it are written without it)"]
    doc, _ = glb_parts(scene / "out" / "sequence.glb")
    assert "images" not in doc and doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"][:3] == [0.25, 0.5, 0.75]


def test_a_name_holding_a_hash_whose_file_exists_is_taken_whole_without_a_word(scene):
    (scene / "skin#2.png").write_bytes(png_bytes(seed=12))
    with_line(scene, "map_Kd skin#2.png")
    kept, said = export_all(load_mesh(scene / "tgt.obj"), scene / "out")
    assert [s for s in kept if "material textures" in s] == [] and said == []
    path = scene / "out" / "sequence.glb"
    doc, _ = glb_parts(path)
    assert image_bytes(path, doc, 0) == (scene / "skin#2.png").read_bytes()


def test_usd_references_the_file_the_comment_leaves(scene):
    pytest.importorskip("pxr")
    from pathlib import Path

    from pxr import Usd, UsdShade

    with_line(scene, "map_Kd skin.png # baked")
    kept, said = export_all(load_mesh(scene / "tgt.obj"), scene / "out", "usda")
    assert [s for s in kept if "material textures" in s] == [] and said == []
    stage = Usd.Stage.Open(str(scene / "out" / "sequence.usda"))
    texture = UsdShade.Shader(stage.GetPrimAtPath("/sequence/Materials/left/diffuseTexture"))
    assert Path(texture.GetInput("file").Get().resolvedPath) == (scene / "skin.png").resolve()
