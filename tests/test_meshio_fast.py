"""The vectorized OBJ reader and writer (dtviewer.core.meshio) give what the reference paths give:
trimesh's reader, and ``%``-formatting's text byte for byte."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dtviewer.core.meshio import (MeshError, format_g9, load_mesh, load_poses, obj_face_text,
                                  obj_vertex_text, parse_obj_fast, write_obj)
from meshes import bend_twist, cylinder


def _trimesh_arrays(path):
    m = trimesh.load(str(path), process=False, maintain_order=True)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_g9_formatting_is_printf_byte_for_byte(rng):
    values = np.concatenate([
        rng.normal(size=20000), rng.normal(size=3000) * 1e-5, rng.normal(size=3000) * 1e9,
        rng.normal(size=2000) * 1e-30, rng.normal(size=2000) * 1e30, rng.uniform(-1, 1, 2000) * 1e-4,
        [0.0, -0.0, 1.0, -1.0, 10.0, 100.0, 1e-4, 1e-5, 9.9999999e8, 1e9, 123456789.0, 1.001953125,
         0.5, 3.4e38, -3.4e38, 1.2e-38, 1e-45, 99999.9961, 0.000123456791]]).astype(np.float32)
    G = format_g9(values)
    got = [row[row != 0].tobytes().decode() for row in G]
    want = ["%.9g" % float(v) for v in values]
    assert got == want
    # and every text reads back as exactly the float32 value
    assert np.array_equal(np.array(got, dtype=np.float64).astype(np.float32), values)
    # the OBJ writer's faster layout of the same text: mixed magnitudes (some in scientific
    # notation), values below 10 (the units digit alone), larger ones (several integer digits)
    for V in (values, rng.uniform(-1, 1, 3000), rng.uniform(-9.99, 9.99, 3000) * 1e-3,
              rng.uniform(-1e8, 1e8, 3000), rng.normal(size=3000) * 100):
        V = np.asarray(V, np.float32)[: len(V) // 3 * 3].reshape(-1, 3)
        assert obj_vertex_text(V) == (("v %.9g %.9g %.9g\n" * len(V)) % tuple(V.astype(float).ravel().tolist())).encode()


def test_obj_text_equals_percent_formatting(rng):
    V = (rng.normal(size=(500, 3)) * [1, 10, 0.01]).astype(np.float32)
    F = rng.integers(0, 500, size=(900, 3))
    assert obj_vertex_text(V) == (("v %.9g %.9g %.9g\n" * len(V)) % tuple(V.astype(float).ravel().tolist())).encode()
    assert obj_face_text(F) == (("f %d %d %d\n" * len(F)) % tuple((F + 1).ravel().tolist())).encode()
    assert obj_face_text(F, True) == (("f %d//%d %d//%d %d//%d\n" * len(F))
                                      % tuple(np.repeat(F + 1, 2, axis=1).ravel().tolist())).encode()
    # values %.9g would write with a three-digit exponent, and non-finite ones, keep printf's text
    odd = np.array([[1e200, -1e-200, 1.0], [np.inf, np.nan, 0.0]])
    assert obj_vertex_text(odd) == b"v 1e+200 -1e-200 1\nv inf nan 0\n"


def test_fast_reader_equals_trimesh_on_the_paper_meshes(horse_camel_dir):
    for name in ("horse-reference.obj", "horse-03.obj", "camel-reference.obj"):
        path = horse_camel_dir / name
        fast = parse_obj_fast(path.read_bytes())
        assert fast is not None
        V, F = _trimesh_arrays(path)
        np.testing.assert_array_equal(fast[0], V)
        np.testing.assert_array_equal(fast[1], F)


@pytest.mark.parametrize("variant", ["plain", "slashes", "crlf", "groups", "texcoords"])
def test_fast_reader_equals_trimesh_on_variants(tmp_path, variant):
    V, F = cylinder(8, 5)
    lines = ["# a comment", "mtllib x.mtl"] if variant != "plain" else []
    if variant == "groups":
        lines += ["o body", "g part"]
    lines += ["v %.17g %.17g %.17g" % tuple(v) for v in V]
    if variant in ("slashes", "texcoords"):
        lines += ["vn 0 0 1"] * len(V)
    if variant == "texcoords":
        lines += ["vt 0.5 0.5"] * len(V)
        lines += ["s off", "usemtl skin"]
        lines += [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in F + 1]
    elif variant == "slashes":
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in F + 1]
    else:
        lines += ["f %d %d %d" % tuple(f) for f in F + 1]
    path = tmp_path / "m.obj"
    path.write_bytes(("\r\n" if variant == "crlf" else "\n").join(lines).encode() + b"\n")
    fast = parse_obj_fast(path.read_bytes())
    assert fast is not None
    np.testing.assert_array_equal(fast[0], V)
    np.testing.assert_array_equal(fast[1], F)
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.vertices, V)
    np.testing.assert_array_equal(mesh.faces, F)


@pytest.mark.parametrize("body, faces", [
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", [[0, 1, 2], [2, 3, 0]]),      # a quad
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf -3 -2 -1\nv 0 1 0\nf 1/-1 -2 -1/2/-1 -4\n",        # relative indices
     [[0, 1, 2], [0, 2, 3], [3, 0, 0]]),
])
def test_fast_reader_reads_polygons_and_relative_indices(body, faces):
    assert parse_obj_fast(body.encode())[1].tolist() == faces


@pytest.mark.parametrize("body", [
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nf -4 -2 -1\n",                     # before the first vertex
    "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 1 1 0 1 0 0\nf 1 2 3\n",     # vertex colours
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3 # end comment\n",
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nl 1 2\n",                # a polyline
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 0 1 2\n",                        # 0-based: not OBJ
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 7\n",                        # beyond the vertex list
])
def test_fast_reader_leaves_the_unusual_cases_to_trimesh(body):
    assert parse_obj_fast(body.encode()) is None


def test_quads_still_load_through_trimesh(tmp_path):
    path = tmp_path / "q.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    with pytest.warns(UserWarning, match="triangulated"):
        mesh = load_mesh(path)
    assert mesh.faces.shape == (2, 3)


def test_write_then_read_is_exact_and_pose_faces_are_checked(tmp_path):
    V, F = cylinder(10, 6)
    write_obj(tmp_path / "ref.obj", V.astype(np.float32), F)
    ref = load_mesh(tmp_path / "ref.obj")
    np.testing.assert_array_equal(ref.vertices.astype(np.float32), V.astype(np.float32))
    poses = [bend_twist(V, a, a).astype(np.float32) for a in (0.2, 0.4, 0.6)]
    for i, P in enumerate(poses):
        write_obj(tmp_path / f"p{i}.obj", P, F)
    seq = load_poses([tmp_path / f"p{i}.obj" for i in range(3)], ref)
    np.testing.assert_array_equal(seq.vertices.astype(np.float32), np.stack(poses))
    # a later pose whose faces differ is refused, though earlier ones had the reference's face text
    G = F.copy()
    G[3] = G[3, ::-1]
    write_obj(tmp_path / "bad.obj", poses[0], G)
    with pytest.raises(MeshError, match="faces differ"):
        load_poses([tmp_path / "p0.obj", tmp_path / "bad.obj"], ref)


def test_fast_reader_on_interleaved_lines_and_mixed_face_forms(tmp_path):
    V, F = cylinder(6, 3)
    lines = []
    for i, v in enumerate(V):                       # v and vn interleaved, faces in two blocks
        lines += ["v %.17g %.17g %.17g" % tuple(v), "vn 0 0 1"]
    half = len(F) // 2
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in F[:half] + 1] + ["g second"]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in F[half:] + 1]
    fast = parse_obj_fast(("\n".join(lines)).encode())      # no newline at the end
    assert fast is not None
    np.testing.assert_array_equal(fast[0], V)
    np.testing.assert_array_equal(fast[1], F)
    # the corner forms differ between lines: each corner's vertex is its first number
    mixed = lines[:-1] + ["f %d/%d/%d %d/%d/%d %d/%d/%d" % tuple(np.repeat(F[-1] + 1, 3))]
    np.testing.assert_array_equal(parse_obj_fast(("\n".join(mixed)).encode())[1], F)
    assert parse_obj_fast(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nfo 1 2 3\n") is None


@pytest.mark.parametrize("fmt", ["%15.9f", "%12.6f", "%+10.3f", "%8.1f", "%20.12f", "%9.4f"])
@pytest.mark.parametrize("crlf", [False, True])
def test_fixed_width_vertex_columns_read_as_float_reads_them(rng, fmt, crlf):
    """The column reader of %15.9f-style vertex lines gives float()'s values bit for bit."""
    from dtviewer.core.meshio import _fixed_width_floats

    for scale in (1e-3, 1.0, 10.0, 1e3):
        X = rng.normal(size=(200, 3)) * scale
        X[0] = [-0.0, 0.0, 1.0]
        lines = [" " + " ".join(fmt % v for v in row) + ("\r" if crlf else "") for row in X]
        text = "\n".join(lines).encode()
        got = _fixed_width_floats(text, len(X))
        want = np.array(list(map(float, text.split())))
        columns = len({len(line) for line in lines}) == 1 and len({line.find(".") for line in lines}) == 1
        digits = max(sum(ch.isdigit() for ch in tok) for tok in text.decode().split())
        if columns and digits <= 15:
            assert got is not None
        else:
            assert got is None                 # not columns, or more than 15 digits: left to float()
            continue
        assert np.array_equal(got.view(np.int64), want.view(np.int64))


