"""Subspace (rig-coefficient) deformation transfer: dtviewer.core.subspace."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from dtviewer.core.gradients import deformation_gradients
from dtviewer.core.meshio import Mesh, bbox_diagonal, write_obj
from dtviewer.core.errors import DtviewerError
from dtviewer.core.subspace import (SubspaceError, SubspaceTransfer, TargetBasis, build_target_rig,
                                    build_target_rig_iter, load_target_basis, rig_fit_error, subspace_transfer)
from dtviewer.core.transfer import Transfer, assemble

from meshes import bend_twist, cylinder


# ---------------------------------------------------------------------------
# fixtures: a source with a rig, and a target of other topology with a known map


def _bump(V, centre, radius, offset):
    w = np.exp(-np.sum((V - centre) ** 2, axis=1) / radius ** 2)[:, None]
    return w * np.asarray(offset, float)


def source_rig(V, K=5, seed=0):
    """K smooth, non-rigid deltas on the cylinder (bends, twists, local bumps)."""
    rng = np.random.default_rng(seed)
    shapes = [bend_twist(V, 0.5, 0.0) - V, bend_twist(V, 0.0, 0.7) - V]
    while len(shapes) < K:
        c = V[rng.integers(len(V))]
        shapes.append(_bump(V, c, 0.4, 0.15 * rng.standard_normal(3)))
    return np.stack(shapes[:K])


def subdivide(V, F, jitter=0.0, seed=1):
    """1-to-4 midpoint subdivision; returns (V', F', parent (4m,)) with fine triangle -> coarse parent."""
    m = len(F)
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    mids = 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])
    rng = np.random.default_rng(seed)
    if jitter:
        # move midpoints along their edge (stays on the surface for a flat/ruled patch)
        t = rng.uniform(-jitter, jitter, (len(uniq), 1))
        mids = mids + t * (V[uniq[:, 1]] - V[uniq[:, 0]])
    n = len(V)
    e01, e12, e20 = (inv[i * m:(i + 1) * m] + n for i in range(3))
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    F2 = np.concatenate([np.stack([a, e01, e20], 1), np.stack([e01, b, e12], 1),
                         np.stack([e20, e12, c], 1), np.stack([e01, e12, e20], 1)])
    parent = np.tile(np.arange(m), 4)
    return np.vstack([V, mids]), F2, parent


@pytest.fixture(scope="module")
def pair():
    """Source cylinder with a rig; target = subdivided, jittered, stretched cylinder; the map."""
    V, F = cylinder(12, 8)
    B = source_rig(V)
    V2, F2, parent = subdivide(V, F, jitter=0.15)
    V2 = V2 * np.array([1.3, 0.8, 1.1]) + np.array([0.5, -2.0, 1.0])
    M = np.stack([parent, np.arange(len(F2))], axis=1)
    return Mesh(V, F, "source"), TargetBasis(V, B, [f"s{k}" for k in range(len(B))]), Mesh(V2, F2, "target"), M


@pytest.fixture(scope="module")
def target_rig(pair):
    src, srig, tgt, M = pair
    return build_target_rig(src, srig, tgt, M)


def _pose(V, seed=3):
    return bend_twist(V, 0.4, -0.5) + _bump(V, V[7], 0.5, [0.0, 0.1, 0.05])


# ---------------------------------------------------------------------------
# exactness against dense references


@pytest.mark.parametrize("objective", ["edge", "full"])
def test_unbounded_equals_numpy_lstsq(pair, target_rig, objective):
    src, _, tgt, M = pair
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective=objective)
    P = _pose(src.vertices)
    A, b = T.dense_system(P)
    expect = np.linalg.lstsq(A, b, rcond=None)[0]
    d = T.weights(P)
    assert np.abs(d - expect).max() <= 1e-9 * max(1.0, np.abs(expect).max())
    # the precomputed right-hand side and Gram are the dense system's normal equations
    np.testing.assert_allclose(T.rhs(P), A.T @ b, rtol=0, atol=1e-10 * np.abs(A.T @ b).max())
    np.testing.assert_allclose(T.gram, A.T @ A, rtol=0, atol=1e-10 * np.abs(A.T @ A).max())


def test_full_form_equals_uneliminated_system():
    """The projector elimination: same d as least squares over (d, free fourth vertices) per coordinate."""
    V, F = cylinder(6, 4)
    src = Mesh(V, F)
    V2, F2, parent = subdivide(V, F, jitter=0.1)
    tgt = Mesh(V2 * [1.2, 1.0, 0.9], F2)
    M = np.stack([parent, np.arange(len(F2))], axis=1)
    target_rig = build_target_rig(src, TargetBasis(V, source_rig(V, 4)), tgt, M)
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective="full")
    P = _pose(src.vertices)
    Av, A4 = assemble(tgt.vertices, tgt.faces, T.pairs)
    Av, A4 = Av.toarray(), A4.toarray()
    S = deformation_gradients(src.vertices, P, src.faces)[T.pairs[:, 0]]
    C = S.transpose(0, 2, 1).reshape(-1, 3)
    B, N = target_rig.basis, tgt.vertices
    K, m = len(B), tgt.n_faces
    rows = []
    rhs = []
    for j in range(3):
        blk = np.zeros((len(C), K + 3 * m))
        blk[:, :K] = Av @ B[:, :, j].T
        blk[:, K + j * m: K + (j + 1) * m] = A4
        rows.append(blk)
        rhs.append(C[:, j] - Av @ N[:, j])
    sol = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    np.testing.assert_allclose(T.weights(P), sol[:K], rtol=0, atol=1e-9 * np.abs(sol[:K]).max())


def test_gradient_operator_matches_pose_path(pair, target_rig):
    src, _, tgt, M = pair
    for objective in ("edge", "full"):
        T = SubspaceTransfer(tgt, target_rig, M, source=src, objective=objective)
        P = _pose(src.vertices)
        g = T.rhs(P)
        g2 = T.rhs_from_gradients(deformation_gradients(src.vertices, P, src.faces))
        assert np.abs(g - g2).max() <= 1e-11 * np.abs(g).max()


def test_full_form_returns_full_transfer_answer_when_in_the_rig(pair, target_rig):
    """Same objective as the full transfer: if the rig contains its answer, that is the answer."""
    src, _, tgt, M = pair
    P = _pose(src.vertices)
    x_full = Transfer(tgt, M, source=src).pose(P)
    rig = TargetBasis(tgt.vertices, np.concatenate([target_rig.basis[:3], (x_full - tgt.vertices)[None],
                                                    target_rig.basis[3:]]))
    T = SubspaceTransfer(tgt, rig, M, source=src, objective="full")
    d, X = T.pose(P)
    e = np.zeros(rig.K)
    e[3] = 1.0
    assert np.abs(d - e).max() <= 1e-8
    assert np.abs(X - x_full).max() <= 1e-8 * bbox_diagonal(tgt.vertices)


# ---------------------------------------------------------------------------
# linearity


def test_linearity_full_form_different_topology(pair, target_rig):
    """Gradient fields combined with weights w: the full form returns d = w and the full transfer's mesh."""
    src, srig, tgt, M = pair
    rng = np.random.default_rng(7)
    K = srig.K
    Tf = Transfer(tgt, M, source=src)
    Ts = SubspaceTransfer(tgt, target_rig, M, source=src, objective="full")
    shapes = srig.shapes()
    Sk = np.stack([deformation_gradients(src.vertices, s, src.faces) for s in shapes])
    dk = np.stack([Tf.displacement(s) for s in shapes])
    for _ in range(3):
        w = rng.uniform(-0.5, 1.2, K)
        S = np.eye(3) + np.einsum("k,kmij->mij", w, Sk - np.eye(3))
        d, X = Ts.solve_gradients(S)
        assert np.abs(d - w).max() <= 1e-6
        X_full = Tf.solve(S, displacement=w @ dk)
        assert np.abs(X - X_full).max() <= 1e-6 * bbox_diagonal(tgt.vertices)


