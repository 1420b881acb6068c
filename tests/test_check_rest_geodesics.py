"""The rest-pose test's geodesics: Dijkstra runs bounded per sample point read what the whole
computation reads.

:class:`RestPose` ranks each of its 400 sample points' neighbours by edge-graph geodesic distance.
The whole computation (``_all_sample_distances``) runs every point's Dijkstra to one radius that
holds about two thirds of the surface; the runs now stop, per point, at a radius bounded from the
points' geodesic Voronoi cells (``cell_bounds``) that holds its 16 nearest.  Every figure the test
derives from them is compared with the whole computation's, bit for bit: the neighbourhoods, their
weights, the cells and the judgement of the poses, on the paper's horse with its poses, on the
horse subdivided 2 x 2 and on a mesh with a small separate part (what is read there depends on the
farthest distances: the whole computation runs)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core import check as check_module
from dtviewer.core.check import RestPose
from dtviewer.core.meshio import Mesh

from meshes import cylinder, rotation, subdivide

THRESHOLDS = (5.0, 5.0)


def whole(monkeypatch, mesh, poses) -> RestPose:
    """The rest-pose test with the distances of the whole computation (one radius for every point)."""
    with monkeypatch.context() as m:
        m.setattr(RestPose, "_sample_distances", lambda self, graph, K, limit, near:
                  self._all_sample_distances(graph, K, limit))
        return RestPose(mesh, poses)


def spied(monkeypatch, mesh, poses) -> tuple[RestPose, dict]:
    """The rest-pose test as it runs: how often the whole computation ran, the unlimited Dijkstra
    rows, and the radii the bounded runs went to."""
    calls = {"whole": 0, "unlimited rows": 0, "radii": []}
    full, rows, bounded = RestPose._all_sample_distances, check_module.dijkstra_rows, check_module.bounded_rows

    def counted_full(self, *a):
        calls["whole"] += 1
        return full(self, *a)

    def counted_rows(*a, **k):
        calls["unlimited rows"] += 1
        return rows(*a, **k)

    def counted_bounded(graph, sources, columns, limits):
        calls["radii"].append(np.asarray(limits, np.float64))
        return bounded(graph, sources, columns, limits)

    with monkeypatch.context() as m:
        m.setattr(RestPose, "_all_sample_distances", counted_full)
        m.setattr(check_module, "dijkstra_rows", counted_rows)
        m.setattr(check_module, "bounded_rows", counted_bounded)
        return RestPose(mesh, poses), calls


def assert_same(a: RestPose, b: RestPose, poses) -> None:
    np.testing.assert_array_equal(a.idx, b.idx)
    np.testing.assert_array_equal(a.neighbourhoods, b.neighbourhoods)
    np.testing.assert_array_equal(a.weights, b.weights)
    np.testing.assert_array_equal(a.cell, b.cell)
    ja, jb = a.judge(poses, *THRESHOLDS), b.judge(poses, *THRESHOLDS)
    assert set(ja) == set(jb)
    for key in ja:
        np.testing.assert_array_equal(np.asarray(ja[key]), np.asarray(jb[key]), err_msg=key)


def assert_bounded(calls: dict, rp: RestPose) -> None:
    """Every point's run stopped inside the whole computation's radius (the unit of ties), most
    of them well inside: the median radius under half of it (its disc a quarter of the area)."""
    (radii,) = calls["radii"]
    assert len(radii) == len(rp.idx) and (radii > 0).all() and (radii < rp.unit).all()
    assert np.median(radii) < 0.5 * rp.unit


def test_horse_with_its_poses_reads_the_whole_computations_distances(monkeypatch, horse, horse_poses):
    P = horse_poses.vertices
    ours, calls = spied(monkeypatch, horse, P)
    assert calls["whole"] == 0 and calls["unlimited rows"] == 0
    assert_bounded(calls, ours)
    assert_same(ours, whole(monkeypatch, horse, P), P)


def test_subdivided_horse(monkeypatch, horse, horse_poses):
    V, F = subdivide(horse.vertices, horse.faces, 2)
    P = np.stack([subdivide(p, horse.faces, 2)[0] for p in horse_poses.vertices[:4]])
    mesh = Mesh(V, F)
    ours, calls = spied(monkeypatch, mesh, P)
    assert calls["whole"] == 0 and calls["unlimited rows"] == 0
    assert_bounded(calls, ours)
    assert_same(ours, whole(monkeypatch, mesh, P), P)


def test_a_small_separate_part_runs_the_whole_computation(monkeypatch, horse):
    """Sample points on a separate part with fewer points than a neighbourhood rank the other
    part's by straight distance after the farthest geodesic: that needs every distance."""
    Vb, Fb = cylinder(n_around=8, n_along=6, radius=0.02, length=0.1)
    V = np.concatenate([horse.vertices, Vb + horse.vertices.max(axis=0) + 0.3])
    F = np.concatenate([horse.faces, Fb + horse.n_vertices])
    mesh = Mesh(V, F)
    R = rotation([1, 2, 0], 0.4)
    P = np.stack([V, V @ R.T * 2.0 + 1.0, V + 0.01 * np.sin(V[:, [1, 2, 0]] * 9.0)])
    ours, calls = spied(monkeypatch, mesh, P)
    assert (ours.cell[horse.n_vertices:] >= 0).all()
    assert len(np.unique(ours.cell[horse.n_vertices:])) < 17          # fewer points there than a neighbourhood
    assert calls["whole"] == 1
    assert_same(ours, whole(monkeypatch, mesh, P), P)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scaled_and_turned_copies_get_the_same_neighbourhoods(horse, horse_poses, scale):
    P = horse_poses.vertices[:3]
    R = rotation([3, 1, 2], 1.1)
    a = RestPose(horse, P)
    b = RestPose(Mesh(horse.vertices @ R.T * scale + 7.0, horse.faces), P @ R.T * scale - 2.0)
    np.testing.assert_array_equal(a.neighbourhoods, b.neighbourhoods)
    np.testing.assert_allclose(a.weights, b.weights, rtol=0, atol=1e-9)
