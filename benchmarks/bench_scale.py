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
(e.g. ``git worktree add /tmp/base <commit>``) in the same session, for a ratio.

    python benchmarks/bench_scale.py [--sizes 1,2,4,8] [--cases identity,target,source] [--base DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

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


def child(case: str, s: int, coarse_above: int | None = None) -> dict:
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

    def measure(name, fn):
        _reset_peak()
        t0 = time.perf_counter()
        out = fn()
        phases[name] = {"seconds": time.perf_counter() - t0, "peak_gib": _peak_gib()}
        return out

    def drain(gen):
        longest, last = 0.0, time.perf_counter()
        while True:
            try:
                item = next(gen)
            except StopIteration as stop:
                return stop.value, longest
            assert isinstance(item, Progress)
            now = time.perf_counter()
            longest, last = max(longest, now - last), now
            # how far a run got, should it be stopped: one line per progress report on stderr
            print(f"[{now - t_start:8.1f} s, peak {_peak_gib():.2f} GiB] {item.phase} {item.done}/{item.total} "
                  f"{item.message}", file=sys.stderr, flush=True)

    def mesh(base, k):
        return base if k == 1 else Mesh(*subdivide(base.vertices, base.faces, k))

    from dtviewer.core.correspondence import correspond_iter
    from dtviewer.core.markers import Markers

    if case == "identity":
        src = tgt = mesh(camel, s)
        T, gap = measure("factorize", lambda: drain(Transfer.prepare(tgt, None, source=src)))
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
        corr, gap_c = measure("correspond", lambda: drain(correspond_iter(src, tgt, mk, params)))
        phases["correspond"]["factor_seconds"] = corr.report["factor_seconds"]
        phases["correspond"]["schedule"] = corr.report.get("schedule", "full")
        phases["correspond"]["longest_silence"] = gap_c
        T, gap = measure("factorize", lambda: drain(Transfer.prepare(tgt, corr.pairs, source=src)))
    phases["factorize"]["longest_silence"] = gap
    rng = np.random.default_rng(0)
    P = src.vertices + 0.01 * rng.standard_normal(src.vertices.shape) * np.ptp(src.vertices, axis=0)
    T.pose(P)
    times = []
    _reset_peak()
    for _ in range(3):
        t0 = time.perf_counter()
        T.pose(P)
        times.append(time.perf_counter() - t0)
    phases["pose"] = {"seconds": sorted(times)[1], "peak_gib": _peak_gib()}
    # per pose in a sequence (what `dtviewer transfer` runs): two of the transfer's batches, the
    # second time (the first one's buffers are fresh memory, which a long sequence pays once)
    if hasattr(T, "batch_size"):
        count = 2 * T.batch_size()
        Ps = P[None] + np.zeros((count, 1, 1))
        for _ in range(2):
            t0 = time.perf_counter()
            drain(T.sequence(Ps))
            seconds = (time.perf_counter() - t0) / count
        phases["sequence_pose"] = {"seconds": seconds, "poses": count}
    return {"case": case, "s": s, "source_triangles": src.n_faces, "target_triangles": tgt.n_faces,
            "backend": T.backend, "phases": phases}


def run_child(case: str, s: int, root: Path, coarse_above: int | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, str(s)]
    if coarse_above is not None:
        cmd += ["--coarse-above", str(coarse_above)]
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
    seq = "—" if seq is None else f"{1000 * seq['seconds']:.0f} ms ({seq['poses']} poses)"
    return (f"| {r['case']} | {r['source_triangles']:,} → {r['target_triangles']:,} | {cell('correspond')} "
            f"| {cell('factorize')} | {1000 * ph['pose']['seconds']:.0f} ms | {seq} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,2,4,8", help="subdivision levels s (s^2 x the triangles)")
    ap.add_argument("--cases", default="identity,target,source")
    ap.add_argument("--base", help="another dtviewer checkout to measure the same way")
    ap.add_argument("--json", type=Path, help="append every result as a JSON line to this file")
    ap.add_argument("--coarse-above", type=int, help="CorrespondenceParams.coarse_above (0: the full schedule)")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child[0], int(args.child[1]), args.coarse_above)))
        return
    sizes = [int(x) for x in args.sizes.split(",")]
    cases = args.cases.split(",")
    roots = {"dtviewer": ROOT} | ({"base": Path(args.base).resolve()} if args.base else {})
    print("one process per (case, size), run one at a time; machine shared with other work")
    print("| case | triangles (source → target) | correspond | factorize | per pose | per pose in a sequence |")
    print("| --- | --- | --- | --- | --- | --- |")
    for case in cases:
        for s in ([5] if case == "both" else sizes):
            for name, root in roots.items():
                r = run_child(case, s, root, args.coarse_above)
                r["version"] = name
                if args.json:
                    with open(args.json, "a") as fh:
                        fh.write(json.dumps(r) + "\n")
                print(row(r).replace(f"| {case} |", f"| {case} ({name}) |" if args.base else f"| {case} |"),
                      flush=True)


if __name__ == "__main__":
    main()
