"""Compiled kernels of the transfer's set-up on big meshes (numba, the ``[fast]`` extra): the
per-triangle blocks with the fourth vertex eliminated (:func:`dtviewer.core.transfer.projected_blocks`)
and the sum of small dense blocks as a CSR matrix (:func:`dtviewer.core.transfer._scatter_blocks`).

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


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def projected_blocks(V, F, H, KB, bad):  # pragma: no cover - compiled
    """``H (t, 3, 3)``, ``KB (t, 3, 3)`` of triangles ``F (t, 3)`` of ``V (n, 3)`` as
    :func:`dtviewer.core.transfer.projected_blocks` computes them; ``bad[t]`` set where the frame is
    singular to the closed-form inverse's test (those rows are left for the pseudo-inverse)."""
    for t in range(F.shape[0]):
        i0, i1, i2 = F[t, 0], F[t, 1], F[t, 2]
        ax, ay, az = V[i0, 0], V[i0, 1], V[i0, 2]
        # frame columns: e1 = v2 - v1, e2 = v3 - v1, e3 = n / sqrt(|n|)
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
        # rows of the inverse: e2 x e3, e3 x e1, e1 x e2, over det = e1 . (e2 x e3)
        r0x = e2y * e3z - e2z * e3y
        r0y = e2z * e3x - e2x * e3z
        r0z = e2x * e3y - e2y * e3x
        r1x = e3y * e1z - e3z * e1y
        r1y = e3z * e1x - e3x * e1z
        r1z = e3x * e1y - e3y * e1x
        r2x, r2y, r2z = nx, ny, nz
        det = e1x * r0x + e1y * r0y + e1z * r0z
        sq = (e1x * e1x + e2x * e2x + e3x * e3x + e1y * e1y + e2y * e2y + e3y * e3y
              + e1z * e1z + e2z * e2z + e3z * e3z)
        scale = sq ** 1.5
        if not abs(det) > 1e-12 * max(scale, 1e-300):
            bad[t] = True
            continue
        r0x, r0y, r0z = r0x / det, r0y / det, r0z / det
        r1x, r1y, r1z = r1x / det, r1y / det, r1z / det
        r2x, r2y, r2z = r2x / det, r2y / det, r2z / det
        # G3: the corners' coefficients (corner 0: minus the sum of the rows), g: the fourth vertex's
        G = np.empty((3, 3))
        G[0, 0], G[0, 1], G[0, 2] = -(r0x + r1x + r2x), -(r0y + r1y + r2y), -(r0z + r1z + r2z)
        G[1, 0], G[1, 1], G[1, 2] = r0x, r0y, r0z
        G[2, 0], G[2, 1], G[2, 2] = r1x, r1y, r1z
        gg = r2x * r2x + r2y * r2y + r2z * r2z
        a = np.empty(3)
        ao = np.empty(3)
        for i in range(3):
            a[i] = G[i, 0] * r2x + G[i, 1] * r2y + G[i, 2] * r2z
            ao[i] = a[i] / gg
            H[t, i, 0] = G[i, 0] - ao[i] * r2x
            H[t, i, 1] = G[i, 1] - ao[i] * r2y
            H[t, i, 2] = G[i, 2] - ao[i] * r2z
        for i in range(3):
            for j in range(i, 3):
                gij = G[i, 0] * G[j, 0] + G[i, 1] * G[j, 1] + G[i, 2] * G[j, 2]
                kij = gij - ao[i] * a[j]
                kji = gij - ao[j] * a[i]
                v = 0.5 * (kij + kji)
                KB[t, i, j] = v
                KB[t, j, i] = v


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
