"""OBJ reading of the paper's meshes: the fast reader with its line-by-line checks against the
reader as of a baseline commit (taken from git, which checked only totals), in the same run.

- ``parse``: :func:`parse_obj_fast` of a reference (vertices and faces parsed);
- ``pose``: the same with the reference's faces known (a pose of a sequence: vertices parsed, the
  face text compared);
- ``load_mesh``: the whole load, validation off;
- ``load_poses``: the ten horse poses against the horse reference;
- ``load_mesh quads+vt``: a quad grid with texture coordinates (read vectorized by the fast reader;
  up to da1de1b by the careful line reader, and before d343113 by trimesh then the polygons again
  in file order);
- ``load_poses quad poses``: four poses of that grid against it (the first pose's faces parsed,
  the others' face lines compared with it).

    .venv/bin/python benchmarks/bench_read_obj.py [--baseline 6765552] [--repeat 9] [--grid 300]

Prints the median of ``--repeat`` runs of each, old / new, and whether the results are the same
bit for bit.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import warnings
from pathlib import Path

import numpy as np

from _util import machine, shared_file, timed
from bench_read import baseline_meshio


def same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if hasattr(a, "faces"):                          # a Mesh
        return same(a.vertices, b.vertices) and same(a.faces, b.faces)
    if hasattr(a, "vertices"):                       # a PoseSequence
        return same(a.vertices, b.vertices) and a.names == b.names
    return a == b


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default="6765552")
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--grid", type=int, default=300, help="vertices on a side of the quad grid")
    args = ap.parse_args()
    from dtviewer.core import meshio

    old = baseline_meshio(args.baseline, "meshio_baseline_obj")
    horse, camel = shared_file("horse-reference.obj"), shared_file("camel-reference.obj")
    poses = [shared_file(f"horse-{k:02d}.obj") for k in range(1, 11)]
    print(f"# bench_read_obj: {machine()}; median of {args.repeat} runs; baseline meshio at {args.baseline}; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'what':28s} {'old ms':>8s} {'new ms':>8s} {'old/new':>8s}")
    rows = []
    for path in (horse, camel):
        data = path.read_bytes()
        known_old = old.parse_obj_fast(data)
        known_new = meshio.parse_obj_fast(data)
        rows += [(f"parse {path.name}", lambda m, d=data: m.parse_obj_fast(d)),
                 (f"pose {path.name}", lambda m, d=data, k=(known_old, known_new):
                  m.parse_obj_fast(d, ((k[0] if m is old else k[1])[2], (k[0] if m is old else k[1])[1]))),
                 (f"load_mesh {path.name}", lambda m, p=path: m.load_mesh(p, validate=False))]
    # a quad grid with texture coordinates (what the fast reader leaves: the careful reader, which
    # replaced trimesh plus a second reading in file order)
    n = args.grid
    ij = np.arange(n * n).reshape(n, n)
    quads = np.stack([ij[:-1, :-1], ij[:-1, 1:], ij[1:, 1:], ij[1:, :-1]], -1).reshape(-1, 4) + 1
    grid = np.c_[np.indices((n, n)).reshape(2, -1).T * 0.01, np.zeros(n * n)]
    quad_path = Path(tempfile.mkdtemp(prefix="dtviewer-bench-")) / "quads.obj"
    quad_path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in grid.tolist()) + "vt 0 0\n"
                         + "".join("f %d/1 %d/1 %d/1 %d/1\n" % tuple(q) for q in quads.tolist()))
    rows.append((f"load_mesh {len(quads)} quads+vt", lambda m: m.load_mesh(quad_path, validate=False)))
    quad_poses = []
    for k in range(4):
        pose = quad_path.with_name(f"quads-pose{k}.obj")
        moved = grid + [0, 0, 0.001 * (k + 1)]
        pose.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in moved.tolist()) + "vt 0 0\n"
                        + "".join("f %d/1 %d/1 %d/1 %d/1\n" % tuple(q) for q in quads.tolist()))
        quad_poses.append(pose)
    quad_old, quad_new = old.load_mesh(quad_path), meshio.load_mesh(quad_path)
    rows.append((f"load_poses 4 quad poses", lambda m: m.load_poses(quad_poses, quad_old if m is old else quad_new)))
    ref_old, ref_new = old.load_mesh(horse), meshio.load_mesh(horse)
    rows.append(("load_poses 10 horse poses", lambda m: m.load_poses(poses, ref_old if m is old else ref_new)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for label, run in rows:
            t_new, t_old = [], []
            for _ in range(args.repeat):           # alternated, so that the machine's load hits both
                t_new.append(timed(lambda: run(meshio), 1)[0])
                t_old.append(timed(lambda: run(old), 1)[0])
            got, want = run(meshio), run(old)
            t_new, t_old = statistics.median(t_new), statistics.median(t_old)
            print(f"{label:28s} {1e3 * t_old:8.2f} {1e3 * t_new:8.2f} {t_old / t_new:8.2f}"
                  + ("" if same(got, want) else "  RESULTS DIFFER"))


if __name__ == "__main__":
    main()
