"""The paths an export writes to the target's files name them from an output folder reached through
a symbolic link.

The OBJ frames' ``mtllib`` and a USD layer's texture paths are the target's files relative to the
output folder.  They were made from the folder's path as typed: with ``-o link/out`` and ``link`` a
link to ``real/deep/dir`` (a show's folder mounted by a link, as studios do), ``../../chars/t.mtl``
names ``real/deep/chars/t.mtl`` to the system, which resolves ``..`` after the link (Python's
``open``, Maya, Houdini: no such file), and only readers that shorten ``..`` first (Blender, USD
opened by the link's path) found it.  Now a relative path is written only when it names the file
both ways, else the file's absolute path; without links nothing changes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder
from test_batch_looks import png


def _names_it(folder: Path, ref: str, file: Path) -> bool:
    """``ref`` read from ``folder`` is ``file`` both ways: by the system, and with ``..`` shortened first."""
    physical = os.path.realpath(os.path.join(folder, ref))
    lexical = os.path.realpath(os.path.normpath(os.path.join(folder, ref)))
    return physical == lexical == os.path.realpath(file)


@pytest.fixture
def scene(tmp_path):
    chars = tmp_path / "chars"
    chars.mkdir()
    V, F = cylinder(10, 6)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(chars / "plain.obj", V * [1.2, 1.0, 1.2], F)
    text = (chars / "plain.obj").read_text()
    at = text.index("\nf ") + 1
    uv = "".join(f"vt {x:.6f} {y:.6f}\n" for x, y in (V[:, :2] - V[:, :2].min(0)) / np.ptp(V[:, :2], 0))
    faces = "".join(f"f {a}/{a} {b}/{b} {c}/{c}\n" for a, b, c in F + 1)
    (chars / "t.obj").write_text("mtllib t.mtl\n" + text[:at] + uv + "usemtl skin\n" + faces)
    (chars / "t.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd skin.png\n")
    (chars / "skin.png").write_bytes(png((200, 50, 50)))
    np.savez(tmp_path / "poses.npz", vertices=bend_twist(V, 0.1, 0.05)[None], names=np.array(["p1"]))
    (tmp_path / "real" / "deep" / "dir").mkdir(parents=True)
    (tmp_path / "link").symlink_to(tmp_path / "real" / "deep" / "dir")
    return tmp_path


def _transfer(d: Path, out: Path, fmt: str) -> None:
    assert main(["transfer", "--source", str(d / "src.obj"), "--target", str(d / "chars" / "t.obj"), "--poses",
                 str(d / "poses.npz"), "-o", str(out), "--format", fmt, "-q"]) == 0


def _mtllib(obj: Path) -> str:
    return [ln.split(" ", 1)[1] for ln in obj.read_text().splitlines() if ln.startswith("mtllib ")][0]


def test_obj_mtllib_through_a_linked_output_folder(scene):
    _transfer(scene, scene / "plain", "obj")
    assert _mtllib(scene / "plain" / "p1.obj") == "../chars/t.mtl"           # no link: as before
    out = scene / "link" / "out"
    _transfer(scene, out, "obj")
    ref = _mtllib(out / "p1.obj")
    assert ref == str(scene.resolve() / "chars" / "t.mtl") and _names_it(out, ref, scene / "chars" / "t.mtl")
    # a target reached through a link, the output not: the relative path names it both ways, kept
    (scene / "alias").symlink_to(scene / "chars")
    assert main(["transfer", "--source", str(scene / "src.obj"), "--target", str(scene / "alias" / "t.obj"),
                 "--poses", str(scene / "poses.npz"), "-o", str(scene / "x" / "y"), "-q"]) == 0
    assert _mtllib(scene / "x" / "y" / "p1.obj") == "../../alias/t.mtl"


def test_usd_texture_through_a_linked_output_folder(scene):
    pxr = pytest.importorskip("pxr")
    out = scene / "link" / "out"
    _transfer(scene, out, "usda")
    for layer in (out / "sequence.usda", scene / "real" / "deep" / "dir" / "out" / "sequence.usda"):
        stage = pxr.Usd.Stage.Open(str(layer))
        files = [p.GetAttribute("inputs:file").Get() for p in stage.Traverse() if p.GetAttribute("inputs:file")]
        assert [(f.path, f.resolvedPath) for f in files] == [(str(scene.resolve() / "chars" / "skin.png"),
                                                              str(scene.resolve() / "chars" / "skin.png"))]
