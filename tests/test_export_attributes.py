"""The target's attributes read from PLY and glTF files, the ones no export carries (warned once
each), and a target file that no longer matches the mesh read from it."""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh, write_obj
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer
from dtviewer.core.transfer_export import export_transfer_iter
from test_export_uv import NX, NY, glb_indices, glb_parts, grid_vertices, quads, read_obj


def triangles():
    return np.array([t for a, b, c, d in quads() for t in ((a, b, c), (c, d, a))])


def per_vertex_uv():
    V = grid_vertices()
    return np.stack([0.05 + 0.9 * V[:, 0], 0.1 + 0.7 * V[:, 1] ** 2], axis=1)


def export(tmp_path, target_path, fmt, out):
    """The grid bent by 0.5 transferred onto the target file ``target_path`` and exported as ``fmt``
    into ``tmp_path / out`` (frame ``bend``); returns the "not exported" warnings."""
    return export_mesh(tmp_path, load_mesh(target_path), fmt, out, "bend", 0.5, force=True,
                       target_path=str(target_path))


def export_mesh(tmp_path, tgt, fmt="obj", out="out", name="b", bend=0.3, **options) -> list[str]:
    """The grid bent by ``bend`` transferred onto the loaded target ``tgt`` and exported as ``fmt``
    into ``tmp_path / out`` (one frame, ``name``); returns the "not exported" warnings."""
    src_path = tmp_path / "src.obj"
    write_obj(src_path, grid_vertices(), tgt.faces)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_transfer_iter(tmp_path / out, tgt, grid_vertices(bend=bend)[None], [name],
                                 transfer=Transfer(tgt, None, source=load_mesh(src_path)), fmt=fmt, **options))
    return [str(w.message) for w in caught if "not exported" in str(w.message)]


def write_glb(path: Path, meshes, translations=None, extra_attributes=()) -> None:
    """A GLB of one node per ``(V, F, uv)`` of ``meshes`` (TEXCOORD_0 as given; each of
    ``extra_attributes``, e.g. COLOR_0, as ones), each node at its translation (none: the origin)."""
    blob = b""
    views, accessors, gl_meshes = [], [], []

    def add(arr, type_, comp):
        nonlocal blob
        raw = np.ascontiguousarray(arr).tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(raw)})
        accessors.append({"bufferView": len(views) - 1, "componentType": comp, "count": len(arr), "type": type_})
        blob += raw + b"\0" * (-len(raw) % 4)
        return len(accessors) - 1

    for V, F, uv in meshes:
        pos = add(V.astype("<f4"), "VEC3", 5126)
        accessors[pos]["min"] = V.astype(np.float32).min(axis=0).tolist()
        accessors[pos]["max"] = V.astype(np.float32).max(axis=0).tolist()
        attrs = {"POSITION": pos, "TEXCOORD_0": add(uv.astype("<f4"), "VEC2", 5126)}
        for name in extra_attributes:
            attrs[name] = add(np.ones((len(V), 4), "<f4"), "VEC4", 5126)
        gl_meshes.append({"primitives": [{"attributes": attrs, "indices": add(F.astype("<u4").ravel(), "SCALAR",
                                                                             5125)}]})
    nodes = [{"mesh": k} if translations is None else {"mesh": k, "translation": list(translations[k])}
             for k in range(len(meshes))]
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": list(range(len(nodes)))}], "nodes": nodes,
           "meshes": gl_meshes, "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": len(blob)}]}
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + 8 + len(blob))
                     + struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(blob), b"BIN\0") + blob)


def write_glb_target(path: Path, V, F, uv_gltf, extra_attributes=()) -> None:
    """A GLB of one mesh node ``V, F`` with TEXCOORD_0 ``uv_gltf`` (see :func:`write_glb`)."""
    write_glb(path, [(V, F, uv_gltf)], extra_attributes=extra_attributes)


