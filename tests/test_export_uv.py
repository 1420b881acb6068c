"""A target's texture coordinates and materials reach every export that can hold them.

The target is an OBJ of quads with per-corner texture coordinates (two UV islands whose seam splits
the middle column of vertices), three materials in runs (one used twice), an ``mtllib`` with a
space in its name, and ``f v/vt`` corners.  Every output is read back with code of this file (the
OBJ's lines, the GLB's JSON and buffer by ``struct``, USD by ``pxr``, the PLY's header and body,
the npz's arrays) and compared exactly (float32) with what the input file says.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh

NX, NY = 7, 4            # vertices along x and y; the seam is the column x == MID
MID = 3


def dtv(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dtviewer", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "PYTHONWARNINGS": "default"})


def grid_vertices(scale=(1.0, 1.0), bend=0.0):
    x, y = np.meshgrid(np.arange(NX, dtype=float), np.arange(NY, dtype=float), indexing="ij")
    V = np.stack([x.ravel() * scale[0] / (NX - 1), y.ravel() * scale[1] / (NY - 1), np.zeros(x.size)], axis=1)
    V[:, 2] = bend * (V[:, 0] - 0.5) ** 2 + 0.01 * np.sin(7 * V[:, 1] + V[:, 0])
    return V


def png_bytes(width=2, height=2, seed=0) -> bytes:
    """A small RGBA PNG (hand-made: zlib and struct), different for each ``seed``."""
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    rows = b"".join(b"\0" + bytes((seed * 37 + 11 * x + 53 * y + c) % 256 for x in range(width) for c in range(4))
                    for y in range(height))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def vid(i, j):
    return i * NY + j


def quads():
    return [(vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)) for i in range(NX - 1) for j in range(NY - 1)]


def corner_uv(i, j, left: bool):
    """A corner's texture coordinate: the left island (x <= MID) and the right one, apart."""
    return (0.1 + 0.05 * i + (0.0 if left else 0.2), 0.3 + 0.1 * j + 1.0 / 3.0 * (not left))


