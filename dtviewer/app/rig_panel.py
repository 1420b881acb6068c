"""The Rig dock: rig mode of the viewer (Face2Face) -- the target's blendshape rig on the timeline.

Controls on top: the rig loaded (name, blendshapes, where it came from), *Load rig...* (an ``.npz``
or a folder of blendshape meshes, as ``dtviewer transfer --target-basis`` reads them), *Build from
source rig...* (each source blendshape transferred with the full deformation transfer, the paper's
Figure 7, on a worker with progress and Cancel), *Unload*; what the target view shows (the rig's
result, the free transfer, or both: the free transfer as a translucent ghost over the rig's); and
the solve's options (objective edge/full, bounded, Tikhonov), which are stored in the model (and
the project) and make the rig results out of date when changed.

Below, the :class:`~dtviewer.app.weight_curves.WeightCurves`: every blendshape's weight over the
frames and the rig fit error, filled as the timeline's worker solves the frames, with the cursor
following the shown pose (scrubbing and playback); clicking the plot shows that frame.

The frames themselves are solved by the timeline's :class:`~dtviewer.app.timeline.PlaybackController`
(a :class:`~dtviewer.app.rig_session.RigSession` on its worker, with the same caching and
stale-request dropping as the free transfer).
"""

from __future__ import annotations

import re
from dataclasses import asdict
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Signal

from dtviewer.core.errors import DtviewerError

from .errors import ReportsFailures
from .weight_curves import WeightCurves
from .worker import LatestJob

GHOST_COLOR = (0.95, 0.55, 0.2)
GHOST_OPACITY = 0.35
DISPLAY_LABELS = {"rig": "rig", "free": "free vertices", "both": "both (free as ghost)"}