def test_gltf_targets_texcoord_reaches_obj_and_glb_exactly(tmp_path):
    from test_export import validate

    V, F = grid_vertices((2.0, 1.0)), triangles()
    t = per_vertex_uv().astype(np.float32)                   # glTF's TEXCOORD_0 as stored
    write_glb_target(tmp_path / "tgt.glb", V, F, t)
    assert export(tmp_path, tmp_path / "tgt.glb", "obj", "obj") == []
    v, vt, corners, mats, libs = read_obj(tmp_path / "obj" / "bend.obj")
    np.testing.assert_array_equal(corners[:, :, 0], F)
    flipped = np.stack([t[:, 0].astype(np.float64), 1.0 - t[:, 1].astype(np.float64)], axis=1)
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), flipped[F].astype(np.float32))
    assert export(tmp_path, tmp_path / "tgt.glb", "glb", "glb") == []
    path = tmp_path / "glb" / "sequence.glb"
    assert validate([path])[path]["issues"]["numErrors"] == 0
    doc, acc = glb_parts(path)
    prim = doc["meshes"][0]["primitives"][0]
    T = acc(prim["attributes"]["TEXCOORD_0"])
    assert len(T) == NX * NY                                 # one coordinate per vertex: no copy
    np.testing.assert_array_equal(T, t)                      # the file's own float32, back exactly
    np.testing.assert_array_equal(acc(prim["indices"]).reshape(-1, 3), F)
    assert "seamCopiesOf" not in doc["meshes"][0]["extras"]


def test_gltf_targets_colours_reach_glb_ply_and_npz_and_obj_says_so(tmp_path):
    V, F = grid_vertices(), triangles()
    write_glb_target(tmp_path / "tgt.glb", V, F, per_vertex_uv(), extra_attributes=("COLOR_0",))
    assert export(tmp_path, tmp_path / "tgt.glb", "obj", "obj") == [
        f"{tmp_path / 'tgt.glb'}: vertex colours are not exported (OBJ has no standard vertex colours (its "
        "'v x y z r g b' extension is written for a target that has it); export ply, glb, usd or npz to keep them)"]
    assert export(tmp_path, tmp_path / "tgt.glb", "glb", "glb") == []
    doc, acc = glb_parts(tmp_path / "glb" / "sequence.glb")
    np.testing.assert_array_equal(acc(doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]),
                                  np.ones((len(V), 4), np.float32))


def write_ply_target(path: Path, V, F, uv, names=("u", "v"), binary=True):
    props = ["x", "y", "z", *names]
    header = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0", f"element vertex {len(V)}",
              *[f"property float {p}" for p in props], f"element face {len(F)}",
              "property list uchar int vertex_indices", "end_header"]
    rows = np.concatenate([V, uv], axis=1).astype(np.float32)
    if binary:
        face = np.zeros(len(F), [("n", "u1"), ("i", "<i4", (3,))])
        face["n"], face["i"] = 3, F
        path.write_bytes(("\n".join(header) + "\n").encode() + rows.astype("<f4").tobytes() + face.tobytes())
    else:
        body = ["%.9g %.9g %.9g %.9g %.9g" % tuple(r) for r in rows] + ["3 %d %d %d" % tuple(f) for f in F]
        path.write_text("\n".join(header + body) + "\n")


