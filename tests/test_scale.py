"""Scale: the fast paths give the reference paths' results, long set-ups report progress, and a
solve that cannot fit in memory stops before it starts (dtviewer.core.memory)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dtviewer.core import correspondence as corr_mod
from dtviewer.core.correspondence import CorrespondenceParams, correspond, correspond_iter
from dtviewer.core import linalg as linalg_mod
from dtviewer.core.linalg import Factor, cholmod_available, multi_solve_available
from dtviewer.core.markers import Markers
from dtviewer.core.memory import (MemoryBudgetError, available_bytes, estimate_correspondence_bytes,
                                  estimate_transfer_bytes)
from dtviewer.core.meshio import Mesh, bbox_diagonal
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer, TransferError
from meshes import bend_twist, cylinder, subdivide

needs_cholmod = pytest.mark.skipif(not cholmod_available(),
                                   reason="scikit-sparse (the [fast] extra) is not installed")


def test_subdivide_keeps_the_surface_and_the_original_vertex_indices():
    V, F = cylinder(10, 6)
    for s in (2, 3, 5):
        Vs, Fs = subdivide(V, F, s)
        assert len(Fs) == s * s * len(F)
        np.testing.assert_array_equal(Vs[: len(V)], V)                 # markers stay valid
        area = lambda V_, F_: np.linalg.norm(np.cross(V_[F_[:, 1]] - V_[F_[:, 0]],  # noqa: E731
                                                      V_[F_[:, 2]] - V_[F_[:, 0]]), axis=1)
        np.testing.assert_allclose(area(Vs, Fs).sum(), area(V, F).sum(), rtol=1e-12)
        edges = np.unique(np.sort(np.concatenate([Fs[:, [0, 1]], Fs[:, [1, 2]], Fs[:, [2, 0]]]), 1), axis=0)
        assert len(Vs) - len(edges) + len(Fs) == 2                     # still one closed sphere
        # consistent orientation: every interior edge is used once in each direction
        directed = np.concatenate([Fs[:, [0, 1]], Fs[:, [1, 2]], Fs[:, [2, 0]]])
        assert len(np.unique(directed, axis=0)) == len(directed)


@needs_cholmod
def test_cholmod_refactor_reuses_the_analysis_and_equals_a_dense_solve(rng):
    V, F = subdivide(*cylinder(12, 8), 2)
    T = Transfer((V, F), None, source=(V, F))
    K = sp.csc_matrix(T._K_ff)
    B = rng.normal(size=(K.shape[0], 5))
    for supernodal in (False, True):
        f = Factor(sp.tril(K, format="csc"), "cholmod", lower=True, supernodal=supernodal)
        np.testing.assert_allclose(f.solve(B), np.linalg.solve(K.toarray(), B), atol=1e-9)
    analysis = f._cholmod
    K2 = (K + sp.diags(rng.uniform(0.5, 2.0, K.shape[0]))).tocsc()     # same pattern, new values
    f.refactor(sp.tril(K2, format="csc"))
    assert f._cholmod is analysis
    np.testing.assert_allclose(f.solve(B), np.linalg.solve(K2.toarray(), B), atol=1e-9)
    # the full matrix works as well (the lower triangle is taken)
    np.testing.assert_allclose(Factor(K, "cholmod").solve(B), np.linalg.solve(K.toarray(), B), atol=1e-9)


def _tube_case():
    V, F = cylinder(24, 30)
    src = Mesh(V, F)
    tgt = Mesh(*subdivide(bend_twist(V, 0.5, 0.4) * [1.1, 0.9, 1.0], F, 2))
    ids = np.linspace(0, len(V) - 3, 12).astype(int)
    return src, tgt, Markers(np.stack([ids, ids], 1))


@needs_cholmod
def test_correspondence_with_cholmod_equals_qdldl():
    src, tgt, markers = _tube_case()
    a = correspond(src, tgt, markers, CorrespondenceParams(backend="qdldl"))
    b = correspond(src, tgt, markers, CorrespondenceParams(backend="cholmod"))
    assert np.abs(a.deformed - b.deformed).max() <= 1e-9 * bbox_diagonal(tgt.vertices)
    np.testing.assert_array_equal(a.pairs, b.pairs)


@needs_cholmod
@pytest.mark.shared
def test_horse_camel_correspondence_with_cholmod_equals_qdldl(horse, camel, horse_camel_markers):
    a = correspond(horse, camel, horse_camel_markers, CorrespondenceParams(backend="qdldl"))
    b = correspond(horse, camel, horse_camel_markers, CorrespondenceParams(backend="cholmod"))
    assert np.abs(a.deformed - b.deformed).max() <= 1e-9 * bbox_diagonal(camel.vertices)
    np.testing.assert_array_equal(a.pairs, b.pairs)
    # "auto" keeps QDLDL at this size: the result is unchanged bit for bit
    c = correspond(horse, camel, horse_camel_markers)
    np.testing.assert_array_equal(c.deformed, a.deformed)


def test_auto_backend_switches_to_cholmod_for_large_systems(monkeypatch):
    src, tgt, markers = _tube_case()
    used = []
    original = corr_mod.Factor

    def spy(K, backend="auto", **kw):
        used.append(backend)
        return original(K, backend, **kw)

    monkeypatch.setattr(corr_mod, "Factor", spy)
    monkeypatch.setattr(corr_mod, "_CHOLMOD_MIN_UNKNOWNS", 10)
    c = correspond(src, tgt, markers, CorrespondenceParams(w_closest=(1.0, 10.0)))
    assert used == (["cholmod"] if cholmod_available() else [])     # analyzed once, refactored after
    assert c.report["factorizations"] == 3


def test_transfer_prepare_reports_progress_and_equals_the_constructor():
    V, F = cylinder(16, 12)
    gen = Transfer.prepare((V, F), None, source=(V, F))
    items = []
    while True:
        try:
            items.append(next(gen))
        except StopIteration as stop:
            T = stop.value
            break
    assert {p.phase for p in items} == {"factorize"}
    assert [p.done for p in items] == list(range(1, len(items) + 1)) and items[-1].done == items[-1].total
    P = bend_twist(V, 0.6, 0.5)
    np.testing.assert_array_equal(T.pose(P), Transfer((V, F), None, source=(V, F)).pose(P))
    # cancelling between steps stops the work
    gen = Transfer.prepare((V, F), None, source=(V, F))
    next(gen)
    gen.close()
    with pytest.raises(StopIteration):
        next(gen)


def test_memory_check_stops_before_the_work(monkeypatch):
    V, F = cylinder(16, 12)
    src, tgt, markers = _tube_case()
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "1M")
    assert available_bytes() == 1 << 20
    with pytest.raises(MemoryBudgetError, match=r"needs about .* GiB of memory but the limit DTVIEWER_MEMORY_LIMIT=1M allows 1 MiB"):
        Transfer((V, F), None, source=(V, F))
    gen = correspond_iter(src, tgt, markers)
    with pytest.raises(MemoryBudgetError, match="correspondence"):
        next(gen)
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "0")          # 0: no check
    assert available_bytes() is None
    Transfer((V, F), None, source=(V, F))
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "lots")
    with pytest.raises(MemoryBudgetError, match="not a size"):
        available_bytes()


def test_memory_estimates_grow_with_the_mesh():
    small = estimate_transfer_bytes(22_000, 44_000, 44_000, 8_400, 17_000)
    big = estimate_transfer_bytes(1_400_000, 2_800_000, 2_800_000, 1_400_000, 2_800_000)
    assert 0 < small < 1 << 30 < big
    assert estimate_correspondence_bytes(8_400, 17_000, 22_000, 44_000) < 1 << 30
    # a little faster than linear (the factor's fill): 16x the mesh needs more than 16x the memory
    c1 = estimate_correspondence_bytes(170_000, 340_000, 22_000, 44_000) - estimate_correspondence_bytes(0, 0, 0, 0)
    c16 = estimate_correspondence_bytes(2_720_000, 5_440_000, 22_000, 44_000) - estimate_correspondence_bytes(0, 0, 0, 0)
    assert c16 > 16 * c1


def test_the_correspondence_estimate_bounds_the_measured_peaks_within_a_factor_two():
    """An upper bound of every peak bench_scale.py measured (so the check never refuses a solve that
    fits) that is not so loose it refuses solves that would fit in half the memory."""
    from dtviewer.core.memory import CORRESPONDENCE_PEAKS

    for n_s, m_s, n_t, m_t, peak in CORRESPONDENCE_PEAKS:
        assert peak < estimate_correspondence_bytes(n_s, m_s, n_t, m_t) < 2 * peak


def test_cli_refuses_a_transfer_that_does_not_fit(tmp_path, monkeypatch, capsys):
    from dtviewer.cli import main
    from dtviewer.core.meshio import write_obj

    V, F = cylinder(12, 8)
    write_obj(tmp_path / "a.obj", V, F)
    write_obj(tmp_path / "p.obj", bend_twist(V, 0.3, 0.2), F)
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "1M")
    code = main(["transfer", "--source", str(tmp_path / "a.obj"), "--target", str(tmp_path / "a.obj"),
                 "--poses", str(tmp_path / "p.obj"), "-o", str(tmp_path / "out"), "-q"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "GiB of memory" in err[0] and "DTVIEWER_MEMORY_LIMIT" in err[0]
    assert not (tmp_path / "out" / "p.obj").exists()


def test_batched_poses_equal_one_pose_at_a_time_and_the_gradient_path(rng):
    V, F = cylinder(16, 12)
    Vs, Fs = subdivide(V, F, 2)
    target = (bend_twist(Vs, 0.2, 0.1) * [1.2, 1.0, 0.8], Fs)
    pairs = np.stack([np.repeat(np.arange(len(F)), 4), np.arange(4 * len(F))], 1)   # coarse -> fine
    feet = [0, 5, 9]
    T = Transfer(target, pairs, source=(V, F), constraints=feet)
    poses = np.stack([bend_twist(V, a, 0.7 * a) + rng.normal(scale=1e-3, size=V.shape) for a in np.linspace(0.1, 1, 37)])
    cps = [target[0][feet] + 0.01 * i for i in range(len(poses))]
    diag = bbox_diagonal(target[0])
    one = np.stack([T.pose(P, cp) for P, cp in zip(poses, cps)])
    batch = T.poses(poses, cps)
    assert np.abs(batch - one).max() <= 1e-12 * diag
    seq = run(T.sequence(poses, cps))                       # 37 poses: batches of 16, 16, 5
    assert np.abs(seq - one).max() <= 1e-12 * diag
    # and the fast path equals the reference path through the gradients
    for P, cp, X in list(zip(poses, cps, one))[::9]:
        ref = T.solve(T.gradients(P), displacement=T.displacement(P), constraint_positions=cp)
        assert np.abs(ref - X).max() <= 1e-9 * diag


@pytest.mark.shared
def test_horse_camel_sequence_batched_equals_pose(horse, camel, horse_poses, horse_camel_markers):
    from dtviewer.core.correspondence import correspond

    c = correspond(horse, camel, horse_camel_markers)
    T = Transfer(camel, c.pairs, source=horse)
    one = np.stack([T.pose(P) for P in horse_poses.vertices])
    seq = run(T.sequence(horse_poses.vertices))
    assert np.abs(seq - one).max() <= 1e-9 * bbox_diagonal(camel.vertices)
    ref = T.solve(T.gradients(horse_poses.vertices[3]), displacement=T.displacement(horse_poses.vertices[3]))
    assert np.abs(ref - one[3]).max() <= 1e-9 * bbox_diagonal(camel.vertices)


@needs_cholmod
def test_transfer_auto_backend_is_cholmod_and_equals_cholespy():
    V, F = cylinder(20, 16)
    P = bend_twist(V, 0.7, 0.4)
    auto = Transfer((V, F), None, source=(V, F))
    assert auto.backend == "cholmod"
    other = Transfer((V, F), None, source=(V, F), backend="cholespy")
    assert np.abs(auto.pose(P) - other.pose(P)).max() <= 1e-9 * bbox_diagonal(V)
    np.testing.assert_allclose(auto.pose(P), P, atol=1e-9)           # self-transfer is exact


needs_multi = pytest.mark.skipif(not multi_solve_available(),
                                 reason="numba and scikit-sparse (the [fast] extra) are not installed")


@needs_multi
@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-5)])
def test_multi_column_solve_equals_a_dense_solve(rng, dtype, tol):
    V, F = subdivide(*cylinder(12, 8), 2)
    T = Transfer((V, F), None, source=(V, F))
    K = sp.csc_matrix(T._K_ff)
    f = Factor(K, "cholmod")
    M = f.multi_solver(dtype)
    assert M is not None and M.dtype == dtype
    B = rng.normal(size=(K.shape[0], 7))
    ref = np.linalg.solve(K.toarray(), B)
    assert np.abs(M.solve(B) - ref).max() <= tol * np.abs(ref).max()
    assert np.abs(M.solve(B[:, 2]) - ref[:, 2]).max() <= tol * np.abs(ref).max()
    p = f.permutation()
    assert np.abs(M.solve_permuted(B[p].copy()) - ref[p]).max() <= tol * np.abs(ref).max()
    # a refactorization drops the solver made from the old factor
    f.refactor(sp.tril(K + sp.eye(K.shape[0]), format="csc"))
    assert f.multi_solver(dtype) is not M


def _feet_case(rng, count=37):
    V, F = cylinder(16, 12)
    Vs, Fs = subdivide(V, F, 2)
    target = (bend_twist(Vs, 0.2, 0.1) * [1.2, 1.0, 0.8] + [5.0, -3.0, 40.0], Fs)   # far from the origin
    pairs = np.stack([np.repeat(np.arange(len(F)), 4), np.arange(4 * len(F))], 1)   # coarse -> fine
    poses = np.stack([bend_twist(V, a, 0.7 * a) + rng.normal(scale=1e-3, size=V.shape)
                      for a in np.linspace(0.1, 1, count)])
    return (V, F), target, pairs, poses


@needs_multi
@pytest.mark.parametrize("anchor", ["centroid", "none", "vertex:7"])
def test_multi_column_batches_equal_pose_and_float32_keeps_1e6_of_the_diagonal(rng, anchor):
    source, target, pairs, poses = _feet_case(rng)
    feet = [0, 5, 9]
    T = Transfer(target, pairs, source=source, constraints=feet, anchor=anchor)
    assert T.backend == "cholmod" and T.multi_solver() is not None
    cps = [target[0][feet] + 0.01 * i for i in range(len(poses))]
    diag = bbox_diagonal(target[0])
    one = np.stack([T.pose(P, cp) for P, cp in zip(poses, cps)])       # one pose: CHOLMOD's solve
    assert len(poses) >= T.MULTI_MIN
    T.MULTI_SEQUENCE_WORK = 0                                           # sequences of any length use it
    assert np.abs(T.poses(poses, cps) - one).max() <= 1e-9 * diag
    assert np.abs(run(T.sequence(poses, cps)) - one).max() <= 1e-9 * diag
    single = run(T.sequence(poses, cps, precision="float32"))
    err = np.abs(single - one).max()
    assert 0 < err <= 1e-6 * diag                                        # rounded, but within 1e-6
    assert np.abs(T.poses(poses[:5], cps[:5], precision="float32") - one[:5]).max() <= 1e-6 * diag
    with pytest.raises(TransferError):
        T.poses(poses, precision="half")


@needs_multi
def test_a_short_sequence_does_not_load_the_kernels(rng, monkeypatch):
    """Loading numba's kernels costs a few tenths of a second: a sequence too short to repay it uses
    CHOLMOD's solve (the same results), even when the kernels are already loaded (the path depends
    on the inputs only, so the same sequence gives the same bits in any process)."""
    import sys

    source, target, pairs, poses = _feet_case(rng, 9)
    T = Transfer(target, pairs, source=source)
    one = np.stack([T.pose(P) for P in poses])
    import dtviewer.core._kernels  # noqa: F401 - loaded, as by an earlier long sequence

    assert "dtviewer.core._kernels" in sys.modules
    assert not T._multi_pays(len(poses)) and T._multi_pays(10 ** 9)
    calls = []
    monkeypatch.setattr(T, "multi_solver", lambda *a: calls.append(a))
    seq = run(T.sequence(poses, precision="float32"))
    assert calls == [] and np.abs(seq - one).max() <= 1e-12 * bbox_diagonal(target[0])


def test_batches_without_the_multi_column_solve_equal_pose(rng, monkeypatch):
    """Without numba (or with cholespy) the batched path uses the factor's own solve: same result."""
    source, target, pairs, poses = _feet_case(rng, 9)
    monkeypatch.setattr(linalg_mod, "multi_solve_available", lambda: False)
    for backend in ("auto", "cholespy"):
        T = Transfer(target, pairs, source=source, backend=backend)
        assert T.multi_solver() is None and T.multi_solver("float32") is None
        one = np.stack([T.pose(P) for P in poses])
        diag = bbox_diagonal(target[0])
        assert np.abs(T.poses(poses) - one).max() <= 1e-12 * diag
        assert np.abs(T.poses(poses, precision="float32") - one).max() <= 1e-12 * diag


