"""Rig mode on a big target: an uncached frame's first picture, against free-vertex mode, same run.

Run under an X display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_rig_preview.py [--subdivide 5] [--K 10]
        [--frames 12] [--runs 3]

The scene is bench_export_freeze.py's: the camel subdivided by ``--subdivide`` (5: 1.1 M
triangles) as source and target with the identity map, ``--frames`` bend poses, and a target rig of
``--K`` smooth bumps.  The target view has its interaction proxy.  Timed per jump: the slider set
to a frame not solved yet (caches emptied, the background pass off) -> the *first* picture of that
frame on screen in the target view (a preview on the proxy, or the full frame; painted, and the
event-loop pass that flushes it to the X server over) and -> its full frame on screen.  Modes,
alternating in one window (the sessions are built once each and kept, so a switch is an undo-like
reuse, not a rebuild): ``free`` (no rig: the timeline's transfer with its proxy preview, the
baseline), ``rig`` (the rig loaded, the target view shows v(d)) and, when the viewer previews rig
frames, ``rig, no preview`` (``PlaybackController.previews = False``).  Reported: the medians over
all jumps, each run's median, and the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _gui import bend_scene, scene_arguments, viewer_idle, viewer_on_thread  # noqa: E402
from _util import machine_load  # noqa: E402
from bench_export_freeze import bumps  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scene_arguments(ap, subdivide=5, frames=12, runs=3)
    ap.add_argument("--K", type=int, default=10)
    args = ap.parse_args(argv)

    from PySide6 import QtCore, QtWidgets

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    mesh, poses, corr = bend_scene(args.mesh, args.subdivide, args.frames)
    win, spin_until = viewer_on_thread(app, mesh, poses, corr, 3600.0)
    st, pb, view = win.state, win.playback, win.right
    spin_until(lambda: view.proxy is not None)
    spin_until(pb.preview_ready)
    free_session = pb.session
    rig = bumps(mesh.vertices, args.K)
    t0 = time.perf_counter()
    st.set_rig(rig, {"path": "bench"})
    spin_until(lambda: win.rig_panel.rig_session() is not None)
    rig_build = time.perf_counter() - t0
    rig_session = pb.session
    spin_until(lambda: viewer_idle(win))

    renders: list[tuple[float, int | None, bool]] = []     # (time on screen, frame, a preview?)

    def presented():
        shown, preview, previewing = pb.shown, pb.preview, view.previewing
        QtCore.QTimer.singleShot(0, lambda: renders.append(
            (time.perf_counter(), preview if previewing else shown, previewing)))

    view.presented.connect(presented)

    def empty_caches():
        spin_until(lambda: pb.shown == pb.wanted or pb.wanted is None)
        for s in (free_session, rig_session):
            s.cache.clear()
            s.normals.clear()
        rig_session.weights[:] = np.nan
        rig_session.fit[:] = np.nan

    modes = ["free", "rig"]
    can_preview = hasattr(rig_session, "preview_frame")
    if can_preview:
        modes.append("rig, no preview")
    rng = np.random.default_rng(0)
    out = {m: {"first": [], "full": [], "runs": []} for m in modes}
    for r in range(args.runs):
        for mode in (modes if r % 2 == 0 else modes[::-1]):
            st.set_rig(None if mode == "free" else rig, None if mode == "free" else {"path": "bench"})
            spin_until(lambda: pb.session is (free_session if mode == "free" else rig_session))
            pb.previews = mode != "rig, no preview"
            if pb.previews and hasattr(pb.session, "proxy_transfer_iter"):
                spin_until(pb.preview_ready)
            win.timeline.slider.setValue(-1)
            spin_until(lambda: viewer_idle(win))
            empty_caches()
            firsts = []
            n_previews = len(pb.previewed)
            for k in rng.permutation(args.frames):
                k = int(k)
                n = len(renders)
                t = time.perf_counter()
                win.timeline.slider.setValue(k)
                spin_until(lambda: any(s == k and not p for _, s, p in renders[n:]))
                first = next(tt for tt, s, _ in renders[n:] if s == k) - t
                full = next(tt for tt, s, p in renders[n:] if s == k and not p) - t
                firsts.append(first)
                out[mode]["first"].append(first)
                out[mode]["full"].append(full)
                spin_until(lambda: viewer_idle(win))
            out[mode]["runs"].append(statistics.median(firsts))
            print(f"run {r + 1} {mode:16s}: first picture median {1000 * statistics.median(firsts):7.1f} ms "
                  f"({len(pb.previewed) - n_previews} previews drawn; load {os.getloadavg()[0]:.1f})", flush=True)
    pb.previews = True

    def ms(xs):
        return f"median {1000 * statistics.median(xs):7.1f} ms, p90 {1000 * np.percentile(xs, 90):7.1f} ms"

    print(machine_load())
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} triangles (source and target, identity map); "
          f"K = {args.K}; {args.frames} frames; proxy {view.proxy.n_faces} triangles; "
          f"rig session (subspace precompute) {rig_build:.1f} s")
    for mode in modes:
        rec = out[mode]
        print(f"{mode:16s}: first picture {ms(rec['first'])}; full frame {ms(rec['full'])}; "
              f"runs {', '.join(f'{1000 * x:.0f}' for x in rec['runs'])} ms ({len(rec['first'])} jumps)")
    free_first = statistics.median(out["free"]["first"])
    print(f"first picture, rig / free (median): {statistics.median(out['rig']['first']) / free_first:.2f}")
    if can_preview:
        print(f"first picture, rig without / with its preview (median): "
              f"{statistics.median(out['rig, no preview']['first']) / statistics.median(out['rig']['first']):.1f}")
    win.shutdown()
    win.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
