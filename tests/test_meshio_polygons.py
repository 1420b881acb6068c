"""Polygons (quads, n-gons, mixed) are triangulated the same way by every reader: polygon by polygon
in file order, each a fan from its first corner, so the same mesh stored as OBJ, PLY (ascii, binary
little and big endian) or OFF gives the same (vertices, faces) arrays."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, MeshWarning, load_mesh, load_poses

# a fan of polygons around a centre: triangles, quads and pentagons mixed, in an order that is not
# grouped by polygon size; coordinates are exact in float32 (PLY stores floats)
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0.5], [2, 1, 0.25], [3, 0.5, 0],
              [1.5, 2, 0.75], [0.5, 2.5, 0], [-1, 0.5, 0.125], [-1, 2, 0.5]], np.float64)
POLYGONS = [[0, 1, 3], [1, 4, 5, 2], [4, 6, 5], [3, 2, 5, 7, 8], [0, 3, 9], [3, 8, 10, 9],
            [1, 2, 3], [5, 6, 7]]


def expected_triangles(polygons):
    """The triangulation the readers promise, written out polygon by polygon: a fan from the first
    corner; a quad's second triangle is (c, d, a)."""
    out = []
    for p in polygons:
        if len(p) == 4:
            out += [[p[0], p[1], p[2]], [p[2], p[3], p[0]]]
        else:
            out += [[p[0], p[i], p[i + 1]] for i in range(1, len(p) - 1)]
    return np.array(out, np.int64)


def write_obj_polygons(path, V, polygons):
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(V).tolist())
                    + "".join("f " + " ".join(str(i + 1) for i in p) + "\n" for p in polygons))


def write_off_polygons(path, V, polygons):
    path.write_text(f"OFF\n{len(V)} {len(polygons)} 0\n" + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(V).tolist())
                    + "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in polygons))


def write_ply_polygons(path, V, polygons, fmt="ascii"):
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(polygons)}\nproperty list uchar int vertex_indices\n"
            "end_header\n").encode()
    if fmt == "ascii":
        body = ("".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(V).tolist())
                + "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in polygons)).encode()
    else:
        e = "<" if fmt == "binary_little_endian" else ">"
        body = b"".join(struct.pack(e + "3f", *v) for v in np.asarray(V).tolist())
        body += b"".join(struct.pack(f"{e}B{len(p)}i", len(p), *p) for p in polygons)
    path.write_bytes(head + body)


WRITERS = {
    "obj": lambda p, V, P: write_obj_polygons(p.with_suffix(".obj"), V, P),
    "off": lambda p, V, P: write_off_polygons(p.with_suffix(".off"), V, P),
    "ply-ascii": lambda p, V, P: write_ply_polygons(p.with_suffix(".ply"), V, P, "ascii"),
    "ply-le": lambda p, V, P: write_ply_polygons(p.with_suffix(".ply"), V, P, "binary_little_endian"),
    "ply-be": lambda p, V, P: write_ply_polygons(p.with_suffix(".ply"), V, P, "binary_big_endian"),
}
SUFFIX = {"obj": ".obj", "off": ".off", "ply-ascii": ".ply", "ply-le": ".ply", "ply-be": ".ply"}


def load_as(tmp_path, kind, V, polygons, **kw):
    stem = tmp_path / f"mesh_{kind.replace('-', '_')}"
    WRITERS[kind](stem, V, polygons)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        return load_mesh(stem.with_suffix(SUFFIX[kind]), **kw)


@pytest.mark.parametrize("kind", list(WRITERS))
def test_mixed_polygons_are_triangulated_in_file_order(tmp_path, kind):
    m = load_as(tmp_path, kind, V, POLYGONS)
    assert m.faces.dtype == np.int64 and m.vertices.dtype == np.float64
    np.testing.assert_array_equal(m.faces, expected_triangles(POLYGONS))
    np.testing.assert_array_equal(m.vertices, V)


@pytest.mark.parametrize("polygons", [POLYGONS, [[0, 1, 2, 3], [1, 4, 5, 2], [3, 2, 7, 8]],
                                      [[3, 2, 5, 7, 8], [0, 1, 2, 3], [0, 3, 9]]],
                         ids=["mixed", "quads-only", "pentagon-quad-triangle"])
def test_every_format_gives_the_same_arrays(tmp_path, polygons):
    meshes = {kind: load_as(tmp_path, kind, V, polygons, validate=False) for kind in WRITERS}
    ref = meshes["obj"]
    for kind, m in meshes.items():
        assert m.faces.shape == ref.faces.shape, kind
        assert np.array_equal(m.faces, ref.faces), kind
        assert np.array_equal(m.vertices, ref.vertices), kind
    np.testing.assert_array_equal(ref.faces, expected_triangles(polygons))


