"""Per-frame time of the subspace transfer (K blendshapes) beside the full transfer, same target, same run.

    python benchmarks/bench_subspace.py                       # K = 76, ~30k target triangles
    python benchmarks/bench_subspace.py --threads 1           # single-threaded BLAS
    python benchmarks/bench_subspace.py --cells 60 --frames 8 # quicker

The scene is the face demo's generator at high resolution: the target face
(``--cells`` grid cells per side, ``2 cells^2`` triangles), the source face at
``--source-cells`` (another topology; the triangle map sends each target
triangle to the source triangle under its centroid in the faces' shared
parameter plane) and, with ``--same-mesh``, the source = the target mesh
(identity map, Face2Face's setting).  The source rig is the demo's 10
blendshapes plus ``K - 10`` smooth local bumps; the target rig is built from it
by full transfer (the paper's Figure 7).  Frames are random combinations of
the source blendshapes.

Reported: precompute time; per frame (median over ``--runs`` passes over
``--frames`` frames, median of the single frames' times): the weight solve, the solve plus the mesh
(``neutral + B d``), the bounded solve, and the full transfer's ``pose()``; the
ratio full / subspace.  ``sequence()`` solves 16 frames per matrix-matrix
product (the offline path the CLI uses); ``weights()`` is one frame alone (the
live path).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--K", type=int, default=76, help="blendshapes (default 76, as in Face2Face)")
    p.add_argument("--cells", type=int, default=122, help="target grid cells per side (122: 29,768 triangles)")
    p.add_argument("--source-cells", type=int, default=100, help="source grid cells per side (default 100)")
    p.add_argument("--same-mesh", action="store_true", help="source = target mesh, identity map")
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="BLAS threads (sets OPENBLAS/OMP/MKL_NUM_THREADS)")
    return p.parse_args()


ARGS = parse()
if ARGS.threads is not None:   # before numpy is imported
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.threads)

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from dataclasses import replace  # noqa: E402

from scipy.spatial import cKDTree  # noqa: E402

from dtviewer.core.meshio import Mesh  # noqa: E402
from dtviewer.core.progress import run  # noqa: E402
from dtviewer.core.subspace import SubspaceTransfer, TargetBasis, build_target_rig  # noqa: E402
from dtviewer.core.transfer import Transfer  # noqa: E402
from dtviewer.demos import face  # noqa: E402


def source_rig(p: face.FaceParams, K: int, rng) -> tuple[Mesh, TargetBasis, np.ndarray, np.ndarray]:
    V, F, u, v = face.face(p)
    shapes = [face.blendshape(p, u, v, name) - V for name in face.SHAPES][:K]
    while len(shapes) < K:
        cu, cv = rng.uniform(-0.7, 0.7), rng.uniform(-1.0, 0.8)
        r = rng.uniform(0.12, 0.3)
        g = np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / r ** 2)[:, None]
        shapes.append(g * rng.normal(0.0, 0.04, 3))
    names = list(face.SHAPES[:K]) + [f"bump{k:02d}" for k in range(K - min(K, len(face.SHAPES)))]
    return Mesh(V, F, "source"), TargetBasis(V, np.stack(shapes), names), u, v


def param_map(src_uv, src_F, tgt_uv, tgt_F) -> np.ndarray:
    """Each target triangle -> the source triangle whose parameter centroid is nearest."""
    cs = src_uv[src_F].mean(axis=1)
    ct = tgt_uv[tgt_F].mean(axis=1)
    _, idx = cKDTree(cs).query(ct)
    return np.stack([idx, np.arange(len(tgt_F))], axis=1)


def median_per_frame(fn, poses, runs) -> float:
    """Median over every single frame's time (``runs`` passes): robust to other processes' bursts."""
    times = []
    for _ in range(runs):
        for P in poses:
            t0 = time.perf_counter()
            fn(P)
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def median_batched(T, poses, runs) -> float:
    """Per-frame time of ``T.sequence(poses)`` (16 frames per matrix-matrix product)."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        run(T.sequence(poses, batch=16))
        times.append((time.perf_counter() - t0) / len(poses))
    return float(np.median(times))


def main() -> int:
    rng = np.random.default_rng(0)
    sp_, tp_ = face.high_resolution(ARGS.cells)
    if not ARGS.same_mesh:
        sp_ = replace(sp_, grid=ARGS.source_cells)
    tV, tF, tu, tv = face.face(tp_)
    target = Mesh(tV, tF, "target")
    if ARGS.same_mesh:
        sp_ = replace(tp_, offset=(0.0, 0.0, 0.0))
    source, srig, su, sv = source_rig(sp_, ARGS.K, rng)
    mapping = None if ARGS.same_mesh else param_map(np.stack([su, sv], 1), source.faces,
                                                     np.stack([tu, tv], 1), target.faces)
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    print(f"target {target.n_vertices} vertices / {target.n_faces} triangles; source {source.n_vertices} / "
          f"{source.n_faces}; map {'identity' if mapping is None else f'{len(mapping)} pairs'}; K = {ARGS.K}; "
          f"{ARGS.frames} frames x {ARGS.runs} runs; BLAS threads {threads}")

    t0 = time.perf_counter()
    trig = build_target_rig(source, srig, target, mapping)
    print(f"target rig by full transfer of {ARGS.K} source blendshapes: {time.perf_counter() - t0:.2f} s")
    W = rng.uniform(0.0, 0.6, (ARGS.frames, ARGS.K)) * (rng.uniform(size=(ARGS.frames, ARGS.K)) < 0.3)
    poses = srig.evaluate(W)

    full = Transfer(target, mapping, source=source)
    rows = []
    t_full = median_per_frame(full.pose, poses, ARGS.runs)
    rows.append(("full transfer pose()", full.factor_seconds, t_full))
    results = {}
    for objective in ("edge", "full"):
        for label, kw in (("", {}), (" float32", {"dtype": np.float32})):
            T = SubspaceTransfer(target, trig, mapping, source=source, objective=objective, **kw)
            t_w = median_per_frame(T.weights, poses, ARGS.runs)
            if label:
                D32 = np.stack([T.weights(P) for P in poses])
                results[f"{objective} float32 vs float64"] = float(np.abs(D32 - D64).max())
            else:
                D64 = np.stack([T.weights(P) for P in poses])
            rows.append((f"subspace {objective}{label}: weights()", T.precompute_seconds, t_w))
            if not label:
                rows.append((f"subspace {objective}: pose() (weights + mesh)", None,
                             median_per_frame(T.pose, poses, ARGS.runs)))
                Tb = SubspaceTransfer(target, trig, mapping, source=source, objective=objective, bounds=(0, 1))
                rows.append((f"subspace {objective}: bounded weights()", Tb.precompute_seconds,
                             median_per_frame(Tb.weights, poses, ARGS.runs)))
                rows.append((f"subspace {objective}: sequence() (batch 16, + mesh)", None,
                             median_batched(T, poses, ARGS.runs)))
                D = np.stack([T.weights(P) for P in poses])
                results[objective] = float(np.abs(D - W).max())
    print(f"\n{'':44s} {'precompute s':>12s} {'ms/frame':>9s} {'full/this':>9s}")
    for name, pre, t in rows:
        pre_s = f"{pre:12.2f}" if pre is not None else f"{'':12s}"
        print(f"{name:44s} {pre_s} {1e3 * t:9.2f} {t_full / t:9.1f}")
    print("\nmax |d - w| over the frames (source poses = combinations of the source rig), and max |d32 - d64|: "
          + ", ".join(f"{k} {v:.2e}" for k, v in results.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
