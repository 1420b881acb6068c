"""Compiled kernels of the batched transfer (numba, the ``[fast]`` extra): the multi-column
triangular solves of :class:`dtviewer.core.linalg.MultiSolve` and the source poses' scaled normals.

Imported only when a multi-column solve is built: numba's import and the load of the compiled
kernels from its cache take a few tenths of a second, the first compilation on a machine a few
seconds (cached on disk after that).

Both kernels work in place on ``Z (n, k)``, C order, ``k`` right-hand sides per row, so that every
stored entry of the factor is read once and used for all ``k`` columns (contiguous in memory).
The factor is given as CSR arrays ``(indptr, indices, data)`` of ``-D^-1 L_strict`` (forward) or
``-D^-1 L_strict^T`` (backward), the rows already scaled by the inverse diagonal ``dinv`` of ``L``;
:func:`forward_columns` does the forward substitution from the backward one's arrays (which are the
CSC arrays of ``L`` scaled by column), so that one copy of the factor serves both.
"""

from __future__ import annotations

import math

import numba

#: fused multiply-adds only: no reassociation, no approximate division or square root, so the
#: float64 results equal the uncompiled arithmetic's to rounding
_FLAGS = {"contract"}


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def forward(indptr, indices, data, dinv, Z):  # pragma: no cover - compiled
    """``Z[i] = dinv[i] Z[i] + sum_j data[ij] Z[j]`` for rows ``i`` in increasing order (a
    lower-triangular solve of the pre-scaled system)."""
    n, k = Z.shape
    for i in range(n):
        s = dinv[i]
        for c in range(k):
            Z[i, c] *= s
        for jj in range(indptr[i], indptr[i + 1]):
            j = indices[jj]
            a = data[jj]
            for c in range(k):
                Z[i, c] += a * Z[j, c]


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def backward(indptr, indices, data, dinv, Z):  # pragma: no cover - compiled
    """The same for rows in decreasing order (an upper-triangular solve)."""
    n, k = Z.shape
    for i in range(n - 1, -1, -1):
        s = dinv[i]
        for c in range(k):
            Z[i, c] *= s
        for jj in range(indptr[i], indptr[i + 1]):
            j = indices[jj]
            a = data[jj]
            for c in range(k):
                Z[i, c] += a * Z[j, c]


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def forward_columns(indptr, indices, data, dinv, Z):  # pragma: no cover - compiled
    """The forward substitution from the backward one's arrays, column by column: the CSC arrays
    of ``L`` with column ``j``'s entries ``-L_ij / L_jj`` (its diagonal entry 0).  When column ``j``
    is reached, ``Z[j]`` holds ``L_jj z_j`` (the right-hand side less the columns before it); it
    is spread down the column, then divided by ``L_jj``.  Each stored entry is read once for all
    ``k`` columns, as in :func:`forward`, without a transposed copy of the factor."""
    n, k = Z.shape
    for j in range(n):
        for jj in range(indptr[j], indptr[j + 1]):
            i = indices[jj]
            a = data[jj]
            for c in range(k):
                Z[i, c] += a * Z[j, c]
        s = dinv[j]
        for c in range(k):
            Z[j, c] *= s


@numba.njit(cache=True, nogil=True, boundscheck=False)
def scale_columns(indptr, data, dinv, out):  # pragma: no cover - compiled
    """``out``: the CSC entries of ``L`` scaled as :func:`forward_columns` and :func:`backward`
    use them (``(-1 / L_jj) * L_ij``, the diagonal entry 0), ``dinv[j] = 1 / L_jj``; each column
    must start with its diagonal entry (checked by the caller)."""
    n = len(indptr) - 1
    for j in range(n):
        start = indptr[j]
        d = 1.0 / data[start]
        dinv[j] = d
        out[start] = 0.0
        m = -d
        for e in range(start + 1, indptr[j + 1]):
            out[e] = m * data[e]


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def scaled_normals(W, f0, f1, f2, E):  # pragma: no cover - compiled
    """``E[t, c] = n / sqrt(|n|)`` with ``n = (v1 - v0) x (v2 - v0)`` of triangle ``(f0[t], f1[t],
    f2[t])`` of pose ``c``; ``W (n_s, b, 3)`` the poses, ``E (m, b, 3)``; a degenerate triangle gets
    0."""
    b = W.shape[1]
    for t in range(f0.shape[0]):
        i0, i1, i2 = f0[t], f1[t], f2[t]
        for c in range(b):
            ax, ay, az = W[i0, c, 0], W[i0, c, 1], W[i0, c, 2]
            bx, by, bz = W[i1, c, 0] - ax, W[i1, c, 1] - ay, W[i1, c, 2] - az
            cx, cy, cz = W[i2, c, 0] - ax, W[i2, c, 1] - ay, W[i2, c, 2] - az
            nx = by * cz - bz * cy
            ny = bz * cx - bx * cz
            nz = bx * cy - by * cx
            length = math.sqrt(math.sqrt(nx * nx + ny * ny + nz * nz))
            s = 1.0 / length if length > 0 else 0.0
            E[t, c, 0] = nx * s
            E[t, c, 1] = ny * s
            E[t, c, 2] = nz * s


@numba.njit(cache=True, fastmath=_FLAGS, nogil=True, boundscheck=False)
def scatter_shift(Z, rows, shift, out):  # pragma: no cover - compiled
    """``out[c, rows[r]] = Z[r, 3c:3c+3] + shift[c]``: the solved rows ``Z (r, 3 b)`` (pose-major
    columns) into the poses' vertex arrays ``out (b, n, 3)``, each pose translated by its
    ``shift (b, 3)``."""
    b = out.shape[0]
    for r in range(Z.shape[0]):
        v = rows[r]
        for c in range(b):
            out[c, v, 0] = Z[r, 3 * c] + shift[c, 0]
            out[c, v, 1] = Z[r, 3 * c + 1] + shift[c, 1]
            out[c, v, 2] = Z[r, 3 * c + 2] + shift[c, 2]
