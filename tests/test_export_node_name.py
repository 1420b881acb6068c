"""The GLB node (the object Blender and engines show) is named after the target, not
``sequence``: the target file's stem, made a plain node name (valid text, no control or format
characters, at most 80 characters).  It names nothing on disk.  Failed before the change."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder, write_rig_scene


def glb_doc(path) -> dict:
    data = Path(path).read_bytes()
    (n,) = struct.unpack("<I", data[12:16])
    return json.loads(data[20:20 + n])


@pytest.fixture
def scene(tmp_path):
    V, F = write_rig_scene(tmp_path, "src.obj", "shapes")
    return tmp_path, V, F


def _transfer(root: Path, target: Path, out: Path, *extra: str) -> None:
    assert main(["transfer", "--source", str(root / "src.obj"), "--target", str(target), "--poses",
                 str(root / "poses.npz"), "-o", str(out), "-q", *extra]) == 0


@pytest.mark.parametrize("stem, node", [
    ("Camel Ref", "Camel Ref"),
    ("héros-01", "héros-01"),
    ("line\nbreak\ttab", "line_break_tab"),
    ("\u202egnp.exe", "_gnp.exe"),            # a right-to-left override: a format character
    ("x" * 100, None),                         # cut, with the hash of the name
])
def test_the_glb_node_is_named_after_the_target_in_plain_and_rig_mode(scene, stem, node):
    from test_export import issues, validate

    root, V, F = scene
    try:
        target = root / f"{stem}.obj"
        write_obj(target, V, F)
    except (OSError, UnicodeError):
        pytest.skip("this filesystem does not take that file name")
    _transfer(root, target, root / "plain", "--format", "glb")
    _transfer(root, target, root / "rig", "--format", "obj", "--target-basis", str(root / "shapes"))
    docs = [glb_doc(root / "plain" / "sequence.glb"), glb_doc(root / "rig" / "animation.glb")]
    names = [d["nodes"][0]["name"] for d in docs]
    if node is None:
        import hashlib

        assert names[0] == "x" * 71 + "-" + hashlib.sha256(stem.encode()).hexdigest()[:8]
    else:
        assert names[0] == node
    assert names[1] == names[0]
    assert [d["meshes"][0]["name"] for d in docs] == ["sequence", "animation"]    # the mesh as before
    # the name is data only: the files are those of every export
    assert sorted(os.listdir(root / "plain")) == ["manifest.json", "sequence.glb"]
    for p, r in validate([root / "plain" / "sequence.glb"]).items():
        assert r["issues"]["numErrors"] == 0, issues(r)


def test_a_glb_written_without_a_name_keeps_its_file_stem(tmp_path):
    from dtviewer.core.export import write_glb_blendshapes, write_glb_sequence

    V, F = cylinder(8, 6)
    frames = np.stack([bend_twist(V, 0.2, 0.1), bend_twist(V, 0.4, 0.2)])
    write_glb_sequence(tmp_path / "walk.glb", V, F, frames, ["a", "b"])
    assert glb_doc(tmp_path / "walk.glb")["nodes"][0]["name"] == "walk"
    write_glb_sequence(tmp_path / "named.glb", V, F, frames, ["a", "b"], name="Horse")
    assert glb_doc(tmp_path / "named.glb")["nodes"][0]["name"] == "Horse"
    write_glb_blendshapes(tmp_path / "rig.glb", V, F, frames - V, np.eye(2), ["a", "b"], ["s", "t"], name=" \n ")
    assert glb_doc(tmp_path / "rig.glb")["nodes"][0]["name"] == "rig"      # nothing left: the stem
