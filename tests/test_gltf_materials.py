"""A GLB of a target with several materials: one primitive per material (the faces of each
``usemtl`` run, in the target's order), sharing POSITION / NORMAL / TEXCOORD_0 / COLOR_0 and the
morph targets, each with a material of its name, so an engine gets the material slots.  A target
of one material, or none, writes the GLB it wrote (one primitive, no material)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer
from dtviewer.core.transfer_export import export_transfer_iter
from test_export_uv import glb_parts, grid_vertices, write_scene


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("materials")
    return root, write_scene(root, colours=True)


def export(root, out, *, target="tgt.obj", normals=False):
    tgt = load_mesh(root / target)
    src = load_mesh(root / "src.obj")
    poses = np.stack([load_mesh(root / "poses" / f"bend-{k}.obj").vertices for k in (1, 2)])
    transfer = Transfer(tgt, None, source=src)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = run(export_transfer_iter(root / out, tgt, poses, ["bend-1", "bend-2"], transfer=transfer,
                                          fmt="glb", force=True, normals=normals))
    frames = np.stack([transfer.pose(P) for P in poses])
    return tgt, frames, [str(w.message) for w in caught if "not exported" in str(w.message)], result


@pytest.mark.parametrize("normals", [False, True])
def test_one_primitive_per_material_sharing_the_vertices_and_morph_targets(scene, normals):
    from test_export import validate

    root, want = scene
    tgt, frames, said, _ = export(root, f"glb{int(normals)}", normals=normals)
    assert said == []                                    # materials are carried now
    path = root / f"glb{int(normals)}" / "sequence.glb"
    report = validate([path])[path]
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]
    doc, acc = glb_parts(path)
    prims = doc["meshes"][0]["primitives"]
    names = ["left", "right", "trim"]
    assert [m["name"] for m in doc["materials"]] == names
    assert [p["material"] for p in prims] == [0, 1, 2]
    first = prims[0]
    for p in prims:            # the same attribute and morph target accessors
        assert p["attributes"] == first["attributes"] and p["targets"] == first["targets"]
        assert p["mode"] == 4
    assert set(first["attributes"]) == {"POSITION", "TEXCOORD_0", "COLOR_0"} | ({"NORMAL"} if normals else set())
    # each primitive holds its material's faces, in the target's order
    n = tgt.n_vertices
    copies = np.array(doc["meshes"][0]["extras"]["seamCopiesOf"])
    source = np.concatenate([np.arange(n), copies])
    materials = np.array(want["materials"])
    for k, p in enumerate(prims):
        I = acc(p["indices"]).reshape(-1, 3).astype(np.int64)
        np.testing.assert_array_equal(source[I], want["faces"][materials == names[k]])
    # every frame's positions are the transfer's (float32), at every vertex and copy
    P0 = acc(first["attributes"]["POSITION"]).astype(np.float64)
    for k, target in enumerate(first["targets"]):
        X = P0 + acc(target["POSITION"]).astype(np.float64)
        np.testing.assert_allclose(X, frames[k][source], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(X.astype(np.float32), (P0 + acc(target["POSITION"])).astype(np.float32))
    manifest = json.loads((root / f"glb{int(normals)}" / "manifest.json").read_text())
    assert manifest["surface"]["materials"] == names


def test_trimesh_reads_a_geometry_per_material_with_its_name(scene):
    trimesh = pytest.importorskip("trimesh")
    root, want = scene
    tgt, frames, said, _ = export(root, "glb_t")
    loaded = trimesh.load(root / "glb_t" / "sequence.glb", process=False)
    geometries = list(loaded.geometry.values())
    assert sorted(g.visual.material.name for g in geometries) == ["left", "right", "trim"]
    assert sum(len(g.faces) for g in geometries) == tgt.n_faces
    counts = {m: want["materials"].count(m) for m in ("left", "right", "trim")}
    assert {g.visual.material.name: len(g.faces) for g in geometries} == counts
    # each geometry's triangles, at the base positions, are the target's triangles of that material
    materials = np.array(want["materials"])
    for g in geometries:
        corners = np.asarray(g.vertices)[np.asarray(g.faces)]
        expect = tgt.vertices[want["faces"][materials == g.visual.material.name]]
        np.testing.assert_allclose(corners, expect.astype(np.float32), rtol=0, atol=1e-6)


def test_pygltflib_reads_the_frames_of_every_primitive(scene):
    import pygltflib

    root, want = scene
    tgt, frames, said, _ = export(root, "glb_p")
    gltf = pygltflib.GLTF2.load_binary(str(root / "glb_p" / "sequence.glb"))
    blob = gltf.binary_blob()

    def acc(i, width):
        a = gltf.accessors[i]
        dt = {5126: "<f4", 5125: "<u4", 5123: "<u2"}[a.componentType]
        out = np.zeros((a.count, width), dt)
        if a.bufferView is not None:
            v = gltf.bufferViews[a.bufferView]
            out = np.frombuffer(blob, dt, a.count * width, v.byteOffset + (a.byteOffset or 0)).reshape(-1, width)
        if a.sparse is not None:
            s = a.sparse
            it = {5125: "<u4", 5123: "<u2"}[s.indices.componentType]
            idx = np.frombuffer(blob, it, s.count, gltf.bufferViews[s.indices.bufferView].byteOffset)
            out = out.copy()
            out[idx] = np.frombuffer(blob, dt, s.count * width,
                                     gltf.bufferViews[s.values.bufferView].byteOffset).reshape(-1, width)
        return out

    mesh = gltf.meshes[0]
    assert len(mesh.primitives) == 3
    n = tgt.n_vertices
    source = np.concatenate([np.arange(n), mesh.extras["seamCopiesOf"]])
    seen = []
    for prim in mesh.primitives:
        I = acc(prim.indices, 1).ravel().astype(np.int64)
        seen.append(I)
        base = acc(prim.attributes.POSITION, 3).astype(np.float64)
        for k, t in enumerate(prim.targets):
            X = base + acc(t["POSITION"] if isinstance(t, dict) else t.POSITION, 3)
            np.testing.assert_allclose(X[I], frames[k][source[I]], rtol=0, atol=1e-6)
    assert sorted(np.concatenate(seen).tolist()) == sorted(np.asarray(
        [i for f in _glb_faces(root / "glb_p" / "sequence.glb") for i in f]).tolist())


def _glb_faces(path):
    doc, acc = glb_parts(path)
    return np.concatenate([acc(p["indices"]).reshape(-1, 3) for p in doc["meshes"][0]["primitives"]])


def test_one_material_or_none_writes_the_glb_it_wrote(tmp_path):
    """The bytes of a target of one material, or of none, are the one-primitive GLB's: the GLB
    written with the surface's materials taken away is the same file."""
    from dtviewer.core.export import export_sequence

    write_scene(tmp_path)
    text = (tmp_path / "tgt.obj").read_text()
    one = [line.replace("usemtl left", "usemtl skin") for line in text.splitlines()
           if line not in ("usemtl right", "usemtl trim")]
    (tmp_path / "one.obj").write_text("\n".join(one) + "\n")
    tgt = load_mesh(tmp_path / "one.obj")
    assert tgt.surface.materials == ["skin"] and not tgt.surface.several_materials()
    V = np.stack([grid_vertices((2.0, 1.0), bend=b) for b in (0.3, 0.6)])
    run(export_sequence(tmp_path / "one", V, tgt.faces, ["a", "b"], "glb", surface=tgt.surface, force=True))
    tgt.surface.face_materials, tgt.surface.materials = None, []
    run(export_sequence(tmp_path / "none", V, tgt.faces, ["a", "b"], "glb", surface=tgt.surface, force=True))
    one_bytes, none_bytes = ((tmp_path / d / "sequence.glb").read_bytes() for d in ("one", "none"))
    assert one_bytes == none_bytes
    doc, _ = glb_parts(tmp_path / "one" / "sequence.glb")
    assert len(doc["meshes"][0]["primitives"]) == 1 and "materials" not in doc
    assert "material" not in doc["meshes"][0]["primitives"][0]