@pytest.mark.parametrize("names,binary", [(("u", "v"), True), (("s", "t"), False), (("texture_u", "texture_v"), True)])
def test_ply_targets_uv_reaches_ply_obj_and_usd(tmp_path, names, binary):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    V, F = grid_vertices((2.0, 1.0)), triangles()
    uv = per_vertex_uv()
    write_ply_target(tmp_path / "tgt.ply", V, F, uv, names, binary)
    uv32 = uv.astype(np.float32)
    assert export(tmp_path, tmp_path / "tgt.ply", "ply", "ply") == []
    head, body = (tmp_path / "ply" / "bend.ply").read_bytes().split(b"end_header\n", 1)
    assert head.decode().splitlines()[3:8] == [f"property float {p}" for p in "x y z u v".split()]
    np.testing.assert_array_equal(np.frombuffer(body, "<f4", len(V) * 5).reshape(-1, 5)[:, 3:], uv32)
    export(tmp_path, tmp_path / "tgt.ply", "obj", "obj")
    v, vt, corners, mats, libs = read_obj(tmp_path / "obj" / "bend.obj")
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), uv32[F])
    export(tmp_path, tmp_path / "tgt.ply", "usda", "usd")
    stage = Usd.Stage.Open(str(tmp_path / "usd" / "sequence.usda"))
    st = UsdGeom.PrimvarsAPI(stage.GetDefaultPrim().GetChild("Mesh")).GetPrimvar("st")
    assert st.GetInterpolation() == UsdGeom.Tokens.vertex and not st.IsIndexed()
    np.testing.assert_array_equal(np.array(st.Get(), np.float32), uv32)


def test_a_ply_target_written_again_in_another_vertex_order_exports_the_coordinates_read(tmp_path):
    """A PLY target saved again with its vertices in another order (the same count) after it was
    read: the export carries the texture coordinates read with the mesh, each vertex its own; the
    file is not read again (before, its new coordinates would have gone to other vertices)."""
    V, F = grid_vertices((2.0, 1.0)), triangles()
    uv = per_vertex_uv()
    write_ply_target(tmp_path / "tgt.ply", V, F, uv, ("u", "v"), True)
    tgt = load_mesh(tmp_path / "tgt.ply")
    order = np.arange(len(V))[::-1]                    # new vertex k is old vertex order[k]
    where = np.argsort(order)
    write_ply_target(tmp_path / "tgt.ply", V[order], where[F], uv[order] * 0.5, ("u", "v"), True)
    src = tmp_path / "src.obj"
    write_obj(src, grid_vertices(), tgt.faces)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_transfer_iter(tmp_path / "out", tgt, grid_vertices(bend=0.3)[None], ["b"],
                                 transfer=Transfer(tgt, None, source=load_mesh(src)), fmt="ply",
                                 target_path=str(tmp_path / "tgt.ply")))
    assert [str(w.message) for w in caught if "not exported" in str(w.message)] == []
    head, body = (tmp_path / "out" / "b.ply").read_bytes().split(b"end_header\n", 1)
    assert head.decode().splitlines()[3:8] == [f"property float {p}" for p in "x y z u v".split()]
    np.testing.assert_array_equal(np.frombuffer(body, "<f4", len(V) * 5).reshape(-1, 5)[:, 3:],
                                  uv.astype(np.float32))


def test_obj_normals_per_corner_are_said_not_exported(tmp_path):
    """Hard edges: each face its own normal (more vn lines than v lines)."""
    V, F = grid_vertices(), triangles()
    lines = ["v %.17g %.17g %.17g" % tuple(v) for v in V] + ["vn 0 0 1"] * len(F)
    lines += ["f " + " ".join(f"{v + 1}//{k + 1}" for v in f) for k, f in enumerate(F)]
    (tmp_path / "tgt.obj").write_text("\n".join(lines) + "\n")
    assert export(tmp_path, tmp_path / "tgt.obj", "obj", "obj") == [
        f"{tmp_path / 'tgt.obj'}: normals given per corner (hard edges) are not exported (they belong to the "
        "reference's shape; --normals writes each frame's own smooth normals)"]
    # one normal per vertex (f v//v): nothing to say
    lines = ["v %.17g %.17g %.17g" % tuple(v) for v in V] + ["vn 0 0 1"] * len(V)
    lines += ["f " + " ".join(f"{v + 1}//{v + 1}" for v in f) for f in F]
    (tmp_path / "smooth.obj").write_text("\n".join(lines) + "\n")
    assert export(tmp_path, tmp_path / "smooth.obj", "obj", "obj2") == []