def write_scene(root: Path, *, seams=True, colours=False):
    root.mkdir(parents=True, exist_ok=True)
    V = grid_vertices((2.0, 1.0))
    vt, vt_index = [], {}

    def t(i, j, left):
        key = (i, j, left if seams else True)
        if key not in vt_index:
            vt_index[key] = len(vt) + 1
            vt.append(corner_uv(i, j, key[2]))
        return vt_index[key]

    lines = ["# a textured grid", "mtllib grid mats.mtl", "o grid"]
    for k, v in enumerate(V):
        lines.append("v %.17g %.17g %.17g" % tuple(v) + (" 0.5 0.25 1" if colours else ""))
    faces, materials = [], []
    for q, (a, b, c, d) in enumerate(quads()):
        i = a // NY
        left = i < MID
        mat = "left" if left else ("right" if q < len(quads()) - 3 else "trim")
        corners = [(v, t(v // NY, v % NY, left)) for v in (a, b, c, d)]
        faces.append((corners, mat))
    body = []
    current = None
    for corners, mat in faces:
        if mat != current:
            body.append(f"usemtl {mat}")
            current = mat
        body.append("f " + " ".join(f"{v + 1}/{ti}" for v, ti in corners))
    lines += ["vt %.17g %.17g" % uv for uv in vt] + body
    (root / "tgt.obj").write_text("\n".join(lines) + "\n")
    (root / "grid mats.mtl").write_text("newmtl left\nKd 1 0 0\nmap_Kd skin.png\nnewmtl right\nKd 0 1 0\n"
                                        "newmtl trim\nKd 0 0 1\n")
    (root / "skin.png").write_bytes(png_bytes())
    from dtviewer.core.meshio import write_obj
    F = load_mesh(root / "tgt.obj").faces
    write_obj(root / "src.obj", grid_vertices(), F)
    (root / "poses").mkdir(exist_ok=True)
    for k, b in enumerate((0.4, 0.9), start=1):
        write_obj(root / "poses" / f"bend-{k}.obj", grid_vertices(bend=b), F)
    # what the input file says each triangle corner is, triangulated as documented: quad (a, b, c, d)
    # gives (a, b, c), (c, d, a)
    uv = np.array(vt)
    tri_v, tri_uv, tri_mat = [], [], []
    for corners, mat in faces:
        (a, ta), (b, tb), (c, tc), (d, td) = corners
        tri_v += [(a, b, c), (c, d, a)]
        tri_uv += [[uv[ta - 1], uv[tb - 1], uv[tc - 1]], [uv[tc - 1], uv[td - 1], uv[ta - 1]]]
        tri_mat += [mat, mat]
    return {"faces": np.array(tri_v), "corner_uv": np.array(tri_uv), "materials": tri_mat, "vertices": V}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("uv")
    return root, write_scene(root)


def export(root: Path, fmt: str, out: str, *extra, target="tgt.obj"):
    res = dtv("transfer", "--source", root / "src.obj", "--target", root / target, "--poses", root / "poses",
              "-o", root / out, "--format", fmt, "--force", *extra)
    assert res.returncode == 0, res.stderr
    return res


def warning_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("dtviewer: warning:") and "not exported" in line]


def read_obj(path: Path):
    """``(v (n, 3), vt (k, 2), triangles' (v, vt) corners (m, 3, 2) 0-based, material of each face,
    mtllib names)``, as this test reads OBJ."""
    v, vt, corners, mats, libs = [], [], [], [], []
    current = None
    for line in path.read_text().splitlines():
        w = line.split()
        if not w:
            continue
        if w[0] == "v":
            v.append([float(x) for x in w[1:4]])
        elif w[0] == "vt":
            vt.append([float(x) for x in w[1:3]])
        elif w[0] == "usemtl":
            current = line.split(None, 1)[1]
        elif w[0] == "mtllib":
            libs.append(line.split(None, 1)[1])
        elif w[0] == "f":
            assert len(w) == 4
            corners.append([[int(p) - 1 for p in c.split("/")[:2]] for c in w[1:]])
            mats.append(current)
    return np.array(v), np.array(vt), np.array(corners), mats, libs


def test_obj_keeps_texture_coordinates_materials_and_mtllib(scene):
    root, want = scene
    res = export(root, "obj", "out obj")
    assert warning_lines(res.stderr) == []
    tgt = load_mesh(root / "tgt.obj")
    np.testing.assert_array_equal(tgt.faces, want["faces"])
    for pose in ("bend-1", "bend-2"):
        path = root / "out obj" / f"{pose}.obj"
        v, vt, corners, mats, libs = read_obj(path)
        # the shape as before: the mesh reader's faces, the vertex order kept
        back = load_mesh(path)
        np.testing.assert_array_equal(back.faces, tgt.faces)
        np.testing.assert_array_equal(corners[:, :, 0], want["faces"])
        np.testing.assert_array_equal(v, back.vertices)
        # every corner's texture coordinate is the input's, float32-exact
        np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32),
                                      want["corner_uv"].astype(np.float32))
        assert mats == want["materials"]
        # the material library: the original, by its path from the output folder (nothing copied)
        assert libs == ["../grid mats.mtl"]
        assert os.path.samefile(root / "out obj" / libs[0], root / "grid mats.mtl")
        text = path.read_text()
        assert text.count("usemtl ") == 3 and text.index("mtllib") < text.index("usemtl")
    assert sorted(p.name for p in (root / "out obj").iterdir()) == ["bend-1.obj", "bend-2.obj", "manifest.json"]
    manifest = json.loads((root / "out obj" / "manifest.json").read_text())
    assert manifest["surface"] == {"texture_coordinates": "per corner", "materials": ["left", "right", "trim"],
                                   "objects": ["grid"], "mtllib": ["../grid mats.mtl"]}


def test_obj_with_normals_writes_v_vt_vn(scene):
    root, want = scene
    export(root, "obj", "out_n", "--normals")
    path = root / "out_n" / "bend-1.obj"
    faces = [line.split()[1:] for line in path.read_text().splitlines() if line.startswith("f ")]
    parts = np.array([[[int(p) for p in c.split("/")] for c in f] for f in faces])
    np.testing.assert_array_equal(parts[:, :, 0] - 1, want["faces"])
    np.testing.assert_array_equal(parts[:, :, 2], parts[:, :, 0])     # the vertex's own normal
    v, vt, corners, mats, libs = read_obj(path)
    np.testing.assert_array_equal(vt[parts[:, :, 1] - 1].astype(np.float32), want["corner_uv"].astype(np.float32))
    back = load_mesh(path)
    np.testing.assert_array_equal(back.faces, want["faces"])


