"""The transfer's local-block assembly equals the sparse products of its least-squares blocks, and
the supernodal factorization big systems take gives the simplicial one's results."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from formulations import transfer_operators_by_products
from meshes import cylinder, subdivide
from dtviewer.core import linalg
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer

needs_multi = pytest.mark.skipif(not linalg.multi_solve_available(), reason="needs the [fast] extra")


def _assert_same_operator(a, b, what, scale=None):
    a, b = sp.csr_matrix(a), sp.csr_matrix(b)
    assert a.shape == b.shape, what
    scale = max(abs(b).max() if scale is None else scale, 1e-300)
    assert abs(a - b).max() <= 1e-12 * scale, what


def _check(T):
    ref = transfer_operators_by_products(T)
    _assert_same_operator(T._K_ff, ref["K_ff"], "K_ff")
    _assert_same_operator(T._K_fc, ref["K_fc"], "K_fc")
    _assert_same_operator(T._R_free, ref["R_free"], "R_free")
    order = T._factor.permutation()                  # the pose operators' rows are in the factor's order
    order = slice(None) if order is None else order
    _assert_same_operator(T._L_pos, ref["L_pos"][order], "L_pos", ref["scale"]["L_pos"])
    _assert_same_operator(T._L_nrm, ref["L_nrm"][order], "L_nrm", ref["scale"]["L_nrm"])
    if ref["rhs_constant"] is None:
        assert T._rhs_constant is None
    else:
        scale = np.abs(ref["rhs_constant"]).max()
        assert np.abs(T._rhs_constant - ref["rhs_constant"]).max() <= 1e-12 * scale


def test_the_blocks_equal_the_products_on_horse_to_camel_with_a_many_to_many_partial_map(horse, camel, rng):
    # a map that pairs some camel triangles with several horse triangles and leaves others unmatched
    # (identity rows), with pins: every part of the assembly
    t = rng.choice(camel.n_faces, 30_000, replace=True)
    pairs = np.stack([rng.integers(0, horse.n_faces, len(t)), t], 1)
    T = Transfer(camel, pairs, source=horse, constraints=[5, 900, 20_000])
    assert T._partial and len(T.unmatched) > 1000 and len(np.unique(T.pairs[:, 1])) < len(T.pairs)
    _check(T)


def test_the_blocks_equal_the_products_on_a_welded_cylinder_with_the_identity_map():
    V, F = subdivide(*cylinder(16, 10), 2)
    V2 = np.vstack([V, V[:5]])                                   # copies of five vertices: a seam
    F2 = F.copy()
    F2[:3] = np.where(F2[:3] < 5, F2[:3] + len(V), F2[:3])
    T = Transfer((V2, F2), None, source=(V2, F2))
    assert T.joined_vertices == 5 and not T._partial
    _check(T)


def test_a_supernodal_factor_gives_the_simplicial_ones_poses(camel, rng, monkeypatch):
    P = camel.vertices + 0.01 * bbox_diagonal(camel.vertices) * rng.standard_normal((6, *camel.vertices.shape))
    simplicial = Transfer(camel, None, source=camel)
    assert not simplicial._factor._supernodal               # 22 k unknowns: under SUPERNODAL_FROM
    monkeypatch.setattr(linalg, "SUPERNODAL_FROM", 1000)
    supernodal = Transfer(camel, None, source=camel)
    assert supernodal._factor._supernodal
    diag = bbox_diagonal(camel.vertices)
    for p in P[:2]:
        assert np.abs(supernodal.pose(p) - simplicial.pose(p)).max() <= 1e-12 * diag
    assert np.abs(supernodal.poses(P) - simplicial.poses(P)).max() <= 1e-12 * diag


@needs_multi
def test_the_multi_column_solve_of_a_supernodal_factor_drops_its_padding_and_equals_cholmods(camel, rng,
                                                                                             monkeypatch):
    monkeypatch.setattr(linalg, "SUPERNODAL_FROM", 1000)
    T = Transfer(camel, None, source=camel)
    f = T._factor
    B = rng.standard_normal((f.n, 12))
    X = f.solve(B)
    multi = f.multi_solver()
    assert multi is not None
    indptr, _, data = multi._bwd
    zero = data == 0
    assert zero[indptr[:-1]].all() and zero.sum() == f.n      # no stored zeros but the diagonal's
    assert np.abs(multi.solve(B) - X).max() <= 1e-12 * np.abs(X).max()


@needs_multi
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_one_copy_multi_column_solve_is_the_two_copy_one_to_rounding(camel, rng, dtype):
    """MultiSolve.columns (the factor's CSC arrays once, the forward substitution by columns)
    against MultiSolve (CSR rows and their transpose) and CHOLMOD's own solve: the backward arrays
    bit for bit, the solutions to rounding, for a METIS-ordered (cached) and a default factor."""
    T = Transfer(camel, None, source=camel)
    for f in (T._factor, linalg.Factor(T._K_ff, "cholmod", ordering="metis", cache=False)):
        L, perm = f._cholmod.L(), f.permutation()
        one, two = linalg.MultiSolve.columns(L, perm, dtype), linalg.MultiSolve(L, perm, dtype)
        assert one._fwd is None and two._fwd is not None
        assert one.nbytes < 0.6 * two.nbytes
        np.testing.assert_array_equal(one.dinv, two.dinv)
        strict = one._bwd[2] != 0
        np.testing.assert_array_equal(one._bwd[2][strict], two._bwd[2])
        B = rng.standard_normal((f.n, 9))
        X = f.solve(B)
        tol = 1e-12 if dtype == np.float64 else 1e-5
        assert np.abs(one.solve(B) - X).max() <= tol * np.abs(X).max()
        assert np.abs(one.solve(B) - two.solve(B)).max() <= tol * np.abs(X).max()
        again = linalg.MultiSolve.from_parts(one.parts(), dtype)
        np.testing.assert_array_equal(again.solve(B), one.solve(B))
        # given away (a fresh L() of CHOLMOD's): the same solve, scaled in place in float64
        mine = f._cholmod.L()
        kept = mine.data.copy()
        given = linalg.MultiSolve.columns(mine, perm, dtype, owned=True)
        np.testing.assert_array_equal(given.solve(B), one.solve(B))
        assert np.shares_memory(given._bwd[2], mine.data) == (dtype == np.float64)
        if dtype == np.float32:
            np.testing.assert_array_equal(mine.data, kept)
        np.testing.assert_array_equal(L.data, f._cholmod.L().data)       # not owned: left as it was


@needs_multi
def test_the_one_copy_solve_of_an_unsorted_factor_sorts_a_copy_unless_given_away(rng):
    """A lower-triangular CSC with a column's entries out of order: the one-copy build sorts it (a
    copy, the caller's matrix untouched; in place when given away) and solves right."""
    n = 6
    A = sp.random(n, n, density=0.5, random_state=3) + sp.identity(n) * 4
    A = (A @ A.T).tocsc()
    L = sp.csc_matrix(np.linalg.cholesky(A.toarray()))
    perm = np.arange(n)
    B = rng.standard_normal((n, 2))
    want = np.linalg.solve(A.toarray(), B)
    for owned in (False, True):
        odd = L.copy()
        a, b = odd.indptr[2], odd.indptr[3]
        odd.indices[a:b] = odd.indices[a:b][::-1].copy()
        odd.data[a:b] = odd.data[a:b][::-1].copy()
        odd.has_sorted_indices = False
        before = odd.data.copy()
        m = linalg.MultiSolve.columns(odd, perm, owned=owned)
        assert m._fwd is None
        np.testing.assert_allclose(m.solve(B), want, rtol=1e-12)
        assert np.array_equal(odd.data, before) == (not owned)


def test_the_factorization_estimate_follows_the_supernodal_law_above_its_threshold(monkeypatch):
    monkeypatch.setattr(linalg, "ORDERED_FROM", 10**9)          # CHOLMOD's default ordering at every size
    below, at = linalg.SUPERNODAL_FROM - 1, linalg.SUPERNODAL_FROM
    assert linalg.estimate_factor_seconds(539_000) == pytest.approx(2.8)          # simplicial
    assert linalg.estimate_factor_seconds(1_400_000) == pytest.approx(3.5)        # supernodal
    assert linalg.estimate_factor_seconds(below) == pytest.approx(2.8 * (below / 539_000) ** 1.5)
    assert linalg.estimate_factor_seconds(at) == pytest.approx(3.5 * (at / 1.4e6) ** 1.15)


def test_the_factorization_estimate_of_a_metis_ordered_factor_adds_its_analysis_when_not_kept():
    n = 1_400_000
    assert linalg.auto_ordering(n) == ("metis", False)
    assert linalg.estimate_factor_seconds(n) == pytest.approx(5.5)
    assert linalg.estimate_factor_seconds(n, kept=False) == pytest.approx(5.5 + 8.5)
    big = linalg.ORDERED_SUPERNODAL_FROM
    assert linalg.auto_ordering(big) == ("metis", True)
    assert linalg.estimate_factor_seconds(big) == pytest.approx(3.5 * (big / 1.4e6) ** 1.15)
    small = linalg.ORDERED_FROM - 1
    assert linalg.auto_ordering(small) == ("default", False)
    assert linalg.estimate_factor_seconds(small) == pytest.approx(2.8 * (small / 539_000) ** 1.5)


def test_blocked_per_triangle_steps_give_the_whole_arrays_values(camel, monkeypatch):
    from dtviewer.core import gradients
    from dtviewer.core.transfer import projected_blocks

    V, F = camel.vertices, camel.faces.copy()
    F[7] = [F[7, 0], F[7, 0], F[7, 1]]                     # a degenerate triangle (pseudo-inverse)
    F[8] = F[9]
    whole = (gradients.inverse_frames(gradients.frames(V, F)), gradients.degenerate_faces(V, F),
             projected_blocks(V, F))
    monkeypatch.setattr(gradients, "BLOCK", 1000)          # 44 blocks, the last one short
    assert len(list(gradients.blocks(len(F)))) == -(-len(F) // 1000)
    np.testing.assert_array_equal(gradients.reference_inverses(V, F), whole[0])
    np.testing.assert_array_equal(gradients.degenerate_faces(V, F), whole[1])
    assert whole[1][7] and not whole[1][8]
    for a, b in zip(projected_blocks(V, F), whole[2]):
        np.testing.assert_array_equal(a, b)


def test_a_supernodal_factor_solves_at_least_two_poses_a_batch(camel, rng, monkeypatch):
    monkeypatch.setattr(linalg, "SUPERNODAL_FROM", 1000)
    T = Transfer(camel, None, source=camel)
    assert T._factor.supernodal
    T.BATCH_BYTES = 1                                       # the memory budget alone would give 1
    assert T.batch_size() == 2
    assert [b[:2] for b in T.sequence_batches(5)] == [(0, 2), (2, 4), (4, 5)]
    P = camel.vertices + 0.01 * bbox_diagonal(camel.vertices) * rng.standard_normal((3, *camel.vertices.shape))
    from dtviewer.core.progress import run

    one_by_one = np.stack([T.pose(p) for p in P])
    assert np.abs(run(T.sequence(P)) - one_by_one).max() <= 1e-12 * bbox_diagonal(camel.vertices)
    monkeypatch.setattr(linalg, "SUPERNODAL_FROM", 10**9)
    S = Transfer(camel, None, source=camel)
    S.BATCH_BYTES = 1
    assert not S._factor.supernodal and S.batch_size() == 1


@needs_multi
def test_a_sequence_on_the_multi_column_solve_takes_at_least_its_minimum_batch(camel, rng):
    """A big target's memory budget allows 1-2 poses a batch, below MULTI_MIN, so its sequence was
    solved by the factor's own solve, which costs the same per pose for any batch; a sequence that
    the multi-column solve repays now solves MULTI_MIN poses a batch with it, to 1e-12 of pose()."""
    T = Transfer(camel, None, source=camel)
    T.BATCH_BYTES = 1                                       # the memory budget alone would give 1
    assert T.batch_size() == 1
    T.MULTI_SEQUENCE_WORK = 1
    plan = T.sequence_batches(10)
    assert [b[:2] for b in plan] == [(0, 4), (4, 8), (8, 10)]
    assert [b[2] for b in plan] == [True, True, False]
    assert [b[:2] for b in T.sequence_batches(3)] == [(0, 1), (1, 2), (2, 3)]     # too short for it
    T.MULTI_SEQUENCE_WORK = 10**12                          # not repaid: the budget's batches
    assert [b[:2] for b in T.sequence_batches(3)] == [(0, 1), (1, 2), (2, 3)]
    T.MULTI_SEQUENCE_WORK = 1
    P = camel.vertices + 0.01 * bbox_diagonal(camel.vertices) * rng.standard_normal((10, *camel.vertices.shape))
    from dtviewer.core.progress import run

    one_by_one = np.stack([T.pose(p) for p in P])
    assert np.abs(run(T.sequence(P)) - one_by_one).max() <= 1e-12 * bbox_diagonal(camel.vertices)


needs_numba = pytest.mark.skipif(not linalg.numba_available(), reason="needs the [fast] extra (numba)")


@needs_numba
def test_the_compiled_set_up_equals_numpys_and_the_products_on_horse_to_camel(horse, camel, rng, monkeypatch):
    from dtviewer.core import transfer

    t = rng.choice(camel.n_faces, 30_000, replace=True)
    pairs = np.stack([rng.integers(0, horse.n_faces, len(t)), t], 1)
    kw = dict(source=horse, constraints=[5, 900, 20_000])
    monkeypatch.setattr(transfer, "COMPILED_FROM", 10**12)
    plain = Transfer(camel, pairs, **kw)
    monkeypatch.setattr(transfer, "COMPILED_FROM", 0)      # every step compiled
    fast = Transfer(camel, pairs, **kw)
    assert fast._compiled and not plain._compiled and fast._partial
    _check(fast)                                           # the sparse products, to 1e-12
    for name in ("_K_ff", "_K_fc", "_L_pos", "_L_nrm"):
        _assert_same_operator(getattr(fast, name), getattr(plain, name), name,
                              np.abs(getattr(plain, name)).max())
    assert (fast._K_ff != fast._K_ff.T).nnz == 0           # exactly symmetric without (K + K^T) / 2
    P = horse.vertices + 0.01 * bbox_diagonal(horse.vertices) * rng.standard_normal((3, *horse.vertices.shape))
    diag = bbox_diagonal(camel.vertices)
    assert np.abs(fast.poses(P) - plain.poses(P)).max() <= 1e-11 * diag


@needs_numba
def test_the_compiled_set_up_of_a_welded_self_transfer_gives_numpys_poses(rng, monkeypatch):
    from dtviewer.core import transfer

    V, F = subdivide(*cylinder(16, 10), 2)
    V2 = np.vstack([V, V[:5]])                                   # copies of five vertices: a seam
    F2 = F.copy()
    F2[:3] = np.where(F2[:3] < 5, F2[:3] + len(V), F2[:3])
    monkeypatch.setattr(transfer, "COMPILED_FROM", 10**12)
    plain = Transfer((V2, F2), None, source=(V2, F2))
    monkeypatch.setattr(transfer, "COMPILED_FROM", 0)
    fast = Transfer((V2, F2), None, source=(V2, F2))
    assert fast._compiled and fast.joined_vertices == 5
    _check(fast)
    P = V2 + 0.05 * rng.standard_normal((2, *V2.shape))
    assert np.abs(fast.poses(P) - plain.poses(P)).max() <= 1e-11 * bbox_diagonal(V2)


@needs_numba
@pytest.mark.filterwarnings("ignore:invalid value encountered")
def test_the_compiled_blocks_and_inverses_equal_numpys_with_degenerate_triangles(camel):
    from dtviewer.core.transfer import projected_blocks

    V, F = camel.vertices, camel.faces.copy()
    F[7] = [F[7, 0], F[7, 0], F[7, 1]]                     # zero area: numpy's pseudo-inverse
    F[11] = [F[11, 0], F[11, 1], F[11, 1]]
    plain = projected_blocks(V, F, compiled=False)
    fast = projected_blocks(V, F, compiled=True)
    ok = np.ones(len(F), bool)
    ok[[7, 11]] = False
    from dtviewer.core.gradients import reference_inverses

    inverses = reference_inverses(V, F, compiled=True), reference_inverses(V, F)
    for a, b in zip((*fast, inverses[0]), (*plain, inverses[1])):
        assert np.abs(a[ok] - b[ok]).max() <= 1e-12 * np.abs(b[ok]).max()
        np.testing.assert_array_equal(a[~ok], b[~ok])     # numpy's own rows (pseudo-inverse; no fourth vertex)


@needs_numba
def test_the_compiled_scatter_sums_duplicates_drops_negative_rows_and_equals_scipys(rng):
    from dtviewer.core.transfer import _scatter_blocks

    t, r, c, shape = 5000, 3, 3, (400, 300)
    B = rng.standard_normal((t, r, c))
    rows = rng.integers(-1, shape[0], (t, r))              # -1: left out
    cols = rng.integers(0, shape[1], (t, c))
    rows[:50] = 7                                           # a long row: the merge sort's branch
    fast = _scatter_blocks(B, rows, cols, shape, compiled=True)
    plain = _scatter_blocks(B, rows, cols, shape)
    dense = np.zeros(shape)
    for p in range(t):
        for i in range(r):
            if rows[p, i] >= 0:
                np.add.at(dense[rows[p, i]], cols[p], B[p, i])
    for M in (fast, plain):
        assert np.abs(M.toarray() - dense).max() <= 1e-12 * np.abs(dense).max()
    assert fast.has_canonical_format and np.all(np.diff(fast.indices[fast.indptr[7]:fast.indptr[8]]) > 0)
    assert fast.nnz == plain.nnz


def test_the_lower_triangle_equals_scipys_tril(camel):
    T = Transfer(camel, None, source=camel)
    K = T._K_ff
    mine, theirs = linalg.lower_triangle(K), sp.tril(K, format="csc")
    assert mine.has_sorted_indices and (mine != theirs).nnz == 0
    np.testing.assert_array_equal(mine.indptr, theirs.indptr)
    np.testing.assert_array_equal(mine.indices, theirs.indices)
    np.testing.assert_array_equal(mine.data, theirs.data)


def test_the_blocked_scaled_normals_are_the_whole_arrays_bits(camel, rng, monkeypatch):
    from dtviewer.core import gradients

    T = Transfer(camel, None, source=camel)
    W = camel.vertices[:, None, :] + 0.01 * rng.standard_normal((camel.n_vertices, 2, 3))
    whole = T._scaled_normals(W)
    monkeypatch.setattr(gradients, "BLOCK", 1000)
    np.testing.assert_array_equal(T._scaled_normals(W), whole)


def test_a_supernodal_solve_runs_on_one_blas_thread_and_restores_the_count(camel, rng, monkeypatch):
    monkeypatch.setattr(linalg, "SUPERNODAL_FROM", 1000)
    T = Transfer(camel, None, source=camel)
    lib = linalg._cholmod_openblas()
    if not lib:
        pytest.skip("CHOLMOD does not run on a system OpenBLAS here")
    f = T._factor
    inner, seen = f._cholmod, []

    def spy(B):
        seen.append(int(lib.openblas_get_num_threads()))
        return inner(B)

    before = int(lib.openblas_get_num_threads())
    lib.openblas_set_num_threads(2)
    try:
        B = rng.standard_normal((f.n, 3))
        expected = inner(B)
        monkeypatch.setattr(f, "_cholmod", spy)
        with linalg.one_blas_thread():                  # nested: the outer one restores
            X = f.solve(B)
            assert int(lib.openblas_get_num_threads()) == 1
        assert seen == [1] and int(lib.openblas_get_num_threads()) == 2
        assert np.abs(X - expected).max() <= 1e-12 * np.abs(expected).max()
    finally:
        lib.openblas_set_num_threads(before)


def test_a_self_transfer_welds_and_tests_its_mesh_once_with_the_same_bits(camel, rng, monkeypatch):
    from dtviewer.core import transfer

    V = np.vstack([camel.vertices, camel.vertices[:3]])          # three copies: a seam to weld
    F = camel.faces.copy()
    F[:2] = np.where(F[:2] < 3, F[:2] + camel.n_vertices, F[:2])
    calls = {"weld": 0, "degenerate_faces": 0}
    for name in calls:
        def counted(*a, _f=getattr(transfer, name), _n=name, **k):
            calls[_n] += 1
            return _f(*a, **k)
        monkeypatch.setattr(transfer, name, counted)
    once = Transfer((V, F), None, source=(V.copy(), F.copy()))    # equal arrays: the same mesh
    assert calls == {"weld": 1, "degenerate_faces": 1} and once.joined_vertices == 3
    monkeypatch.setattr(transfer, "_same_mesh", lambda a, b: False)
    twice = Transfer((V, F), None, source=(V, F))
    assert calls == {"weld": 3, "degenerate_faces": 3}
    P = V + 0.01 * rng.standard_normal(V.shape)
    np.testing.assert_array_equal(once.pose(P), twice.pose(P))
    np.testing.assert_array_equal(once.unmatched, twice.unmatched)


def test_a_supernodal_pose_solved_in_the_factors_order_gives_the_permuted_solves_bits(camel, rng, monkeypatch):
    monkeypatch.setattr(linalg, "SUPERNODAL_FROM", 1000)
    T = Transfer(camel, None, source=camel)
    f = T._factor
    assert f.supernodal
    order = f.permutation()
    B = rng.standard_normal((f.n, 3))
    np.testing.assert_array_equal(f.solve_permuted(B[order]), f.solve(B)[order])
    P = camel.vertices + 0.01 * bbox_diagonal(camel.vertices) * rng.standard_normal(camel.vertices.shape)
    fast = T.pose(P)
    monkeypatch.setattr(type(f), "solve_permuted", lambda self, B: None)    # the permuting path
    np.testing.assert_array_equal(T.pose(P), fast)
    assert linalg.Factor(T._K_ff, supernodal=False).solve_permuted(B) is None


@needs_numba
def test_a_big_sources_poses_take_the_compiled_normals_and_give_numpys_poses(camel, rng, monkeypatch):
    from dtviewer.core import _kernels, transfer

    monkeypatch.setattr(transfer, "COMPILED_FROM", 0)
    T = Transfer(camel, None, source=camel)
    assert T._pose_kernels() is _kernels
    P = camel.vertices + 0.01 * bbox_diagonal(camel.vertices) * rng.standard_normal((2, *camel.vertices.shape))
    fast = T.poses(P)
    W = np.ascontiguousarray((P - T._src_origin).transpose(1, 0, 2))
    E = T._scaled_normals(W)
    assert np.abs(T._scaled_normals(W, _kernels) - E).max() <= 1e-14 * np.abs(E).max()
    monkeypatch.setattr(T, "_compiled_normals", False)          # numpy's normals
    assert T._pose_kernels() is None
    assert np.abs(T.poses(P) - fast).max() <= 1e-12 * bbox_diagonal(camel.vertices)


@needs_multi
def test_the_float32_operators_are_made_on_first_use_with_the_eager_values(camel, rng):
    T = Transfer(camel, None, source=camel)
    assert "_ops_single" not in T.__dict__                  # not made by the set-up
    P = camel.vertices + 0.01 * bbox_diagonal(camel.vertices) * rng.standard_normal((4, *camel.vertices.shape))
    X = T.poses(P, precision="float32")
    delta, ref = T._single_operators()
    order, free = T._ops_order, T._layout.free
    np.testing.assert_array_equal(ref, T._mesh.vertices[free[order]])
    np.testing.assert_array_equal(delta, T._ops_constant - (T._K_ff @ T._mesh.vertices[free])[order])
    np.testing.assert_array_equal(T.poses(P, precision="float32"), X)     # kept: the same solve again
    fresh = Transfer(camel, None, source=camel)
    fresh._ops_single = (delta.copy(), ref.copy())           # as the set-up used to make them
    np.testing.assert_array_equal(fresh.poses(P, precision="float32"), X)


def test_a_factorization_keeps_every_blas_thread_while_another_thread_solves_on_one(camel, monkeypatch):
    """The BLAS thread count is the library's, shared by the process: a supernodal solve holding one
    thread on a worker thread used to make a factorization on another thread run on one thread too."""
    import threading

    import sksparse.cholmod as cholmod

    lib = linalg._cholmod_openblas()                     # (CHOLMOD is loaded: imported above)
    if not lib:
        pytest.skip("CHOLMOD does not run on a system OpenBLAS here")
    before = int(lib.openblas_get_num_threads())
    lib.openblas_set_num_threads(2)
    inside, leave = threading.Event(), threading.Event()

    def solve_on_one_thread():
        with linalg.one_blas_thread():
            inside.set()
            leave.wait(30)

    seen = []
    real_analyze = cholmod.analyze

    def analyze(*a, **k):
        seen.append(int(lib.openblas_get_num_threads()))
        return real_analyze(*a, **k)

    monkeypatch.setattr(cholmod, "analyze", analyze)
    worker = threading.Thread(target=solve_on_one_thread)
    try:
        worker.start()
        assert inside.wait(30)
        assert int(lib.openblas_get_num_threads()) == 1
        Transfer(camel, None, source=camel)              # factorizes while the solve holds one thread
        assert seen == [2]                               # the factorization ran on both
        assert int(lib.openblas_get_num_threads()) == 1  # and gave the solve its one thread back
        leave.set()
        worker.join(30)
        assert int(lib.openblas_get_num_threads()) == 2  # the last one out restores the count
    finally:
        leave.set()
        worker.join(30)
        lib.openblas_set_num_threads(before)
