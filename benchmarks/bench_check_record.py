"""Benchmark: what recording the pose check in `dtviewer correspond` costs, on the paper's horse
and camel (107 markers), and what reading it back in `dtviewer transfer` costs.

Interleaved runs (medians), all in one process: the correspondence (the baseline), the
markers-only check (what `correspond` records), the dense check with the fresh map (300 sampled
triangles, the alternative), and the record's trust test (`trusted_record`, what `transfer` does
instead of checking again); with the ratios to the correspondence.

    python benchmarks/bench_check_record.py [--runs 5]

At scale, against an older version of the check: ``--subdivide S`` cuts every triangle of both
meshes into S * S (``tests/meshes.subdivide``: 2 and 4 take the camel's 43.8 k triangles to 175 k
and 701 k, the horse's 16.8 k to 67 k and 270 k), and ``--baseline DIR`` (a checkout of the older
version, e.g. ``git worktree add /tmp/base main`` or ``git archive main dtviewer | tar -x -C /tmp/base``)
times the record of the markers-only check with this tree's dtviewer and with DIR's, each run in a
child process of each (interleaved, the meshes read before the clock starts), prints the medians
and their ratio, and compares the two records entry by entry (everything but ``seconds``; numbers
to 1e-9).  ``--no-correspondence`` leaves out the correspondence and the dense check (minutes on
the subdivided pair).

    python benchmarks/bench_check_record.py --subdivide 4 --baseline /tmp/base --runs 3 --no-correspondence

``--rest`` (with ``--baseline``) times instead the check with the horse's 10 poses and the rest-pose
test asked for (``rest_threshold_deg=5``, ``rest_stretch_threshold_pct=5``; the body preset does not
run it by default), and the rest-pose test's set-up alone (``RestPose``: its sample points'
geodesics), the poses subdivided as the meshes; the results are compared as the records are.

    python benchmarks/bench_check_record.py --subdivide 2 --baseline /tmp/base --runs 3 --no-correspondence --rest
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _util import machine_load, shared_file  # noqa: E402

#: a child: import dtviewer from argv[1], read and subdivide the pair, time the record, print it
CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2])
from meshes import subdivide
from dtviewer.core.check_record import make_record
from dtviewer.core.markers import load_markers
from dtviewer.core.meshio import Mesh, load_mesh
s = int(sys.argv[3])
horse, camel = (load_mesh(p) for p in sys.argv[4:6])
markers = load_markers(sys.argv[6], horse, camel)
horse, camel = (Mesh(*subdivide(m.vertices, m.faces, s)) for m in (horse, camel))
hashes = {"source_hash": "-", "target_hash": "-", "markers_hash": "-"}
t0 = time.perf_counter()
rec = make_record(horse, camel, markers, hashes)
print(json.dumps({"seconds": time.perf_counter() - t0, "record": rec, "faces": [horse.n_faces, camel.n_faces]}))
"""


#: ``--rest``: the check with the horse's 10 poses and the rest-pose test asked for (5 deg, 5 %), and
#: the rest-pose test's set-up alone (its sample points' geodesics), timed; the check's result printed
CHILD_REST = r"""
import glob, json, os, sys, time
sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2])
import numpy as np
from meshes import subdivide
from dtviewer.core.check import RestPose, check_neutral
from dtviewer.core.markers import load_markers
from dtviewer.core.meshio import Mesh, load_mesh, load_poses
s = int(sys.argv[3])
horse, camel = (load_mesh(p) for p in sys.argv[4:6])
markers = load_markers(sys.argv[6], horse, camel)
poses = load_poses(sorted(glob.glob(os.path.join(os.path.dirname(sys.argv[4]), "horse-[0-9]*.obj"))), horse)
P = np.stack([subdivide(p, horse.faces, s)[0] for p in poses.vertices])
horse, camel = (Mesh(*subdivide(m.vertices, m.faces, s)) for m in (horse, camel))
t0 = time.perf_counter()
RestPose(horse, P)
setup = time.perf_counter() - t0
t0 = time.perf_counter()
result = check_neutral(horse, camel, markers, poses=P, rest_threshold_deg=5.0, rest_stretch_threshold_pct=5.0)
seconds = time.perf_counter() - t0
out = result.to_dict()
out.pop("details", None)
print(json.dumps({"seconds": seconds, "setup": setup, "record": out, "faces": [horse.n_faces, camel.n_faces]}))
"""