def test_faces_with_and_without_texture_coordinates_in_other_corner_forms_are_said_so(tmp_path):
    """Corners of three forms (v/vt, v/vt/vn, v) whose slashes add up as if all were v/vt: the faces
    without texture coordinates are counted, not taken for a file changed since it was read."""
    V, F = grid_vertices(), triangles()
    uv = per_vertex_uv()
    lines = ["v %.17g %.17g %.17g" % tuple(v) for v in V] + ["vt %.17g %.17g" % tuple(t) for t in uv]
    lines += ["vn 0 0 1"]
    forms = ["{0}/{0}", "{0}/{0}/1", "{0}"]              # the first face: one corner of each form
    lines += ["f " + " ".join(forms[c].format(v + 1) for c, v in enumerate(F[0]))]
    lines += ["f " + " ".join(f"{v + 1}/{v + 1}" for v in f) for f in F[1:]]
    (tmp_path / "tgt.obj").write_text("\n".join(lines) + "\n")
    said = [w for w in export(tmp_path, tmp_path / "tgt.obj", "obj", "obj") if "normals" not in w]
    assert said == [f"{tmp_path / 'tgt.obj'}: texture coordinates are not exported (1 of its {len(F)} faces have "
                    "none (f v, not f v/vt); give every face its texture coordinates)"]


def test_a_missing_mtllib_is_said_and_the_usemtl_kept(tmp_path):
    V, F = grid_vertices(), triangles()
    lines = ["mtllib gone.mtl"] + ["v %.17g %.17g %.17g" % tuple(v) for v in V] + ["usemtl red"]
    lines += ["f " + " ".join(str(v + 1) for v in f) for f in F]
    (tmp_path / "tgt.obj").write_text("\n".join(lines) + "\n")
    assert export(tmp_path, tmp_path / "tgt.obj", "obj", "obj") == [
        f"{tmp_path / 'tgt.obj'}: material libraries are not exported ('gone.mtl' named by its mtllib are not "
        "found beside it; the OBJ files name the materials (usemtl) without them)"]
    text = (tmp_path / "obj" / "bend.obj").read_text()
    assert "mtllib" not in text and text.count("usemtl red\n") == 1
    v, vt, corners, mats, libs = read_obj(tmp_path / "obj" / "bend.obj")
    assert mats == ["red"] * len(F) and len(vt) == 0


def test_a_mtllib_name_never_steers_a_write(tmp_path):
    """An mtllib naming a file elsewhere (../, an absolute path) is only referenced: nothing is
    written or copied outside the output folder."""
    V, F = grid_vertices(), triangles()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "m.mtl").write_text("newmtl red\nKd 1 0 0\n")
    (tmp_path / "in").mkdir()
    lines = [f"mtllib ../elsewhere/m.mtl"] + ["v %.17g %.17g %.17g" % tuple(v) for v in V] + ["usemtl red"]
    lines += ["f " + " ".join(str(v + 1) for v in f) for f in F]
    (tmp_path / "in" / "tgt.obj").write_text("\n".join(lines) + "\n")
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert export(tmp_path, tmp_path / "in" / "tgt.obj", "obj", "deep/out") == []
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    new = sorted(set(after) - set(before))
    assert new == [Path("deep"), Path("deep/out"), Path("deep/out/bend.obj"), Path("deep/out/manifest.json"),
                   Path("src.obj")]
    libs = read_obj(tmp_path / "deep" / "out" / "bend.obj")[4]
    assert libs == ["../../elsewhere/m.mtl"]
    assert (tmp_path / "deep" / "out" / libs[0]).resolve() == (elsewhere / "m.mtl").resolve()