def test_linearity_poses_different_topology_is_close(pair, target_rig):
    """Poses neutral + sum w_k B_k: the fourth vertex makes gradients slightly nonlinear in w, so d ~ w.

    Records how close both objectives come (see the report printed with -s)."""
    src, srig, tgt, M = pair
    rng = np.random.default_rng(8)
    errs = {}
    for objective in ("full", "edge"):
        T = SubspaceTransfer(tgt, target_rig, M, source=src, objective=objective)
        worst = 0.0
        for _ in range(4):
            w = rng.uniform(0.0, 1.0, srig.K)
            d = T.weights(srig.evaluate(w))
            worst = max(worst, float(np.abs(d - w).max()))
        errs[objective] = worst
    print(f"\nlinearity on a different-topology pair, max |d - w| over 4 poses: {errs}")
    assert errs["full"] < 0.05 and errs["edge"] < 0.1


def test_edge_form_same_mesh_is_exact(pair):
    """Source and target the same mesh, rig = the source's deltas: zero residual, d = w."""
    src, srig, _, _ = pair
    T = SubspaceTransfer(src, srig, source=src, objective="edge")
    rng = np.random.default_rng(9)
    for _ in range(3):
        w = rng.uniform(-0.5, 1.5, srig.K)
        P = srig.evaluate(w)
        d = T.weights(P)
        assert np.abs(d - w).max() <= 1e-9
        A, b = T.dense_system(P)
        assert np.abs(A @ d - b).max() <= 1e-10 * max(np.abs(b).max(), 1e-300)


