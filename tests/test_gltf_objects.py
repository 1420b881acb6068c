"""A target's OBJ objects (``o`` lines, as Blender writes them) in GLB exports: a node and a mesh per
object, named after it, children of the target's node, their primitives sharing the vertex
attributes and morph targets, every object's weights played by the one animation.  Before, the GLB
held the target as one mesh and warned that the objects were not exported.

Read back three ways: dtviewer's reader (the target's vertices and triangles in its order, the
seams' copies joined back, the materials per face), :func:`dtviewer.core.export.read_glb` (the
frames), and trimesh (an independent glTF reader: each object's triangles, vertex for vertex)."""

from __future__ import annotations

import json
import struct
import warnings

import numpy as np
import pytest

from dtviewer.core.export import export_sequence, read_glb, write_glb_blendshapes
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from test_obj_objects import blender_text, write_target


def seamed_text() -> bytes:
    """The two Blender cubes with more: a UV seam at vertex 1 (one corner with another vt), the
    materials interleaved inside CubeA (Material, Red, Material: the primitives reorder its faces),
    a face of CubeB on a vertex of CubeA (objects share vertices in OBJ's one vertex list) and a
    vertex no face uses after the last face."""
    text = blender_text()
    text = text.replace(b"f 1/1 5/5 7/7 3/3", b"f 1/2 5/5 7/7 3/3")
    text = text.replace(b"f 6/6 5/5 1/1 2/2", b"usemtl Material\nf 6/6 5/5 1/1 2/2")
    text = text.replace(b"p -1 -2\n", b"p -1 -2\nf 3/3 11/3 12/4\nv 9 9 9\n")
    assert text.count(b"usemtl Material") == 2
    return text


def glb_doc(path):
    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + n])