def is_rig_npz(path) -> bool:
    """True for an ``.npz`` holding a rig (``neutral`` and ``basis`` arrays)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return "basis" in z.files and "neutral" in z.files
    except (OSError, ValueError, EOFError, AttributeError):
        return False
    except Exception:  # noqa: BLE001 - a damaged zip: not a rig (the poses reader reports it)
        return False


TIKHONOV_TIP = "Tikhonov: + lambda * mean(diag(A^T A)) * |w|^2"


class SmallValueSpinBox(QtWidgets.QDoubleSpinBox):
    """A box for a small non-negative setting (a Tikhonov of 2.5e-7): it shows six significant
    digits (``2.5e-07``, ``0.001``) instead of a fixed count of decimals that shows a small value as
    0, and takes a typed number in either form.  (The value it holds is rounded to 15 decimals; the
    panel keeps the model's exact value while the box is not edited.)"""

    _PARTIAL = re.compile(r"^\s*[0-9]*\.?[0-9]*([eE][-+]?[0-9]*)?\s*$")
    _WIDEST = "8.88888e-08"

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setDecimals(15)

    def textFromValue(self, value: float) -> str:
        return f"{value:.6g}"

    def valueFromText(self, text: str) -> float:
        try:
            return float(text.strip())
        except ValueError:
            return self.value()

    def validate(self, text: str, pos: int):
        State = QtGui.QValidator.State
        try:
            value = float(text.strip())
        except ValueError:
            return (State.Intermediate if self._PARTIAL.match(text) else State.Invalid, text, pos)
        return (State.Acceptable if self.minimum() <= value <= self.maximum() else State.Intermediate, text, pos)

    def _wider(self, hint: QtCore.QSize) -> QtCore.QSize:
        fm = self.fontMetrics()
        extra = fm.horizontalAdvance(self._WIDEST) - fm.horizontalAdvance(self.textFromValue(self.maximum()))
        return QtCore.QSize(hint.width() + max(0, extra), hint.height())

    def sizeHint(self) -> QtCore.QSize:
        return self._wider(super().sizeHint())

    def minimumSizeHint(self) -> QtCore.QSize:
        return self._wider(super().minimumSizeHint())


class RigPanel(ReportsFailures, QtWidgets.QWidget):
    """The Rig dock (see the module docstring)."""

    failed = Signal(str, object)       # (title, exception)
    status = Signal(str)

    def __init__(self, state, playback, target_view, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.playback = playback
        self.view = target_view
        # a source rig to build the target's rig from once the correspondence is solved (the face
        # demo opens in rig mode this way), or None
        self.demo_rig = None
        self.demo_source = None          # the demo's source mesh, the one its source rig fits
        self.builder = LatestJob("rig", self, session=state)
        self.builder.progress.connect(self._build_progress)
        self.builder.finished.connect(self._built)
        self.builder.failed.connect(lambda f: (self._end_demo(), self._build_ended("building the rig failed"),
                                               self.failed.emit("Build rig", f)))
        self.builder.cancelled.connect(self._cancelled)
        self._build_origin: dict | None = None
        self._build_inputs: tuple | None = None     # state.rig_build_inputs() when the build started
        self._building = False
        self._ghost_poly = None
        self._session = None

        self.info = QtWidgets.QLabel("no rig: load one, or build it from a source rig")
        self.info.setWordWrap(True)
        # the rig solve's warnings (a badly conditioned system, weights beyond +-10), as the CLI says them
        self.warning = QtWidgets.QLabel("")
        self.warning.setWordWrap(True)
        self.warning.setVisible(False)
        self._warned: tuple | None = None     # (the session, its warnings) last shown
        self.load_button = QtWidgets.QPushButton("Load rig...")
        self.load_button.setToolTip("an .npz (neutral, basis, names) or a folder of blendshape meshes")
        self.load_button.clicked.connect(lambda: self._guard("Load rig", self.load_dialog))
        self.folder_button = QtWidgets.QPushButton("Load rig folder...")
        self.folder_button.clicked.connect(lambda: self._guard("Load rig", self.load_folder_dialog))
        self.build_button = QtWidgets.QPushButton("Build from source rig...")
        self.build_button.setToolTip("transfer each source blendshape onto the target (full deformation transfer)")
        self.build_button.clicked.connect(lambda: self._guard("Build rig", self.build_dialog))
        self.unload_button = QtWidgets.QPushButton("Unload")
        self.unload_button.clicked.connect(lambda: self._guard("Rig", self.state.set_rig, None))
        self.again_button = QtWidgets.QPushButton("Build again")
        self.again_button.setToolTip("build the rig again from its source rig with the current transfer settings")
        self.again_button.clicked.connect(
            lambda: self._guard("Build rig", self.build_rig, (self.state.rig_origin or {})["built_from"]))
        self.again_button.setVisible(False)
        self.cancel_button = QtWidgets.QPushButton("Cancel")
        self.cancel_button.clicked.connect(self.builder.cancel)
        self.cancel_button.setVisible(False)
        self.bar = QtWidgets.QProgressBar()
        self.bar.setVisible(False)
        self.bar.setFormat("rig %v/%m")

        self.display = QtWidgets.QComboBox()
        for key, label in DISPLAY_LABELS.items():
            self.display.addItem(label, key)
        self.display.setToolTip("the target view shows the rig's result v(d), the free transfer, or both")
        self.display.currentIndexChanged.connect(
            lambda i: self._guard("Rig", self.state.set_view, rig_display=self.display.itemData(i)))
        self.objective = QtWidgets.QComboBox()
        self.objective.addItems(["edge", "full"])
        self.objective.setToolTip("edge: Face2Face's edge form; full: the full transfer's objective in the rig")
        self.objective.currentTextChanged.connect(
            lambda t: self._guard("Rig", self.state.set_rig_settings, objective=t))
        self.bounded = QtWidgets.QCheckBox("bounded [0, 1]")
        self.bounded.toggled.connect(lambda on: self._guard("Rig", self.state.set_rig_settings, bounded=on))
        self.tikhonov = SmallValueSpinBox()
        self.tikhonov.setRange(0.0, 10.0)
        self.tikhonov.setSingleStep(1e-4)
        self.tikhonov.setToolTip(TIKHONOV_TIP)
        self._tikhonov_shown = self.tikhonov.value()      # what the box took the model's value as
        self._tikhonov_typed = False             # the user typed in the box since it last committed
        self.tikhonov.lineEdit().textEdited.connect(lambda _: setattr(self, "_tikhonov_typed", True))
        self.tikhonov.editingFinished.connect(lambda: self._guard("Rig", self._tikhonov_edited))

        row = QtWidgets.QHBoxLayout()
        for w in (self.load_button, self.folder_button, self.build_button, self.again_button, self.unload_button, self.bar,
                  self.cancel_button):
            row.addWidget(w)
        row.addStretch(1)
        row2 = QtWidgets.QHBoxLayout()
        row2.addWidget(QtWidgets.QLabel("show"))
        row2.addWidget(self.display)
        row2.addSpacing(12)
        row2.addWidget(QtWidgets.QLabel("objective"))
        row2.addWidget(self.objective)
        row2.addWidget(self.bounded)
        row2.addWidget(QtWidgets.QLabel("Tikhonov"))
        row2.addWidget(self.tikhonov)
        row2.addStretch(1)
        self.curves = WeightCurves()
        self.curves.frame_requested.connect(lambda i: self._guard("Rig", self.state.set_pose_index, i))
        self.curves.highlighted.connect(self._highlighted)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 2, 4, 2)
        layout.addWidget(self.info)
        layout.addWidget(self.warning)
        layout.addLayout(row)
        layout.addLayout(row2)
        layout.addWidget(self.curves, 1)

        self._sync_timer = QtCore.QTimer(self)
        self._sync_timer.setSingleShot(True)
        self._sync_timer.setInterval(WeightCurves.REDRAW_MS)
        self._sync_timer.timeout.connect(self.sync_curves)

        ev = state.events
        ev.rig.connect(self._rig_changed)
        ev.transfer.connect(self._rig_changed)      # a built rig may no longer be what a build gives
        ev.pose.connect(lambda: self.curves.set_frame(self.state.view.pose_index))
        ev.view.connect(self._view_changed)
        ev.meshes.connect(self._update_enabled)
        ev.correspondence.connect(self._update_enabled)
        # a built rig may have gone through another correspondence (with no rig, the dock's line stays:
        # it may say why a build was stopped)
        ev.correspondence.connect(lambda: self.state.rig is not None and self._show_rig())
        for e in (ev.meshes, ev.correspondence, ev.rig, ev.transfer):
            e.connect(self._drop_stale_build)
        for e in (ev.meshes, ev.correspondence, ev.pins):
            e.connect(self._inputs_changed)
        ev.results.connect(lambda kind: kind == "rig" and self.show_warnings())
        playback.sessionReady.connect(self._session_ready)
        playback.frameDrawn.connect(self._frame_drawn)
        # the ghost is the drawn frame's free transfer: not drawn over another frame's preview
        playback.previewDrawn.connect(lambda i: self._set_ghost(None))
        playback.cacheProgress.connect(lambda *_: self._sync_timer.isActive() or self._sync_timer.start())
        self._rig_changed()

    # -- loading ------------------------------------------------------------
    def load_rig(self, path) -> None:
        """Load the target's rig from an ``.npz`` or a folder (the CLI's reader and messages)."""
        from dtviewer.core.subspace import load_target_basis
        from dtviewer.core.thread_warnings import recorded_warnings

        st = self.state
        if st.target is None:
            raise DtviewerError(f"{path}: load the target before its rig.")
        from .stamps import stamp_after, stamp_before

        begun = stamp_before(path)             # what the file (or folder) holds: told if it changes
        with recorded_warnings() as caught:   # e.g. the target's own file left out
            rig = load_target_basis(path, st.target)
        rig.file_stamp = stamp_after(begun)
        if Path(path).is_file():
            from .project import note_read

            note_read(path)      # what it holds, should it become a project's own file
        st.set_rig(rig, {"path": str(Path(path))})
        notes = "; ".join(str(w.message) for w in caught)
        self.status.emit(f"rig {Path(path).name}: {rig.K} blendshapes" + (f"  ({notes})" if notes else ""))

    def load_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Load target rig", "", "Rig (*.npz);;All files (*)")
        if path:
            self.load_rig(path)

    def load_folder_dialog(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Folder of target blendshapes")
        if path:
            self.load_rig(path)

    def build_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Source rig to transfer", "",
                                                        "Rig (*.npz);;All files (*)")
        if path:
            self.build_rig(path)

    def build_rig(self, source_rig_path) -> bool:
        """Build the target's rig by transferring each blendshape of the source rig (a worker job
        with progress and Cancel); the result becomes the rig. False when nothing was started."""
        from dtviewer.core.subspace import build_target_rig_iter, load_target_basis

        st = self.state
        if st.source is None or st.target is None:
            raise DtviewerError("load the source and the target before building a rig")
        corr = st.correspondence
        if corr is None and (st.source.faces.shape != st.target.faces.shape
                             or not np.array_equal(st.source.faces, st.target.faces)):
            raise DtviewerError("solve (or load) the correspondence first: the source blendshapes are "
                                "transferred through it")
        srig = load_target_basis(source_rig_path, st.source, role="source")
        source, target, pairs = st.source, st.target, None if corr is None else corr.pairs
        # every transfer setting (the unmatched weight; 'Keep cuts open': the target's coincident
        # vertices stay apart, so shapes that open the source's lips open the target's) goes to the
        # build and into the rig's origin, and is part of the build's inputs: a change during the
        # build stops it, one after makes the rig out of date (state.rig_build_stale)
        settings = st.transfer_settings
        kwargs = asdict(settings)
        # the origin records what the rig is built for: those settings and the correspondence it
        # goes through (state.rig_build_record), which state.rig_build_stale compares with the current ones
        self._build_origin = {"built_from": str(Path(source_rig_path)), **st.rig_build_record()}
        self._build_inputs = st.rig_build_inputs()
        self.bar.setRange(0, srig.K)
        self.bar.setValue(0)
        self.bar.setVisible(True)
        self.cancel_button.setVisible(True)
        self.build_button.setEnabled(False)
        self._building = True
        self.info.setText(f"building the target rig from {Path(source_rig_path).name} ({srig.K} blendshapes)...")
        self.builder.start(lambda: build_target_rig_iter(source, srig, target, pairs, **kwargs))
        return True

    def _build_progress(self, p) -> None:
        self.bar.setRange(0, max(p.total, 1))
        self.bar.setValue(p.done)

    def _built(self, rig) -> None:
        origin, self._build_origin = self._build_origin, None
        inputs, self._build_inputs = self._build_inputs, None     # over: its own rig event stops nothing
        self._build_ended(f"target rig built: {rig.K} blendshapes")
        self._guard("Build rig", self.state.set_rig, rig, origin, built_for=inputs)

    def _drop_stale_build(self) -> None:
        """The target, the source, the correspondence or the rig changed while a build runs: the
        rig it would give belongs to the old inputs (or would override the later load or unload),
        so the build is stopped and its result dropped."""
        if not self.builder.busy or self._build_inputs is None:
            return
        why = self.state.rig_build_change(self._build_inputs)
        if why:
            self.builder.drop()
            self._build_origin = None
            self._building = False
            if self.build_demo_rig():        # the demo's build, started again at once for the new inputs
                return
            # the demo's automatic build starts again once the inputs settle (a rig loaded meanwhile
            # has ended it: _rig_changed ran first)
            message = f"building the rig was stopped: {why} during the build; " + (
                f"it is built again from {self.demo_rig.name} once the correspondence is current (Solve "
                "again, or undo the edit)" if self.demo_rig is not None else "build it again")
            self._build_ended(message)
            self.info.setText(message)          # stays in the dock (a load's message follows in the status bar)

    def build_demo_rig(self) -> bool:
        """The face demo's rig mode: once the correspondence is current, build the target's rig from
        the demo's source rig (:attr:`demo_rig`).  A build stopped as stale (the inputs changed while
        it ran) is started again when the correspondence is current again, at once when it still is
        (e.g. after a new unmatched weight); it ends once a rig is there (built or loaded), the
        build is cancelled or fails, or the source is not the demo's any more.  True when a build
        started."""
        st = self.state
        if self.demo_rig is None:
            return False
        if st.rig is not None or st.source is not self.demo_source:
            self.demo_rig = None             # the user's rig, or a source the demo's rig does not fit
            return False
        if st.correspondence is None or self.building:
            return False
        if not self._guard("Build rig", self.build_rig, self.demo_rig):
            self.demo_rig = None
        return self._building

    def _end_demo(self) -> str:
        """The demo's automatic build ends (cancelled, failed): returns how to build it by hand."""
        path, self.demo_rig = self.demo_rig, None
        return "" if path is None else f"; Build from source rig... with {path} builds it"

    def _cancelled(self) -> None:
        how = self._end_demo()
        self._build_ended("building the rig was cancelled" + how)
        if how:
            self.info.setText("building the rig was cancelled" + how)

    def _build_ended(self, message: str) -> None:
        """The build ended (``message``: how): said on the dock's own line, not in the window's status
        bar, where a build ending in the background (the face demo's, or one the user left running)
        replaced the line of what the user did meanwhile (a save, an export's end).  A built rig is
        said by the line about the rig (:meth:`_show_rig`, once the model has it)."""
        self._building = False
        self._build_inputs = None
        self.bar.setVisible(False)
        self.cancel_button.setVisible(False)
        self.build_button.setEnabled(True)
        self._rig_changed()
        if not message.startswith("target rig built"):
            self.info.setText(message if self.state.rig is None else f"{message}; {self.info.text()}")

    def flush(self, timeout_ms: int = 60000) -> bool:
        """Spin the event loop until the rig is built and every frame's weights and fit error are
        in the curves (screenshots, scripts); True when done."""
        import time

        deadline = time.monotonic() + timeout_ms / 1000

        def pending() -> bool:
            if self.builder.busy or (self.state.correspondence is not None and
                                     self.demo_rig is not None):
                return True
            if self.state.rig is None or not self.playback.active:
                return False
            s = self.rig_session()
            return s is None or not np.isfinite(s.fit).all()

        while pending() and time.monotonic() < deadline:
            QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        if self.rig_session() is not None:
            self.sync_curves()
            self.curves.flush()
        return not pending()

    @property
    def building(self) -> bool:
        return self._building or self.builder.busy

    def shutdown(self) -> None:
        self._sync_timer.stop()
        self.builder.shutdown(10000)
        self.curves.shutdown()

    # -- model -> widgets ---------------------------------------------------------
    def _update_enabled(self) -> None:
        st = self.state
        self.load_button.setEnabled(st.target is not None)
        self.folder_button.setEnabled(st.target is not None)
        self.build_button.setEnabled(st.source is not None and st.target is not None and not self._building)

    def _rig_changed(self) -> None:
        st = self.state
        rig, s = st.rig, st.rig_settings
        for w, value in ((self.objective, s.objective), (self.bounded, s.bounded), (self.tikhonov, s.tikhonov)):
            w.blockSignals(True)
            if w is self.objective:
                w.setCurrentText(value)
            elif w is self.bounded:
                w.setChecked(value)
            else:
                w.setValue(value)
                self._tikhonov_shown = w.value()
                # a value the box rounds is kept exactly (see _tikhonov_edited): the tooltip gives it
                w.setToolTip(TIKHONOV_TIP + ("" if w.textFromValue(w.value()) == f"{value:.10g}" else
                                             f" -- now {value:.10g} (shown rounded; kept exactly unless you edit it)"))
            w.blockSignals(False)
        self._view_changed("rig_display")
        self.unload_button.setEnabled(rig is not None)
        if rig is not None:
            self.demo_rig = None             # a rig is there (built or loaded): nothing to build any more
        self._update_enabled()
        self._show_rig()
        self.show_warnings()
        self.curves.set_bounds(s.bounds)
        if rig is None:
            self.curves.clear()
            self._set_ghost(None)
        elif st.poses is not None:
            self._empty_curves()

    def _tikhonov_edited(self) -> None:
        """The Tikhonov box committed (Enter, or focus leaving it): the model takes its value, unless
        the box still holds what the model's value was shown as and the user typed nothing (focus
        passing through it): a value the box shows rounded (six significant digits; 1.234567891e-7
        reads 1.23457e-07) is kept exactly unless the user edits it."""
        box = self.tikhonov
        typed, self._tikhonov_typed = self._tikhonov_typed, False   # a 0 typed over 1e-16 is a 0
        if not typed and box.value() == self._tikhonov_shown:
            return
        self.state.set_rig_settings(tikhonov=box.value())

    def _show_rig(self) -> None:
        """The dock's line on the rig (what it is, whether it is out of date) and Build again."""
        st = self.state
        rig, s = st.rig, st.rig_settings
        self.again_button.setVisible(bool(st.rig_build_stale()) and not self._building)
        if not self._building:
            if rig is None:
                self.info.setText("no rig: load one, or build it from a source rig")
            else:
                origin = st.rig_origin or {}
                where = (f"built from {Path(origin['built_from']).name}" if "built_from" in origin else
                         Path(origin["path"]).name if "path" in origin else "in memory")
                self.info.setText(f"rig: {rig.K} blendshapes ({where}); {s.objective} objective"
                                  f"{', bounded' if s.bounded else ''}"
                                  f"{f', Tikhonov {s.tikhonov:g}' if s.tikhonov else ''}{self._build_note()}")

    def _empty_curves(self) -> None:
        """The loaded rig's curves over the poses, with no frame's weights yet (rig and poses loaded)."""
        st = self.state
        self.curves.set_rig(st.rig.names, len(st.poses), st.poses.names)
        self.curves.set_frame(st.view.pose_index)

    def _inputs_changed(self) -> None:
        """New poses, pins or correspondence: the rig's results are a new session's (being built, or
        one an undo brought back, which fills them when ready); the curves show nothing of the old one."""
        st = self.state
        if st.rig is not None and st.poses is not None and self.rig_session() is None:
            self._empty_curves()
            self._set_ghost(None)
        self.show_warnings()

    def _build_note(self) -> str:
        """For a rig built here for other inputs than the current ones (transfer settings, the
        correspondence): that it is out of date, with what and how to make it current."""
        why = self.state.rig_build_stale()
        return f"; out of date ({why}): Build again to bring it up to date" if why else ""

    def _view_changed(self, name: str) -> None:
        if name != "rig_display":
            return
        mode = self.state.view.rig_display
        i = self.display.findData(mode)
        if self.display.currentIndex() != i:
            self.display.blockSignals(True)
            self.display.setCurrentIndex(i)
            self.display.blockSignals(False)
        s = self.playback.session
        if hasattr(s, "display") and s.display != mode:
            s.display = mode                     # what the session hands out; redraw the pose shown
            self.playback.invalidate_shown()
            if self.state.view.pose_index >= 0:
                self.playback.show(self.state.view.pose_index)
        if mode != "both":
            self._set_ghost(None)

    # -- frames -------------------------------------------------------------------
    def rig_session(self):
        """The timeline's rig session, or None (no rig, or not built yet)."""
        s = self.playback.session
        return s if hasattr(s, "rig") and s.rig is self.state.rig else None

    def _session_ready(self) -> None:
        s = self.rig_session()
        if s is None:
            return
        s.display = self.state.view.rig_display
        st = self.state
        self.curves.set_rig(s.names, s.n_frames, st.poses.names if st.poses is not None else None)
        self.curves.set_frame(st.view.pose_index)
        self.sync_curves()
        self.show_warnings()

    def show_warnings(self) -> None:
        """The rig solve's warnings (:meth:`~dtviewer.app.rig_session.RigSession.warnings`: a badly
        conditioned K x K system, weights beyond +-10 among the frames solved so far) under the
        dock's line, as the command line prints them (with the dock's options as the fixes).  They
        are the warnings of the rig results the frames come from: once those are out of date (other
        solve options, poses, pins, correspondence; being solved again), the last ones are greyed
        and said to be out of date until the new results' replace them."""
        st = self.state
        s = self.rig_session()
        res = st.result("rig")
        if s is not None and res is not None and res.value is s:
            texts = s.warnings(st.poses.names if st.poses is not None else None)
            self._warned = (s, texts) if texts else None
            self._set_warning("\n".join(f"warning: {t}" for t in texts), stale=False)
        elif self._warned is not None and st.rig is not None:
            old = self._warned[0]
            why = ("the rig's solve options changed" if old.settings != st.rig_settings else "its inputs changed")
            self._set_warning("\n".join(f"out of date ({why}; solved again): warning: {t}" for t in self._warned[1]),
                              stale=True)
        else:
            self._warned = None
            self._set_warning("", stale=False)

    def _set_warning(self, text: str, stale: bool) -> None:
        self.warning.setText(text)
        self.warning.setToolTip(text)
        self.warning.setStyleSheet("color: gray;" if stale else "color: #b35900;")
        self.warning.setVisible(bool(text))

    def sync_curves(self) -> None:
        """All frames solved so far into the curves (one redraw), and the warnings about them."""
        s = self.rig_session()
        self.show_warnings()
        if s is None or self.curves.n_frames != s.n_frames or len(self.curves.names) != s.rig.K:
            return
        self.curves.set_weights(s.weights)
        self.curves.set_fit_error(s.fit[:, 0], s.fit[:, 1])
        self.curves.set_frame(self.state.view.pose_index)

    def _frame_drawn(self, index: int) -> None:
        s = self.rig_session()
        if s is None:
            return
        self.curves.set_frame_values(index, s.weights[index], float(s.fit[index, 0]), float(s.fit[index, 1]))
        if s.display == "both":
            self._set_ghost(s.free.cached(index))

    def _set_ghost(self, Y) -> None:
        """The free transfer drawn translucent over the rig's result (None: no ghost)."""
        import pyvista as pv

        from .vtk_arrays import faces_to_vtk

        plotter = self.view.plotter
        if Y is None:
            if "rig-ghost" in plotter.actors:
                plotter.remove_actor("rig-ghost", render=False)
                self.view.render()
            self._ghost_poly = None
            return
        if self._ghost_poly is not None and "rig-ghost" in plotter.actors and \
                self._ghost_poly.n_points == len(Y):
            self._ghost_poly.points = np.asarray(Y, np.float32)
            self._ghost_poly.Modified()
        else:
            self._ghost_poly = pv.PolyData(np.asarray(Y, np.float32), faces_to_vtk(self.state.target.faces))
            plotter.add_mesh(self._ghost_poly, name="rig-ghost", color=GHOST_COLOR, opacity=GHOST_OPACITY,
                             pickable=False, reset_camera=False, render=False, smooth_shading=False)
        self.view.render()

    def _highlighted(self, k: int) -> None:
        s = self.state.rig
        if s is not None and 0 <= k < s.K:
            self.status.emit(f"blendshape {s.names[k]}")
