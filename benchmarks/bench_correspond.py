"""Benchmark: horse -> camel correspondence with the paper's 107 markers.

Prints, for several runs (median): wall time of `correspond` (solve, map and
quality report), coverage of both meshes, distances of the deformed horse to
the camel surface, flipped triangles, peak traced memory; the same solve with
a full CHOLMOD factorization per iteration (backend "cholespy") as the
baseline in the same run, and the ratio; one closest-point query of the
deformed horse against the camel, ours vs trimesh.proximity; and the full
chain (correspondence + transfer of the 10 horse poses).

    python benchmarks/bench_correspond.py [--runs 5] [--data ../shared/data/horse-camel] [--out DIR]
    python benchmarks/bench_correspond.py --system 5 [--runs 3]

``--system S``: only the build of the correspondence's normal equations for the camel subdivided by
``S`` (S = 5: 1.1 M triangles), the local-block assembly against the sparse products
``w_S (D A)^T (D A) + w_I A^T A`` it replaced (the baseline, in the same run; both with today's
edge_adjacent_pairs), and the largest difference of the two matrices.

Reference figures quoted in the issue (same machine): the public C
implementation 6.8 s (closest vertex, five steps, 96.2 % of the camel's
triangles covered); a public Python implementation 14.9 s (99.5 % camel,
93.8 % horse).  Goal: <= 2 s, >= 99.5 % of both covered, mean distance
<= 0.1 % of the bounding-box diagonal.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dtviewer.core.closest import SurfaceQuery  # noqa: E402
from dtviewer.core.correspondence import CorrespondenceParams, correspond  # noqa: E402
from dtviewer.core.markers import load_markers  # noqa: E402
from dtviewer.core.meshio import load_mesh, load_poses, write_obj  # noqa: E402
from dtviewer.core.transfer import Transfer  # noqa: E402

from _util import timed  # noqa: E402  (benchmarks/ is on sys.path when run as a script)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "horse-camel")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None, help="write the 10 transferred camels here (.obj)")
    ap.add_argument("--system", type=int, default=0, metavar="S",
                    help="only time the system build on the camel subdivided by S")
    args = ap.parse_args(argv)
    if args.system:
        return bench_system(args.data, args.system, args.runs)

    horse = load_mesh(args.data / "horse-reference.obj")
    camel = load_mesh(args.data / "camel-reference.obj")
    markers = load_markers(args.data / "horse-camel.cons", horse.n_vertices, camel.n_vertices)
    print(f"horse {horse.n_vertices} vertices / {horse.n_faces} triangles, camel {camel.n_vertices} / "
          f"{camel.n_faces}, {len(markers)} markers, {args.runs} runs each")

    correspond(horse, camel, markers)                               # warm-up (imports, caches)
    med, times, corr = timed(lambda: correspond(horse, camel, markers), args.runs)
    base_med, base_times, base = timed(
        lambda: correspond(horse, camel, markers, CorrespondenceParams(backend="cholespy")), args.runs)
    tracemalloc.start()
    correspond(horse, camel, markers)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    r = corr.report
    print(f"\ncorrespond (default, backend auto):  median {med:.3f} s   runs {['%.3f' % t for t in times]}")
    print(f"  solve to map {r['seconds']:.3f} s, {r['factorizations']} factorizations "
          f"({r['factor_seconds']:.3f} s), {r['unknowns']} unknowns x 3 columns")
    print(f"baseline (full CHOLMOD factorization per iteration): median {base_med:.3f} s   "
          f"runs {['%.3f' % t for t in base_times]}")
    print(f"  ratio baseline / default: {base_med / med:.2f}x   "
          f"(max vertex difference {np.abs(base.deformed - corr.deformed).max():.2e})")
    print(f"coverage: horse {r['source_coverage']:.2%}, camel {r['target_coverage']:.2%}, "
          f"{r['pairs']} pairs")
    print(f"distance to camel surface (% bbox diagonal): mean {r['mean_distance_pct']:.4f}, "
          f"p95 {r['p95_distance_pct']:.4f}, max {r['max_distance_pct']:.4f} "
          f"(certified exact for {r['distance_certified']:.1%} of vertices, else an upper bound)")
    print(f"marker residual max {r['marker_residual_max']:.3g}, flipped triangles {r['flipped']} "
          f"({r['flipped'] / horse.n_faces:.2%})")
    print(f"peak traced memory {peak / 2**20:.1f} MiB; process max RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")

    # closest points: ours vs trimesh on the deformed horse
    q_med, _, _ = timed(lambda: SurfaceQuery(camel.vertices, camel.faces).query(corr.deformed, k=16,
                                                                                max_candidates=64), 3)
    try:
        import trimesh

        tm = trimesh.Trimesh(camel.vertices, camel.faces, process=False)
        t_med, _, (_, d_ref, _) = timed(lambda: trimesh.proximity.closest_point(tm, corr.deformed), 1)
        ours = SurfaceQuery(camel.vertices, camel.faces).query(corr.deformed, k=16, max_candidates=64)
        print(f"\nclosest points of {horse.n_vertices} points on the camel: ours {q_med:.3f} s (incl. build), "
              f"trimesh.proximity {t_med:.3f} s, ratio {t_med / q_med:.1f}x; "
              f"max |d_ours - d_trimesh| {np.abs(ours.distances - d_ref).max():.2e}")
    except Exception as exc:  # pragma: no cover - optional comparison
        print(f"(trimesh comparison skipped: {exc})")

    # the full chain: correspond + transfer of the 10 horse poses
    poses = load_poses(sorted(args.data.glob("horse-[0-9]*.obj")), horse)

    def chain():
        c = correspond(horse, camel, markers)
        T = Transfer(camel, c.pairs, source=horse)
        return np.stack([T.pose(p) for p in poses.vertices])

    c_med, c_times, camels = timed(chain, max(1, args.runs // 2))
    print(f"\nfull chain (correspond + factor + {len(poses)} poses): median {c_med:.3f} s   "
          f"runs {['%.3f' % t for t in c_times]}")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        for name, V in zip(poses.names, camels):
            write_obj(args.out / f"camel-from-{name}.obj", V, camel.faces)
        print(f"wrote {len(camels)} camels to {args.out}")
    return 0


def _system_by_products(V, F, fixed, params):
    """The normal equations as the sparse products built them before the local-block assembly
    (tests/formulations.py), with the gauge and the free/fixed slicing of the code then:
    ``(K_ff upper CSC, K_fc)`` (the baseline of :func:`bench_system`)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from dtviewer.core.correspondence import _GAUGE_WEIGHT, edge_adjacent_pairs
    from dtviewer.core.gradients import degenerate_faces
    from formulations import system_by_products

    n = len(V)
    Fa = F[~degenerate_faces(V, F)]
    ma = len(Fa)
    N = n + ma
    in_face = np.zeros(n, bool)
    in_face[Fa.ravel()] = True
    fixed = np.unique(np.concatenate([np.asarray(fixed, np.int64), np.flatnonzero(~in_face)]))
    is_fixed = np.zeros(N, bool)
    is_fixed[fixed] = True
    adjV = sp.csr_matrix((np.ones(3 * ma), (np.repeat(Fa[:, 0], 3), Fa.ravel())), shape=(n, n))
    _, labels = connected_components(adjV, directed=False)
    anchored = np.zeros(labels.max() + 1, bool)
    anchored[labels[fixed]] = True
    gauge = np.zeros(N)
    gauge[:n] = np.where(anchored[labels] | ~in_face, 0.0, _GAUGE_WEIGHT)
    K = system_by_products(V, F, params, gauge, edge_adjacent_pairs)[0]
    free = np.flatnonzero(~is_fixed)
    Kf = K[free]
    K_ff = sp.triu(Kf[:, free]).tocsc()
    K_ff.sum_duplicates()
    K_ff.sort_indices()
    return K_ff, Kf[:, fixed].tocsr()


