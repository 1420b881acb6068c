"""Export freeze benchmark: the event loop's longest stall while the export dialog exports.

Run under an X display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_export_freeze.py \
        [--mesh camel --subdivide 4] [--frames 4] [--runs 3] [--modes thread,process] [--pins N] [--rig K]

The export dialog factorizes on its own when it cannot reuse the timeline's factor (here: never,
as when the frame count leaves a short last batch).  On its worker thread, CHOLMOD's call keeps
the interpreter locked, so the window cannot repaint or take input; above
``$DTVIEWER_PROCESS_ABOVE`` triangles the whole export runs in a child process in step with the
dialog (:mod:`dtviewer.core.export_process`).  This script opens the viewer with ``--mesh``
subdivided by ``--subdivide`` as source and target (the identity correspondence, ``--frames``
bend poses), lets the timeline build its session (not measured), then for each mode exports every
frame as OBJ into a fresh folder while a ``QTimer`` at 10 ms stamps every pass of the event loop:

- ``thread``: ``DTVIEWER_PROCESS_ABOVE`` above the mesh (the export on the dialog's worker
  thread, the baseline);
- ``process``: ``DTVIEWER_PROCESS_ABOVE=0`` (the export in a child process).

Figures per mode, median over ``--runs`` alternating runs: the longest gap between two timer
ticks from the click on Export to the dialog's end (what the user sees as a frozen window), the
sum of gaps over 100 ms, and the export's wall time; the ratio of the longest stalls; and whether
the two modes wrote the same bytes.

Measured (2 cores shared with three other users, ``--runs 3 --frames 4``)::

    camel by 5 (547,563 vertices, 1,095,350 triangles), load average 4.4-5.6:
    thread  : longest stall median  1911.1 ms (2527, 1911, 1884), gaps > 100 ms 3.05 s, export 10.02 s
    process : longest stall median    58.0 ms (135, 53, 58), gaps > 100 ms 0.00 s, export 13.54 s
    files of the two modes byte for byte equal: True (5 files)
    longest stall thread/process: 33.0x; export process/thread: 1.35x

    camel by 4 (350,423 vertices, 701,024 triangles), load average 4.1-5.6:
    thread  : longest stall median   755.9 ms (946, 756, 696), gaps > 100 ms 1.28 s, export 5.06 s
    process : longest stall median    39.7 ms (40, 40, 29), gaps > 100 ms 0.00 s, export 6.84 s
    longest stall thread/process: 19.0x; export process/thread: 1.35x

    camel by 5, ``--frames 24`` (the poses through /dev/shm), load average 6.7-7.3:
    thread  : longest stall median  3969.8 ms (6040, 3513, 3970), gaps > 100 ms 4.56 s, export 37.52 s
    process : longest stall median    41.2 ms (41, 107, 40), gaps > 100 ms 0.00 s, export 37.57 s
    files of the two modes byte for byte equal: True (25 files)
    longest stall thread/process: 96.4x; export process/thread: 1.00x

``--pins N``: N pins spread over the target, every other one following the source (the timeline's
session of them built first, not measured); ``click`` is the click's own work on the GUI thread.
The pins' positions were computed there, before the export's job started (the "follow" pins'
nearest-vertex search and the meshes' sizes; each frame's positions then take microseconds); they
are now computed by the job on its worker thread.  Camel by 5, ``--frames 8 --runs 3 --modes process
--pins 8``, this script run on the tree before (``PYTHONPATH`` at a ``git archive`` of it) and after,
one after the other, load average 6.0-9.5::

    before: click median 247.5 ms (532, 248, 220), longest stall median 252.3 ms (534, 252, 223)
    after : click median   0.5 ms (0.5, 0.5, 0.4), longest stall median  38.5 ms (377, 39, 31)
            (the 377 ms of the first run came 14 s into the export, not at the click)

In rig mode the click computed the manifest's share of unmatched target triangles (a pass over the
target); the job computes it on its worker thread now.  ``--rig 10 --frames 4 --runs 2 --modes
process``, before and after one after the other, load average 11-17 (export times not comparable)::

    before: click median 163.9 ms (200, 128), longest stall median 173.7 ms (219, 128)
    after : click median  10.3 ms (19.6, 0.9), longest stall median  85.2 ms (102, 68)

``--rig K``: the export in rig mode (``dtviewer transfer --target-basis``'s files) with a target rig
of K smooth bumps (the timeline's rig session built first, not measured); camel by 5,
``--frames 4 --runs 2``, load average 1.1-2.8 (the rig export does not freeze the thread: the
subspace precompute mostly releases the interpreter)::

    --rig 10: thread  : longest stall median    86.8 ms (90, 84), gaps > 100 ms 0.00 s, export 24.70 s
              process : longest stall median    85.0 ms (81, 89), gaps > 100 ms 0.00 s, export 27.59 s
              files of the two modes byte for byte equal: True (7 files)
    --rig 20: thread  : longest stall median    94.7 ms (92, 97), gaps > 100 ms 0.00 s, export 90.12 s
              process : longest stall median    80.1 ms (80, 80), gaps > 100 ms 0.00 s, export 95.67 s
              files of the two modes byte for byte equal: True (7 files)
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _gui import StallProbe, bend_scene, scene_arguments, stall_medians, viewer_idle, viewer_on_thread
from _util import machine_load


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scene_arguments(ap, subdivide=4, frames=4, runs=3)
    ap.add_argument("--modes", default="thread,process")
    ap.add_argument("--pins", type=int, default=0, metavar="N",
                    help="N pins spread over the target, every other one following the source")
    ap.add_argument("--rig", type=int, default=0, metavar="K",
                    help="export in rig mode: a target rig of K smooth bumps (0: the free export)")
    args = ap.parse_args(argv)
    modes = args.modes.split(",")

    from PySide6 import QtWidgets

    from dtviewer.app import export_dialog

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    n = args.frames
    mesh, poses, corr = bend_scene(args.mesh, args.subdivide, n)
    # the dialog factorizes on its own (the timeline's factor is not reused)
    export_dialog.ExportDialog.current_transfer = lambda self: None

    win, spin_until = viewer_on_thread(app, mesh, poses, corr, 3600.0)
    st = win.state
    if args.pins:
        for i, v in enumerate(np.linspace(0, mesh.n_vertices - 1, args.pins).astype(int)):
            st.pins.add(int(v), "follow" if i % 2 else "reference")
        spin_until(lambda: st.result("transfer") is not None)     # the timeline's new session (not measured)
        spin_until(lambda: viewer_idle(win))
    if args.rig:
        st.set_rig(bumps(mesh.vertices, args.rig), {"path": "bench"})
        spin_until(lambda: win.rig_panel.rig_session() is not None)    # the timeline's (not measured)
        spin_until(lambda: viewer_idle(win))

    probe = StallProbe(10)
    results: dict[str, list[dict]] = {m: [] for m in modes}
    root = Path(tempfile.mkdtemp(prefix="bench-export-"))
    written: dict[str, dict[str, bytes]] = {}
    for run in range(args.runs):
        for mode in modes:
            os.environ["DTVIEWER_PROCESS_ABOVE"] = "0" if mode == "process" else str(10 * mesh.n_faces)
            out = root / f"{mode}-{run}"
            d = win.export_dialog()
            d.format.setCurrentText("obj")
            d.first.setValue(1)
            d.last.setValue(n)
            d.folder.setText(str(out))
            d.extras.setChecked(False)
            d.rig_mode.setChecked(bool(args.rig))
            spin_until(lambda: True)
            probe.ticks.clear()
            t0 = time.perf_counter()
            d.export_button.click()
            click = time.perf_counter() - t0             # the click's own work on the GUI thread
            spin_until(lambda: not d.exporter.busy)
            t1 = time.perf_counter()
            if d.outcome != "done":
                raise SystemExit(f"{mode}: {d.status.text()}")
            stamps, gaps = probe.gaps(t0, t1)
            results[mode].append(dict(stall=float(gaps.max()), long=float(gaps[gaps > 0.1].sum()), wall=t1 - t0,
                                      click=click))
            at = stamps[int(np.argmax(gaps))] - t0
            print(f"run {run + 1} {mode:8s}: click {1000 * click:6.1f} ms, longest stall {1000 * gaps.max():7.1f} ms "
                  f"(from {at:.2f} s), gaps > 100 ms "
                  f"sum {gaps[gaps > 0.1].sum():6.2f} s, export {t1 - t0:6.2f} s"
                  f" ({'in a child' if d.in_child else 'on the worker thread'})", flush=True)
            if run == 0:
                written[mode] = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
            d.close()
            spin_until(lambda: viewer_idle(win))
    probe.stop()
    win.shutdown()
    win.close()

    print(machine_load())
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} triangles (source and target, identity map), "
          f"{n} frames" + (f", {args.pins} pins" if args.pins else "") + (f", rig mode (K = {args.rig})" if args.rig else ""))
    med = stall_medians(results, "export")
    for mode, rs in results.items():
        print(f"{mode:8s}: the click's own work (GUI thread) median "
              f"{1000 * np.median([r['click'] for r in rs]):.1f} ms")
    if "thread" in written and "process" in written:
        print(f"files of the two modes byte for byte equal: {written['thread'] == written['process']} "
              f"({len(written['thread'])} files)")
    if "thread" in med and "process" in med:
        print(f"longest stall thread/process: {med['thread']['stall'] / med['process']['stall']:.1f}x; "
              f"export process/thread: {med['process']['wall'] / med['thread']['wall']:.2f}x")
    import shutil

    shutil.rmtree(root, ignore_errors=True)
    return 0


def bumps(V: np.ndarray, K: int):
    """A target rig of ``K`` smooth bumps on ``V (n, 3)`` (Gaussians of 15 % of the diagonal around
    random vertices, each moving along its own direction by up to 5 % of the diagonal)."""
    from dtviewer.core.subspace import TargetBasis

    rng = np.random.default_rng(0)
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    B = np.empty((K,) + V.shape)
    for k in range(K):
        w = np.exp(-((V - V[rng.integers(len(V))]) ** 2).sum(axis=1) / (0.15 * diag) ** 2)
        B[k] = w[:, None] * (0.05 * diag * rng.normal(size=3))
    return TargetBasis(V.copy(), B, [f"bump-{k:02d}" for k in range(K)])


if __name__ == "__main__":
    raise SystemExit(main())
