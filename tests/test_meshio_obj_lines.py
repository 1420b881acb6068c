"""The OBJ readers check every line, not only the totals: face corners written differently from
line to line (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``), vertex lines with more or fewer numbers
than three, and faces of other sizes add up to plausible totals but would put every number after
them into the wrong vertex or corner.  Exact answers: the faces and vertices read are the ones
written, or the file is refused."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dtviewer.core.meshio import (MeshError, MeshWarning, fan_triangles, _parse_obj_text, _read_obj_lines,
                                  clean_obj, load_mesh, parse_obj_fast)

#: three triangles of three objects, written v/vt, v and v/vt/vn
MIXED_CORNERS = b"""o A
v 0 0 0
v 1 0 0
v 0 1 0
vt 0 0
vt 1 0
vt 0 1
f 1/1 2/2 3/3
o B
v 2 0 0
v 3 0 0
v 2 1 0
f 4 5 6
o C
v 4 0 0
v 5 0 0
v 4 1 0
vt 0 0
vt 1 0
vt 0 1
vn 0 0 1
f 7/4/1 8/5/1 9/6/1
"""


def test_fast_reader_reads_corners_written_differently_per_object():
    V, F, _ = parse_obj_fast(MIXED_CORNERS)
    assert F.tolist() == [[0, 1, 2], [3, 4, 5], [6, 7, 8]]
    assert V.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [3, 0, 0], [2, 1, 0],
                          [4, 0, 0], [5, 0, 0], [4, 1, 0]]


def test_fast_reader_reads_corners_written_differently_within_a_face():
    text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2//1 3/1\nf 2 4/1 3//1\n"
    assert parse_obj_fast(text)[1].tolist() == [[0, 1, 2], [1, 3, 2]]


CUBE = [f"v {x} {y} {z}" for x in (0, 1) for y in (0, 1) for z in (0, 1)]


def test_fast_reader_reads_a_quad_of_mixed_corners_as_the_line_reader():
    text = ("\n".join(CUBE + ["vt 0 0"] * 4 + ["vn 0 0 1"] * 4
                      + ["f 1/1/1 4//4 3/3 2/2", "f 5/1/1 6/2/2 7/3/3"]) + "\n").encode()
    assert parse_obj_fast(text)[1].tolist() == [[0, 3, 2], [2, 1, 0], [4, 5, 6]]
    assert fan_triangles(*_read_obj_lines(text, "m.obj")[1:]).tolist() == [[0, 3, 2], [2, 1, 0], [4, 5, 6]]


@pytest.mark.parametrize("lines", [
    # a quad then a two-corner face: six corners, two "triangles"
    CUBE + ["f 1 4 3 2", "f 5 6"],
    # a vertex with two numbers then one with four: the totals are those of two vertices of three
    CUBE[:6] + ["v 1 1", "v 1 1 1 1", "f 1 2 3", "f 2 4 5"],
    # a corner that starts with its texture index
    CUBE + ["vt 0 0", "f /1/1 2/1 3/1", "f 1/1 2/1 3/1"],
    # a group line continued on the next: its 'f' is no face to the line reader
    CUBE + ["g a \\", "f 1 2 3", "f 1 2 3 4"],
    # a minus inside a corner's number
    CUBE + ["f 1 2-1 3 4"],
], ids=["quad-then-two-corners", "short-then-long-vertex", "corner-without-vertex", "continued-line",
        "minus-inside"])
def test_fast_reader_leaves_lines_that_differ(lines):
    assert parse_obj_fast(("\n".join(lines) + "\n").encode()) is None


# ---------------------------------------------------------------------------
# the careful reader (the lines the fast one leaves) and load_mesh


def _write(tmp_path, lines, name="m.obj"):
    path = tmp_path / name
    path.write_bytes(("\n".join(lines) + "\n").encode())
    return path


def test_quad_of_mixed_corners_reads_as_its_two_triangles(tmp_path):
    path = _write(tmp_path, CUBE + ["vt 0 0"] * 4 + ["vn 0 0 1"] * 4 + ["f 1/1/1 4//4 3/3 2/2", "f 5/1/1 6/2/2 7/3/3"])
    with pytest.warns(MeshWarning, match="triangulated"):
        m = load_mesh(path)
    assert m.faces.tolist() == [[0, 3, 2], [2, 1, 0], [4, 5, 6]]
    assert m.vertices.tolist() == [[float(c) for c in line.split()[1:]] for line in CUBE]


@pytest.mark.parametrize("lines, line, what", [
    (CUBE + ["f 1 4 3 2", "f 5 6", "f 5 6 7"], 10, "a face of 2 corners"),
    (CUBE[:6] + ["v 1 1", "v 1 1 1 1", "f 1 2 3", "f 2 4 5"], 7, "a vertex with 2 numbers"),
    (CUBE + ["f 1 2 3 4", "f 1 2 99"], 10, "uses vertex 99, but the file has 8 vertices"),
    (CUBE + ["f 1 2 3 4", "f 1 2 x"], 10, "not a whole number"),
], ids=["two-corner-face", "short-vertex", "index-beyond", "word-index"])
def test_lines_that_would_be_misread_are_refused_naming_the_line(tmp_path, lines, line, what):
    path = _write(tmp_path, lines)
    with pytest.raises(MeshError, match=rf"{re.escape(str(path))}: line {line} \(.*\) .*{re.escape(what)}"):
        load_mesh(path)


def test_quads_with_uvs_keep_a_vertex_no_face_uses(tmp_path):
    """The same mesh with and without texture coordinates reads the same: seven vertices, the
    stray one kept (with its warning), the quads' triangles in file order."""
    vertices = ["v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0", "v 2 0 0", "v 2 1 0", "v 9 9 9"]
    with_uv = _write(tmp_path, vertices + ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "vn 0 0 1",
                                           "f 1/1/1 2/2/1 3/3/1 4/4/1", "f 2/1/1 5/2/1 6/3/1 3/4/1"], "uv.obj")
    plain = _write(tmp_path, vertices + ["f 1 2 3 4", "f 2 5 6 3"], "plain.obj")
    for path in (with_uv, plain):
        with pytest.warns(MeshWarning) as seen:
            m = load_mesh(path)
        assert m.vertices.tolist() == [[float(c) for c in v.split()[1:]] for v in vertices]
        assert m.faces.tolist() == [[0, 1, 2], [2, 3, 0], [1, 4, 5], [5, 2, 1]]
        assert any("not used by any face" in str(w.message) for w in seen)