def differences(a, b, path: str = "") -> list[str]:
    """Where the records ``a`` and ``b`` differ (``seconds`` left out; numbers to 1e-9)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: only in one" for k in sorted(set(a) ^ set(b))]
        for k in sorted(set(a) & set(b)):
            if k != "seconds":
                out += differences(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} vs {len(b)} items"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return [] if a == b or math.isclose(a, b, rel_tol=0, abs_tol=1e-9) else [f"{path}: {a!r} vs {b!r}"]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


def child_record(tree: Path, subdivide: int, rest: bool = False) -> dict:
    args = [sys.executable, "-c", CHILD_REST if rest else CHILD, str(tree), str(ROOT / "tests"), str(subdivide),
            str(shared_file("horse-reference.obj")), str(shared_file("camel-reference.obj")),
            str(shared_file("horse-camel.cons"))]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    out = subprocess.run(args, capture_output=True, text=True, env=env, check=True, cwd=tree)
    return json.loads(out.stdout.splitlines()[-1])


def against_baseline(args) -> None:
    trees = {"this tree": ROOT, "baseline": Path(args.baseline).resolve()}
    times: dict[str, list[float]] = {name: [] for name in trees}
    records: dict[str, dict] = {}
    faces = None
    setups: dict[str, list[float]] = {name: [] for name in trees}
    for _ in range(args.runs):
        for name, tree in trees.items():
            got = child_record(tree, args.subdivide, args.rest)
            times[name].append(got["seconds"])
            setups[name].append(got.get("setup", math.nan))
            records[name], faces = got["record"], got["faces"]
    print(f"{machine_load()}; subdivided {args.subdivide}x{args.subdivide}: horse {faces[0]} and camel "
          f"{faces[1]} triangles; {args.runs} interleaved runs (one child process each), medians")
    what = ("check with the 10 horse poses and the rest-pose test (5 deg, 5 %)" if args.rest
            else "markers-only check record")
    for name, ts in times.items():
        print(f"  {what}, {name:<9} {statistics.median(ts):8.2f} s  (runs {', '.join(f'{t:.2f}' for t in ts)} s)")
    ratio = statistics.median(times["baseline"]) / statistics.median(times["this tree"])
    print(f"  baseline / this tree: {ratio:.2f}")
    if args.rest:
        for name, ts in setups.items():
            print(f"  rest-pose test's set-up (RestPose: sample points, geodesics), {name:<9} "
                  f"{statistics.median(ts):8.2f} s  (runs {', '.join(f'{t:.2f}' for t in ts)} s)")
        print(f"  baseline / this tree: {statistics.median(setups['baseline']) / statistics.median(setups['this tree']):.2f}")
    diff = differences(records["this tree"], records["baseline"])
    print("  records: the same (every entry but seconds, numbers to 1e-9)" if not diff else
          "  records DIFFER:\n    " + "\n    ".join(diff[:20]))
    rec = records["this tree"]
    print(f"  score {rec.get('score', float('nan')):.6f} deg against {rec.get('threshold')}, "
          f"comparable {rec.get('comparable')}, regions {len(rec.get('regions', []))}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--subdivide", type=int, default=1, help="cut every triangle into S * S (default 1: as read)")
    ap.add_argument("--baseline", help="a checkout of an older dtviewer: time its record against this tree's")
    ap.add_argument("--no-correspondence", action="store_true",
                    help="with --baseline: leave out the correspondence and the dense check")
    ap.add_argument("--rest", action="store_true",
                    help="with --baseline: time the check with the horse's poses and the rest-pose test "
                         "(and its set-up alone) instead of the markers-only record; compare the results")
    args = ap.parse_args()
    if args.baseline:
        against_baseline(args)
        if args.no_correspondence:
            return
    from meshes import subdivide

    from dtviewer.core.check import check_neutral
    from dtviewer.core.check_record import make_record, trusted_record
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import Mesh, load_mesh

    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"), horse, camel)
    if args.subdivide > 1:
        horse, camel = (Mesh(*subdivide(m.vertices, m.faces, args.subdivide)) for m in (horse, camel))
    print(f"{machine_load()}; {args.runs} interleaved runs, medians")
    times: dict[str, list[float]] = {"correspondence": [], "markers-only check": [], "dense check": [],
                                     "record trust test": []}
    scores = {}
    for _ in range(args.runs):
        t0 = time.perf_counter()
        corr = correspond(horse, camel, markers)
        times["correspondence"].append(time.perf_counter() - t0)
        hashes = {"source_hash": corr.source_hash, "target_hash": corr.target_hash,
                  "markers_hash": corr.markers_hash}
        t0 = time.perf_counter()
        corr.report["check"] = rec = make_record(horse, camel, markers, hashes)
        times["markers-only check"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        dense = check_neutral(horse, camel, markers, corr)
        times["dense check"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        trusted, _ = trusted_record(corr.report, hashes)
        times["record trust test"].append(time.perf_counter() - t0)
        assert trusted is rec
        scores = {"markers only": (rec["score"], rec["comparable"]), "dense": (dense.score, dense.comparable)}
    base = statistics.median(times["correspondence"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"  {name:<20} {med * 1000:10.2f} ms  ({med / base:.3f} of the correspondence; "
              f"runs {', '.join(f'{t:.3f}' for t in ts)} s)")
    for name, (score, comparable) in scores.items():
        print(f"  score {name}: {score:.1f} deg against 35 ({'comparable' if comparable else 'NOT comparable'})")


if __name__ == "__main__":
    main()
