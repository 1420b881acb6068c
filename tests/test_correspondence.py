"""Marker-driven correspondence (dtviewer.core.correspondence) and closest points (dtviewer.core.closest)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dtviewer.core import correspondence as corr_mod
from dtviewer.core.align import Similarity
from dtviewer.core.closest import SurfaceQuery, closest_point_on_triangles
from dtviewer.core.correspondence import (CorrespondenceError, CorrespondenceParams,
                                          correspond, correspond_iter, edge_adjacent_pairs,
                                          load_correspondence, markers_hash, mesh_hash, quality_report)
from dtviewer.core.gradients import face_normals
from dtviewer.core.markers import MarkerError, Markers
from dtviewer.core.meshio import Mesh, bbox_diagonal
from formulations import system_by_products
from meshes import bend_twist, cylinder, rotation

# -- fixtures ------------------------------------------------------------------


def _spread_vertices(V: np.ndarray, k: int) -> np.ndarray:
    """``k`` well-spread vertex indices (farthest-point sampling from vertex 0)."""
    chosen = [0]
    d = np.linalg.norm(V - V[0], axis=1)
    for _ in range(k - 1):
        i = int(d.argmax())
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(V - V[i], axis=1))
    return np.asarray(chosen, np.int64)


@pytest.fixture(scope="module")
def tube() -> Mesh:
    V, F = cylinder(n_around=20, n_along=24, radius=0.3, length=2.0)
    return Mesh(V, F, "tube")


@pytest.fixture(scope="module")
def tube_markers(tube) -> Markers:
    idx = _spread_vertices(tube.vertices, 10)
    return Markers(np.stack([idx, idx], 1))


def _bent(tube: Mesh) -> Mesh:
    V = tube.vertices * np.array([1.0, 1.4, 0.7])          # anisotropic scale
    return Mesh(bend_twist(V, bend=0.9, twist=0.0), tube.faces.copy(), "bent")


# -- closest points -------------------------------------------------------------


def test_closest_point_on_triangles_matches_trimesh(rng):
    tri = rng.normal(size=(500, 3, 3))
    P = rng.normal(size=(500, 3)) * 2
    ours = closest_point_on_triangles(P, tri[:, 0], tri[:, 1], tri[:, 2])
    ref = trimesh.triangles.closest_point(tri, P)
    np.testing.assert_allclose(ours, ref, atol=1e-12)


def test_closest_point_degenerate_triangle():
    A = np.array([[0.0, 0, 0]])
    B = np.array([[1.0, 0, 0]])
    P = np.array([[0.5, 1.0, 0]])
    out = closest_point_on_triangles(P, A, B, B)              # a segment
    np.testing.assert_allclose(out, [[0.5, 0, 0]], atol=1e-15)


def test_surface_query_certified_answers_are_exact(rng, tube):
    V, F = tube.vertices, tube.faces
    S = SurfaceQuery(V, F)
    P = V[rng.integers(0, len(V), 300)] + rng.normal(scale=0.05, size=(300, 3))
    res = S.query(P, k=8, max_candidates=len(F))
    assert res.certified.all()
    brute = closest_point_on_triangles(P[:, None], V[F[:, 0]][None], V[F[:, 1]][None], V[F[:, 2]][None])
    d = np.linalg.norm(brute - P[:, None], axis=2)
    np.testing.assert_allclose(res.distances, d.min(axis=1), atol=1e-12)
    # restricted to triangles facing the given normal: the best among those
    N = rng.normal(size=(300, 3))
    resn = S.query(P, N, k=8, max_candidates=len(F))
    ok = S.normals @ N.T > 0                                    # (m, q)
    dn = np.where(ok.T, d, np.inf).min(axis=1)
    np.testing.assert_allclose(resn.distances, dn, atol=1e-12)
    assert (np.einsum("ij,ij->i", S.normals[resn.faces], N) > 0).all()


def test_edge_adjacent_pairs_on_closed_tube(tube):
    P = edge_adjacent_pairs(tube.faces)
    assert len(P) == 3 * tube.n_faces // 2                    # closed manifold: every edge shared once
    shared = [len(set(tube.faces[i]) & set(tube.faces[j])) for i, j in P[:50]]
    assert shared == [2] * 50


def _pairs_by_definition(F: np.ndarray) -> np.ndarray:
    """Adjacent pairs by the definition: per edge, the faces using it in index order, chained."""
    by_edge: dict = {}
    for f, tri in enumerate(F.tolist()):
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            by_edge.setdefault((min(a, b), max(a, b)), []).append(f)
    out = {(min(x, y), max(x, y)) for fs in by_edge.values() for x, y in zip(fs[:-1], fs[1:]) if x != y}
    return np.array(sorted(out), np.int64).reshape(-1, 2)


@pytest.mark.parametrize("offset", [0, 2 ** 31])
def test_edge_adjacent_pairs_match_the_definition(rng, tube, offset):
    """Random faces over few vertices (non-manifold edges, repeated and degenerate faces) give the
    pairs of the definition, also with vertex numbers so large that the one-integer sort of (edge,
    face) would overflow (the stable sort then)."""
    F = np.concatenate([rng.integers(0, 9, size=(60, 3)), [[1, 1, 2], [2, 1, 1]]]) + offset
    np.testing.assert_array_equal(edge_adjacent_pairs(F), _pairs_by_definition(F))
    np.testing.assert_array_equal(edge_adjacent_pairs(tube.faces), _pairs_by_definition(tube.faces))
    assert edge_adjacent_pairs(np.zeros((0, 3), np.int64)).shape == (0, 2)


def _system_case():
    """A tube with markers, a marker-less grid beside it (its own gauge), a vertex no face uses and a
    degenerate triangle."""
    from meshes import grid

    V, F = cylinder(n_around=12, n_along=10, radius=0.3, length=2.0)
    Vg, Fg = grid(5, 4)
    n_tube = len(V)
    V = np.concatenate([bend_twist(V, 0.3, 0.2), Vg + [2.0, 0.0, 0.0], [[5.0, 5.0, 5.0]]])
    F = np.concatenate([F, Fg + n_tube, [[0, 0, 1]]])
    return V, F, np.array([0, 17, 40, 77]), n_tube


@pytest.mark.parametrize("backend", ["qdldl", "cholmod"])
def test_system_assembly_equals_the_sparse_products(backend):
    """The normal matrix assembled from per-triangle and per-pair blocks (its free block as one
    triangle, the free x fixed block, the identity right-hand side, the energies) equals the sparse
    products of the paper's formulation to 1e-12 (relative), in the upper (QDLDL) and the lower
    (CHOLMOD) form; the gauge pulls only the marker-less grid."""
    from dtviewer.core.linalg import cholmod_available

    if backend == "cholmod" and not cholmod_available():
        pytest.skip("scikit-sparse not installed")
    V, F, fixed, n_tube = _system_case()
    params = CorrespondenceParams(w_smooth=1.3, w_identity=0.01, backend=backend)
    monkey = pytest.MonkeyPatch()
    monkey.setattr(corr_mod, "_CHOLMOD_MIN_UNKNOWNS", 0)
    monkey.setattr(corr_mod, "_BLOCK_CHUNK", 37)                 # several chunks
    try:
        S = corr_mod._System(V, F, fixed, params)
    finally:
        monkey.undo()
    assert S.lower == (backend == "cholmod")
    grid_vertices = np.arange(n_tube, len(V) - 1)
    expect_gauge = np.zeros(S.N)
    expect_gauge[grid_vertices] = corr_mod._GAUGE_WEIGHT
    np.testing.assert_array_equal(S.gauge, expect_gauge)
    np.testing.assert_array_equal(S.fixed, [0, 17, 40, 77, len(V) - 1])
    K, b_identity, A, DA, CI = system_by_products(V, F, params, S.gauge, _pairs_by_definition)
    M = S.matrix.toarray()
    full = M + M.T - np.diag(np.diag(M))
    assert (np.tril(M, -1) == 0).all() if not S.lower else (np.triu(M, 1) == 0).all()
    ref = K[S.free][:, S.free].toarray()
    scale = np.abs(ref).max()
    assert np.abs(full - ref).max() <= 1e-12 * scale
    assert np.abs(S.K_fc.toarray() - K[S.free][:, S.fixed].toarray()).max() <= 1e-12 * scale
    np.testing.assert_allclose(S.b_identity, b_identity, rtol=0, atol=1e-12 * np.abs(b_identity).max())
    # the slots the closest-point weights go to are the free vertices' diagonal entries
    col_of = np.repeat(np.arange(len(S.free)), np.diff(S.matrix.indptr))
    np.testing.assert_array_equal(S.matrix.indices[S.diag_pos], np.flatnonzero(S.free_vertex))
    np.testing.assert_array_equal(col_of[S.diag_pos], np.flatnonzero(S.free_vertex))
    X = np.random.default_rng(3).normal(size=(S.N, 3))
    e_s, e_i = S.energies(X)
    np.testing.assert_allclose([e_s, e_i], [np.sum((DA @ X) ** 2), np.sum((A @ X - CI) ** 2)], rtol=1e-12)


def test_triangle_map_is_the_sorted_union_of_both_directions(rng, tube):
    """The map is the union of the two directions' closest compatible partners, sorted and unique
    (np.unique over rows, the straightforward formulation)."""
    from dtviewer.core.correspondence import closest_compatible, triangle_map

    target = _bent(tube)
    V = tube.vertices + rng.normal(scale=0.02, size=tube.vertices.shape)
    cs, ct = V[tube.faces].mean(axis=1), target.vertices[target.faces].mean(axis=1)
    ns, nt = face_normals(V, tube.faces), face_normals(target.vertices, target.faces)
    for threshold in (0.05, 0.3, 5.0):
        s2t = closest_compatible(cs, ns, ct, nt, threshold)
        t2s = closest_compatible(ct, nt, cs, ns, threshold)
        si, ti = np.flatnonzero(s2t >= 0), np.flatnonzero(t2s >= 0)
        ref = np.unique(np.concatenate([np.stack([si, s2t[si]], 1), np.stack([t2s[ti], ti], 1)]), axis=0)
        got = triangle_map(V, tube.faces, target.vertices, target.faces, threshold)
        assert got.dtype == np.int64 and len(ref) > 0
        np.testing.assert_array_equal(got, ref)
    assert triangle_map(V, tube.faces, target.vertices + 100.0, target.faces, 0.1).shape == (0, 2)


# -- the solve ---------------------------------------------------------------------


def test_identical_meshes_give_identity_map(tube, tube_markers):
    c = correspond(tube, tube, tube_markers)
    m = tube.n_faces
    np.testing.assert_array_equal(c.pairs, np.stack([np.arange(m), np.arange(m)], 1))
    np.testing.assert_allclose(c.deformed, tube.vertices, atol=1e-9)
    assert c.report["mean_distance_pct"] < 1e-7 and c.report["max_distance_pct"] < 1e-6
    assert c.report["source_coverage"] == 1.0 and c.report["target_coverage"] == 1.0
    assert c.report["flipped"] == 0


def test_smoothly_deformed_target_is_reproduced(tube, tube_markers):
    target = _bent(tube)
    c = correspond(tube, target, tube_markers)
    diag = bbox_diagonal(target.vertices)
    err = np.linalg.norm(c.deformed - target.vertices, axis=1) / diag
    assert err.mean() < 0.006 and err.max() < 0.04, (err.mean(), err.max())
    assert c.report["mean_distance_pct"] < 0.05
    # M is essentially the identity: almost every source triangle's partner is itself
    own = c.pairs[c.pairs[:, 0] == c.pairs[:, 1]]
    assert len(np.unique(own[:, 0])) >= 0.97 * tube.n_faces
    assert len(c.pairs) <= 1.1 * tube.n_faces
    assert c.report["source_coverage"] == 1.0 and c.report["target_coverage"] == 1.0


def _remeshed(rng, subdivisions=2):
    """Ellipsoid source and a remeshed target: one more subdivision, vertices slid along the surface."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    Vs, Fs = np.asarray(sphere.vertices), np.asarray(sphere.faces, np.int64)
    Vt, Ft = trimesh.remesh.subdivide(Vs, Fs)
    edge = np.linalg.norm(Vt[Ft[:, 0]] - Vt[Ft[:, 1]], axis=1).mean()
    Vt = Vt + rng.normal(scale=0.12 * edge, size=Vt.shape)
    Vt /= np.linalg.norm(Vt, axis=1, keepdims=True)             # back onto the sphere: slid along it
    scale = np.array([1.0, 0.7, 0.5])
    return Mesh(Vs * scale, Fs, "ellipsoid"), Mesh(Vt * scale, np.asarray(Ft, np.int64), "remeshed")