@pytest.mark.shared
@needs_multi
def test_horse_camel_multi_column_sequence(horse, camel, horse_poses, horse_camel_markers):
    c = correspond(horse, camel, horse_camel_markers)
    T = Transfer(camel, c.pairs, source=horse)
    T.MULTI_SEQUENCE_WORK = 0
    P = np.concatenate([horse_poses.vertices] * 4)                     # 40 poses: batches of 32 and 8
    one = np.stack([T.pose(p) for p in horse_poses.vertices])
    diag = bbox_diagonal(camel.vertices)
    seq = run(T.sequence(P)).reshape(4, len(one), *one.shape[1:])
    assert np.abs(seq - one[None]).max() <= 1e-9 * diag
    single = run(T.sequence(P, precision="float32")).reshape(4, len(one), *one.shape[1:])
    assert np.abs(single - one[None]).max() <= 1e-6 * diag


def test_correspondence_report_reuses_the_loop_structure_with_the_same_figures():
    """The correspondence's report measures with the closest-point structure of its loop (in its
    work frame) instead of building a second one: the same figures as quality_report builds."""
    from dtviewer.core.correspondence import quality_report

    src, tgt, markers = _tube_case()
    c = correspond(src, tgt, markers)
    again = quality_report(src, tgt, markers, c.deformed, c.pairs)
    for key in ("mean_distance_pct", "p95_distance_pct", "max_distance_pct"):
        assert abs(c.report[key] - again[key]) <= 1e-9 * max(again[key], 1e-12), key
    for key in ("flipped", "pairs", "source_coverage", "target_coverage", "distance_certified"):
        assert c.report[key] == again[key], key


