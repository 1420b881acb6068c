"""Zero-area triangles are judged against the surface's size: a vertex no face uses, far away (some
exporters leave one at a sentinel position), does not make every triangle "zero-area"."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core.gradients import degenerate_faces
from dtviewer.core.meshio import Mesh, load_mesh, write_obj
from dtviewer.core.transfer import Transfer

from meshes import bend_twist, cylinder


@pytest.mark.parametrize("far", [1e6, 1e9])
def test_a_far_stray_vertex_does_not_make_the_triangles_degenerate(tmp_path, far):
    """Before, the size was the extent of every vertex: a stray vertex 1e6 away from a tube 2 units
    long flagged all 264 triangles as zero-area on reading, and the transfer refused the pair
    ('every triangle pair involves a degenerate (zero-area) triangle')."""
    V, F = cylinder(12, 10)
    Vt = V * [1.0, 1.3, 0.8]
    stray = [[far, 0.0, 0.0]]
    write_obj(tmp_path / "target.obj", np.vstack([Vt, stray]), F)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        target = load_mesh(tmp_path / "target.obj")
    notes = [str(w.message) for w in caught]
    assert not any("zero-area" in n for n in notes) and any("not used by any face" in n for n in notes)
    assert not degenerate_faces(target.vertices, target.faces).any()
    P = np.stack([bend_twist(V, 0.3 * k, 0.2 * k) for k in range(1, 3)])
    ref = np.stack([Transfer(Mesh(Vt, F), None, source=Mesh(V, F)).pose(p) for p in P])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        T = Transfer(Mesh(np.vstack([Vt, stray]), F), None, source=Mesh(np.vstack([V, stray]), F))
        got = np.stack([T.pose(np.vstack([p, stray])) for p in P])
    # the same result, to the round-off a coordinate of 1e6..1e9 still brings into the solve's float64
    # arithmetic (measured: 4e-9 at 1e6, 4e-6 at 1e9, growing with the distance)
    assert np.abs(got[:, :-1] - ref).max() <= 1e-14 * far


def test_the_size_of_a_mesh_without_stray_vertices_is_unchanged():
    V, F = cylinder(12, 10)
    W = V.copy()
    W[5] = W[4]                      # a zero-area triangle
    W[17] = W[16]
    mask = degenerate_faces(W, F)
    scale = float(np.ptp(W, axis=0).max())
    area = np.linalg.norm(np.cross(W[F[:, 1]] - W[F[:, 0]], W[F[:, 2]] - W[F[:, 0]]), axis=1)
    np.testing.assert_array_equal(mask, area <= 1e-12 * scale ** 2)
    assert mask.any()