def test_remeshed_target_covers_both_ways(rng):
    source, target = _remeshed(rng)
    # markers: spread source vertices and the nearest target vertex
    s = _spread_vertices(source.vertices, 8)
    t = np.array([np.linalg.norm(target.vertices - source.vertices[i], axis=1).argmin() for i in s])
    c = correspond(source, target, Markers(np.stack([s, t], 1)))
    assert source.n_faces != target.n_faces
    centers = target.vertices[target.faces].mean(axis=1)
    assert (np.einsum("ij,ij->i", face_normals(target.vertices, target.faces), centers) > 0).all()
    assert c.report["source_coverage"] >= 0.99 and c.report["target_coverage"] >= 0.99, c.report
    assert c.report["mean_distance_pct"] < 0.05, c.report


def test_markers_exact_and_frame_invariance(tube, tube_markers):
    target = _bent(tube)
    base = correspond(tube, target, tube_markers)
    # the solver itself puts the markers on their targets (before any final copy)
    gen = correspond_iter(tube, target, tube_markers)
    diag = bbox_diagonal(target.vertices)
    for p in gen:
        if p.phase in ("markers", "closest"):
            X = p.data["vertices"]
            res = np.linalg.norm(X[tube_markers.source] - target.vertices[tube_markers.target], axis=1)
            assert res.max() <= 1e-12 * diag
    np.testing.assert_array_equal(base.deformed[tube_markers.source], target.vertices[tube_markers.target])
    assert base.report["marker_residual_max"] == 0.0
    # move, rotate and scale the target (27x), and the source (0.01x): only the frame changes
    sim = Similarity(27.0, rotation([1, 2, 3], 0.7), np.array([5.0, -3.0, 40.0]))
    moved_t = Mesh(sim.apply(target.vertices), target.faces)
    moved_s = Mesh(Similarity(0.01, rotation([0, 1, 1], -1.1), np.array([1.0, 2, 3])).apply(tube.vertices),
                   tube.faces)
    other = correspond(moved_s, moved_t, tube_markers)
    np.testing.assert_array_equal(other.pairs, base.pairs)
    np.testing.assert_allclose(other.deformed, sim.apply(base.deformed), atol=1e-8 * 27 * diag)
    for key in ("source_coverage", "target_coverage", "flipped", "pairs"):
        assert other.report[key] == base.report[key], key
    ratio = bbox_diagonal(moved_t.vertices) / (27 * diag)      # % of a bbox diagonal, which rotation changes
    for key in ("mean_distance_pct", "max_distance_pct"):
        assert other.report[key] * ratio == pytest.approx(base.report[key], rel=1e-6, abs=1e-9), key


