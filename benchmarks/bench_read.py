"""PLY and OFF reading at about a million polygons: the element-at-a-time reader against the
reading it replaced, in the same run.

The baseline is ``dtviewer/core/meshio.py`` as of commit faa47df (taken from git): it read every
binary PLY record with struct, one after another, and read every PLY/OFF file with trimesh first
(polygon files then a second time, in file order, to be compared).  Both are timed on the same files:

- ``reader``: the PLY polygon reader alone (faces in file order), old record by record, new whole
  elements;
- ``load_mesh``: the whole load (validation off), old trimesh + reader, new the reader alone
  (trimesh for triangle files in the old one).

    .venv/bin/python benchmarks/bench_read.py [--polygons 1000000] [--repeat 5] [--baseline faa47df]

Prints the median of ``--repeat`` runs of each, and old / new.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from _util import ROOT, machine, timed

BASELINE = "faa47df"


def baseline_meshio(commit: str = BASELINE, name: str = "meshio_baseline"):
    """The meshio module of ``commit`` (default :data:`BASELINE`), imported from git as
    ``dtviewer.core.<name>``."""
    try:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:dtviewer/core/meshio.py"],
                             check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise SystemExit(f"the baseline needs the git history (commit {commit}): {exc}") from None
    path = Path(tempfile.mkdtemp(prefix="dtviewer-bench-")) / f"{name}.py"
    path.write_bytes(src)
    spec = importlib.util.spec_from_file_location(f"dtviewer.core.{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def polygons(rng, n_vertices: int, n_polygons: int, sizes) -> tuple[np.ndarray, np.ndarray]:
    """Corner counts and corners (consecutive vertices around a random start, no repeats)."""
    counts = rng.choice(np.asarray(sizes), n_polygons)
    starts = np.repeat(rng.integers(0, n_vertices - 8, n_polygons), counts)
    within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    return counts, starts + within


def write_ply(path: Path, V: np.ndarray, counts: np.ndarray, corners: np.ndarray, fmt: str) -> None:
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(counts)}\nproperty list uchar int vertex_indices\n"
            "end_header\n").encode()
    if fmt == "ascii":
        ends = np.cumsum(counts)
        lines = [" ".join(map(repr, v)) for v in V.astype(np.float32).tolist()]
        flat = corners.tolist()
        lines += [f"{n} " + " ".join(map(str, flat[e - n:e])) for n, e in zip(counts.tolist(), ends.tolist())]
        path.write_bytes(head + ("\n".join(lines) + "\n").encode())
        return
    o = "<" if fmt == "binary_little_endian" else ">"
    record = 1 + 4 * counts
    at = np.cumsum(record) - record                    # each record's length byte
    faces = np.ones(int(record.sum()), bool)
    faces[at] = False
    body = np.empty(len(faces), np.uint8)
    body[at] = counts
    body[faces] = corners.astype(o + "i4").view(np.uint8)
    path.write_bytes(head + V.astype(o + "f4").tobytes() + body.tobytes())


def write_off(path: Path, V: np.ndarray, counts: np.ndarray, corners: np.ndarray) -> None:
    ends = np.cumsum(counts)
    flat = corners.tolist()
    lines = [f"OFF\n{len(V)} {len(counts)} 0"] + [" ".join(map(repr, v)) for v in V.astype(np.float32).tolist()]
    lines += [f"{n} " + " ".join(map(str, flat[e - n:e])) for n, e in zip(counts.tolist(), ends.tolist())]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--polygons", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", default=BASELINE, help="the commit whose meshio is the baseline")
    args = ap.parse_args()
    from dtviewer.core import meshio

    old = baseline_meshio(args.baseline)
    rng = np.random.default_rng(0)
    n = args.polygons
    nv = n // 2 + 8
    V = rng.normal(size=(nv, 3)).astype(np.float32).astype(np.float64)
    work = Path(tempfile.mkdtemp(prefix="dtviewer-bench-read-"))
    cases = [("binary mixed 3-6 corners", "binary_little_endian", (3, 4, 5, 6), n),
             ("binary big-endian mixed", "binary_big_endian", (3, 4, 5, 6), n),
             ("binary quads", "binary_little_endian", (4,), n),
             ("binary triangles", "binary_little_endian", (3,), n),
             ("ascii mixed", "ascii", (3, 4, 5, 6), n // 4),
             ("OFF triangles", "off", (3,), n // 4)]
    print(f"# bench_read: {machine()}; median of {args.repeat} runs; baseline meshio at {args.baseline}")
    print(f"{'file':28s} {'polygons':>9s} {'what':10s} {'old s':>8s} {'new s':>8s} {'old/new':>8s}")
    for label, fmt, sizes, count in cases:
        counts, corners = polygons(rng, nv, count, sizes)
        path = work / ("mesh.off" if fmt == "off" else "mesh.ply")
        (write_off(path, V, counts, corners) if fmt == "off" else write_ply(path, V, counts, corners, fmt))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rows = []
            if fmt != "off":
                rows.append(("reader", lambda: old._read_ply_polygons(path), lambda: meshio._read_ply_polygons(path)))
            rows.append(("load_mesh", lambda: old.load_mesh(path, validate=False),
                         lambda: meshio.load_mesh(path, validate=False)))
            for what, run_old, run_new in rows:
                t_new, _, got = timed(run_new, args.repeat)
                t_old, _, want = timed(run_old, args.repeat)
                same = (all(np.array_equal(a, b) for a, b in zip(got, want)) if what == "reader" else
                        np.array_equal(got.faces, want.faces) and np.array_equal(got.vertices, want.vertices))
                print(f"{label:28s} {count:9d} {what:10s} {t_old:8.3f} {t_new:8.3f} {t_old / t_new:8.1f}"
                      + ("" if same else "  RESULTS DIFFER"))
        path.unlink()


if __name__ == "__main__":
    main()
