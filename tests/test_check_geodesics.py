"""The check's geodesics: the Dijkstra runs bounded per point read what the whole computation reads.

NeutralCheck's distances between control points come from Dijkstra runs that stop, per point,
at a radius bounded from the points' geodesic Voronoi cells (``cell_bounds``), instead of one
radius for all (which holds the whole surface with the paper's 107 markers).  Every figure the
check derives from them is compared with the whole computation (``_all_neighbour_distances``):
neighbourhoods, weights, nearest markers, cells and the result, on the horse and camel (markers,
and with a correspondence), a posed horse (regions), a long tube (rows past the whole radius)
and a mesh with a small separate part (what is read depends on the farthest distances).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from dtviewer.core import check as check_module
from dtviewer.core.check import (NeutralCheck, cell_bounds, edge_graph, farthest_point_sample,
                                 nearest_points)
from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh

from meshes import bend_twist, cylinder, rotation


def self_markers(vertices: np.ndarray, k: int) -> Markers:
    idx = farthest_point_sample(vertices, k)
    return Markers(np.stack([idx, idx], axis=1))


def whole(monkeypatch, *args, **kwargs) -> NeutralCheck:
    """The check with the distances of the whole computation (one radius for every point)."""
    with monkeypatch.context() as m:
        m.setattr(NeutralCheck, "_neighbour_distances",
                  lambda self, gs, us, inv_s, gt, ut, inv_t, scale, K, near_s, near_t:
                  self._all_neighbour_distances(gs, us, inv_s, gt, ut, inv_t, scale, K))
        return NeutralCheck(*args, **kwargs)


def spied(monkeypatch, *args, **kwargs) -> tuple[NeutralCheck, dict]:
    """The check as it runs, counting the whole computations and the unlimited Dijkstra rows."""
    calls = {"whole": 0, "unlimited rows": 0}
    full, rows = NeutralCheck._all_neighbour_distances, check_module.dijkstra_rows

    def counted_full(self, *a):
        calls["whole"] += 1
        return full(self, *a)

    def counted_rows(*a, **k):
        calls["unlimited rows"] += 1
        return rows(*a, **k)

    with monkeypatch.context() as m:
        m.setattr(NeutralCheck, "_all_neighbour_distances", counted_full)
        m.setattr(check_module, "dijkstra_rows", counted_rows)
        return NeutralCheck(*args, **kwargs), calls


def assert_same_check(a: NeutralCheck, b: NeutralCheck) -> None:
    np.testing.assert_array_equal(a.neighbourhoods, b.neighbourhoods)
    np.testing.assert_array_equal(a.weights, b.weights)
    rows = np.arange(a.k)[:, None]
    np.testing.assert_array_equal(a.distances[rows, a.neighbourhoods], b.distances[rows, b.neighbourhoods])
    np.testing.assert_array_equal(np.argmin(a.distances[:, :a.n_markers], axis=1),
                                  np.argmin(b.distances[:, :b.n_markers], axis=1))
    np.testing.assert_array_equal(a.source_owner, b.source_owner)
    np.testing.assert_array_equal(a.target_owner, b.target_owner)
    ra, rb = a.result().to_dict(), b.result().to_dict()
    assert_close(json.loads(json.dumps(ra)), json.loads(json.dumps(rb)))


def assert_close(x, y, path="") -> None:
    if isinstance(x, dict):
        assert set(x) == set(y), path
        for k in x:
            assert_close(x[k], y[k], f"{path}/{k}")
    elif isinstance(x, list):
        assert len(x) == len(y), path
        for i, (p, q) in enumerate(zip(x, y)):
            assert_close(p, q, f"{path}[{i}]")
    elif isinstance(x, float) and isinstance(y, float):
        assert abs(x - y) <= 1e-9, (path, x, y)
    else:
        assert x == y, (path, x, y)


def test_horse_camel_markers_read_the_whole_computations_distances(monkeypatch, horse, camel,
                                                                   horse_camel_markers):
    ours, calls = spied(monkeypatch, horse, camel, horse_camel_markers)
    assert calls == {"whole": 0, "unlimited rows": 0}          # every run stopped at its bound
    assert_same_check(ours, whole(monkeypatch, horse, camel, horse_camel_markers))
    assert ours.result().comparable


def test_horse_camel_with_a_correspondence(monkeypatch, horse, camel, horse_camel_markers):
    correspondence = pytest.importorskip("dtviewer.core.correspondence")
    corr = correspondence.correspond(horse, camel, horse_camel_markers)
    ours, calls = spied(monkeypatch, horse, camel, horse_camel_markers, corr)
    assert ours.k > 3 * ours.n_markers and calls["whole"] == 0
    assert_same_check(ours, whole(monkeypatch, horse, camel, horse_camel_markers, corr))


def test_posed_horse_regions(monkeypatch, horse, horse_poses):
    target = Mesh(horse_poses.vertices[8], horse.faces)
    markers = self_markers(horse.vertices, 107)
    ours, calls = spied(monkeypatch, horse, target, markers)
    assert calls["whole"] == 0
    assert not ours.result().comparable and ours.result().regions
    assert_same_check(ours, whole(monkeypatch, horse, target, markers))
    # with the source poses (the rest pose's lookups) and a correspondence of the same topology
    identity = np.stack([np.arange(horse.n_faces)] * 2, axis=1)
    assert_same_check(NeutralCheck(horse, target, markers, identity),
                      whole(monkeypatch, horse, target, markers, identity))


def test_long_tube_rows_past_the_whole_radius(monkeypatch):
    """On a long thin tube the whole computation's radius holds fewer than the 14 neighbours
    of some points: those rows are redone without a limit, as there."""
    V, F = cylinder(n_around=8, n_along=240, radius=0.05, length=24.0)
    source = Mesh(V, F)
    target = Mesh(2.0 * bend_twist(V, bend=0.4, twist=0.3) @ rotation([0, 0, 1], 0.7).T, F)
    markers = self_markers(V, 30)
    ours, calls = spied(monkeypatch, source, target, markers)
    assert calls["whole"] == 0 and calls["unlimited rows"] > 0
    assert_same_check(ours, whole(monkeypatch, source, target, markers))


def test_a_small_separate_part_runs_the_whole_computation(monkeypatch, horse):
    """Points of a separate part with fewer control points than a neighbourhood rank the other
    part's by straight distance after the farthest geodesic: that needs every distance."""
    Vb, Fb = cylinder(n_around=8, n_along=6, radius=0.02, length=0.1)
    V = np.concatenate([horse.vertices, Vb + horse.vertices.max(axis=0) + 0.3])
    F = np.concatenate([horse.faces, Fb + horse.n_vertices])
    source = Mesh(V, F)
    target = Mesh(V @ rotation([1, 2, 0], 0.4).T * 3.0, F)
    idx = np.r_[farthest_point_sample(horse.vertices, 60), horse.n_vertices + np.array([0, 17, 40])]
    markers = Markers(np.stack([idx, idx], axis=1))
    ours, calls = spied(monkeypatch, source, target, markers)
    assert calls["whole"] == 1
    assert_same_check(ours, whole(monkeypatch, source, target, markers))


