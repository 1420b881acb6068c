"""What reading a target's texture coordinates and materials costs an export: read_surface against
load_mesh of the same file, in the same run (medians of --runs), on the camel (no attributes: only
its bytes are scanned) and on the camel written with one vt per vertex and a material (parsed).

    python benchmarks/bench_export_uv.py [--mesh camel-reference.obj] [--runs 7]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings
from pathlib import Path

DATA = Path("/work/shared/data/horse-camel/camel-reference.obj")


def median_seconds(call, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def textured(path: Path, out: Path) -> Path:
    """``path`` with a vt per vertex, f v/vt corners, an mtllib and a usemtl."""
    lines = path.read_text().splitlines()
    v = [x for x in lines if x.startswith("v ")]
    f = [x for x in lines if x.startswith("f ")]
    vt = ["vt %.6f %.6f" % ((i % 100) / 100, (i // 100) / 300) for i in range(len(v))]
    faces = ["f " + " ".join(f"{c.split('/')[0]}/{c.split('/')[0]}" for c in x.split()[1:]) for x in f]
    out.write_text("\n".join(["mtllib skin.mtl", *v, *vt, "usemtl skin", *faces]) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", type=Path, default=DATA)
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from dtviewer.core import surface
    from dtviewer.core.meshio import load_mesh

    with tempfile.TemporaryDirectory() as tmp:
        for path in (args.mesh, textured(args.mesh, Path(tmp) / "textured.obj")):
            mesh = load_mesh(path)
            load = median_seconds(lambda: load_mesh(path), args.runs)
            read = median_seconds(lambda: surface.read_surface(path, mesh.faces, mesh.n_vertices), args.runs)
            fast = surface._obj_lines_fast
            surface._obj_lines_fast = lambda text: None          # the line-by-line reader alone
            try:
                lines = median_seconds(lambda: surface.read_surface(path, mesh.faces, mesh.n_vertices), args.runs)
            finally:
                surface._obj_lines_fast = fast
            print(f"{path.name}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; load_mesh {load * 1e3:.1f} ms, "
                  f"read_surface {read * 1e3:.1f} ms ({read / load:.2f} x load_mesh), line by line "
                  f"{lines * 1e3:.1f} ms ({lines / load:.2f} x)")


if __name__ == "__main__":
    main()