# ---------------------------------------------------------------------------
# property: random valid OBJ files read as written, by the fast reader (or it leaves them) and
# by the careful one

_STYLES = ("v", "v/vt", "v//vn", "v/vt/vn")


@st.composite
def obj_files(draw):
    """``(text, vertices, corner counts, 0-based corners)`` of a random valid OBJ file: objects of
    vertices then faces (indices absolute or relative to the vertices before the line), corners
    in any of the four forms, per face or per corner, comments, colours or w, CRLF, tabs; half of
    them of x y z vertices without end-of-line comments (triangles, quads, n-gons, mixed; absolute
    or relative), the files the fast reader takes (the fourth item says whether it is one)."""
    crlf = draw(st.booleans())
    plain = draw(st.booleans())                   # what the fast reader takes: x y z, no comment after
    triangles_only = draw(st.booleans())
    quads_only = not triangles_only and draw(st.booleans())
    lines, V, counts, corners = [], [], [], []
    if draw(st.booleans()):
        lines.append("# exported")
    for obj in range(draw(st.integers(1, 3))):
        lines.append(f"o part{obj}")
        for _ in range(draw(st.integers(3, 6))):
            xyz = draw(st.lists(st.floats(-1e6, 1e6, allow_nan=False, width=32), min_size=3, max_size=3))
            extra = "" if plain else draw(st.sampled_from(["", " 1.0", " 0.5 0.25 1", " 1 0.5 0.25 1"]))
            V.append(xyz)
            sep = draw(st.sampled_from([" ", "\t", "  "]))
            lines.append("v" + sep + sep.join(repr(float(c)) for c in xyz) + extra
                         + ("" if plain else draw(st.sampled_from(["", " # tip", "  "]))))
        lines += ["vt 0.5 0.5", "vn 0 0 1"]
        for _ in range(draw(st.integers(1, 4))):
            n = 3 if triangles_only else 4 if quads_only else draw(st.integers(3, 6))
            face = draw(st.lists(st.integers(0, len(V) - 1), min_size=n, max_size=n))
            per_corner = draw(st.booleans())
            style = draw(st.sampled_from(_STYLES))
            relative = draw(st.booleans())
            words = []
            for c in face:
                s = draw(st.sampled_from(_STYLES)) if per_corner else style
                k = c - len(V) if relative else c + 1
                words.append(s.replace("vt", "-1" if relative else "1").replace("vn", "1").replace("v", str(k), 1))
            lines.append("f " + " ".join(words))
            counts.append(n)
            corners += face
    text = ("\r\n" if crlf else "\n").join(lines) + "\n"
    return text.encode(), np.array(V, np.float64), np.array(counts), np.array(corners), plain


