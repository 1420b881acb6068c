"""Timeline: scrub and play the source poses with their transfer onto the target.

:class:`PlaybackController` serves the target view's frames: once a *current* correspondence and
source poses exist it runs a :class:`dtviewer.app.playback.SolverLoop` as a
:class:`~dtviewer.app.worker.LatestJob` (the viewer's one worker policy): the
:class:`~dtviewer.app.playback.TransferSession` (the factorization) is built on the worker (its
factorization in a child process above ``$DTVIEWER_PROCESS_ABOVE`` triangles, the factor shipped
back as arrays), then every frame is precomputed in the background.  The session is a derived
result of the document model, stored with its fingerprint (meshes, poses, correspondence, pins,
the transfer settings): when the inputs change
it goes out of date and is never shown, and when an undo brings them back it is current again
(no new factorization).  Showing a frame draws a cached frame at once; an uncached one is
requested from the worker, and only the newest request is drawn.  Drawing moves the target view's
points in place (``MeshView.set_points``: no actor is rebuilt).  A big target (one with an
interaction proxy) previews an uncached frame at once: a small transfer onto the proxy
(:mod:`dtviewer.core.proxy_transfer`, built on a worker once per session and proxy) gives its
approximation in milliseconds, drawn on the proxy (``MeshView.set_preview``) until the full frame
replaces it; the frame label says "(preview)".  In rig mode the preview comes from the worker: the
frame's weights solved exactly and applied to the proxy's rows of the rig
(:meth:`dtviewer.app.rig_session.RigSession.preview_frame`), drawn the same way before the full
frame is evaluated.  While the slider is held the background pass waits.

:class:`TimelinePanel` is the dock: slider over the poses (its first stop is the source
reference), play/pause, loop, frames per second, step buttons, the frame's name, the cache
progress, the "ghost" option (a model field) and, when the correspondence is out of date, a
"Solve again" button.  It talks to the model (``state.set_pose_index``) and to the playback
controller only; ``busyChanged(bool)`` says when it is playing or dragging (the window then hides
the marker numbers).
"""

from __future__ import annotations

import time

import numpy as np
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt, Signal

from .errors import ReportsFailures
from .layout import ClauseLabel
from .playback import SolverLoop, TransferSession
from .worker import LatestJob, in_process_above


#: while the slider is held, a previewed frame's full solve is requested once the slider has rested
#: this long (or at the release): a drag's frames are not solved one after another behind it
SCRUB_SETTLE_MS = 150