def test_the_timeline_session_solves_with_the_best_backend():
    """The viewer's timeline factorizes like the CLI: CHOLMOD when the [fast] extra is there (it
    asked for cholespy explicitly before)."""
    from dtviewer.app.playback import TransferSession
    from dtviewer.core.linalg import resolve_backend

    V, F = cylinder(12, 8)
    poses = np.stack([bend_twist(V, a, 0.5 * a) for a in (0.2, 0.6)])
    s = TransferSession(Mesh(V, F), Mesh(V, F), None, poses)
    assert s.transfer.backend == resolve_backend("auto")
    np.testing.assert_allclose(s.transfer.pose(poses[1]), poses[1], atol=1e-9)     # self-transfer


def test_the_factorization_step_says_how_long_it_may_take_and_a_cancel_after_it_stops(monkeypatch):
    from dtviewer.core import transfer as transfer_mod
    from dtviewer.core.linalg import estimate_factor_seconds

    from dtviewer.core import linalg

    # the quiet development machine: simplicial 2.8 s at 539 k unknowns with CHOLMOD's default
    # ordering (supernodal 3.5 s at 1.4 M, METIS-ordered 5.5 s: tests/test_transfer_assembly.py),
    # growing faster than the size
    monkeypatch.setattr(linalg, "ORDERED_FROM", 10**9)
    assert estimate_factor_seconds(539_000) == pytest.approx(2.8)
    assert estimate_factor_seconds(22_000) < 0.1
    V, F = cylinder(16, 12)
    monkeypatch.setattr(transfer_mod, "estimate_factor_seconds", lambda n, backend="auto", kept=True: 30.0)
    gen = Transfer.prepare((V, F), None, source=(V, F))
    items = [next(gen), next(gen)]
    assert "factorizing" in items[1].message and "estimated 30 s" in items[1].message
    assert "no progress until it ends" in items[1].message and items[1].data["estimated_seconds"] == 30.0
    after = next(gen)                                # the factorization ran: its time is reported
    assert "factorized" in after.message and " s; " in after.message
    gen.close()                                      # a cancel here drops the work
    with pytest.raises(StopIteration):
        next(gen)
    T = Transfer((V, F), None, source=(V, F))
    assert 0 < T.factorization_seconds <= T.factor_seconds