def test_build_target_rig_identity_reproduces_source_rig(pair):
    src, srig, _, _ = pair
    rig = build_target_rig(src, srig, src)
    assert rig.names == srig.names
    np.testing.assert_allclose(rig.basis, srig.basis, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------
# bounds and Tikhonov


def test_bounded_respects_bounds_and_matches_dense_bvls(pair, target_rig):
    src, _, tgt, M = pair
    P = _pose(src.vertices)
    T0 = SubspaceTransfer(tgt, target_rig, M, source=src, objective="edge")
    free = T0.weights(P)
    assert ((free < 0) | (free > 1)).any(), "the test pose must push some weight outside [0, 1]"
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective="edge", bounds=(0.0, 1.0))
    d = T.weights(P)
    assert (d >= 0).all() and (d <= 1).all()
    A, b = T.dense_system(P)
    ref = lsq_linear(A, b, bounds=(0, 1), method="bvls", tol=1e-14).x
    assert np.abs(d - ref).max() <= 1e-7
    # KKT: the gradient of the objective pushes against every active bound, vanishes on free ones
    grad = A.T @ (A @ d - b)
    scale = np.abs(A.T @ b).max()
    lo, hi = d <= 1e-12, d >= 1 - 1e-12
    inner = ~lo & ~hi
    assert np.abs(grad[inner]).max(initial=0) <= 1e-8 * scale
    assert (grad[lo] >= -1e-8 * scale).all() and (grad[hi] <= 1e-8 * scale).all()


def test_bounded_inside_bounds_equals_unbounded(pair):
    src, srig, _, _ = pair
    w = np.array([0.2, 0.7, 0.1, 0.9, 0.5])
    T = SubspaceTransfer(src, srig, source=src, bounds=(0, 1))
    np.testing.assert_allclose(T.weights(srig.evaluate(w)), w, rtol=0, atol=1e-9)


def test_per_shape_bounds(pair, target_rig):
    src, _, tgt, M = pair
    lo = np.array([-0.1, 0.0, 0.2, 0.0, -1.0])
    hi = np.array([0.1, 0.5, 0.3, 2.0, 0.0])
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective="full", bounds=(lo, hi))
    d = T.weights(_pose(src.vertices))
    assert (d >= lo).all() and (d <= hi).all()


def test_tikhonov_equals_augmented_lstsq(pair, target_rig):
    src, _, tgt, M = pair
    lam = 1e-2
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective="edge", tikhonov=lam)
    P = _pose(src.vertices)
    A, b = T.dense_system(P)
    mu = lam * np.mean(np.sum(A * A, axis=0))
    Aa = np.vstack([A, np.sqrt(mu) * np.eye(A.shape[1])])
    ba = np.concatenate([b, np.zeros(A.shape[1])])
    expect = np.linalg.lstsq(Aa, ba, rcond=None)[0]
    np.testing.assert_allclose(T.weights(P), expect, rtol=0, atol=1e-9 * np.abs(expect).max())
    assert np.linalg.norm(T.weights(P)) < np.linalg.norm(np.linalg.lstsq(A, b, rcond=None)[0])