@pytest.mark.parametrize("rows", [
    [" 1.5 -2.5  3.5", " 1.5 --2.5 3.5"], [" 1.5 - 2.5 3.5", " 1.5 -22.5 3.5"], [" 1.5 2.5 3.5", " 1.5 2.5 3e5"],
    [" 1.5 2-5 3.5", " 1.5 2.5 3.5"], [" 1.5 2.5 3.5", " 1.5 2.53.5 "], ["  .5  .5  .5", "  5.  5.  5."],
    [" 1.5 2.5 3.5", " 1.5 2.5 3.5 4.5"], [" 1.5 2.5 3.5", " 1.5 2.5 3.x"], [" 1.5\r2.5 3.5", " 1.5 2.5 3.5"]])
def test_the_column_reader_leaves_what_is_not_plain_columns_to_float(rows):
    from dtviewer.core.meshio import _fixed_width_floats

    assert _fixed_width_floats("\n".join(rows).encode(), len(rows)) is None


def test_integer_fields_read_as_int_reads_them(rng):
    from dtviewer.core.meshio import _parse_numbers

    values = rng.integers(0, 10 ** 9, 5000)
    seps = rng.choice([" ", "  ", "\t", "\n", "\r\n"], 5000)
    text = "".join(f"{v}{s}" for v, s in zip(values, seps)).encode()
    got = _parse_numbers(text, np.int64)
    assert got.dtype == np.int64 and got.tolist() == [int(t) for t in text.split()]
    assert _parse_numbers(b"1 2.5 3", np.int64) is None and _parse_numbers(b"1 x 3", np.int64) is None


def test_a_face_index_too_large_for_int64_is_refused_by_the_fast_reader():
    text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n"
    assert parse_obj_fast(text) is None
    assert parse_obj_fast(text.replace(b"99999999999999999999999", b"3"))[1].tolist() == [[0, 1, 2]]
