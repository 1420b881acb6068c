"""Closest-point queries (dtviewer.core.closest): which candidate test a query runs."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core import closest as closest_mod
from dtviewer.core.closest import SurfaceQuery, closest_point_on_triangles
from meshes import cylinder, subdivide

needs_numba = pytest.mark.skipif(not closest_mod.compiled_available(),
                                 reason="numba (the [fast] extra) is not installed")


@needs_numba
def test_a_big_query_tests_every_chunk_compiled(rng, monkeypatch):
    """A query of COMPILED_MIN_PAIRS (point, candidate) pairs or more tests its candidates compiled
    in every chunk, though each chunk alone is below the threshold (the correspondence's loop asks
    k = 8 for every source vertex: chunks of 65536 x 8 pairs never reached it); a smaller query
    tests none compiled.  The answers are the vectorized test's (to rounding: the same validity,
    distances to 1e-15, another triangle only where two are as close)."""
    from dtviewer.core import _closest_kernels as kernels

    V, F = subdivide(*cylinder(16, 12), 2)
    q = SurfaceQuery(V, F)
    P = V[rng.integers(0, len(V), 600)] + rng.normal(scale=0.05, size=(600, 3))
    N = rng.normal(size=P.shape)
    monkeypatch.setattr(closest_mod, "COMPILED_MIN_PAIRS", 1 << 62)
    ref = q.query(P, N, k=8, max_candidates=8)
    monkeypatch.setattr(closest_mod, "COMPILED_MIN_PAIRS", 600 * 8)
    monkeypatch.setattr(SurfaceQuery, "CHUNK", 100)                # 800 pairs a chunk
    calls: list[int] = []
    real = kernels.best_candidates
    monkeypatch.setattr(kernels, "best_candidates", lambda *a: calls.append(len(a[0])) or real(*a))
    got = q.query(P, N, k=8, max_candidates=8)
    assert calls == [100] * 6
    np.testing.assert_array_equal(got.valid, ref.valid)
    np.testing.assert_array_equal(got.certified, ref.certified)
    np.testing.assert_allclose(got.distances, ref.distances, rtol=0, atol=1e-15)
    other = np.flatnonzero(got.faces != ref.faces)
    for faces in (got.faces[other], ref.faces[other]):
        T = q.corners[faces]
        d = np.linalg.norm(closest_point_on_triangles(P[other], T[:, 0], T[:, 1], T[:, 2]) - P[other], axis=1)
        np.testing.assert_allclose(d, ref.distances[other], rtol=0, atol=1e-15)
    calls.clear()
    small = q.query(P[:599], N[:599], k=8, max_candidates=8)
    assert calls == []
    np.testing.assert_array_equal(small.faces, ref.faces[:599])
    np.testing.assert_array_equal(small.points, ref.points[:599])