def test_singular_rig_names_the_shape(pair):
    src, srig, _, _ = pair
    basis = np.concatenate([srig.basis, np.broadcast_to([0.0, 0.3, 0.0], src.vertices.shape)[None]])
    rig = TargetBasis(src.vertices, basis, srig.names + ["slide"])
    for objective in ("edge", "full"):
        with pytest.raises(SubspaceError, match="'slide'.*tikhonov"):
            SubspaceTransfer(src, rig, source=src, objective=objective)
    T = SubspaceTransfer(src, rig, source=src, tikhonov=1e-8)
    assert np.isfinite(T.weights(srig.evaluate(np.ones(srig.K) * 0.5))).all()


# ---------------------------------------------------------------------------
# sequence, one-shot, errors


def test_sequence_and_one_shot(pair, target_rig):
    src, srig, tgt, M = pair
    poses = np.stack([srig.evaluate(w) for w in np.random.default_rng(2).uniform(0, 1, (4, srig.K))])
    T = SubspaceTransfer(tgt, target_rig, M, source=src)
    gen = T.sequence(poses, batch=3)
    seen = []
    while True:
        try:
            p = next(gen)
        except StopIteration as stop:
            W, X = stop.value
            break
        seen.append((p.done, p.total))
        np.testing.assert_allclose(p.data["weights"], T.weights(poses[p.data["index"]]), rtol=0, atol=1e-12)
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    W2, X2 = subspace_transfer(src, poses, tgt, target_rig, M)
    np.testing.assert_allclose(W, W2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(X, target_rig.evaluate(W), rtol=0, atol=1e-12)
    assert X.shape == (4, tgt.n_vertices, 3)


def test_bad_inputs(pair, target_rig):
    src, _, tgt, M = pair
    with pytest.raises(SubspaceError, match="do not share topology"):
        SubspaceTransfer(tgt, target_rig, source=src)
    with pytest.raises(SubspaceError, match="objective"):
        SubspaceTransfer(tgt, target_rig, M, source=src, objective="nope")
    with pytest.raises(SubspaceError, match="lower bound above upper"):
        SubspaceTransfer(tgt, target_rig, M, source=src, bounds=(1, 0))
    T = SubspaceTransfer(tgt, target_rig, M, source=src)
    with pytest.raises(SubspaceError, match="source pose has shape"):
        T.weights(tgt.vertices)


# ---------------------------------------------------------------------------
# loading rigs


def test_load_npz_roundtrip_and_errors(tmp_path, pair):
    src, srig, _, _ = pair
    p = tmp_path / "rig.npz"
    srig.save(p)
    rig = load_target_basis(p, src)
    np.testing.assert_array_equal(rig.basis, srig.basis)
    assert rig.names == srig.names and rig.path == p

    np.savez(tmp_path / "nonames.npz", neutral=src.vertices, basis=srig.basis)
    assert load_target_basis(tmp_path / "nonames.npz", src).names == [f"shape{k:02d}" for k in range(srig.K)]

    cases = {
        "missing.npz": (dict(neutral=src.vertices), "not \\['basis'\\]"),
        "count.npz": (dict(neutral=src.vertices[:-1], basis=srig.basis[:, :-1]), "expected \\("),
        "shape.npz": (dict(neutral=src.vertices, basis=srig.basis[0]), "basis has shape"),
        "names.npz": (dict(neutral=src.vertices, basis=srig.basis, names=np.array(["a", "b"])), "names has 2"),
        "dup.npz": (dict(neutral=src.vertices, basis=srig.basis[:2], names=np.array(["a", "a"])), "used twice"),
        "moved.npz": (dict(neutral=src.vertices + 0.1, basis=srig.basis), "neutral differs"),
        "nan.npz": (dict(neutral=src.vertices, basis=srig.basis * np.nan), "NaN"),
    }
    for name, (arrays, msg) in cases.items():
        np.savez(tmp_path / name, **arrays)
        with pytest.raises(SubspaceError, match=msg) as info:
            load_target_basis(tmp_path / name, src)
        assert name in str(info.value)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(SubspaceError, match="junk.npz"):
        load_target_basis(tmp_path / "junk.npz", src)
    with pytest.raises(SubspaceError, match="nowhere.npz: no such"):
        load_target_basis(tmp_path / "nowhere.npz", src)
    np.savez(tmp_path / "obj.npz", neutral=np.array([object()], dtype=object))
    with pytest.raises(SubspaceError, match="obj.npz"):
        load_target_basis(tmp_path / "obj.npz", src)


def test_bad_rig_files_raise_the_user_error_naming_the_file(tmp_path, pair):
    """Whatever is wrong with a rig file, loading raises DtviewerError (never another exception type)
    whose message names the file and says what to do."""
    src, srig, _, _ = pair
    V, B = src.vertices, srig.basis
    good = tmp_path / "good.npz"
    np.savez(good, neutral=V, basis=B)
    raw = good.read_bytes()
    cases = {
        "names0d.npz": (dict(neutral=V, basis=B, names=np.array("abc")), "1-d array of strings"),
        "names2d.npz": (dict(neutral=V, basis=B, names=np.array([["a"] * srig.K])), "1-d array of strings"),
        "namesint.npz": (dict(neutral=V, basis=B, names=np.arange(srig.K)), "1-d array of strings"),
        "emptyname.npz": (dict(neutral=V, basis=B, names=np.array(["", "b", "c", "d", "e"])), "empty name"),
        "complex.npz": (dict(neutral=V, basis=B + 1j), "not real numbers"),
        "text.npz": (dict(neutral=V, basis=np.full(B.shape, "x")), "not real numbers"),
        "bool.npz": (dict(neutral=V, basis=B > 0), "not real numbers"),
        "inf.npz": (dict(neutral=V, basis=np.where(np.arange(srig.K)[:, None, None] == 2, np.inf, B),
                          names=np.array(srig.names)), "blendshape 's2' holds NaN"),
        "nanneutral.npz": (dict(neutral=V * np.nan, basis=B), "neutral holds NaN"),
    }
    for name, (arrays, msg) in cases.items():
        np.savez(tmp_path / name, **arrays)
    (tmp_path / "badzip.npz").write_bytes(b"PK\x03\x04" + bytes(100))
    cases["badzip.npz"] = (None, "not a readable .npz")
    (tmp_path / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    cases["truncated.npz"] = (None, "not a readable .npz")
    np.save(tmp_path / "single.npy", B)
    (tmp_path / "single.npy").rename(tmp_path / "single.npz")
    cases["single.npz"] = (None, "single array")
    for name, (_, msg) in cases.items():
        with pytest.raises(DtviewerError) as info:
            load_target_basis(tmp_path / name, src)
        assert str(tmp_path / name) in str(info.value) and msg in str(info.value), (name, str(info.value))
    # a source rig is checked against the source and says so
    with pytest.raises(SubspaceError, match="the source reference"):
        load_target_basis(good, Mesh(V + 1.0, src.faces, "src"), role="source")
    # two neutral files in a folder rig
    d = tmp_path / "two"
    write_obj(d / "neutral.obj", V, src.faces)
    write_obj(d / "Neutral.obj.bak", V, src.faces)
    write_obj(d / "NEUTRAL.OBJ", V, src.faces)
    write_obj(d / "smile.obj", V + B[0], src.faces)
    # (names that differ only by case are refused for any pose folder, before the rig looks at them)
    with pytest.raises(DtviewerError, match="holds NEUTRAL.OBJ and neutral.obj: 2 files whose names differ only by case"):
        load_target_basis(d, src)


def test_load_folder_of_blendshapes(tmp_path, pair):
    src, srig, _, _ = pair
    d = tmp_path / "shapes"
    for name, shape in zip(["jaw", "smile", "blink", "brow", "pucker"], srig.shapes()):
        write_obj(d / f"{name}.obj", shape, src.faces)
    rig = load_target_basis(d, src)
    assert rig.names == ["blink", "brow", "jaw", "pucker", "smile"]
    order = [2, 3, 0, 4, 1]
    np.testing.assert_allclose(rig.basis, srig.basis[order], rtol=0, atol=1e-6)
    # an explicit neutral file is used (and checked)
    write_obj(d / "neutral.obj", src.vertices, src.faces)
    assert load_target_basis(d, src).K == 5
    write_obj(d / "neutral.obj", src.vertices + 1.0, src.faces)
    with pytest.raises(SubspaceError, match="neutral.obj.*differs"):
        load_target_basis(d, src)
    (d / "neutral.obj").unlink()
    # a shape with other topology (its faces wound the other way) is named; its triangles in another
    # order are the reference's faces (only a shape's positions are read)
    write_obj(d / "zbad.obj", src.vertices, src.faces[:, ::-1])
    with pytest.raises(ValueError, match="zbad.obj"):
        load_target_basis(d, src)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SubspaceError, match="empty: the folder holds no blendshape"):
        load_target_basis(empty, src)


def test_box_qp_matches_bvls_on_random_problems():
    from dtviewer.core.subspace import box_qp

    rng = np.random.default_rng(11)
    for trial in range(40):
        K = int(rng.integers(1, 30))
        A = rng.standard_normal((K + int(rng.integers(0, 20)), K)) * rng.uniform(0.1, 10, K)
        b = rng.standard_normal(len(A)) * 3
        lo = rng.uniform(-1, 0, K) if trial % 2 else np.zeros(K)
        hi = lo + rng.uniform(0, 2, K)
        x = box_qp(A.T @ A, A.T @ b, lo, hi)
        ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-15).x
        assert (x >= lo).all() and (x <= hi).all()
        f = lambda z: np.sum((A @ z - b) ** 2)  # noqa: E731
        assert f(x) <= f(ref) * (1 + 1e-10) + 1e-12
        assert np.abs(x - ref).max() <= 1e-6 * max(1.0, np.abs(ref).max())


