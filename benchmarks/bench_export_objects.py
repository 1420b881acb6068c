"""What carrying a target's OBJ objects costs a GLB and a USD export: the same grid of quads written
with ``o`` lines (20 objects, strips of rows, neighbours sharing a row of vertices) and without (the
baseline, one mesh), exported in the same run, the two alternating (plain, objects, plain, ...) so
a change of the machine's load falls on both; medians of --runs, objects / plain, of the time and
of the file's size.

Many objects (hair cards, props: thousands of ``o`` objects): ``--objects 1000,5000`` measures each
count in turn (a comma-separated list), an ``o`` line every ``faces / objects`` faces when there are
more objects than rows; ``--mesh camel`` writes the shared camel (21,887 vertices) split so into
objects instead of the grid.

    .venv/bin/python benchmarks/bench_export_objects.py [--size 101] [--frames 200] [--runs 5] [--format glb]
    .venv/bin/python benchmarks/bench_export_objects.py --objects 1000,5000 --size 301 --frames 20 [--mesh camel]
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

from _util import machine_load, shared_file


def grid_texts(size: int, objects: int) -> tuple[str, str]:
    """``(with o lines, without)``: a ``size`` x ``size`` grid of vertices, its quads in ``objects``
    strips of rows."""
    lines = [f"v {x} {y} 0" for y in range(size) for x in range(size)]
    if objects > size - 1:            # more objects than rows: a run of quads each
        quads = [f"f {y * size + x + 1} {y * size + x + 2} {(y + 1) * size + x + 2} {(y + 1) * size + x + 1}"
                 for y in range(size - 1) for x in range(size - 1)]
        return split_text(lines, quads, objects)
    faces, per = [], max(1, (size - 1) // objects)
    for y in range(size - 1):
        if y % per == 0:
            faces.append(f"o part{y // per}")
        for x in range(size - 1):
            a = y * size + x + 1
            faces.append(f"f {a} {a + 1} {a + size + 1} {a + size}")
    plain = [f for f in faces if not f.startswith("o ")]
    return "\n".join(lines + faces) + "\n", "\n".join(lines + plain) + "\n"


def split_text(vertices: list[str], faces: list[str], objects: int) -> tuple[str, str]:
    """``(with o lines, without)`` of an OBJ's ``v`` and ``f`` lines: an ``o`` line every
    ``ceil(faces / objects)`` faces (``objects`` objects, the last maybe smaller)."""
    per = -(-len(faces) // objects)
    with_o = []
    for k, f in enumerate(faces):
        if k % per == 0:
            with_o.append(f"o card{k // per}")
        with_o.append(f)
    return "\n".join(vertices + with_o) + "\n", "\n".join(vertices + faces) + "\n"


def camel_texts(objects: int) -> tuple[str, str]:
    """The shared camel's vertices and faces, split into ``objects`` objects (:func:`split_text`)."""
    from dtviewer.core.meshio import load_mesh

    m = load_mesh(shared_file("camel-reference.obj"), validate=False)
    vertices = [f"v {x!r} {y!r} {z!r}" for x, y, z in m.vertices.tolist()]
    faces = [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in m.faces.tolist()]
    return split_text(vertices, faces, objects)


def measure(args, tmp: Path, objects: int) -> None:
    from dtviewer.core.export import export_sequence
    from dtviewer.core.meshio import load_mesh
    from dtviewer.core.progress import run

    with_o, without = camel_texts(objects) if args.mesh == "camel" else grid_texts(args.size, objects)
    (tmp / "objects.obj").write_text(with_o)
    (tmp / "plain.obj").write_text(without)
    meshes = {k: load_mesh(tmp / f"{k}.obj", validate=False) for k in ("plain", "objects")}
    n, m = meshes["plain"].n_vertices, meshes["plain"].n_faces
    written = len(set(meshes["objects"].surface.face_objects.tolist()))
    X = meshes["plain"].vertices[None] + np.random.default_rng(0).normal(0, 0.01, (args.frames, n, 3))
    names = [f"p{i}" for i in range(args.frames)]
    times: dict[str, list[float]] = {k: [] for k in meshes}
    sizes: dict[str, int] = {}
    for r in range(args.runs):
        for k, mesh in meshes.items():
            out = tmp / f"out-{k}-{r}"
            start = time.perf_counter()
            run(export_sequence(out, X, mesh.faces, names, args.format, surface=mesh.surface,
                                reference=mesh.vertices))
            times[k].append(time.perf_counter() - start)
            sizes[k] = sum(f.stat().st_size for f in out.iterdir())
            shutil.rmtree(out)
    plain, many = statistics.median(times["plain"]), statistics.median(times["objects"])
    print(f"{args.format}: {args.mesh}, {n} vertices, {m} triangles, {args.frames} frames, {written} objects, "
          f"{args.runs} runs: one mesh {plain:.2f} s, objects {many:.2f} s, ratio {many / plain:.2f}; "
          f"size {sizes['plain']} / {sizes['objects']} bytes, ratio {sizes['objects'] / sizes['plain']:.3f}",
          flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=101)
    ap.add_argument("--objects", default="20", help="object counts, comma-separated (1000,5000)")
    ap.add_argument("--mesh", choices=["grid", "camel"], default="grid")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--format", choices=["glb", "usd"], default="glb")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print(machine_load(), flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="dtviewer-bench-"))
    try:
        for objects in [int(k) for k in args.objects.split(",")]:
            measure(args, tmp, objects)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
