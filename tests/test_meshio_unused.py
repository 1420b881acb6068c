"""The note on vertices no face uses says what becomes of them: those alone keep their reference
position, those lying exactly on a used vertex are joined with it for the solve (the weld) and
move with the surface, and the note counts them apart."""

from __future__ import annotations

import re

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, MeshWarning, validate_mesh
from dtviewer.core.weld import weld

SQUARE = [[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
FACES = np.array([[0, 1, 2], [2, 3, 0]])


def _note(extra):
    notes = [n for n in validate_mesh(np.array(SQUARE + extra), FACES, "m.obj") if "not used" in n]
    assert len(notes) == 1
    return notes[0]


def test_unused_vertices_on_used_ones_are_counted_apart():
    # 4 on vertex 1, 5 far from all, 6 on vertex 2 (-0.0 is 0.0), 7 on the unused 5 (alone too)
    with pytest.warns(MeshWarning):
        note = _note([[1, 0, 0], [9, 9, 9], [1, 1, -0.0], [9, 9, 9]])
    m = re.fullmatch(r"4 vertices are not used by any face: 2 \(first vertex 5\) keep their reference position, "
                     r"moved only by each pose's placement \(--anchor\); 2 more \(first vertex 4, on vertex 1\) "
                     r"are at the exact position of a used vertex and move with it, .*\(with --keep-cuts.*\)", note)
    assert m is not None, note
    # what the note says is what the solve's weld does: 4 and 6 share a used vertex's unknown
    w = weld(np.array(SQUARE + [[1, 0, 0], [9, 9, 9], [1, 1, -0.0], [9, 9, 9]]))
    assert w.inverse[4] == w.inverse[1] and w.inverse[6] == w.inverse[2]
    assert w.inverse[5] == w.inverse[7] and not np.isin(w.inverse[5], w.inverse[:4])


def test_only_unused_vertices_alone_or_only_on_used_ones():
    with pytest.warns(MeshWarning):
        alone = _note([[9, 9, 9]])
    assert alone.startswith("1 vertices are not used by any face: 1 (first vertex 4) keep their reference position")
    assert "move with it" not in alone
    with pytest.warns(MeshWarning):
        joined = _note([[0, 1, 0]])
    assert joined.startswith("1 vertices are not used by any face: 1 (first vertex 4, on vertex 3) are at the "
                             "exact position of a used vertex and move with it")
    assert "keep their reference position, moved" not in joined and " more " not in joined


def test_the_refusal_of_unused_vertices_says_the_same():
    with pytest.raises(MeshError, match=r"m\.obj: 1 vertices are not used by any face: 1 \(first vertex 4, "
                                        r"on vertex 0\) are at the exact position of a used vertex .*Remove them from the file\."):
        validate_mesh(np.array(SQUARE + [[0, 0, 0]]), FACES, "m.obj", allow_unreferenced=False)


def test_the_marker_check_and_the_note_share_one_rule():
    """meshio.on_used_vertices is the one rule both the note and markers.unused_vertices apply: a
    vertex no face uses is joined with a used one exactly when it lies on it (bitwise, -0.0 is 0.0)."""
    from dtviewer.core.markers import unused_vertices
    from dtviewer.core.meshio import on_used_vertices

    V = np.array(SQUARE + [[1, 0, 0], [9, 9, 9], [1, 1, -0.0], [9, 9, 9]])
    used = np.zeros(len(V), bool)
    used[FACES.ravel()] = True
    on, w = on_used_vertices(V, used, np.arange(len(V)))
    assert on.tolist() == [True, True, True, True, True, False, True, False]
    assert w is not None and w.n_welded == 5
    # the marker check: unused and on no used vertex, in the order asked
    assert unused_vertices(V, FACES, [7, 0, 4, 5, 6]).tolist() == [True, False, False, True, False]
    # no two vertices at one position: no weld, none on another
    on, w = on_used_vertices(np.array(SQUARE + [[9, 9, 9]]), np.array([True] * 4 + [False]), [4, 0])
    assert w is None and on.tolist() == [False, False]