def export(tmp_path, text: bytes, *, normals=False, fmt="glb"):
    path = write_target(tmp_path, text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(path, validate=False)
    rng = np.random.default_rng(3)
    X = mesh.vertices[None] + rng.normal(0, 0.1, (3,) + mesh.vertices.shape)
    run(export_sequence(tmp_path / "out", X, mesh.faces, ["p1", "p2", "p3"], fmt, surface=mesh.surface,
                        reference=mesh.vertices, normals=normals, name=path.stem))
    return mesh, X, tmp_path / "out" / "sequence.glb"


def object_pieces(surface, objects):
    """For each object (in order of its first face): its faces as the primitives hold them, one
    material after another in the order of its first face in the object."""
    O, M = surface.face_objects, surface.face_materials
    out = []
    for k in objects:
        faces = np.flatnonzero(O == k)
        mats = list(dict.fromkeys(M[faces].tolist()))
        out.append(np.concatenate([faces[M[faces] == j] for j in mats]))
    return out


@pytest.mark.parametrize("normals", [False, True])
def test_each_object_is_a_named_node_and_mesh_and_reads_back_as_the_target(tmp_path, normals):
    mesh, X, glb = export(tmp_path, seamed_text(), normals=normals)
    s = mesh.surface
    assert s.objects == ["CubeA", "CubeB"] and s.several_objects()
    doc = glb_doc(glb)
    top = doc["nodes"][0]
    assert doc["scenes"][0]["nodes"] == [0] and top["name"] == "cubes" and "mesh" not in top
    assert top["children"] == [1, 2] == top["extras"]["objectNodes"]
    assert [doc["nodes"][c]["name"] for c in top["children"]] == ["CubeA", "CubeB"]
    assert [doc["meshes"][doc["nodes"][c]["mesh"]]["name"] for c in top["children"]] == ["CubeA", "CubeB"]
    n = mesh.n_vertices
    copies = top["extras"]["seamCopiesOf"]
    assert top["extras"]["targetVertices"] == n and copies == [0]     # vertex 1's other coordinate
    assert "faceRuns" in top["extras"]           # CubeA's Material, Red, Material faces are regrouped
    # every primitive shares the vertex attributes and the morph targets, and holds one object's faces
    prims = [p for m in doc["meshes"] for p in m["primitives"]]
    assert len({json.dumps(p["attributes"], sort_keys=True) for p in prims}) == 1
    assert len({json.dumps(p["targets"], sort_keys=True) for p in prims}) == 1
    # every object's weights are played, by the one sampler
    anim = doc["animations"][0]
    assert [(c["sampler"], c["target"]) for c in anim["channels"]] == \
        [(0, {"node": 1, "path": "weights"}), (0, {"node": 2, "path": "weights"})]
    # dtviewer's reader: the target's vertices (float32) and triangles, in its order, materials per face
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(glb, validate=False)
    assert back.n_vertices == n == 17
    assert np.array_equal(back.vertices, mesh.vertices.astype(np.float32).astype(np.float64))
    assert np.array_equal(back.faces, mesh.faces)
    assert back.surface.materials == s.materials
    assert np.array_equal(back.surface.face_materials, s.face_materials)
    assert np.abs(back.surface.corner_uv() - s.corner_uv()).max() <= 1e-7
    g = read_glb(glb)                # its vertices are the GLB's: the seams' copies after the target's
    source = np.r_[np.arange(n), copies]
    assert np.array_equal(source[g.faces], mesh.faces)
    assert np.abs(g.frames()[:, source] - X[:, source]).max() <= 1e-6 * np.abs(X).max()
    # trimesh: each object's node holds its primitives; their triangles are the object's, vertex for vertex
    trimesh = pytest.importorskip("trimesh")
    scene = trimesh.load(glb, process=False, maintain_order=True)
    edges = scene.graph.to_edgelist()

    def triangles(node):             # the triangles of a scene node (its geometry's) and its children's
        out = []
        for a, b, data in edges:
            if b == node and data.get("geometry") is not None:
                geom = scene.geometry[data["geometry"]]
                assert np.array_equal(geom.vertices, np.asarray(mesh.vertices, np.float32)[source])
                out.append(source[geom.faces])
        for a, b, data in edges:
            if a == node:
                out += triangles(b)
        return out

    pieces = object_pieces(s, [0, 1])
    assert [len(p) for p in pieces] == [12, 13]
    for name, faces in zip(["CubeA", "CubeB"], pieces):
        assert np.array_equal(np.concatenate(triangles(name)), mesh.faces[faces])
    from test_gltf_looks import validated

    validated(glb)


def test_faces_before_the_first_object_are_a_piece_named_after_the_target(tmp_path):
    text = blender_text().replace(b"o CubeA\n", b"")
    text = text.replace(b"usemtl Red\nf 6/6", b"usemtl Red\no CubeA\nf 6/6")
    mesh, X, glb = export(tmp_path, text)
    doc = glb_doc(glb)
    assert [doc["nodes"][c]["name"] for c in doc["nodes"][0]["children"]] == ["cubes", "CubeA", "CubeB"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(glb, validate=False)
    assert np.array_equal(back.faces, mesh.faces) and back.n_vertices == mesh.n_vertices


def test_the_glb_no_longer_warns_objects_and_its_manifest_names_them(tmp_path, recwarn):
    mesh, X, glb = export(tmp_path, seamed_text())
    lost = mesh.surface.warn_unexported("glb")
    assert "OBJ objects (o)" not in lost and "OBJ objects (o)" in mesh.surface.warn_unexported("ply")
    assert mesh.surface.manifest("glb")["objects"] == ["CubeA", "CubeB"]


def test_a_file_whose_object_nodes_were_edited_is_read_as_it_holds_them(tmp_path):
    """The target's extras are applied only when the nodes are as written: a tool that moved an
    object (a translation on its node) and kept the extras gives the objects each with its own
    vertices, placed by their nodes."""
    mesh, X, glb = export(tmp_path, seamed_text())
    data = bytearray(glb.read_bytes())
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    doc["nodes"][2]["translation"] = [0.0, 0.0, 0.0]
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    rest = bytes(data[20 + n:])
    out = struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + len(rest)) + struct.pack("<I4s", len(js), b"JSON") + js + rest
    edited = tmp_path / "edited.glb"
    edited.write_bytes(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(edited, validate=False)
    assert back.n_vertices == 2 * (mesh.n_vertices + 1)         # each object's mesh holds every vertex


def test_the_rig_glb_has_the_objects_too(tmp_path):
    path = write_target(tmp_path, seamed_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(path, validate=False)
    B = np.random.default_rng(1).normal(0, 0.1, (2,) + mesh.vertices.shape)
    W = np.array([[0.0, 1.0], [0.5, 0.25]])
    out = tmp_path / "animation.glb"
    write_glb_blendshapes(out, mesh.vertices, mesh.faces, B, W, ["f1", "f2"], ["a", "b"], surface=mesh.surface)
    doc = glb_doc(out)
    assert [doc["nodes"][c]["name"] for c in doc["nodes"][0]["children"]] == ["CubeA", "CubeB"]
    g = read_glb(out)
    source = np.r_[np.arange(mesh.n_vertices), doc["nodes"][0]["extras"]["seamCopiesOf"]]
    assert np.array_equal(source[g.faces], mesh.faces)
    want = mesh.vertices[None] + np.einsum("fk,knc->fnc", W, B)
    assert np.abs(g.frames() - want[:, source]).max() <= 1e-6


def test_the_glb_read_back_as_a_target_has_the_objects_again(tmp_path):
    """A GLB of objects used as a target keeps them: its OBJ and GLB exports write them again."""
    mesh, X, glb = export(tmp_path, seamed_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(glb, validate=False)
    assert back.surface.objects == ["CubeA", "CubeB"]
    assert np.array_equal(back.surface.face_objects, mesh.surface.face_objects)
    run(export_sequence(tmp_path / "again", X, back.faces, ["p1", "p2", "p3"], "obj", surface=back.surface))
    text = (tmp_path / "again" / "p1.obj").read_text()
    assert [line for line in text.splitlines() if line.startswith("o ")] == ["o CubeA", "o CubeB"]
    run(export_sequence(tmp_path / "twice", X, back.faces, ["p1", "p2", "p3"], "glb", surface=back.surface,
                        reference=back.vertices, name="cubes"))
    doc = glb_doc(tmp_path / "twice" / "sequence.glb")
    assert [doc["nodes"][c]["name"] for c in doc["nodes"][0]["children"]] == ["CubeA", "CubeB"]
