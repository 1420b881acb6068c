"""Timeline: scrub and play the source poses with their transfer onto the target.

:class:`PlaybackController` wraps :class:`dtviewer.app.playback.SolverLoop`
for the window: once a correspondence and source poses exist it builds the
:class:`~dtviewer.app.playback.TransferSession` (the factorization) on the
loop's worker thread, then precomputes every frame in the background.
Showing a frame draws a cached frame at once; an uncached one is requested
from the worker, and only the newest request is drawn (older results are
dropped on the worker and again on arrival).  Drawing moves the target
view's points in place (``MeshView.set_points``: no actor is rebuilt) and
the view coalesces renders to one per event-loop pass.

:class:`TimelinePanel` is the dock: slider over the poses (its first stop is the source reference), play/pause,
loop, frames per second, step buttons, the frame's name, the cache
progress, and the "ghost" option (the target reference drawn translucent
under the transferred pose).  Keys: Left/Right step, Home/End first/last
pose, Space play/pause (window shortcuts), PgUp/PgDown as before (they
include the reference).
"""

from __future__ import annotations

import time

import numpy as np
import pyvista as pv
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt, Signal

from .playback import SolverLoop, TransferSession
from .views import faces_to_vtk

GHOST_COLOR = (0.75, 0.78, 0.85)
GHOST_OPACITY = 0.22


