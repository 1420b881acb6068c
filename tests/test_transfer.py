"""Deformation transfer: exact answers on synthetic and real meshes."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from dtviewer.core.gradients import deformation_gradients
from dtviewer.core.linalg import Factor
from dtviewer.core.transfer import Transfer, TransferError, identity_mapping, transfer
from meshes import bend_twist, cylinder, grid, rotation


def subdivide(V, F):
    """1-to-4 midpoint split; returns fine (V, F) and the parent of each fine face."""
    edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    mid = len(V) + inv.reshape(3, -1).T              # (m, 3): midpoints of edges 01, 12, 20
    Vn = np.vstack([V, V[uniq].mean(axis=1)])
    a, b, c = F.T
    ab, bc, ca = mid.T
    Fn = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                         np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])
    parent = np.tile(np.arange(len(F)), 4)
    return Vn, Fn, parent


def test_gradients_match_the_paper_definition(rng):
    V, F = cylinder(8, 4)
    P = bend_twist(V)
    S = deformation_gradients(V, P, F)
    for t in rng.choice(len(F), 5, replace=False):
        v1, v2, v3 = V[F[t]]
        n = np.cross(v2 - v1, v3 - v1)
        v4 = v1 + n / np.sqrt(np.linalg.norm(n))
        w1, w2, w3 = P[F[t]]
        m = np.cross(w2 - w1, w3 - w1)
        w4 = w1 + m / np.sqrt(np.linalg.norm(m))
        Vm = np.column_stack([v2 - v1, v3 - v1, v4 - v1])
        Wm = np.column_stack([w2 - w1, w3 - w1, w4 - w1])
        np.testing.assert_allclose(S[t], Wm @ np.linalg.inv(Vm), rtol=1e-12, atol=1e-12)
    # a rigid motion has rotation gradients
    R = rotation([1, 2, 3], 0.7)
    np.testing.assert_allclose(deformation_gradients(V, V @ R.T + 3, F), np.broadcast_to(R, (len(F), 3, 3)),
                               atol=1e-12)


def test_identity_pose_gives_the_target_back_for_any_map(rng):
    Vs, Fs = cylinder(12, 8)
    Vt, Ft = cylinder(20, 14, radius=0.45, length=3.0)
    mapping = np.stack([rng.integers(0, len(Fs), 3 * len(Ft)), np.tile(np.arange(len(Ft)), 3)], 1)
    T = Transfer((Vt, Ft), mapping, source=(Vs, Fs))
    np.testing.assert_allclose(T.pose(Vs), Vt, atol=1e-9)


def test_identity_pose_on_horse_and_camel(horse, camel, rng):
    mapping = np.stack([rng.integers(0, horse.n_faces, camel.n_faces), np.arange(camel.n_faces)], 1)
    T = Transfer(camel, mapping, source=horse)
    np.testing.assert_allclose(T.pose(horse.vertices), camel.vertices, atol=1e-9)


def test_self_transfer_returns_the_pose_exactly():
    V, F = cylinder(16, 12)
    P = bend_twist(V, 0.9, 1.2) + [0.3, -0.2, 0.5]
    X = transfer((V, F), P, (V, F))
    np.testing.assert_allclose(X, P, atol=1e-9)
    X0 = transfer((V, F), P, (V, F), anchor="none")
    np.testing.assert_allclose(X0 - X0.mean(0), P - P.mean(0), atol=1e-9)
    np.testing.assert_allclose(X0.mean(0), V.mean(0), atol=1e-12)
    Xk = transfer((V, F), P, (V, F), anchor="vertex:7")
    np.testing.assert_allclose(Xk[7], V[7], atol=1e-12)
    np.testing.assert_allclose(Xk - Xk[7], P - P[7], atol=1e-9)


def test_self_transfer_of_the_real_horse_poses(horse, horse_poses):
    T = Transfer(horse, None, source=horse)
    for P in horse_poses.vertices[[0, 4, 9]]:
        np.testing.assert_allclose(T.pose(P), P, atol=1e-9)


def test_rotation_and_uniform_scale_carry_over():
    Vs, Fs = cylinder(12, 8)
    Vt, Ft, parent = subdivide(*cylinder(12, 8, radius=0.4))
    mapping = np.stack([parent, np.arange(len(Ft))], 1)
    T = Transfer((Vt, Ft), mapping, source=(Vs, Fs), anchor="none")
    P = bend_twist(Vs, 0.7, 0.5)
    R, s = rotation([0.2, 1, -0.4], 1.1), 1.7
    X = T.pose(P)
    Y = T.pose(s * P @ R.T + [4, 5, 6])
    Xc, Yc = X - X.mean(0), Y - Y.mean(0)
    np.testing.assert_allclose(Yc, s * Xc @ R.T, atol=1e-9)
    assert np.abs(Xc - (Vt - Vt.mean(0))).max() > 0.05  # the pose really deformed the target


def test_fast_pose_path_equals_gradient_path(rng):
    Vs, Fs = cylinder(12, 8)
    Vt, Ft, parent = subdivide(Vs, Fs)
    mapping = np.stack([parent, np.arange(len(Ft))], 1)
    T = Transfer((Vt, Ft), mapping, source=(Vs, Fs))
    P = bend_twist(Vs, 0.8, 0.9) + rng.normal(0, 0.01, Vs.shape)
    slow = T.solve(T.gradients(P), displacement=T.displacement(P))
    np.testing.assert_allclose(T.pose(P), slow, atol=1e-10)


def _full_solution(T: Transfer, S, displacement):
    """Solve the uneliminated (vertices + fourth vertices) system with the same held vertices."""
    A, fixed = T.full_system()
    n = T.target.n_vertices
    C = T.full_rhs(S)
    K = (A.T @ A).tocsr()
    rhs = A.T @ C
    x_fixed = T.target.vertices[fixed]
    unknown = np.setdiff1d(np.arange(A.shape[1]), fixed)
    used = np.asarray(abs(K).sum(axis=1)).ravel() > 0
    unknown = unknown[used[unknown]]
    Kuu = K[unknown][:, unknown].tocsc()
    b = rhs[unknown] - K[unknown][:, fixed] @ x_fixed
    X = np.zeros((A.shape[1], 3))
    X[fixed] = x_fixed
    X[unknown] = spla.splu(Kuu).solve(b)
    return T._place(X[:n] - T._origin, displacement)         # _place takes the solve's frame


def test_exact_elimination_equals_the_full_system():
    Vs, Fs = cylinder(10, 6)
    Vt, Ft, parent = subdivide(*cylinder(10, 6, radius=0.35, length=2.4))
    mapping = np.concatenate([np.stack([parent, np.arange(len(Ft))], 1),
                              np.stack([(parent + 1) % len(Fs), np.arange(len(Ft))], 1)[::3]])
    T = Transfer((Vt, Ft), mapping, source=(Vs, Fs))
    P = bend_twist(Vs, 1.0, 0.6)
    S = T.gradients(P)
    d = T.displacement(P)
    np.testing.assert_allclose(T.solve(S, displacement=d), _full_solution(T, S, d), atol=1e-9)


def test_exact_elimination_on_the_camel(camel):
    T = Transfer(camel, None, source=camel)
    P = bend_twist(camel.vertices[:, [2, 1, 0]], 0.5, 0.4)[:, [2, 1, 0]]
    S = T.gradients(P)
    np.testing.assert_allclose(T.solve(S), _full_solution(T, S, None), atol=1e-9)


def test_solver_backends_equal_a_dense_solve(rng):
    V, F = grid(6, 5)
    T = Transfer((V, F), None, source=(V, F))
    K = T._K_ff.toarray()
    B = rng.normal(size=(K.shape[0], 3))
    dense = np.linalg.solve(K, B)
    for backend in ("cholespy", "splu", "splu-default"):
        np.testing.assert_allclose(Factor(sp.csc_matrix(K), backend).solve(B), dense, atol=1e-9)


def test_positional_constraints_hold_without_refactorization():
    V, F = cylinder(12, 10)
    feet = np.flatnonzero(V[:, 0] < 1e-9)[:6]
    T = Transfer((V, F), None, source=(V, F), constraints=feet)
    factor = T._factor
    P = bend_twist(V, 0.8, 0.3)
    for shift in (0.0, 0.2, -0.5):
        goal = V[feet] + [shift, 0.1, 0]
        X = T.pose(P, constraint_positions=goal)
        np.testing.assert_array_equal(X[feet], goal)
        assert T._factor is factor
    # the constrained solve equals the full system solved with those vertices held
    X = T.pose(P, constraint_positions=V[feet])
    S = T.gradients(P)
    np.testing.assert_allclose(X, _full_solution(T, S, None), atol=1e-9)
    with pytest.raises(TransferError, match=r"constraint positions must be \(6, 3\)"):
        T.pose(P, constraint_positions=V[feet[:2]])


def test_disconnected_components_each_follow_the_anchor():
    V1, F1 = cylinder(8, 4)
    V2, F2 = cylinder(8, 4)
    V = np.vstack([V1, V2 + [0, 3, 0]])
    F = np.vstack([F1, F2 + len(V1)])
    P = V.copy()
    P[: len(V1)] = bend_twist(V1, 0.5, 0.5)
    P = P + [1, 2, 3]
    X = transfer((V, F), P, (V, F))
    np.testing.assert_allclose(X.mean(0), P.mean(0), atol=1e-9)
    for sl in (slice(0, len(V1)), slice(len(V1), None)):
        np.testing.assert_allclose(X[sl] - X[sl].mean(0), P[sl] - P[sl].mean(0), atol=1e-9)


def test_centroid_anchor_scales_with_the_size_ratio():
    Vs, Fs = cylinder(8, 6)
    Vt = Vs * 2.5
    T = Transfer((Vt, Fs), None, source=(Vs, Fs))
    X = T.pose(Vs + [0.1, 0.2, 0.3])
    np.testing.assert_allclose(X, Vt + 2.5 * np.array([0.1, 0.2, 0.3]), atol=1e-9)


@pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")
def test_degenerate_triangles_give_no_nan():
    V, F = grid(4, 4)
    V = np.vstack([V, (V[6] + V[7]) / 2])         # the midpoint of edge 6-7 ...
    F = np.vstack([F, [[6, len(V) - 1, 7]]])      # ... makes a zero-area triangle
    T = Transfer((V, F), None, source=(V, F))
    assert T.dropped_pairs == 1
    P = V.copy()
    P[:, 2] = 0.1 * P[:, 0] ** 2
    X = T.pose(P)
    assert np.isfinite(X).all()
    # the grid deforms exactly (up to its translation); the vertex only the dropped triangle uses
    # stays at the midpoint of its edge (dtviewer.core.slivers; tests/test_degenerate_only.py)
    np.testing.assert_allclose(X[:-1] - X[:-1].mean(0), P[:-1] - P[:-1].mean(0), atol=1e-9)
    np.testing.assert_allclose(X[-1], (X[6] + X[7]) / 2, atol=1e-12)


@pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")
def test_unreferenced_vertices_stay_finite_and_follow():
    V, F = grid(4, 4)
    V = np.vstack([V, [[9.0, 9.0, 9.0]]])
    X = transfer((V, F), V + 1.0, (V, F))
    assert np.isfinite(X).all()
    np.testing.assert_allclose(X, V + 1.0, atol=1e-9)


def test_identity_map_needs_shared_topology():
    Vs, Fs = cylinder(8, 4)
    Vt, Ft = cylinder(9, 4)
    with pytest.raises(TransferError, match="do not share topology.*correspondence"):
        Transfer((Vt, Ft), None, source=(Vs, Fs))
    with pytest.raises(TransferError, match="names target triangle"):
        Transfer((Vt, Ft), identity_mapping(len(Ft) + 5), source=(Vs, Fs))
    with pytest.raises(TransferError, match="anchor"):
        Transfer((Vs, Fs), None, source=(Vs, Fs), anchor="middle")


def test_sequence_generator_yields_progress_and_can_stop():
    V, F = cylinder(8, 6)
    T = Transfer((V, F), None, source=(V, F))
    poses = np.stack([bend_twist(V, a, a) for a in (0.1, 0.3, 0.5, 0.7)])
    gen = T.sequence(poses)
    first = next(gen)
    assert (first.phase, first.done, first.total) == ("pose", 1, 4)
    np.testing.assert_allclose(first.data["vertices"], T.pose(poses[0]), atol=1e-12)   # batched: rounding only
    gen.close()
    from dtviewer.core.progress import run

    out = run(T.sequence(poses))
    np.testing.assert_allclose(out, poses, atol=1e-9)


def test_a_target_pinned_everywhere_is_refused_naming_the_fix():
    """Every vertex pinned leaves no unknown: the set-up ended in an IndexError (an internal error)."""
    from dtviewer.core.errors import is_user_error
    from dtviewer.core.transfer import TransferError

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.2]], float)
    F = np.array([[0, 1, 2], [1, 3, 2]])
    with pytest.raises(TransferError) as info:
        Transfer((2 * V, F), None, source=(V, F), constraints=[0, 1, 2, 3])
    assert str(info.value) == ("target: all of its 4 vertices are pinned (4 pins), so the transfer has "
                               "nothing left to solve; unpin some vertices")
    assert is_user_error(info.value)
    # one vertex left free is a transfer: the pins land where asked and the free vertex is solved
    T = Transfer((2 * V, F), None, source=(V, F), constraints=[0, 1, 2])
    X = T.pose(V, constraint_positions=2 * V[:3])
    np.testing.assert_array_equal(X[:3], 2 * V[:3])
    assert np.abs(X[3] - 2 * V[3]).max() <= 1e-9
