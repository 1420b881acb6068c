"""Timeline benchmark: scrub latency and playback rate, horse -> camel.

Run under an X display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_timeline.py [--frames 90] [--scrubs 40] [--seconds 3] [--canvas image|gl|both]
        [--mesh camel --subdivide 5] [--runs 3]

``--mesh NAME`` (``horse``/``camel`` from the shared data, or an OBJ path) with ``--subdivide S``
(tests/meshes.py ``subdivide``; ``camel`` by 5: 1.1 M triangles) measures a big mesh instead: it
is both the source and the target, with the identity correspondence (every triangle onto
itself; no markers), and the poses are ``--frames`` (default 12 then) smooth bends of it.  What is
measured is the viewer drawing 1 M-triangle frames on both views; the transfer's own cost at that
size is ``benchmarks/bench_scale.py``'s.

Set-up (not timed): a window with the horse and camel references, the 107
markers, the correspondence computed once (``correspond``), and a source
sequence of ``--frames`` poses blended linearly between the 10 horse poses.

Figures:

- scrub, uncached: slider moved to a random frame whose transfer is not
  cached (precompute off) -> the frame on screen in the target view (painted, and the
  event-loop pass that flushes it to the X server over)
  (median and 90th percentile over ``--scrubs`` jumps; goal 50 ms);
- on a big target (``--mesh``; the target view has an interaction proxy), the same uncached
  scrub split in two: slider moved -> *something* on screen (the proxy-level preview,
  :mod:`dtviewer.core.proxy_transfer`) and -> the full frame on screen, for jumps (``setValue``)
  and for a drag (the slider held, moved frame to frame, each step waiting for its first picture;
  then released, waiting for the full frame), ``--runs`` times with the cache emptied before
  each, alternating with the baseline in the same window: the same scrubs without the preview
  (``PlaybackController.previews = False``: the code before it, every picture a full frame);
  medians over all jumps, and each run's median;
- scrub, cached: the same once every frame is cached;
- playback at 30 fps and at 120 fps requested (the maximum), frames cached:
  distinct frames put on screen per second over ``--seconds`` (goal >= 30);
- baseline in the same run: the straightforward way to draw a frame — the target's
  actor rebuilt (``MeshView.set_mesh`` with the frame, markers redrawn), both views
  rendered and the window composed — instead of the in-place update; and the
  uncached scrub done synchronously (solve on the GUI thread + rebuild).

The measurements start once the neutral-pose check (rerun after the
correspondence changes, on a Python worker that competes for the GIL) is idle.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _util import machine, screen_report, shared_file


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--scrubs", type=int, default=40)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--markers", choices=("labels", "glyphs", "off"), default="labels",
                    help="marker display during the run: glyphs with labels (default), glyphs only, hidden")
    ap.add_argument("--canvas", choices=("image", "gl", "both"), default="both",
                    help="how the views draw (dtviewer.app.canvas): off-screen image, GL widget, or both "
                         "one after the other in this run (default, with their ratio)")
    ap.add_argument("--mesh", default=None, help="a big mesh instead of horse -> camel (see above)")
    ap.add_argument("--subdivide", type=int, default=1)
    ap.add_argument("--runs", type=int, default=3,
                    help="with --mesh: uncached-scrub runs per mode (preview on / off), alternating")
    args = ap.parse_args(argv)
    big = args.mesh is not None
    if big and "--frames" not in " ".join(argv or __import__("sys").argv):
        args.frames = 12

    import glob
    import tempfile

    from PySide6 import QtCore, QtWidgets

    from dtviewer.app.main_window import MainWindow
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import Mesh, PoseSequence, load_mesh, load_poses

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    if big:
        from types import SimpleNamespace

        from bench_gui import big_meshes

        horse, _ = big_meshes(f"{args.mesh},{args.mesh}", f"{args.subdivide},1")
        camel = horse
        markers = None
        V = bends(horse.vertices, args.frames)
        poses = PoseSequence(V, [f"bend-{k:03d}" for k in range(args.frames)], [None] * args.frames)
        t0 = time.perf_counter()
        # an object without hashes is taken as made for the current inputs (AppState.set_correspondence)
        corr = SimpleNamespace(pairs=np.repeat(np.arange(horse.n_faces)[:, None], 2, axis=1),
                               deformed=horse.vertices.copy(), report={}, params={})
        corr_s = time.perf_counter() - t0
    else:
        horse = load_mesh(shared_file("horse-reference.obj"))
        camel = load_mesh(shared_file("camel-reference.obj"))
        markers = load_markers(shared_file("horse-camel.cons"), horse.n_vertices, camel.n_vertices)
        base = load_poses(sorted(glob.glob(str(shared_file("horse-reference.obj").parent / "horse-[0-9]*.obj"))),
                          horse).vertices
        t = np.linspace(0, len(base) - 1, args.frames)
        i0 = np.minimum(np.floor(t).astype(int), len(base) - 2)
        w = (t - i0)[:, None, None]
        V = (1 - w) * base[i0] + w * base[i0 + 1]
        poses = PoseSequence(V, [f"blend-{k:03d}" for k in range(args.frames)], [None] * args.frames)
        t0 = time.perf_counter()
        corr = correspond(horse, camel, markers)
        corr_s = time.perf_counter() - t0

    def measure(canvas: str) -> dict:
        """One window drawing through ``canvas``: the scrub and playback figures and the baselines."""
        win = MainWindow(state_dir=tempfile.mkdtemp(), canvas=canvas)
        win.ask_on_close = False
        win.interactive = False
        win.resize(1400, 820)
        win.show()
        app.processEvents()
        screen = screen_report(win)
        st = win.state
        st.set_mesh("source", horse)
        st.set_mesh("target", camel)
        st.set_poses(poses, [])
        if markers is not None:
            st.set_markers(markers)
        win.set_show_labels(args.markers == "labels")
        win.set_show_markers(args.markers != "off")
        app.processEvents()

        view = win.right
        pb = win.playback
        # (time on screen, frame shown): stamped when the event-loop pass that painted the target view
        # is over (the paint flushed to the X server; for the GL canvas, after the window's swap)
        renders: list[tuple[float, int | None]] = []

        previews: list[tuple[float, int | None]] = []       # the same for the proxy-level previews
        drawn: list[tuple[float, int]] = []                  # (time, index) a full frame went into the view
        pb.frameDrawn.connect(lambda i: drawn.append((time.perf_counter(), i)))

        def presented():
            shown, preview = pb.shown, pb.preview
            QtCore.QTimer.singleShot(0, lambda: renders.append((time.perf_counter(), shown)))
            if preview is not None and view.previewing:
                QtCore.QTimer.singleShot(0, lambda: previews.append((time.perf_counter(), preview)))

        view.presented.connect(presented)

        # Wait the way the application does: blocked in the event loop (no busy polling, which would
        # hold the GIL against the solver thread and take a core from the software rasterizer).
        waker = QtCore.QTimer()
        waker.start(2)

        def wait_events():
            app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.WaitForMoreEvents)

        def spin_until(cond, timeout=30.0):
            end = time.monotonic() + timeout
            while not cond() and time.monotonic() < end:
                wait_events()
            if not cond():
                raise SystemExit("timed out")

        def scrub(frames) -> list[float]:
            out = []
            for k in frames:
                n = len(renders)
                t0 = time.perf_counter()
                win.timeline.slider.setValue(int(k))
                spin_until(lambda: any(s == k for _, s in renders[n:]), timeout=600 if big else 30)
                out.append(next(t for t, s in renders[n:] if s == k) - t0)
            return out

        def first_drawn(k, n_r, n_p):
            """Time the first picture of frame ``k`` (full or preview) was on screen, after the
            ``n_r``-th full and ``n_p``-th preview stamps; None if none yet."""
            ts = [t for t, s in renders[n_r:] if s == k] + [t for t, s in previews[n_p:] if s == k]
            return min(ts) if ts else None

        def empty_cache():
            spin_until(lambda: pb.shown == pb.wanted or pb.wanted is None, timeout=600)
            pb.session.cache.clear()
            pb.session.normals.clear()

        def scrub_split(frames) -> dict:
            """Uncached scrubs with the preview on and off (the baseline), alternating runs."""
            out = {m: {"first": [], "full": [], "drag": [], "drag_full": [], "runs": []} for m in ("on", "off")}
            for r in range(args.runs):
                for mode in (("on", "off") if r % 2 == 0 else ("off", "on")):
                    pb.previews = mode == "on"
                    rec = out[mode]
                    # jumps: slider set to an uncached frame
                    empty_cache()
                    firsts = []
                    for k in frames:
                        n_r, n_p = len(renders), len(previews)
                        t0 = time.perf_counter()
                        win.timeline.slider.setValue(int(k))
                        spin_until(lambda: any(s == k for _, s in renders[n_r:]), timeout=600)
                        full = next(t for t, s in renders[n_r:] if s == k) - t0
                        firsts.append(first_drawn(k, n_r, n_p) - t0)
                        rec["first"].append(firsts[-1])
                        rec["full"].append(full)
                    rec["runs"].append(statistics.median(firsts))
                    # a drag: held, frame to frame, each step until its first picture; then released
                    empty_cache()
                    slider = win.timeline.slider
                    slider.setSliderDown(True)
                    # every frame once, ending on one other than the frame shown before (whose
                    # stale ``shown`` would otherwise stamp its first present as its full frame)
                    order = [int(k) for k in list(frames[1:]) + [frames[0]]]
                    for k in order:
                        n_r, n_p, n_d = len(renders), len(previews), len(drawn)
                        t0 = time.perf_counter()
                        slider.setValue(k)
                        spin_until(lambda: first_drawn(k, n_r, n_p) is not None, timeout=600)
                        rec["drag"].append(first_drawn(k, n_r, n_p) - t0)
                    # the last step's full frame (from that step's move), after the release
                    slider.setSliderDown(False)
                    spin_until(lambda: any(i == order[-1] for _, i in drawn[n_d:]), timeout=600)
                    t_draw = next(t for t, i in drawn[n_d:] if i == order[-1])
                    spin_until(lambda: any(t > t_draw and s == order[-1] for t, s in renders[n_r:]), timeout=600)
                    rec["drag_full"].append(next(t for t, s in renders[n_r:] if t > t_draw and s == order[-1]) - t0)
            pb.previews = True
            # the proxy frame's own cost, on the GUI thread
            cost = []
            for k in frames[:10]:
                t0 = time.perf_counter()
                pb.session.proxy_frame(int(k))
                cost.append(time.perf_counter() - t0)
            out["proxy_frame"] = cost
            # the full pose's cost for the ratio (same thread, same load), and the preview's distance
            # from the full frame at the proxy vertices its triangles use
            full = []
            for k in frames[:3]:
                t0 = time.perf_counter()
                pb.session.transfer.pose(poses.vertices[int(k)])
                full.append(time.perf_counter() - t0)
            out["full_pose"] = full
            px = view.proxy
            used = np.zeros(px.n_vertices, bool)
            used[px.faces.ravel()] = True
            diag = float(np.linalg.norm(np.ptp(camel.vertices, axis=0)))
            dist = [np.linalg.norm(pb.session.proxy_frame(k) - X[px.vertex_map], axis=1)[used] / diag
                    for k, X in pb.session.cache.items()]
            out["distance"] = (float(np.mean([d.mean() for d in dist])), float(max(d.max() for d in dist)), len(dist))
            out["proxy"] = (view.proxy.n_vertices, view.proxy.n_faces)
            out["proxy_build_s"] = pb.session.proxy_transfer.build_seconds
            return out

        rng = np.random.default_rng(0)
        pb.precompute = False
        st.set_correspondence(corr)
        spin_until(lambda: pb.session is not None, timeout=1200 if big else 30)
        # the neutral-pose check reruns after the correspondence changes (a Python-heavy worker that
        # competes for the GIL): measure once it is done, as a user scrubbing a moment later would
        spin_until(lambda: not win.neutral_panel.busy, timeout=600 if big else 60)
        spin_until(lambda: all(getattr(v, "idle", True) for v in win.views.values()), timeout=600)
        jumps = rng.permutation(args.frames)[: args.scrubs]
        split = None
        if big:
            spin_until(pb.preview_ready, timeout=600)       # the proxy-level transfer is built
            split = scrub_split(jumps)
        uncached = scrub(jumps) if split is None else split["on"]["full"]
        assert pb.session.solves >= len(jumps)
        # cache everything, then scrub and play
        pb.precompute = True
        pb.loop.precompute(True)
        spin_until(lambda: len(pb.session.cache) == args.frames, timeout=1200 if big else 120)
        cached = scrub(rng.permutation(args.frames)[: args.scrubs])

        def play(fps: float) -> float:
            win.timeline.fps.setValue(int(fps))
            win.set_pose(0)
            app.processEvents()
            n = len(renders)
            win.timeline.play()
            end = time.perf_counter() + args.seconds
            while time.perf_counter() < end:
                wait_events()
            win.timeline.pause()
            shown = [s for _, s in renders[n:]]
            distinct = sum(1 for a, b in zip([None] + shown, shown) if a != b)
            span = renders[-1][0] - renders[n][0] if len(renders) > n + 1 else args.seconds
            return distinct / max(span, 1e-9)

        fps30 = play(30)
        fps_max = play(120)

        # Baselines, drawn the straightforward way: the target's actor rebuilt per frame (set_mesh,
        # markers redrawn), both views rendered synchronously, then Qt composes the window — the
        # same work on screen as a frame of the timeline; and the uncached scrub solved on the GUI thread.
        def rebuild(X, P):
            view.set_mesh(Mesh(X, camel.faces, name=camel.name), reset_camera=False)
            win.refresh_markers_now()
            win.left.set_points(P)
            view.render_now()
            win.left.render_now()
            app.processEvents()

        frames = [pb.session.cache[k] for k in range(args.frames)]
        count = min(4 if big else 30, args.frames)
        t0 = time.perf_counter()
        for k in range(count):
            rebuild(frames[k], poses.vertices[k])
        rebuild_fps = count / (time.perf_counter() - t0)
        T = pb.session.transfer
        sync = []
        for k in jumps[:3 if big else 10]:
            t0 = time.perf_counter()
            rebuild(T.pose(poses.vertices[k]), poses.vertices[k])
            sync.append(time.perf_counter() - t0)
        result = dict(screen=screen, build_s=pb.session.build_seconds, uncached=uncached, cached=cached, sync=sync,
                      fps30=fps30, fps_max=fps_max, rebuild_fps=rebuild_fps, split=split)
        win.shutdown()
        win.close()
        win.deleteLater()
        app.processEvents()
        return result

    canvases = ("image", "gl") if args.canvas == "both" else (args.canvas,)
    results = {c: measure(c) for c in canvases}

    def ms(xs):
        return f"median {1000 * statistics.median(xs):6.1f} ms, p90 {1000 * np.percentile(xs, 90):6.1f} ms"

    print(f"machine: {machine()}")
    print(f"markers: {args.markers}; {horse.name} ({horse.n_vertices} v, {horse.n_faces} triangles) -> "
          f"{camel.name} ({camel.n_vertices} v, {camel.n_faces} triangles), {args.frames} frames; "
          f"correspondence {corr_s:.2f} s (once)")
    for canvas, r in results.items():
        print(f"-- canvas {canvas} (transfer factorized in {r['build_s']:.2f} s on the worker); {r['screen']}")
        print(f"scrub, uncached     : {ms(r['uncached'])}   (goal 50 ms)")
        sp = r["split"]
        if sp is not None:
            on, off = sp["on"], sp["off"]
            print(f"  proxy {sp['proxy'][0]} vertices, {sp['proxy'][1]} triangles; its transfer built in "
                  f"{sp['proxy_build_s']:.2f} s; a proxy frame costs {ms(sp['proxy_frame'])} on the GUI thread, "
                  f"the full pose {ms(sp['full_pose'])} ({statistics.median(sp['full_pose']) / statistics.median(sp['proxy_frame']):.1f}x)")
            print(f"  preview vs full frame at the proxy's vertices: mean {100 * sp['distance'][0]:.3f} %, "
                  f"max {100 * sp['distance'][1]:.3f} % of the diagonal ({sp['distance'][2]} frames)")
            print(f"  uncached jump -> first picture : {ms(on['first'])}  (preview; goal 100 ms)")
            print(f"  uncached jump -> full frame    : {ms(on['full'])}")
            print(f"  baseline (no preview), jump    : {ms(off['first'])}  (the full frame is the first picture)")
            print(f"  drag step -> first picture     : {ms(on['drag'])}  (slider held)")
            print(f"  baseline drag step             : {ms(off['drag'])}")
            print(f"  drag, last step -> full frame  : {ms(on['drag_full'])}; baseline {ms(off['drag_full'])}")
            print(f"  per-run medians, jump -> first picture: preview "
                  f"{', '.join(f'{1000 * x:.1f}' for x in on['runs'])} ms; baseline "
                  f"{', '.join(f'{1000 * x:.1f}' for x in off['runs'])} ms")
            print(f"  ratio baseline/preview, first picture: jump "
                  f"{statistics.median(off['first']) / statistics.median(on['first']):.2f}x, drag "
                  f"{statistics.median(off['drag']) / statistics.median(on['drag']):.2f}x; full frame "
                  f"{statistics.median(on['full']) / statistics.median(off['full']):.2f} of the baseline's time")
        print(f"scrub, cached       : {ms(r['cached'])}")
        print(f"baseline scrub      : {ms(r['sync'])}   (solve on the GUI thread + actor rebuild)")
        print(f"playback @30 fps    : {r['fps30']:5.1f} frames/s on screen (goal >= 30)")
        print(f"playback @120 fps   : {r['fps_max']:5.1f} frames/s on screen (maximum)")
        print(f"baseline playback   : {r['rebuild_fps']:5.1f} frames/s (full actor rebuild per frame)")
        print(f"ratio in-place/rebuild playback: {r['fps_max'] / r['rebuild_fps']:.2f}x; "
              f"scrub baseline/uncached: {statistics.median(r['sync']) / statistics.median(r['uncached']):.2f}x")
    if len(results) == 2:
        a, b = results["image"], results["gl"]
        print(f"image canvas vs GL widget: playback {a['fps_max'] / b['fps_max']:.2f}x the frame rate, "
              f"uncached scrub {statistics.median(b['uncached']) / statistics.median(a['uncached']):.2f}x faster")
    return 0


def bends(V: np.ndarray, frames: int) -> np.ndarray:
    """``frames`` smooth poses of ``V (n, 3)``: a bend about the z axis growing along x, swinging."""
    V = np.asarray(V, np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    u = (V[:, 0] - lo[0]) / max(hi[0] - lo[0], 1e-12)              # 0 .. 1 along x
    c = (lo + hi) / 2
    out = np.empty((frames,) + V.shape)
    for k in range(frames):
        a = 0.5 * np.sin(2 * np.pi * k / max(frames, 1)) * (u - 0.5)    # radians, per vertex
        x, y = V[:, 0] - c[0], V[:, 1] - c[1]
        out[k, :, 0] = c[0] + np.cos(a) * x - np.sin(a) * y
        out[k, :, 1] = c[1] + np.sin(a) * x + np.cos(a) * y
        out[k, :, 2] = V[:, 2]
    return out


if __name__ == "__main__":
    raise SystemExit(main())