def glb_parts(path: Path):
    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    at = 20 + n
    blen = struct.unpack("<I", data[at:at + 4])[0]
    blob = data[at + 8:at + 8 + blen]

    def acc(i):
        a = doc["accessors"][i]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[a["type"]]
        dt = {5126: "<f4", 5125: "<u4", 5123: "<u2"}[a["componentType"]]
        out = np.zeros((a["count"], width), dt)
        if "bufferView" in a:
            view = doc["bufferViews"][a["bufferView"]]
            assert view.get("byteStride") in (None, np.dtype(dt).itemsize * width)
            out = np.frombuffer(blob, dt, a["count"] * width, view.get("byteOffset", 0)).reshape(-1, width)
        if "sparse" in a:
            s = a["sparse"]
            iv = doc["bufferViews"][s["indices"]["bufferView"]]
            idt = {5125: "<u4", 5123: "<u2"}[s["indices"]["componentType"]]
            idx = np.frombuffer(blob, idt, s["count"], iv.get("byteOffset", 0))
            vv = doc["bufferViews"][s["values"]["bufferView"]]
            out = out.copy()
            out[idx] = np.frombuffer(blob, dt, s["count"] * width, vv.get("byteOffset", 0)).reshape(-1, width)
        return out
    return doc, acc


def glb_indices(doc, acc):
    """The GLB's triangles: every primitive's (one per material), one after another (the scene's
    materials come in runs, so this is the target's face order)."""
    return np.concatenate([acc(p["indices"]).reshape(-1, 3).astype(np.int64) for p in doc["meshes"][0]["primitives"]])


def test_glb_splits_vertices_at_seams_and_keeps_the_target_order(scene):
    from test_export import validate

    root, want = scene
    res = export(root, "glb", "out_glb")
    assert warning_lines(res.stderr) == []          # a primitive per material (tests/test_gltf_materials.py)
    path = root / "out_glb" / "sequence.glb"
    report = validate([path])[path]
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]
    doc, acc = glb_parts(path)
    prim = doc["meshes"][0]["primitives"][0]
    P = acc(prim["attributes"]["POSITION"])
    T = acc(prim["attributes"]["TEXCOORD_0"])
    I = glb_indices(doc, acc)
    n = len(want["vertices"])
    seam = NY                                  # the middle column's vertices have two coordinates
    assert len(P) == len(T) == n + seam
    extras = doc["meshes"][0]["extras"]
    assert extras["targetVertices"] == n
    copies = np.array(extras["seamCopiesOf"])
    np.testing.assert_array_equal(np.sort(copies), [vid(MID, j) for j in range(NY)])
    source = np.concatenate([np.arange(n), copies])
    # the target's vertices first, in its order; a copy at the position of the vertex it copies
    tgt = load_mesh(root / "tgt.obj")
    np.testing.assert_array_equal(P, tgt.vertices[source].astype(np.float32))
    np.testing.assert_array_equal(source[I], want["faces"])           # the same triangles, corner by corner
    # glTF's texture origin is the top left: (u, 1 - v)
    expect = np.stack([want["corner_uv"][..., 0], 1.0 - want["corner_uv"][..., 1]], axis=-1).astype(np.float32)
    np.testing.assert_array_equal(T[I], expect)
    # each frame's morph target moves a copy as the vertex it copies
    for k, target in enumerate(prim["targets"]):
        D = acc(target["POSITION"])
        np.testing.assert_array_equal(D[n:], D[copies])
    manifest = json.loads((root / "out_glb" / "manifest.json").read_text())
    assert manifest["surface"] == {"texture_coordinates": "per corner", "materials": ["left", "right", "trim"],
                                   "glb_vertices": n + seam, "glb_seam_copies": seam}


def test_glb_frames_equal_the_obj_frames(scene):
    """The split GLB plays the same frames as the OBJ output, at every vertex and copy."""
    root, want = scene
    export(root, "glb", "out_glb2")
    export(root, "obj", "out_obj2")
    doc, acc = glb_parts(root / "out_glb2" / "sequence.glb")
    prim = doc["meshes"][0]["primitives"][0]
    P = acc(prim["attributes"]["POSITION"]).astype(np.float64)
    n = len(want["vertices"])
    source = np.concatenate([np.arange(n), doc["meshes"][0]["extras"]["seamCopiesOf"]])
    diag = np.linalg.norm(np.ptp(want["vertices"], axis=0))
    for k, target in enumerate(prim["targets"]):
        X = P + acc(target["POSITION"])
        obj = load_mesh(root / "out_obj2" / f"bend-{k + 1}.obj").vertices
        assert np.abs(X - obj[source]).max() <= 1e-6 * diag