def test_cancellation_stops_within_one_iteration(tube, tube_markers, monkeypatch):
    calls = []
    original = corr_mod._System.factor

    def counting(self, w):
        calls.append(1)
        return original(self, w)

    monkeypatch.setattr(corr_mod._System, "factor", counting)
    gen = correspond_iter(tube, _bent(tube), tube_markers)
    phases = [next(gen).phase for _ in range(5)]
    assert phases == ["align", "markers", "markers", "markers", "closest"]
    assert len(calls) == 2                                     # markers solve + one closest iteration
    gen.close()
    assert len(calls) == 2
    with pytest.raises(StopIteration):
        next(gen)


def test_progress_records(tube, tube_markers):
    params = CorrespondenceParams(w_closest=(1.0, 100.0), iterations=2)
    items = []
    c = correspond(tube, _bent(tube), tube_markers, params, callback=items.append)
    # the markers phase reports its set-up (the first factorization follows), the map phase its start
    # align and the markers phase report their set-up, the map phase its steps (repeating a count)
    assert [p.phase for p in items] == ["align"] + ["markers"] * 3 + ["closest"] * 4 + ["map"] * 6
    assert [p.done for p in items] == [1, 2] + list(range(2, 9)) + [8, 8, 8, 8, 9] and {p.total for p in items} == {9}
    assert [p.message for p in items if p.phase == "map"][:4] == ["quality report: distances to the target",
                                                                  "quality report: flipped triangles",
                                                                  "pairing triangles: source to target",
                                                                  "pairing triangles: target to source"]
    closest = [p.data for p in items if p.phase == "closest"]
    assert [(d["step"], d["iteration"]) for d in closest] == [(1, 1), (1, 2), (2, 1), (2, 2)]
    assert all(np.isfinite(d["energy"]) and d["vertices"].shape == tube.vertices.shape for d in closest)
    np.testing.assert_array_equal(items[-1].data["vertices"], c.deformed)
    assert c.params["w_closest"] == [1.0, 100.0] and c.params["iterations"] == 2