@settings(max_examples=200, deadline=None, database=None)
@given(obj_files())
def test_random_valid_obj_files_read_as_written(tmp_path_factory, case):
    data, V, counts, corners, plain = case
    want_F = fan_triangles(counts, corners)
    careful = _read_obj_lines(clean_obj(data), "m.obj")
    np.testing.assert_array_equal(careful[0], V)
    careful_F = fan_triangles(*careful[1:]) if (careful[1] != 3).any() else careful[2].reshape(-1, 3)
    np.testing.assert_array_equal(careful_F, want_F)
    fast = _parse_obj_text(data)[0]
    assert fast is not None or not plain          # plain files (polygons too) are the fast reader's
    if fast is not None:                          # the fast reader reads it as the line reader, bit for bit
        assert fast[0].dtype == careful[0].dtype and fast[1].dtype == careful_F.dtype
        assert np.array_equal(fast[0], careful[0]) and np.array_equal(fast[1], careful_F)
        assert fast[0].tobytes() == careful[0].tobytes()
        # a pose whose face lines are the same bytes has the same faces without parsing them
        again = parse_obj_fast(data.replace(b"\nv ", b"\nv  "), (fast[2], fast[1]))
        if again is not None:
            assert again[1] is fast[1] or b"-" in fast[2]
            np.testing.assert_array_equal(again[1], careful_F)
    path = tmp_path_factory.mktemp("obj") / "m.obj"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        m = load_mesh(path, validate=False)
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.faces, want_F)


@pytest.mark.parametrize("end", ["\r", "\n", "\r\n"], ids=["CR", "LF", "CRLF"])
@pytest.mark.parametrize("faces", [["f 1 2 3", "f 2 4 3"], ["f 1 2 4 3"]], ids=["triangles", "quad"])
def test_any_line_end_reads_the_same(tmp_path, end, faces):
    """Old Mac files end their lines with CR alone."""
    path = tmp_path / "m.obj"
    path.write_bytes(end.join(["# old", "v 0 0 0", "v 1 0 0", "v 0 1 0", "v 1 1 0"] + faces).encode() + end.encode())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        m = load_mesh(path)
    assert m.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    assert m.faces.tolist() == ([[0, 1, 2], [1, 3, 2]] if len(faces) == 2 else [[0, 1, 3], [3, 2, 0]])


def test_quad_poses_are_read_vectorized_and_their_face_lines_compared(tmp_path, monkeypatch):
    """A quad pose sequence: the reference and the first pose have their polygons parsed, the next
    poses' face lines are the first's bytes, so their faces are the reference's without parsing."""
    from dtviewer.core import meshio

    faces = ["f 1/1 2/2 3/3 4/4", "f 2/1 5/2 6/3 3/4", "f 4/1 3/2 6/3 7/4 8/1"]
    grid = [(0, 0), (1, 0), (1, 1), (0, 1), (2, 0), (2, 1), (1.5, 2), (0.5, 2)]
    def write(name, z):
        return _write(tmp_path, [f"v {x} {y} {z}" for x, y in grid] + ["vt 0 0"] * 4 + faces, name)

    ref = write("ref.obj", 0)
    poses = [write(f"pose{k}.obj", k + 1) for k in range(3)]
    parsed = []
    real = meshio._words_of_lines
    monkeypatch.setattr(meshio, "_words_of_lines", lambda *a: parsed.append(1) or real(*a))
    monkeypatch.setattr(meshio, "_read_obj_lines", None)          # no pose goes line by line
    with pytest.warns(MeshWarning, match=r"triangulated \(3 faces in the file became 7 triangles\)"):
        reference = load_mesh(ref)
    assert reference.faces.tolist() == [[0, 1, 2], [2, 3, 0], [1, 4, 5], [5, 2, 1],
                                        [3, 2, 5], [3, 5, 6], [3, 6, 7]]
    seq = meshio.load_poses(poses, reference)
    assert len(parsed) == 2                        # the reference and the first pose
    assert seq.vertices.tolist() == [[[x, y, k + 1] for x, y in grid] for k in range(3)]