@pytest.mark.parametrize("kind", list(WRITERS))
def test_polygon_triangulation_still_warns(tmp_path, kind):
    stem = tmp_path / "mesh"
    WRITERS[kind](stem, V, POLYGONS)
    n_tri = len(expected_triangles(POLYGONS))
    with pytest.warns(MeshWarning, match=rf"triangulated \({len(POLYGONS)} faces in the file became "
                                          rf"{n_tri} triangles\)"):
        m = load_mesh(stem.with_suffix(SUFFIX[kind]))
    assert any("triangulated" in n for n in m.notes)


@pytest.mark.parametrize("kind", ["ply-ascii", "ply-le", "ply-be", "off"])
def test_a_ply_or_off_pose_of_an_obj_reference_with_polygons_loads(tmp_path, kind):
    ref = load_as(tmp_path, "obj", V, POLYGONS)
    moved = V * 2.0 + np.array([0.5, -1.0, 0.25])
    stem = tmp_path / "pose_01"
    WRITERS[kind](stem, moved, POLYGONS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        seq = load_poses([stem.with_suffix(SUFFIX[kind])], ref)
    assert seq.vertices.shape == (1, len(V), 3)
    np.testing.assert_array_equal(seq.vertices[0], moved)


@pytest.mark.parametrize("kind", ["ply-ascii", "ply-le", "ply-be", "off"])
def test_triangle_files_read_as_trimesh_reads_them(tmp_path, kind):
    """Triangle-only PLY/OFF files keep the reading they always had (trimesh's, bit for bit)."""
    import trimesh

    rng = np.random.default_rng(3)
    Vt = rng.normal(size=(30, 3)).astype(np.float32).astype(np.float64)
    Ft = np.array([rng.permutation(30)[:3] for _ in range(40)])
    stem = tmp_path / "tris"
    WRITERS[kind](stem, Vt, Ft.tolist())
    path = stem.with_suffix(SUFFIX[kind])
    m = load_mesh(path, validate=False)
    t = trimesh.load(str(path), process=False, maintain_order=True)
    assert np.array_equal(m.faces, np.asarray(t.faces, np.int64)) and np.array_equal(m.faces, Ft)
    assert np.array_equal(m.vertices, np.asarray(t.vertices, np.float64))
    assert np.array_equal(m.vertices, Vt)


@pytest.mark.parametrize("kind", ["ply-le", "ply-be", "ply-ascii", "off"])
def test_damaged_polygon_files_are_mesh_errors_naming_the_file(tmp_path, kind):
    stem = tmp_path / "bad"
    WRITERS[kind](stem, V, POLYGONS)
    path = stem.with_suffix(SUFFIX[kind])
    data = path.read_bytes()
    path.write_bytes(data[:-7])                                  # truncated
    with pytest.raises(MeshError, match=str(path).replace("\\", "\\\\")):
        load_mesh(path)
    bad = [p[:] for p in POLYGONS]
    bad[3][2] = len(V) + 5                                       # a corner beyond the vertices
    WRITERS[kind](stem, V, bad)
    with pytest.raises(MeshError, match=str(path).replace("\\", "\\\\")):
        load_mesh(path)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_polygons_with_other_properties(tmp_path, fmt):
    """Vertex and face records carrying more than positions and corners (a normal, a colour, a
    second list) still give the polygons in file order and the positions."""
    head = (f"ply\nformat {fmt} 1.0\ncomment exported with extras\nelement vertex {len(V)}\n"
            "property double x\nproperty double y\nproperty double z\nproperty float nx\n"
            f"element face {len(POLYGONS)}\nproperty uchar red\nproperty list uchar uint vertex_indices\n"
            "property list ushort float texcoord\nproperty short flag\nend_header\n").encode()
    if fmt == "ascii":
        body = "".join(f"{x!r} {y!r} {z!r} 0.5\n" for x, y, z in V.tolist())
        body += "".join(f"7 {len(p)} " + " ".join(map(str, p)) + " 2 0.25 0.75 -3\n" for p in POLYGONS)
        body = body.encode()
    else:
        e = "<" if fmt == "binary_little_endian" else ">"
        body = b"".join(struct.pack(e + "3df", *v, 0.5) for v in V.tolist())
        body += b"".join(struct.pack(f"{e}BB{len(p)}I", 7, len(p), *p) + struct.pack(e + "H2fh", 2, 0.25, 0.75, -3)
                         for p in POLYGONS)
    path = tmp_path / "extras.ply"
    path.write_bytes(head + body)
    with pytest.warns(MeshWarning, match="triangulated"):
        m = load_mesh(path)
    np.testing.assert_array_equal(m.faces, expected_triangles(POLYGONS))
    np.testing.assert_array_equal(m.vertices, V)


@pytest.mark.parametrize("keyword, extra, bom", [
    ("OFF", "", True),                   # a text editor's byte order mark
    ("NOFF", " 0 0 1", False),           # a normal after each vertex
    ("CNOFF", " 0.5 0.5 0.5 1 0 0 1", False),
    ("STOFF", " 0.25 0.75", False),      # texture coordinates
    ("off", "", False),
], ids=["bom", "NOFF", "CNOFF", "STOFF", "lower-case"])
def test_off_variants_are_triangulated_in_file_order(tmp_path, keyword, extra, bom):
    # trimesh (which read these) gives the triangles grouped by polygon size, not in file order
    text = (f"{keyword}\n{len(V)} {len(POLYGONS)} 0\n"
            + "".join(f"{x!r} {y!r} {z!r}{extra}\n" for x, y, z in V.tolist())
            + "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in POLYGONS))
    path = tmp_path / "m.off"
    path.write_bytes(b"\xef\xbb\xbf" * bom + text.encode())
    with pytest.warns(MeshWarning, match=rf"\({len(POLYGONS)} faces in the file became "
                                         rf"{len(expected_triangles(POLYGONS))} triangles\)"):
        m = load_mesh(path)
    assert np.array_equal(m.vertices, V)
    assert np.array_equal(m.faces, expected_triangles(POLYGONS))


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("lengths", ["same", "varying"])
def test_ply_vertices_with_list_properties_give_polygons_in_file_order(tmp_path, fmt, lengths):
    """A vertex record with lists (a list before x, one between y and z, one after: their lengths
    the same in every record, or not) still gives the positions and the polygons in file order
    (trimesh, which read these, grouped the triangles by polygon size)."""
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {len(V)}\nproperty list uchar float weights\n"
            "property double x\nproperty float y\nproperty list ushort int bones\nproperty double z\n"
            "property uchar tag\nproperty list int uchar flags\n"
            f"element face {len(POLYGONS)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    n = [(2, 1, 3)] * len(V) if lengths == "same" else [(k % 3, (k + 1) % 2, k % 4) for k in range(len(V))]
    Y = V[:, 1].astype(np.float32)                     # float y, stored as float32
    if fmt == "ascii":
        body = "".join(f"{a} " + "0.5 " * a + f"{x!r} {float(y)!r} {b} " + "7 " * b + f"{z!r} 9 {c} " + "1 " * c + "\n"
                       for (a, b, c), (x, _, z), y in zip(n, V.tolist(), Y))
        body += "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in POLYGONS)
        body = body.encode()
    else:
        e = "<" if fmt == "binary_little_endian" else ">"
        body = b"".join(struct.pack(f"{e}B{a}fdfH{b}idBi{c}B", a, *[0.5] * a, x, y, b, *[7] * b, z, 9, c, *[1] * c)
                        for (a, b, c), (x, _, z), y in zip(n, V.tolist(), Y.tolist()))
        body += b"".join(struct.pack(f"{e}B{len(p)}i", len(p), *p) for p in POLYGONS)
    path = tmp_path / "lists.ply"
    path.write_bytes(head + body)
    with pytest.warns(MeshWarning, match="triangulated"):
        m = load_mesh(path)
    np.testing.assert_array_equal(m.faces, expected_triangles(POLYGONS))
    np.testing.assert_array_equal(m.vertices, np.column_stack([V[:, 0], Y.astype(np.float64), V[:, 2]]))


@pytest.mark.parametrize("bom", [False, True], ids=["", "bom"])
@pytest.mark.parametrize("kind", ["ply-ascii", "ply-le", "ply-be"])
def test_a_ply_comment_naming_end_header_does_not_end_the_header(tmp_path, kind, bom):
    # the header ended at the first 'end_header' anywhere, a comment's too: the file was refused;
    # with a byte order mark (a text editor's) trimesh read it, its triangles grouped by polygon size
    plain = load_as(tmp_path, kind, V, POLYGONS)
    path = tmp_path / f"mesh_{kind.replace('-', '_')}.ply"
    data = path.read_bytes()
    path.write_bytes(b"\xef\xbb\xbf" * bom + data.replace(
        b"\nelement vertex", b"\ncomment written before end_header, by hand\nelement vertex", 1))
    with pytest.warns(MeshWarning, match="triangulated"):
        m = load_mesh(path)
    np.testing.assert_array_equal(m.vertices, plain.vertices)
    np.testing.assert_array_equal(m.faces, expected_triangles(POLYGONS))