def test_the_batch_shrinks_to_its_memory_budget_with_the_same_results(rng):
    source, target, pairs, poses = _feet_case(rng, 11)
    T = Transfer(target, pairs, source=source)
    one = np.stack([T.pose(P) for P in poses])
    assert T.batch_size() == T.BATCH
    per_pose = 24 * (len(T._layout.free) + len(target[0]) + len(source[0]) + len(source[1]))
    T.BATCH_BYTES = 3 * per_pose + 1
    assert T.batch_size() == 3
    sizes, solve = [], T._poses
    T._poses = lambda ws, *a: (sizes.append(ws["W"].shape[1]), solve(ws, *a))[1]
    out = run(T.sequence(poses))
    assert np.abs(out - one).max() <= 1e-9 * bbox_diagonal(target[0])
    assert sizes == [3, 3, 3, 2]
    T.BATCH_BYTES = 1
    assert T.batch_size() == 1


def test_closest_point_queries_in_chunks_give_the_same_answers(rng):
    """Big queries are answered a chunk at a time (bounded temporaries: a 1 M-triangle source's
    report queried 550 k points at once, several GiB): the same answers as all at once."""
    from dtviewer.core.closest import SurfaceQuery

    V, F = subdivide(*cylinder(16, 12), 2)
    q = SurfaceQuery(V, F)
    P = V[rng.integers(0, len(V), 700)] + rng.normal(scale=0.05, size=(700, 3))
    N = rng.normal(size=(700, 3))
    whole = q.query(P, N, k=4, max_candidates=32)
    q.CHUNK = 64
    parts = q.query(P, N, k=4, max_candidates=32)
    for f in ("points", "distances", "faces", "valid", "certified"):
        np.testing.assert_array_equal(getattr(parts, f), getattr(whole, f))