def test_load_mesh_reads_primitives_sharing_their_vertices_once(scene):
    """Such a GLB read as a mesh (dtviewer's glTF reader): the primitives of one mesh that share
    their vertices are one part, the vertices once and the triangles one primitive after another;
    before, each primitive brought a copy of every vertex.  dtviewer's own GLB gives its target
    back: the copies made at UV seams joined into their vertices (``seamCopiesOf``), so the mesh
    is the target's vertices and triangles, each corner with its texture coordinate."""
    root, want = scene
    tgt, frames, said, _ = export(root, "glb_r")
    path = root / "glb_r" / "sequence.glb"
    doc, acc = glb_parts(path)
    n = tgt.n_vertices
    assert len(doc["meshes"][0]["extras"]["seamCopiesOf"]) == 4
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        back = load_mesh(path)
    assert not any("joined" in str(w.message) or "lie exactly on" in str(w.message) for w in caught)
    assert back.n_vertices == n
    P = acc(doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"])
    np.testing.assert_array_equal(back.vertices, P[:n])
    np.testing.assert_array_equal(back.vertices, tgt.vertices.astype(np.float32))
    np.testing.assert_array_equal(back.faces, want["faces"])
    np.testing.assert_array_equal(back.faces, tgt.faces)
    U, cu = back.surface.corner_uv(), want["corner_uv"]         # TEXCOORD_0 is (u, 1 - v), float32
    np.testing.assert_array_equal(np.stack([U[..., 0], 1.0 - U[..., 1]], axis=-1).astype(np.float32),
                                  np.stack([cu[..., 0], 1.0 - cu[..., 1]], axis=-1).astype(np.float32))
    assert back.surface.materials == tgt.surface.materials
    np.testing.assert_array_equal(back.surface.face_materials, tgt.surface.face_materials)