@pytest.mark.parametrize("lines, said", [
    (CUBE[:3] + ["F 1 2 3", "F 1 3 2"] * 60,
     "no triangle mesh (no faces: no 'f' lines); the file has 120 'F' lines; OBJ keywords are lower case: write 'f' for 'F'."),
    ([v.upper() for v in CUBE[:3]] + ["F 1 2 3", "vt 0 0"],
     "(no vertices and no faces: no 'v' or 'f' lines); the file has 3 'V' lines, 1 'F' line; OBJ keywords are lower case: "
     "write 'f' for 'F' and 'v' for 'V'."),
    (CUBE[:3] + ["face 1 2 3", "tri 1 2 3", "tri 2 3 1", "g part", "usemtl skin"],
     "(no faces: no 'f' lines); the file has 2 'tri' lines, 1 'face' line, keywords OBJ does not have; check that the "
     "file is an OBJ mesh"),
    (CUBE[:3] + ["vt 0 0", "g part"], "(no faces: no 'f' lines); check that it is a non-empty triangle mesh."),
], ids=["upper-F", "upper-V-and-F", "unknown-keywords", "only-known"])
def test_a_file_without_faces_names_the_unknown_keywords_it_has(tmp_path, lines, said):
    path = _write(tmp_path, lines)
    with pytest.raises(MeshError) as err:
        load_mesh(path)
    assert str(err.value).startswith(f"{path}: the file holds no triangle mesh")
    assert said in str(err.value)


@pytest.mark.parametrize("lines, line, key", [
    (CUBE + ["f 1 2 3", "F 1 3 4", "f 5 6 7"], 10, "F"),
    (CUBE + ["f 1 2 3 4", "f 5 6 7 8", "Fo 1 2 5"], 11, "Fo"),
    (CUBE[:3] + ["V 1 1 1"] + CUBE[3:] + ["f 1 2 3", "f 4 5 6"], 4, "V"),
    (CUBE + ["vt 0 0", "f 1/1 2/1 3/1", "  F 2/1 \\", "3/1 4/1"], 11, "F"),
], ids=["F-among-f", "Fo-among-f", "V-among-v", "continued-F"])
def test_a_mesh_keyword_in_upper_case_among_lower_case_ones_is_refused_naming_the_line(tmp_path, lines, line, key):
    # read as an unknown keyword, the face (or vertex) would be left out of the mesh without a word
    path = _write(tmp_path, lines)
    text = path.read_bytes()
    assert parse_obj_fast(text) is None                      # both readers: the fast one leaves it
    with pytest.raises(MeshError) as err:
        _read_obj_lines(clean_obj(text), path)
    with pytest.raises(MeshError) as loaded:
        load_mesh(path)
    assert str(loaded.value) == str(err.value)
    said = str(err.value)
    assert said.startswith(f"{path}: line {line} ('{key} ")
    assert f"write '{key.lower()}' for '{key}'." in said
    assert "left out of the mesh" in said


def test_an_upper_case_vertex_line_names_the_other_vertices_in_plain_words(tmp_path):
    path = _write(tmp_path, CUBE[:3] + ["V 1 1 1"] + CUBE[3:] + ["f 1 2 3"])
    with pytest.raises(MeshError) as err:
        load_mesh(path)
    assert str(err.value) == (f"{path}: line 4 ('V 1 1 1') is a 'V' line, a keyword OBJ does not have (its "
                              "keywords are lower case, and the file's other vertices are 'v' lines): read as it "
                              "is, this vertex would be left out of the mesh; write 'v' for 'V'.")


