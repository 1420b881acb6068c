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

Many right-hand sides: :meth:`Factor.multi_solver` (``"cholmod"`` factors, with numba from the
``[fast]`` extra) gives a :class:`MultiSolve`, a forward and a backward substitution that read each
stored entry of the factor once for all ``k`` columns (CHOLMOD's simplicial solve reads the factor
once per four columns, cholespy once per column), the factor stored in float64 or float32.
"""

from __future__ import annotations

import contextlib
import os
import threading

import numpy as np
import scipy.sparse as sp

try:        # SciPy's sparse x dense kernel (Y += A X), to skip the temporary of A @ X
    from scipy.sparse._sparsetools import csr_matvecs as _csr_matvecs
except ImportError:  # pragma: no cover - a SciPy without it: the public product
    _csr_matvecs = None

BACKENDS = ("auto", "cholmod", "cholespy", "splu", "splu-default")


def cholmod_available() -> bool:
    """True when scikit-sparse's CHOLMOD binding can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def spmm_add(A: sp.csr_matrix, X: np.ndarray, Y: np.ndarray) -> None:
    """``Y += A @ X`` in place for ``A (r, c)`` CSR, ``X (c, k)`` and ``Y (r, k)`` C-order float64
    (SciPy's compiled kernel without the temporary result of ``A @ X``)."""
    if (_csr_matvecs is not None and A.dtype == X.dtype == Y.dtype == np.float64
            and X.flags.c_contiguous and Y.flags.c_contiguous and A.indices.dtype == A.indptr.dtype):
        k = X.shape[1]
        _csr_matvecs(A.shape[0], A.shape[1], k, A.indptr, A.indices, A.data, X.ravel(), Y.ravel())
    else:
        Y += A @ X


def lower_triangle(K: sp.spmatrix) -> sp.csc_matrix:
    """``sp.tril(K, format="csc")``; for a CSC ``K`` in canonical form (sorted, no duplicates) by one
    mask over its entries instead of a COO round trip (its sort of millions of entries)."""
    if not (sp.isspmatrix_csc(K) and K.has_canonical_format):
        return sp.tril(K, format="csc")
    n = K.shape[1]
    col = np.repeat(np.arange(n, dtype=K.indices.dtype), np.diff(K.indptr))
    keep = K.indices >= col
    kept = np.zeros(len(keep) + 1, K.indptr.dtype)
    np.cumsum(keep, out=kept[1:])
    L = sp.csc_matrix((K.data[keep], K.indices[keep], kept[K.indptr]), shape=K.shape)
    L.has_sorted_indices = True
    return L


_blas_lock = threading.Lock()
# "users": solves inside one_blas_thread; "full": factorizations inside all_blas_threads;
# "original": the thread count when the first of the current uses came in (restored when the last
# goes); "current": the count set now
_blas_state = {"users": 0, "full": 0, "original": None, "current": None, "lib": None}


def _cholmod_openblas():
    """The system OpenBLAS that CHOLMOD was loaded with (a ctypes handle to the already loaded
    library), or False when there is none (another BLAS, or not loaded)."""
    if _blas_state["lib"] is None:
        import ctypes

        _blas_state["lib"] = False
        for name in ("libopenblas.so.0", "libopenblas.so", "libopenblasp-r0.so"):
            try:
                lib = ctypes.CDLL(name, mode=getattr(os, "RTLD_NOLOAD", 0))
                lib.openblas_get_num_threads.restype = ctypes.c_int
                lib.openblas_set_num_threads.argtypes = [ctypes.c_int]
            except (OSError, AttributeError):
                continue
            _blas_state["lib"] = lib
            break
    return _blas_state["lib"]


def _blas_set(lib, change: str, by: int) -> None:
    """Count a use in or out (``change`` "users" or "full", ``by`` +1 or -1) and set the thread
    count it calls for: one thread while a solve wants it and no factorization runs, else the
    original count (the setting is the library's, shared by every thread of the process)."""
    with _blas_lock:
        if not (_blas_state["users"] or _blas_state["full"]):      # the first use in: the count now
            _blas_state["original"] = _blas_state["current"] = int(lib.openblas_get_num_threads())
        _blas_state[change] += by
        want = 1 if _blas_state["users"] and not _blas_state["full"] else _blas_state["original"]
        if want != _blas_state["current"]:
            lib.openblas_set_num_threads(want)
            _blas_state["current"] = want


