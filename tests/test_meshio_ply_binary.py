"""PLY and OFF files are read once, whole elements at a time: random mixed-polygon files (ascii, binary
little and big endian; uchar, ushort or int list lengths; int or uint indices; other per-face
properties before and after the corners, among them a second list) give exactly the arrays an
independent writer stored, triangulated polygon by polygon in file order."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest

from dtviewer.core import meshio
from dtviewer.core.meshio import MeshError, MeshWarning, load_mesh
from test_meshio_polygons import expected_triangles as fan

STRUCT = {"uchar": "B", "char": "b", "ushort": "H", "short": "h", "int": "i", "uint": "I", "float": "f",
          "double": "d"}


def random_mesh(rng, n_vertices, n_polygons, sizes=(3, 4, 5, 6, 8)):
    V = rng.normal(size=(n_vertices, 3)).astype(np.float32).astype(np.float64)
    polygons = [rng.choice(n_vertices, size=int(rng.choice(sizes)), replace=False).tolist()
                for _ in range(n_polygons)]
    return V, polygons


def write_ply(path, V, polygons, fmt, *, count="uchar", index="int", extras=False, rng=None):
    """A PLY written record by record with struct (or as text), independently of the reader.  With
    ``extras`` the faces also carry a uchar before the corners and, after them, a list of 0..3 floats
    and a short; the vertices a normal's x."""
    head = [f"ply\nformat {fmt} 1.0\ncomment random polygons\nelement vertex {len(V)}\n"
            "property float x\nproperty float y\nproperty float z\n"]
    if extras:
        head.append("property float nx\n")
    head.append(f"element face {len(polygons)}\n")
    if extras:
        head.append("property uchar red\n")
    head.append(f"property list {count} {index} vertex_indices\n")
    if extras:
        head.append("property list uchar float texcoord\nproperty short flag\n")
    head.append("end_header\n")
    extra = [(int(rng.integers(256)), rng.random(int(rng.integers(4))).astype(np.float32).tolist(),
              int(rng.integers(-300, 300))) for _ in polygons] if extras else [None] * len(polygons)
    if fmt == "ascii":
        lines = [" ".join(repr(c) for c in v) + (" 0.5" if extras else "") for v in V.tolist()]
        for p, e in zip(polygons, extra):
            rec = f"{len(p)} " + " ".join(map(str, p))
            if e is not None:
                rec = f"{e[0]} {rec} {len(e[1])} " + "".join(f"{t!r} " for t in e[1]) + str(e[2])
            lines.append(rec)
        body = ("\n".join(lines) + "\n").encode()
    else:
        o = "<" if fmt == "binary_little_endian" else ">"
        body = b"".join(struct.pack(o + ("4f" if extras else "3f"), *v, *([0.5] if extras else []))
                        for v in V.tolist())
        for p, e in zip(polygons, extra):
            rec = struct.pack(f"{o}{STRUCT[count]}{len(p)}{STRUCT[index]}", len(p), *p)
            if e is not None:
                rec = struct.pack(o + "B", e[0]) + rec + struct.pack(f"{o}B{len(e[1])}fh", len(e[1]), *e[1], e[2])
            body += rec
    path.write_bytes("".join(head).encode() + body)
    return path