@pytest.mark.parametrize("backend", ["cholespy", "splu"])
def test_backends_agree(tube, tube_markers, backend):
    target = _bent(tube)
    params = CorrespondenceParams(w_closest=(1.0, 100.0))
    a = correspond(tube, target, tube_markers, params)
    b = correspond(tube, target, tube_markers, CorrespondenceParams(w_closest=(1.0, 100.0), backend=backend))
    np.testing.assert_allclose(a.deformed, b.deformed, atol=1e-8)


# -- bad input --------------------------------------------------------------------


@pytest.mark.parametrize("pairs, fragment", [
    ([[0, 0], [5, 5]], "at least 3"),
    ([[0, 0], [1, 1], [2, 2]], "collinear"),                   # three vertices on one cap ring: see below
    ([[0, 0], [1, 1], [99999, 2]], "out of range|has"),
    ([[0, 0], [0, 1], [7, 7]], "used by markers"),
])
def test_bad_markers(tube, pairs, fragment):
    V = tube.vertices
    if fragment == "collinear":                                # make three markers exactly collinear
        line = np.flatnonzero((np.abs(V[:, 1] - 0.3) < 1e-12) & (np.abs(V[:, 2]) < 1e-12))[:3]
        pairs = np.stack([line, line], 1)
        assert len(line) == 3
    with pytest.raises(MarkerError, match=fragment):
        correspond(tube, tube, Markers(np.asarray(pairs)))


