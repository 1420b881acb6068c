"""GUI benchmark: open and draw horse -> camel; answer a hover, a pick and a marker drag on the camel.

Run under an X display, e.g.::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_gui.py [--repeat 3] [--picks 40] [--hovers 50]
        [--mesh horse,camel --subdivide 8,5] [--rotations 30]

``--mesh SOURCE,TARGET`` (``horse``/``camel`` from the shared data, or OBJ paths) with
``--subdivide S,T`` (tests/meshes.py ``subdivide``: every triangle cut into s^2, the original
vertices keep their indices, so the 107 markers stay valid) opens a big pair instead: ``8,5``
gives the horse 1.08 M and the camel 1.1 M triangles.  The subdivided meshes are written as OBJ
files to a temporary folder first (not timed), so "open" reads them as a user would.

Figures (median of several runs):

- open: a fresh window created, horse and camel references and the 75
  markers loaded, both views drawn (budget 3 s).  Baseline in the same run:
  reading the two OBJ files with ``load_mesh`` alone (the I/O floor).
- pick: a left click on the camel (press/release through Qt, picked with the
  cell locator, snapped to a vertex, marker state updated, glyphs redrawn,
  frame on screen) (budget 100 ms); also the click that commits a pair (both
  views redrawn).  Baseline: one frame of the camel view (render and paint).
- hover: a mouse move over the camel to another vertex -> the ring on that vertex painted on
  screen (the visible vertex nearest the cursor on screen is found, the 2-D overlay repainted; no
  3-D frame), median and worst of ``--hovers`` moves (goal 16 ms median under software GL).
  Also the picker alone (``pick_at``: screen-space snap with the visibility ray test).
- drag: a marker end dragged over the camel: each mouse move -> the landing vertex marked on
  screen; the release -> the marker moved (one undo step) and its glyph redrawn on screen.
- rotate: a left drag on the target view, ``--rotations`` mouse moves, each -> the rotated frame
  on screen (the camera interaction's frames; for a mesh above the interaction proxy's threshold
  these draw the proxy); then the frame after the drag's release once the view is idle (the full
  mesh again).  Baseline: one frame of the target view with the full mesh.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from _util import machine, screen_report, shared_file, timed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--picks", type=int, default=40)
    ap.add_argument("--hovers", type=int, default=50)
    ap.add_argument("--rotations", type=int, default=30)
    ap.add_argument("--mesh", default=None, help="SOURCE,TARGET: horse, camel or OBJ paths (default: the "
                                                "horse and camel references)")
    ap.add_argument("--subdivide", default="1,1", help="S,T: subdivide source and target (s^2 x triangles)")
    args = ap.parse_args(argv)

    import tempfile

    from PySide6 import QtWidgets
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    from dtviewer.app.main_window import MainWindow
    from dtviewer.core.meshio import load_mesh

    cons = shared_file("horse-camel.cons")
    workdir = tempfile.mkdtemp(prefix="dtviewer-bench-")
    horse, camel = mesh_files(args.mesh, args.subdivide, workdir)
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    state_dir = tempfile.mkdtemp(prefix="dtviewer-bench-")

    base, base_times, _ = timed(lambda: (load_mesh(horse), load_mesh(camel)), args.repeat)

    open_times = []
    window = None
    for i in range(args.repeat):
        if window is not None:
            window.shutdown()
            window.deleteLater()
            app.processEvents()
        t0 = time.perf_counter()
        window = MainWindow(state_dir=state_dir)
        window.ask_on_close = False
        window.resize(1400, 820)
        window.show()
        window.load_source(horse)
        window.load_target(camel)
        window.load_markers(cons)
        app.processEvents()
        window.render_all()
        open_times.append(time.perf_counter() - t0)
    open_med = statistics.median(open_times)
    src_mesh, tgt_mesh = window.state.source, window.state.target
    open_idle = idle_after_open(window, app)

    # picks: pixels of camel vertices facing the camera, spread over the mesh
    view = window.right
    view.render_now()
    cam = view.plotter.renderer.GetActiveCamera()
    direction = np.asarray(cam.GetDirectionOfProjection())
    from dtviewer.core.meshio import vertex_normals

    V = window.state.target.vertices
    facing = np.flatnonzero(vertex_normals(V, window.state.target.faces) @ direction < -0.7)
    rng = np.random.default_rng(0)
    # at least 24 pixels apart on screen: a click on (or beside) a marker selects it instead
    xy, _ = view.screen_points()
    chosen = []
    for v in rng.permutation(facing):
        if all(np.hypot(*(xy[v] - xy[c])) >= 24 for c in chosen):
            chosen.append(int(v))
        if len(chosen) == args.picks:
            break
    chosen = np.array(chosen)
    window.markers_panel.center.setChecked(False)     # keep the camera still between clicks
    window.state.set_markers(window.state.to_markers().__class__())   # start from no markers
    app.processEvents()
    window.render_all()
    painted = {side: 0 for side in window.views}
    for side, v in window.views.items():
        v.presented.connect(lambda side=side: painted.__setitem__(side, painted[side] + 1))

    def until_painted(sides, before):
        """Spin the event loop until every view in ``sides`` painted a new frame."""
        deadline = time.monotonic() + 10
        while any(painted[s] == before[s] for s in sides) and time.monotonic() < deadline:
            app.processEvents()

    pick_times, commit_times, pure_times, hits = [], [], [], 0
    for k, v in enumerate(chosen):
        pt = view.from_world(V[v])
        commit = k % 2 == 1
        if commit:                                # the source end is pending: this click commits
            window.state.pick("source", int(k))
        app.processEvents()
        window.render_all()
        app.processEvents()
        before = dict(painted)
        t0 = time.perf_counter()
        QTest.mouseClick(view.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, pt)
        # marker redraw, render and paint of every changed view
        until_painted(("source", "target") if commit else ("target",), before)
        (commit_times if commit else pick_times).append(time.perf_counter() - t0)
        if not commit:
            window.state.cancel_pick()
        t0 = time.perf_counter()
        got = view.pick_at(pt.x(), pt.y())
        pure_times.append(time.perf_counter() - t0)
        hits += got >= 0
    # hover: mouse moves from vertex to vertex (no button), until the ring is painted
    window.state.cancel_pick()
    app.processEvents()
    window.render_all()
    app.processEvents()
    hover_times, hover_pure, hover_hits, hover_same = [], [], 0, 0
    order = rng.choice(facing, size=min(args.hovers, len(facing)), replace=False)
    for v in order:
        pt = view.from_world(V[v])
        if view.pick_at(pt.x(), pt.y()) == view.hover_vertex:
            # the ring is already on the vertex this move snaps to: no new frame to wait for (this
            # was timed as the 10 s deadline, and read as a stall)
            hover_same += 1
            continue
        before = dict(painted)
        t0 = time.perf_counter()
        QTest.mouseMove(view.widget, pt)
        until_painted(("target",), before)
        hover_times.append(time.perf_counter() - t0)
        hover_hits += view.hover_vertex >= 0
        t0 = time.perf_counter()
        view.pick_at(pt.x(), pt.y())
        hover_pure.append(time.perf_counter() - t0)

    # drag: a marker on the camel dragged across it, then dropped
    st = window.state
    st.set_markers(st.to_markers().__class__())
    # from one vertex to another about 150 pixels away on screen
    a = int(order[0])
    far = np.abs(np.hypot(*(xy[facing] - xy[a]).T) - 150)
    b = int(facing[int(np.argmin(far))])
    st.add_marker(0, a)
    st.select(None)
    app.processEvents()
    window.render_all()
    app.processEvents()
    drag_moves, drops, moved = [], [], 0
    for k in range(args.repeat * 2):
        start, end = view.from_world(V[a]), view.from_world(V[b])
        QTest.mousePress(view.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, start)
        app.processEvents()
        for s in range(1, 21):
            before = dict(painted)
            was = view._drag["to"] if view._drag else None
            t0 = time.perf_counter()
            QTest.mouseMove(view.widget, start + (end - start) * (s / 20))
            if view._drag is None or view._drag["to"] == was:
                app.processEvents()
                continue                       # still over the same vertex: nothing new to show
            until_painted(("target",), before)
            drag_moves.append(time.perf_counter() - t0)
        before = dict(painted)
        t0 = time.perf_counter()
        QTest.mouseRelease(view.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, end)
        until_painted(("target",), before)
        drops.append(time.perf_counter() - t0)
        app.processEvents()
        moved += st.markers[0].target == b
        a, b = b, a                            # and back again

    def one_frame():
        before = dict(painted)
        view.render_now()
        until_painted(("target",), before)

    wait_idle(window, app)
    render_med, _, _ = timed(one_frame, 10)
    rotate, rotate_idle = rotate_frames(window, view, app, painted, until_painted, args.rotations)
    full_points = view.poly.n_points
    screen = screen_report(window)
    pick_med = statistics.median(pick_times)
    window.shutdown()

    print(f"machine: {machine()}; {screen}")
    print(f"source {src_mesh.name}: {src_mesh.n_vertices} vertices, {src_mesh.n_faces} triangles; "
          f"target {tgt_mesh.name}: {tgt_mesh.n_vertices} vertices, {tgt_mesh.n_faces} triangles")
    print(f"open source+target+markers, drawn: median {open_med:.2f} s over {args.repeat} "
          f"(runs {', '.join(f'{t:.2f}' for t in open_times)}); budget 3 s (5 s at 1 M triangles)")
    print(f"  baseline load_mesh x2: {base:.2f} s; ratio open/baseline {open_med / base:.2f}")
    print(f"  then until the views are idle (interaction proxies built, if any): {open_idle:.2f} s")
    rot_med = statistics.median(rotate)
    print(f"rotate the target view (left drag, move -> frame on screen): median {rot_med * 1000:.1f} ms, "
          f"p90 {np.percentile(rotate, 90) * 1000:.1f} ms, worst {max(rotate) * 1000:.1f} ms of {len(rotate)} moves; "
          f"goal 100 ms; {rotate_idle[1]} of {full_points} points drawn while rotating")
    print(f"  release -> full mesh back on screen when idle: {rotate_idle[0] * 1000:.0f} ms "
          f"(the idle delay included); ratio rotate frame / full frame {rot_med / render_med:.2f}")
    print(f"pick on the camel (click -> pending marker drawn): median {pick_med * 1000:.1f} ms, "
          f"max {max(pick_times) * 1000:.1f} ms over {len(pick_times)} clicks; budget 100 ms")
    print(f"commit click (pair added, both views redrawn): median "
          f"{statistics.median(commit_times) * 1000:.1f} ms, max {max(commit_times) * 1000:.1f} ms")
    print(f"  picker only (pick_at: screen-space snap to the visible vertex): median {statistics.median(pure_times) * 1000:.2f} ms, "
          f"{hits}/{len(chosen)} hits")
    print(f"  baseline one frame of the camel view (render + paint): {render_med * 1000:.1f} ms; "
          f"ratio pick/render {pick_med / render_med:.2f}")
    hover_med = statistics.median(hover_times)
    print(f"hover on the camel (mouse move -> ring on screen): median {hover_med * 1000:.1f} ms, worst "
          f"{max(hover_times) * 1000:.1f} ms of {len(hover_times)} moves ({hover_hits} over a vertex; "
          f"{hover_same} left out: they snap to the vertex already ringed); goal 16 ms")
    print(f"  picker alone: median {statistics.median(hover_pure) * 1000:.2f} ms, worst "
          f"{max(hover_pure) * 1000:.2f} ms; ratio hover/one frame {hover_med / render_med:.2f}")
    print(f"drag a marker on the camel: move -> landing vertex on screen median "
          f"{statistics.median(drag_moves) * 1000:.1f} ms, worst {max(drag_moves) * 1000:.1f} ms of {len(drag_moves)}; "
          f"drop -> marker moved and drawn median {statistics.median(drops) * 1000:.1f} ms, worst "
          f"{max(drops) * 1000:.1f} ms of {len(drops)} ({moved} landed where dropped)")
    return 0


def mesh_files(spec: str | None, levels: str, workdir: str):
    """(source path, target path): the shared horse and camel references, or ``spec``'s meshes
    subdivided by ``levels`` ("S,T") and written as OBJ files to ``workdir``."""
    from pathlib import Path

    names = (spec or "horse,camel").split(",")
    s = [int(x) for x in levels.split(",")]
    if len(names) != 2 or len(s) != 2:
        raise SystemExit("--mesh SOURCE,TARGET and --subdivide S,T")
    out = []
    for name, k in zip(names, s):
        path = shared_file(f"{name}-reference.obj") if name in ("horse", "camel") else Path(name)
        if k == 1:
            out.append(path)
            continue
        from meshes import subdivide

        from dtviewer.core.meshio import load_mesh, write_obj

        m = load_mesh(path)
        V, F = subdivide(m.vertices, m.faces, k)
        dest = Path(workdir) / f"{path.stem.replace('-reference', '')}-x{k}.obj"
        write_obj(dest, V, F)
        out.append(dest)
    return out


def big_meshes(spec: str | None, levels: str):
    """(source Mesh, target Mesh) as :func:`mesh_files` describes, in memory."""
    from pathlib import Path

    from dtviewer.core.meshio import Mesh, load_mesh

    names = (spec or "horse,camel").split(",")
    s = [int(x) for x in levels.split(",")]
    out = []
    for name, k in zip(names, s):
        path = shared_file(f"{name}-reference.obj") if name in ("horse", "camel") else Path(name)
        m = load_mesh(path)
        if k > 1:
            from meshes import subdivide

            m = Mesh(*subdivide(m.vertices, m.faces, k), name=f"{m.name}-x{k}")
        out.append(m)
    return out


def _views_idle(window) -> bool:
    return all(getattr(v, "idle", True) for v in window.views.values())


def wait_idle(window, app, timeout: float = 120.0) -> float:
    """Spin the event loop until both views are idle (no proxy being built, none shown); seconds."""
    from PySide6 import QtCore

    t0 = time.perf_counter()
    end = time.monotonic() + timeout
    while not _views_idle(window) and time.monotonic() < end:
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        time.sleep(0.005)
    return time.perf_counter() - t0


def idle_after_open(window, app) -> float:
    return wait_idle(window, app)


def rotate_frames(window, view, app, painted, until_painted, moves: int):
    """A left drag across ``view``: seconds per mouse move until its frame is on screen, and
    (seconds from the release until the full mesh is back on screen, points drawn while rotating)."""
    from PySide6 import QtCore, QtGui, QtWidgets
    from PySide6.QtCore import Qt

    w = view.widget
    c = QtCore.QPointF(w.width() / 2, w.height() / 2)

    def send(kind, pos, button, buttons):
        ev = QtGui.QMouseEvent(kind, pos, w.mapToGlobal(pos), button, buttons, Qt.KeyboardModifier.NoModifier)
        QtWidgets.QApplication.sendEvent(w, ev)

    E = QtCore.QEvent.Type
    left = Qt.MouseButton.LeftButton
    send(E.MouseButtonPress, c, left, left)
    app.processEvents()
    times, drawn = [], 0
    for k in range(1, moves + 1):
        pos = c + QtCore.QPointF(6.0 * k if k <= moves // 2 else 6.0 * (moves - k), 2.0 * (k % 3))
        before = dict(painted)
        t0 = time.perf_counter()
        send(E.MouseMove, pos, Qt.MouseButton.NoButton, left)
        until_painted(("target",), before)
        times.append(time.perf_counter() - t0)
        drawn = max(drawn, shown_points(view))
    full = []           # frames painted with the full mesh after the release

    def on_paint():
        if shown_points(view) == view.poly.n_points:
            full.append(time.perf_counter())

    view.presented.connect(on_paint)
    t0 = time.perf_counter()
    send(E.MouseButtonRelease, c, left, Qt.MouseButton.NoButton)
    end = time.monotonic() + 30
    while not full and time.monotonic() < end:
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
    view.presented.disconnect(on_paint)
    idle = (full[0] if full else time.perf_counter()) - t0
    return times, (idle, drawn)


def shown_points(view) -> int:
    """Points of the mesh actor drawn now (the proxy's when it is shown)."""
    actor = getattr(view, "shown_actor", None)
    actor = actor() if callable(actor) else view.actor
    return int(actor.GetMapper().GetInput().GetNumberOfPoints())


if __name__ == "__main__":
    raise SystemExit(main())
