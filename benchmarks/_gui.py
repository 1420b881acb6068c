"""Qt set-up shared by the GUI benchmarks: the viewer's window, a spin of the event loop until a
condition holds, the bend scene and its arguments, the viewer's idle test, and a probe of the
event loop's stalls."""

from __future__ import annotations

import statistics
import tempfile
import time

import numpy as np


def open_viewer(app, height: int = 820, **kwargs):
    """A shown, non-interactive MainWindow 1400 x ``height`` with a fresh state folder."""
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=tempfile.mkdtemp(), **kwargs)
    win.ask_on_close = False
    win.interactive = False
    win.resize(1400, height)
    win.show()
    app.processEvents()
    return win


def spinner(app, wake_ms: int, timeout: float):
    """``spin_until(cond, timeout=timeout)``: process events until ``cond()`` holds, exiting with
    "timed out" after ``timeout`` seconds; a timer every ``wake_ms`` ms wakes the wait."""
    from PySide6 import QtCore

    waker = QtCore.QTimer()
    waker.start(wake_ms)

    def spin_until(cond, timeout=timeout):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.WaitForMoreEvents)
        if not cond():
            raise SystemExit("timed out")

    spin_until.waker = waker                          # the timer lives as long as the function
    return spin_until


def scene_arguments(ap, subdivide: int, frames: int, runs: int) -> None:
    """Add :func:`bend_scene`'s arguments (``--mesh``, ``--subdivide``, ``--frames``) and ``--runs``
    to the parser ``ap``, with these defaults (the mesh: camel)."""
    ap.add_argument("--mesh", default="camel")
    ap.add_argument("--subdivide", type=int, default=subdivide)
    ap.add_argument("--frames", type=int, default=frames)
    ap.add_argument("--runs", type=int, default=runs)


def bend_scene(mesh_name: str, subdivide: int, frames: int):
    """``mesh_name`` (bench_gui.big_meshes) subdivided by ``subdivide`` as source and target, with
    ``frames`` bend poses and the identity correspondence.  Returns ``mesh, poses, correspondence``."""
    from types import SimpleNamespace

    from bench_gui import big_meshes
    from bench_timeline import bends
    from dtviewer.core.meshio import PoseSequence

    mesh, _ = big_meshes(f"{mesh_name},{mesh_name}", f"{subdivide},1")
    poses = PoseSequence(bends(mesh.vertices, frames), [f"bend-{k}" for k in range(frames)], [None] * frames)
    corr = SimpleNamespace(pairs=np.repeat(np.arange(mesh.n_faces)[:, None], 2, axis=1),
                           deformed=mesh.vertices.copy(), report={}, params={})
    return mesh, poses, corr


def viewer_idle(win) -> bool:
    """No neutral-panel work pending and every view idle."""
    return not win.neutral_panel.busy and all(getattr(v, "idle", True) for v in win.views.values())


def viewer_on_thread(app, mesh, poses, corr, timeout: float):
    """:func:`open_viewer` with ``mesh`` as source and target and ``poses``, the timeline's
    precompute off; its first session built on the worker thread (``$DTVIEWER_PROCESS_ABOVE``
    above the mesh) and the viewer idle.  Returns the window and its ``spin_until``
    (:func:`spinner`, waking every 5 ms, ``timeout`` seconds)."""
    import os

    win = open_viewer(app)
    st, pb = win.state, win.playback
    pb.precompute = False
    st.set_mesh("source", mesh)
    st.set_mesh("target", mesh)
    st.set_poses(poses, [])

    spin_until = spinner(app, 5, timeout)

    os.environ["DTVIEWER_PROCESS_ABOVE"] = str(10 * mesh.n_faces)
    st.set_correspondence(corr)                       # the first build (not measured)
    spin_until(lambda: pb.session is not None)
    spin_until(lambda: viewer_idle(win))
    return win, spin_until


class StallProbe:
    """A precise timer every ``interval_ms`` ms stamping each pass of the event loop."""

    def __init__(self, interval_ms: int = 10):
        from PySide6 import QtCore

        self.ticks: list[float] = []
        self.timer = QtCore.QTimer()
        self.timer.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
        self.timer.timeout.connect(lambda: self.ticks.append(time.perf_counter()))
        self.timer.start(interval_ms)

    def gaps(self, t0: float, t1: float) -> tuple[list[float], np.ndarray]:
        """The stamps from ``t0`` to ``t1`` (both ends included) and the gaps between them."""
        stamps = [t0] + [t for t in self.ticks if t0 <= t <= t1] + [t1]
        return stamps, np.diff(stamps)

    def stop(self) -> None:
        self.timer.stop()


def stall_medians(results: dict[str, list[dict]], what: str) -> dict[str, dict[str, float]]:
    """Print and return, per mode, the medians of the runs' longest stall, gaps over 100 ms and
    wall time (``what``: the word for the measured work)."""
    med = {}
    for mode, rs in results.items():
        med[mode] = {k: statistics.median(r[k] for r in rs) for k in ("stall", "long", "wall")}
        m = med[mode]
        print(f"{mode:8s}: longest stall median {1000 * m['stall']:7.1f} ms "
              f"({', '.join(str(round(1000 * r['stall'])) for r in rs)}), gaps > 100 ms {m['long']:.2f} s, "
              f"{what} {m['wall']:.2f} s  ({len(rs)} runs)")
    return med