def test_a_collapsed_source_triangle_gives_finite_weights(pair, target_rig):
    """The per-frame normals of a zero-area source triangle are zero (as in the full transfer), not NaN."""
    src, _, tgt, M = pair
    P = _pose(src.vertices)
    a, b, _ = src.faces[5]
    P[b] = P[a]
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective="edge")
    A, rhs = T.dense_system(P)
    d = T.weights(P)
    assert np.isfinite(d).all()
    np.testing.assert_allclose(d, np.linalg.lstsq(A, rhs, rcond=None)[0], rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------
# rig fit error: how far the rig's result is from the free transfer


def _extra(V):
    """A deformation the rig does not contain: a bump where no rig shape has one."""
    return _bump(V, V[40], 0.3, [0.1, -0.2, 0.15])


def test_rig_fit_error_is_zero_for_poses_the_rig_contains(pair, target_rig):
    """Figure 7 rig, full objective: each source blendshape transfers to exactly one rig shape, so the
    rig's result is the free transfer's (to round-off), with or without removing a translation."""
    src, srig, tgt, M = pair
    free = Transfer(tgt, M, source=src)
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective="full")
    shapes = srig.shapes()
    rig_v = np.stack([T.pose(P)[1] for P in shapes])
    free_v = np.stack([free.pose(P) for P in shapes])
    for align in ("translation", "none"):
        mean, worst = rig_fit_error(rig_v, free_v, tgt.vertices, align=align)
        assert mean.shape == worst.shape == (srig.K,)
        assert worst.max() <= 1e-9 and (mean <= worst).all()