class PlaybackController(QtCore.QObject):
    """Frames of the transfer for the target view, solved on one worker thread.

    Signals
    -------
    sessionReady(): the transfer is factorized (``session`` is set)
    frameDrawn(int): pose index just put into the target view
    cacheProgress(int, int): frames cached, total
    failed(str): the session could not be built or a frame could not be solved
    """

    sessionReady = Signal()
    frameDrawn = Signal(int)
    cacheProgress = Signal(int, int)
    failed = Signal(str)

    # worker -> GUI thread (queued: emitted from the loop's thread)
    _ready = Signal(int, object)
    _frame = Signal(int, int, int, object)
    _progress = Signal(int, object)
    _all_cached = Signal(int)
    _error = Signal(int, str)

    def __init__(self, window) -> None:
        super().__init__(window)
        self.window = window
        self.state = window.state
        self.loop: SolverLoop | None = None
        self.session: TransferSession | None = None
        self.generation = 0
        self.builds = 0              # sessions built (factorizations)
        self.wanted: int | None = None     # pose index the target view should show
        self.shown: int | None = None      # pose index the target view shows
        self.drawn: list[int] = []         # every pose index drawn, in order (tests, benchmark)
        self.precompute = True
        self._inputs = None
        self._ready.connect(self._on_ready)
        self._frame.connect(self._on_frame)
        self._progress.connect(self._on_progress)
        self._all_cached.connect(self._on_all_cached)
        self._error.connect(self._on_error)

    # -- inputs -------------------------------------------------------------
    def inputs(self):
        st = self.state
        if st.source is None or st.target is None or st.poses is None or st.correspondence is None:
            return None
        return (st.source, st.target, st.poses, st.correspondence, tuple(self.window.pins))

    def reset(self) -> None:
        """Inputs may have changed: rebuild the session if they did (once, on the worker)."""
        inputs = self.inputs()
        if inputs is not None and self._inputs is not None and all(
                a is b for a, b in zip(inputs[:4], self._inputs[:4])) and inputs[4] == self._inputs[4]:
            return
        self._stop()
        self._inputs = inputs
        self.session = None
        self.shown = None
        if inputs is None:
            self.cacheProgress.emit(0, 0)
            return
        source, target, poses, corr, pins = inputs
        gen = self.generation
        V = poses.vertices

        smooth = self.window.state.view.smooth_shading

        def build():
            session = TransferSession(source, target, corr.pairs, V, pins=pins, deformed=corr.deformed)
            session.want_normals = smooth           # computed with each frame for smooth shading
            return session

        self.loop = SolverLoop(
            build,
            on_ready=lambda s, g=gen: self._ready.emit(g, s),
            on_frame=lambda r, i, X, g=gen: self._frame.emit(g, r, i, X),
            on_progress=lambda p, g=gen: self._progress.emit(g, p),
            on_cached=lambda n, g=gen: self._all_cached.emit(g),
            on_error=lambda m, g=gen: self._error.emit(g, m))
        self.builds += 1
        self.loop.precompute(self.precompute)
        self.loop.start()
        self.cacheProgress.emit(0, len(V))
        if self.wanted is not None and self.wanted >= 0:
            self.loop.request(self.wanted)

    def _stop(self) -> None:
        self.generation += 1
        if self.loop is not None:
            self.loop.close(wait=0)       # the thread ends after its current step; never block the GUI
            self.loop = None

    def shutdown(self) -> None:
        loop = self.loop
        self._stop()
        if loop is not None:
            loop.close(wait=10)

    @property
    def active(self) -> bool:
        return self.loop is not None

    # -- frames -------------------------------------------------------------
    def show(self, index: int) -> bool:
        """Put transferred pose ``index`` into the target view: now when cached (True), else when
        solved (False; only the newest request is drawn)."""
        self.wanted = int(index)
        if self.loop is None:
            return False
        X = self.session.cached(index) if self.session is not None else None
        if X is not None:
            self.loop.supersede()
            self._draw(index, X)
            return True
        self.loop.request(index)
        return False

    def cancel_wanted(self) -> None:
        """The target shows something else now (the reference): drop outstanding requests."""
        self.wanted = None
        self.shown = None
        if self.loop is not None:
            self.loop.supersede()

    def flush(self, timeout_ms: int = 20000) -> bool:
        """Spin the event loop until the wanted frame is on the target view (screenshots, scripts)."""
        deadline = time.monotonic() + timeout_ms / 1000
        while (self.loop is not None and self.wanted is not None and self.wanted >= 0
               and self.shown != self.wanted and time.monotonic() < deadline):
            QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        return self.shown == self.wanted

    def normals(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The session's (target, source) vertex normals of frame ``index``, if computed."""
        return self.session.frame_normals(index) if self.session is not None else None

    def _draw(self, index: int, X: np.ndarray) -> None:
        pair = self.normals(index)
        self.window.right.set_points(X, normals=None if pair is None else pair[0])
        self.shown = index
        self.drawn.append(index)
        if len(self.drawn) > 10000:
            del self.drawn[:5000]
        self.frameDrawn.emit(index)

    def _on_ready(self, gen: int, session) -> None:
        if gen != self.generation:
            return
        self.session = session
        self.window.statusBar().showMessage(
            f"transfer factorized in {session.build_seconds:.2f} s"
            + (f" with {len(session.pins)} pinned vertices" if session.pins else "")
            + "; frames are solved on demand and cached in the background", 6000)
        self.sessionReady.emit()

    def _on_frame(self, gen: int, rid: int, index: int, X) -> None:
        if gen != self.generation or self.loop is None or not self.loop.is_latest(rid):
            return                              # stale: a newer request exists
        if index != self.wanted:
            return
        self._draw(index, X)

    def _on_progress(self, gen: int, p) -> None:
        if gen == self.generation:
            self.cacheProgress.emit(p.done, p.total)

    def _on_all_cached(self, gen: int) -> None:
        """The background pass is over. Frames solved on request emit no progress, so when the
        last ones were requested the bar would stop short: report the full cache."""
        if gen == self.generation and self.session is not None:
            self.cacheProgress.emit(len(self.session.cache), self.session.n_frames)

    def _on_error(self, gen: int, message: str) -> None:
        if gen == self.generation:
            self.failed.emit(message)
            self.window.show_error("Transfer", message)


class TimelinePanel(QtWidgets.QWidget):
    """The timeline dock (see the module docstring)."""

    def __init__(self, window, parent=None) -> None:
        super().__init__(parent)
        self.window = window
        self.state = window.state
        self.playback: PlaybackController = window.playback
        self._ghost_for = None

        self.slider = QtWidgets.QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(-1, -1)      # -1: the source reference, then the poses
        self.slider.setPageStep(5)
        self.slider.setTracking(True)
        self.slider.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.frame_label = QtWidgets.QLabel("no source poses")
        self.frame_label.setMinimumWidth(220)
        self.first_button = self._button("|<", "first pose (Home)", lambda: self.go(0))
        self.prev_button = self._button("<", "previous pose (Left)", lambda: self.step(-1))
        self.play_button = self._button("Play", "play / pause (Space)", self.toggle_play)
        self.play_button.setCheckable(True)
        self.next_button = self._button(">", "next pose (Right)", lambda: self.step(1))
        self.last_button = self._button(">|", "last pose (End)", lambda: self.go(-1))
        self.loop_box = QtWidgets.QCheckBox("Loop")
        self.loop_box.setChecked(True)
        self.fps = QtWidgets.QSpinBox()
        self.fps.setRange(1, 120)
        self.fps.setValue(24)
        self.fps.setSuffix(" fps")
        self.ghost_box = QtWidgets.QCheckBox("Ghost target reference")
        self.ghost_box.setToolTip("draw the target reference translucent under the transferred pose")
        self.cache_bar = QtWidgets.QProgressBar()
        self.cache_bar.setRange(0, 1)
        self.cache_bar.setValue(0)
        self.cache_bar.setFormat("cache %v/%m")
        self.cache_bar.setMaximumWidth(170)
        self.info = QtWidgets.QLabel("")
        self.info.setStyleSheet("color: #888;")

        row = QtWidgets.QHBoxLayout()
        for w in (self.first_button, self.prev_button, self.play_button, self.next_button, self.last_button):
            row.addWidget(w)
        row.addWidget(self.slider, 1)
        row.addWidget(self.frame_label)
        row2 = QtWidgets.QHBoxLayout()
        row2.addWidget(self.loop_box)
        row2.addWidget(self.fps)
        row2.addWidget(self.ghost_box)
        row2.addWidget(self.cache_bar)
        row2.addWidget(self.info, 1)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 2, 4, 2)
        layout.addLayout(row)
        layout.addLayout(row2)

        self.timer = QtCore.QTimer(self)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)
        self.timer.timeout.connect(self._tick)
        self.fps.valueChanged.connect(self._fps_changed)
        self.slider.valueChanged.connect(self._slider_moved)
        self.slider.sliderPressed.connect(self._interaction_changed)
        self.slider.sliderReleased.connect(self._interaction_changed)
        self.ghost_box.toggled.connect(lambda on: self.update_ghost())
        self.playback.cacheProgress.connect(self._cache_progress)
        self.playback.sessionReady.connect(self._session_ready)
        self.set_enabled(False)

    def _button(self, text, tip, slot) -> QtWidgets.QToolButton:
        b = QtWidgets.QToolButton()
        b.setText(text)
        b.setToolTip(tip)
        b.clicked.connect(lambda *_: self.window.guard("Timeline", slot))
        return b

    # -- state --------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return len(self.state.poses) if self.state.poses is not None else 0

    def set_enabled(self, on: bool) -> None:
        for w in (self.slider, self.first_button, self.prev_button, self.play_button, self.next_button,
                  self.last_button):
            w.setEnabled(on)
        if not on:
            self.pause()

    def meshes_changed(self) -> None:
        n = self.n_frames
        self.slider.blockSignals(True)
        self.slider.setRange(-1, n - 1)
        self.slider.blockSignals(False)
        self.set_enabled(n > 0)
        self.update_ghost()
        self.sync(self.state.view.pose_index)

    def inputs_changed(self) -> None:
        self.playback.reset()
        if self.playback.active:
            self.info.setText("factorizing the transfer...")
        elif self.state.poses is not None and self.state.correspondence is None:
            self.info.setText("solve the correspondence to transfer the poses")
        else:
            self.info.setText("")

    def _session_ready(self) -> None:
        s = self.playback.session
        self.info.setText(f"factorized in {s.build_seconds:.2f} s" if s is not None else "")

    def _cache_progress(self, done: int, total: int) -> None:
        self.cache_bar.setRange(0, max(total, 1))
        self.cache_bar.setValue(done)

    def sync(self, index: int) -> None:
        """Show pose ``index`` (-1 the reference) on the slider and label, without side effects."""
        st = self.state
        n = self.n_frames
        if n == 0:
            self.frame_label.setText("no source poses")
            return
        index = index if 0 <= index < n else -1
        self.slider.blockSignals(True)
        self.slider.setValue(index)
        self.slider.blockSignals(False)
        if index >= 0:
            self.frame_label.setText(f"frame {index + 1}/{n}: {st.poses.names[index]}")
        else:
            self.frame_label.setText(f"reference ({n} poses)")

    # -- navigation ---------------------------------------------------------
    def current(self) -> int:
        return self.state.view.pose_index

    def go(self, index: int) -> None:
        """Show pose ``index`` (negative counts from the end)."""
        n = self.n_frames
        if n == 0:
            return
        if index < 0:
            index += n
        self.window.set_pose(min(max(index, 0), n - 1))

    def step(self, delta: int) -> None:
        n = self.n_frames
        if n == 0:
            return
        cur = self.current()
        if cur < 0:
            self.go(0 if delta > 0 else n - 1)
        elif self.loop_box.isChecked():
            self.go((cur + delta) % n)
        else:
            self.go(min(max(cur + delta, 0), n - 1))

    def _slider_moved(self, value: int) -> None:
        self.window.guard("Timeline", self.window.set_pose, int(value))

    # -- playback -----------------------------------------------------------
    def toggle_play(self) -> None:
        self.pause() if self.timer.isActive() else self.play()

    def play(self) -> None:
        if self.n_frames == 0:
            return
        self.timer.start(max(1, int(round(1000 / self.fps.value()))))
        self.play_button.setChecked(True)
        self.play_button.setText("Pause")
        self._interaction_changed()

    def pause(self) -> None:
        self.timer.stop()
        self.play_button.setChecked(False)
        self.play_button.setText("Play")
        self._interaction_changed()

    @property
    def playing(self) -> bool:
        return self.timer.isActive()

    def _interaction_changed(self) -> None:
        """While playing or dragging the slider the marker numbers are hidden (glyphs stay): text
        rendering costs more than the meshes under software OpenGL."""
        busy = self.playing or self.slider.isSliderDown()
        for side in ("left", "right"):
            view = getattr(self.window, side, None)
            if view is not None:
                view.suppress_labels(busy)

    def _fps_changed(self, value: int) -> None:
        if self.timer.isActive():
            self.timer.setInterval(max(1, int(round(1000 / value))))

    def _tick(self) -> None:
        pb = self.playback
        if pb.active and pb.wanted is not None and pb.wanted >= 0 and pb.shown != pb.wanted:
            return                     # the previous frame is still being solved: do not skip frames
        n = self.n_frames
        cur = self.current()
        nxt = cur + 1
        if nxt >= n:
            if not self.loop_box.isChecked():
                self.pause()
                return
            nxt = 0
        self.window.guard("Timeline", self.window.set_pose, nxt)

    # -- ghost --------------------------------------------------------------
    def update_ghost(self) -> None:
        """Draw (or remove) the translucent target reference in the target view."""
        view = self.window.right
        tgt = self.state.target
        want = self.ghost_box.isChecked() and tgt is not None and view.poly is not None
        present = "ghost" in view.plotter.actors
        if not want:
            if present:
                view.plotter.remove_actor("ghost", render=False)
                view.render()
            self._ghost_for = None
            return
        if present and self._ghost_for is tgt:
            return
        ghost = pv.PolyData(tgt.vertices.copy(), faces_to_vtk(tgt.faces))
        view.plotter.add_mesh(ghost, name="ghost", color=GHOST_COLOR, opacity=GHOST_OPACITY,
                              pickable=False, reset_camera=False, render=False, lighting=True,
                              smooth_shading=False)
        self._ghost_for = tgt
        view.render()
