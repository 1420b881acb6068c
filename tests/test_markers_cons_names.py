"""Markers saved as .cons keep their names: each named pair's comment is its name as a JSON string,
read back by dtviewer; the pairs and the count are what every .cons reader reads, and markers
without names are written as before (no comments)."""

from __future__ import annotations

import numpy as np

from dtviewer.core.markers import Markers, load_markers, read_cons, save_markers


def test_names_survive_a_cons_round_trip(tmp_path):
    names = ["left ear", "", "nose # tip", 'say "hi"', "é\nnext line", "  "]
    markers = Markers(np.array([[3, 4], [5, 6], [7, 8], [9, 10], [11, 12], [13, 14]]), names)
    path = tmp_path / "m.cons"
    save_markers(path, markers)
    lines = path.read_text().splitlines()
    assert lines[0] == "6"
    assert lines[1] == '3, 4  # "left ear"' and lines[2] == "5, 6"
    back = load_markers(path)
    assert back.pairs.tolist() == markers.pairs.tolist()
    assert back.names == names
    # what a reader that ignores the comments reads: the count and the pairs
    bodies = [ln.split("#", 1)[0].strip() for ln in lines]
    assert bodies[0] == "6" and [tuple(int(v) for v in b.split(",")) for b in bodies[1:]] == \
        [tuple(p) for p in markers.pairs.tolist()]


def test_unnamed_markers_are_written_as_before_and_plain_comments_are_no_names(tmp_path):
    path = tmp_path / "plain.cons"
    save_markers(path, Markers(np.array([[1, 2], [3, 4]])))
    assert path.read_text() == "2\n1, 2\n3, 4\n"
    other = tmp_path / "other.cons"
    other.write_text("# made by hand\n2\n1, 2 # the left foot\n3 4  # \"tail\"\n")
    back = read_cons(other)
    assert back.pairs.tolist() == [[1, 2], [3, 4]] and back.names == ["", "tail"]