class PlaybackController(QtCore.QObject):
    """Frames of the transfer for the target view, solved on one worker (a LatestJob).

    Signals
    -------
    sessionReady(): the transfer is factorized (``session`` is set)
    frameDrawn(int): pose index just put into the target view (its full frame)
    previewDrawn(int): pose index whose proxy-level approximation was just drawn (a big target: see
        :meth:`show`)
    previewEnded(): a preview was taken off without its full frame (the inputs changed, the
        reference shown)
    frameFailed(int): the wanted pose index's solve failed (``unsolved``, ``failure``): the target
        view keeps what it showed (``showing``), reported before ``failed``
    cacheProgress(int, int): frames cached, total
    failed(object): a Failure (the session could not be built or a frame could not be solved)
    message(str): a line on the factorization (its progress, then its time), which the timeline says
    """

    sessionReady = Signal()
    frameDrawn = Signal(int)
    previewDrawn = Signal(int)
    previewEnded = Signal()
    frameFailed = Signal(int)
    cacheProgress = Signal(int, int)
    failed = Signal(object)
    message = Signal(str)

    def __init__(self, state, view, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.view = view                   # the target MeshView the frames are drawn into
        self.worker = LatestJob("transfer", self, session=state)
        self.worker.progress.connect(self._item)
        self.worker.failed.connect(self._build_failed)
        self.loop: SolverLoop | None = None
        self.session: TransferSession | None = None
        self.builds = 0              # sessions built (factorizations)
        self.wanted: int | None = None     # pose index the target view should show
        self.shown: int | None = None      # pose index the target view shows
        self.drawn: list[int] = []         # every pose index drawn, in order (tests, benchmark)
        self.precompute = True
        self.previews = True               # draw the proxy-level approximation of uncached frames
        self.preview: int | None = None    # pose index whose approximation the target view shows
        self.unsolved: int | None = None   # the wanted pose index whose newest request failed to solve
        self.failure = ""                  # ... and the failure's one-line message
        self.broken = ""                   # the session of the current inputs could not be built: why
        # what the target view's full mesh shows: the full frame of pose ``showing`` (None: the target
        # reference), solved from the inputs of fingerprint ``_showing_fp`` (see showing_old)
        self.showing: int | None = None
        self._showing_fp = None
        self.previewed: list[int] = []     # every pose index previewed, in order (tests, benchmark)
        self.scrubbing = False             # the slider is held: the background pass waits
        self._settle = QtCore.QTimer(self)   # held: the previewed frame's request waits for a rest
        self._settle.setSingleShot(True)
        self._settle.timeout.connect(self._request_wanted)
        self._deferred = False
        self._fp = None
        self._build_message = ""
        # the transfer onto the target view's interaction proxy (big targets), built on a worker
        # once the session and the proxy exist; it hangs on the session, so inputs that make a new
        # session (their fingerprint) make a new one
        self.proxy_job = LatestJob("proxy-transfer", self, session=state)
        self.proxy_job.finished.connect(self._proxy_transfer_built)
        self.proxy_job.failed.connect(lambda f: None)    # no preview: the full frames only
        self._proxy_for = None                           # (session, proxy) being built for
        view.proxy_ready.connect(self._want_proxy_transfer)

    @property
    def generation(self) -> int:
        return self.worker.generation

    # -- inputs -------------------------------------------------------------
    def ready_inputs(self) -> bool:
        st = self.state
        return not (st.source is None or st.target is None or st.poses is None or st.correspondence is None)

    def reset(self) -> None:
        """Inputs may have changed: serve the session of the current inputs (a kept one when an
        undo brought them back, else a new one built on the worker)."""
        st = self.state
        rig = st.rig if self.ready_inputs() else None
        kind = "rig" if rig is not None else "transfer"
        fp = (kind, st.fingerprint(kind)) if self.ready_inputs() else None
        if fp is not None and fp == self._fp:
            return
        self._stop()
        self._fp = fp
        self.session = None
        self.shown = None
        self.unsolved = None
        self.failure = self.broken = ""
        self._end_preview()
        if fp is None:
            self.cacheProgress.emit(0, 0)
            return
        kept = st.result("transfer")
        kept_rig = st.result("rig") if rig is not None else None
        source, target, poses, corr, pins = st.source, st.target, st.poses, st.correspondence, tuple(st.pins)
        smooth = st.view.smooth_shading
        settings, display = st.rig_settings, st.view.rig_display
        weight, keep_cuts = st.transfer_settings.unmatched_weight, st.transfer_settings.keep_cuts
        V = poses.vertices

        # big meshes: the factorization in a child process (CHOLMOD keeps the interpreter locked
        # for seconds, which would freeze the window), the factor shipped back as arrays
        in_child = in_process_above(source.n_faces + target.n_faces)

        def build_free():
            if kept is not None:
                return kept.value
            child = None
            if in_child:             # started now: its imports overlap the assembly
                from dtviewer.core.factor_process import ChildFactorization

                child = ChildFactorization()
            try:
                session = yield from TransferSession.prepare(source, target, corr.pairs, V, pins=pins,
                                                             deformed=corr.deformed, unmatched_weight=weight,
                                                             keep_cuts=keep_cuts, factorize=child)
            finally:
                if child is not None:
                    child.close()
            session.want_normals = smooth           # computed with each frame for smooth shading
            return session

        def build():
            if rig is None:
                return (yield from build_free())
            from .rig_session import RigSession

            session = (kept_rig.value if kept_rig is not None
                       else (yield from RigSession.prepare((yield from build_free()), rig, settings)))
            session.display = display
            return session

        if kept is None:
            self.builds += 1
        loop = SolverLoop(build)
        loop.precompute(self.precompute and not self.scrubbing)
        self.loop = loop
        self.worker.start(loop.serve, on_cancel=loop.close)
        self.cacheProgress.emit(len(kept.value.cache) if kept is not None else 0, len(V))
        if self.wanted is not None and self.wanted >= 0:
            loop.request(self.wanted)

    def _stop(self) -> None:
        if self.loop is not None:
            self.worker.drop()           # the thread ends after its current step; never block the GUI
            self.loop = None
        self.proxy_job.drop()
        self._proxy_for = None

    def shutdown(self) -> None:
        self.loop = None
        self.proxy_job.shutdown(10000)
        self.worker.shutdown(10000)

    def set_scrubbing(self, on: bool) -> None:
        """The slider is held (``on``): the background pass waits, so a requested frame's solve is
        never queued behind a precomputed one; it goes on at the release."""
        self.scrubbing = bool(on)
        if self.loop is not None:
            self.loop.precompute(self.precompute and not self.scrubbing)
        if not self.scrubbing:
            self._request_wanted()          # released: the frame it rests on, now

    def _request_wanted(self) -> None:
        """Request the deferred full frame of the previewed pose (the slider rested or was released)."""
        self._settle.stop()
        if self._deferred and self.loop is not None and self.wanted is not None and self.wanted >= 0:
            self.loop.request(self.wanted, preview=self.worker_previews() and self.preview != self.wanted)
        self._deferred = False

    # -- the proxy-level preview ----------------------------------------------------
    def _want_proxy_transfer(self) -> None:
        """Build the session's transfer onto the view's proxy when both exist (once per pair); a rig
        session previews at the proxy's vertices, which it is given."""
        s, px = self.session, self.view.proxy
        if s is not None and hasattr(s, "set_preview_proxy"):
            s.set_preview_proxy(px.vertex_map if px is not None and px.n_full == s.target.n_vertices else None)
            return
        if (s is None or px is None or not hasattr(s, "proxy_transfer_iter") or px.n_full != s.target.n_vertices
                or s.has_proxy_transfer(px) or self._proxy_for == (s, px)):
            return
        self._proxy_for = (s, px)
        self.proxy_job.start(lambda: s.proxy_transfer_iter(px.faces, px.vertex_map))

    def _proxy_transfer_built(self, result) -> None:
        if self._proxy_for is None:
            return
        s, px = self._proxy_for
        self._proxy_for = None
        s.set_proxy_transfer(px, result)

    def preview_ready(self) -> bool:
        """Whether uncached frames are previewed now (a proxy transfer for the view's proxy)."""
        s = self.session
        return (self.previews and s is not None and self.view.proxy is not None
                and getattr(s, "has_proxy_transfer", lambda p: False)(self.view.proxy))

    def worker_previews(self) -> bool:
        """Whether the worker previews uncached frames now (rig mode with the view's proxy)."""
        s = self.session
        return self.previews and s is not None and getattr(s, "has_preview", lambda: False)()

    def _previewed(self, index: int, points) -> bool:
        """Draw ``points`` (at the proxy's vertices) as pose ``index``'s preview; False when not drawn."""
        if not self.view.set_preview(points):
            return False
        self.preview = int(index)
        self.previewed.append(int(index))
        if len(self.previewed) > 10000:
            del self.previewed[:5000]
        self.previewDrawn.emit(int(index))
        return True

    def _end_preview(self) -> None:
        if self.preview is not None:
            self.preview = None
            self.view.end_preview()
            self.previewEnded.emit()

    @property
    def active(self) -> bool:
        return self.loop is not None

    def solving(self, index: int) -> bool:
        """Pose ``index``'s full frame is on its way: a session exists and the target view shows
        neither that frame, nor its preview, nor its failure."""
        return self.active and self.shown != index and self.preview != index and self.unsolved != index

    # -- frames -------------------------------------------------------------
    def show(self, index: int) -> bool:
        """Put transferred pose ``index`` into the target view: now when cached (True), else when
        solved (False; only the newest request is drawn).  A big target previews an uncached frame
        at once: the proxy-level transfer's approximation on the interaction proxy
        (:meth:`TransferSession.proxy_frame`, a few milliseconds on this thread, while the worker
        solves the full frame), replaced by the full frame when it comes (``preview`` says which
        pose is previewed; the approximation is never cached, exported or picked from)."""
        self.wanted = int(index)
        self.unsolved = None
        self.failure = ""
        if self.loop is None:
            if self.broken:                # no session for these inputs: this frame will not come either
                self.unsolved, self.failure = self.wanted, self.broken
            return False
        X = self.session.cached(index) if self.session is not None else None
        if X is not None:
            self.loop.supersede()
            self._draw(index, X)
            return True
        if self.preview_ready():
            # drawn before the request: the worker's solve does not compete with it for the interpreter
            if self._previewed(index, self.session.proxy_frame(index)):
                if self.scrubbing:
                    # held: solved once the slider rests (or at the release), so the frame the
                    # drag stops on is not queued behind the solve of one it passed
                    self.loop.supersede()
                    self._deferred = True
                    self._settle.start(SCRUB_SETTLE_MS)
                    return False
        worker_preview = self.worker_previews()
        if worker_preview and self.scrubbing:
            # rig mode, held: the worker's preview now, the full frame once the slider rests
            self.loop.request(index, preview_only=True)
            self._deferred = True
            self._settle.start(SCRUB_SETTLE_MS)
            return False
        self._deferred = False
        self._settle.stop()
        self.loop.request(index, preview=worker_preview)
        return False

    def cancel_wanted(self) -> None:
        """The target shows something else now (the reference): drop outstanding requests."""
        self.wanted = None
        self.shown = None
        self.unsolved = None
        self.failure = ""
        self.showing = self._showing_fp = None      # the caller puts the target reference into the view
        self._deferred = False
        self._settle.stop()
        if self.preview is not None:
            self.preview = None            # the caller puts other points into the view
            self.previewEnded.emit()
        if self.loop is not None:
            self.loop.supersede()

    def flush(self, timeout_ms: int = 20000) -> bool:
        """Spin the event loop until the wanted frame is on the target view (screenshots, scripts);
        False at once when its solve has failed (reported through ``failed``) or after
        ``timeout_ms``."""
        deadline = time.monotonic() + timeout_ms / 1000
        while (self.loop is not None and self.wanted is not None and self.wanted >= 0
               and self.shown != self.wanted and self.unsolved != self.wanted and not self.broken
               and time.monotonic() < deadline):
            QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        return self.shown == self.wanted

    def normals(self, index: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The session's (target, source) vertex normals of frame ``index``, if computed."""
        return self.session.frame_normals(index) if self.session is not None else None

    def _draw(self, index: int, X: np.ndarray) -> None:
        pair = self.normals(index)
        self.view.set_points(X, normals=None if pair is None else pair[0])   # ends a preview
        self.preview = None
        self.shown = index
        self.showing, self._showing_fp = index, self._fp
        self.drawn.append(index)
        if len(self.drawn) > 10000:
            del self.drawn[:5000]
        self.frameDrawn.emit(index)

    def _item(self, item) -> None:
        kind = item[0]
        if kind == "frame":
            _, rid, index, X = item
            if self.loop is None or not self.loop.is_latest(rid) or index != self.wanted:
                return                              # stale: a newer request exists
            self._draw(index, X)
        elif kind == "preview":
            _, rid, index, P = item
            if (self.loop is None or not self.loop.is_latest(rid) or index != self.wanted or self.shown == index
                    or not self.previews):
                return
            self._previewed(index, P)
        elif kind == "cache":
            p = item[1]
            self.cacheProgress.emit(p.done, p.total)
        elif kind == "cached":
            # frames solved on request emit no progress: report the full cache at the end
            if self.session is not None:
                self.cacheProgress.emit(len(self.session.cache), self.session.n_frames)
        elif kind == "build":
            p = item[1]
            if p.message and p.message != self._build_message:
                self._build_message = p.message
                self.message.emit(p.message)
        elif kind == "ready":
            self._ready(item[1])
        elif kind == "error":
            from .worker import Failure

            failure = Failure.of(item[1])
            if len(item) == 4 and self.loop is not None and self.loop.is_latest(item[2]) and item[3] == self.wanted:
                self.unsolved = item[3]            # the wanted frame will not come (flush stops waiting)
                self.failure = failure.message
                self._end_preview()
                self.frameFailed.emit(item[3])     # the label and status say so before the dialog
            self._failed(failure)

    def _ready(self, session) -> None:
        self.session = session
        self._want_proxy_transfer()
        kind, fp = self._fp
        free = getattr(session, "free", session)       # a rig session wraps the free transfer's
        if self.state.result("transfer") is None or self.state.result("transfer").value is not free:
            # the rig's fingerprint is the transfer's plus the rig and its settings (state.fingerprint)
            self.state.store("transfer", free, fp[:-2] if kind == "rig" else fp)
        if kind == "rig" and (self.state.result("rig") is None or self.state.result("rig").value is not session):
            self.state.store("rig", session, fp)
        self.message.emit(
            f"transfer factorized in {session.build_seconds:.2f} s"
            + (f" with {len(session.pins)} pinned vertices" if session.pins else "")
            + "; frames are solved on demand and cached in the background")
        self.sessionReady.emit()

    def _failed(self, failure) -> None:
        # the previewed frame will not come: the approximation does not stay on screen as a result
        self._end_preview()
        self.failed.emit(failure)

    def _build_failed(self, failure) -> None:
        """The job ended with an error (the session could not be built): no frame of these inputs
        will come, so nothing waits for one (``broken`` says why; new inputs try again)."""
        self.broken = failure.message or "the transfer could not be built"
        self.loop = None
        if self.wanted is not None and self.wanted >= 0:
            self.unsolved, self.failure = self.wanted, self.broken
        self._end_preview()
        if self.unsolved is not None:
            self.frameFailed.emit(self.unsolved)
        self.failed.emit(failure)

    # -- what the target view shows ----------------------------------------------
    @property
    def showing_old(self) -> bool:
        """The full frame in the target view was solved from inputs before the last change (a pin,
        a setting, the poses) or for another rig display: out of date until its new frame is drawn."""
        return self.showing is not None and self._showing_fp != self._fp

    def invalidate_shown(self) -> None:
        """What the sessions hand out changed without new inputs (the rig's display): the frame in
        the view is no longer the one asked for; the caller asks for it again."""
        self.shown = None
        self._showing_fp = None

    def shows_text(self, short: bool = False) -> str:
        """What the target view shows, in words: for the status line, or ``short`` for the frame
        label ("frame 2", "old frame 2", "reference")."""
        if self.showing is None:
            return "reference" if short else "the target reference"
        if short:
            return ("old " if self.showing_old else "") + f"frame {self.showing + 1}"
        n = self.session.n_frames if self.session is not None else None
        frame = f"frame {self.showing + 1}" + (f" of {n}" if n else "")
        return frame + (" as solved before the last change" if self.showing_old else "")


#: the timeline's note in rig mode when the rig is out of date (after its line on the transfer)
RIG_STALE = "rig out of date ({why}): the frames are its; Build rig again to bring it up to date"
#: the line's note while the Neutral pose check of the current inputs says NOT COMPARABLE
POSE_NOTE = "neutral pose NOT COMPARABLE ({why})"
#: the frame label's ending while the target view shows a frame's proxy-level approximation
PREVIEW_SUFFIX = " (preview)"
#: the frame label's ending for a pose whose transfer failed, naming what the target view shows instead
FAILED_SUFFIX = " (failed: {shows} shown)"
#: ... and for one still being solved (or factorized, after an edit) after WAITING_MS
WAITING_SUFFIX = " (solving: {shows} shown)"
WAITING_MS = 300
PREVIEW_TIP = ("preview: a coarse approximation of this frame, transferred onto the target's interaction "
               "proxy while its full transfer is solved; the full frame replaces it as soon as it is "
               "solved, and only the full frame is exported, cached or picked on")


class TimelinePanel(ReportsFailures, QtWidgets.QWidget):
    """The timeline dock (see the module docstring)."""

    busyChanged = Signal(bool)          # playing or dragging: the window hides the marker numbers
    solveRequested = Signal()
    buildRigRequested = Signal()        # Build rig again: the rig is out of date (state.rig_build_stale)
    failed = Signal(str, object)        # (title, exception)

    def __init__(self, state, playback: PlaybackController, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.playback = playback

        self.slider = QtWidgets.QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(-1, -1)      # -1: the source reference, then the poses
        self.slider.setPageStep(5)
        self.slider.setTracking(True)
        self.slider.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.slider.setMinimumWidth(120)
        self.frame_label = QtWidgets.QLabel("no source poses")
        self.frame_label.setMinimumWidth(150)
        self.frame_label.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored,
                                       QtWidgets.QSizePolicy.Policy.Preferred)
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
        self.ghost_box = QtWidgets.QCheckBox("Ghost target")
        self.ghost_box.setToolTip("draw the target reference translucent under the transferred pose")
        # the transfer settings: the identity term's weight on target triangles the map does not reach
        self.unmatched = QtWidgets.QDoubleSpinBox()
        self.unmatched.setRange(0.0, 1000.0)
        self.unmatched.setDecimals(3)
        self.unmatched.setSingleStep(0.05)
        self.unmatched.setKeyboardTracking(False)     # one change (one factorization) per edit
        self.unmatched.setPrefix("unmatched w ")
        self.unmatched.setToolTip(
            "transfer setting: target triangles the correspondence does not reach keep their shape with "
            "this weight (the identity term, as dtviewer transfer --unmatched-weight); 0: they get no "
            "equation. Saved in the project and the export's manifest.")
        self.unmatched.setValue(state.transfer_settings.unmatched_weight)
        self.cuts_box = QtWidgets.QCheckBox("Keep cuts open")
        self.cuts_box.setToolTip(
            "transfer setting: the target's coincident vertices stay apart in the solve, so a slit such as "
            "closed lips can open (as dtviewer transfer --keep-cuts); off: they are joined, so UV seams stay "
            "closed. Saved in the project and the export's manifest.")
        self.cuts_box.setChecked(state.transfer_settings.keep_cuts)
        self.cache_bar = QtWidgets.QProgressBar()
        self.cache_bar.setToolTip("frames transferred and cached in the background")
        self._reset_cache_bar()
        self.cache_bar.setMaximumWidth(150)
        self.solve_button = QtWidgets.QPushButton("Solve again")
        self.solve_button.setToolTip("the correspondence is out of date: solve it again (Ctrl+R)")
        self.solve_button.setVisible(False)
        self.solve_button.clicked.connect(self.solveRequested)
        # rig mode, the rig built here for other inputs than the current ones (state.rig_build_stale):
        # the frames are the out-of-date rig's until it is built again, as the Rig dock says
        self.rig_button = QtWidgets.QPushButton("Build rig again")
        self.rig_button.setVisible(False)
        self.rig_button.clicked.connect(self.buildRigRequested)
        self._rig_building = False
        # cut after a clause that fits (full text in its tooltip), never clipped at the edge (150-200 %)
        self.info = ClauseLabel("")
        self.info.setStyleSheet("color: #888;")

        row = QtWidgets.QHBoxLayout()
        for w in (self.first_button, self.prev_button, self.play_button, self.next_button, self.last_button):
            row.addWidget(w)
        row.addWidget(self.slider, 3)
        row.addWidget(self.frame_label, 1)
        row2 = QtWidgets.QHBoxLayout()
        row2.addWidget(self.loop_box)
        row2.addWidget(self.fps)
        row2.addWidget(self.ghost_box)
        row2.addWidget(self.unmatched)
        row2.addWidget(self.cuts_box)
        row2.addWidget(self.cache_bar)
        row2.addWidget(self.solve_button)
        row2.addWidget(self.rig_button)
        row2.addWidget(self.info, 1)
        row2.addStretch(0)             # takes the room the line leaves when it goes to its own row
        self._row2, self._row3 = row2, QtWidgets.QHBoxLayout()    # the line's own row when row2 has no room
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 2, 4, 2)
        layout.setSpacing(2)
        layout.addLayout(row)
        layout.addLayout(row2)
        layout.addLayout(self._row3)

        # a frame not drawn WAITING_MS after it was asked for is said to be solving (not at once: a
        # frame solved in milliseconds does not make the label flicker)
        self._waiting = QtCore.QTimer(self)
        self._waiting.setSingleShot(True)
        self._waiting.timeout.connect(self._still_waiting)
        self._wait_index: int | None = None
        self._waited: int | None = None
        self.timer = QtCore.QTimer(self)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)
        self.timer.timeout.connect(self._tick)
        self.fps.valueChanged.connect(self._fps_changed)
        self.slider.valueChanged.connect(self._slider_moved)
        self.slider.sliderPressed.connect(self._interaction_changed)
        self.slider.sliderReleased.connect(self._interaction_changed)
        self.ghost_box.setChecked(state.view.ghost_target)
        self.ghost_box.toggled.connect(lambda on: self._guard("Ghost", state.set_view, ghost_target=on))
        self.unmatched.valueChanged.connect(
            lambda v: self._guard("Transfer settings", state.set_transfer_settings, unmatched_weight=v))
        self.cuts_box.toggled.connect(
            lambda on: self._guard("Transfer settings", state.set_transfer_settings, keep_cuts=on))
        self.playback.cacheProgress.connect(self._cache_progress)
        self.playback.sessionReady.connect(self._session_ready)
        self.playback.previewDrawn.connect(lambda i: self.sync(self.current()))
        self.playback.frameDrawn.connect(lambda i: self.sync(self.current()))
        self.playback.previewEnded.connect(lambda: self.sync(self.current()))
        self.playback.frameFailed.connect(self._frame_failed)
        self.playback.failed.connect(self._playback_failed)
        self.playback.message.connect(self._build_message)
        ev = state.events
        ev.meshes.connect(self.meshes_changed)
        # the Neutral pose check's verdict on the line: a new check, or its inputs changed (out of date)
        ev.results.connect(self._pose_check_changed)
        ev.markers.connect(self._pose_check_changed)
        ev.view.connect(self._view_changed)
        ev.transfer.connect(self._transfer_settings_changed)
        ev.pose.connect(lambda: self.sync(state.view.pose_index))
        self.set_enabled(False)

    def _button(self, text, tip, slot) -> QtWidgets.QToolButton:
        b = QtWidgets.QToolButton()
        b.setText(text)
        b.setToolTip(tip)
        b.clicked.connect(lambda *_: self._guard("Timeline", slot))
        return b

    def _transfer_settings_changed(self) -> None:
        """Show the model's transfer settings (an undo, a project, a recovered session)."""
        w = self.state.transfer_settings.unmatched_weight
        if self.unmatched.value() != w:
            self.unmatched.blockSignals(True)
            self.unmatched.setValue(w)
            self.unmatched.blockSignals(False)
        if self.cuts_box.isChecked() != self.state.transfer_settings.keep_cuts:
            self.cuts_box.blockSignals(True)
            self.cuts_box.setChecked(self.state.transfer_settings.keep_cuts)
            self.cuts_box.blockSignals(False)

    def _view_changed(self, name: str) -> None:
        if name == "ghost_target" and self.ghost_box.isChecked() != self.state.view.ghost_target:
            self.ghost_box.blockSignals(True)
            self.ghost_box.setChecked(self.state.view.ghost_target)
            self.ghost_box.blockSignals(False)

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
        self._reset_cache_bar()
        self.sync(self.state.view.pose_index)

    def inputs_changed(self) -> None:
        """The correspondence, meshes, poses or pins changed: serve the current transfer (or none)."""
        st = self.state
        self.playback.reset()
        stale = st.poses is not None and st.status("correspondence") == "stale"
        self.solve_button.setVisible(stale)
        self._reset_cache_bar()
        # (the tooltip: a warning of the session before is no longer true)
        if stale:
            self._say(f"correspondence out of date ({st.stale_reason()}): the poses are not "
                      "transferred until you solve again")
        elif self.playback.active:
            s = self.playback.session
            if s is None:
                self._say("factorizing the transfer...")
            else:
                self._session_ready()
        elif st.poses is not None and st.correspondence is None:
            self._say("solve the correspondence to transfer the poses")
        else:
            self._say("")
        self.sync(self.current())                  # the label: the frame shown may be from before the change

    def rig_stale(self) -> str:
        """Why the rig the frames come from is out of date ("" when it is not, or without a rig or
        poses): built here for other transfer settings or through another correspondence than the
        current ones (:meth:`~dtviewer.app.state.AppState.rig_build_stale`)."""
        st = self.state
        return st.rig_build_stale() if st.rig is not None and st.poses is not None else ""

    def set_rig_building(self, on: bool) -> None:
        """The Rig dock builds the rig (``on``): no Build rig again meanwhile; the note follows the
        built rig."""
        self._rig_building = bool(on)
        self._say(self._said, self._said_tip)

    _said = _said_tip = ""

    def _say(self, text: str, tip: str = "") -> None:
        """The info line ``text`` (its tooltip ``tip``), followed in rig mode by the note that the
        rig is out of date, with Build rig again, as the correspondence's is followed by Solve again."""
        self._said, self._said_tip = text, tip
        why = self.rig_stale()
        self.rig_button.setVisible(bool(why) and not self._rig_building
                                   and "built_from" in (self.state.rig_origin or {}))
        if why:
            note = RIG_STALE.format(why=why)
            text = f"{text}; {note}" if text else note
            tip = f"{tip}\n{note}" if tip else note
            self.rig_button.setToolTip(f"{note}: build it again from its source rig with the current "
                                       "transfer settings and correspondence (as the Rig dock's Build again)")
        pose = self.pose_check_note()
        if pose is not None:
            text = f"{text}; {pose[0]}" if text else pose[0]
            tip = f"{tip}\n{pose[1]}" if tip else pose[1]
        self.info.set_line(text, tip)
        self._place_info()

    def pose_check_note(self) -> tuple[str, str] | None:
        """``(short, full)`` when the Neutral pose dock's check of the current inputs says the
        references are not comparable (with source poses; None otherwise, and while that check is
        out of date): the line's note, its first reason and figure, and the tooltip's verdict and fix."""
        st = self.state
        res = st.result("check") if st.poses is not None else None
        if res is None or res.value.comparable:
            return None
        from dtviewer.core.check import verdict_text

        r = res.value
        first = (r.reasons or ["rotation"])[0]
        if first == "rotation":
            why = f"local rotation {r.score:.1f} deg > {r.threshold:g} deg"
        elif first == "stretch":
            why = f"local stretch {r.stretch_score:.0f} % > {r.stretch_threshold:g} %"
        else:
            why = {"mirrored": "the target is mirrored", "pose": "a source pose matches the target better",
                   "rest": "the source reference is not at rest"}.get(first, first)
        full = (f"Neutral pose: NOT COMPARABLE ({verdict_text(r).removeprefix('not comparable: ')}): every "
                "transferred frame carries the difference. Fix: pose the target like the source (the Neutral "
                "pose panel's regions, or its 'Use pose k as source reference').")
        return POSE_NOTE.format(why=why), full

    def _pose_check_changed(self, kind: str = "check") -> None:
        if kind == "check":
            self._say(self._said, self._said_tip)

    #: logical pixels the line needs beside the controls; with less (150-200 % scaling: 282 and 54
    #: at 1366x768) it goes to a row of its own under them, the dock's whole width
    INFO_BESIDE = 300

    def _place_info(self) -> None:
        """The line beside the controls when there is room for it, else on a row of its own."""
        row2 = self._row2
        controls = sum(row2.itemAt(i).widget().sizeHint().width() + row2.spacing()
                       for i in range(row2.count()) if row2.itemAt(i).widget() not in (None, self.info)
                       and not row2.itemAt(i).widget().isHidden())
        m = self.layout().contentsMargins()
        beside = self.width() - m.left() - m.right() - controls >= self.INFO_BESIDE
        if beside and self._row3.indexOf(self.info) >= 0:
            self._row3.removeWidget(self.info)
            row2.insertWidget(row2.count() - 1, self.info, 1)
            row2.setStretch(row2.count() - 1, 0)
        elif not beside and row2.indexOf(self.info) >= 0:
            row2.removeWidget(self.info)
            row2.setStretch(row2.count() - 1, 1)
            self._row3.addWidget(self.info, 1)

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        self._place_info()

    def _session_ready(self) -> None:
        s = self.playback.session
        text = f"factorized in {s.build_seconds:.2f} s" if s is not None else ""
        cut = getattr(s, "opening_cut", None)     # a rig session's says what the rig does (RigSession.opening_cut)
        names = self.state.poses.names if self.state.poses is not None else []
        warning = "" if cut is None else cut.message(names[cut.pose] if cut.pose < len(names) else None,
                                                     "tick 'Keep cuts open'")
        tip = warning
        # the target turned relative to the source (the transfer's own record, as the CLI says it)
        o = getattr(getattr(s, "transfer", None) or getattr(s, "solver", None), "orientation", None)
        turned = o.message() if o is not None else None
        if turned:
            text = f"{text}; {'note' if o.kind == 'turned' else 'warning'}: {turned}"
            tip = f"{turned}\n{tip}" if tip else turned
        self._say(f"{text}; warning: {warning}" if warning else text, tip)

    def _build_message(self, text: str) -> None:
        """The factorization's progress ("assembling 8,821 triangle pairs", "factorizing 4,099
        unknowns"), on this line while it runs: not in the window's status bar, where a build going on
        in the background replaced the line of what the user did meanwhile (an export's end, which
        the status bar alone says when the export dialog was closed)."""
        if self.playback.active and self.playback.session is None:
            self._say(f"factorizing the transfer: {text}")

    def _reset_cache_bar(self) -> None:
        """Nothing cached: "cached 0/N" for the N poses, or "no frames" without poses (a bar of 0/1
        said nothing true)."""
        n = self.n_frames
        self.cache_bar.setRange(0, max(n, 1))
        self.cache_bar.setValue(0)
        self.cache_bar.setFormat("cached %v/%m" if n else "no frames")

    def _cache_progress(self, done: int, total: int) -> None:
        if total == 0:                  # no transfer session (reset): nothing cached of the N poses
            self._reset_cache_bar()
            return
        self.cache_bar.setRange(0, max(total, 1))
        self.cache_bar.setValue(done)
        self.cache_bar.setFormat("cached %v/%m")

    def sync(self, index: int) -> None:
        """Show pose ``index`` (-1 the reference) on the slider and label, without side effects."""
        st = self.state
        n = self.n_frames
        if n == 0:
            self.frame_label.setText("no source poses")
            return
        index = index if 0 <= index < n else -1
        if self.slider.value() != index:
            self.slider.blockSignals(True)
            self.slider.setValue(index)
            self.slider.blockSignals(False)
        if index >= 0:
            self.frame_label.setText(f"frame {index + 1} of {n}: {st.poses.names[index]}")
        else:
            self.frame_label.setText(f"reference ({n} poses)")
        self.frame_label.setToolTip(self.frame_label.text())
        pb = self.playback
        if index >= 0 and pb.preview == index:
            self.frame_label.setText(self.frame_label.text() + PREVIEW_SUFFIX)
            self.frame_label.setToolTip(PREVIEW_TIP)
        elif index >= 0 and pb.unsolved == index and st.correspondence is not None:
            self.frame_label.setText(self.frame_label.text() + FAILED_SUFFIX.format(shows=pb.shows_text(True)))
            self.frame_label.setToolTip(f"this frame's transfer could not be solved ({pb.failure}); the target "
                                        f"view shows {pb.shows_text()}, not this frame")
        waiting = index >= 0 and st.correspondence is not None and pb.solving(index)
        if not waiting:
            self._waiting.stop()
            self._wait_index = self._waited = None
        elif self._waited == index:
            self.frame_label.setText(self.frame_label.text() + WAITING_SUFFIX.format(shows=pb.shows_text(True)))
            self.frame_label.setToolTip(
                "this frame's transfer is being " + ("solved" if pb.session is not None else
                                                     "factorized (the inputs changed)")
                + f"; until it is drawn the target view shows {pb.shows_text()}, not this frame")
        elif self._wait_index != index or not self._waiting.isActive():
            self._wait_index, self._waited = index, None
            self._waiting.start(WAITING_MS)

    def _still_waiting(self) -> None:
        if self._wait_index == self.current():
            self._waited = self._wait_index
            self.sync(self.current())

    def _playback_failed(self, failure) -> None:
        """The transfer could not be built: the line that said "factorizing..." says so instead."""
        if self.playback.broken:
            text = f"the transfer could not be built: {self.playback.broken}"
            self._say(text, text)

    def _frame_failed(self, index: int) -> None:
        """The shown pose's transfer failed: the label says so (and what is shown), and playback
        stops there rather than waiting on it for ever."""
        if index == self.current():
            self.pause()
        self.sync(self.current())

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
        self.state.set_pose_index(min(max(index, 0), n - 1))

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
        self._guard("Timeline", self.state.set_pose_index, int(value))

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
        rendering costs more than the meshes under software OpenGL.  While the slider is held the
        background pass waits (the dragged-to frames are solved first)."""
        self.playback.set_scrubbing(self.slider.isSliderDown())
        self.busyChanged.emit(self.playing or self.slider.isSliderDown())

    def _fps_changed(self, value: int) -> None:
        if self.timer.isActive():
            self.timer.setInterval(max(1, int(round(1000 / value))))

    def _tick(self) -> None:
        pb = self.playback
        if pb.active and pb.wanted is not None and pb.wanted >= 0 and pb.shown != pb.wanted:
            return                     # the previous frame is still being solved: do not skip frames
        n = self.n_frames
        nxt = self.current() + 1
        if nxt >= n:
            if not self.loop_box.isChecked():
                self.pause()
                return
            nxt = 0
        self._guard("Timeline", self.state.set_pose_index, nxt)
