"""The OBJ readers check every line, not only the totals: face corners written differently from
line to line (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``), vertex lines with more or fewer numbers
than three, and faces of other sizes add up to plausible totals but would put every number after
them into the wrong vertex or corner.  Exact answers: the faces and vertices read are the ones
written, or the file is refused."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import parse_obj_fast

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


@pytest.mark.parametrize("lines", [
    # a quad written with mixed corners: its corner count differs, not its slash total's divisibility
    CUBE + ["vt 0 0"] * 4 + ["vn 0 0 1"] * 4 + ["f 1/1/1 4//4 3/3 2/2", "f 5/1/1 6/2/2 7/3/3"],
    # a quad then a two-corner face: six corners, two "triangles"
    CUBE + ["f 1 4 3 2", "f 5 6"],
    # a vertex with two numbers then one with four: the totals are those of two vertices of three
    CUBE[:6] + ["v 1 1", "v 1 1 1 1", "f 1 2 3", "f 2 4 5"],
    # a corner that starts with its texture index
    CUBE + ["vt 0 0", "f /1/1 2/1 3/1", "f 1/1 2/1 3/1"],
], ids=["mixed-quad", "quad-then-two-corners", "short-then-long-vertex", "corner-without-vertex"])
def test_fast_reader_leaves_lines_that_differ(lines):
    assert parse_obj_fast(("\n".join(lines) + "\n").encode()) is None
