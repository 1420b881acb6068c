"""The decimated schedule of big sources against the full schedule: time, fit, and what the map does
to a transfer.

The horse subdivided by ``S`` (tests/meshes.py ``subdivide``: the original vertices keep their
indices, so the paper's 107 markers stay valid; the ten gallop poses are subdivided the same way)
onto the camel, solved twice in one process, alternating:

- ``full``: ``CorrespondenceParams(coarse_above=0)``, the paper's schedule on the full source;
- ``decimated``: ``coarse_above=1`` (always), ``--coarse-triangles`` (default 100 k) and
  ``--fine-iterations`` (default 1).

Printed: wall time of each (median over ``--runs``) and the ratio; the quality report of each
(mean / 95th percentile distance to the camel in % of its diagonal, flipped triangles, coverage);
how far the two deformed sources are apart; and the transfer of the ten poses with each map
(the camel in the ten poses), how far apart they are in % of the camel's diagonal (mean over
vertices and poses, and the worst vertex).  For scale, the same for the full schedule with one more
step of the last weight (``--floor``), a change of the schedule no user would notice.

``--detail A``: before solving, every subdivided vertex is moved along its normal by
``A x sin`` of its position (the same in every pose, along that pose's normals), so the full
source has relief the decimated copy cannot keep, as a scan has.

    python benchmarks/bench_coarse.py [--sizes 5] [--runs 1] [--coarse-triangles 100000]
                                      [--fine-iterations 1] [--detail 0.002] [--floor]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tests"))

from _util import shared_file  # noqa: E402
from meshes import subdivide  # noqa: E402

from dtviewer.core.correspondence import CorrespondenceParams, correspond  # noqa: E402
from dtviewer.core.markers import load_markers  # noqa: E402
from dtviewer.core.meshio import Mesh, bbox_diagonal, load_mesh, load_poses, vertex_normals  # noqa: E402
from dtviewer.core.transfer import Transfer  # noqa: E402


def _relief(V: np.ndarray, F: np.ndarray, ref: np.ndarray, amplitude: float, diag: float) -> np.ndarray:
    """``V`` moved along its normals by a fixed field of the reference positions ``ref``."""
    if amplitude == 0:
        return V
    k = 2 * np.pi * 40 / diag
    h = amplitude * diag * np.sin(k * ref[:, 0]) * np.sin(k * ref[:, 1]) * np.sin(k * ref[:, 2])
    return V + h[:, None] * vertex_normals(V, F)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="5", help="subdivision levels S of the horse (5: 421 k triangles)")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--coarse-triangles", type=int, default=CorrespondenceParams().coarse_triangles)
    ap.add_argument("--fine-iterations", type=int, default=CorrespondenceParams().fine_iterations)
    ap.add_argument("--detail", type=float, default=0.0, help="relief amplitude, fraction of the diagonal")
    ap.add_argument("--floor", action="store_true", help="also the full schedule with one more last step")
    args = ap.parse_args()

    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"), horse.n_vertices, camel.n_vertices)
    poses = load_poses(sorted(shared_file("horse-reference.obj").parent.glob("horse-[0-9]*.obj")), horse)
    d = bbox_diagonal(camel.vertices)
    print(f"horse x S onto the camel ({camel.n_faces:,} triangles); distances in % of the camel's diagonal")
    for s in (int(x) for x in args.sizes.split(",")):
        V, F = subdivide(horse.vertices, horse.faces, s) if s > 1 else (horse.vertices, horse.faces)
        h_diag = bbox_diagonal(V)
        src = Mesh(_relief(V, F, V, args.detail, h_diag), F)
        variants = {"full": CorrespondenceParams(coarse_above=0),
                    "decimated": CorrespondenceParams(coarse_above=1, coarse_triangles=args.coarse_triangles,
                                                      fine_iterations=args.fine_iterations)}
        if args.floor:
            p = CorrespondenceParams(coarse_above=0)
            variants["full + 1 step"] = CorrespondenceParams(coarse_above=0, w_closest=p.w_closest + p.w_closest[-1:])
        times = {k: [] for k in variants}
        results = {}
        for _ in range(args.runs):
            for name, params in variants.items():
                t0 = time.perf_counter()
                results[name] = correspond(src, camel, markers, params)
                times[name].append(time.perf_counter() - t0)
        med = {k: float(np.median(v)) for k, v in times.items()}
        print(f"\nS = {s}: {src.n_faces:,} source triangles, detail {args.detail:g}, runs {args.runs}")
        print("| schedule | seconds | mean / p95 distance | flipped | coverage source / target |")
        print("| --- | --- | --- | --- | --- |")
        for name, r in results.items():
            rep = r.report
            print(f"| {name} | {med[name]:.1f} | {rep['mean_distance_pct']:.4f} / {rep['p95_distance_pct']:.4f} % "
                  f"| {rep['flipped']:,} | {rep['source_coverage']:.5f} / {rep['target_coverage']:.5f} |")
        print(f"ratio full / decimated: {med['full'] / med['decimated']:.2f}x")
        frames = np.stack([_relief(subdivide(P, horse.faces, s)[0] if s > 1 else P, F, V, args.detail, h_diag)
                           for P in poses.vertices])
        base = Transfer(camel, results["full"].pairs, source=src)
        ref = base.poses(frames)
        for name, r in results.items():
            if name == "full":
                continue
            gap = np.linalg.norm(results["full"].deformed - r.deformed, axis=1) / h_diag * 100
            moved = Transfer(camel, r.pairs, source=src).poses(frames)
            diff = np.linalg.norm(moved - ref, axis=2) / d * 100
            print(f"{name} vs full: deformed source mean {gap.mean():.3f} %, worst {gap.max():.3f} % (of the "
                  f"source diagonal); the ten transferred poses mean {diff.mean():.3f} %, worst vertex "
                  f"{diff.max():.3f} %")


if __name__ == "__main__":
    main()