def test_rig_fit_error_is_zero_for_any_rig_pose_on_the_same_mesh(pair):
    """Source = target, rig = the source's own deltas: every combination of shapes is in the rig, and
    both objectives return it, so the error is zero for random weights."""
    src, srig, _, _ = pair
    free = Transfer(src, source=src)
    rng = np.random.default_rng(21)
    for objective in ("edge", "full"):
        T = SubspaceTransfer(src, srig, source=src, objective=objective)
        for _ in range(3):
            P = srig.evaluate(rng.uniform(-0.5, 1.5, srig.K))
            mean, worst = rig_fit_error(T.pose(P)[1], free.pose(P), src.vertices, align="none")
            assert isinstance(mean, float) and worst <= 1e-9


@pytest.mark.parametrize("objective", ["edge", "full"])
def test_rig_fit_error_grows_with_what_the_rig_cannot_express(pair, target_rig, objective):
    """Pose = a rig shape + t * a bump no shape has: the error grows with t, from ~0 (full form) or
    the edge form's own small gap, to several % of the diagonal."""
    src, srig, tgt, M = pair
    free = Transfer(tgt, M, source=src)
    T = SubspaceTransfer(tgt, target_rig, M, source=src, objective=objective)
    base, extra = srig.shapes()[1], _extra(src.vertices)
    ts = [0.0, 0.25, 0.5, 1.0, 2.0]
    errs = np.array([rig_fit_error(T.pose(base + t * extra)[1], free.pose(base + t * extra), tgt.vertices)
                     for t in ts])
    print(f"\n{objective}: (mean, max) % of the diagonal for t = {ts}: {errs.round(4).tolist()}")
    assert (np.diff(errs[:, 0]) > 0).all() and (np.diff(errs[:, 1]) > 0).all()
    assert errs[0, 1] <= (1e-9 if objective == "full" else 0.5)
    assert errs[-1, 1] > 10 * max(errs[0, 1], 0.1)


