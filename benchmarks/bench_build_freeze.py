"""Timeline freeze benchmark: the event loop's longest stall while the transfer session builds.

Run under an X display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_build_freeze.py \
        [--mesh camel --subdivide 5] [--runs 3] [--modes thread,process]

The timeline builds its :class:`~dtviewer.app.playback.TransferSession` (assembly and the CHOLMOD
factorization) on a worker thread; CHOLMOD keeps the interpreter locked for the whole
factorization, so the window cannot repaint or take input meanwhile.  Above
``$DTVIEWER_PROCESS_ABOVE`` triangles the factorization runs in a child process instead
(:mod:`dtviewer.core.factor_process`).  This script opens the viewer with ``--mesh`` subdivided by
``--subdivide`` as source and target (the identity correspondence, 2 bend poses; ``camel`` by 5:
1.1 M triangles), and for each mode builds the session anew (a changed transfer setting) while a
``QTimer`` at 10 ms stamps every pass of the event loop:

- ``thread``: ``DTVIEWER_PROCESS_ABOVE`` above the mesh (the factorization on the worker thread,
  the baseline);
- ``process``: ``DTVIEWER_PROCESS_ABOVE=0`` (the factorization in a child process).

Figures per mode, median over ``--runs`` alternating runs: the longest gap between two timer
ticks from the request to the session being ready (what the user sees as a frozen window), the
sum of gaps over 100 ms, and the build's wall time; the ratio of the longest stalls.

Measured (2 cores shared with three other users; camel by 5, 547,563 vertices, 1,095,350
triangles), the factor's child started when the matrix was ready (``factorize_in_child``; load
average 6.3-6.7, ``--runs 5``):

    thread  : longest stall median 3098 ms (3496, 2474, 2524, 3098, 3559), gaps > 100 ms 4.57 s, build 12.79 s
    process : longest stall median  261 ms (316, 244, 261, 294, 223), gaps > 100 ms 0.64 s, build 14.35 s
    longest stall thread/process: 11.9x; build process/thread: 1.12x

and with the child started before the assembly, so that its imports overlap it (the viewer's
``ChildFactorization``; load average 7.3-8.5, ``--runs 5``):

    thread  : longest stall median 2666 ms (2695, 3411, 2538, 2610, 2666), gaps > 100 ms 4.38 s, build 12.16 s
    process : longest stall median  399 ms (399, 349, 310, 428, 399), gaps > 100 ms 1.28 s, build 16.17 s
    frame 2 (pose()) through the child's factor vs the thread's: max difference 2.90e-15 of the diagonal
    longest stall thread/process: 6.7x; build process/thread: 1.33x

One run of the three side by side (``--runs 3``, load average 4.5-7.0): the late child 266 ms
(735, 223, 265) and a 15.05 s build, the early child 403 ms (633, 403, 293) and a 10.71 s build, the
thread 2180 ms and a 10.10 s build: the early start shortens the build; the stalls of both are of
the same size and vary with the load.  The stalls left are the transfer's own NumPy/SciPy steps on
the worker thread (assembly, the pose operators: 0.1-0.4 s each at this size), which hold the
interpreter as before; the child's round trip (its start, the matrix out, the factor's 635 MB of
arrays back through ``/dev/shm``) is what the build pays.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from _gui import StallProbe, bend_scene, stall_medians, viewer_idle, viewer_on_thread
from _util import machine


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="camel")
    ap.add_argument("--subdivide", type=int, default=5)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--modes", default="thread,process")
    args = ap.parse_args(argv)
    modes = args.modes.split(",")

    from PySide6 import QtWidgets

    from dtviewer.core.factor_process import ShippedFactor

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    mesh, poses, corr = bend_scene(args.mesh, args.subdivide, 2)

    win, spin_until = viewer_on_thread(app, mesh, poses, corr, 1800.0)
    st, pb = win.state, win.playback

    probe = StallProbe(10)
    results: dict[str, list[dict]] = {m: [] for m in modes}
    weight = st.transfer_settings.unmatched_weight
    frame: dict[str, np.ndarray] = {}
    for run in range(args.runs):
        for mode in modes:
            os.environ["DTVIEWER_PROCESS_ABOVE"] = "0" if mode == "process" else str(10 * mesh.n_faces)
            weight += 0.001                           # new inputs: a new session (the identity map
            spin_until(lambda: True)                  # matches every triangle, so the same system)
            probe.ticks.clear()
            t0 = time.perf_counter()
            st.set_transfer_settings(unmatched_weight=weight)
            spin_until(lambda: pb.session is not None and pb.session.unmatched_weight == weight)
            t1 = time.perf_counter()
            stamps, gaps = probe.gaps(t0, t1)
            child = pb.session.factor if isinstance(pb.session.factor, ShippedFactor) else None
            results[mode].append(dict(stall=float(gaps.max()), long=float(gaps[gaps > 0.1].sum()),
                                      wall=t1 - t0, child=child is not None))
            if run == 0:                              # the same frame from each mode's factor
                frame[mode] = pb.session.transfer.pose(poses.vertices[1])
            print(f"run {run + 1} {mode:8s}: longest stall {1000 * gaps.max():7.1f} ms, gaps > 100 ms "
                  f"sum {gaps[gaps > 0.1].sum():6.2f} s, build {t1 - t0:6.2f} s, factorization "
                  f"{pb.session.transfer.factorization_seconds:5.2f} s"
                  + (f" (in a child: {child.child_seconds:.2f} s factorizing, {child.ship_seconds:.2f} s "
                     "with the start and the arrays)" if child is not None else " (on the worker thread)"),
                  flush=True)
            spin_until(lambda: viewer_idle(win))
    probe.stop()
    win.shutdown()
    win.close()

    print(f"machine: {machine()}; load {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} triangles (source and target, identity map)")
    med = stall_medians(results, "build")
    if "thread" in frame and "process" in frame:
        from dtviewer.core.meshio import bbox_diagonal

        diff = np.abs(frame["thread"] - frame["process"]).max() / bbox_diagonal(mesh.vertices)
        print(f"frame 2 (pose()) through the child's factor vs the thread's: max difference {diff:.2e} "
              "of the bounding-box diagonal")
    if "thread" in med and "process" in med:
        print(f"longest stall thread/process: {med['thread']['stall'] / med['process']['stall']:.1f}x; "
              f"build process/thread: {med['process']['wall'] / med['thread']['wall']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