@contextlib.contextmanager
def _blas_use(change: str):
    lib = _cholmod_openblas()
    if not lib:
        yield
        return
    _blas_set(lib, change, +1)
    try:
        yield
    finally:
        _blas_set(lib, change, -1)


def one_blas_thread():
    """CHOLMOD's BLAS (a system OpenBLAS) on one thread while inside: a supernodal factor's
    back-substitution of a few columns is memory-bound, and the second thread's hand-offs and
    spinning cost more than it brings (1.4 M unknowns, 3 columns: 0.33 s against 0.42 s on two
    threads; 6 columns 0.46 against 0.61 s; 12 columns 0.76 against 0.99 s; the same values to
    rounding).  The setting is the library's, for every thread of the process, so a factorization
    (:func:`all_blas_threads`) on another thread meanwhile puts every thread back for as long as it
    runs.  Nested and concurrent uses share one setting; a no-op without OpenBLAS."""
    return _blas_use("users")


def all_blas_threads():
    """CHOLMOD's BLAS on all its threads while inside (a factorization), whatever solves on other
    threads hold :func:`one_blas_thread` meanwhile; a no-op without OpenBLAS."""
    return _blas_use("full")


def numba_available() -> bool:
    """True when numba can be imported (the ``[fast]`` extra)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def multi_solve_available() -> bool:
    """True when :class:`MultiSolve`'s compiled kernels can be used (numba and scikit-sparse)."""
    return numba_available() and cholmod_available()


#: from this many unknowns on, a :class:`Factor` with ``"cholmod"`` is supernodal unless told
#: otherwise: CHOLMOD's supernodal factorization works in dense blocks on the system's BLAS, which
#: pays once the factor is big.  A transfer's system, quiet machine: 1.4 M unknowns 3.5 s against
#: 7.1 s, 350 k 0.75 s against 0.83 s.  Its back-substitution of 3 columns (one pose) takes 1.3-1.5x
#: the simplicial one's, of 6 (two poses) 0.8x, so below this size the simplicial factor stays.
SUPERNODAL_FROM = 700_000

#: from this many unknowns on, a :class:`Factor` with ``"cholmod"`` and ``ordering="auto"`` is
#: ordered by METIS through :mod:`dtviewer.core.ordering_cache` (computed once per pattern and
#: kept): its factor has 0.77-0.87x AMD's entries from 87 k unknowns on (175 k triangles), so the
#: numeric factorization and every solve are faster, and its analysis (5-7x AMD's) is paid once
#: per target.  Below it the orderings are alike (44 k triangles: METIS 1.07x AMD's entries) and
#: the factor is CHOLMOD's default, as before.
ORDERED_FROM = 50_000
#: a METIS-ordered factor (above) is supernodal from this many unknowns on, simplicial below: at
#: 1.4 M unknowns (2.8 M triangles) its simplicial numeric factorization takes about the CPU time
#: of AMD's supernodal one, and its 3-column solve 0.24 s against AMD's supernodal 0.59 s (one
#: thread, same process).  The simplicial factorization runs on one core and its work grows as
#: n^1.55, so from here the supernodal one's BLAS threads take over: at 2.2 M unknowns its numeric
#: factorization takes 12.2 s CPU against 16.6 s, its 3-column solve 0.8-1.3 s against 0.6 s, and a
#: sequence's multi-column solve the same (benchmarks/bench_factor_mode.py).
ORDERED_SUPERNODAL_FROM = 2_000_000


