"""Compiled kernels of the transfer's set-up on big meshes (numba, the ``[fast]`` extra): the
per-triangle blocks with the fourth vertex eliminated (:func:`dtviewer.core.transfer.projected_blocks`),
the source's inverse frames, the pose operators' per-pair blocks, the sum of small dense blocks as a
CSR matrix (:func:`dtviewer.core.transfer._scatter_blocks`) and the split of ``K``'s rows.

Used from :data:`dtviewer.core.transfer.COMPILED_FROM` triangles on, where numpy's per-triangle
temporaries and the COO -> CSR sort of tens of millions of entries no longer fit the cache (they
grew 5-8x for 4x the triangles from 700 k to 2.8 M); below it the numpy code runs and a process
need not load numba.  The same arithmetic as the numpy code per triangle, in one pass without
temporaries; the values agree with it to rounding (tests/test_transfer_assembly.py).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: fused multiply-adds only (see dtviewer.core._kernels)
_FLAGS = {"contract"}


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False, inline="always")
def _inverse_frame(V, i0, i1, i2, R):  # pragma: no cover - compiled
    """The inverse ``R (3, 3)`` of triangle ``(i0, i1, i2)``'s frame (columns ``v2 - v1``,
    ``v3 - v1``, ``n / sqrt(|n|)``) by :func:`dtviewer.core.gradients.inverse_frames`' closed form
    (rows ``b x c``, ``c x a``, ``a x b`` over the determinant); False where that form's test calls
    the frame singular (``R`` then undefined: the caller takes numpy's pseudo-inverse)."""
    ax, ay, az = V[i0, 0], V[i0, 1], V[i0, 2]
    e1x, e1y, e1z = V[i1, 0] - ax, V[i1, 1] - ay, V[i1, 2] - az
    e2x, e2y, e2z = V[i2, 0] - ax, V[i2, 1] - ay, V[i2, 2] - az
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    length = math.sqrt(math.sqrt(nx * nx + ny * ny + nz * nz))
    if length > 0:
        e3x, e3y, e3z = nx / length, ny / length, nz / length
    else:
        e3x, e3y, e3z = 0.0, 0.0, 0.0
    r0x = e2y * e3z - e2z * e3y
    r0y = e2z * e3x - e2x * e3z
    r0z = e2x * e3y - e2y * e3x
    r1x = e3y * e1z - e3z * e1y
    r1y = e3z * e1x - e3x * e1z
    r1z = e3x * e1y - e3y * e1x
    det = e1x * r0x + e1y * r0y + e1z * r0z
    sq = (e1x * e1x + e2x * e2x + e3x * e3x + e1y * e1y + e2y * e2y + e3y * e3y
          + e1z * e1z + e2z * e2z + e3z * e3z)
    if not abs(det) > 1e-12 * max(sq ** 1.5, 1e-300):
        return False
    R[0, 0], R[0, 1], R[0, 2] = r0x / det, r0y / det, r0z / det
    R[1, 0], R[1, 1], R[1, 2] = r1x / det, r1y / det, r1z / det
    R[2, 0], R[2, 1], R[2, 2] = nx / det, ny / det, nz / det
    return True


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def reference_inverses(V, F, out, bad):  # pragma: no cover - compiled
    """``out (t, 3, 3)``: the inverse frames of triangles ``F (t, 3)`` of ``V (n, 3)``
    (:func:`dtviewer.core.gradients.reference_inverses`); ``bad[t]`` set where singular."""
    R = np.empty((3, 3))
    for t in range(F.shape[0]):
        if not _inverse_frame(V, F[t, 0], F[t, 1], F[t, 2], R):
            bad[t] = True
            continue
        for i in range(3):
            for j in range(3):
                out[t, i, j] = R[i, j]


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def projected_blocks(V, F, H, KB, bad):  # pragma: no cover - compiled
    """``H (t, 3, 3)``, ``KB (t, 3, 3)`` of triangles ``F (t, 3)`` of ``V (n, 3)`` as
    :func:`dtviewer.core.transfer.projected_blocks` computes them; ``bad[t]`` set where the frame is
    singular to the closed-form inverse's test (those rows are left for the pseudo-inverse)."""
    R = np.empty((3, 3))
    G = np.empty((3, 3))
    a = np.empty(3)
    ao = np.empty(3)
    for t in range(F.shape[0]):
        if not _inverse_frame(V, F[t, 0], F[t, 1], F[t, 2], R):
            bad[t] = True
            continue
        # G: the corners' coefficients (corner 0: minus the sum of the rows), g = R[2]: the fourth vertex's
        for c in range(3):
            G[0, c] = -(R[0, c] + R[1, c] + R[2, c])
            G[1, c] = R[0, c]
            G[2, c] = R[1, c]
        gx, gy, gz = R[2, 0], R[2, 1], R[2, 2]
        gg = gx * gx + gy * gy + gz * gz
        for i in range(3):
            a[i] = G[i, 0] * gx + G[i, 1] * gy + G[i, 2] * gz
            ao[i] = a[i] / gg
            H[t, i, 0] = G[i, 0] - ao[i] * gx
            H[t, i, 1] = G[i, 1] - ao[i] * gy
            H[t, i, 2] = G[i, 2] - ao[i] * gz
        for i in range(3):
            for j in range(i, 3):
                gij = G[i, 0] * G[j, 0] + G[i, 1] * G[j, 1] + G[i, 2] * G[j, 2]
                v = 0.5 * ((gij - ao[i] * a[j]) + (gij - ao[j] * a[i]))
                KB[t, i, j] = v
                KB[t, j, i] = v


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def pair_blocks(H, Vi, Bpos, Bnrm):  # pragma: no cover - compiled
    """Per pair ``p`` the blocks of the pose operators: ``Bpos[p] = H[p] C[p] (3, 3)`` with ``C[p][c]
    = (-(Vi[p, 0, c] + Vi[p, 1, c]), Vi[p, 0, c], Vi[p, 1, c])`` the source corners' coefficients of
    gradient column ``c``, and ``Bnrm[p, :, 0] = H[p] Vi[p, 2]`` (the scaled normal's)."""
    for p in range(H.shape[0]):
        for i in range(3):
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            sn = 0.0
            for c in range(3):
                h = H[p, i, c]
                s0 += h * (-(Vi[p, 0, c] + Vi[p, 1, c]))
                s1 += h * Vi[p, 0, c]
                s2 += h * Vi[p, 1, c]
                sn += h * Vi[p, 2, c]
            Bpos[p, i, 0] = s0
            Bpos[p, i, 1] = s1
            Bpos[p, i, 2] = s2
            Bnrm[p, i, 0] = sn


#: rows longer than this are sorted by a merge sort instead of insertion
_INSERTION = 48


@numba.njit(cache=True, nogil=True, boundscheck=False)
def csr_blocks(rows, cols, B, n_rows):  # pragma: no cover - compiled
    """The sum of blocks ``B (t, r, c)`` at rows ``rows (t, r)`` and columns ``cols (t, c)`` as CSR
    arrays ``(indptr (n_rows + 1,) int64, indices (nnz,) cols' dtype, data (nnz,))``, each row's
    columns sorted and their duplicates summed in block order; a negative row is left out.

    Each row's entries are placed by a count (no sort of the whole), then sorted within the row
    (stably: equal columns keep the blocks' order, so a symmetric sum of symmetric blocks comes out
    exactly symmetric)."""
    t, r = rows.shape
    c = cols.shape[1]
    start = np.zeros(n_rows + 1, np.int64)
    for p in range(t):
        for i in range(r):
            v = rows[p, i]
            if v >= 0:
                start[v + 1] += c
    for v in range(n_rows):
        start[v + 1] += start[v]
    total = start[n_rows]
    idx = np.empty(total, cols.dtype)
    val = np.empty(total, np.float64)
    fill = start[:n_rows].copy()
    for p in range(t):
        for i in range(r):
            v = rows[p, i]
            if v >= 0:
                q = fill[v]
                for j in range(c):
                    idx[q + j] = cols[p, j]
                    val[q + j] = B[p, i, j]
                fill[v] = q + c
    indptr = np.empty(n_rows + 1, np.int64)
    indptr[0] = 0
    w = 0
    for v in range(n_rows):
        a, e = start[v], start[v + 1]
        if e - a > _INSERTION:
            order = np.argsort(idx[a:e], kind="mergesort")
            si = idx[a:e][order]
            sv = val[a:e][order]
            idx[a:e] = si
            val[a:e] = sv
        else:
            for q in range(a + 1, e):
                ci = idx[q]
                x = val[q]
                s = q - 1
                while s >= a and idx[s] > ci:
                    idx[s + 1] = idx[s]
                    val[s + 1] = val[s]
                    s -= 1
                idx[s + 1] = ci
                val[s + 1] = x
        q = a
        while q < e:
            ci = idx[q]
            x = val[q]
            q += 1
            while q < e and idx[q] == ci:
                x += val[q]
                q += 1
            idx[w] = ci
            val[w] = x
            w += 1
        indptr[v + 1] = w
    return indptr, idx[:w].copy(), val[:w].copy()


@numba.njit(cache=True, nogil=True, boundscheck=False)
def split_columns(indptr, indices, data, rows, col_a, col_b):  # pragma: no cover - compiled
    """Rows ``rows`` of a CSR matrix with sorted columns, split by column: a column ``j`` with
    ``col_a[j] >= 0`` goes to the first matrix as column ``col_a[j]``, one with ``col_b[j] >= 0`` to
    the second (both maps increasing, so the columns stay sorted).  Returns both matrices' CSR
    arrays ``(indptr_a, indices_a, data_a, indptr_b, indices_b, data_b)``."""
    nr = rows.shape[0]
    pa = np.zeros(nr + 1, np.int64)
    pb = np.zeros(nr + 1, np.int64)
    for k in range(nr):
        v = rows[k]
        na = 0
        nb = 0
        for q in range(indptr[v], indptr[v + 1]):
            j = indices[q]
            if col_a[j] >= 0:
                na += 1
            elif col_b[j] >= 0:
                nb += 1
        pa[k + 1] = pa[k] + na
        pb[k + 1] = pb[k] + nb
    ia = np.empty(pa[nr], indices.dtype)
    da = np.empty(pa[nr], data.dtype)
    ib = np.empty(pb[nr], indices.dtype)
    db = np.empty(pb[nr], data.dtype)
    for k in range(nr):
        v = rows[k]
        qa, qb = pa[k], pb[k]
        for q in range(indptr[v], indptr[v + 1]):
            j = indices[q]
            if col_a[j] >= 0:
                ia[qa] = col_a[j]
                da[qa] = data[q]
                qa += 1
            elif col_b[j] >= 0:
                ib[qb] = col_b[j]
                db[qb] = data[q]
                qb += 1
    return pa, ia, da, pb, ib, db
