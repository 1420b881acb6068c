"""A target's attributes are read with its mesh, from the same bytes: the OBJ reader in bulk (from
the lines the fast mesh reader found) gives exactly what the line-by-line reader gives; the mesh
is the same with and without them; glTF texture coordinates follow the reader's vertex order."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core import surface
from dtviewer.core.meshio import load_mesh, parse_obj_fast
from test_export_attributes import write_glb

SQUARE = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n"

TEXTS = {
    "triangles v/vt": SQUARE + "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\nvt 0.25 0.75\n"
                      "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 2/5 5/6 6/5\nf 2/2 6/5 3/3\n",
    "quads v/vt/vn": SQUARE + "vt 0.000 0.000\nvt 1.000 0.000\nvt 1.000 1.000\nvt 0.000 1.000\n"
                     "vn 0 0 1\nvn 0 0 -1\nf 1/1/1 2/2/1 3/3/1 4/4/1\nf 2/1/2 5/2/2 6/3/2 3/4/2\n",
    "mixed forms": SQUARE + "vt 0.1 0.2\nvt 0.3 0.4\nvn 0 0 1\n"
                   "f 1/1 2/2/1 3\nf 1//1 3//1 4//1\nf 2/1/1 5/2/1 6/1/1\n",
    "widths and w": SQUARE + "vt 0.5 0.25 0\nvt 1 0.125 0\nvt 0.0625 1e-3 0\n"
                    "f 1/1 2/2 3/3\nf 1/3 3/2 4/1\nf 2/1 5/2 6/3\n",
    "materials groups mtllib": "mtllib a.mtl\n" + SQUARE + "usemtl red\ng body\nf 1 2 3\ng\nf 1 3 4\n"
                               "usemtl blue\ng arm\nf 2 5 6\nusemtl red\nf 2 6 3\n",
    "hard edges": SQUARE + "vn 0 0 1\nvn 1 0 0\nvn 0 1 0\nf 1//1 2//1 3//1\nf 1//2 3//2 4//2\n"
                  "f 2//3 5//3 6//3\n",
    "normals per vertex": SQUARE + "vn 0 0 1\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\n"
                          "f 1//1 2//2 3//3\nf 1//1 3//3 4//4\n",
    "crlf": (SQUARE + "vt 0 0\nvt 1 0\nvt 1 1\nusemtl x\nf 1/1 2/2 3/3\nf 1/1 3/3 4/2\n").replace("\n", "\r\n"),
}


def fields(s):
    if s is None:
        return None
    return {"uv": None if s.uv is None else s.uv.tolist(),
            "uv_faces": None if s.uv_faces is None else s.uv_faces.tolist(),
            "materials": s.materials, "face_materials": None if s.face_materials is None else s.face_materials.tolist(),
            "groups": s.groups, "face_groups": None if s.face_groups is None else s.face_groups.tolist(),
            "mtllibs": s.mtllibs, "missing": s.missing_mtllibs, "lost": s.lost, "faces": s.faces.tolist()}


@pytest.mark.parametrize("name", list(TEXTS))
def test_the_bulk_obj_reader_gives_what_the_line_reader_gives(tmp_path, name):
    path = tmp_path / "t.obj"
    data = TEXTS[name].encode()
    path.write_bytes(data)
    info: dict = {}
    V, F, _ = parse_obj_fast(data, None, info)
    assert info                                           # the plain file: read in bulk
    assert surface._obj_bulk(info) is not None            # not left to the line reader
    bulk = surface.obj_attributes(path, data, F, len(V), info)
    lines = surface.obj_attributes(path, data, F, len(V), None)
    assert fields(bulk) == fields(lines)
    loaded = load_mesh(path)
    assert fields(loaded.surface) == fields(bulk)
    np.testing.assert_array_equal(loaded.faces, F)
    np.testing.assert_array_equal(loaded.vertices, V)


def test_what_each_case_reads(tmp_path):
    """The cases above read what they say (the two readers could agree on nothing)."""
    def read(name):
        p = tmp_path / f"{len(list(tmp_path.iterdir()))}.obj"
        p.write_text(TEXTS[name])
        return load_mesh(p).surface

    s = read("triangles v/vt")
    np.testing.assert_array_equal(s.uv_faces, [[0, 1, 2], [0, 2, 3], [4, 5, 4], [1, 4, 2]])
    s = read("quads v/vt/vn")
    np.testing.assert_array_equal(s.uv_faces, [[0, 1, 2], [2, 3, 0], [0, 1, 2], [2, 3, 0]])
    assert set(s.lost) == {"normals given per corner (hard edges)"}
    s = read("mixed forms")
    assert s.uv is None and "texture coordinates" in s.lost
    s = read("widths and w")
    np.testing.assert_array_equal(s.uv, [[0.5, 0.25], [1.0, 0.125], [0.0625, 1e-3]])
    s = read("materials groups mtllib")
    assert s.materials == ["red", "blue"] and s.face_materials.tolist() == [0, 0, 1, 0]
    assert s.groups == ["body", "", "arm"] and s.face_groups.tolist() == [0, 1, 2, 2]
    assert s.missing_mtllibs == ["a.mtl"]
    assert read("hard edges").lost.keys() == {"normals given per corner (hard edges)"}
    assert read("normals per vertex") is None
    s = read("crlf")
    assert s.materials == ["x"] and s.uv_faces.tolist() == [[0, 1, 2], [0, 2, 1]]


def test_an_untextured_obj_has_no_attributes_and_the_same_mesh(horse_camel_dir):
    path = horse_camel_dir / "camel-reference.obj"
    mesh = load_mesh(path)
    assert mesh.surface is None
    V, F, _ = parse_obj_fast(path.read_bytes())
    np.testing.assert_array_equal(mesh.vertices, V)
    np.testing.assert_array_equal(mesh.faces, F)


def test_gltf_texture_coordinates_of_several_meshes_follow_the_readers_vertex_order(tmp_path):
    """Two mesh nodes, joined by the reader in node order: each vertex keeps its own coordinate
    (before, a file of more than one mesh or node had its TEXCOORD_0 not exported)."""
    import warnings

    V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    uv_a = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]], np.float32)
    uv_b = np.array([[0.5, 0.5], [1.0, 0.5], [1.0, 1.0], [0.5, 1.0]], np.float32)
    write_glb(tmp_path / "two.glb", [(V, F, uv_a), (V, F, uv_b)], [(0, 0, 0), (3, 0, 0)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(tmp_path / "two.glb")
    assert mesh.n_vertices == 8
    np.testing.assert_array_equal(mesh.vertices[4:, 0], V[:, 0] + 3)
    want = np.concatenate([uv_a, uv_b]).astype(np.float64)
    np.testing.assert_array_equal(mesh.surface.uv, np.stack([want[:, 0], 1.0 - want[:, 1]], axis=1))
    np.testing.assert_array_equal(mesh.surface.uv_faces, mesh.faces)
    assert mesh.surface.lost == {}
