"""A vertex no face uses (left over in many exported files) is not part of the surface: it must not
change where the work frame sits, how big a mesh is, the map's distance threshold, the report's
"% of the diagonal" figures, or the transfer's placement.  Before, the correspondence, its report
and the transfer measured every vertex: a stray source vertex changed the triangle map and a stray
target vertex divided every reported distance."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core.correspondence import correspond
from dtviewer.core.meshio import Mesh, bbox_diagonal, surface_points
from dtviewer.core.transfer import Transfer


def _stray(mesh: Mesh, where) -> Mesh:
    """``mesh`` with one unused vertex added at ``where`` (and a second one in the middle of the list)."""
    V = np.vstack([mesh.vertices[:3], [where], mesh.vertices[3:], [where]])
    old = np.r_[0, 1, 2, np.arange(3, mesh.n_vertices) + 1]        # old index -> new index
    return Mesh(V, old[mesh.faces], mesh.name)


@pytest.fixture(scope="module")
def pair():
    from dtviewer.demos import load_demo

    sc = load_demo("creature")
    return sc.source, sc.target, sc.markers, sc.poses.vertices[:4]


def _remap_markers(markers, src_stray: bool, tgt_stray: bool):
    from dtviewer.core.markers import Markers

    P = markers.pairs.copy()
    if src_stray:
        P[:, 0] += P[:, 0] >= 3
    if tgt_stray:
        P[:, 1] += P[:, 1] >= 3
    return Markers(P)


def _keep(n: int) -> np.ndarray:
    """New indices of the original vertices of an ``n``-vertex mesh given ``_stray``."""
    return np.r_[0, 1, 2, np.arange(3, n) + 1]


def test_surface_points_are_the_vertices_faces_use():
    V = np.arange(15.0).reshape(5, 3)
    F = np.array([[0, 1, 3]])
    np.testing.assert_array_equal(surface_points(Mesh(V, F)), V[[0, 1, 3]])
    full = Mesh(V[:3], np.array([[0, 1, 2]]))
    assert surface_points(full) is full.vertices                 # no copy when every vertex is used
    assert bbox_diagonal(surface_points(Mesh(V, F))) == pytest.approx(np.linalg.norm(V[3] - V[0]))


@pytest.mark.parametrize("side", ["source", "target", "both"])
def test_a_stray_vertex_changes_neither_the_map_nor_its_report(pair, side):
    src, tgt, markers, _ = pair
    far = [1e3, -2e3, 5e2]
    s = _stray(src, far) if side in ("source", "both") else src
    t = _stray(tgt, far) if side in ("target", "both") else tgt
    mk = _remap_markers(markers, s is not src, t is not tgt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = correspond(src, tgt, markers)
        got = correspond(s, t, mk)
    np.testing.assert_array_equal(got.pairs, ref.pairs)          # faces keep their indices
    ks = _keep(src.n_vertices) if s is not src else np.arange(src.n_vertices)
    diag = bbox_diagonal(tgt.vertices)
    assert np.abs(got.deformed[ks] - ref.deformed).max() <= 1e-9 * diag
    for key in ("mean_distance_pct", "p95_distance_pct", "max_distance_pct", "marker_residual_max_pct",
                "source_coverage", "target_coverage", "flipped"):
        assert got.report[key] == pytest.approx(ref.report[key], rel=1e-9, abs=1e-12), key


@pytest.mark.parametrize("side", ["source", "target", "both"])
def test_a_stray_vertex_does_not_move_the_transferred_poses(pair, side):
    """The poses' placement (the centroid anchor's translation, scaled by the meshes' sizes) is
    measured on the surfaces: before, a stray source vertex far away shrank that scale."""
    src, tgt, markers, poses = pair
    ref_corr = correspond(src, tgt, markers)
    far = [1e3, -2e3, 5e2]
    s = _stray(src, far) if side in ("source", "both") else src
    t = _stray(tgt, far) if side in ("target", "both") else tgt
    ks = _keep(src.n_vertices) if s is not src else np.arange(src.n_vertices)
    kt = _keep(tgt.n_vertices) if t is not tgt else np.arange(tgt.n_vertices)
    P = np.repeat(np.asarray(far, float)[None, None], len(poses), 0).repeat(s.n_vertices, 1)
    P[:, ks] = poses                                             # the stray vertex stays put
    T0 = Transfer(tgt, ref_corr.pairs, source=src)
    ref = np.stack([T0.pose(p) for p in poses])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        T = Transfer(t, ref_corr.pairs, source=s)
        got = np.stack([T.pose(p) for p in P])
    diag = bbox_diagonal(tgt.vertices)
    assert np.abs(got[:, kt] - ref).max() <= 1e-9 * diag
