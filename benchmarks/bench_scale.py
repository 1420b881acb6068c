"""Scale: time and peak memory per phase on the paper's meshes subdivided to 44 k ... 2.8 M triangles.

Meshes are made in code (tests/meshes.py ``subdivide``: every triangle cut into s^2, the surface
unchanged, the original vertices keeping their indices so the 107 markers stay valid):

- ``identity``: the camel subdivided (s = 1, 2, 4, 8: 44 k, 175 k, 700 k, 2.8 M triangles) onto
  itself: the transfer's factorization and a pose;
- ``target``: horse -> camel subdivided: the correspondence onto a big target, the transfer's
  factorization with its map, a pose;
- ``source``: the camel subdivided -> horse (markers swapped): the correspondence of a big source;
- ``both``: camel subdivided by 5 -> horse subdivided by 8 (1.1 M and 1.08 M triangles), ignores
  the size list.

Sources above ``CorrespondenceParams.coarse_above`` (400 k triangles) take the decimated schedule;
``--coarse-above 0`` measures the full schedule instead (the value goes to the correspondence of
every case; a ``--base`` checkout older than the option ignores it).

Each (case, size) runs in its own process, so peak memory is per size; within a process the peak
resident set size is reset before each phase (Linux ``/proc/self/clear_refs``), so each phase's
peak is its own.  ``--base DIR`` runs the same measurements with another dtviewer checkout
(e.g. ``git worktree add /tmp/base <commit>``) in the same session, for a ratio: the two trees
alternate which one runs first (over every case, size and run: a first run's penalty, a cold page
cache or the other work's load rising, does not land on one tree), ``--runs N`` repeats each
(case, size) N times per tree, and every figure printed is the median of its runs, with a table
of the base's medians over this tree's.

The transfer factorization is also split into its sub-phases (from ``Transfer.prepare``'s progress
reports: input checks, assembly, the sparse Cholesky factorization, the source's frames, the pose
operators), printed with each sub-phase's growth between consecutive sizes next to n log n's;
``--cholesky-split`` also times CHOLMOD's analysis (ordering) and numeric factorization apart, and
counts the factor's nonzero entries (``entries_M``, millions) and the numeric factorization's
multiply-adds (``flops_G``, the sum of its columns' counts squared, billions): the work, whatever the load.

``--solver direct,iterative`` measures the transfer twice per (case, size), in the same run: with
its factorization (``direct``, the default) and with conjugate gradients preconditioned by pyamg's
root-node multigrid (``iterative``, :class:`AMGSolve`, through ``Transfer.prepare``'s
``factorize`` hook: the same matrix, operators and placement), and prints the iterative solve's
time over the direct one's, its iterations, the largest vertex distance of its poses from the
direct solve's and of its identity pose from the target (in units of the diagonal).  The
sequence's poses are the pose twisted a little more each frame (:func:`twisted`), so that a
warm start from the previous pose is close but not the answer; the iterative sequence is timed
once, one pose a batch (each warm-started from the one before).  Needs pyamg (``pip install
pyamg``); it is not a dependency of dtviewer (see the README's *Big meshes*: the iterative solve
was measured and not taken).

``--ordering current,amd,metis,nesdis`` measures the direct solve once per fill-reducing ordering
per (case, size), in the same run (alternating which goes first, as the trees): ``current`` is
the transfer as it is (its own choice of CHOLMOD's ordering), any other name is CHOLMOD's
``ordering_method`` (``amd``, ``metis``, ``nesdis``, ``colamd``, ``best``, ``default``) given to
the transfer's :class:`~dtviewer.core.linalg.Factor` through ``Transfer.prepare``'s ``factorize``
hook (the same matrix, operators and placement); with ``--cholesky-split`` the analysis and
numeric factorization timed apart, the factor's entries and multiply-adds are that ordering's.
The table then gives each ordering's times over ``current``'s and the largest vertex distance of
its poses from ``current``'s (in units of the diagonal).

``--cache cold,warm`` measures the current ordering (``current``: from
``linalg.ORDERED_FROM`` unknowns on, METIS kept in ``dtviewer.core.ordering_cache``) with the
cache empty (``cold``: a new folder for every (case, size, run), the ordering computed and kept)
and then with the folder the cold run filled (``warm``: the ordering read), each run giving
``$DTVIEWER_CACHE`` to its process; with ``--ordering current,default`` CHOLMOD's default
ordering (AMD here, what the transfer used before the cache: no cache) in the same run, the
three alternating which goes first (the cold run always before its warm one).  The table then
gives cold and warm over ``default`` (wall and CPU) for the set-up, one pose and a sequence's
pose, with the poses' largest distance from ``default``'s.  Without ``--cache`` the processes
use the user's ordering cache as dtviewer does; ``off`` in the list adds a run with the cache
turned off (``DTVIEWER_ORDERING_CACHE=off``: every ordering computed, nothing kept), the baseline
of the ratios when there is no ``default`` run.  ``--sequence-poses N``: poses in the measured
sequence (default 30).

    python benchmarks/bench_scale.py [--sizes 1,2,4,8] [--cases identity,target,source] [--base DIR]
                                     [--runs N] [--cholesky-split] [--solver direct,iterative]
                                     [--ordering current,metis] [--cache off,cold,warm]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent


def _peak_gib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 2 ** 20
    return float("nan")


def _reset_peak() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


class AMGSolve:
    """The iterative solve measured against the factorization (``--solver iterative``): conjugate
    gradients on the transfer's SPD matrix ``K`` (the free vertices' normal equations), all
    right-hand-side columns together (one product ``K X`` per iteration for every column),
    preconditioned by one V-cycle of pyamg's root-node (or smoothed-aggregation) multigrid per
    column, warm-started from the previous solve's solution when it had as many columns, else
    from ``x0`` (the target reference's free vertices: a pose near the reference starts near its
    answer).  A column stops once its last step moves no vertex by more than ``tol`` (a length:
    ``1e-7`` of the target's bounding-box diagonal for the ``1e-6`` goal; with the multigrid's
    contraction of about 0.3 per iteration the error left is about half the last step).  Stands
    in for :class:`dtviewer.core.linalg.Factor` through :meth:`Transfer.prepare`'s ``factorize``
    hook: ``solve`` and ``permutation`` (None: the pose operators stay in the vertices' order)."""

    backend = "pyamg"
    supernodal = False

    def __init__(self, K, kind: str = "rootnode") -> None:
        import pyamg
        import scipy.sparse as sp

        A = K.tocsr()
        A.sort_indices()
        make = pyamg.rootnode_solver if kind == "rootnode" else pyamg.smoothed_aggregation_solver
        self.K = A
        # the coarsest level by sparse LU (no dense BLAS: its threads spin on a loaded machine, 18 ms
        # a cycle for a 464 x 464 product), every level's matrices CSR (pyamg's block relaxation on
        # the levels it makes BSR is several times slower)
        self.ml = make(A, symmetry="symmetric", max_coarse=500, coarse_solver="splu")
        for level in self.ml.levels:
            for name in ("A", "P", "R"):
                if hasattr(level, name) and sp.issparse(getattr(level, name)):
                    setattr(level, name, getattr(level, name).tocsr())
        self._vcycle(0, np.zeros(A.shape[0]))   # (the coarse level's factor is made on first use)
        self.n = A.shape[0]
        self.x0 = None
        self.tol = 0.0
        self.last = None
        self.iterations: list[int] = []

    def permutation(self):
        return None

    def multi_solver(self, dtype=None):
        return None

    def solve(self, B):
        B = np.asarray(B, np.float64)
        vector = B.ndim == 1
        B = B.reshape(self.n, -1)
        k = B.shape[1]
        if self.last is not None and k % 3 == 0:        # every pose from the previous pose's answer
            X = np.tile(self.last[:, -3:], (1, k // 3))
        elif self.x0 is not None and k % 3 == 0:
            X = np.tile(self.x0, (1, k // 3))
        else:
            X = np.zeros_like(B)
        R = B - self.K @ X
        live = np.abs(R).max(axis=0) > 0
        Z = self._precondition(R, live)
        Pd = Z.copy()
        rz = np.einsum("ij,ij->j", R, Z)
        its = 0
        while live.any() and its < 500:
            its += 1
            Q = self.K @ Pd
            pq = np.einsum("ij,ij->j", Pd, Q)
            alpha = np.where(live & (pq > 0), rz / np.where(pq > 0, pq, 1.0), 0.0)
            step = Pd * alpha
            X += step
            R -= Q * alpha
            live &= np.abs(step).max(axis=0) > self.tol
            if not live.any():
                break
            Z = self._precondition(R, live)
            rz_new = np.einsum("ij,ij->j", R, Z)
            beta = np.where(live & (rz > 0), rz_new / np.where(rz > 0, rz, 1.0), 0.0)
            rz = rz_new
            Pd = Z + Pd * beta
        self.iterations.append(its)
        self.last = X
        return X[:, 0] if vector else X

    def _precondition(self, R, live=None):
        Z = np.zeros_like(R)
        for j in range(R.shape[1]):
            if live is None or live[j]:
                Z[:, j] = self._vcycle(0, np.ascontiguousarray(R[:, j]))
        return Z

    def _vcycle(self, lvl: int, b):
        """One V-cycle from zero for ``A_lvl x = b`` (pyamg's, without the residual norms its
        ``aspreconditioner`` computes each call: BLAS dot products whose threads spin on a loaded
        machine, 18 ms each at 87 k unknowns)."""
        levels = self.ml.levels
        L = levels[lvl]
        x = np.zeros_like(b)
        L.presmoother(L.A, x, b)
        coarse_b = L.R @ (b - L.A @ x)
        if lvl == len(levels) - 2:
            coarse_x = self.ml.coarse_solver(levels[-1].A, coarse_b)
        else:
            coarse_x = self._vcycle(lvl + 1, coarse_b)
        x += L.P @ coarse_x
        L.postsmoother(L.A, x, b)
        return x


def amg_factorize(kind: str = "rootnode"):
    """A ``factorize`` hook for :meth:`Transfer.prepare` that builds :class:`AMGSolve`."""
    def factorize(K, backend, step):
        if False:                       # (a generator without items: the set-up's own step 2 stands)
            yield step
        return AMGSolve(K, kind)
    return factorize


def ordered_factorize(ordering: str):
    """A ``factorize`` hook for :meth:`Transfer.prepare` that factorizes as the transfer does
    (:class:`dtviewer.core.linalg.Factor`) with CHOLMOD's fill-reducing ordering ``ordering``."""
    def factorize(K, backend, step):
        from dtviewer.core.linalg import Factor

        if False:                       # (a generator without items: the set-up's own step 2 stands)
            yield step
        return Factor(K, backend, ordering=ordering)
    return factorize


def child(case: str, s: int, coarse_above: int | None = None, cholesky_split: bool = False,
          solver: str = "direct", outputs: str | None = None, ordering: str = "current") -> dict:
    sys.path.insert(0, str(HERE))
    from _util import shared_file
    from meshes import subdivide

    import numpy as np
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import Mesh, load_mesh
    from dtviewer.core.progress import Progress
    from dtviewer.core.transfer import Transfer

    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"), horse.n_vertices, camel.n_vertices)
    phases: dict[str, dict] = {}
    t_start = time.perf_counter()
    load_start = os.getloadavg()[0]

    def measure(name, fn):
        _reset_peak()
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        phases[name] = {"seconds": time.perf_counter() - t0, "peak_gib": _peak_gib(),
                        "cpu_seconds": time.process_time() - c0}
        phases[name]["start"] = (t0, c0)
        return out

    stamps: list[tuple[float, float, int]] = []   # (time, CPU time, step) of each report of the last drain

    def drain(gen):
        longest, last = 0.0, time.perf_counter()
        stamps.clear()
        while True:
            try:
                item = next(gen)
            except StopIteration as stop:
                stamps.append((time.perf_counter(), time.process_time(), -1))
                return stop.value, longest
            assert isinstance(item, Progress)
            now = time.perf_counter()
            stamps.append((now, time.process_time(), item.done))
            longest, last = max(longest, now - last), now
            # how far a run got, should it be stopped: one line per progress report on stderr
            print(f"[{now - t_start:8.1f} s, peak {_peak_gib():.2f} GiB] {item.phase} {item.done}/{item.total} "
                  f"{item.message}", file=sys.stderr, flush=True)

    def mesh(base, k):
        return base if k == 1 else Mesh(*subdivide(base.vertices, base.faces, k))

    from dtviewer.core.correspondence import correspond_iter
    from dtviewer.core.markers import Markers

    hook = {}
    if solver == "iterative":
        hook = {"factorize": amg_factorize()}
    elif ordering != "current":
        hook = {"factorize": ordered_factorize(ordering)}
    if case == "identity":
        src = tgt = mesh(camel, s)
        T, gap = measure("factorize", lambda: drain(Transfer.prepare(tgt, None, source=src, **hook)))
    else:
        if case == "target":
            src, tgt, mk = horse, mesh(camel, s), markers
        elif case == "source":
            src, tgt = mesh(camel, s), horse
            mk = Markers(markers.pairs[:, ::-1].copy())
        else:                                  # both: ~1 M triangles on each side
            src, tgt = mesh(camel, 5), mesh(horse, 8)
            mk = Markers(markers.pairs[:, ::-1].copy())
        from dtviewer.core.correspondence import CorrespondenceParams

        names = {f for f in CorrespondenceParams.__dataclass_fields__}
        params = CorrespondenceParams(**({"coarse_above": coarse_above}
                                         if coarse_above is not None and "coarse_above" in names else {}))
        from dtviewer.core import ordering_cache

        def kept_orderings() -> int:        # the ordering cache's files (0 with it off)
            where = ordering_cache.folder()
            return len(list(where.glob("*.npz"))) if where is not None and where.is_dir() else 0

        kept_before = kept_orderings()
        corr, gap_c = measure("correspond", lambda: drain(correspond_iter(src, tgt, mk, params)))
        phases["correspond"]["kept_orderings"] = [kept_before, kept_orderings()]
        phases["correspond"]["factor_seconds"] = corr.report["factor_seconds"]
        phases["correspond"]["schedule"] = corr.report.get("schedule", "full")
        phases["correspond"]["longest_silence"] = gap_c
        T, gap = measure("factorize", lambda: drain(Transfer.prepare(tgt, corr.pairs, source=src, **hook)))
    phases["factorize"]["longest_silence"] = gap
    from dtviewer.core.meshio import bbox_diagonal

    diagonal = bbox_diagonal(tgt.vertices)
    amg = T._factor if isinstance(T._factor, AMGSolve) else None
    if amg is not None:
        # the iterative solve's start (the reference's free vertices, in the solve's frame) and its
        # stopping step (1e-7 of the diagonal: an error within 1e-6 of it)
        amg.x0 = np.ascontiguousarray(T._mesh.vertices[T._layout.free])
        amg.tol = ITERATIVE_STEP * diagonal
        T.BATCH = 1         # one pose a batch: each warm-starts from the pose before it
        phases["factorize"]["levels"] = len(amg.ml.levels)
        phases["factorize"]["operator_complexity"] = float(amg.ml.operator_complexity())
    if amg is not None:
        amg.last = None
    identity = np.abs(T.pose(src.vertices) - tgt.vertices).max() / diagonal if case == "identity" else None
    phases["factorize"]["parts"] = factorize_parts(phases["factorize"].pop("start"), stamps, T)
    phases.get("correspond", {}).pop("start", None)
    rng = np.random.default_rng(0)
    P = src.vertices + 0.01 * rng.standard_normal(src.vertices.shape) * np.ptp(src.vertices, axis=0)
    if amg is not None:
        amg.last = None
    first = T.pose(P)
    times, cpu = [], []
    _reset_peak()
    for _ in range(3):
        if amg is not None:                     # (one pose on its own: no warm start)
            amg.last, amg.iterations = None, []
        t0, c0 = time.perf_counter(), time.process_time()
        T.pose(P)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    phases["pose"] = {"seconds": sorted(times)[1], "peak_gib": _peak_gib(), "cpu_seconds": sorted(cpu)[1]}
    if amg is not None:
        phases["pose"]["iterations"] = amg.iterations[-1]
    # per pose in a sequence (what `dtviewer transfer` runs): SEQUENCE_POSES poses at every size (the
    # batches are the transfer's own: fewer poses a batch on big meshes, see Transfer.batch_size),
    # the second run timed (the first one's buffers are fresh memory, and it builds the multi-column
    # solve where the sequence takes it); then the same with the factor's own solve for every batch,
    # so that both sizes of a growth are the same solve
    if hasattr(T, "batch_size"):
        count = int(os.environ.get("BENCH_SCALE_SEQUENCE_POSES", SEQUENCE_POSES))
        Ps = twisted(P, count)
        got = {}

        def per_pose():
            # (the iterative solve once: its time is the iterations', seconds a pose on big meshes)
            for _ in range(1 if amg is not None else 2):
                if amg is not None:             # (each run starts cold; its poses warm-start)
                    amg.last, amg.iterations = None, []
                t0, c0 = time.perf_counter(), time.process_time()
                got["out"], _ = drain(T.sequence(Ps))
            return (time.perf_counter() - t0) / count, (time.process_time() - c0) / count

        batches = T.sequence_batches(count) if hasattr(T, "sequence_batches") else []
        seconds, cpu_seconds = per_pose()
        phases["sequence_pose"] = {"seconds": seconds, "poses": count, "cpu_seconds": cpu_seconds,
                                   "batch": max((b - a for a, b, _ in batches), default=T.batch_size()),
                                   "multi": any(m for *_, m in batches)}
        if amg is not None:
            phases["sequence_pose"]["iterations"] = list(amg.iterations)
        if outputs:                             # for the solvers' comparison (main process)
            np.savez(outputs, pose=first, sequence=got["out"][[i for i in COMPARED if i < count] or [0]],
                     diagonal=diagonal)
        got.clear()
        if amg is None:
            T.MULTI_MIN = 1 << 30                       # (an instance attribute: this object only)
            seconds, cpu_seconds = per_pose()
            phases["sequence_factor_pose"] = {"seconds": seconds, "poses": count, "cpu_seconds": cpu_seconds}
    if cholesky_split and T.backend == "cholmod":
        phases["factorize"]["parts"].update(cholesky_parts(T))
    f = T._factor
    phases["factorize"]["ordering"] = {"method": getattr(f, "_ordering", None),
                                       "source": getattr(f, "ordering_source", None),
                                       "supernodal": bool(getattr(f, "supernodal", False))}
    return {"case": case, "s": s, "source_triangles": src.n_faces, "target_triangles": tgt.n_faces,
            "backend": T.backend, "solver": solver, "ordering": ordering, "identity_error": identity,
            "phases": phases,
            "load": [load_start, os.getloadavg()[0]]}


#: the iterative solve stops a column once its last step moves no vertex more than this times the
#: target's bounding-box diagonal (see :class:`AMGSolve`)
ITERATIVE_STEP = 1e-7
#: the sequence's poses compared between the solvers
COMPARED = (0, 14, 29)


def twisted(P: np.ndarray, count: int) -> np.ndarray:
    """``count`` poses ``(count, n, 3)`` of a sequence starting at ``P``: ``P`` twisted about its
    long axis by up to 0.3 radians along it, 0.01 radians more per pose (consecutive frames close,
    as an animation's; all different, so a warm start from the previous pose is not its answer)."""
    axis = int(np.argmax(np.ptp(P, axis=0)))
    a, b = [i for i in range(3) if i != axis]
    c = P.mean(axis=0)
    t = (P[:, axis] - P[:, axis].min()) / max(float(np.ptp(P[:, axis])), 1e-300)
    out = np.repeat(P[None], count, axis=0)
    for i in range(count):
        ang = 0.01 * i * t
        ca, sa = np.cos(ang), np.sin(ang)
        u, v = P[:, a] - c[a], P[:, b] - c[b]
        out[i, :, a] = c[a] + ca * u - sa * v
        out[i, :, b] = c[b] + sa * u + ca * v
    return out


#: the transfer factorization's sub-phases, between its progress reports (steps 1-5 of
#: ``Transfer.prepare``): what ends each one
PARTS = {1: "checks", 2: "assembly", 3: "cholesky", 4: "source", -1: "pose_operators"}


def factorize_parts(start: tuple[float, float], stamps: list[tuple[float, float, int]], T) -> dict:
    """Seconds (wall, and CPU as ``cpu_<name>``) of each sub-phase of ``Transfer.prepare`` from its
    progress reports, ``start`` the (wall, CPU) clocks when it began: the input checks (weld,
    degenerate triangles), the assembly (blocks, their scatter into K, the layout, K's slices), the
    sparse Cholesky factorization (analysis and numeric), the source's frames and weld, the pose
    operators."""
    out, last = {}, start
    for when, cpu, step in stamps:
        if step in PARTS:
            out[PARTS[step]] = when - last[0]
            out["cpu_" + PARTS[step]] = cpu - last[1]
            last = (when, cpu)
    out["factorization_seconds"] = getattr(T, "factorization_seconds", float("nan"))
    return out


def cholesky_parts(T) -> dict:
    """CHOLMOD's analysis (the fill-reducing ordering) and numeric factorization of the transfer's
    matrix timed apart (once more, after the other measurements), and the factor's entries."""
    import scipy.sparse as sp
    from sksparse.cholmod import analyze

    f = T._factor
    L = sp.tril(T._K_ff, format="csc")
    mode = "supernodal" if getattr(f, "supernodal", False) else "simplicial"
    ordering = getattr(f, "_ordering", "default")      # (the factor's own: its entries are measured)
    t0, c0 = time.perf_counter(), time.process_time()
    if getattr(f, "_perm", None) is not None:
        # a kept ordering: the matrix permuted by it and CHOLMOD's analysis in that natural order
        # (the analysis of a warm set-up; a cold one computes the ordering as well)
        from dtviewer.core.linalg import permuted_lower

        L, _ = permuted_lower(L, f.permutation())
        a = analyze(L, mode=mode, ordering_method="natural")
    else:
        a = analyze(L, mode=mode, ordering_method=ordering)
    t1, c1 = time.perf_counter(), time.process_time()
    a.cholesky_inplace(L)
    t2, c2 = time.perf_counter(), time.process_time()
    # the work, apart from the machine's load: the factor's nonzero entries (a supernodal factor's
    # padding left out) and the numeric factorization's multiply-adds, the sum over the factor's
    # columns of their count squared
    import numpy as np

    F = a.L().tocsc()
    del a
    counts = np.add.reduceat((F.data != 0).astype(np.float64), F.indptr[:-1]) if F.nnz else np.zeros(0)
    entries, flops = float(counts.sum()) / 1e6, float(np.dot(counts, counts)) / 1e9
    return {"analysis": t1 - t0, "numeric": t2 - t1, "cpu_analysis": c1 - c0, "cpu_numeric": c2 - c1,
            "mode": mode, "entries_M": entries, "cpu_entries_M": entries, "flops_G": flops, "cpu_flops_G": flops}


#: poses in the measured sequence, the same at every size
SEQUENCE_POSES = 30


def run_child(case: str, s: int, root: Path, coarse_above: int | None = None, cholesky_split: bool = False,
              solver: str = "direct", outputs: Path | None = None, ordering: str = "current",
              cache: Path | None = None, sequence_poses: int | None = None, cache_off: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    if sequence_poses is not None:
        env["BENCH_SCALE_SEQUENCE_POSES"] = str(sequence_poses)
    if cache is not None:                   # (--cache: this run's ordering cache)
        env["DTVIEWER_CACHE"] = str(cache)
        env.pop("DTVIEWER_ORDERING_CACHE", None)
        if cache_off:                       # (--cache off: the cache turned off)
            env["DTVIEWER_ORDERING_CACHE"] = "off"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, str(s), "--solver", solver]
    if ordering != "current":
        cmd += ["--ordering", ordering]
    if outputs is not None:
        cmd += ["--outputs", str(outputs)]
    if coarse_above is not None:
        cmd += ["--coarse-above", str(coarse_above)]
    if cholesky_split:
        cmd += ["--cholesky-split"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"case": case, "s": s, "error": tail, "seconds": time.perf_counter() - t0}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def row(r: dict) -> str:
    if "error" in r:
        return f"| {r['case']} | s={r['s']} | failed: {r['error'][:120]} |"
    ph = r["phases"]

    def cell(name):
        p = ph.get(name)
        return "—" if p is None else f"{p['seconds']:.2f} s, {p['peak_gib']:.2f} GiB"

    seq = ph.get("sequence_pose")
    if seq is not None:
        how = f"batches of {seq['batch']}, {'multi-column' if seq['multi'] else 'factor'}'s solve" if "batch" in seq else ""
        seq = f"{1000 * seq['seconds']:.0f} ms ({seq['poses']} poses{'; ' + how if how else ''})"
        own = ph.get("sequence_factor_pose")
        if own is not None:
            seq += f"; factor's solve only {1000 * own['seconds']:.0f} ms"
    else:
        seq = "—"
    load = "—" if "load" not in r else f"{r['load'][0]:.1f} → {r['load'][1]:.1f}"
    return (f"| {r['case']} | {r['source_triangles']:,} → {r['target_triangles']:,} | {cell('correspond')} "
            f"| {cell('factorize')} | {1000 * ph['pose']['seconds']:.0f} ms | {seq} | {load} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,2,4,8", help="subdivision levels s (s^2 x the triangles)")
    ap.add_argument("--cases", default="identity,target,source")
    ap.add_argument("--base", help="another dtviewer checkout to measure the same way")
    ap.add_argument("--json", type=Path, help="append every result as a JSON line to this file")
    ap.add_argument("--coarse-above", type=int, help="CorrespondenceParams.coarse_above (0: the full schedule)")
    ap.add_argument("--cholesky-split", action="store_true",
                    help="also time CHOLMOD's analysis and numeric factorization apart (one more factorization)")
    ap.add_argument("--runs", type=int, default=1,
                    help="runs per (case, size) and tree; the trees alternate which runs first, medians reported")
    ap.add_argument("--solver", default="direct",
                    help="direct (the factorization), iterative (multigrid-preconditioned conjugate gradients, "
                         "pyamg), or direct,iterative: both in the same run, compared")
    ap.add_argument("--ordering", default="current",
                    help="CHOLMOD orderings of the direct solve, compared in the same run: current (the transfer's "
                         "own choice), amd, metis, nesdis, colamd, best, default; e.g. current,metis")
    ap.add_argument("--cache", default="",
                    help="cold,warm: the current ordering with an empty ordering cache and then with the one "
                         "the cold run filled, in the same run (with --ordering current,default: and CHOLMOD's "
                         "default ordering, uncached)")
    ap.add_argument("--sequence-poses", type=int, default=None,
                    help=f"poses in the measured sequence (default {SEQUENCE_POSES})")
    ap.add_argument("--outputs", help=argparse.SUPPRESS)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child[0], int(args.child[1]), args.coarse_above, args.cholesky_split,
                               args.solver, args.outputs, args.ordering)))
        return
    solvers = args.solver.split(",")
    if any(x not in ("direct", "iterative") for x in solvers):
        raise SystemExit(f"--solver: direct, iterative or both, got {args.solver!r}")
    if "iterative" in solvers:
        try:
            import pyamg  # noqa: F401
        except ImportError:
            raise SystemExit("--solver iterative needs pyamg, which dtviewer does not depend on: pip install pyamg") from None
    orderings = args.ordering.split(",")
    known = ("current", "natural", "amd", "metis", "nesdis", "colamd", "best", "default")
    if any(x not in known for x in orderings):
        raise SystemExit(f"--ordering: a list of {', '.join(known)}; got {args.ordering!r}")
    if orderings != ["current"] and "iterative" in solvers:
        raise SystemExit("--ordering is the direct solve's: measure it without --solver iterative")
    sizes = [int(x) for x in args.sizes.split(",")]
    cases = args.cases.split(",")
    roots = {"dtviewer": ROOT} | ({"base": Path(args.base).resolve()} if args.base else {})
    sys.path.insert(0, str(HERE))
    from _util import machine_load

    print("one process per (case, size), run one at a time; machine shared with other work;", machine_load())
    print("| case | triangles (source → target) | correspond | factorize | per pose | per pose in a sequence "
          "| load average (1 min) at its start → end |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    rows: list[dict] = []
    # the versions measured: each tree with each solver or ordering ("dtviewer", "base", "dtviewer
    # iterative", "dtviewer metis", ...)
    states = [x for x in args.cache.split(",") if x]
    if any(x not in ("cold", "warm", "off") for x in states):
        raise SystemExit(f"--cache: a list of cold, warm, off, got {args.cache!r}")
    versions = {}
    for name, root in roots.items():
        for solver in solvers:
            for ordering in orderings:
                if states and solver == "direct" and ordering == "current":
                    for state in states:
                        versions[f"{name} {state}"] = (root, solver, ordering, state)
                    continue
                label = (name if solver == "direct" and ordering == "current"
                         else f"{name} {solver if solver != 'direct' else ordering}")
                versions[label] = (root, solver, ordering, None)
    compared = len(solvers) > 1 or len(orderings) > 1 or bool(states)
    names = list(versions)
    turn = 0            # which version runs first: alternates over every (case, size, run)
    import tempfile

    scratch = Path(tempfile.mkdtemp(prefix="bench_scale_"))
    for case in cases:
        for s in ([5] if case == "both" else sizes):
            runs: dict[str, list[dict]] = {name: [] for name in names}
            for _ in range(args.runs):
                order = names if turn % 2 == 0 else names[::-1]
                turn += 1
                # each tree's cold run before its warm one (which reads what the cold one kept)
                for tree in roots:
                    cold, warm = f"{tree} cold", f"{tree} warm"
                    if cold in order and warm in order and order.index(warm) < order.index(cold):
                        i, j = order.index(warm), order.index(cold)
                        order = list(order)
                        order[i], order[j] = order[j], order[i]
                caches = {tree: scratch / f"cache-{tree}-{turn}" for tree in roots}
                for name in order:
                    root, solver, ordering, state = versions[name]
                    out = scratch / f"{name.replace(' ', '-')}.npz" if compared else None
                    cache = caches[name.split(" ", 1)[0]] if state else None
                    r = run_child(case, s, root, args.coarse_above, args.cholesky_split, solver, out, ordering,
                                  cache, args.sequence_poses, state == "off")
                    r["version"] = name
                    r["first"] = name == order[0]
                    if out is not None and out.exists():
                        r["outputs"] = str(out)
                    if args.json:
                        with open(args.json, "a") as fh:
                            fh.write(json.dumps(r) + "\n")
                    runs[name].append(r)
            merged = {name: median_result(runs[name]) for name in names}
            compare_solvers(merged)
            for name in names:
                r = merged[name]
                rows.append(r)
                many = len(names) > 1 or args.runs > 1
                label = f"{case} ({name}{'' if args.runs == 1 else f', median of {args.runs}'})" if many else case
                print(row(r).replace(f"| {case} |", f"| {label} |"), flush=True)
            for f in scratch.glob("*.npz"):
                f.unlink()
            import shutil

            for d in scratch.glob("cache-*"):
                shutil.rmtree(d, ignore_errors=True)
    scratch.rmdir()
    print(machine_load())
    if len(names) > 1:
        print()
        print(ratio_table(rows))
    if len(solvers) > 1:
        print()
        print(iterative_table(rows))
    if len(orderings) > 1 and not states:
        print()
        print("ordering (times wall / CPU, ratios CPU over current's; entries and peak: ratios of the values)")
        print(ordering_table(rows))
    if states:
        print()
        print(cache_table(rows))
    print()
    print(parts_table(rows, len(names) > 1))
    growth = growth_table(rows)
    if growth:
        print()
        print(growth)


def median_result(results: list[dict]) -> dict:
    """One result of several runs of one (case, size, tree): every number the median over the runs
    (nested dictionaries too; other values the first run's), ``runs`` their count.  A run that
    failed makes the result that failure."""
    import statistics

    failed = [r for r in results if "error" in r]
    if failed:
        return failed[0]

    def merge(values: list):
        first = values[0]
        if isinstance(first, dict):
            return {k: merge([v[k] for v in values if k in v]) for k in first}
        if isinstance(first, (int, float)) and not isinstance(first, bool) and len(values) == len(results):
            # counts (triangles, poses) stay integers
            return statistics.median_low(values) if all(isinstance(v, int) for v in values) else statistics.median(values)
        return first

    out = merge(results)
    out["runs"] = len(results)
    return out


def ratio_table(rows: list[dict]) -> str:
    """Per (case, size) and version other than this tree's direct solve ("dtviewer"): that
    version's median time over this tree's direct one, per measured phase (wall / CPU; above 1:
    slower than "dtviewer")."""
    by = {}
    for r in rows:
        if "error" not in r:
            by.setdefault((r["case"], r["s"]), {})[r["version"]] = r
    cols = ("correspond", "factorize", "pose", "sequence_pose")
    lines = ["| ratio version / dtviewer (wall / CPU) | target triangles | " + " | ".join(cols) + " |",
             "| --- | --- |" + " --- |" * len(cols)]
    for (case, s), v in by.items():
        if "dtviewer" not in v:
            continue
        a = v["dtviewer"]["phases"]
        for name, other in v.items():
            if name == "dtviewer":
                continue
            b = other["phases"]

            def ratio(phase, key):
                x, y = a.get(phase, {}).get(key), b.get(phase, {}).get(key)
                return f"{y / x:.2f}x" if x and y else "—"

            lines.append(f"| {case} ({name}) | {v['dtviewer']['target_triangles']:,} | "
                         + " | ".join(f"{ratio(c, 'seconds')} / {ratio(c, 'cpu_seconds')}" for c in cols) + " |")
    return "\n".join(lines)


def compare_solvers(merged: dict[str, dict]) -> None:
    """For each iterative version or other ordering, the largest vertex distance (over the
    vertices, in units of the target's bounding-box diagonal) of its pose and its sequence's
    compared poses from the same tree's direct solve as it is: ``vs_direct`` in its result."""
    for name, r in merged.items():
        tree = name.split(" ", 1)[0]
        direct = (merged.get(tree) or merged.get(f"{tree} default")) if " " in name else None
        if direct is r:
            continue
        if direct is None or "outputs" not in r or "outputs" not in direct:
            continue
        a, b = np.load(r["outputs"], allow_pickle=False), np.load(direct["outputs"], allow_pickle=False)
        d = float(b["diagonal"])
        r["vs_direct"] = {"pose": float(np.abs(a["pose"] - b["pose"]).max() / d),
                          "sequence": float(np.abs(a["sequence"] - b["sequence"]).max() / d)}


def ordering_table(rows: list[dict]) -> str:
    """Per (case, size) and ordering: CHOLMOD's analysis and numeric factorization (wall and CPU
    seconds; with ``--cholesky-split``), the factor's entries, the whole transfer factorization and
    its peak, one pose and a sequence's pose (as run, and with the factor's own solve), each also
    over the transfer's current ordering in the same run, and the poses' largest distance from it."""
    by = {}
    for r in rows:
        if "error" not in r and r.get("solver", "direct") == "direct":
            by.setdefault((r["case"], r["s"], r["version"].split(" ", 1)[0]), []).append(r)
    cols = ("analysis", "numeric", "entries_M", "factorize", "peak", "pose", "sequence_pose", "sequence_factor_pose")
    lines = ["| case | target triangles | ordering | " + " | ".join(cols)
             + " | largest distance from current / diagonal: pose; sequence |",
             "| --- | --- | --- |" + " --- |" * (len(cols) + 1)]

    def figures(r):
        p, c = _parts(r), _parts(r, cpu=True)
        out = {k: (p[k], c[k]) for k in cols if k in p}
        out["peak"] = (r["phases"]["factorize"]["peak_gib"],) * 2
        return out

    for (case, s, tree), rs in by.items():
        base = next((r for r in rs if r.get("ordering", "current") == "current"), None)
        b = figures(base) if base is not None else None
        for r in rs:
            f = figures(r)
            cells = []
            for k in cols:
                w, c = f[k]
                unit = {"entries_M": "M", "peak": " GiB"}.get(k)
                if unit:
                    cell = f"{w:.2f}{unit}"
                else:
                    scale = 1000 if k.startswith(("pose", "sequence")) else 1
                    cell = f"{scale * w:.{0 if scale > 1 else 2}f} / {scale * c:.{0 if scale > 1 else 2}f}"
                    cell += " ms" if scale > 1 else " s"
                if b is not None and r is not base and b[k][1] == b[k][1] and b[k][1] > 0:
                    cell += f" ({c / b[k][1]:.2f}x)" if not unit else f" ({w / b[k][0]:.2f}x)"
                cells.append(cell)
            vs = r.get("vs_direct")
            dist = "—" if vs is None else f"{vs['pose']:.1e}; {vs['sequence']:.1e}"
            lines.append(f"| {case} | {r['target_triangles']:,} | {tree} {r.get('ordering', 'current')} | "
                         + " | ".join(cells) + f" | {dist} |")
    return "\n".join(lines)


def cache_table(rows: list[dict]) -> str:
    """Per (case, size): the set-up (the whole transfer factorization), its sparse Cholesky part,
    one pose and a sequence's pose of the cold and warm cache runs and of CHOLMOD's default
    ordering (``<tree> default``), wall / CPU (medians), and cold and warm over default (CPU; wall
    in brackets), the peak, the ordering used, the poses' largest distance from default's.  With
    ``--cache off`` (the cache turned off) and without a default run, the ratios are over the off
    run's; a correspondence (the source and target cases) adds its column, and its factorizations'
    wall seconds (``factor``) beside it."""
    by = {}
    for r in rows:
        if "error" not in r:
            by.setdefault((r["case"], r["s"], r["version"].split(" ", 1)[0]), {})[r["version"].split(" ", 1)[-1]] = r
    cols = ("factorize", "cholesky", "pose", "sequence_pose")
    if any("correspond" in r.get("phases", {}) for r in rows if "error" not in r):
        cols = ("correspond",) + cols
    lines = ["| case | target triangles | run | ordering | " + " | ".join(cols)
             + " | peak | largest distance from default's / diagonal: pose; sequence | load |",
             "| --- | --- | --- | --- |" + " --- |" * len(cols) + " --- | --- | --- |"]
    for (case, s, tree), v in by.items():
        base = v.get("default", v.get("off"))
        for state in ("default", "off", "cold", "warm"):
            r = v.get(state)
            if r is None:
                continue
            p, c = _parts(r), _parts(r, cpu=True)
            cells = []
            for k in cols:
                scale, unit = (1000, "ms") if k.startswith(("pose", "sequence")) else (1, "s")
                cell = f"{scale * p[k]:.{0 if scale > 1 else 2}f} / {scale * c[k]:.{0 if scale > 1 else 2}f} {unit}"
                if base is not None and r is not base:
                    bp, bc = _parts(base), _parts(base, cpu=True)
                    if bc[k] > 0 and bp[k] > 0:
                        cell += f" (**{c[k] / bc[k]:.2f}x** CPU, {p[k] / bp[k]:.2f}x wall)"
                if k == "correspond":
                    rc = r["phases"]["correspond"]
                    kept = rc.get("kept_orderings")
                    cell += f"; factor {rc.get('factor_seconds', float('nan')):.2f} s" + (
                        f"; orderings kept {kept[0]} → {kept[1]}" if kept else "")
                cells.append(cell)
            o = r["phases"]["factorize"].get("ordering", {})
            how = f"{o.get('method')}{' ' + o['source'] if o.get('source') else ''}, " \
                  f"{'supernodal' if o.get('supernodal') else 'simplicial'}"
            vs = r.get("vs_direct")
            dist = "—" if vs is None else f"{vs['pose']:.1e}; {vs['sequence']:.1e}"
            load = "—" if "load" not in r else f"{r['load'][0]:.1f} → {r['load'][1]:.1f}"
            lines.append(f"| {case} | {r['target_triangles']:,} | {state} | {how} | " + " | ".join(cells)
                         + f" | {r['phases']['factorize']['peak_gib']:.2f} GiB | {dist} | {load} |")
    return "\n".join(lines)


def iterative_table(rows: list[dict]) -> str:
    """The iterative solve's figures per (case, size): its multigrid, iterations, and distance
    from the direct solve."""
    lines = ["| case | target triangles | levels (operator complexity) | iterations: one pose; the sequence's first pose, "
             "then the others (warm-started) | largest vertex distance from the direct solve / diagonal: pose; sequence "
             "| identity pose's distance from the target / diagonal |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if "error" in r or r.get("solver") != "iterative":
            continue
        ph = r["phases"]
        f = ph["factorize"]
        vs = r.get("vs_direct", {})
        its = ph.get("sequence_pose", {}).get("iterations", [])
        seq = f"{its[0]}, then {min(its[1:])}–{max(its[1:])}" if len(its) > 1 else str(its)
        ident = r.get("identity_error")
        lines.append(f"| {r['case']} ({r['version']}) | {r['target_triangles']:,} | {f.get('levels')} "
                     f"({f.get('operator_complexity', float('nan')):.2f}) | {ph['pose'].get('iterations')}; "
                     f"{seq} | {vs.get('pose', float('nan')):.1e}; {vs.get('sequence', float('nan')):.1e} | "
                     f"{'—' if ident is None else f'{ident:.1e}'} |")
    return "\n".join(lines)


def _parts(r: dict, cpu: bool = False) -> dict:
    """The sub-phases' wall seconds (``cpu``: CPU seconds, the process's threads summed) of a result."""
    ph = r.get("phases", {})
    parts = ph.get("factorize", {}).get("parts", {})
    key = "cpu_seconds" if cpu else "seconds"
    out = {c: parts.get(("cpu_" if cpu else "") + c, float("nan")) for c in COLUMNS}
    out["factorize"] = ph.get("factorize", {}).get(key, float("nan"))
    for name in ("pose", "sequence_pose", "sequence_factor_pose", "correspond"):
        out[name] = ph.get(name, {}).get(key, float("nan"))
    return out


#: the columns of the sub-phase and growth tables
COLUMNS = ("factorize", "checks", "assembly", "cholesky", "analysis", "numeric", "entries_M", "flops_G", "source",
           "pose_operators",
           "pose", "sequence_pose", "sequence_factor_pose")


def parts_table(rows: list[dict], with_version: bool) -> str:
    """The transfer factorization's sub-phases per (case, size, version): wall seconds / CPU seconds
    (on a loaded machine the CPU time is the steadier measure of the work)."""
    lines = ["| case | target triangles | " + " | ".join(COLUMNS) + " |",
             "| --- | --- |" + " --- |" * len(COLUMNS)]
    for r in rows:
        if "error" in r:
            continue
        p, c = _parts(r), _parts(r, cpu=True)
        name = f"{r['case']} ({r['version']})" if with_version else r["case"]
        lines.append(f"| {name} | {r['target_triangles']:,} | "
                     + " | ".join(f"{p[k]:.3f} / {c[k]:.3f}" for k in COLUMNS) + " |")
    return "\n".join(lines)


def growth_table(rows: list[dict]) -> str:
    """Per (case, version), each sub-phase's growth between consecutive sizes, next to n log n's."""
    import math

    lines = []
    by = {}
    for r in rows:
        if "error" not in r:
            by.setdefault((r["case"], r.get("version", "dtviewer")), []).append(r)
    for (case, version), rs in by.items():
        rs.sort(key=lambda r: r["target_triangles"])
        for a, b in zip(rs, rs[1:]):
            na, nb = a["target_triangles"], b["target_triangles"]
            nlogn = nb * math.log(nb) / (na * math.log(na))
            pa, pb, ca, cb = _parts(a), _parts(b), _parts(a, True), _parts(b, True)

            def ratio(x, y):
                return f"{y / x:.2f}x" if x > 0 and y == y else "—"

            cells = " | ".join(f"{ratio(pa[c], pb[c])} / {ratio(ca[c], cb[c])}" for c in COLUMNS)
            lines.append(f"| {case} ({version}) | {na:,} → {nb:,} (n log n {nlogn:.2f}x) | {cells} |")
    if not lines:
        return ""
    return "\n".join(["| growth (wall / CPU) | sizes | " + " | ".join(COLUMNS) + " |", "| --- | --- |" + " --- |" * len(COLUMNS)]
                     + lines)


if __name__ == "__main__":
    main()
