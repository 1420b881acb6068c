"""Cost of the parts' placement with many small parts (hair cards, eyelashes, buttons).

The horse (horse-reference.obj, read in place) gets ``N`` small separate cards (each a strip of 3
quads, 8 vertices, 6 triangles) floating just off its surface, each at its own surface point.
Two maps:

- ``matched``: a self-transfer (source = target, identity map): every card has pairs, so each one's
  own source motion against its host is measured as well;
- ``unmatched``: the source is the horse alone, the map the horse's triangles: the cards are parts
  the map does not reach (identity rows, ``unmatched_weight`` default), each following its host.

Per N: set-up (``Transfer(...)``), the ten horse poses one ``pose()`` at a time (per pose) and the
ten together by ``sequence()`` (per pose of the batch), median of ``--runs`` runs; the horse alone
(``N = 0``) measured in the same runs, alternating, is the baseline of the ratios.  Peak memory:
``tracemalloc``'s peak of one set-up (numpy's arrays are traced; the sparse factor's are not).

    python benchmarks/bench_placement.py [--runs 3] [--cards 10 100 1000 5000] [--maps matched unmatched]
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numpy as np

from _util import machine_load, shared_file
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


def measure(target, pairs, source, P):
    t0 = time.perf_counter()
    T = Transfer(target, pairs, source=source)
    setup = time.perf_counter() - t0
    each = []
    for X in P:
        t0 = time.perf_counter()
        T.pose(X)
        each.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in T.sequence(P):
        pass
    seq = (time.perf_counter() - t0) / len(P)
    return setup, statistics.median(each), seq


def peak_bytes(target, pairs, source) -> int:
    tracemalloc.start()
    Transfer(target, pairs, source=source)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cards", type=int, nargs="+", default=[10, 100, 1000, 5000])
    ap.add_argument("--maps", nargs="+", default=["matched", "unmatched"], choices=["matched", "unmatched"])
    ap.add_argument("--no-memory", action="store_true", help="skip the peak-memory set-up")
    args = ap.parse_args()
    print(machine_load())
    ref = shared_file("horse-reference.obj")
    horse = load_mesh(ref)
    poses = load_poses(sorted(ref.parent.glob("horse-[0-9]*.obj")), horse).vertices
    print(f"horse: {horse.n_vertices:,} vertices, {horse.n_faces:,} triangles; {len(poses)} poses; "
          f"{args.runs} runs, medians")
    for mode in args.maps:
        scenes = {N: scene(horse, poses, N, mode == "matched") for N in [0] + args.cards}
        times = {N: [] for N in scenes}
        for r in range(args.runs):
            order = list(scenes) if r % 2 == 0 else list(scenes)[::-1]
            for N in order:
                times[N].append(measure(*scenes[N]))
        med = {N: [statistics.median(t[i] for t in times[N]) for i in range(3)] for N in scenes}
        print(f"\n{mode} cards")
        print(f"  {'parts':>6s}{'set-up s':>10s}{'x body':>8s}{'pose ms':>9s}{'x body':>8s}"
              f"{'sequence ms/pose':>18s}{'x body':>8s}{'peak MiB':>10s}")
        s0, p0, q0 = med[0]
        for N in scenes:
            s, p, q = med[N]
            mem = "" if args.no_memory else f"{peak_bytes(*scenes[N][:3]) / 2 ** 20:10.0f}"
            print(f"  {N + 1:6d}{s:10.3f}{s / s0:8.2f}{1000 * p:9.1f}{p / p0:8.2f}{1000 * q:18.1f}{q / q0:8.2f}{mem}")
    print(f"\n{machine_load()}")


if __name__ == "__main__":
    main()
