"""Benchmark: what recording the pose check in `dtviewer correspond` costs, on the paper's horse
and camel (107 markers), and what reading it back in `dtviewer transfer` costs.

Interleaved runs (medians), all in one process: the correspondence (the baseline), the
markers-only check (what `correspond` records), the dense check with the fresh map (300 sampled
triangles, the alternative), and the record's trust test (`trusted_record`, what `transfer` does
instead of checking again); with the ratios to the correspondence.

    python benchmarks/bench_check_record.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _util import machine_load, shared_file  # noqa: E402
from dtviewer.core.check import check_neutral  # noqa: E402
from dtviewer.core.check_record import make_record, trusted_record  # noqa: E402
from dtviewer.core.correspondence import correspond  # noqa: E402
from dtviewer.core.markers import load_markers  # noqa: E402
from dtviewer.core.meshio import load_mesh  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    markers = load_markers(shared_file("horse-camel.cons"), horse, camel)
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
