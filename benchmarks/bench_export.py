"""Export speed and size for a 24-frame transfer onto the camel (21,887 vertices).

24 smooth bend+twist poses of camel-reference.obj are transferred onto the
camel (identity map), then written in every format.  The baseline, in the
same run, is the lower bound for any writer: the same float32 vertex bytes
(24 x n x 3) written to one file with ``ndarray.tofile``.

    python benchmarks/bench_export.py [--runs 5]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import numpy as np

from _util import machine, shared_file, timed
from bench_transfer import camel_poses
from dtviewer.core.export import export_sequence, read_glb
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer


def folder_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.iterdir() if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    camel = load_mesh(shared_file("camel-reference.obj"))
    T = Transfer(camel, None, source=camel)
    result = np.stack([T.pose(P) for P in camel_poses(camel.vertices, 24)])
    names = [f"camel-{i:02d}" for i in range(len(result))]
    print(f"camel: {camel.n_vertices} vertices, {camel.n_faces} triangles; {len(result)} frames; {machine()}")
    tmp = Path(tempfile.mkdtemp(prefix="bench-export-"))
    try:
        raw = tmp / "raw.f32"
        t_raw, _, _ = timed(lambda: result.astype("<f4").tofile(raw), args.runs)
        rows = [("baseline: raw float32 tofile", t_raw, raw.stat().st_size)]
        cases = [("obj", {}), ("obj", {"normals": True}), ("ply", {}), ("npz", {}),
                 ("glb", {}), ("glb", {"normals": True})]
        for fmt, kw in cases:
            out = tmp / f"{fmt}{'-n' if kw else ''}"
            t, _, paths = timed(lambda: run(export_sequence(out, result, camel.faces, names, fmt, force=True,
                                                            reference=camel.vertices, **kw)), args.runs)
            rows.append((f"{fmt}{' + normals' if kw else ''} ({len(paths)} file{'s' * (len(paths) > 1)})",
                         t, folder_size(out)))
            if fmt == "glb" and not kw:
                g = read_glb(paths[0])
                err = np.abs(g.frames() - result).max()
        print(f"{'':34s}{'write s':>10s}{'MB':>10s}{'x raw time':>12s}")
        for label, t, size in rows:
            print(f"{label:34s}{t:10.3f}{size / 1e6:10.2f}{t / t_raw:12.1f}")
        glb_size = rows[5][2]
        print(f"GLB: {glb_size} bytes = {glb_size / 2**20:.2f} MiB; dense float32 deltas "
              f"{24 * camel.n_vertices * 12} bytes; max |read back - transferred| = {err:.2e}")
        print(f"medians over {args.runs} runs")
    finally:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
