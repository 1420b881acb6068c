"""What a target's texture coordinates and materials cost: load_mesh, which reads them with the mesh
from the same bytes, against a baseline commit's (taken from git) load_mesh plus its read_surface,
which read the target file again at export and matched it to the mesh, in the same run.

On the camel (no attributes) and on the camel written with one vt per vertex, f v/vt corners, an
mtllib and a usemtl. The runs of the old and the new alternate (old, new, old, new, ...), so a
change of the machine's load falls on both; medians of --runs, new / old.

    .venv/bin/python benchmarks/bench_export_uv.py [--mesh camel-reference.obj] [--runs 9] [--baseline 884c26f]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from _util import ROOT, machine, shared_file

BASELINE = "884c26f"      # the last commit whose exports read the target file again


def baseline_module(commit: str, name: str, module: str):
    """``dtviewer/core/<module>.py`` of ``commit``, imported as ``dtviewer.core.<name>`` (its relative
    imports are this tree's modules)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:dtviewer/core/{module}.py"], check=True,
                         capture_output=True).stdout
    path = Path(tempfile.mkdtemp(prefix="dtviewer-bench-")) / f"{name}.py"
    path.write_bytes(src)
    spec = importlib.util.spec_from_file_location(f"dtviewer.core.{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def textured(path: Path, out: Path) -> Path:
    """``path`` with a vt per vertex, f v/vt corners, an mtllib and a usemtl."""
    lines = path.read_text().splitlines()
    v = [x for x in lines if x.startswith("v ")]
    f = [x for x in lines if x.startswith("f ")]
    vt = ["vt %.6f %.6f" % ((i % 100) / 100, (i // 100) / 300) for i in range(len(v))]
    faces = ["f " + " ".join(f"{c.split('/')[0]}/{c.split('/')[0]}" for c in x.split()[1:]) for x in f]
    out.write_text("\n".join(["mtllib skin.mtl", *v, *vt, "usemtl skin", *faces]) + "\n")
    return out


def alternating(calls: dict, runs: int) -> dict:
    """Median seconds of each of ``calls``, run one after another ``runs`` times."""
    times = {k: [] for k in calls}
    for _ in range(runs):
        for k, call in calls.items():
            t0 = time.perf_counter()
            call()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(t) for k, t in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", type=Path, default=None)
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--baseline", default=BASELINE)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from dtviewer.core.meshio import load_mesh

    old_meshio = baseline_module(args.baseline, "meshio_baseline_uv", "meshio")
    old_surface = baseline_module(args.baseline, "surface_baseline_uv", "surface")
    mesh_path = args.mesh or shared_file("camel-reference.obj")
    print(f"# bench_export_uv: {machine()}; median of {args.runs} alternating runs; baseline {args.baseline}; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'file':22s} {'old load':>9s} {'old read':>9s} {'old sum':>9s} {'new load':>9s} {'new/old load':>13s} "
          f"{'new/old sum':>12s}")
    with tempfile.TemporaryDirectory() as tmp:
        for path in (mesh_path, textured(mesh_path, Path(tmp) / "textured.obj")):
            old = old_meshio.load_mesh(path)
            new = load_mesh(path)
            assert np.array_equal(old.vertices, new.vertices) and np.array_equal(old.faces, new.faces)
            read = old_surface.read_surface(path, old.faces, old.n_vertices, old.vertices)
            if read is not None:          # the same attributes, read once
                assert np.array_equal(read.uv, new.surface.uv) and np.array_equal(read.uv_faces, new.surface.uv_faces)
                assert np.array_equal(read.face_materials, new.surface.face_materials)
            else:
                assert new.surface is None
            t = alternating({"old load": lambda: old_meshio.load_mesh(path),
                             "old read": lambda: old_surface.read_surface(path, old.faces, old.n_vertices,
                                                                          old.vertices),
                             "new load": lambda: load_mesh(path)}, args.runs)
            total = t["old load"] + t["old read"]
            print(f"{path.name:22s} {t['old load'] * 1e3:7.1f}ms {t['old read'] * 1e3:7.1f}ms {total * 1e3:7.1f}ms "
                  f"{t['new load'] * 1e3:7.1f}ms {t['new load'] / t['old load']:13.2f} "
                  f"{t['new load'] / total:12.2f}")


if __name__ == "__main__":
    main()
