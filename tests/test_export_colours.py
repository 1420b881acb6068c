"""A target's vertex colours reach the exports that hold them: PLY red green blue (alpha), glTF
COLOR_0, USD primvars:displayColor (and displayOpacity), npz, OBJ's 'v x y z r g b' for a target
that had it; what cannot be carried is one warning line.  Every output is read back with code of
this file (PLY and GLB bytes), pxr, trimesh and the Khronos validator, and compared exactly."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh, write_obj
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer
from dtviewer.core.transfer_export import export_transfer_iter
from test_export_attributes import triangles
from test_export_uv import NX, NY, glb_parts, grid_vertices


def rgba_bytes():
    k = np.arange(NX * NY)
    return np.stack([(k * 37) % 256, (k * 91 + 5) % 256, (255 - k * 13) % 256, (k * 7 + 100) % 256],
                    axis=1).astype(np.uint8)


def write_ply_colours(path, V, F, C, kind="uchar"):
    names = ["red", "green", "blue", "alpha"][:C.shape[1]]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(V)}",
              *[f"property float {p}" for p in "xyz"], *[f"property {kind} {c}" for c in names],
              f"element face {len(F)}", "property list uchar int vertex_indices", "end_header"]
    rec = np.zeros(len(V), [("x", "<f4", (3,)), ("c", "u1" if kind == "uchar" else "<f4", (C.shape[1],))])
    rec["x"], rec["c"] = V, C
    face = np.zeros(len(F), [("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, F
    path.write_bytes(("\n".join(header) + "\n").encode() + rec.tobytes() + face.tobytes())


def export(tmp_path, target, fmt, out):
    tgt = load_mesh(target)
    src = tmp_path / "src.obj"
    write_obj(src, grid_vertices(), tgt.faces)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_transfer_iter(tmp_path / out, tgt, grid_vertices(bend=0.4)[None], ["bend"],
                                 transfer=Transfer(tgt, None, source=load_mesh(src)), fmt=fmt, force=True))
    return [str(w.message) for w in caught if "not exported" in str(w.message)]


def ply_vertices(path):
    """The vertex records of a binary PLY, as this test reads them: ``(property names, records)``."""
    data = path.read_bytes()
    head, body = data.split(b"end_header\n", 1)
    lines = head.decode().splitlines()
    n = int(next(line for line in lines if line.startswith("element vertex")).split()[2])
    props = []
    for line in lines:
        w = line.split()
        if w[:1] == ["property"] and w[1] != "list":
            props.append((w[2], {"float": "<f4", "uchar": "u1"}[w[1]]))
        if w[:2] == ["element", "face"]:
            break
    return [p for p, _ in props], np.frombuffer(body, np.dtype(props), n)


def test_ply_rgba_bytes_reach_ply_glb_usd_and_npz_exactly(tmp_path):
    pytest.importorskip("pxr")
    import trimesh
    from pxr import Usd, UsdGeom

    import usdcheck
    from test_export import validate

    V, F = grid_vertices((2.0, 1.0)), triangles()
    C = rgba_bytes()
    write_ply_colours(tmp_path / "tgt.ply", V, F, C)
    for fmt in ("ply", "glb", "usd", "npz"):
        assert export(tmp_path, tmp_path / "tgt.ply", fmt, fmt) == []
    names, rec = ply_vertices(tmp_path / "ply" / "bend.ply")
    assert names == ["x", "y", "z", "red", "green", "blue", "alpha"]
    got = np.stack([rec[c] for c in names[3:]], axis=1)
    assert got.dtype == np.uint8
    np.testing.assert_array_equal(got, C)                                   # the same bytes
    glb = tmp_path / "glb" / "sequence.glb"
    assert validate([glb])[glb]["issues"]["numErrors"] == 0
    doc, acc = glb_parts(glb)
    np.testing.assert_array_equal(acc(doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]),
                                  (C / 255.0).astype(np.float32))
    scene = trimesh.load(glb, process=False, maintain_order=True)
    mesh = next(iter(scene.geometry.values())) if isinstance(scene, trimesh.Scene) else scene
    np.testing.assert_array_equal(np.asarray(mesh.visual.vertex_colors), C)  # trimesh's own reading
    path = tmp_path / "usd" / "sequence.usdc"
    report = usdcheck.check(path)
    assert report and all(errors == [] for errors in report.values())
    stage = Usd.Stage.Open(str(path))
    prim = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh"))
    color, opacity = prim.GetDisplayColorPrimvar(), prim.GetDisplayOpacityPrimvar()
    assert color.GetInterpolation() == UsdGeom.Tokens.vertex and opacity.GetInterpolation() == UsdGeom.Tokens.vertex
    np.testing.assert_array_equal(np.array(color.Get(), np.float32), (C[:, :3] / 255.0).astype(np.float32))
    np.testing.assert_array_equal(np.array(opacity.Get(), np.float32), (C[:, 3] / 255.0).astype(np.float32))
    with np.load(tmp_path / "npz" / "sequence.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["colours"], C / 255.0)
    import json

    manifest = json.loads((tmp_path / "ply" / "manifest.json").read_text())
    assert manifest["surface"] == {"vertex_colours": "rgba"}


def test_a_ply_targets_colours_are_one_warning_in_obj(tmp_path):
    V, F = grid_vertices(), triangles()
    write_ply_colours(tmp_path / "tgt.ply", V, F, rgba_bytes()[:, :3])
    assert export(tmp_path, tmp_path / "tgt.ply", "obj", "obj") == [
        f"{tmp_path / 'tgt.ply'}: vertex colours are not exported (OBJ has no standard vertex colours (its "
        "'v x y z r g b' extension is written for a target that has it); export ply, glb, usd or npz to keep them)"]
    assert all(len(line.split()) == 4 for line in (tmp_path / "obj" / "bend.obj").read_text().splitlines()
               if line.startswith("v "))


def obj_with_colours(path, V, F, C):
    lines = ["v %.17g %.17g %.17g %.17g %.17g %.17g" % (*v, *c) for v, c in zip(V, C)]
    lines += ["f " + " ".join(str(v + 1) for v in f) for f in F]
    path.write_text("\n".join(lines) + "\n")


def test_obj_colours_back_as_they_were_and_outside_0_1_the_glb_says_so(tmp_path):
    """OBJ's r g b written again after x y z (float32, read back exactly), float PLY properties; 0..255
    values (some writers) do not fit glTF's COLOR_0: the GLB says so and has none."""
    V, F = grid_vertices(), triangles()
    k = np.arange(len(V))
    C = np.stack([k / len(V), 1 - k / len(V), (k % 3) / 3], axis=1)
    obj_with_colours(tmp_path / "tgt.obj", V, F, C)
    assert export(tmp_path, tmp_path / "tgt.obj", "obj", "obj") == []
    rows = [line.split() for line in (tmp_path / "obj" / "bend.obj").read_text().splitlines() if line.startswith("v ")]
    np.testing.assert_array_equal(np.array([[float(x) for x in r[4:7]] for r in rows], np.float32),
                                  C.astype(np.float32))
    np.testing.assert_array_equal(load_mesh(tmp_path / "obj" / "bend.obj").surface.colours.astype(np.float32),
                                  C.astype(np.float32))
    assert export(tmp_path, tmp_path / "tgt.obj", "ply", "ply") == []
    names, rec = ply_vertices(tmp_path / "ply" / "bend.ply")
    assert names[3:] == ["red", "green", "blue"] and rec["red"].dtype == np.float32
    np.testing.assert_array_equal(np.stack([rec[c] for c in names[3:]], axis=1), C.astype(np.float32))
    obj_with_colours(tmp_path / "bytes.obj", V, F, np.round(C * 255))
    assert export(tmp_path, tmp_path / "bytes.obj", "glb", "glb") == [
        f"{tmp_path / 'bytes.obj'}: vertex colours are not exported (some are outside 0..1, which glTF's COLOR_0 "
        "holds; export ply, usd or npz to keep them)"]
    doc, _ = glb_parts(tmp_path / "glb" / "sequence.glb")
    assert "COLOR_0" not in doc["meshes"][0]["primitives"][0]["attributes"]


def test_obj_colours_on_some_vertices_only_are_one_warning(tmp_path):
    V, F = grid_vertices(), triangles()
    lines = ["v %.17g %.17g %.17g" % tuple(v) + (" 1 0 0" if i % 2 else "") for i, v in enumerate(V)]
    lines += ["f " + " ".join(str(v + 1) for v in f) for f in F]
    (tmp_path / "tgt.obj").write_text("\n".join(lines) + "\n")
    assert export(tmp_path, tmp_path / "tgt.obj", "ply", "ply") == [
        f"{tmp_path / 'tgt.obj'}: vertex colours are not exported ({len(V) - len(V) // 2} of its {len(V)} vertices "
        "have none (v x y z, not v x y z r g b); give every vertex its colour)"]
    names, _ = ply_vertices(tmp_path / "ply" / "bend.ply")
    assert names == ["x", "y", "z"]