def test_a_target_file_changed_since_it_was_read_exports_what_was_read_with_the_mesh(tmp_path):
    """The target file changed after it was read (another triangle, other texture coordinates):
    the export carries the coordinates and materials read with the mesh, matched to its faces;
    the file is not read again (before, a change of its faces dropped them with a warning)."""
    from test_export_uv import write_scene

    want = write_scene(tmp_path / "s")
    tgt = load_mesh(tmp_path / "s" / "tgt.obj")
    text = (tmp_path / "s" / "tgt.obj").read_text()
    (tmp_path / "s" / "tgt.obj").write_text(text.replace("usemtl trim\n", "usemtl other\nf 1/1 2/2 3/3\n")
                                            .replace("vt 0.", "vt 0.5"))
    assert export_mesh(tmp_path, tgt) == []
    v, vt, corners, mats, libs = read_obj(tmp_path / "out" / "b.obj")
    np.testing.assert_array_equal(corners[:, :, 0], tgt.faces)
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), want["corner_uv"].astype(np.float32))
    assert mats == want["materials"]


def test_obj_face_groups_are_kept_beside_the_materials(tmp_path):
    """g groups and usemtl materials changing at different faces: each output face has the group and
    the material the input gave it; formats without groups say so."""
    V, F = grid_vertices(), triangles()
    want_g, want_m = [], []
    lines = ["v %.17g %.17g %.17g" % tuple(v) for v in V]
    for k, f in enumerate(F):
        if k % 5 == 0:
            lines.append("g " + ("arm" if k % 10 == 0 else "leg left"))
        if k % 7 == 0:
            lines.append("usemtl " + ("skin" if k % 14 == 0 else "cloth"))
        want_g.append("arm" if (k // 5) % 2 == 0 else "leg left")
        want_m.append("skin" if (k // 7) % 2 == 0 else "cloth")
        lines.append("f " + " ".join(str(v + 1) for v in f))
    (tmp_path / "tgt.obj").write_text("\n".join(lines) + "\n")
    assert export(tmp_path, tmp_path / "tgt.obj", "obj", "obj") == []
    got_g, got_m, group, material = [], [], None, None
    text = (tmp_path / "obj" / "bend.obj").read_text()
    for line in text.splitlines():
        if line.startswith("g "):
            assert line[2:] != group                 # a g line only where the group changes
            group = line[2:]
        elif line.startswith("usemtl "):
            assert line[7:] != material
            material = line[7:]
        elif line.startswith("f "):
            got_g.append(group)
            got_m.append(material)
    assert got_g == want_g and got_m == want_m
    np.testing.assert_array_equal(load_mesh(tmp_path / "obj" / "bend.obj").faces, F)
    assert export(tmp_path, tmp_path / "tgt.obj", "npz", "npz") == []
    with np.load(tmp_path / "npz" / "sequence.npz", allow_pickle=False) as z:
        assert [str(z["groups"][k]) for k in z["face_groups"]] == want_g
        assert [str(z["materials"][k]) for k in z["face_materials"]] == want_m
    assert export(tmp_path, tmp_path / "tgt.obj", "ply", "ply") == [
        f"{tmp_path / 'tgt.obj'}: materials are not exported (a PLY file has no materials; export obj (usemtl and "
        "mtllib) or usd (material subsets) to keep them)",
        f"{tmp_path / 'tgt.obj'}: face groups are not exported (OBJ's g groups have no place in a PLY file; export "
        "obj or npz to keep them)"]


def test_relative_indices_and_continued_lines_give_the_same_export(tmp_path):
    """The file read line by line (relative indices, a face continued on the next line) exports
    byte for byte what the same file with absolute indices exports."""
    from test_export_uv import write_scene

    write_scene(tmp_path / "a")
    text = (tmp_path / "a" / "tgt.obj").read_text().splitlines()
    n_v = sum(line.startswith("v ") for line in text)
    n_vt = sum(line.startswith("vt ") for line in text)
    out, first = [], True
    for line in text:
        if line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            words = [f"{int(v) - n_v - 1}/{int(t) - n_vt - 1}" for v, t in corners]
            line = "f " + " ".join(words[:2]) + (" \\\n  " if first else " ") + " ".join(words[2:])
            first = False
        out.append(line)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "tgt.obj").write_text("\n".join(out) + "\n")
    (tmp_path / "b" / "grid mats.mtl").write_text((tmp_path / "a" / "grid mats.mtl").read_text())
    np.testing.assert_array_equal(load_mesh(tmp_path / "b" / "tgt.obj").faces, load_mesh(tmp_path / "a" / "tgt.obj").faces)
    for k in "ab":
        assert export(tmp_path / k, tmp_path / k / "tgt.obj", "obj", "out") == []
    a, b = ((tmp_path / k / "out" / "bend.obj").read_bytes() for k in "ab")
    assert b"vt " in a and b"usemtl" in a
    assert a == b


@pytest.mark.parametrize("fmt", ["usd", "glb"])
def test_rig_mode_usd_and_glb_carry_the_texture_coordinates_and_pass_the_checks(tmp_path, fmt):
    """Rig mode with --format usd (points and blendshapes variants) or glb (the rig GLB is the
    mesh output): primvars:st / TEXCOORD_0 as in a plain export; Pixar's checks and the Khronos
    validator pass."""
    from dtviewer.core.rig_export import export_rig_sequence
    from dtviewer.core.subspace import TargetBasis
    from test_export import validate
    from test_export_uv import write_scene

    want = write_scene(tmp_path / "s")
    tgt = load_mesh(tmp_path / "s" / "tgt.obj")
    basis = np.random.default_rng(1).normal(scale=0.01, size=(2, tgt.n_vertices, 3))
    W = np.array([[0.2, 0.5], [1.0, 0.0]])
    V = tgt.vertices[None] + np.einsum("fk,knc->fnc", W, basis)
    run(export_rig_sequence(tmp_path / "out", tgt.faces, TargetBasis(tgt.vertices, basis, ["a", "b"]), W, V,
                            ["f1", "f2"], fmt, target=str(tmp_path / "s" / "tgt.obj"), name="tgt",
                            surface=tgt.surface))
    corner32 = want["corner_uv"].astype(np.float32)
    if fmt == "usd":
        pytest.importorskip("pxr")
        from pxr import Usd, UsdGeom

        import usdcheck

        path = tmp_path / "out" / "sequence.usdc"
        assert usdcheck.check(path) == {"blendshapes": [], "points": []}
        stage = Usd.Stage.Open(str(path))
        st = UsdGeom.PrimvarsAPI(stage.GetDefaultPrim().GetChild("Mesh")).GetPrimvar("st")
        assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying
        np.testing.assert_array_equal(np.array(st.ComputeFlattened(), np.float32).reshape(-1, 3, 2), corner32)
    glb = tmp_path / "out" / ("sequence.glb" if fmt == "glb" else "animation.glb")
    assert validate([glb])[glb]["issues"]["numErrors"] == 0
    doc, acc = glb_parts(glb)
    prim = doc["meshes"][0]["primitives"][0]
    T, I = acc(prim["attributes"]["TEXCOORD_0"]), glb_indices(doc, acc)
    np.testing.assert_array_equal(T[I], np.stack([corner32[..., 0], (1.0 - want["corner_uv"][..., 1]).astype(
        np.float32)], axis=-1))


def test_a_target_file_gone_at_export_or_unreadable_attributes_at_load(tmp_path, monkeypatch):
    """The target read, then its file removed: the export carries its attributes, read with the
    mesh. A layout the attribute reader trips on: the mesh loads, and the export writes the shape and
    says the attributes are not exported, instead of failing or dropping them without a word."""
    from dtviewer.core import surface
    from test_export_uv import write_scene

    want = write_scene(tmp_path / "s")
    tgt = load_mesh(tmp_path / "s" / "tgt.obj")
    (tmp_path / "s" / "tgt.obj").rename(tmp_path / "s" / "moved.obj")
    src = tmp_path / "src.obj"
    write_obj(src, grid_vertices(), tgt.faces)
    transfer = Transfer(tgt, None, source=load_mesh(src))

    def said(out, target):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            run(export_transfer_iter(tmp_path / out, target, grid_vertices(bend=0.3)[None], ["b"], transfer=transfer,
                                     fmt="obj"))
        return [str(w.message) for w in caught if "not exported" in str(w.message)]

    assert said("gone", tgt) == []
    v, vt, corners, mats, libs = read_obj(tmp_path / "gone" / "b.obj")
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), want["corner_uv"].astype(np.float32))
    (tmp_path / "s" / "moved.obj").rename(tmp_path / "s" / "tgt.obj")

    def trip(*args):
        raise IndexError("list index out of range")

    monkeypatch.setattr(surface, "_obj_bulk", trip)
    tripped = load_mesh(tmp_path / "s" / "tgt.obj")
    np.testing.assert_array_equal(tripped.faces, tgt.faces)
    assert said("tripped", tripped) == [f"{tmp_path / 's' / 'tgt.obj'}: its texture coordinates and materials, if "
                                        "it has any, are not exported (they cannot be read: IndexError: list index "
                                        "out of range)"]
    assert "vt " not in (tmp_path / "tripped" / "b.obj").read_text()


@pytest.mark.parametrize("text", [
    b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\ng body\nf 1 2 3\ng\nf 2 4 3\n",
    b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\ng\nf 1 2 3\ng body\nf 2 4 3\ng\n",
    b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nusemtl skin\ng body\nf 1 2 3\ng\nusemtl\nf 2 4 3\n",
])
def test_a_bare_g_line_ends_the_group_in_the_bulk_reader_as_line_by_line(text):
    """A bare ``g`` (no name) was missed by the bulk reader (its first two bytes are ``g`` and the
    line's end), so the faces after it were exported in the group before it."""
    from dtviewer.core.surface import _obj_lines, _obj_lines_fast

    fast, slow = _obj_lines_fast(text), _obj_lines(text)
    assert fast is not None
    assert (fast[4], fast[5], fast[6], fast[7]) == (slow[4], slow[5], slow[6], slow[7])


@pytest.mark.parametrize("change", ["vertices", "faces"])
def test_a_gltf_target_replaced_by_one_of_the_same_vertex_count_exports_the_coordinates_read(tmp_path, change):
    """A glTF target written again after it was read, with as many vertices (moved, or its triangles
    in another order) and other coordinates: the export carries the TEXCOORD_0 read with the mesh;
    before, the count alone was compared and the other file's coordinates were exported on this
    mesh's vertices."""
    V, F = grid_vertices((2.0, 1.0)), triangles()
    t = per_vertex_uv().astype(np.float32)
    write_glb_target(tmp_path / "tgt.glb", V, F, t)
    tgt = load_mesh(tmp_path / "tgt.glb")
    other = per_vertex_uv()[::-1].astype(np.float32)
    if change == "vertices":
        write_glb_target(tmp_path / "tgt.glb", V[::-1], F, other)
    else:
        write_glb_target(tmp_path / "tgt.glb", V, F[::-1], other)
    assert export_mesh(tmp_path, tgt) == []
    v, vt, corners, mats, libs = read_obj(tmp_path / "out" / "b.obj")
    np.testing.assert_array_equal(corners[:, :, 0], F)
    flipped = np.stack([t[:, 0].astype(np.float64), 1.0 - t[:, 1].astype(np.float64)], axis=1)
    np.testing.assert_array_equal(vt[corners[:, :, 1]].astype(np.float32), flipped[F].astype(np.float32))


def test_obj_normals_on_some_corners_of_a_vertex_only_are_not_said_per_corner(tmp_path):
    """Faces with a normal (f v//vn) beside faces without (f v), each vertex's given normals the
    same: no hard edge, nothing to say; before, a corner without a normal counted as another
    normal, and the file was said to have normals given per corner."""
    V, F = grid_vertices(), triangles()
    half = len(F) // 2
    lines = ["v %.17g %.17g %.17g" % tuple(v) for v in V] + ["vn 0 0 1"]
    lines += ["f " + " ".join(f"{v + 1}//1" for v in f) for f in F[:half]]
    lines += ["f " + " ".join(f"{v + 1}" for v in f) for f in F[half:]]
    (tmp_path / "tgt.obj").write_text("\n".join(lines) + "\n")
    shared = np.intersect1d(F[:half].ravel(), F[half:].ravel())
    assert len(shared)                                 # vertices with and without a normal at their corners
    assert export(tmp_path, tmp_path / "tgt.obj", "obj", "obj") == []
    # two normals at the corners of one vertex (and corners without): said
    lines[len(V) + 1] = "f " + " ".join(f"{v + 1}//2" for v in F[0])
    lines.insert(len(V) + 1, "vn 0 1 0")
    (tmp_path / "hard.obj").write_text("\n".join(lines) + "\n")
    assert export(tmp_path, tmp_path / "hard.obj", "obj", "obj2") == [
        f"{tmp_path / 'hard.obj'}: normals given per corner (hard edges) are not exported (they belong to the "
        "reference's shape; --normals writes each frame's own smooth normals)"]


def glb_payload(n_vertices: int, n_faces: int, frames: int, texcoords: bool) -> int:
    """The binary chunk of a sequence GLB as this test counts it: positions (and TEXCOORD_0), the
    indices padded to 4 bytes, one dense POSITION morph target per frame, the key times, the
    frames x frames weights."""
    index = 2 if n_vertices < 65535 else 4
    indices = index * 3 * n_faces
    return (12 * n_vertices + 8 * n_vertices * texcoords + indices + (-indices % 4) + 12 * n_vertices * frames
            + 4 * frames + 4 * frames * frames)


def test_a_glb_export_whose_seam_copies_do_not_fit_is_refused_before_solving(tmp_path):
    """The check before the solve counted the target's vertices alone: a GLB whose copies at UV
    seams and TEXCOORD_0 take it past 4 GiB was solved, then refused when written."""
    from dtviewer.core.export import ExportError
    from test_export_uv import write_scene

    want = write_scene(tmp_path / "s")
    tgt = load_mesh(tmp_path / "s" / "tgt.obj")
    # the GLB's vertices: one per distinct (vertex, texture coordinate) of the triangles' corners
    pairs = {(int(v), tuple(t)) for v, t in zip(want["faces"].ravel(), want["corner_uv"].reshape(-1, 2))}
    n_glb = len(pairs)
    assert n_glb > tgt.n_vertices
    limit = 2 ** 32 - 1
    frames = 1
    while glb_payload(tgt.n_vertices, tgt.n_faces, frames * 2, False) <= limit:
        frames *= 2
    lo, hi = frames, frames * 2                         # the most frames the target's vertices alone fit
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if glb_payload(tgt.n_vertices, tgt.n_faces, mid, False) <= limit else (lo, mid)
    frames = lo
    assert glb_payload(n_glb, tgt.n_faces, frames, True) > limit
    poses = np.broadcast_to(grid_vertices(), (frames, tgt.n_vertices, 3))

    class Unused:
        def __getattr__(self, name):
            raise AssertionError("the transfer ran")

    with pytest.raises(ExportError, match=rf"{frames} frames of a {tgt.n_vertices}-vertex mesh \({n_glb - tgt.n_vertices} "
                                          r"more copied at UV seams\) take 4\.0 GiB as a GLB"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            next(export_transfer_iter(tmp_path / "out", tgt, poses, [f"f{k}" for k in range(frames)],
                                      transfer=Unused(), fmt="glb"))
    assert not (tmp_path / "out").exists()
