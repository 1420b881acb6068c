"""The correspondence's normal equations in the paper's straightforward formulation, the sparse
products ``w_S (D A)^T (D A) + w_I A^T A``: what the local-block assembly of
:class:`dtviewer.core.correspondence._System` must equal (tests/test_correspondence.py) and the
baseline it is timed against (benchmarks/bench_correspond.py ``--system``)."""

from __future__ import annotations

import numpy as np


def system_by_products(V, F, params, gauge, adjacent_pairs):
    """``(K, b_I, A, DA, CI)`` over all unknowns (``n`` vertices, then one fourth vertex per
    non-degenerate triangle): ``K = w_S (D A)^T (D A) + w_I A^T A + diag(gauge)`` (CSR),
    ``b_I = w_I A^T C_I``; ``adjacent_pairs(faces)`` gives the edge-adjacent triangle pairs."""
    import scipy.sparse as sp

    from dtviewer.core.gradients import degenerate_faces, frame_operator_coefficients, frames, inverse_frames

    n = len(V)
    Fa = F[~degenerate_faces(V, F)]
    ma = len(Fa)
    N = n + ma
    G = frame_operator_coefficients(inverse_frames(frames(V, Fa)))
    cols = np.concatenate([Fa, (n + np.arange(ma))[:, None]], axis=1)
    rows = 3 * np.arange(ma)[:, None] + np.arange(3)[None, :]
    r = np.broadcast_to(rows[:, None, :], (ma, 4, 3))
    c = np.broadcast_to(cols[:, :, None], (ma, 4, 3))
    A = sp.csr_matrix((G.ravel(), (r.ravel(), c.ravel())), shape=(3 * ma, N))
    adj = adjacent_pairs(Fa)
    p = len(adj)
    dr = np.repeat(np.arange(3 * p), 2)
    dc = np.stack([3 * adj[:, 0:1] + np.arange(3), 3 * adj[:, 1:2] + np.arange(3)], axis=2).ravel()
    DA = sp.csr_matrix((np.tile([1.0, -1.0], 3 * p), (dr, dc)), shape=(3 * p, 3 * ma)) @ A
    CI = np.zeros((3 * ma, 3))
    CI[rows.ravel(), np.tile(np.arange(3), ma)] = 1.0
    K = params.w_smooth * (DA.T @ DA) + params.w_identity * (A.T @ A) + sp.diags(gauge)
    return K.tocsr(), params.w_identity * (A.T @ CI), A, DA, CI


def transfer_operators_by_products(T):
    """The reduced operators of a :class:`dtviewer.core.transfer.Transfer` ``T`` (built with a
    source) by the sparse products of its least-squares blocks (:func:`dtviewer.core.transfer.assemble`
    for the pairs, then the unmatched triangles' identity rows scaled by ``sqrt(w_u)``): ``R = Av^T P``
    and ``K = R Av`` with ``P`` the projector that eliminates the fourth vertices, returned restricted
    as the solve uses them: ``K_ff, K_fc, R_free`` (pairs' columns), ``rhs_constant`` (None without
    identity rows), ``L_pos = R_free Ml``, ``L_nrm = R_free Mn`` and ``scale``: the size of their
    products' terms.  What the local-block assembly must
    equal (tests/test_transfer_assembly.py)."""
    import scipy.sparse as sp

    from dtviewer.core.transfer import assemble, identity_rhs

    V, F = T._mesh.vertices, T._mesh.faces
    Av, A4 = assemble(V, F, T.pairs)
    k3 = Av.shape[0]
    rhs_constant = None
    if T._partial:
        w = np.sqrt(T.unmatched_weight)
        Uv, U4 = assemble(V, F, np.stack([T.unmatched, T.unmatched], axis=1))
        Av, A4 = sp.vstack([Av, w * Uv]).tocsr(), sp.vstack([A4, w * U4]).tocsr()
    d = np.asarray(A4.multiply(A4).sum(axis=0)).ravel()
    Dinv = sp.diags(np.divide(1.0, d, out=np.zeros_like(d), where=d > 0))
    AvT = Av.T.tocsr()
    R = (AvT - (AvT @ A4) @ Dinv @ A4.T).tocsr()
    K = (R @ Av).tocsr()
    K = ((K + K.T) * 0.5).tocsr()
    free, fixed = T._layout.free, T._layout.fixed
    R_free = R[free][:, :k3]
    if T._partial:
        rhs_constant = np.asarray(R[free][:, k3:] @ (w * identity_rhs(len(T.unmatched))))
    src, s = T.source, T.pairs[:, 0]
    Vi = T._src_inv[s]
    k = len(s)
    rows = 3 * np.arange(k)[:, None] + np.arange(3)[None, :]
    coef = np.stack([-(Vi[:, 0] + Vi[:, 1]), Vi[:, 0], Vi[:, 1]], axis=1)
    Ml = sp.csr_matrix((coef.ravel(), (np.repeat(rows[:, None, :], 3, axis=1).ravel(),
                                       np.repeat(src.faces[s][:, :, None], 3, axis=2).ravel())),
                       shape=(3 * k, src.n_vertices))
    used = T._src_used
    col_of = np.full(src.n_faces, -1, np.int64)
    col_of[used] = np.arange(len(used))
    Mn = sp.csr_matrix((Vi[:, 2].ravel(), (rows.ravel(), np.repeat(col_of[s], 3))), shape=(3 * k, len(used)))
    # the size of the products' terms (their entries can cancel to rounding: a self-transfer's normals)
    scale = {name: (abs(R_free) @ abs(M)).max() for name, M in (("L_pos", Ml), ("L_nrm", Mn))}
    return dict(K_ff=K[free][:, free], K_fc=K[free][:, fixed], R_free=R_free, rhs_constant=rhs_constant,
                L_pos=R_free @ Ml, L_nrm=R_free @ Mn, scale=scale)
