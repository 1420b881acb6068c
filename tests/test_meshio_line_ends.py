"""Files whose records are not laid out one per LF-ended line are read as their format allows:
an OFF file on one line (OFF's numbers are free-format; a face's colour runs to the end of its line,
so faces sharing a line are read when they have none, every number accounted for by the header's
counts and the faces' corner counts), and a PLY whose header lines end with CR alone (the PLY
description's "carriage-return terminated lines"; binary or ascii).  Each gives exactly the mesh its
LF version gives; what cannot be read exactly is refused, saying why."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, load_mesh
from meshes import cylinder

#: a square and a triangle: a quad, then a triangle, so the fan is checked too
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0.5, 0.25]], np.float64)
POLYS = [[0, 1, 2, 3], [1, 4, 2]]


def off_lines(polys=POLYS, vertices=V, keyword="OFF"):
    rows = [keyword, f"{len(vertices)} {len(polys)} 0"]
    rows += [" ".join(repr(float(x)) for x in v) for v in vertices]
    rows += [" ".join(map(str, [len(p), *p])) for p in polys]
    return "\n".join(rows) + "\n"


def read(path, text):
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return load_mesh(path, validate=False)


@pytest.mark.parametrize("layout", ["one-line", "keyword-line-then-one-line", "vertices-wrapped", "crlf-one-line"])
@pytest.mark.parametrize("polys", [POLYS, [[0, 1, 2], [0, 2, 3], [1, 4, 2]]], ids=["mixed", "triangles"])
def test_an_off_file_not_one_record_a_line_reads_as_its_lines_do(tmp_path, layout, polys):
    want = read(tmp_path / "lines.off", off_lines(polys))
    words = off_lines(polys).split()
    text = {"one-line": " ".join(words),
            "keyword-line-then-one-line": "OFF\n" + " ".join(words[1:]) + "\n",
            "vertices-wrapped": "OFF\n5 %d 0\n" % len(polys) + " ".join(words[4:4 + 15]) + "\n"
                                + "\n".join(" ".join(map(str, [len(p), *p])) for p in polys) + "\n",
            "crlf-one-line": " ".join(words) + "\r\n"}[layout]
    got = read(tmp_path / "m.off", text)
    np.testing.assert_array_equal(got.vertices, want.vertices)
    np.testing.assert_array_equal(got.faces, want.faces)
    np.testing.assert_array_equal(want.vertices, V)


def test_a_big_one_line_off_reads_exactly(tmp_path):
    Vc, Fc = cylinder(16, 12)
    text = off_lines([list(f) for f in Fc], Vc)
    want = read(tmp_path / "lines.off", text)
    got = read(tmp_path / "one.off", " ".join(text.split()))
    np.testing.assert_array_equal(got.vertices, want.vertices)
    np.testing.assert_array_equal(got.faces, Fc)


@pytest.mark.parametrize("case", ["colours", "truncated", "one-more-number", "COFF"])
def test_a_one_line_off_that_does_not_add_up_is_refused_saying_why(tmp_path, case):
    words = off_lines().split()
    if case == "colours":              # a colour after each face: on one line, it cannot be told apart
        words = words[:-4] + ["255", "0", "0"] + words[-4:] + ["0", "255", "0"]
    elif case == "truncated":
        words = words[:-2]
    elif case == "one-more-number":
        words = words + ["7"]
    else:
        words = ["COFF"] + words[1:4] + [w for v in V for w in [*(repr(float(x)) for x in v), "1", "0", "0", "1"]] + words[4 + 15:]
    p = tmp_path / "m.off"
    p.write_text(" ".join(words))
    with pytest.raises(MeshError) as info:
        load_mesh(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: the OFF data does not match its header: it has 0 vertex and face lines, fewer "
                          "than the header's 7, and its numbers are not exactly 5 vertices (x y z) and 2 faces "
                          "(a corner count and the corners, no colours) after the header's three counts"), msg
    assert msg.endswith("the file is truncated or damaged.")


def ply_bytes(vertices, faces, fmt="binary_little_endian", eol=b"\n", body_eol=None, index="int"):
    head = [b"ply", b"format " + fmt.encode() + b" 1.0",
            *([b"comment end_header in a comment"] if index == "int" else []),     # (trimesh takes it for the end)
            b"element vertex %d" % len(vertices), b"property float x", b"property float y", b"property float z",
            b"element face %d" % len(faces), b"property list uchar " + index.encode() + b" vertex_indices",
            b"end_header"]
    out = eol.join(head) + eol
    V32 = np.asarray(vertices, "<f4")
    if fmt == "ascii":
        e = body_eol or eol
        out += e.join(b"%r %r %r" % tuple(map(float, v)) for v in V32) + e
        out += e.join(b" ".join(b"%d" % x for x in [len(f), *f]) for f in faces) + e
        return out
    out += V32.tobytes()
    code = {"int": "i", "float": "f"}[index]
    for f in faces:
        out += struct.pack(f"<B{len(f)}{code}", len(f), *f)
    return out


def first_byte_lf():
    """Vertices whose binary body starts with a LF byte (0x0a): the body starts after the header's
    CR, not after that byte."""
    W = V.astype(np.float32).copy()
    W[0, 0] = np.frombuffer(b"\x0a\x00\x80\x3f", "<f4")[0]          # 1.0000012, its first byte 0x0a
    return W


@pytest.mark.parametrize("fmt", ["binary_little_endian", "ascii"])
@pytest.mark.parametrize("index", ["int", "float"], ids=["dtviewer-s-reader", "trimesh-s-reader"])
def test_a_ply_whose_header_lines_end_with_cr_alone_reads_as_its_lf_version(tmp_path, fmt, index):
    W = first_byte_lf()
    polys = POLYS if index == "int" else [[0, 1, 2], [0, 2, 3], [1, 4, 2]]    # (trimesh: triangles)
    want = read(tmp_path / "lf.ply", ply_bytes(W, polys, fmt, index=index))
    cr = ply_bytes(W, polys, fmt, eol=b"\r", index=index)
    assert cr.count(b"\n") == (1 if fmt != "ascii" else 0)          # binary: the body's first byte
    got = read(tmp_path / "cr.ply", cr)
    np.testing.assert_array_equal(got.vertices, want.vertices)
    np.testing.assert_array_equal(got.faces, want.faces)
    np.testing.assert_array_equal(want.vertices, W.astype(np.float64))
    np.testing.assert_array_equal(want.faces, [[0, 1, 2], [2, 3, 0], [1, 4, 2]] if index == "int"
                                  else [[0, 1, 2], [0, 2, 3], [1, 4, 2]])


def test_a_cr_header_ply_whose_data_ends_early_is_refused_by_its_header(tmp_path):
    data = ply_bytes(first_byte_lf(), POLYS, eol=b"\r")
    p = tmp_path / "short.ply"
    p.write_bytes(data[:data.index(b"\rend_header\r") + 12 + 20])     # 20 bytes of the vertices' 60
    with pytest.raises(MeshError, match=r"short\.ply: the PLY header declares 5 vertices and 2 faces, at least "
                                        r"\d+ bytes of data, but the file has \d+; it is truncated"):
        load_mesh(p)
    p.write_bytes(data[:-6])                       # into the faces: the reader finds them short
    with pytest.raises(MeshError, match=r"short\.ply: the PLY data does not match its header: the face records "
                                        r"end early; the file is truncated or damaged\."):
        load_mesh(p)