def test_rig_fit_error_definition():
    """Mean and max per-vertex distance in % of the reference's diagonal; translation removed or not."""
    rng = np.random.default_rng(5)
    ref = rng.standard_normal((50, 3))
    R = ref + 0.01 * rng.standard_normal((4, 50, 3))
    X = ref + 0.01 * rng.standard_normal((4, 50, 3))
    diag = bbox_diagonal(ref)
    D = R - X
    mean, worst = rig_fit_error(R, X, ref, align="none")
    dist = np.linalg.norm(D, axis=2) * 100 / diag
    np.testing.assert_allclose(mean, dist.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(worst, dist.max(axis=1), rtol=1e-12)
    dist_t = np.linalg.norm(D - D.mean(axis=1, keepdims=True), axis=2) * 100 / diag
    mean_t, worst_t = rig_fit_error(R, X, ref)
    np.testing.assert_allclose(mean_t, dist_t.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(worst_t, dist_t.max(axis=1), rtol=1e-12)
    # a pure offset counts only without alignment
    shift = np.array([0.3, 0.0, -0.4])
    m0, w0 = rig_fit_error(ref + shift, ref, ref)
    assert w0 <= 1e-12
    m1, w1 = rig_fit_error(ref + shift, ref, ref, align="none")
    assert abs(m1 - 50.0 / diag) <= 1e-12 and abs(w1 - 50.0 / diag) <= 1e-12
    with pytest.raises(SubspaceError, match="must be"):
        rig_fit_error(R, X[:, :-1], ref)
    with pytest.raises(SubspaceError, match="align"):
        rig_fit_error(R, X, ref, align="rigid")


# ---------------------------------------------------------------------------
# building a rig: progress and cancel


def test_build_target_rig_iter_reports_every_blendshape_and_stops_when_closed(pair):
    src, srig, tgt, M = pair
    free = Transfer(tgt, M, source=src)
    calls = []
    pose = free.pose
    free.pose = lambda P, *a, **k: (calls.append(1), pose(P, *a, **k))[1]
    records = []
    rig = build_target_rig(src, srig, tgt, M, callback=records.append, transfer=free)
    assert [(p.done, p.total) for p in records] == [(0, srig.K), (0, srig.K)] + [(k + 1, srig.K)
                                                                                for k in range(srig.K)]
    assert [p.message for p in records[2:]] == srig.names and len(calls) == srig.K
    # the same rig as building its own transfer
    np.testing.assert_array_equal(rig.basis, build_target_rig(src, srig, tgt, M).basis)
    # cancel after two blendshapes: no further transfer runs
    calls.clear()
    gen = build_target_rig_iter(src, srig, tgt, M, transfer=free)
    while next(gen).done < 2:
        pass
    gen.close()
    assert len(calls) == 2
    with pytest.raises(StopIteration):
        next(gen)
    # a transfer built for other meshes is refused
    with pytest.raises(SubspaceError, match="other meshes"):
        build_target_rig(src, srig, tgt, M, transfer=Transfer(src, source=src))