def bench_system(data: Path, s: int, runs: int) -> int:
    from dtviewer.core.correspondence import _System
    from meshes import subdivide

    camel = load_mesh(data / "camel-reference.obj")
    V, F = subdivide(camel.vertices, camel.faces, s)
    V = (V - V.mean(axis=0)) / np.ptp(V, axis=0).max() * 2.0
    fixed = np.linspace(0, camel.n_vertices - 1, 107).astype(np.int64)
    params = CorrespondenceParams(backend="qdldl")          # the upper triangle, as the baseline
    print(f"camel x{s}: {len(V):,} vertices, {len(F):,} triangles, {runs} runs each (alternating)")
    new_t, old_t = [], []
    _System(V, F, fixed, params)                             # warm-up (imports, allocator)
    for _ in range(runs):
        for fn, times in ((lambda: _System(V, F, fixed, params), new_t),
                          (lambda: _system_by_products(V, F, fixed, params), old_t)):
            med, _, out = timed(fn, 1)
            times.append(med)
            if times is new_t:
                S = out
            else:
                K_ff, K_fc = out
            del out
    U = S.matrix
    diff = abs(U - K_ff).max() / abs(K_ff).max()
    new_med, old_med = float(np.median(new_t)), float(np.median(old_t))
    print(f"local blocks:    median {new_med:.2f} s   runs {['%.2f' % t for t in new_t]}")
    print(f"sparse products: median {old_med:.2f} s   runs {['%.2f' % t for t in old_t]}")
    print(f"ratio products / blocks: {old_med / new_med:.2f}x; largest difference {diff:.1e} of the largest entry "
          f"(K_fc {abs(S.K_fc - K_fc).max() / abs(K_ff).max():.1e}), {U.nnz:,} vs {K_ff.nnz:,} stored entries")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