def test_usd_has_face_varying_st_with_indices_and_material_subsets(scene):
    pxr = pytest.importorskip("pxr")  # noqa: F841
    from pxr import Usd, UsdGeom, UsdShade

    import usdcheck

    root, want = scene
    res = export(root, "usd", "out_usd")
    assert warning_lines(res.stderr) == []
    path = root / "out_usd" / "sequence.usdc"
    assert usdcheck.check(path) == {"": []}
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh"))
    F = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    np.testing.assert_array_equal(F, want["faces"])
    st = UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar("st")
    assert st.GetTypeName() == "texCoord2f[]"
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying
    values = np.array(st.Get(), np.float32)
    indices = np.array(st.GetIndices())
    assert len(indices) == 3 * len(F)
    np.testing.assert_array_equal(values[indices].reshape(-1, 3, 2), want["corner_uv"].astype(np.float32))
    np.testing.assert_array_equal(np.array(st.ComputeFlattened(), np.float32).reshape(-1, 3, 2),
                                  want["corner_uv"].astype(np.float32))
    subsets = UsdShade.MaterialBindingAPI(mesh.GetPrim()).GetMaterialBindSubsets()
    got = {s.GetPrim().GetName(): sorted(s.GetIndicesAttr().Get()) for s in subsets}
    mats = np.array(want["materials"])
    assert got == {m: list(np.flatnonzero(mats == m)) for m in ("left", "right", "trim")}
    for s in subsets:
        bound = UsdShade.MaterialBindingAPI(s.GetPrim()).ComputeBoundMaterial()[0]
        assert bound.GetPrim().GetName() == s.GetPrim().GetName()
        assert s.GetElementTypeAttr().Get() == UsdGeom.Tokens.face
        assert s.GetFamilyNameAttr().Get() == "materialBind"


def test_ply_refuses_seams_with_a_warning_and_keeps_per_vertex_uv(tmp_path):
    root = tmp_path / "plain"
    want = write_scene(root, seams=False)
    res = export(root, "ply", "out_ply")
    lines = warning_lines(res.stderr)
    assert len(lines) == 1 and "materials are not exported" in lines[0]
    data = (root / "out_ply" / "bend-1.ply").read_bytes()
    head, body = data.split(b"end_header\n", 1)
    props = [line.split()[-1] for line in head.decode().splitlines() if line.startswith("property float")]
    assert props == ["x", "y", "z", "u", "v"]
    n = len(want["vertices"])
    rec = np.frombuffer(body, "<f4", n * 5).reshape(n, 5)
    uv = np.zeros((n, 2), np.float32)
    uv[want["faces"].ravel()] = want["corner_uv"].reshape(-1, 2)
    np.testing.assert_array_equal(rec[:, 3:], uv)
    back = load_mesh(root / "out_ply" / "bend-1.ply")
    np.testing.assert_array_equal(back.faces, want["faces"])
    np.testing.assert_array_equal(back.vertices.astype(np.float32), rec[:, :3])
    # with seams: one coordinate per vertex cannot be; said, and the PLY is as without
    seamed = tmp_path / "seamed"
    write_scene(seamed)
    res = export(seamed, "ply", "out_ply")
    lines = warning_lines(res.stderr)
    assert len(lines) == 2
    assert lines[0].startswith(f"dtviewer: warning: {seamed / 'tgt.obj'}: texture coordinates are not exported "
                               "(they differ between the corners of a vertex at UV seams")
    head = (seamed / "out_ply" / "bend-1.ply").read_bytes().split(b"end_header")[0].decode()
    assert "property float u" not in head


def test_npz_holds_the_texture_coordinates_and_materials(scene):
    root, want = scene
    export(root, "npz", "out_npz")
    with np.load(root / "out_npz" / "sequence.npz", allow_pickle=False) as z:
        uv, uv_faces = z["uv"], z["uv_faces"]
        mats, face_mats = list(z["materials"]), z["face_materials"]
        np.testing.assert_array_equal(z["faces"], want["faces"])
    np.testing.assert_array_equal(uv[uv_faces], want["corner_uv"])         # float64, exact
    assert [mats[k] for k in face_mats] == want["materials"]