def test_nearest_points_and_cell_bounds(horse):
    G = edge_graph(horse.vertices, horse.faces)
    points = farthest_point_sample(horse.vertices, 40)
    rows = dijkstra(G, directed=True, indices=points)                  # (40, n)
    dist, row = nearest_points(G, points)
    np.testing.assert_array_equal(dist, rows.min(axis=0))
    np.testing.assert_array_equal(rows[row, np.arange(horse.n_vertices)], dist)
    B = cell_bounds(G, dist, row, len(points))
    exact = rows[:, points]
    assert np.array_equal(np.diag(B), np.zeros(len(points)))
    assert (B >= exact * (1 - 1e-12)).all()
    # Voronoi neighbours are bounded through their shared boundary: close to the geodesic
    assert np.median(B[exact > 0] / exact[exact > 0]) < 1.3


def test_cell_bounds_are_inf_between_components():
    Va, Fa = cylinder(n_around=8, n_along=10)
    V = np.concatenate([Va, Va + [5.0, 0, 0]])
    F = np.concatenate([Fa, Fa + len(Va)])
    G = edge_graph(V, F)
    points = np.array([0, 30, len(Va) + 3, len(Va) + 50])
    B = cell_bounds(G, *nearest_points(G, points), len(points))
    exact = dijkstra(G, directed=True, indices=points)[:, points]
    assert np.array_equal(np.isinf(B), np.isinf(exact)) and np.isinf(B[0, 2])
    assert (B[np.isfinite(B)] >= exact[np.isfinite(B)] * (1 - 1e-12)).all()


def test_edge_graph_is_the_same_as_with_numpy_unique(horse):
    G = edge_graph(horse.vertices, horse.faces)
    F = horse.faces.astype(np.int64)
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    key = np.unique(E[:, 0] * horse.n_vertices + E[:, 1])
    upper = G.tocoo()
    mine = np.sort(upper.row[upper.row < upper.col].astype(np.int64) * horse.n_vertices
                   + upper.col[upper.row < upper.col])
    np.testing.assert_array_equal(mine, key)
    assert np.array_equal(check_module._unique_ints(np.array([5, 1, 5, 3, 1], np.int64)), [1, 3, 5])
    assert check_module._unique_ints(np.array([], np.int64)).size == 0