def _growing_search(c_from, n_from, c_to, n_to, threshold, k=8):
    """The pairing's search before it sorted normals into cones: ever more neighbours (x4) until a
    compatible one or the threshold (the reference the cones must reproduce)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(c_to)
    best = np.full(len(c_from), -1, np.int64)
    todo = np.arange(len(c_from))
    kk = min(k, len(c_to))
    while todo.size:
        d, idx = tree.query(c_from[todo], k=kk, distance_upper_bound=threshold)
        d, idx = d.reshape(len(todo), -1), idx.reshape(len(todo), -1)
        found = np.isfinite(d)
        safe = np.where(found, idx, 0)
        ok = found & (np.einsum("qki,qi->qk", n_to[safe], n_from[todo]) > 0)
        has = ok.any(axis=1)
        best[todo[has]] = safe[has, ok.argmax(axis=1)[has]]
        more = ~has & found[:, -1]
        if kk >= len(c_to) or not more.any():
            break
        todo, kk = todo[more], min(kk * 4, len(c_to))
    return best


def _folded_sheets(rng, n, up):
    """Points on two nearly touching sheets facing away from each other (a thin part), a share
    ``up`` on the upper one, with noisy normals and a few zero ones."""
    xy = rng.uniform(-1, 1, (n, 2))
    side = (rng.uniform(size=n) < up).astype(int)
    c = np.column_stack([xy, np.where(side == 1, 0.002, -0.002) + rng.normal(scale=1e-4, size=n)])
    nrm = np.column_stack([rng.normal(scale=0.4, size=(n, 2)), np.where(side == 1, 1.0, -1.0)])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm[rng.choice(n, 5, replace=False)] = 0.0
    return c, nrm


def test_closest_compatible_is_the_exact_closest_facing_the_same_way(rng, monkeypatch):
    """The pairing's search (cones of normals for the points whose nearest neighbours all face away)
    gives the exact answer: a brute-force search over every pair, on two sheets where most points
    need it, in small blocks as well."""
    c_to, n_to = _folded_sheets(rng, 4000, 0.005)       # the upper sheet's points: their 128 nearest
    c_from, n_from = _folded_sheets(rng, 1500, 0.8)      # neighbours mostly face away
    seen = []
    real = corr_mod._closest_by_normal
    monkeypatch.setattr(corr_mod, "_closest_by_normal", lambda c, *a: seen.append(len(c)) or real(c, *a))
    D = np.linalg.norm(c_from[:, None] - c_to[None], axis=2)
    for threshold in (0.05, 0.3, 5.0):
        ok = (D <= threshold) & (n_from @ n_to.T > 0)
        expect = np.where(ok.any(axis=1), np.where(ok, D, np.inf).argmin(axis=1), -1)
        for block in (1 << 21, 100):
            monkeypatch.setattr(corr_mod, "_MAP_BLOCK", block)
            got = corr_mod.closest_compatible(c_from, n_from, c_to, n_to, threshold)
            np.testing.assert_array_equal(got, expect)
            np.testing.assert_array_equal(got, _growing_search(c_from, n_from, c_to, n_to, threshold))
    assert max(seen) > 500, seen                 # many points took the cones' path
    assert (expect == -1).sum() >= 5            # the zero normals (and, at 0.05, isolated points)


@pytest.mark.shared
def test_horse_camel_pairing_equals_the_growing_search(horse, camel, horse_camel_markers):
    """The triangle map of the paper's pair (and of the tube test case) is the one the growing
    search gave."""
    from dtviewer.core.correspondence import triangle_map
    from dtviewer.core.gradients import face_normals

    cases = [(correspond(horse, camel, horse_camel_markers).deformed, horse.faces, camel)]
    src, tgt, markers = _tube_case()
    cases.append((correspond(src, tgt, markers).deformed, src.faces, tgt))
    for deformed, faces, target in cases:
        threshold = 0.05 * bbox_diagonal(target.vertices)
        cs, ct = deformed[faces].mean(axis=1), target.vertices[target.faces].mean(axis=1)
        ns, nt = face_normals(deformed, faces), face_normals(target.vertices, target.faces)
        s2t = _growing_search(cs, ns, ct, nt, threshold)
        t2s = _growing_search(ct, nt, cs, ns, threshold)
        si, ti = np.flatnonzero(s2t >= 0), np.flatnonzero(t2s >= 0)
        expect = np.unique(np.concatenate([np.stack([si, s2t[si]], 1), np.stack([t2s[ti], ti], 1)]), axis=0)
        np.testing.assert_array_equal(triangle_map(deformed, faces, target.vertices, target.faces, threshold),
                                      expect)


@needs_cholmod
def test_long_factorizations_are_announced_and_a_cancel_at_the_announcement_skips_them(monkeypatch):
    """Before each factorization estimated to take a second or more the correspondence reports (with
    the estimate) and a cancel there stops before the factorization; the results do not change."""
    src, tgt, markers = _tube_case()
    params = CorrespondenceParams(backend="cholmod", w_closest=(1.0, 100.0, 100.0))
    quiet = correspond(src, tgt, markers, params)                  # small: nothing announced
    calls = []
    real = corr_mod._System.factor
    monkeypatch.setattr(corr_mod._System, "factor", lambda self, w: calls.append(1) or real(self, w))
    monkeypatch.setattr(corr_mod, "estimate_supernodal_seconds", lambda n, first=True: 30.0 if first else 12.0)
    items = []
    loud = correspond(src, tgt, markers, params, callback=items.append)
    np.testing.assert_array_equal(loud.deformed, quiet.deformed)
    np.testing.assert_array_equal(loud.pairs, quiet.pairs)
    first = [p for p in items if p.message.startswith("factorizing")]
    assert len(first) == 1 and "estimated 30 s" in first[0].message and "no progress until it ends" in first[0].message
    announced = [i for i, p in enumerate(items) if "refactorizing (estimated 12 s)" in p.message]
    assert len(announced) == 3 and all(items[i].data["estimated_seconds"] == 12.0 for i in announced)
    # each announcement is followed by its step's result
    assert [items[i + 1].data["step"] for i in announced] == [1, 2, 3]
    assert all(items[i + 1].phase == "closest" and np.isfinite(items[i + 1].data["energy"]) for i in announced)
    calls.clear()
    gen = correspond_iter(src, tgt, markers, params)
    seen = 0
    for p in gen:
        seen += "refactorizing" in p.message
        if seen == 2:
            break
    assert len(calls) == 2                     # the markers-only factorization and step 1's
    gen.close()
    assert len(calls) == 2
    with pytest.raises(StopIteration):
        next(gen)


needs_numba = pytest.mark.skipif(not __import__("dtviewer.core.closest", fromlist=["x"]).compiled_available(),
                                 reason="numba (the [fast] extra) is not installed")


def _compiled_equals_vectorized(q, P, rng, monkeypatch):
    from dtviewer.core import closest as closest_mod
    from dtviewer.core.closest import closest_point_on_triangles

    N = rng.normal(size=P.shape)
    for normals, k, cap in ((None, 16, 64), (N, 8, 8), (N, 4, 32)):
        monkeypatch.setattr(closest_mod, "COMPILED_MIN_PAIRS", 1 << 62)
        ref = q.query(P, normals, k=k, max_candidates=cap)
        monkeypatch.setattr(closest_mod, "COMPILED_MIN_PAIRS", 0)
        got = q.query(P, normals, k=k, max_candidates=cap)
        np.testing.assert_array_equal(got.valid, ref.valid)
        np.testing.assert_array_equal(got.certified, ref.certified)
        np.testing.assert_allclose(got.points, ref.points, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.distances, ref.distances, rtol=0, atol=1e-15)
        # a different triangle only where two are as close to rounding (numpy sums the squares in
        # its own order): its distance is the reference's
        other = np.flatnonzero(got.faces != ref.faces)
        assert len(other) <= 0.02 * len(P)
        for faces in (got.faces[other], ref.faces[other]):
            T = q.corners[faces]
            d = np.linalg.norm(closest_point_on_triangles(P[other], T[:, 0], T[:, 1], T[:, 2]) - P[other], axis=1)
            np.testing.assert_allclose(d, ref.distances[other], rtol=0, atol=1e-15)


@needs_numba
def test_the_compiled_candidate_test_gives_the_vectorized_answers(rng, monkeypatch):
    """Big closest-point queries test their candidates compiled: the same validity and
    certification, points and distances to rounding, the same triangles but where two are equally
    close, with and without normals, on a mesh with degenerate and duplicate triangles."""
    from dtviewer.core.closest import SurfaceQuery

    V, F = subdivide(*cylinder(16, 12), 2)
    V = V.copy()
    F = np.concatenate([F, [[0, 0, 1], [2, 3, 3]], F[:5, ::-1]])     # zero-area and duplicate triangles
    V[F[7, 1]] = 0.5 * (V[F[7, 0]] + V[F[7, 2]])                    # a collinear one
    P = V[rng.integers(0, len(V), 900)] + rng.normal(scale=0.08, size=(900, 3))
    _compiled_equals_vectorized(SurfaceQuery(V, F), P, rng, monkeypatch)


@needs_numba
@pytest.mark.shared
def test_the_compiled_candidate_test_on_the_camel(camel, rng, monkeypatch):
    from dtviewer.core.closest import SurfaceQuery

    P = camel.vertices[::3] + rng.normal(scale=0.01, size=camel.vertices[::3].shape)
    _compiled_equals_vectorized(SurfaceQuery(camel.vertices, camel.faces), P, rng, monkeypatch)
