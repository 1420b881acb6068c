"""A target made from arrays with a ``path`` (``Mesh(V, F, path=...)``, not read by ``load_mesh``):
its export reads the attributes from that file, only when the file's vertices and triangles are the
mesh's; otherwise one warning line says what is not exported.  A target read by ``load_mesh`` never
has its file read again."""

from __future__ import annotations

import json
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from dtviewer.core.meshio import Mesh, load_mesh, write_obj
from dtviewer.core.progress import run
from dtviewer.core.rig_export import solve_rig_export_iter
from dtviewer.core.subspace import TargetBasis
from dtviewer.core.transfer import Transfer
from dtviewer.core.transfer_export import export_transfer_iter, target_surface
from test_export_uv import grid_vertices, read_obj, write_scene


@pytest.fixture
def scene(tmp_path):
    want = write_scene(tmp_path)
    return tmp_path, want


def export(root, target, out, fmt="obj", **kwargs):
    src = Mesh(load_mesh(root / "src.obj").vertices, target.faces, name="src")     # the target's triangles
    poses = np.stack([load_mesh(root / "poses" / "bend-1.obj").vertices])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_transfer_iter(root / out, target, poses, ["bend-1"], transfer=Transfer(target, None, source=src),
                                 fmt=fmt, force=True, **kwargs))
    return [str(w.message) for w in caught if "not exported" in str(w.message)]


def test_a_mesh_made_with_its_files_path_exports_what_load_mesh_exports(scene):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    made = Mesh(read.vertices.copy(), read.faces.copy(), name="tgt", path=root / "tgt.obj")
    assert made.surface is None and not made.surface_read
    assert export(root, read, "read") == []
    assert export(root, made, "made") == []
    # the same bytes, texture coordinates, materials and mtllib included
    assert (root / "made" / "bend-1.obj").read_bytes() == (root / "read" / "bend-1.obj").read_bytes()
    v, vt, corners, mats, libs = read_obj(root / "made" / "bend-1.obj")
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), want["corner_uv"].astype(np.float32))
    assert mats == want["materials"] and libs == ["../grid mats.mtl"]
    manifest = json.loads((root / "made" / "manifest.json").read_text())
    assert manifest["surface"] == {"texture_coordinates": "per corner", "materials": ["left", "right", "trim"],
                                   "objects": ["grid"], "mtllib": ["../grid mats.mtl"]}


def test_the_target_path_is_read_for_a_mesh_without_one(scene):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    bare = Mesh(read.vertices, read.faces, name="tgt")
    assert export(root, bare, "named", target_path=str(root / "tgt.obj")) == []
    v, vt, corners, mats, libs = read_obj(root / "named" / "bend-1.obj")
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), want["corner_uv"].astype(np.float32))
    assert mats == want["materials"]


@pytest.mark.parametrize("edit", ["triangles", "vertices"])
def test_a_mesh_that_is_not_its_files_exports_none_and_says_so_once(scene, edit):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    V, F = read.vertices.copy(), read.faces.copy()
    if edit == "triangles":
        F = F[::-1].copy()
    else:
        V[5] += [0.0, 0.0, 0.25]
    made = Mesh(V, F, name="tgt", path=root / "tgt.obj")
    said = export(root, made, "out")
    why = {"triangles": "its 36 triangles are not the mesh's",
           "vertices": "its vertices are not the mesh's (up to 0.25 apart)"}[edit]
    assert said == [f"{root / 'tgt.obj'}: texture coordinates and materials are not exported (the mesh given "
                    f"with this file is not the file's: {why}; it changed since, or the mesh was edited; load "
                    "the target from its file and export)"]
    text = (root / "out" / "bend-1.obj").read_text()
    assert "vt " not in text and "usemtl" not in text and "mtllib" not in text
    assert "surface" not in json.loads((root / "out" / "manifest.json").read_text())


def test_a_mesh_of_other_counts_gets_none_of_its_files(scene):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    keep = read.faces.max(axis=1) < read.n_vertices - 4           # the last column of vertices dropped
    made = Mesh(read.vertices[:-4], read.faces[keep], path=root / "tgt.obj")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert target_surface(made) is None
    assert [str(w.message) for w in caught] == [
        f"{root / 'tgt.obj'}: texture coordinates and materials are not exported (the mesh given with this file "
        "is not the file's: it has 28 vertices, the mesh 24; it changed since, or the mesh was edited; load the "
        "target from its file and export)"]


def test_a_file_without_attributes_or_no_file_says_nothing(scene):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    write_obj(root / "bare.obj", read.vertices, read.faces)
    for path in (root / "bare.obj", root / "nowhere.obj"):
        assert export(root, Mesh(read.vertices, read.faces, path=path), "out") == []
        assert "vt " not in (root / "out" / "bend-1.obj").read_text()


def test_a_file_that_cannot_be_read_now_is_said(scene):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    (root / "broken.obj").write_text("v 0 0 0\nf 1 2 3\n")       # an index past its vertices
    said = export(root, Mesh(read.vertices, read.faces, path=root / "broken.obj"), "out")
    assert len(said) == 1
    assert said[0].startswith(f"{root / 'broken.obj'}: its texture coordinates and materials, if it has any, are "
                              "not exported (the mesh was not read from the file, which cannot be read now: ")
    assert said[0].endswith("); load the target from its file and export")


def test_a_loaded_target_is_not_read_again(scene):
    """A target read by load_mesh from a file of none: its file given a vt per vertex since is not read."""
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    write_obj(root / "plain.obj", read.vertices, read.faces)
    plain = load_mesh(root / "plain.obj")
    assert plain.surface is None and plain.surface_read and plain.copy().surface_read
    text = "".join(f"v {' '.join(map(repr, v))}\n" for v in read.vertices.tolist())
    text += "".join(f"vt 0.5 {k / 100}\n" for k in range(read.n_vertices))
    text += "".join("f " + " ".join(f"{i + 1}/{i + 1}" for i in f) + "\n" for f in read.faces.tolist())
    (root / "plain.obj").write_text(text)
    assert load_mesh(root / "plain.obj").surface is not None          # the file has them now
    for target in (plain, plain.copy()):
        assert export(root, target, "out") == []
        assert "vt " not in (root / "out" / "bend-1.obj").read_text()


def test_a_rig_export_of_a_mesh_made_with_its_files_path_carries_them(scene):
    root, want = scene
    read = load_mesh(root / "tgt.obj")
    src = load_mesh(root / "src.obj")
    made = Mesh(read.vertices, read.faces, name="tgt", path=root / "tgt.obj")
    basis = np.random.default_rng(3).normal(scale=0.01, size=(2, read.n_vertices, 3))
    rig = TargetBasis(read.vertices, basis, ["a", "b"])
    poses = np.stack([grid_vertices(bend=0.4)])
    settings = SimpleNamespace(objective="edge", bounds=None, tikhonov=0.0)
    outs = {}
    for label, target in (("read", read), ("made", made)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run(solve_rig_export_iter(root / label, target, src, None, rig, settings, poses, [0], ["f1"], "obj",
                                      force=True, manifest={"source": "src.obj", "target": "tgt.obj"}))
        outs[label] = [str(w.message) for w in caught if "not exported" in str(w.message)]
    assert outs["made"] == outs["read"] == []        # the rig GLB has a primitive per material
    for name in ("f1.obj", "animation.glb"):
        assert (root / "made" / name).read_bytes() == (root / "read" / name).read_bytes()
    v, vt, corners, mats, libs = read_obj(root / "made" / "f1.obj")
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), want["corner_uv"].astype(np.float32))
