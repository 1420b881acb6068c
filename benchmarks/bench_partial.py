"""Cost of the partial-map rows: factorization and per-pose time with the identity term on unmatched
target triangles, against the system before (``unmatched_weight=0``), in the same run.

Three cases:

- horse -> camel, the correspondence from the paper's 107 markers: every camel triangle is matched,
  so there are no new rows (the two timings should agree);
- the same map with the pairs of the camel's head and neck dropped (the front 30 % of its length):
  a partial map of the camel, with identity rows for those triangles;
- the face demo: the face mask onto the whole head (about 71 % of its triangles unmatched).

``unmatched_weight=0`` is the system as it was before partial maps (no equation for unmatched
triangles; the vertices only they use are held, so it solves fewer unknowns).  Factorization:
median of ``--runs`` constructions; per pose: median over every pose of every run; the two systems
alternate run by run.  The machine is shared, so compare the ratios.

    python benchmarks/bench_partial.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from _util import machine, shared_file
from dtviewer.core.correspondence import correspond
from dtviewer.core.markers import load_markers
from dtviewer.core.meshio import load_mesh, load_poses
from dtviewer.core.transfer import UNMATCHED_WEIGHT, Transfer
from dtviewer.demos import load_demo


def measure(label: str, target, pairs, source, poses, runs: int) -> None:
    """Both systems, run after run in alternating order (the shared machine's load hits both alike)."""
    weights = (0.0, UNMATCHED_WEIGHT)
    factor = {w: [] for w in weights}
    pose = {w: [] for w in weights}
    unknowns, unmatched = {}, 0
    for r in range(runs):
        for w in (weights if r % 2 == 0 else weights[::-1]):
            t0 = time.perf_counter()
            T = Transfer(target, pairs, source=source, unmatched_weight=w)
            factor[w].append(time.perf_counter() - t0)
            unknowns[w], unmatched = len(T._layout.free), len(T.unmatched)
            for P in poses:
                t0 = time.perf_counter()
                T.pose(P)
                pose[w].append(time.perf_counter() - t0)
    (f0, p0), (f1, p1) = ((statistics.median(factor[w]), statistics.median(pose[w])) for w in weights)
    print(f"\n{label}: target {target.n_vertices:,} vertices, {target.n_faces:,} triangles, "
          f"{unmatched:,} unmatched ({unmatched / target.n_faces:.1%}); {len(poses)} poses, {runs} runs")
    print(f"  {'':40s}{'unknowns':>9s}{'factorize s':>12s}{'per pose ms':>13s}")
    print(f"  {f'unmatched_weight={UNMATCHED_WEIGHT:g} (default)':40s}{unknowns[UNMATCHED_WEIGHT]:9,d}{f1:12.3f}"
          f"{1000 * p1:13.2f}")
    print(f"  {'unmatched_weight=0 (the system before)':40s}{unknowns[0.0]:9,d}{f0:12.3f}{1000 * p0:13.2f}")
    print(f"  ratio default/before: factorize {f1 / f0:.2f}, per pose {p1 / p0:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    print(machine())
    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"), horse.n_vertices, camel.n_vertices)
    poses = load_poses(sorted(shared_file("horse-reference.obj").parent.glob("horse-[0-9]*.obj")), horse).vertices
    pairs = correspond(horse, camel, markers).pairs
    measure("horse -> camel (full map)", camel, pairs, horse, poses, args.runs)
    # the camel's head and neck unmatched: its length runs along z, the head at the high end
    z = camel.vertices[camel.faces].mean(axis=1)[:, 2]
    lo, hi = camel.vertices[:, 2].min(), camel.vertices[:, 2].max()
    front = z > hi - 0.3 * (hi - lo)
    measure("horse -> camel, head and neck unmatched", camel, pairs[~front[pairs[:, 1]]], horse, poses, args.runs)
    scene = load_demo("face")
    face_pairs = correspond(scene.source, scene.target, scene.markers).pairs
    measure("face demo (mask -> head)", scene.target, face_pairs, scene.source, scene.poses.vertices, args.runs)


if __name__ == "__main__":
    main()
