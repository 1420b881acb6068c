"""Export child start-up benchmark: how long the export in a child process takes to start.

    python benchmarks/bench_export_start.py [--mesh camel --subdivide 5] [--frames 4] [--runs 5]
        [--modes files,pickled]

:func:`dtviewer.core.export_process.export_in_child` hands the child the meshes and the
correspondence (the dialog's extras on: the correspondence is written too).  ``files``: the big
arrays go through ``.npy`` files of the private folder, mapped by the child (``FILE_ABOVE``, the
default); ``pickled``: ``FILE_ABOVE`` above every array, so they are pickled into the child's start
as they were before.  A tree without ``FILE_ABOVE`` (an older checkout run with ``PYTHONPATH``) runs
as ``base``.  Per run, alternating modes: ``caller`` is the time until the generator's first item
(this process's work before the child runs on its own: the poses written, the inputs pickled or
written, the spawn, which waits while the child reads its start), ``first`` the time until the
child's first item of the export itself (the child started, its inputs unpickled, the first step of
the factorization); then the generator is closed (the child killed).  Medians, and the ratio of
the modes.

Measured (2 cores shared with three other users), camel by 5 (547,563 vertices, 1,095,350
triangles, source and target distinct: 109.5 MB of meshes and correspondence), identity map,
4 frames, ``--runs 5``, load average 3.8-4.6; the tree before (``base``, a ``git archive`` of it
with ``PYTHONPATH``) run before and after this one::

    base    : caller median   638.8 ms, child's first item median  1147.6 ms
    files   : caller median   150.6 ms, child's first item median  1357.2 ms
    pickled : caller median   504.7 ms, child's first item median  1556.3 ms
    pickled/files: caller 3.35x, child's first item 1.15x
    base    : caller median   783.1 ms, child's first item median  1520.0 ms

The caller's part of the start is 4-5x shorter; the child's first item comes about as soon (its
own start, importing NumPy, SciPy and the core, is most of it).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from _gui import bend_scene, scene_arguments


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scene_arguments(ap, subdivide=5, frames=4, runs=5)
    ap.add_argument("--modes", default="files,pickled")
    args = ap.parse_args(argv)

    from _util import machine_load

    from dtviewer.core import export_process
    from dtviewer.core.correspondence import Correspondence
    from dtviewer.core.export_process import PHASE, export_in_child

    mesh, poses, corr = bend_scene(args.mesh, args.subdivide, args.frames)
    corr = Correspondence(corr.pairs, corr.deformed, {}, "", "", "")
    default = getattr(export_process, "FILE_ABOVE", None)
    modes = args.modes.split(",") if default is not None else ["base"]
    sizes = mesh.vertices.nbytes * 2 + mesh.faces.nbytes * 2 + corr.pairs.nbytes + corr.deformed.nbytes
    root = Path(tempfile.mkdtemp(prefix="bench-export-start-"))
    results: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
    for run in range(args.runs):
        for mode in modes:
            if default is not None:
                export_process.FILE_ABOVE = default if mode == "files" else 1 << 62
            source = mesh.copy(name="src")        # distinct source and target, as in the viewer
            t0 = time.perf_counter()
            work = export_in_child(root / f"{mode}-{run}", mesh, poses.vertices, poses.names,
                                   prepare=((mesh, corr.pairs), dict(source=source, anchor="centroid")),
                                   fmt="obj", indices=list(range(len(poses))), correspondence=corr)
            caller = first = None
            for item in work:
                if caller is None:
                    caller = time.perf_counter() - t0
                if item.phase != PHASE:
                    first = time.perf_counter() - t0
                    break
            work.close()
            results[mode].append((caller, first))
            print(f"run {run + 1} {mode:8s}: caller {1000 * caller:7.1f} ms, child's first item {1000 * first:7.1f} ms",
                  flush=True)
    print(machine_load())
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} triangles (source and target), "
          f"{args.frames} frames; the meshes and the correspondence: {sizes / 1e6:.1f} MB")
    med = {}
    for mode, rs in results.items():
        med[mode] = (statistics.median(r[0] for r in rs), statistics.median(r[1] for r in rs))
        print(f"{mode:8s}: caller median {1000 * med[mode][0]:7.1f} ms, child's first item median "
              f"{1000 * med[mode][1]:7.1f} ms ({len(rs)} runs)")
    if "files" in med and "pickled" in med:
        print(f"pickled/files: caller {med['pickled'][0] / med['files'][0]:.2f}x, "
              f"child's first item {med['pickled'][1] / med['files'][1]:.2f}x")
    import shutil

    shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