def auto_ordering(unknowns: int, backend: str = "auto") -> tuple[str, bool]:
    """``(ordering, supernodal)`` of a :class:`Factor` of ``unknowns`` unknowns with
    ``ordering="auto"``: ``"metis"`` (cached) and simplicial from :data:`ORDERED_FROM` on (supernodal
    from :data:`ORDERED_SUPERNODAL_FROM`), else CHOLMOD's ``"default"``, supernodal from
    :data:`SUPERNODAL_FROM` on."""
    if resolve_backend(backend) == "cholmod" and unknowns >= ORDERED_FROM:
        return "metis", unknowns >= ORDERED_SUPERNODAL_FROM
    return "default", unknowns >= SUPERNODAL_FROM


def permuted_lower(L: sp.csc_matrix, perm: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    """The lower triangle of ``A[p][:, p]`` (CSC, canonical) for the symmetric ``A`` whose lower
    triangle is ``L`` (CSC, canonical) and ``p = perm``, and ``gather``: its entries are
    ``L.data[gather]`` (so a matrix of the same pattern is permuted by one gather).  Two linear
    passes of SciPy's compiled conversions (a count per column, a sort within each short column)."""
    n = L.shape[0]
    index = np.int32 if max(n, L.nnz) < 2**31 else np.int64
    at = np.empty(n, index)
    at[perm] = np.arange(n, dtype=index)
    a = at[L.indices]
    b = np.repeat(at, np.diff(L.indptr))
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    del a, b
    # row ``lo`` of the transpose's CSR is column ``lo`` of the permuted lower triangle; tocsr sorts
    # each row's columns (rows ``hi``), carrying the entries' numbers along
    T = sp.coo_matrix((np.arange(L.nnz, dtype=np.int64), (lo, hi)), shape=(n, n)).tocsr()
    del lo, hi
    gather = T.data
    P = sp.csc_matrix((L.data[gather], T.indices, T.indptr), shape=(n, n))
    P.has_sorted_indices = True
    return P, gather.astype(index, copy=False)


def estimate_factor_seconds(unknowns: int, backend: str = "auto", kept: bool = True) -> float:
    """Rough wall time of one factorization of a transfer's system of ``unknowns`` unknowns (a
    surface mesh's vertices) by ``Factor(K, backend)``, for progress messages: power laws through
    CHOLMOD's factorization on this project's 2-core development machine when quiet (simplicial
    with CHOLMOD's default ordering: 2.8 s at 539 k unknowns; supernodal: 3.5 s at 1.4 M); from
    :data:`ORDERED_FROM` on, METIS-ordered simplicial: 5.5 s at 1.4 M with the ordering ``kept``
    in the cache, and its analysis, 8.5 s at 1.4 M, when it is not); cholespy and SuperLU take
    about twice the simplicial time.  Only a guide: it scales with the machine and its load (a
    heavily loaded machine took ten times longer)."""
    n = max(unknowns, 1)
    simplicial = 2.8 * (n / 539_000.0) ** 1.5
    if resolve_backend(backend) != "cholmod":
        return 2.0 * simplicial
    ordering, supernodal = auto_ordering(n, backend)
    if ordering == "metis":
        numeric = 3.5 * (n / 1_400_000.0) ** 1.15 if supernodal else 5.5 * (n / 1_400_000.0) ** 1.55
        return numeric + (0.0 if kept else 8.5 * (n / 1_400_000.0) ** 1.2)
    return 3.5 * (n / 1_400_000.0) ** 1.15 if supernodal else simplicial


def ordering_kept(K: sp.spmatrix, backend: str = "auto") -> bool:
    """Whether ``Factor(K, backend, ordering="auto")`` will find its ordering computed already:
    False only when it orders by METIS through the cache and the cache (on) has no file for
    ``K``'s pattern (which :func:`estimate_factor_seconds` adds the analysis for).  The file's
    contents are not checked here (:class:`Factor` does)."""
    ordering, _ = auto_ordering(K.shape[0], backend)
    if ordering != "metis":
        return True
    from . import ordering_cache

    if ordering_cache.folder() is None:
        return False
    L = lower_triangle(sp.csc_matrix(K))
    if not L.has_canonical_format:
        L.sum_duplicates()
    path = ordering_cache.path_for(ordering_cache.pattern_key(L, ordering))
    return ordering_cache.kept(path)


def estimate_supernodal_seconds(unknowns: int, first: bool = True) -> float:
    """Rough wall time of the correspondence's supernodal CHOLMOD factorization of ``unknowns``
    unknowns (source vertices and fourth vertices), for progress messages: a power law through
    the quiet 2-core development machine's 21 s at 1.64 M unknowns (the first call, with the
    fill-reducing analysis) and 1.2 s at 263 k; a numeric refactorization (``first=False``) takes
    about 45 % of it.  Only a guide, as :func:`estimate_factor_seconds`."""
    t = 21.0 * (max(unknowns, 1) / 1_640_000.0) ** 1.56
    return t if first else 0.45 * t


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
    factorization (for ``"cholmod"``); None (default): as ``ordering`` says.  ``ordering``:
    CHOLMOD's fill-reducing ordering: ``"auto"`` is :func:`auto_ordering`'s (METIS, cached, from
    :data:`ORDERED_FROM` unknowns on; else ``"default"``); ``"default"`` (default): AMD, and
    METIS too where AMD's fill is high, keeping the better; ``"amd"``: AMD only, a much shorter
    analysis for a somewhat bigger factor; ``"metis"``, ``"nesdis"``...: that one.  ``cache``:
    whether the ordering is looked up in and kept by :mod:`dtviewer.core.ordering_cache` (None:
    for ``"auto"``'s METIS only).

    A cached ordering is applied by this class, not by CHOLMOD: the matrix is permuted
    (:func:`permuted_lower`) and CHOLMOD factorizes it in its natural order, so the factor is the
    same whether the ordering was read or computed (a computed one goes the same way), and
    :meth:`permutation`, :meth:`solve_permuted` and the multi-column solves are in that order.
    ``ordering_source``: ``"read"``, ``"computed"``, ``"uncached"`` for such a factor, else None.
    """

    def __init__(self, K: sp.spmatrix, backend: str = "auto", *, lower: bool = False,
                 supernodal: bool | None = None, ordering: str = "default", cache: bool | None = None) -> None:
        self.backend = resolve_backend(backend)
        self.n = K.shape[0]
        self._lower = lower
        if ordering == "auto":
            ordering, auto_supernodal = auto_ordering(self.n, self.backend)
            if cache is None:
                cache = ordering == "metis"
        else:
            auto_supernodal = self.n >= SUPERNODAL_FROM
        self._supernodal = auto_supernodal if supernodal is None else bool(supernodal)
        self._ordering = ordering
        self._cached = bool(cache) and self.backend == "cholmod"
        self.ordering_source = None
        self._perm = None               # a cached ordering's permutation (CHOLMOD's is natural then)
        self._gather = None
        self._cholmod = None
        self._multi: dict = {}
        self.refactor(K)

    @property
    def supernodal(self) -> bool:
        """Whether this is CHOLMOD's supernodal factorization."""
        return self.backend == "cholmod" and self._supernodal

    def _full(self, K: sp.spmatrix) -> sp.csc_matrix:
        K = sp.csc_matrix(K)
        if self._lower:
            K = (K + sp.tril(K, -1).T).tocsc()
        return K

    def _analyze_ordered(self, L: sp.csc_matrix) -> sp.csc_matrix:
        """Analyze for a cached ordering: the ordering read or computed (:mod:`ordering_cache`),
        ``L`` permuted by it, CHOLMOD's analysis of that in its natural order; returns the permuted
        matrix."""
        from sksparse.cholmod import CholmodError, analyze

        from . import ordering_cache

        mode = "supernodal" if self._supernodal else "simplicial"
        if not L.has_canonical_format:
            L = L.copy()
            L.sum_duplicates()

        def compute():
            try:
                return np.asarray(analyze(L, mode=mode, ordering_method=self._ordering).P())
            except CholmodError as exc:     # a CHOLMOD built without METIS: its default ordering
                import logging

                logging.getLogger(__name__).warning(
                    "CHOLMOD cannot order by %s (%s); using its default ordering", self._ordering, exc)
                return np.asarray(analyze(L, mode=mode, ordering_method="default").P())

        perm, self.ordering_source = ordering_cache.ordering(L, self._ordering, compute)
        P, gather = permuted_lower(L, perm)
        chol = analyze(P, mode=mode, ordering_method="natural")
        own = np.asarray(chol.P())
        if not np.array_equal(own, np.arange(self.n)):
            # (CHOLMOD keeps a natural order as given: not seen; should it not, its own
            # permutation is composed with the cached one, and the pattern's arrays follow)
            perm = perm[own]
            P, gather = permuted_lower(L, perm)
            chol = analyze(P, mode=mode, ordering_method="natural")
            if not np.array_equal(np.asarray(chol.P()), np.arange(self.n)):
                raise RuntimeError("CHOLMOD reorders a matrix analyzed in its natural order")
        self._cholmod, self._perm, self._gather = chol, perm, gather
        self._pattern = (P.indices, P.indptr)
        return P

    def refactor(self, K: sp.spmatrix) -> "Factor":
        """Factorize ``K`` anew.  With ``"cholmod"`` and the pattern of the first matrix (same
        ``indptr``/``indices``), the symbolic analysis is reused: a numeric factorization only."""
        if self.backend == "cholmod":
            from sksparse.cholmod import analyze

            L = sp.csc_matrix(K) if self._lower else lower_triangle(K)
            with all_blas_threads():        # (a solve on another thread may hold one thread)
                if self._cholmod is None:
                    if self._cached:
                        L = self._analyze_ordered(L)
                    else:
                        self._cholmod = analyze(L, mode="supernodal" if self._supernodal else "simplicial",
                                                ordering_method=self._ordering)
                elif self._perm is not None:
                    L = sp.csc_matrix((L.data[self._gather], *self._pattern), shape=L.shape)
                self._cholmod.cholesky_inplace(L)
            self._multi.clear()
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
            # a supernodal factor's dense blocks are on the BLAS: solved on one BLAS thread
            with one_blas_thread() if self.supernodal else contextlib.nullcontext():
                if self._perm is None:
                    return self._cholmod(B)
                Y = self._cholmod(B[self._perm])
            X = np.empty_like(Y)
            X[self._perm] = Y
            return X
        if self.backend == "cholespy":
            b = np.ascontiguousarray(B)
            x = np.empty_like(b)
            self._chol.solve(b, x)
            return x
        return self._lu.solve(B)

    def solve_permuted(self, B: np.ndarray) -> np.ndarray | None:
        """``(K^-1 B')[p]`` for ``B = B'[p]``, right-hand sides and solution both in the factor's
        order ``p`` (:meth:`permutation`), for a supernodal CHOLMOD factor or one of a cached
        ordering: its triangular solves without the permutations there and back (each a gather of
        every row, which misses the cache on big systems; the same values as :meth:`solve`'s).
        None for other factors."""
        if not (self.supernodal or self._perm is not None):
            return None
        B = np.asarray(B, dtype=np.float64)
        with one_blas_thread() if self.supernodal else contextlib.nullcontext():
            if self._perm is not None and not self.supernodal:
                return self._cholmod(B)         # (its own order is natural: no permutation)
            Y = self._cholmod.solve_L(B, use_LDLt_decomposition=False)
            return self._cholmod.solve_Lt(Y, use_LDLt_decomposition=False)

    def permutation(self) -> np.ndarray | None:
        """The fill-reducing permutation ``p (n,)`` of the factor (``K[p][:, p]`` is factorized), for
        ``"cholmod"``; None for the other backends."""
        if self.backend != "cholmod":
            return None
        return self._perm if self._perm is not None else np.asarray(self._cholmod.P(), np.int64)

    def multi_solver(self, dtype=np.float64) -> "MultiSolve | None":
        """A :class:`MultiSolve` of this factorization in ``dtype`` (float64 or float32), built on
        first use and kept; None when the backend is not ``"cholmod"`` or numba is missing."""
        dtype = np.dtype(dtype)
        if dtype not in self._multi:
            ok = self.backend == "cholmod" and multi_solve_available()
            self._multi[dtype] = (MultiSolve.columns(self._cholmod.L(), self.permutation(), dtype, owned=True)
                                  if ok else None)
        return self._multi[dtype]


class MultiSolve:
    """``A^-1 B`` for many columns ``B (n, k)`` at once from a Cholesky factor ``A[p][:, p] = L L^T``.

    ``L (n, n)`` lower triangular (sparse), ``perm (n,)`` the fill-reducing permutation ``p``.  The
    strictly lower part is stored twice, scaled by the inverse diagonal: as CSR rows for the forward
    substitution and transposed for the backward one; the right-hand sides are permuted into a
    C-order ``(n, k)`` block, so each stored entry is read once and applied to ``k`` contiguous
    values (numba kernels, :mod:`dtviewer.core._kernels`).  ``dtype``: how the factor is stored;
    the right-hand sides and the sums are float64 either way.  float32 halves the factor's memory
    traffic and rounds its entries to single precision (a relative error of about ``1e-7`` times
    the system's conditioning); float64 equals CHOLMOD's solve to rounding.  Memory: about
    ``2 nnz(L) (4 + itemsize)`` bytes.
    """

    def __init__(self, L: sp.spmatrix, perm: np.ndarray, dtype=np.float64) -> None:
        from . import _kernels

        self._kernels = _kernels
        self.dtype = np.dtype(dtype)
        L = sp.csr_matrix(L)
        L.sum_duplicates()
        L.eliminate_zeros()         # a supernodal factor's padding: zeros its blocks hold
        d = L.diagonal()
        self.n = L.shape[0]
        self.perm = np.asarray(perm, np.int64)
        self.dinv = 1.0 / d
        S = sp.tril(L, -1, format="csr")
        scale = sp.diags(-self.dinv)
        self._fwd = self._arrays((scale @ S).tocsr())
        self._bwd = self._arrays((scale @ S.T.tocsr()).tocsr())

    @classmethod
    def columns(cls, L: sp.spmatrix, perm: np.ndarray, dtype=np.float64, *, owned: bool = False) -> "MultiSolve":
        """The same solve from one copy of the factor: ``L``'s CSC arrays, each column scaled by
        ``-1 / L_jj`` (the backward substitution's rows, bit for bit), the forward substitution
        done column by column from them (:func:`~dtviewer.core._kernels.forward_columns`).  Half
        the memory of :class:`MultiSolve`'s two copies and a linear pass to build (a 1.4 M-unknown
        factor of 56.5 M entries: 0.68 GB instead of 1.36 GB, built in a fraction of a second
        instead of seconds); its float64 solve equals CHOLMOD's to rounding.  A factor whose
        columns do not each start with their diagonal entry (not CHOLMOD's) gets the two-copy
        layout.  ``owned``: ``L`` is the caller's to give away (a fresh ``L()`` of CHOLMOD's):
        its zeros are dropped and, in float64, its entries scaled in place, so that the build
        holds no second copy of the factor."""
        from . import _kernels

        given = L
        L = L if getattr(L, "format", None) == "csc" else sp.csc_matrix(L)
        owned = owned and L is given and L.data.dtype == np.float64
        if not L.has_canonical_format:
            L = L.copy() if not owned else L
            L.sum_duplicates()
        if (L.data == 0).any():     # a supernodal factor's padding: zeros its blocks hold
            L = L.copy() if not owned else L
            L.eliminate_zeros()
        index = np.int32 if max(L.nnz, L.shape[0]) < 2**31 else np.int64
        indptr, indices = L.indptr.astype(index, copy=False), L.indices.astype(index, copy=False)
        n = L.shape[0]
        starts = indptr[:-1]
        if not ((indptr[1:] > starts).all() and (indices[np.minimum(starts, max(L.nnz - 1, 0))]
                                                 == np.arange(n)).all()):
            return cls(L, perm, dtype)      # (checked before anything is scaled in place)
        dinv = np.empty(n)
        source = np.asarray(L.data, np.float64)
        in_place = owned and np.dtype(dtype) == np.float64
        data = source if in_place else np.empty(L.nnz, np.dtype(dtype))
        _kernels.scale_columns(indptr, source, dinv, data)
        self = cls.__new__(cls)
        self._kernels = _kernels
        self.dtype = np.dtype(dtype)
        self.n = n
        self.perm = np.asarray(perm, np.int64)
        self.dinv = dinv
        self._fwd = None
        self._bwd = (indptr, indices, data)
        return self

    #: names of :meth:`parts`, in order
    PARTS = ("fwd_indptr", "fwd_indices", "fwd_data", "bwd_indptr", "bwd_indices", "bwd_data", "dinv", "perm")
    #: names of :meth:`parts` of a solve made by :meth:`columns`
    COLUMN_PARTS = ("bwd_indptr", "bwd_indices", "bwd_data", "dinv", "perm")

    def parts(self) -> dict[str, np.ndarray]:
        """The arrays this solve is made of (plain numpy arrays, :attr:`PARTS`): the scaled strictly
        lower part of the factor as CSR rows and transposed, the inverse diagonal, the permutation
        (:attr:`COLUMN_PARTS` for one made by :meth:`columns`: no CSR rows).  :meth:`from_parts`
        makes the same solve of them (in another process)."""
        if self._fwd is None:
            return dict(zip(self.COLUMN_PARTS, (*self._bwd, self.dinv, self.perm)))
        return dict(zip(self.PARTS, (*self._fwd, *self._bwd, self.dinv, self.perm)))

    @classmethod
    def from_parts(cls, parts: dict[str, np.ndarray], dtype=np.float64) -> "MultiSolve":
        """The :class:`MultiSolve` whose :meth:`parts` are ``parts``, its factor stored in ``dtype``
        (parts of a float64 solve give the float32 one that the factor itself would: the same
        entries rounded once)."""
        from . import _kernels

        self = cls.__new__(cls)
        self._kernels = _kernels
        self.dtype = np.dtype(dtype)
        rows = "fwd_data" in parts
        p = {k: np.asarray(parts[k]) for k in (cls.PARTS if rows else cls.COLUMN_PARTS)}
        self.perm = p["perm"].astype(np.int64, copy=False)
        self.dinv = p["dinv"].astype(np.float64, copy=False)
        self.n = len(self.dinv)
        self._fwd = (p["fwd_indptr"], p["fwd_indices"], p["fwd_data"].astype(self.dtype, copy=False)) if rows else None
        self._bwd = (p["bwd_indptr"], p["bwd_indices"], p["bwd_data"].astype(self.dtype, copy=False))
        return self

    def _arrays(self, M: sp.csr_matrix):
        M.sort_indices()
        index = np.int32 if M.nnz < 2**31 else np.int64
        return (M.indptr.astype(index), M.indices.astype(index), M.data.astype(self.dtype))

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for part in (self._fwd, self._bwd) if part is not None for a in part)

    def solve(self, B: np.ndarray) -> np.ndarray:
        """``A^-1 B`` for ``B (n, k)`` (or ``(n,)``)."""
        B = np.asarray(B, np.float64)
        vector = B.ndim == 1
        Z = self.solve_permuted(B.reshape(self.n, -1)[self.perm])
        X = np.empty_like(Z)
        X[self.perm] = Z
        return X[:, 0] if vector else X

    def solve_permuted(self, B: np.ndarray) -> np.ndarray:
        """``(A^-1 B')[perm]`` for ``B = B'[perm] (n, k)``: right-hand sides and solution both in the
        factor's order (no permutation copies); in place when ``B`` is a C-order float64 array."""
        Z = np.ascontiguousarray(B, dtype=np.float64)
        if self._fwd is None:
            self._kernels.forward_columns(*self._bwd, self.dinv, Z)
        else:
            self._kernels.forward(*self._fwd, self.dinv, Z)
        self._kernels.backward(*self._bwd, self.dinv, Z)
        return Z
