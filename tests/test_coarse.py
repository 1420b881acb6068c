"""The decimated schedule for big sources (dtviewer.core.coarse and CorrespondenceParams.coarse_above)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core import coarse as coarse_mod
from dtviewer.core.closest import SurfaceQuery
from dtviewer.core import correspondence as corr_mod
from dtviewer.core.coarse import (SLIVER_QUALITY, carry, collapse_slivers, decimate, decimation_available,
                                  triangle_quality)
from dtviewer.core.correspondence import CorrespondenceError, CorrespondenceParams, correspond, correspond_iter
from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh, bbox_diagonal, vertex_normals
from dtviewer.core.transfer import Transfer
from meshes import cylinder, rotation, subdivide

needs_decimation = pytest.mark.skipif(not decimation_available(),
                                      reason="fast-simplification (the [fast] extra) is not installed")


def _grid(n: int = 12):
    """A flat ``n x n`` vertex grid in z = 0: ``(V, F)``."""
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


# -- decimation ----------------------------------------------------------------------------------


@needs_decimation
def test_decimate_returns_a_clean_mesh_of_about_the_size_asked():
    V, F = cylinder(40, 60)
    V, F = subdivide(V, F, 3)                      # flat pieces: quadric decimation leaves slivers there
    Vc, Fc = decimate(V, F, 2000)
    assert 1500 <= len(Fc) <= 2000
    used = np.zeros(len(Vc), bool)
    used[Fc.ravel()] = True
    assert used.all()
    assert (triangle_quality(Vc, Fc) >= SLIVER_QUALITY).all()
    assert len(np.unique(np.sort(Fc, axis=1), axis=0)) == len(Fc)
    # the decimated surface stays on the original one
    gap = SurfaceQuery(V, F).query(Vc, k=16, max_candidates=256).distances
    assert gap.max() < 0.01 * bbox_diagonal(V)


@needs_decimation
def test_degenerate_triangles_do_not_stall_the_decimation():
    V, F = subdivide(*cylinder(30, 40), 2)
    F = F.copy()
    F[::7, 2] = F[::7, 1]                          # one triangle in seven has no area
    Vc, Fc = decimate(V, F, 1000)
    assert 800 <= len(Fc) <= 1000
    assert (triangle_quality(Vc, Fc) >= SLIVER_QUALITY).all()


def test_decimate_keeps_a_mesh_already_small_enough():
    V, F = cylinder(10, 10)
    Vc, Fc = decimate(V, F, len(F))
    np.testing.assert_array_equal(Vc, V)
    np.testing.assert_array_equal(Fc, F)


def test_collapse_slivers_removes_needles_and_caps_and_leaves_good_meshes_alone():
    V, F = _grid(6)
    same_V, same_F = collapse_slivers(V, F)
    np.testing.assert_array_equal(same_V, V)
    np.testing.assert_array_equal(same_F, F)
    # a needle: vertex 7 moved almost onto vertex 8; a cap: vertex 14 moved onto the segment 13-15
    bad = V.copy()
    bad[7] = bad[8] + [1e-9, 0, 0]
    bad[14] = 0.5 * (bad[13] + bad[15]) + [0, 1e-9, 0]
    assert (triangle_quality(bad, F) < 1e-6).sum() >= 2
    Vc, Fc = collapse_slivers(bad, F)
    assert (triangle_quality(Vc, Fc) >= SLIVER_QUALITY).all()
    assert len(Fc) < len(F) and len(Vc) < len(V)
    # the flat square is still covered: same total area
    def area(V_, F_):
        return 0.5 * np.linalg.norm(np.cross(V_[F_[:, 1]] - V_[F_[:, 0]], V_[F_[:, 2]] - V_[F_[:, 0]]), axis=1).sum()
    assert area(Vc, Fc) == pytest.approx(area(V, F), rel=1e-6)


# -- carrying a deformation ----------------------------------------------------------------------


def test_a_similarity_of_the_coarse_mesh_carries_every_point_exactly(rng):
    Vc, Fc = cylinder(16, 10)
    P = subdivide(Vc, Fc, 3)[0] + 0.01 * rng.standard_normal((len(subdivide(Vc, Fc, 3)[0]), 3))
    R, t, s = rotation([0.3, -1.0, 0.5], 1.1), np.array([0.4, -2.0, 7.0]), 1.7
    moved = carry(P, Vc, Fc, s * Vc @ R.T + t)
    np.testing.assert_allclose(moved, s * P @ R.T + t, atol=1e-12)


def test_points_on_the_coarse_surface_follow_it_barycentrically(rng):
    Vc, Fc = cylinder(16, 10)
    f = rng.integers(0, len(Fc), 200)
    w = rng.dirichlet([1, 1, 1], 200)
    P = np.einsum("qk,qki->qi", w, Vc[Fc[f]])
    D = Vc + 0.05 * rng.standard_normal(Vc.shape)               # any deformation
    moved = carry(P, Vc, Fc, D)
    np.testing.assert_allclose(moved, np.einsum("qk,qki->qi", w, D[Fc[f]]), atol=1e-9)


def test_thin_parts_are_carried_by_their_own_side():
    """Two sheets 0.02 apart facing away from each other; the deformation pulls them 1 apart.
    A point just below the upper sheet (nearer the lower one) stays with the upper sheet when its
    normal is given."""
    V, F = _grid(8)
    lower = V - [0, 0, 0.01]
    upper = V + [0, 0, 0.01]
    Vc = np.concatenate([upper, lower])
    Fc = np.concatenate([F, F[:, ::-1] + len(V)])               # upper faces +z, lower faces -z
    P = np.array([[3.3, 3.6, -0.0005]])                         # nearer the lower sheet
    D = np.concatenate([upper + [0, 0, 0.5], lower - [0, 0, 0.5]])
    up = carry(P, Vc, Fc, D, normals=np.array([[0.0, 0.0, 1.0]]))
    assert up[0, 2] > 0.4
    down = carry(P, Vc, Fc, D)                                  # no normals: the closest sheet
    assert down[0, 2] < -0.4


def test_a_marker_takes_the_nearest_decimated_vertex_facing_its_way():
    """A point on the upper sheet (normal +z) but nearer the lower sheet's vertex takes the upper
    sheet's vertex when normals are given, the lower one's without."""
    from dtviewer.core.coarse import nearest_vertices

    V, F = _grid(4)
    Vc = np.concatenate([V + [0, 0, 0.01], V - [0, 0, 0.01]])
    Nc = np.concatenate([np.tile([0.0, 0, 1], (len(V), 1)), np.tile([0.0, 0, -1], (len(V), 1))])
    P = np.array([[1.0, 1.0, -0.002]])
    assert nearest_vertices(P, Vc)[0] == len(V) + 5
    assert nearest_vertices(P, Vc, np.array([[0.0, 0, 1]]), Nc)[0] == 5


# -- the correspondence --------------------------------------------------------------------------


@needs_decimation
def test_sources_below_the_default_threshold_take_the_full_schedule(horse_camel_small):
    src, tgt, markers = horse_camel_small
    a = correspond(src, tgt, markers)                                            # 16.8 k < 400 k
    b = correspond(src, tgt, markers, CorrespondenceParams(coarse_above=0))
    np.testing.assert_array_equal(a.deformed, b.deformed)
    np.testing.assert_array_equal(a.pairs, b.pairs)
    assert "coarse" not in a.report and a.report["schedule"] == "7 steps on the full mesh"


@pytest.fixture(scope="module")
def horse_camel_small(request):
    horse = request.getfixturevalue("horse")
    camel = request.getfixturevalue("camel")
    markers = request.getfixturevalue("horse_camel_markers")
    return horse, camel, markers


@needs_decimation
@pytest.mark.shared
def test_the_decimated_schedule_stays_within_its_stated_tolerance(horse_camel_small, horse_poses):
    """The horse decimated 3.4 x (5,000 triangles) for the schedule, the last step on the full
    horse: its map transfers the gallop within 0.5 % (mean) and 3 % (worst vertex) of the
    camel's diagonal of the full schedule's map, and the fit is as close to the camel."""
    src, tgt, markers = horse_camel_small
    exact = correspond(src, tgt, markers, CorrespondenceParams(coarse_above=0))
    fast = correspond(src, tgt, markers, CorrespondenceParams(coarse_above=10_000, coarse_triangles=5_000))
    info = fast.report["coarse"]
    assert 4_000 <= info["triangles"] <= 5_000 and info["fine_iterations"] == 1
    assert fast.report["unknowns"] == exact.report["unknowns"]          # the last step: the full system
    # markers exact, everything finite
    np.testing.assert_array_equal(fast.deformed[markers.source], tgt.vertices[markers.target])
    assert np.isfinite(fast.deformed).all()
    # as close to the target, every triangle matched
    assert fast.report["mean_distance_pct"] <= 1.25 * exact.report["mean_distance_pct"]
    assert fast.report["source_coverage"] >= 0.999 and fast.report["target_coverage"] >= 0.999
    d = bbox_diagonal(tgt.vertices)
    Te = Transfer(tgt, exact.pairs, source=src)
    Tf = Transfer(tgt, fast.pairs, source=src)
    diff = np.stack([np.linalg.norm(Te.pose(P) - Tf.pose(P), axis=1) / d for P in horse_poses.vertices])
    assert diff.mean() <= 0.005 and diff.max() <= 0.03
    # and it is a different map, not the same solve again
    assert diff.mean() > 1e-6


@needs_decimation
def test_progress_of_the_decimated_schedule_and_a_cancel_in_it(monkeypatch):
    V, F = cylinder(30, 40)
    src = Mesh(*subdivide(V, F, 2))
    tgt = Mesh(V * [1.1, 0.9, 1.2], F)
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    markers = Markers(np.stack([ids, ids], 1))
    params = CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_200)
    items = []
    c = correspond(src, tgt, markers, params, callback=items.append)
    assert items[1].message.startswith(f"decimating the {src.n_faces:,}-triangle source to about 1,200 triangles")
    coarse_steps = [p for p in items if p.message.startswith("decimated source: w_C")]
    assert len(coarse_steps) == len(params.w_closest)
    assert all("vertices" not in p.data for p in coarse_steps)         # the decimated mesh is not the source
    carried = [p for p in items if p.message.startswith("carried")]
    assert len(carried) == 1 and carried[0].data["vertices"].shape == src.vertices.shape
    last = [p for p in items if p.message.startswith("full source: w_C 5000 (full mesh 1/1)")]
    assert len(last) == 1 and last[0].data["step"] == len(params.w_closest) + 1
    assert all(p.data.get("steps") == len(params.w_closest) + 1 for p in items)     # every report, the map's too
    assert [p.done for p in items] == sorted(p.done for p in items) and items[-1].done == items[-1].total
    np.testing.assert_array_equal(items[-1].data["vertices"], c.deformed)
    assert c.report["schedule"] == f"7 steps on {c.report['coarse']['triangles']:,} triangles + 1 on the full mesh"
    # a cancel during the decimated schedule: no full-mesh system is built
    built = []
    real = corr_mod._System.__init__
    monkeypatch.setattr(corr_mod._System, "__init__", lambda self, V, *a: built.append(len(V)) or real(self, V, *a))
    gen = correspond_iter(src, tgt, markers, params)
    for p in gen:
        if p.message.startswith("decimated source: w_C 100 "):
            break
    gen.close()
    assert built == [c.report["coarse"]["vertices"]]


@needs_decimation
def test_markers_sharing_a_decimated_vertex_and_seams():
    """Two markers next to each other fall on one decimated vertex (the first one steers the
    decimated fit); on the full mesh every marker is exact, also on a source cut at a seam."""
    V, F = cylinder(30, 40)
    src = Mesh(*subdivide(V, F, 2))
    Vs, Fs = src.vertices, src.faces
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    nb = int(np.argsort(np.linalg.norm(Vs - Vs[ids[3]], axis=1))[1])
    pairs = np.concatenate([np.stack([ids, ids], 1), [[nb, ids[3] + 1]]])
    tgt = Mesh(V * [1.1, 0.9, 1.2], F)
    params = CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_200)
    c = correspond(src, tgt, Markers(pairs), params)
    np.testing.assert_array_equal(c.deformed[pairs[:, 0]], tgt.vertices[pairs[:, 1]])
    assert c.report["coarse"]["markers"] == len(pairs) - 1
    # cut the source at vertex 40 (not a marker): every other face around it takes a copy at its position
    v = 40
    assert v not in pairs[:, 0]
    Fs2 = Fs.copy()
    around = np.flatnonzero((Fs == v).any(axis=1))[::2]
    Fs2[around] = np.where(Fs2[around] == v, len(Vs), Fs2[around])
    seam = Mesh(np.concatenate([Vs, Vs[v:v + 1]]), Fs2)
    c2 = correspond(seam, tgt, Markers(pairs), params)
    np.testing.assert_array_equal(c2.deformed[len(Vs)], c2.deformed[v])       # the copies move together
    np.testing.assert_array_equal(c2.deformed[pairs[:, 0]], tgt.vertices[pairs[:, 1]])
    # welded, the cut source is the uncut one: the same fit
    assert np.abs(c2.deformed[: len(Vs)] - c.deformed).max() <= 1e-9 * bbox_diagonal(tgt.vertices)


def test_without_the_decimation_package_the_full_schedule_runs_and_says_how_to_speed_it_up(monkeypatch):
    V, F = cylinder(30, 40)
    src, tgt = Mesh(V, F), Mesh(V * 1.1, F)
    ids = np.linspace(0, len(V) - 3, 10).astype(int)
    markers = Markers(np.stack([ids, ids], 1))
    params = CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_000)
    monkeypatch.setattr(corr_mod, "decimation_available", lambda: False)
    items = []
    c = correspond(src, tgt, markers, params, callback=items.append)
    assert "coarse" not in c.report
    assert "pip install 'dtviewer[fast]'" in items[0].message
    full = correspond(src, tgt, markers, CorrespondenceParams(coarse_above=0))
    np.testing.assert_array_equal(c.deformed, full.deformed)


def test_decimation_names_the_extra_when_the_package_is_missing(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_package(name, *a, **k):
        if name == "fast_simplification":
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_package)
    assert not coarse_mod.decimation_available()
    V, F = cylinder(20, 24)
    with pytest.raises(ImportError, match=r"dtviewer\[fast\]"):
        decimate(V, F, 100)


@pytest.mark.parametrize("field, value, words", [("coarse_above", -1, "coarse_above must be >= 0"),
                                                 ("coarse_triangles", 10, "coarse_triangles must be >= 1,000"),
                                                 ("fine_iterations", -1, "fine_iterations must be >= 0")])
def test_bad_coarse_parameters_are_refused(field, value, words):
    with pytest.raises(CorrespondenceError, match=words):
        CorrespondenceParams(**{field: value}).validate()


def test_coarse_parameters_round_trip_and_old_files_get_the_defaults():
    p = CorrespondenceParams(coarse_above=5, coarse_triangles=2_000, fine_iterations=2)
    assert CorrespondenceParams.from_dict(p.to_dict()) == p
    old = {k: v for k, v in CorrespondenceParams().to_dict().items() if not k.startswith(("coarse", "fine"))}
    assert CorrespondenceParams.from_dict(old) == CorrespondenceParams()


@needs_decimation
def test_cli_options_set_the_decimated_schedule(tmp_path, capsys):
    import json

    from dtviewer.cli import main
    from dtviewer.core.correspondence import load_correspondence
    from dtviewer.core.markers import save_markers
    from dtviewer.core.meshio import write_obj

    V, F = cylinder(30, 40)
    write_obj(tmp_path / "src.obj", *subdivide(V, F, 2))
    write_obj(tmp_path / "tgt.obj", V * [1.1, 0.9, 1.2], F)
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    save_markers(tmp_path / "m.cons", Markers(np.stack([ids, ids], 1)))
    args = ["correspond", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "tgt.obj"),
            "--markers", str(tmp_path / "m.cons"), "-o", str(tmp_path / "c.npz"), "-q"]
    assert main(args + ["--coarse-triangles", "10"]) == 2
    assert "--coarse-triangles must be >= 1,000, got 10" in capsys.readouterr().err
    assert not (tmp_path / "c.npz").exists()
    assert main(args + ["--coarse-above", "1000", "--coarse-triangles", "1200", "--fine-iterations", "2",
                        "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["coarse"]["fine_iterations"] == 2 and out["coarse"]["triangles"] <= 1200
    saved = load_correspondence(tmp_path / "c.npz", tmp_path / "src.obj", tmp_path / "tgt.obj")
    assert saved.params["coarse_above"] == 1000 and saved.params["fine_iterations"] == 2


@needs_decimation
def test_the_full_mesh_system_factorized_once_is_ordered_by_amd(monkeypatch):
    """The last step on the full mesh is one factorization: CHOLMOD's AMD ordering alone (its
    default analysis tries METIS on big systems, several times longer); the decimated schedule's
    eight keep the default."""
    pytest.importorskip("sksparse")
    orderings = []
    real = corr_mod.Factor

    def recording(*a, **k):
        orderings.append(k.get("ordering"))
        return real(*a, **k)

    monkeypatch.setattr(corr_mod, "Factor", recording)
    V, F = cylinder(30, 40)
    src = Mesh(*subdivide(V, F, 2))
    tgt = Mesh(V * [1.1, 0.9, 1.2], F)
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    params = CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_200, backend="cholmod")
    fast = correspond(src, tgt, Markers(np.stack([ids, ids], 1)), params)
    assert orderings == ["default", "amd"]
    exact = correspond(src, tgt, Markers(np.stack([ids, ids], 1)),
                       CorrespondenceParams(coarse_above=0, backend="cholmod"))
    assert orderings == ["default", "amd", "default"]
    assert np.isfinite(fast.deformed).all() and np.isfinite(exact.deformed).all()


@needs_decimation
def test_the_decimated_fit_holds_each_marker_vertex_where_the_marker_would_put_it():
    """The target is an affine copy of the source (same vertices, same ids): the right answer is
    the affine map of every vertex. A decimated vertex standing for a marker is held at the
    target marker moved by its offset from the marker (held on the target marker itself, the
    decimated fit slid by that offset: a median error of 3 edges and 139 flipped triangles)."""
    V, F = subdivide(*cylinder(30, 40), 3)
    A = np.array([[1.1, 0.1, 0.0], [0.0, 0.9, 0.05], [0.0, 0.0, 1.2]])
    src, tgt = Mesh(V, F), Mesh(V @ A.T + [0.3, -0.2, 0.1], F)
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    c = correspond(src, tgt, Markers(np.stack([ids, ids], 1)),
                   CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_200))
    edge = np.median(np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1))
    err = np.linalg.norm(c.deformed - tgt.vertices, axis=1) / edge
    assert np.median(err) < 0.5 and c.report["flipped"] <= 5


@needs_decimation
def test_fine_iterations_beyond_the_schedule_and_zero():
    V, F = cylinder(30, 40)
    src = Mesh(*subdivide(V, F, 2))
    tgt = Mesh(V * [1.1, 0.9, 1.2], F)
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    markers = Markers(np.stack([ids, ids], 1))
    items = []
    many = correspond(src, tgt, markers, CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_200,
                                                             fine_iterations=20), callback=items.append)
    # as many full-mesh solves as the schedule has (7), said so, and the progress counts them
    assert many.report["coarse"]["fine_iterations"] == 7 and many.report["factorizations"] == 7
    assert many.report["schedule"].endswith("+ 7 on the full mesh")
    closest = [p for p in items if p.phase == "closest"]
    assert max(p.data["step"] for p in closest) == closest[-1].data["steps"] == 14
    first_map = next(p for p in items if p.phase == "map")
    assert first_map.done == closest[-1].done + 1 and items[-1].done == items[-1].total
    # none: the carried fit as it is, with the decimated solve's figures and the markers exact
    none = correspond(src, tgt, markers, CorrespondenceParams(coarse_above=1_000, coarse_triangles=1_200,
                                                             fine_iterations=0))
    assert none.report["schedule"].endswith("+ 0 on the full mesh")
    assert none.report["factorizations"] == 8 and none.report["unknowns"] == none.report["coarse"]["unknowns"]
    np.testing.assert_array_equal(none.deformed[ids], tgt.vertices[ids])
    assert np.isfinite(none.deformed).all()
