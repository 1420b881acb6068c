"""Cost of the parts' placement with many small parts (hair cards, eyelashes, buttons).

The horse (horse-reference.obj, read in place) gets ``N`` small separate cards (each a strip of 3
quads, 8 vertices, 6 triangles) floating just off its surface, each at its own surface point.
Two maps:

- ``matched``: a self-transfer (source = target, identity map): every card has pairs, so each one's
  own source motion against its host is measured as well;
- ``unmatched``: the source is the horse alone, the map the horse's triangles: the cards are parts
  the map does not reach (identity rows, ``unmatched_weight`` default), each following its host and
  turned by its host's rigid motion (every card's vertices turned, each pose).

Per N: set-up (``Transfer(...)``), the ten horse poses one ``pose()`` at a time (per pose) and the
ten together by ``sequence()`` (per pose of the batch), median of ``--runs`` runs; the horse alone
(``N = 0``) measured in the same runs, alternating, is the baseline of the "x body" ratios.  Times
are the worker process's CPU time (``time.process_time``: all its threads; on a machine shared
with other work the wall clock mostly measures the others), ``--clock wall`` for the wall clock.  Peak
memory: ``tracemalloc``'s peak of one set-up (numpy's arrays are traced; the sparse factor's are not).

``--base COMMIT`` (default ``a47d1e1^``, the stacked 3 x 3 SVD fits) measures that commit's
``dtviewer`` too, in the same runs: each code runs in a worker process of its own (the commit's
package taken from git into a temporary folder, first on the worker's path), the two asked in
turn for each measurement, in alternating order; the table then gives both and their ratio.
``--base none``: this tree only.

    python benchmarks/bench_placement.py [--runs 3] [--cards 10 100 1000 5000] [--maps matched unmatched]
                                         [--base a47d1e1^]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from _util import ROOT, machine_load, shared_file
from placement_scene import cards
from dtviewer.core.meshio import load_mesh, load_poses
from dtviewer.core.transfer import Transfer


def scene(horse, poses, count: int, matched: bool):
    """Target, pairs, source and source poses for ``count`` cards (0: the horse alone)."""
    V, F = horse.vertices, horse.faces
    if count == 0:
        return (V, F), None, (V, F), poses
    Vc, Fc, at = cards(V, F, count)
    target = (np.vstack([V, Vc]), np.vstack([F, Fc + len(V)]))
    if not matched:
        return target, np.stack([np.arange(len(F))] * 2, axis=1), (V, F), poses
    # the cards carried in the poses by the displacement of their triangle's first corner
    move = poses[:, F[at, 0]] - V[F[at, 0]][None]                    # (frames, count, 3)
    card_poses = Vc.reshape(1, count, 8, 3) + move[:, :, None, :]
    P = np.concatenate([poses, card_poses.reshape(len(poses), -1, 3)], axis=1)
    return target, None, target, P


def measure(target, pairs, source, P, clock=time.perf_counter):
    t0 = clock()
    T = Transfer(target, pairs, source=source)
    setup = clock() - t0
    each = []
    for X in P:
        t0 = clock()
        T.pose(X)
        each.append(clock() - t0)
    t0 = clock()
    for _ in T.sequence(P):
        pass
    seq = (clock() - t0) / len(P)
    return setup, statistics.median(each), seq


def peak_bytes(target, pairs, source) -> int:
    tracemalloc.start()
    Transfer(target, pairs, source=source)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def worker() -> None:
    """Answer ``{"mode", "N", "memory"}`` lines on stdin with ``{"times": [set-up, pose, sequence],
    "peak": bytes}`` lines on stdout (the scenes made once each)."""
    import dtviewer.core.transfer

    print(json.dumps({"module": dtviewer.core.transfer.__file__}), flush=True)
    ref = shared_file("horse-reference.obj")
    horse = load_mesh(ref)
    poses = load_poses(sorted(ref.parent.glob("horse-[0-9]*.obj")), horse).vertices
    scenes = {}
    for line in sys.stdin:
        ask = json.loads(line)
        key = (ask["mode"], ask["N"])
        if key not in scenes:
            scenes[key] = scene(horse, poses, ask["N"], ask["mode"] == "matched")
        clock = time.process_time if ask.get("clock") == "cpu" else time.perf_counter
        got = {"times": measure(*scenes[key], clock=clock)}
        if ask.get("memory"):
            got["peak"] = peak_bytes(*scenes[key][:3])
        print(json.dumps(got), flush=True)


class Worker:
    """A worker process running the ``dtviewer`` found first on ``path`` (None: this tree's)."""

    def __init__(self, path: str | None):
        env = dict(os.environ)
        if path is not None:
            env["PYTHONPATH"] = path + os.pathsep + env.get("PYTHONPATH", "")
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                                     cwd=tempfile.gettempdir())
        self.module = json.loads(self.proc.stdout.readline())["module"]

    def __call__(self, mode: str, N: int, memory: bool = False, clock: str = "cpu") -> dict:
        self.proc.stdin.write(json.dumps({"mode": mode, "N": N, "memory": memory, "clock": clock}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"the worker ({self.module}) stopped")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def base_tree(commit: str, folder: str) -> str:
    """``commit``'s ``dtviewer`` package, taken from git into ``folder``; its short hash."""
    short = subprocess.run(["git", "rev-parse", "--short", commit], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.strip()
    archive = subprocess.run(["git", "archive", short, "dtviewer"], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
    return short


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cards", type=int, nargs="+", default=[10, 100, 1000, 5000])
    ap.add_argument("--maps", nargs="+", default=["matched", "unmatched"], choices=["matched", "unmatched"])
    ap.add_argument("--base", default="a47d1e1^", help="the commit measured as the baseline ('none': no baseline)")
    ap.add_argument("--no-memory", action="store_true", help="skip the peak-memory set-up")
    ap.add_argument("--clock", choices=["cpu", "wall"], default="cpu",
                    help="time the process's CPU (default: steadier on a loaded machine) or the wall clock")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker()
    print(machine_load())
    with tempfile.TemporaryDirectory() as tmp:
        codes = {"new": Worker(None)}
        if args.base != "none":
            short = base_tree(args.base, tmp)
            codes["base"] = Worker(tmp)
            print(f"baseline: {args.base} = {short} ({codes['base'].module}); this tree: {codes['new'].module}")
        print(f"horse with N cards, 10 poses; {args.runs} runs, medians; {args.clock} time")
        for mode in args.maps:
            counts = [0] + args.cards
            times = {(c, N): [] for c in codes for N in counts}
            for r in range(args.runs):
                order = counts if r % 2 == 0 else counts[::-1]
                for N in order:
                    for c in (list(codes) if r % 2 == 0 else list(codes)[::-1]):
                        times[c, N].append(codes[c](mode, N, clock=args.clock)["times"])
            med = {key: [statistics.median(t[i] for t in v) for i in range(3)] for key, v in times.items()}
            print(f"\n{mode} cards: set-up s, per pose ms (pose()), per pose ms of a 10-pose sequence(); "
                  "x body: against the horse alone, same code")
            head = "".join(f"{h:>32s}" for h in ("set-up s", "pose ms", "sequence ms/pose"))
            print(f"  {'parts':>6s}{head}{'peak MiB':>14s}")
            sub = "".join(f"{'base':>8s}{'new':>8s}{'new/base':>9s}{'x body':>7s}" if "base" in codes else
                          f"{'':>8s}{'new':>8s}{'':>9s}{'x body':>7s}" for _ in range(3))
            print(f"  {'':6s}{sub}{'base':>7s}{'new':>7s}")
            for N in counts:
                cells = ""
                for i, unit in enumerate((1.0, 1000.0, 1000.0)):
                    new, body = med["new", N][i], med["new", 0][i]
                    if "base" in codes:
                        old = med["base", N][i]
                        cells += f"{old * unit:8.3g}{new * unit:8.3g}{new / old:9.2f}{new / body:7.2f}"
                    else:
                        cells += f"{'':8s}{new * unit:8.3g}{'':9s}{new / body:7.2f}"
                mem = ""
                if not args.no_memory:
                    mem = "".join(f"{codes[c](mode, N, True)['peak'] / 2 ** 20:7.0f}" if c in codes else f"{'':7s}"
                                  for c in ("base", "new"))
                print(f"  {N + 1:6d}{cells}{mem}")
        for w in codes.values():
            w.close()
    print(f"\n{machine_load()}")


if __name__ == "__main__":
    main()
