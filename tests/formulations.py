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