def write_off(path, V, polygons):
    path.write_text(f"OFF\n{len(V)} {len(polygons)} 0\n" + "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
                    + "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in polygons))
    return path


def load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        return load_mesh(path, validate=False)


FORMATS = ["ascii", "binary_little_endian", "binary_big_endian"]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("count, index", [("uchar", "int"), ("uchar", "uint"), ("int", "int"), ("ushort", "uint")])
@pytest.mark.parametrize("extras", [False, True], ids=["plain", "extras"])
def test_random_mixed_polygons_round_trip_exactly(tmp_path, fmt, count, index, extras):
    rng = np.random.default_rng(abs(hash((fmt, count, index, extras))) % 2 ** 32)
    V, polygons = random_mesh(rng, 300, 1000)
    m = load(write_ply(tmp_path / "mixed.ply", V, polygons, fmt, count=count, index=index, extras=extras, rng=rng))
    assert m.faces.dtype == np.int64 and m.vertices.dtype == np.float64
    assert np.array_equal(m.faces, fan(polygons))
    assert np.array_equal(m.vertices, V)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("size", [3, 4, 6])
@pytest.mark.parametrize("extras", [False, True], ids=["plain", "extras"])
def test_one_polygon_size_throughout_round_trips_exactly(tmp_path, fmt, size, extras):
    """All triangles, all quads, all hexagons: the records are one array (when the extra list's
    lengths vary too they are not, and are read record start by record start)."""
    rng = np.random.default_rng(size)
    V, polygons = random_mesh(rng, 200, 700, sizes=(size,))
    m = load(write_ply(tmp_path / "same.ply", V, polygons, fmt, extras=extras, rng=rng))
    assert np.array_equal(m.faces, fan(polygons))
    assert np.array_equal(m.vertices, V)


@pytest.mark.parametrize("kind", ["ascii", "binary_little_endian", "binary_big_endian", "off"])
@pytest.mark.parametrize("sizes", [(4,), (3, 4), (3, 5, 7)], ids=["quads", "tri-quad", "mixed"])
def test_polygon_files_are_parsed_once_and_never_by_trimesh(tmp_path, monkeypatch, kind, sizes):
    import trimesh

    rng = np.random.default_rng(len(sizes))
    V, polygons = random_mesh(rng, 50, 120, sizes)
    path = (write_off(tmp_path / "p.off", V, polygons) if kind == "off" else
            write_ply(tmp_path / "p.ply", V, polygons, kind))
    reader = "_read_off_polygons" if kind == "off" else "_read_ply_polygons"
    calls = []
    real = getattr(meshio, reader)
    monkeypatch.setattr(meshio, reader, lambda p, *data: calls.append(p) or real(p, *data))

    loads = []
    real_load = trimesh.load
    monkeypatch.setattr(trimesh, "load", lambda *a, **k: loads.append(a) or real_load(*a, **k))
    m = load(path)
    assert calls == [path] and loads == []
    assert np.array_equal(m.faces, fan(polygons)) and np.array_equal(m.vertices, V)


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_triangle_ply_with_per_face_texture_coordinates_keeps_its_vertices(tmp_path, fmt):
    """Per-face texture coordinates (6 floats a triangle) are not a reason to split the vertices:
    the file's vertices and triangles are what is read (trimesh splits a vertex per distinct UV,
    which changed the vertex count and order)."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float64)
    F = [[0, 1, 2], [0, 2, 3]]
    uv = [[0, 0, 1, 0, 1, 1], [0.5, 0.5, 0.25, 0.25, 0.125, 0.75]]
    head = (f"ply\nformat {fmt} 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 2\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\n"
            "end_header\n").encode()
    if fmt == "ascii":
        body = ("".join(f"{x} {y} {z}\n" for x, y, z in V.tolist())
                + "".join(f"3 {a} {b} {c} 6 " + " ".join(map(str, t)) + "\n" for (a, b, c), t in zip(F, uv))).encode()
    else:
        o = "<" if fmt == "binary_little_endian" else ">"
        body = b"".join(struct.pack(o + "3f", *v) for v in V.tolist())
        body += b"".join(struct.pack(o + "B3iB6f", 3, *f, 6, *t) for f, t in zip(F, uv))
    path = tmp_path / "uv.ply"
    path.write_bytes(head + body)
    m = load_mesh(path)
    assert np.array_equal(m.vertices, V) and np.array_equal(m.faces, np.array(F))


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("damage", ["truncated", "long-list", "trailing"])
def test_damaged_mixed_binary_polygons_are_mesh_errors_naming_the_file(tmp_path, fmt, damage):
    rng = np.random.default_rng(7)
    V, polygons = random_mesh(rng, 40, 60)
    path = write_ply(tmp_path / "bad.ply", V, polygons, fmt)
    data = bytearray(path.read_bytes())
    if damage == "truncated":
        del data[-9:]
    elif damage == "trailing":
        data += b"\0" * 5
    else:                                   # the last polygon's length says 200 corners
        at = len(data) - 1 - 4 * len(polygons[-1])
        assert data[at] == len(polygons[-1])
        data[at] = 200
    path.write_bytes(bytes(data))
    with pytest.raises(MeshError, match=str(path).replace("\\", "\\\\")):
        load_mesh(path)


def test_a_word_that_is_no_number_in_an_ascii_ply_is_named_as_damage(tmp_path):
    """trimesh fails on it too; the message is the file-order reader's (what is wrong with the
    data), not trimesh's generic one."""
    import pytest

    from dtviewer.core.meshio import MeshError, load_mesh

    path = tmp_path / "bad.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 zz 0\n0 1 0\n3 0 1 2\n")
    with pytest.raises(MeshError, match=r"bad\.ply: the PLY data does not match its header: its values cannot "
                                        r"be read as the header declares them .*; the file is truncated or damaged"):
        load_mesh(path)