@pytest.mark.parametrize("faces", [
    ["f\\", "1 2 3 4"],
    ["f 1 2 \\", "3 4", "f 5 6 7"],
    ["f 1 2 3", "f 1 \\", "  2 \\", "3 4 5", "f\t5 6 7 8"],
    ["fo 1 2 3 4", "f 5 6 \\", "7 8"],
    ["f 2 3 4 \\", "", "f 5 6 7 8 1"],
], ids=["keyword-alone", "quad-then-triangle", "over-three-lines", "fo-and-continued", "blank-continuation"])
@pytest.mark.parametrize("end", ["\n", "\r\n"], ids=["lf", "crlf"])
def test_triangulation_note_counts_the_faces_continued_over_lines(tmp_path, faces, end):
    # the faces as statements (a line ending with '\' goes on with the next), counted independently
    statements, current = [], ""
    for line in faces:
        current += line.rstrip().removesuffix("\\") + " " if line.rstrip().endswith("\\") else line
        if not line.rstrip().endswith("\\"):
            statements.append(current.split())
            current = ""
    polygons = [[int(c) - 1 for c in words[1:]] for words in statements]
    triangles = sum(len(p) - 2 for p in polygons)
    said = rf"\({len(polygons)} faces in the file became {triangles} triangles\)"
    path = tmp_path / "m.obj"
    path.write_bytes(end.join(CUBE + faces).encode() + end.encode())
    with pytest.warns(MeshWarning, match=said):
        m = load_mesh(path)
    assert m.faces.tolist() == fan_triangles([len(p) for p in polygons], sum(polygons, [])).tolist()
    # the same faces one line each, which the fast reader reads, say the same
    flat = tmp_path / "flat.obj"
    flat.write_bytes(("\n".join(CUBE + [" ".join(["f"] + w[1:]) for w in statements]) + "\n").encode())
    assert parse_obj_fast(flat.read_bytes()) is not None
    with pytest.warns(MeshWarning, match=said):
        assert load_mesh(flat).faces.tolist() == m.faces.tolist()


def _statements(text: str) -> list[list[str]]:
    """The words of each statement of an OBJ text, read independently of dtviewer's readers: a
    line ending with '\\' goes on with the next, '#' starts a comment."""
    out, current = [], ""
    for line in text.replace("\r\n", "\n").replace("\r", "\n").split("\n"):
        line = line.split("#", 1)[0]
        if line.rstrip().endswith("\\"):
            current += line.rstrip()[:-1] + " "
            continue
        out.append((current + line).split())
        current = ""
    return [w for w in out if w]


def _independent(text: str) -> tuple[list, list]:
    """Vertices and 0-based polygons of an OBJ text: a negative corner counts back from the last
    vertex before its face."""
    V, polygons = [], []
    for words in _statements(text):
        if words[0] == "v":
            V.append([float(x) for x in words[1:4]])
        elif words[0] in ("f", "fo"):
            k = [int(w.split("/")[0]) for w in words[1:]]
            polygons.append([len(V) + c if c < 0 else c - 1 for c in k])
    return V, polygons


@pytest.mark.parametrize("faces", [
    ["f -5 -4 -3/1\\", "-2 -1"],                     # the corners after the '\' were dropped
    ["f -5/1 -4//1 \\", "-3/1/1 -2 -1"],
    ["fo -3 -2 -1", "fo -5 -4 -3 -2"],               # the old 'fo' faces
    ["f 1 -4 \\", "  -3\\", "-1"],
], ids=["slash-then-backslash", "backslash-word", "fo", "three-lines"])
def test_relative_corners_of_continued_and_fo_faces_read_as_written(tmp_path, faces):
    lines = CUBE[:5] + ["vt 0 0", "vn 0 0 1"] + faces + CUBE[5:] + ["f -3 -2 -1"]
    text = "\n".join(lines) + "\n"
    V, polygons = _independent(text)
    path = _write(tmp_path, lines)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        m = load_mesh(path)
    assert m.vertices.tolist() == V
    assert m.faces.tolist() == fan_triangles([len(p) for p in polygons], sum(polygons, [])).tolist()
    assert len(polygons) == len(faces) + 1 - sum(f.rstrip().endswith("\\") for f in faces)


def test_a_relative_corner_before_the_first_vertex_is_refused_naming_the_line(tmp_path):
    path = _write(tmp_path, CUBE[:3] + ["vt 0 0", "f -3 -2 \\", "-4/1", "v 1 1 1"])
    with pytest.raises(MeshError) as err:
        load_mesh(path)
    assert str(err.value) == (f"{path}: line 5 ('f -3 -2  -4/1') uses vertex -4, counted back from the face, but only 3 "
                              "vertices come before it; the file is truncated or its indices are off.")
