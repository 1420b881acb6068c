"""Benchmark: `dtviewer check` on the paper's horse and camel references (107 markers).

Prints, over several runs (median): the markers-only check, the dense check with
a correspondence (300 sampled triangles), scoring the 10 horse poses, and as the
baseline in the same run the geodesic Dijkstra runs the check needs (the edge
graphs of both meshes, all-pairs between the markers, no limit), with the ratio.
Also prints the scores: horse vs camel (markers only and dense) and every posed
horse against the horse reference (markers: the paper's 107 source vertices and
a 107-vertex farthest-point spread, each mapped to itself).

    python benchmarks/bench_check.py [--runs 5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _util import machine, shared_file, timed  # noqa: E402
from dtviewer.core.check import NeutralCheck, check_neutral, edge_graph, farthest_point_sample, geodesic_matrix  # noqa: E402
from dtviewer.core.markers import Markers, load_markers  # noqa: E402
from dtviewer.core.meshio import Mesh, load_mesh, load_poses  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"), horse.n_vertices, camel.n_vertices)
    poses = load_poses(sorted(shared_file("horse-reference.obj").parent.glob("horse-[0-9]*.obj")), horse)
    print(f"machine: {machine()}; {args.runs} runs, medians")

    def baseline():
        for mesh, col in ((horse, 0), (camel, 1)):
            geodesic_matrix(edge_graph(mesh.vertices, mesh.faces), np.unique(markers.pairs[:, col]))

    t_base, _, _ = timed(baseline, args.runs)
    t_check, _, r = timed(lambda: check_neutral(horse, camel, markers), args.runs)
    print(f"baseline, all-pairs marker geodesics on both meshes: {t_base:.3f} s")
    print(f"check horse vs camel, markers only: {t_check:.3f} s  (ratio to baseline {t_check / t_base:.2f}); "
          f"score {r.score:.1f} deg, comparable {r.comparable}")
    check = NeutralCheck(horse, camel, markers)
    t_poses, _, _ = timed(lambda: [check.score(v) for v in poses.vertices], args.runs)
    print(f"scoring the {len(poses)} horse poses on a built check: {t_poses:.3f} s "
          f"({1000 * t_poses / len(poses):.1f} ms per pose)")
    try:
        from dtviewer.core.correspondence import correspond
    except ImportError:
        print("dense: dtviewer.core.correspondence not available")
    else:
        corr = correspond(horse, camel, markers)
        t_dense, _, rd = timed(lambda: check_neutral(horse, camel, markers, corr), args.runs)
        print(f"check horse vs camel, dense (correspondence, {rd.details['control_points']} points): "
              f"{t_dense:.3f} s; score {rd.score:.1f} deg, comparable {rd.comparable}")
    for label, idx in (("paper's 107 source vertices", markers.source),
                       ("107-vertex spread", farthest_point_sample(horse.vertices, 107))):
        own = Markers(np.stack([idx, idx], axis=1))
        scores = [NeutralCheck(horse, Mesh(v, horse.faces), own).score() for v in poses.vertices]
        print(f"posed horses vs reference, markers = {label}: " +
              ", ".join(f"{n} {s:.1f}" for n, s in zip(poses.names, scores)))


if __name__ == "__main__":
    main()