@pytest.mark.parametrize("kwargs", [dict(w_identity=0.0), dict(w_closest=(1.0, -1.0)), dict(iterations=0),
                                    dict(map_threshold=0.0), dict(frame_size=-1.0), dict(candidates=0)])
def test_bad_params(tube, tube_markers, kwargs):
    with pytest.raises(CorrespondenceError):
        correspond(tube, tube, tube_markers, CorrespondenceParams(**kwargs))


# -- the file -------------------------------------------------------------------------


def test_file_round_trip_and_refusals(tmp_path, tube, tube_markers):
    target = _bent(tube)
    c = correspond(tube, target, tube_markers, CorrespondenceParams(w_closest=(1.0, 100.0)))
    path = tmp_path / "corr.npz"
    c.save(path)
    with np.load(path, allow_pickle=False) as z:               # plain arrays only
        assert set(z.files) >= {"pairs", "deformed", "params", "source_hash", "target_hash", "markers_hash"}
    back = load_correspondence(path, tube, target, tube_markers)
    np.testing.assert_array_equal(back.pairs, c.pairs)
    np.testing.assert_array_equal(back.deformed, c.deformed)
    assert back.params == c.params
    scalars = {k: v for k, v in c.report.items() if not isinstance(v, list)}
    assert {k: back.report[k] for k in scalars} == pytest.approx(scalars)
    assert all(back.report[k] == v for k, v in c.report.items() if isinstance(v, list))   # region lists
    assert back.source_hash == mesh_hash(tube.vertices, tube.faces)
    assert back.markers_hash == markers_hash(tube_markers)
    with pytest.raises(CorrespondenceError, match="another target mesh"):
        load_correspondence(path, tube, tube)
    with pytest.raises(CorrespondenceError, match="another source mesh"):
        load_correspondence(path, target, target)
    moved = Markers(tube_markers.pairs[:-1])
    with pytest.raises(CorrespondenceError, match="other markers"):
        load_correspondence(path, tube, target, moved)
    junk = tmp_path / "junk.npz"
    np.savez(junk, a=np.zeros(3))
    with pytest.raises(CorrespondenceError, match="not a dtviewer correspondence"):
        load_correspondence(junk, tube, target)
    with pytest.raises(CorrespondenceError, match="no such"):
        load_correspondence(tmp_path / "missing.npz", tube, target)


