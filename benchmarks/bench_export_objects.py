"""What carrying a target's OBJ objects costs a GLB and a USD export: the same grid of quads written
with ``o`` lines (20 objects, strips of rows, neighbours sharing a row of vertices) and without (the
baseline, one mesh), exported in the same run, the two alternating (plain, objects, plain, ...) so
a change of the machine's load falls on both; medians of --runs, objects / plain, of the time and
of the file's size.

    .venv/bin/python benchmarks/bench_export_objects.py [--size 101] [--frames 200] [--runs 5] [--format glb]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from _util import machine_load


def grid_texts(size: int, objects: int) -> tuple[str, str]:
    """``(with o lines, without)``: a ``size`` x ``size`` grid of vertices, its quads in ``objects``
    strips of rows."""
    lines = [f"v {x} {y} 0" for y in range(size) for x in range(size)]
    faces, per = [], max(1, (size - 1) // objects)
    for y in range(size - 1):
        if y % per == 0:
            faces.append(f"o part{y // per}")
        for x in range(size - 1):
            a = y * size + x + 1
            faces.append(f"f {a} {a + 1} {a + size + 1} {a + size}")
    plain = [f for f in faces if not f.startswith("o ")]
    return "\n".join(lines + faces) + "\n", "\n".join(lines + plain) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=101)
    ap.add_argument("--objects", type=int, default=20)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--format", choices=["glb", "usd"], default="glb")
    args = ap.parse_args()
    from dtviewer.core.export import export_sequence
    from dtviewer.core.meshio import load_mesh
    from dtviewer.core.progress import run

    warnings.simplefilter("ignore")
    tmp = Path(tempfile.mkdtemp(prefix="dtviewer-bench-"))
    try:
        with_o, without = grid_texts(args.size, args.objects)
        (tmp / "objects.obj").write_text(with_o)
        (tmp / "plain.obj").write_text(without)
        meshes = {k: load_mesh(tmp / f"{k}.obj", validate=False) for k in ("plain", "objects")}
        n = meshes["plain"].n_vertices
        X = meshes["plain"].vertices[None] + np.random.default_rng(0).normal(0, 0.01, (args.frames, n, 3))
        names = [f"p{i}" for i in range(args.frames)]
        times: dict[str, list[float]] = {k: [] for k in meshes}
        sizes: dict[str, int] = {}
        for r in range(args.runs):
            for k, m in meshes.items():
                out = tmp / f"out-{k}-{r}"
                start = time.perf_counter()
                run(export_sequence(out, X, m.faces, names, args.format, surface=m.surface, reference=m.vertices))
                times[k].append(time.perf_counter() - start)
                sizes[k] = sum(f.stat().st_size for f in out.iterdir())
                shutil.rmtree(out)
        plain, objects = statistics.median(times["plain"]), statistics.median(times["objects"])
        print(machine_load())
        print(f"{args.format}: {n} vertices, {args.frames} frames, {args.objects} objects, {args.runs} runs: "
              f"one mesh {plain:.2f} s, objects {objects:.2f} s, ratio {objects / plain:.2f}; "
              f"size {sizes['plain']} / {sizes['objects']} bytes, ratio {sizes['objects'] / sizes['plain']:.3f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
