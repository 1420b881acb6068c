"""Sparse symmetric positive-definite factorizations, factor once / solve many.

Backends:

- ``"cholmod"``: CHOLMOD through scikit-sparse (the ``[fast]`` extra), simplicial by default
  (factorizes about twice as fast as cholespy, back-substitutes as fast), supernodal on the
  system's optimized BLAS with ``supernodal=True`` (the fastest factorization, slower solves).
  The symbolic analysis (fill-reducing ordering) is kept, so :meth:`Factor.refactor` with a matrix
  of the same pattern is numeric only.
- ``"cholespy"``: CHOLMOD through the self-contained ``cholespy`` wheel (reference BLAS, no
  reusable analysis), multi-column back-substitution.
- ``"splu"``: SciPy SuperLU with a symmetric ordering (``MMD_AT_PLUS_A``,
  ``SymmetricMode``); no extra dependency.
- ``"splu-default"``: SciPy SuperLU with default options (the baseline the
  benchmarks compare against).
- ``"auto"`` (default): ``"cholmod"`` when scikit-sparse is installed, else ``"cholespy"``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

BACKENDS = ("auto", "cholmod", "cholespy", "splu", "splu-default")


def cholmod_available() -> bool:
    """True when scikit-sparse's CHOLMOD binding can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: str) -> str:
    """The backend ``backend`` stands for on this machine (``"auto"`` and a missing CHOLMOD resolved)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown solver backend {backend!r}; choose one of {BACKENDS}")
    if backend in ("auto", "cholmod"):
        return "cholmod" if cholmod_available() else "cholespy"
    return backend


class Factor:
    """A factorization of a sparse SPD matrix ``K (n, n)``; ``solve(B)`` for ``B (n,)`` or ``(n, k)``.

    ``lower=True`` says ``K`` holds only its lower triangle (CSC) -- enough for ``"cholmod"``,
    completed to the full matrix for the other backends.  ``supernodal``: CHOLMOD's supernodal
    factorization (for ``"cholmod"``; many refactorizations, few solves).
    """

    def __init__(self, K: sp.spmatrix, backend: str = "auto", *, lower: bool = False,
                 supernodal: bool = False) -> None:
        self.backend = resolve_backend(backend)
        self.n = K.shape[0]
        self._lower = lower
        self._supernodal = supernodal
        self._cholmod = None
        self.refactor(K)

    def _full(self, K: sp.spmatrix) -> sp.csc_matrix:
        K = sp.csc_matrix(K)
        if self._lower:
            K = (K + sp.tril(K, -1).T).tocsc()
        return K

    def refactor(self, K: sp.spmatrix) -> "Factor":
        """Factorize ``K`` anew.  With ``"cholmod"`` and the pattern of the first matrix (same
        ``indptr``/``indices``), the symbolic analysis is reused: a numeric factorization only."""
        if self.backend == "cholmod":
            from sksparse.cholmod import analyze

            L = sp.csc_matrix(K) if self._lower else sp.tril(K, format="csc")
            if self._cholmod is None:
                self._cholmod = analyze(L, mode="supernodal" if self._supernodal else "simplicial")
            self._cholmod.cholesky_inplace(L)
            return self
        K = self._full(K)
        if self.backend == "cholespy":
            from cholespy import CholeskySolverD, MatrixType

            coo = K.tocoo()
            self._chol = CholeskySolverD(self.n, coo.row.astype(np.int32), coo.col.astype(np.int32),
                                         coo.data.astype(np.float64), MatrixType.COO)
            return self
        import scipy.sparse.linalg as spla

        if self.backend == "splu":
            self._lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A",
                                 options=dict(SymmetricMode=True), diag_pivot_thresh=0.0)
        else:
            self._lu = spla.splu(K)
        return self

    def solve(self, B: np.ndarray) -> np.ndarray:
        B = np.asarray(B, dtype=np.float64)
        if self.backend == "cholmod":
            return self._cholmod(B)
        if self.backend == "cholespy":
            b = np.ascontiguousarray(B)
            x = np.empty_like(b)
            self._chol.solve(b, x)
            return x
        return self._lu.solve(B)
