"""A transfer's factorization in a child process, shipped back as plain arrays.

CHOLMOD (scikit-sparse) keeps the Python interpreter locked for its whole factorization call --
seconds at a million triangles -- so a program that factorizes on a thread (the viewer's
timeline) cannot run its other threads meanwhile.  :func:`factorize_in_child` runs that call in a
child process instead: the parent writes the matrix's CSC arrays into a private temporary folder,
the child factorizes it exactly as :class:`~dtviewer.core.linalg.Factor` does in process (the
transfer's ``ordering="auto"``: a big target's METIS ordering read from, or kept in, the same
:mod:`~dtviewer.core.ordering_cache` as the command line's and the batch workers') and writes
back the factor in the form the solves use (:meth:`~dtviewer.core.linalg.MultiSolve.parts` of
:meth:`~dtviewer.core.linalg.MultiSolve.columns`: the factor's CSC arrays scaled by column, its
inverse diagonal and its fill-reducing permutation), and the parent reads them (``np.load(..., allow_pickle=False)``: nothing is pickled,
neither way) into a :class:`ShippedFactor`.  Building that from the arrays is a few copies, so the
parent's interpreter is free the whole time.

It is long work (a generator): it yields a :class:`~dtviewer.core.progress.Progress` about every
:data:`POLL_SECONDS` while the child works, and closing it (a cancel) kills the child at once and
removes the folder.  Where the child's solve cannot be rebuilt (no numba or no scikit-sparse, a
backend other than CHOLMOD's) it factorizes in process, as before.

Usage: ``Transfer.prepare(target, pairs, source=source, factorize=ChildFactorization())``, the
child started at once so that its imports overlap the assembly (:class:`ChildFactorization`), or
``factorize=factorize_in_child`` (the child started when the matrix is ready).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .errors import child_error_message, is_user_error
from .linalg import Factor, MultiSolve, multi_solve_available, resolve_backend
from .progress import Progress, Work

#: seconds between two progress items while the child works (how soon a cancel acts)
POLL_SECONDS = 0.05
#: seconds a spawned child is given to end after it has answered
_JOIN_SECONDS = 5.0


class FactorProcessError(RuntimeError):
    """The child process failed (its exception's text and traceback) or ended without answering."""


class ShippedFactor:
    """A CHOLMOD factorization made in another process: ``solve``, ``permutation`` and
    ``multi_solver`` as :class:`~dtviewer.core.linalg.Factor`'s, all from the factor's
    :class:`~dtviewer.core.linalg.MultiSolve` (its float64 solve equals CHOLMOD's to rounding; its
    multi-column solves are the in-process factor's exactly).  ``child_seconds``: the child's
    factorization time; ``ship_seconds``: the whole round trip (start, factorization, arrays)."""

    backend = "cholmod"

    def __init__(self, parts: dict[str, np.ndarray], child_seconds: float = float("nan"),
                 ship_seconds: float = float("nan")) -> None:
        self._parts = parts
        self._multi = {np.dtype(np.float64): MultiSolve.from_parts(parts, np.float64)}
        self.n = self._multi[np.dtype(np.float64)].n
        self.child_seconds = child_seconds
        self.ship_seconds = ship_seconds

    def solve(self, B: np.ndarray) -> np.ndarray:
        return self._multi[np.dtype(np.float64)].solve(np.asarray(B, np.float64))

    def permutation(self) -> np.ndarray:
        return self._multi[np.dtype(np.float64)].perm

    def multi_solver(self, dtype=np.float64) -> MultiSolve:
        dtype = np.dtype(dtype)
        if dtype not in self._multi:
            self._multi[dtype] = MultiSolve.from_parts(self._parts, dtype)
        return self._multi[dtype]


def child_possible(backend: str = "auto") -> bool:
    """Whether :func:`factorize_in_child` can factorize in a child on this machine (CHOLMOD's
    simplicial factor and numba for the solves made of its arrays)."""
    return resolve_backend(backend) == "cholmod" and multi_solve_available()


def _save(folder: Path, name: str, a: np.ndarray) -> None:
    from .atomic import atomic_write

    with atomic_write(folder / f"{name}.npy", "wb") as fh:
        np.lib.format.write_array(fh, np.ascontiguousarray(a), allow_pickle=False)


def _load(folder: Path, name: str) -> np.ndarray:
    return np.load(folder / f"{name}.npy", allow_pickle=False)


def _child_main(folder: str, backend: str, conn) -> None:
    """The child: factorize the matrix in ``folder`` (``K_*.npy``, CSC) as :class:`Factor` does,
    write its solve's :meth:`MultiSolve.parts`, answer ``("done", seconds)`` or
    :func:`~dtviewer.core.errors.child_error_message`'s ``("error", exception or None, traceback,
    summary)``."""
    try:
        parent = os.getppid()
        d = Path(folder)
        n = int(_load(d, "K_shape")[0])
        K = sp.csc_matrix((_load(d, "K_data"), _load(d, "K_indices"), _load(d, "K_indptr")), shape=(n, n))
        for name in ("K_data", "K_indices", "K_indptr", "K_shape"):
            (d / f"{name}.npy").unlink()
        t0 = time.perf_counter()
        factor = Factor(K, backend, ordering="auto")
        seconds = time.perf_counter() - t0
        del K
        parts = MultiSolve.columns(factor._cholmod.L(), factor.permutation(), owned=True).parts()
        del factor
        if os.getppid() != parent:              # the parent is gone (killed): leave nothing behind
            shutil.rmtree(d, ignore_errors=True)
            return
        for name, a in parts.items():
            _save(d, name, a)
        conn.send(("done", seconds))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent
        conn.send(child_error_message(exc))
    finally:
        conn.close()


#: the child's entry point (a module-level function: spawned children import it by name)
CHILD = _child_main


_PREFIX = "dtviewer-factor-"


#: the memory file system, where the private folders go when it has room for them
SHM = "/dev/shm"
#: room kept free in :data:`SHM` beyond what a folder holds: a quarter of it, and this many bytes
#: (other programs use it too; a full one makes their writes fail)
_SHM_SPARE = 16 * 2**20


def _free_bytes(root: str) -> int:
    st = os.statvfs(root)
    return st.f_bavail * st.f_frsize


def _temp_root(nbytes: int = 0) -> str:
    """Where a private folder of ``nbytes`` goes: the memory file system (no disk traffic) when
    there is one with room for them (and a margin), else the system's temporary folder -- a small
    ``/dev/shm`` (Docker gives 64 MB) would otherwise fail an export the output disk has room for."""
    shm = SHM
    if os.path.isdir(shm) and os.access(shm, os.W_OK):
        try:
            if _free_bytes(shm) >= nbytes + nbytes // 4 + _SHM_SPARE:
                return shm
        except OSError:
            pass
    return tempfile.gettempdir()


#: the factor's arrays, estimated from the matrix's (fill-in of a Cholesky factor of these
#: matrices; one copy: :meth:`~dtviewer.core.linalg.MultiSolve.columns`)
_FACTOR_FILL = 8


def _factor_bytes(K: sp.spmatrix) -> int:
    """The bytes of the matrix's arrays and (an estimate) of the factor's the child writes back."""
    entry = K.data.itemsize + K.indices.itemsize
    return K.nnz * entry * (1 + _FACTOR_FILL) + K.indptr.nbytes * 3


def _remove_stale(root: str, prefix: str = _PREFIX) -> None:
    """Remove the folders (``prefix`` + pid + ``-...``) of processes that no longer run (a viewer
    killed while its child factorized: the folder lives in memory until removed)."""
    for path in Path(root).glob(f"{prefix}*-*"):
        try:
            pid = int(path.name[len(prefix):].split("-", 1)[0])
            os.kill(pid, 0)
        except ValueError:
            continue
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except OSError:
            continue


def _waiting_child(conn, target) -> None:
    """A child started ahead of its work (:class:`ChildFactorization`): import what the
    factorization needs while the parent assembles, then wait for ``(folder, backend)`` (strings)
    and run ``target(folder, backend, conn)``."""
    try:
        import sksparse.cholmod  # noqa: F401 - imported now, beside the parent's assembly
    except ImportError:
        pass
    try:
        msg = conn.recv()
    except EOFError:                       # the parent is gone or cancelled: nothing to do
        conn.close()
        return
    target(msg[0], msg[1], conn)


class ChildFactorization:
    """A child process for one factorization, started at construction (so that its start --
    importing NumPy, SciPy and CHOLMOD, about a second -- overlaps the assembly of the matrix),
    and the factorize hook that uses it: ``Transfer.prepare(..., factorize=ChildFactorization())``.
    Call :meth:`close` when done (it kills the child if it still runs and removes its folder);
    without :func:`child_possible` no child is started and the call factorizes in process."""

    def __init__(self, backend: str = "auto") -> None:
        self.proc = self._conn = None
        self.folder: Path | None = None
        self.answered = False
        if not child_possible(backend):
            return
        import multiprocessing as mp

        ctx = mp.get_context("spawn")              # the parent has threads (and Qt): never fork
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_waiting_child, args=(child, CHILD), daemon=True, name="dtviewer-factor")
        try:
            proc.start()
        finally:
            child.close()
        self.proc, self._conn = proc, parent

    def __call__(self, K: sp.spmatrix, backend: str = "auto", step: Progress | None = None) -> Work:
        """Factorize the SPD matrix ``K (n, n)`` in the child; returns a :class:`ShippedFactor` (a
        :class:`Factor` made in process without a child).  Yields ``step`` (the caller's progress
        item; default ``Progress("factorize")``) with ``"elapsed"`` (seconds) and ``"pid"`` (the
        child's) added to its data while the child works; ``.close()`` of the generator (a
        cancel) kills the child at once."""
        step = Progress("factorize") if step is None else step
        if self.proc is None or not child_possible(backend):
            self.close()
            return Factor(K, backend, ordering="auto")
        if self.folder is not None:
            raise RuntimeError("a ChildFactorization factorizes once")
        t0 = time.perf_counter()
        try:
            K = sp.csc_matrix(K)
            root = _temp_root(_factor_bytes(K))
            _remove_stale(root)
            self.folder = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-", dir=root))   # mode 0700
            for name, a in (("K_data", K.data), ("K_indices", K.indices), ("K_indptr", K.indptr),
                            ("K_shape", np.array(K.shape, np.int64))):
                _save(self.folder, name, a)
            del K
            conn, proc = self._conn, self.proc
            try:
                conn.send((str(self.folder), backend))
            except OSError:
                pass                           # the child is gone: reported below
            while True:
                if conn.poll(POLL_SECONDS):
                    try:
                        msg = conn.recv()
                    except EOFError:
                        msg = None
                    break
                if not proc.is_alive() and not conn.poll():
                    msg = None
                    break
                yield Progress(step.phase, step.done, step.total, step.message,
                               {**(step.data or {}), "elapsed": time.perf_counter() - t0, "pid": proc.pid})
            self.answered = msg is not None
            if msg is None:
                raise FactorProcessError(f"the factorization's process ended unexpectedly (exit code "
                                         f"{proc.exitcode}); it may have run out of memory")
            if msg[0] == "error":
                _, exc, tb, summary = msg
                # the user's errors and running out of memory read as they do in process; anything
                # else is this module's internal error
                if exc is None or not (is_user_error(exc) or isinstance(exc, MemoryError)):
                    exc = FactorProcessError(f"the factorization's process failed: {summary}")
                exc.add_note(f"in the factorization's process:\n{tb}")
                raise exc
            parts = {name: _load(self.folder, name) for name in MultiSolve.COLUMN_PARTS}
            return ShippedFactor(parts, child_seconds=float(msg[1]), ship_seconds=time.perf_counter() - t0)
        finally:
            self.close()               # on a cancel (GeneratorExit at a yield) too: the child ends now

    def close(self) -> None:
        """End the child (at once unless it has answered) and remove its folder."""
        proc, conn, folder = self.proc, self._conn, self.folder
        self.proc = self._conn = None
        try:
            if proc is not None:
                if self.answered:
                    proc.join(_JOIN_SECONDS)
                if proc.is_alive():
                    proc.kill()
                proc.join(_JOIN_SECONDS)
        finally:
            if conn is not None:
                conn.close()
            if folder is not None:
                shutil.rmtree(folder, ignore_errors=True)

    def __del__(self) -> None:      # a build dropped before its factorization: no child left behind
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit
            pass


def factorize_in_child(K: sp.spmatrix, backend: str = "auto", step: Progress | None = None) -> Work:
    """:class:`ChildFactorization`'s factorization with a child started now (no overlap with the
    assembly): a ``factorize`` hook for :meth:`Transfer.prepare`."""
    return (yield from ChildFactorization(backend)(K, backend, step))
