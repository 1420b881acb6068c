"""Deformation transfer speed on the camel (43,814 triangles), identity map.

20 smooth synthetic poses of camel-reference.obj (a bend plus a twist along
its length) are transferred onto the camel.  dtviewer (vertex-only system
after the exact elimination of the fourth vertices, CHOLMOD via cholespy,
source gradients folded into precomputed sparse operators) is compared, in
the same run, with a straightforward baseline: the full vertices + fourth
vertices system factorized once with SciPy's ``splu`` (default options),
then per pose the gradients, ``A^T C`` and one back-substitution.

    python benchmarks/bench_transfer.py [--runs 5]

``--sequence`` times horse -> camel (the paper's correspondence, 107 markers) in a sequence: the ten
horse poses repeated to 64, solved one ``pose()`` at a time (the per-pose baseline: CHOLMOD's
solve, three columns) and by ``sequence()`` (batches of 32, one multi-column back-substitution
reading the factor once per batch; float64, and the float32-factor path), alternating in every
run; medians, ratios, poses per second, and the differences from the per-pose results in units of
the camel's bounding-box diagonal.

``--end-to-end [--base DIR]`` times the whole ``dtviewer transfer`` command as a user runs it: a
48-frame horse sequence (the ten horse poses repeated, one OBJ file per frame) onto the camel from
a saved correspondence, writing 48 OBJ files, each run in a fresh process.  ``--base DIR`` is a
checkout of another version of dtviewer (e.g. ``git worktree add /tmp/base <commit>``) run the same
way in the same session, alternating with this one, and the outputs are compared (the same to
float32 rounding when the solver backends differ).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.sparse.linalg as spla

from _util import machine, shared_file, timed
from dtviewer.core.meshio import load_mesh
from dtviewer.core.transfer import Transfer, rhs_from_gradients
from meshes import bend_twist


def camel_poses(V: np.ndarray, count: int = 20) -> np.ndarray:
    """Bend and twist the camel along z (its length), smoothly varying over the sequence."""
    Vz = V[:, [2, 1, 0]]                       # put the length on x for bend_twist
    out = []
    for a in np.linspace(0.05, 1.0, count):
        P = bend_twist(Vz, bend=0.8 * a, twist=1.2 * a)
        out.append(P[:, [2, 1, 0]])
    return np.stack(out)


class Baseline:
    """Full (n + m) normal equations, splu with default options, factorized once."""

    def __init__(self, T: Transfer) -> None:
        t0 = time.perf_counter()
        A, fixed = T.full_system()
        self.A = A
        self.AT = A.T.tocsr()
        K = (self.AT @ A).tocsc()
        keep = np.setdiff1d(np.arange(A.shape[1]), fixed)
        self.keep, self.fixed = keep, fixed
        self.x_fixed = T.target.vertices[fixed]
        self.K_kf = K[keep][:, fixed]
        self.lu = spla.splu(K[keep][:, keep].tocsc())
        self.T = T
        self.seconds = time.perf_counter() - t0

    def pose(self, P: np.ndarray) -> np.ndarray:
        T = self.T
        S = T.gradients(P)
        C = rhs_from_gradients(S, T.pairs)
        rhs = (self.AT @ C)[self.keep] - self.K_kf @ self.x_fixed
        X = np.zeros((self.A.shape[1], 3))
        X[self.fixed] = self.x_fixed
        X[self.keep] = self.lu.solve(rhs)
        return T._place(X[: T.target.n_vertices] - T._origin, T.displacement(P))   # from the solve's frame


def end_to_end(args) -> None:
    import os
    import shutil
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    work = Path(tempfile.mkdtemp(prefix="dtviewer-e2e-"))
    try:
        horse, camel = shared_file("horse-reference.obj"), shared_file("camel-reference.obj")
        poses = work / "gallop"
        poses.mkdir()
        sources = sorted(horse.parent.glob("horse-[0-9]*.obj"))
        for i in range(48):
            shutil.copyfile(sources[i % len(sources)], poses / f"gallop-{i + 1:02d}.obj")
        corr = work / "corr.npz"
        here = Path(__file__).resolve().parents[1]
        subprocess.run([sys.executable, "-m", "dtviewer", "correspond", "--source", str(horse), "--target",
                        str(camel), "--markers", str(shared_file("horse-camel.cons")), "-o", str(corr), "-q"],
                       check=True, cwd=here)
        versions = {"dtviewer": here}
        if args.base:
            versions["base"] = Path(args.base).resolve()
        times = {k: [] for k in versions}
        for run in range(args.runs):
            for name, root in versions.items():
                out = work / f"out-{name}"
                cmd = [sys.executable, "-m", "dtviewer", "transfer", "--source", str(horse), "--target", str(camel),
                       "--poses", str(poses), "--correspondence", str(corr), "-o", str(out), "--force", "-q"]
                env = dict(os.environ, PYTHONPATH=str(root))
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, cwd=root, env=env)
                times[name].append(time.perf_counter() - t0)
        print(f"48-frame horse -> camel `dtviewer transfer` from a saved correspondence, OBJ in and out; "
              f"{args.runs} runs each, alternating; {machine()}")
        for name, ts in times.items():
            print(f"  {name:10s} median {statistics.median(ts):.3f} s   runs {['%.2f' % t for t in ts]}")
        if args.base:
            a, b = statistics.median(times["dtviewer"]), statistics.median(times["base"])
            from dtviewer.core.meshio import bbox_diagonal, load_mesh

            files = sorted((work / "out-base").glob("*.obj"))
            same = sum((work / "out-dtviewer" / f.name).read_bytes() == f.read_bytes() for f in files)
            diff = max(np.abs(load_mesh(work / "out-dtviewer" / f.name).vertices - load_mesh(f).vertices).max()
                       for f in files)
            diag = bbox_diagonal(load_mesh(camel).vertices)
            print(f"  ratio base / dtviewer: {b / a:.2f}x; {same}/{len(files)} output files the same bytes, "
                  f"max coordinate difference {diff / diag:.1e} of the camel's diagonal (float32 output)")
    finally:
        shutil.rmtree(work, ignore_errors=True)


def sequence_bench(args) -> None:
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.linalg import multi_solve_available
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import bbox_diagonal
    from dtviewer.core.progress import run as run_work

    horse, camel = load_mesh(shared_file("horse-reference.obj")), load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"))
    sources = sorted(shared_file("horse-reference.obj").parent.glob("horse-[0-9]*.obj"))
    ten = np.stack([load_mesh(p).vertices for p in sources])
    poses = np.concatenate([ten] * 7)[:64]
    c = correspond(horse, camel, markers)
    T = Transfer(camel, c.pairs, source=horse, backend=args.backend or "auto")
    T.MULTI_SEQUENCE_WORK = 0           # the multi-column solve even for this short sequence (kernels loaded)
    print(f"horse -> camel ({camel.n_faces} triangles, {len(T._layout.free)} unknowns, {len(c.pairs)} pairs), "
          f"{len(poses)} poses, backend {T.backend}, multi-column solve "
          f"{'yes' if multi_solve_available() and T.multi_solver() is not None else 'NO'}; {machine()}")
    one = np.stack([T.pose(P) for P in poses])                   # warm-up (and the reference results)
    s64 = run_work(T.sequence(poses))
    s32 = run_work(T.sequence(poses, precision="float32"))
    times = {"pose() one at a time": [], "sequence() float64": [], "sequence() float32 factor": []}
    for _ in range(args.runs):
        t0 = time.perf_counter()
        for P in poses:
            T.pose(P)
        times["pose() one at a time"].append((time.perf_counter() - t0) / len(poses))
        t0 = time.perf_counter()
        run_work(T.sequence(poses))
        times["sequence() float64"].append((time.perf_counter() - t0) / len(poses))
        t0 = time.perf_counter()
        run_work(T.sequence(poses, precision="float32"))
        times["sequence() float32 factor"].append((time.perf_counter() - t0) / len(poses))
    base = statistics.median(times["pose() one at a time"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"  {name:28s} {1000 * med:7.2f} ms per pose  {1 / med:6.0f} poses/s  ratio {base / med:5.2f}x"
              f"   runs {['%.2f' % (1000 * t) for t in ts]}")
    diag = bbox_diagonal(camel.vertices)
    print(f"  max difference from pose(): float64 {np.abs(s64 - one).max() / diag:.1e}, float32 factor "
          f"{np.abs(s32 - one).max() / diag:.1e} of the camel's diagonal; medians of {args.runs} runs, "
          f"each method in every run")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--backend", help="solver backend (default: cholespy for the camel identity table, "
                    "auto for --sequence)")
    ap.add_argument("--sequence", action="store_true", help="horse -> camel: sequence() against pose()")
    ap.add_argument("--end-to-end", action="store_true", help="time the whole 48-frame CLI command")
    ap.add_argument("--base", help="--end-to-end: another dtviewer checkout to compare with")
    args = ap.parse_args()
    if args.end_to_end:
        end_to_end(args)
        return
    if args.sequence:
        sequence_bench(args)
        return
    camel = load_mesh(shared_file("camel-reference.obj"))
    poses = camel_poses(camel.vertices)
    print(f"camel: {camel.n_vertices} vertices, {camel.n_faces} triangles; {len(poses)} poses; {machine()}")

    f_dt, _, T = timed(lambda: Transfer(camel, None, source=camel, backend=args.backend or "cholespy"), args.runs)
    per_pose = []
    for _ in range(args.runs):
        for P in poses:
            t0 = time.perf_counter()
            T.pose(P)
            per_pose.append(time.perf_counter() - t0)
    p_dt = statistics.median(per_pose)
    from dtviewer.core.progress import run as run_work

    seq_times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        run_work(T.sequence(poses))
        seq_times.append((time.perf_counter() - t0) / len(poses))
    s_dt = statistics.median(seq_times)

    f_bl, _, B = timed(lambda: Baseline(T), max(2, args.runs // 2))
    per_pose_bl = []
    for _ in range(max(1, args.runs // 2)):
        for P in poses:
            t0 = time.perf_counter()
            B.pose(P)
            per_pose_bl.append(time.perf_counter() - t0)
    p_bl = statistics.median(per_pose_bl)
    diff = max(np.abs(T.pose(P) - B.pose(P)).max() for P in poses[::5])
    err = max(np.abs(T.pose(P) - P).max() for P in poses[::5])  # self-transfer is exact

    print(f"{'':28s}{'factorize s':>14s}{'per pose ms':>14s}")
    print(f"{'dtviewer (' + T.backend + ', n)':28s}{f_dt:14.3f}{1000 * p_dt:14.2f}")
    print(f"{'baseline (splu, n+m)':28s}{f_bl:14.3f}{1000 * p_bl:14.2f}")
    print(f"{'dtviewer sequence() (batches of ' + str(T.BATCH) + ')':28s}{'':14s}{1000 * s_dt:14.2f}")
    print(f"ratio baseline/dtviewer: factorize {f_bl / f_dt:.1f}x, per pose {p_bl / p_dt:.1f}x; "
          f"pose()/sequence() per pose {p_dt / s_dt:.2f}x ({1 / s_dt:.0f} poses/s in a sequence)")
    print(f"max |dtviewer - baseline| = {diff:.2e}; max |result - pose| (self-transfer) = {err:.2e}")
    print(f"medians over {args.runs} factorizations and {len(per_pose)} pose solves "
          f"(baseline: {len(per_pose_bl)} solves)")


if __name__ == "__main__":
    main()
