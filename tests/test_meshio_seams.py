"""A mesh cut at seams (vertices duplicated at UV or normal seams or between materials, as glTF
exporters write meshes): loading it says so, and that the copies are joined for the solve (the
solve itself: tests/test_weld.py)."""

from __future__ import annotations

import warnings

import numpy as np

from dtviewer.core.meshio import MeshWarning, coincident_vertices, validate_mesh
from meshes import cylinder


def split(V, F, mask):
    """The faces ``mask`` get their own copies of their vertices (a cut along the boundary)."""
    used = np.unique(F[mask])
    new = np.full(len(V), -1)
    new[used] = len(V) + np.arange(len(used))
    F2 = F.copy()
    F2[mask] = new[F[mask]]
    return np.concatenate([V, V[used]]), F2


def notes_of(V, F):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        notes = validate_mesh(V, F, "m.obj")
    return notes, [str(w.message) for w in caught if issubclass(w.category, MeshWarning)]


def test_a_cut_mesh_is_reported_with_its_first_pair():
    V, F = cylinder(16, 12)
    V2, F2 = split(V, F, V[F].mean(axis=1)[:, 0] > 0)
    shared = np.intersect1d(np.unique(F2[V[F].mean(axis=1)[:, 0] > 0]), np.unique(F2[V[F].mean(axis=1)[:, 0] <= 0]))
    assert len(shared) == 0                                   # the two halves share no vertex
    used = np.unique(F2)
    dup = [(i, j) for j in used for i in used if i < j and (V2[i] == V2[j]).all()]
    notes, shown = notes_of(V2, F2)
    seam = [n for n in notes if "lie exactly on another vertex" in n]
    assert len(seam) == 1 and seam[0].startswith(f"{len(dup)} vertices")
    first = min(dup, key=lambda p: (p[1], p[0]))
    assert f"first vertex {first[1]} on vertex {first[0]}" in seam[0]
    assert any("lie exactly" in s for s in shown)
    assert coincident_vertices(V2, used) == (len(dup), first)


def test_a_closed_mesh_and_unused_duplicates_are_not_reported():
    V, F = cylinder(16, 12)
    assert coincident_vertices(V) is None
    notes, _ = notes_of(V, F)
    assert not [n for n in notes if "lie exactly" in n]
    # a stray vertex on top of a used one is not a cut (no face uses it)
    V3 = np.concatenate([V, V[:1]])
    assert not [n for n in notes_of(V3, F)[0] if "lie exactly" in n]
    # -0.0 and 0.0 are the same position
    W = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [-0.0, 0, 0], [1, 0, 1], [0, 1, 1]])
    assert coincident_vertices(W) == (1, (0, 3))
