"""Sparse symmetric positive-definite factorizations, factor once / solve many.

Backends:

- ``"cholespy"`` (default): CHOLMOD supernodal Cholesky (via the ``cholespy``
  wheel), multi-column back-substitution.
- ``"splu"``: SciPy SuperLU with a symmetric ordering (``MMD_AT_PLUS_A``,
  ``SymmetricMode``); no extra dependency.
- ``"splu-default"``: SciPy SuperLU with default options (the baseline the
  benchmarks compare against).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

BACKENDS = ("cholespy", "splu", "splu-default")


class Factor:
    """A factorization of a sparse SPD matrix ``K (n, n)``; ``solve(B)`` for ``B (n,)`` or ``(n, k)``."""

    def __init__(self, K: sp.spmatrix, backend: str = "cholespy") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown solver backend {backend!r}; choose one of {BACKENDS}")
        K = sp.csc_matrix(K)
        self.n = K.shape[0]
        self.backend = backend
        if backend == "cholespy":
            try:
                from cholespy import CholeskySolverD, MatrixType
            except ImportError:  # pragma: no cover - exercised only without the wheel
                backend = self.backend = "splu"
            else:
                coo = K.tocoo()
                self._chol = CholeskySolverD(self.n, coo.row.astype(np.int32), coo.col.astype(np.int32),
                                             coo.data.astype(np.float64), MatrixType.COO)
                return
        if backend == "splu":
            self._lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A",
                                 options=dict(SymmetricMode=True), diag_pivot_thresh=0.0)
        else:
            self._lu = spla.splu(K)

    def solve(self, B: np.ndarray) -> np.ndarray:
        B = np.asarray(B, dtype=np.float64)
        if self.backend == "cholespy":
            b = np.ascontiguousarray(B)
            x = np.empty_like(b)
            self._chol.solve(b, x)
            return x
        return self._lu.solve(B)