def test_hashes_see_every_change(tube):
    h = mesh_hash(tube.vertices, tube.faces)
    V = tube.vertices.copy()
    V[3, 1] = np.nextafter(V[3, 1], 1.0)
    assert mesh_hash(V, tube.faces) != h
    F = tube.faces.copy()
    F[0] = F[0, [1, 2, 0]]
    assert mesh_hash(tube.vertices, F) != h
    assert markers_hash(Markers([[1, 2], [3, 4]])) != markers_hash(Markers([[1, 2], [3, 5]]))
    assert markers_hash(Markers([[1, 2]], ["a"])) == markers_hash(np.array([[1, 2]]))


def test_quality_report_counts(tube):
    """Half the target's triangles in the map, a known offset, one flipped triangle."""
    m = tube.n_faces
    pairs = np.stack([np.arange(m), np.arange(m) // 2 * 2], 1)
    shifted = tube.vertices.copy()
    rep = quality_report(tube, tube, Markers([[0, 0], [1, 1], [30, 30]]), shifted, pairs)
    assert rep["source_coverage"] == 1.0 and rep["target_coverage"] == pytest.approx(0.5, abs=1 / m)
    assert rep["mean_distance_pct"] == 0.0 and rep["flipped"] == 0 and rep["pairs"] == m
    shifted[0] += np.array([1.0, 0, 0]) * 0.01                   # vertex 0 off the surface (cap side)
    rep = quality_report(tube, tube, Markers([[0, 0], [1, 1], [30, 30]]), shifted, pairs)
    assert rep["marker_residual_max"] == pytest.approx(0.01)
    assert rep["max_distance_pct"] > 0


# -- the paper's data (runs in CI) --------------------------------------------------------


@pytest.fixture(scope="module")
def horse_camel_corr(horse, camel, horse_camel_markers):
    return correspond(horse, camel, horse_camel_markers)


@pytest.mark.shared
def test_horse_camel_quality(horse_camel_corr, horse, camel, horse_camel_markers, tmp_path):
    rep = horse_camel_corr.report
    assert len(horse_camel_markers) == 107
    assert rep["source_coverage"] >= 0.995 and rep["target_coverage"] >= 0.995, rep
    assert rep["mean_distance_pct"] <= 0.12, rep
    assert rep["p95_distance_pct"] <= 0.5, rep
    assert rep["marker_residual_max"] == 0.0
    assert rep["flipped"] <= 0.05 * horse.n_faces, rep
    # the map names valid triangles of both meshes and the file refuses swapped meshes
    P = horse_camel_corr.pairs
    assert P[:, 0].max() < horse.n_faces and P[:, 1].max() < camel.n_faces
    path = tmp_path / "hc.npz"
    horse_camel_corr.save(path)
    assert load_correspondence(path, horse, camel, horse_camel_markers).pairs.shape == P.shape
    with pytest.raises(CorrespondenceError):
        load_correspondence(path, camel, horse)