def test_obj_vertex_colours_reach_every_format_without_a_warning(tmp_path):
    """A target of OBJ 'v x y z r g b' with seams: every format carries the colours (OBJ as it had
    them, the GLB's copies at seams their vertex's), said by no warning; before, every format
    warned that no export writes them."""
    root = tmp_path / "col"
    write_scene(root, colours=True)
    for fmt in ("obj", "glb", "npz", "ply"):
        res = export(root, fmt, f"out_{fmt}")
        lines = [line for line in warning_lines(res.stderr) if ": vertex colours" in line]
        assert lines == []
    text = (root / "out_obj" / "bend-1.obj").read_text()
    v_lines = [line.split() for line in text.splitlines() if line.startswith("v ")]
    assert len(v_lines) == NX * NY and all(w[4:] == ["0.5", "0.25", "1"] for w in v_lines)
    doc, acc = glb_parts(root / "out_glb" / "sequence.glb")
    prim = doc["meshes"][0]["primitives"][0]
    C = acc(prim["attributes"]["COLOR_0"])
    assert len(C) == len(acc(prim["attributes"]["POSITION"])) > NX * NY       # the seam copies too
    np.testing.assert_array_equal(C, np.tile(np.float32([0.5, 0.25, 1.0]), (len(C), 1)))
    with np.load(root / "out_npz" / "sequence.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["colours"], np.tile([0.5, 0.25, 1.0], (NX * NY, 1)))
    head = (root / "out_ply" / "bend-1.ply").read_bytes().split(b"end_header", 1)[0].decode()
    assert "property float red\nproperty float green\nproperty float blue\n" in head


def test_a_target_without_attributes_writes_what_it_wrote(tmp_path):
    """No vt, no usemtl: the outputs are byte for byte those of a target written without them."""
    root = tmp_path / "plain"
    write_scene(root)
    from dtviewer.core.meshio import write_obj

    tgt = load_mesh(root / "tgt.obj")
    write_obj(root / "bare.obj", tgt.vertices, tgt.faces)
    res = export(root, "obj", "bare_out", target="bare.obj")
    assert warning_lines(res.stderr) == []
    text = (root / "bare_out" / "bend-1.obj").read_text()
    assert "vt " not in text and "usemtl" not in text and "mtllib" not in text
    assert "surface" not in json.loads((root / "bare_out" / "manifest.json").read_text())


def test_rig_mode_exports_carry_the_texture_coordinates(scene, tmp_path):
    """A rig-mode export: the meshes (obj) and the rig GLB carry them; the GLB's materials are said."""
    from dtviewer.core.progress import run
    from dtviewer.core.rig_export import export_rig_sequence
    from dtviewer.core.subspace import TargetBasis

    root, want = scene
    tgt = load_mesh(root / "tgt.obj")
    rng = np.random.default_rng(3)
    basis = rng.normal(scale=0.01, size=(2, tgt.n_vertices, 3))
    rig = TargetBasis(tgt.vertices, basis, ["a", "b"])
    W = np.array([[0.2, 0.5], [1.0, 0.0]])
    V = tgt.vertices[None] + np.einsum("fk,knc->fnc", W, basis)
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_rig_sequence(tmp_path / "rig", tgt.faces, rig, W, V, ["f1", "f2"], "obj",
                                target=str(root / "tgt.obj"), name="tgt", surface=tgt.surface))
    said = [str(w.message) for w in caught if "not exported" in str(w.message)]
    assert said == []                               # the GLB has a primitive per material
    v, vt, corners, mats, libs = read_obj(tmp_path / "rig" / "f1.obj")
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), want["corner_uv"].astype(np.float32))
    assert mats == want["materials"]
    doc, acc = glb_parts(tmp_path / "rig" / "animation.glb")
    prim = doc["meshes"][0]["primitives"][0]
    T = acc(prim["attributes"]["TEXCOORD_0"])
    I = glb_indices(doc, acc)
    expect = np.stack([want["corner_uv"][..., 0], 1.0 - want["corner_uv"][..., 1]], axis=-1).astype(np.float32)
    np.testing.assert_array_equal(T[I], expect)
    n = tgt.n_vertices
    copies = np.array(doc["meshes"][0]["extras"]["seamCopiesOf"])
    for target in prim["targets"]:
        D = acc(target["POSITION"])
        np.testing.assert_array_equal(D[n:], D[copies])
