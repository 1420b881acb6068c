"""Rig mode on the timeline: scrub latency driving a K = 76 rig, against free-vertex mode, same run.

Run under an X display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_rig_timeline.py [--scrubs 30] [--frames 60]

The scene is bench_subspace.py's: the face generator at high resolution (target 29,768 triangles,
source 20,000, another topology, the triangle map through the faces' shared parameter plane), a
source rig of the demo's 10 blendshapes plus 66 smooth bumps (K = 76) and the target rig built from
it by full transfer (Figure 7); the frames are random combinations of the source blendshapes.

One window; the measurements alternate: free-vertex mode (no rig: the timeline's transfer) and rig
mode (the rig loaded, the target view shows v(d), the weight-curves dock open), both with the
background cache pass off, so every jump is a frame not solved yet.  A jump is the slider moved to a
random frame -> that frame on screen in the target view (painted, and the event-loop pass that
flushes it to the X server over), the same stamp as bench_timeline.py.  Reported: median and 90th
percentile per mode and the ratio rig / free (goal: no slower, ratio <= 1).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _gui import open_viewer, spinner  # noqa: E402
from _util import machine, screen_report  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--K", type=int, default=76)
    ap.add_argument("--cells", type=int, default=122)
    ap.add_argument("--source-cells", type=int, default=100)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--scrubs", type=int, default=30, help="jumps per mode and round")
    ap.add_argument("--rounds", type=int, default=2, help="free / rig alternations")
    args = ap.parse_args(argv)

    from dataclasses import replace
    from types import SimpleNamespace

    from PySide6 import QtCore, QtWidgets

    sys.argv = [sys.argv[0]]
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_subspace as bs          # its scene builders (parses no options when imported like this)

    from dtviewer.core.meshio import Mesh, PoseSequence
    from dtviewer.core.subspace import build_target_rig
    from dtviewer.demos import face

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    rng = np.random.default_rng(0)
    sp_, tp_ = face.high_resolution(args.cells)
    sp_ = replace(sp_, grid=args.source_cells)
    tV, tF, tu, tv = face.face(tp_)
    target = Mesh(tV, tF, "target")
    source, srig, su, sv = bs.source_rig(sp_, args.K, rng)
    mapping = bs.param_map(np.stack([su, sv], 1), source.faces, np.stack([tu, tv], 1), target.faces)
    t0 = time.perf_counter()
    rig = build_target_rig(source, srig, target, mapping)
    rig_s = time.perf_counter() - t0
    W = rng.uniform(0.0, 0.6, (args.frames, args.K)) * (rng.uniform(size=(args.frames, args.K)) < 0.3)
    poses = PoseSequence(srig.evaluate(W), [f"f{k:03d}" for k in range(args.frames)], [None] * args.frames)
    corr = SimpleNamespace(pairs=mapping, deformed=source.vertices, report={})

    win = open_viewer(app, 900, persistent=False)
    screen = screen_report(win)
    st = win.state
    st.set_mesh("source", source)
    st.set_mesh("target", target)
    st.set_poses(poses, [])
    pb = win.playback
    pb.precompute = False
    st.set_correspondence(corr)
    renders: list[tuple[float, int | None]] = []
    win.right.presented.connect(lambda: QtCore.QTimer.singleShot(0, lambda s=pb.shown: renders.append(
        (time.perf_counter(), s))))
    spin_until = spinner(app, 2, 120.0)

    def scrub(frames) -> list[float]:
        out = []
        for k in frames:
            n = len(renders)
            t = time.perf_counter()
            win.timeline.slider.setValue(int(k))
            spin_until(lambda: any(s == k for _, s in renders[n:]))
            out.append(next(tt for tt, s in renders[n:] if s == k) - t)
        return out

    results = {"free": [], "rig": []}
    builds = {}
    for r in range(args.rounds):
        for mode in ("free", "rig"):
            st.set_rig(rig if mode == "rig" else None, {"path": "bench"} if mode == "rig" else None)
            win.timeline.slider.setValue(-1)
            t = time.perf_counter()
            if mode == "rig":
                spin_until(lambda: win.rig_panel.rig_session() is not None)
                pb.session.cache.clear()                 # every jump a frame not solved yet
                pb.session.weights[:] = np.nan
                pb.session.normals.clear()
            else:
                spin_until(lambda: pb.session is not None and not hasattr(pb.session, "rig"))
                pb.session.cache.clear()
                pb.session.normals.clear()
            builds.setdefault(mode, time.perf_counter() - t)
            app.processEvents()
            results[mode] += scrub(rng.permutation(args.frames)[: args.scrubs])

    def ms(xs):
        return f"median {1000 * statistics.median(xs):6.1f} ms, p90 {1000 * np.percentile(xs, 90):6.1f} ms"

    print(f"machine: {machine()} (shared with other work: compare the ratio, not the figures)")
    print(f"target {target.n_vertices} v / {target.n_faces} t; source {source.n_vertices} v / {source.n_faces} t; "
          f"K = {args.K}; {args.frames} frames; rig built in {rig_s:.1f} s; {screen}")
    print(f"session ready after: free {builds['free']:.2f} s, rig {builds['rig']:.2f} s "
          "(rig: the subspace precompute on top of the reused factorization)")
    print(f"scrub, uncached, free-vertex mode: {ms(results['free'])}  ({len(results['free'])} jumps)")
    print(f"scrub, uncached, rig mode        : {ms(results['rig'])}  ({len(results['rig'])} jumps)")
    print(f"ratio rig / free (median): {statistics.median(results['rig']) / statistics.median(results['free']):.2f}"
          "  (goal <= 1)")
    win.shutdown()
    win.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
