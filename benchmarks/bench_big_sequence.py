"""A big target's sequence: the multi-column solve against the factor's own solve, in one process.

The paper's camel subdivided (``--size`` s: s^2 x its 43,814 triangles; 8 gives 2.8 M) as the target,
with the horse as the source (``target``, the correspondence computed once and kept in
``--pairs-cache``) or the subdivided camel itself (``identity``).  One transfer is set up, then its
sequence of ``--poses`` poses is run ``--rounds`` + 1 times each way, alternating which goes
first: with the multi-column solve (the transfer's own plan: batches of at least
``Transfer.MULTI_MIN`` poses) and with the factor's own solve (``MULTI_MIN`` out of reach: the
batch budget's batches, as before the multi-column batches were taken at this size).  The first
round pays for first calls and is left out.  Reports CPU and wall seconds per pose (medians), the
process's peak resident memory while each ran, and how far apart the two results are.

    python benchmarks/bench_big_sequence.py --case target --size 8 --rounds 3 --poses 12
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", choices=("target", "identity"), default="target")
    ap.add_argument("--size", type=int, default=8, help="subdivision level s of the camel")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--poses", type=int, default=12)
    ap.add_argument("--pairs-cache", help="a .npy file keeping the target case's triangle map between runs")
    args = ap.parse_args()

    import numpy as np
    from _util import shared_file
    from bench_scale import _peak_gib, _reset_peak, twisted
    from meshes import subdivide

    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import Mesh, bbox_diagonal, load_mesh
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer

    horse = load_mesh(shared_file("horse-reference.obj"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    target = Mesh(*subdivide(camel.vertices, camel.faces, args.size)) if args.size > 1 else camel
    if args.case == "identity":
        source, pairs = target, None
    else:
        source = horse
        cache = Path(args.pairs_cache) if args.pairs_cache else None
        if cache is not None and cache.exists():
            pairs = np.load(cache, allow_pickle=False)
        else:
            from dtviewer.core.correspondence import CorrespondenceParams, correspond_iter

            markers = load_markers(shared_file("horse-camel.cons"), horse.n_vertices, camel.n_vertices)
            pairs = run(correspond_iter(horse, target, markers, CorrespondenceParams())).pairs
            if cache is not None:
                np.save(cache, pairs)
    T = run(Transfer.prepare(target, pairs, source=source))
    f = T._factor
    rng = np.random.default_rng(0)
    P = source.vertices + 0.01 * rng.standard_normal(source.vertices.shape) * np.ptp(source.vertices, axis=0)
    poses = twisted(P, args.poses)
    print(f"{args.case}, {target.n_faces:,} target triangles, {f.n:,} unknowns, "
          f"{'supernodal' if getattr(f, 'supernodal', False) else 'simplicial'}, ordering "
          f"{getattr(f, '_ordering', '?')}; plan {T.sequence_batches(args.poses)}", file=sys.stderr, flush=True)
    cpu = {"multi": [], "factor": []}
    wall = {"multi": [], "factor": []}
    peak = {"multi": 0.0, "factor": 0.0}
    ends = {}
    for r in range(args.rounds + 1):
        for name in ("multi", "factor") if r % 2 == 0 else ("factor", "multi"):
            T.MULTI_MIN = type(T).MULTI_MIN if name == "multi" else 1 << 30   # (this object only)
            _reset_peak()
            c0, t0 = time.process_time(), time.perf_counter()
            out = run(T.sequence(poses))
            c, w = (time.process_time() - c0) / args.poses, (time.perf_counter() - t0) / args.poses
            if r == 0:
                ends[name] = out[[0, -1]].copy()
            else:
                cpu[name].append(c)
                wall[name].append(w)
                peak[name] = max(peak[name], _peak_gib())
            del out
            print(f"round {r} {name}: {c:.3f} s CPU a pose, {w:.3f} s wall, load {os.getloadavg()[0]:.1f}",
                  file=sys.stderr, flush=True)
    diff = float(np.abs(ends["multi"] - ends["factor"]).max() / bbox_diagonal(target.vertices))
    med = {k: (float(np.median(cpu[k])), float(np.median(wall[k]))) for k in cpu}
    print(f"| sequence pose, {args.case} {target.n_faces:,} triangles | CPU | wall | peak |\n| --- | --- | --- | --- |")
    for k, label in (("multi", "multi-column solve"), ("factor", "factor's own solve")):
        print(f"| {label} | {med[k][0]:.3f} s | {med[k][1]:.3f} s | {peak[k]:.2f} GiB |")
    print(f"ratio (factor / multi, CPU): {med['factor'][0] / med['multi'][0]:.2f}x; results "
          f"{diff:.1e} of the diagonal apart")
    print(json.dumps({"case": args.case, "size": args.size, "unknowns": f.n, "poses": args.poses,
                      "cpu": cpu, "wall": wall, "peak_gib": peak, "difference": diff}))


if __name__ == "__main__":
    main()
