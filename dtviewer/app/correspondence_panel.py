"""Correspondence: solve on a worker thread with a live preview, parameters, the quality report.

The solve runs :func:`dtviewer.core.correspondence.correspond_iter` as a
:class:`~dtviewer.app.worker.LatestJob` and stores the result in the document model with its
fingerprint (the hashes of both meshes and the markers, and the solve settings).  The parameter
widgets edit the model's solve settings (``state.correspondence_params``, undoable), so changing
one makes the correspondence made with the old ones out of date.  The panel shows the model's
correspondence status: the report of a current correspondence; the report greyed with "out of
date -- Solve again" when the markers, the meshes or the solve settings changed since (the Solve
button then reads "Solve again": one click recomputes); "not solved" otherwise.  Progress items carry the current deformed
source: ``preview(vertices)`` asks the window to draw it over the target at most every
:data:`PREVIEW_MS` milliseconds (``preview(None)``: the solve is over).

The panel talks to the model only and emits signals (``preview``, ``status``, ``failed``); the
colour-mode buttons and the overlay checkbox are bound to the model's view settings.
"""

from __future__ import annotations

import time

from PySide6 import QtCore, QtWidgets

from .errors import ReportsFailures
from .mesh_facts import MeshFacts
from .colors import partial_map_report, unmatched_text
from .state import COLOR_MODES as MODES
from .worker import LatestJob, sized_work

PREVIEW_MS = 100

COLOR_MODES = tuple(zip(MODES, ("Plain", "Colour field (source -> matched target)", "Fit distance heatmap",
                                "Unmatched triangles")))

REPORT_ROWS = (("pairs", "Triangle pairs", "{:d}"),
               ("source_coverage", "Source coverage", "{:.1%}"),
               ("target_coverage", "Target coverage", "{:.1%}"),
               ("mean_distance_pct", "Mean distance", "{:.3f} % of diag"),
               ("p95_distance_pct", "95th pct distance", "{:.3f} % of diag"),
               ("max_distance_pct", "Max distance", "{:.3f} % of diag"),
               ("marker_residual_max", "Max marker residual", "{:.3g}"),
               ("flipped", "Flipped triangles", "{:d}"),
               ("seconds", "Solve time", "{:.1f} s"))

STALE_STYLE = "color: #d9822b; font-weight: bold;"
GREY = "color: #888;"
VERDICT_STYLE = {"good": "font-weight: bold; color: #2e9e4f;", "check": "font-weight: bold; color: #d9822b;",
                 "poor": "font-weight: bold; color: #d63a3a;"}


def report_notes(report: dict) -> list[str]:
    """What the command line warns about a solve, from its report: markers that fit no rotation and
    scale, the target turned or mirrored relative to the source, faces wound against their
    neighbours (treated as turned)."""
    notes = []
    if report.get("markers_unrelated"):
        notes.append("warning: " + report["markers_unrelated"])
    if report.get("orientation_message"):
        notes.append(("note: " if report.get("orientation") == "turned" else "warning: ")
                     + report["orientation_message"])
    for side in ("source", "target"):
        if report.get(f"{side}_rewound"):
            notes.append(f"warning: {report[f'{side}_rewound']:,} {side} faces are wound against their neighbours: "
                         "the correspondence treats them as turned; fix the normals in the modeller, e.g. "
                         "Recalculate Outside")
    return notes


class WrappedLabel(QtWidgets.QLabel):
    """A word-wrapped label that is never given fewer lines than its text needs at its width.  In
    the panel's form, inside the dock's scroll area, a wrapped field got the height of fewer lines
    than it wrapped to ("Source unmatched" on three lines showed one and two halves)."""

    def __init__(self, text: str = "", parent=None) -> None:
        super().__init__(text, parent)
        self.setWordWrap(True)

    def _fit(self) -> None:
        if self.width() <= 0:
            return
        was = self.minimumHeight()
        self.setMinimumHeight(0)          # heightForWidth counts the minimum in: the text's own height
        h = self.heightForWidth(self.width())
        self.setMinimumHeight(max(h, 0) if h > 0 else was)

    def setText(self, text: str) -> None:  # noqa: N802
        super().setText(text)
        self._fit()

    def resizeEvent(self, event) -> None:  # noqa: N802
        super().resizeEvent(event)
        self._fit()


def progress_words(p, steps: int = 0) -> str:
    """A progress item of the correspondence solve in words: ``"fitting the source to the target:
    step 2 of 7"``."""
    message = p.message or ""
    if p.phase == "align":
        return "aligning the target to the source with the markers"
    if p.phase == "markers":
        if "search structure" in message:
            return "preparing: indexing the target's surface"
        if "factorizing" in message:
            return "preparing: setting up the fit"
        if message.startswith("decimating"):
            return "preparing: a decimated copy of the big source"
        if message.startswith("carried"):
            return "carrying the decimated fit to the full source"
        return "fitting the source to the markers"
    if p.phase == "closest":
        step = p.data.get("step")
        n = p.data.get("steps") or steps or (p.total - 5 if p.total else 0)
        if step is not None and n:
            return f"fitting the source to the target: step {step} of {n}"
        return "fitting the source to the target"
    if p.phase == "map":
        if p.done >= p.total:
            return "done"
        return "pairing the triangles" if "pairing" in message else "measuring the fit"
    return message or p.phase


def steps_text(steps) -> str:
    """The w closest steps as the line edit shows them: short (``1, 10, 100``) where that is the
    exact value, else every digit a float needs to read back the same (``1.23456789``), so the
    text parsed again is the model's steps, never a rounded copy of them."""
    return ", ".join(f"{w:g}" if float(f"{w:g}") == float(w) else repr(float(w)) for w in steps)


def fit_verdict(state) -> tuple[str, str] | None:
    """``(level, sentence)`` of the current correspondence's fit (:func:`dtviewer.core.quality.verdict`:
    ``good``, ``check`` or ``poor``), judged as the panel judges it (its worst regions once measured,
    the whole target when both meshes are known closed surfaces); None without a current one."""
    from dtviewer.core.quality import verdict

    res = state.result("correspondence")
    report = getattr(res.value, "report", None) if res is not None else None
    if not report or state.source is None or state.target is None:
        return None
    fit = state.result("distances")
    facts = MeshFacts.of(state)
    whole = facts.closed(state.source) is True and facts.closed(state.target) is True
    return verdict(report, state.source.n_faces, current_regions(state, fit), whole_target=whole)


def current_regions(state, fit) -> list[dict] | None:
    """The worst regions of the fit distances ``fit`` (a result, or None: not measured), named after
    the markers as they are now: a marker renamed after the fit keeps no old name in the panel, its
    verdict or an export's manifest (the fit itself does not change with a name).  The fit's own
    list when no name changed."""
    from dtviewer.core.quality import named_regions

    if fit is None or state.source is None:
        return None
    return named_regions(fit.value.regions, state.to_markers() if state.markers else None, state.source)


class CorrespondencePanel(ReportsFailures, QtWidgets.QWidget):
    """Solve / Cancel, progress, parameters, colour modes and the quality report."""

    solved = QtCore.Signal(object)        # the Correspondence, after a finished solve
    preview = QtCore.Signal(object)       # (n_s, 3) deformed source while solving; None when over
    centerRequested = QtCore.Signal(object)   # a worst region (dict): centre the cameras on it
    regionSelected = QtCore.Signal(object)    # {"source": ids, "target": ids} to highlight; {} clears
    status = QtCore.Signal(str)           # a status-bar line
    landed = QtCore.Signal(str)           # a status-bar line about the solve's result, true of the inputs now
    failed = QtCore.Signal(str, object)   # (title, Failure or exception)

    def __init__(self, state, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.solver = LatestJob("solve", self, session=state)   # lands in this session only
        self.solver.progress.connect(self._progress)
        self.solver.finished.connect(self._finished)
        self.solver.failed.connect(self._failed)
        self.solver.cancelled.connect(self._cancelled)
        self.solver.busyChanged.connect(self._busy_changed)
        self._inputs = None
        self._running_words = ""
        self._landing = False             # True while a finished solve's result is being stored
        self._steps = 0
        self.progress_items = 0
        self._preview_vertices = None
        self._last_preview = 0.0
        self._preview_timer = QtCore.QTimer(self)
        self._preview_timer.setSingleShot(True)
        self._preview_timer.timeout.connect(self._draw_preview)

        self.solve_button = QtWidgets.QPushButton("Solve")
        self.solve_button.setToolTip("compute the triangle map from the markers (Ctrl+R)")
        self.cancel_button = QtWidgets.QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.bar = QtWidgets.QProgressBar()
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.phase = QtWidgets.QLabel("not solved")
        self.phase.setWordWrap(True)

        params = QtWidgets.QGroupBox("Parameters")
        form = QtWidgets.QFormLayout(params)
        form.setFieldGrowthPolicy(QtWidgets.QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        from dtviewer.core.correspondence import CorrespondenceParams

        defaults = CorrespondenceParams()  # the widgets start at the core's documented defaults
        self.w_smooth = self._spin(defaults.w_smooth, 0.0, 1e3)
        self.w_identity = self._spin(defaults.w_identity, 1e-6, 1e3, decimals=6)
        self.map_threshold = self._spin(defaults.map_threshold, 0.001, 1.0, decimals=3)
        self.schedule = QtWidgets.QLineEdit(steps_text(defaults.w_closest))
        self.schedule.setToolTip("closest-point weights w_C, one solve step each")
        form.addRow("w smooth", self.w_smooth)
        form.addRow("w identity", self.w_identity)
        form.addRow("w closest steps", self.schedule)
        form.addRow("map threshold", self.map_threshold)
        self.decimate_big = QtWidgets.QCheckBox("Big sources: fit a decimated copy first")
        self.decimate_big.setToolTip(
            f"Sources of more than {defaults.coarse_above:,} triangles run the closest-point steps on a "
            f"copy decimated to {defaults.coarse_triangles:,} triangles and only the last one on the full "
            "mesh: about twice as fast, a slightly different map. Off: every step on the full mesh.")
        self.decimate_big.setChecked(defaults.coarse_above > 0)
        self._coarse_above = defaults.coarse_above      # the threshold the box turns back on
        form.addRow(self.decimate_big)

        show = QtWidgets.QGroupBox("Inspect")
        vbox = QtWidgets.QVBoxLayout(show)
        self.mode_buttons: dict[str, QtWidgets.QRadioButton] = {}
        group = QtWidgets.QButtonGroup(self)
        for key, label in COLOR_MODES:
            b = QtWidgets.QRadioButton(label)
            group.addButton(b)
            self.mode_buttons[key] = b
            vbox.addWidget(b)
        self.mode_buttons[state.view.color_mode].setChecked(True)
        for key, b in self.mode_buttons.items():
            b.toggled.connect(lambda on, k=key: on and self._guard("Colour", state.set_view, color_mode=k))
        self.show_deformed = QtWidgets.QCheckBox("Show deformed source over target")
        self.show_deformed.setChecked(state.view.show_deformed)
        self.show_deformed.toggled.connect(lambda on: self._guard("Overlay", state.set_view, show_deformed=on))
        vbox.addWidget(self.show_deformed)

        self.report = QtWidgets.QGroupBox("Quality")
        rform = QtWidgets.QFormLayout(self.report)
        self.report_labels: dict[str, QtWidgets.QLabel] = {}
        for key, label, _ in REPORT_ROWS:
            lab = QtWidgets.QLabel("-")
            self.report_labels[key] = lab
            rform.addRow(label, lab)
        # the partial map: each mesh's unmatched share and regions (the "Unmatched triangles" colouring)
        self.unmatched_labels: dict[str, QtWidgets.QLabel] = {}
        for side in ("source", "target"):
            lab = WrappedLabel("-")
            lab.setToolTip(f"{side} triangles the map does not reach, in edge-connected regions named by "
                           "their place in the mesh's bounding box")
            self.unmatched_labels[side] = lab
            rform.addRow(f"{side.capitalize()} unmatched", lab)

        # the verdict in words, and the regions that fit worst (each with a button to look at it)
        self.verdict = QtWidgets.QLabel("")
        self.verdict.setWordWrap(True)
        self.verdict.setVisible(False)
        self.regions_box = QtWidgets.QGroupBox("Worst regions")
        rbox = QtWidgets.QVBoxLayout(self.regions_box)
        rbox.setContentsMargins(4, 4, 4, 4)
        self.regions = QtWidgets.QListWidget()
        self.regions.setToolTip("select a region to highlight it on both meshes; Centre moves the cameras there")
        self.regions.currentRowChanged.connect(self._region_selected)
        rbox.addWidget(self.regions)
        self.regions_box.setVisible(False)
        self.region_items: list[dict] = []

        row = QtWidgets.QHBoxLayout()
        row.addWidget(self.solve_button)
        row.addWidget(self.cancel_button)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addLayout(row)
        layout.addWidget(self.bar)
        layout.addWidget(self.phase)
        layout.addWidget(self.verdict)
        layout.addWidget(self.regions_box)
        layout.addWidget(show)
        layout.addWidget(self.report)
        layout.addWidget(params)
        layout.addStretch(1)
        self.solve_button.clicked.connect(lambda: self._guard("Solve", self.solve))
        self.cancel_button.clicked.connect(self.cancel)
        state.events.correspondence.connect(self.refresh)
        state.events.meshes.connect(self._update_solve_button)
        self._update_solve_button()
        # an edit while a solve runs: its headline says the result will be out of date (or not any more)
        for signal in (state.events.markers, state.events.meshes, state.events.solve_settings):
            signal.connect(lambda: self.running and not self._landing and self._show_running())
        state.events.solve_settings.connect(self._show_params)
        for spin in (self.w_smooth, self.w_identity, self.map_threshold):
            spin.valueChanged.connect(self._params_edited)
        self.schedule.editingFinished.connect(self._params_edited)
        self.decimate_big.toggled.connect(self._params_edited)
        self._show_params()
        state.events.results.connect(lambda kind: kind == "distances" and self.refresh())
        # a rename leaves the correspondence current: the regions and the verdict take the new name
        state.events.markers.connect(lambda: self._show_verdict(state.status("correspondence"),
                                                                state.shown("correspondence")))
        state.events.view.connect(self._view_changed)
        MeshFacts.of(state).ready.connect(self.refresh)     # a big mesh's closed-surface test done
        self.refresh()

    @staticmethod
    def _spin(value, lo, hi, decimals=3) -> QtWidgets.QDoubleSpinBox:
        s = QtWidgets.QDoubleSpinBox()
        s.setDecimals(decimals)
        s.setRange(lo, hi)
        s.setValue(value)
        # a typed value is committed on Enter or on leaving the box (and before Save, Export and
        # closing: actions.commit_pending_edits), not per keystroke: typing 12.5 is one undo step
        # and one out-of-date correspondence, never the 12 on the way
        s.setKeyboardTracking(False)
        return s

    def _view_changed(self, name: str) -> None:
        v = self.state.view
        if name == "color_mode" and not self.mode_buttons[v.color_mode].isChecked():
            b = self.mode_buttons[v.color_mode]
            b.blockSignals(True)
            b.setChecked(True)
            b.blockSignals(False)
        elif name == "show_deformed" and self.show_deformed.isChecked() != v.show_deformed:
            self.show_deformed.blockSignals(True)
            self.show_deformed.setChecked(v.show_deformed)
            self.show_deformed.blockSignals(False)

    # -- parameters ---------------------------------------------------------
    def params(self):
        from dtviewer.core.correspondence import CorrespondenceParams
        from dtviewer.core.errors import DtviewerError

        try:
            steps = tuple(float(x) for x in self.schedule.text().replace(";", ",").split(",") if x.strip())
        except ValueError:
            raise DtviewerError(f"w closest steps {self.schedule.text()!r}: give comma-separated numbers, "
                                "e.g. 1, 10, 100, 1000, 5000") from None
        # the model's settings with the five the panel shows (a loaded correspondence's other
        # settings, e.g. its iterations per step or its decimation threshold, are kept)
        current = self.state.correspondence_params.to_dict()
        on = self.decimate_big.isChecked()
        coarse_above = (current["coarse_above"] or self._coarse_above) if on else 0
        same = tuple(current["w_closest"]) == steps
        return CorrespondenceParams(**{**current,
                                       "w_smooth": self._value(self.w_smooth, current["w_smooth"]),
                                       "w_identity": self._value(self.w_identity, current["w_identity"]),
                                       "w_closest": current["w_closest"] if same else (steps or (1.0,)),
                                       "map_threshold": self._value(self.map_threshold, current["map_threshold"]),
                                       "coarse_above": coarse_above}).validate()

    @staticmethod
    def _value(spin, model: float) -> float:
        """The spin box's value, or the model's exact one while the box shows it (rounded to the
        box's decimals): a setting the box cannot show exactly, such as a loaded correspondence's
        w identity 0.00005, is kept unless the user edits the box."""
        shown = min(max(round(float(model), spin.decimals()), spin.minimum()), spin.maximum())
        return float(model) if abs(spin.value() - shown) <= 0.25 * 10 ** -spin.decimals() else spin.value()

    def _params_edited(self) -> None:
        """A parameter widget changed: the model's solve settings follow (the correspondence made
        with the old ones goes out of date; undoable)."""
        self._guard("Solve settings", lambda: self.state.set_correspondence_params(self.params()))

    def _show_params(self) -> None:
        """The model's solve settings in the widgets (undo, a loaded correspondence, a project)."""
        p = self.state.correspondence_params
        for w, v in ((self.w_smooth, p.w_smooth), (self.w_identity, p.w_identity),
                     (self.map_threshold, p.map_threshold)):
            if abs(w.value() - v) > 0.5 * 10 ** -w.decimals():
                w.blockSignals(True)
                w.setValue(v)
                w.blockSignals(False)
            # a value the box rounds is kept exactly (see _value): the tooltip gives it
            w.setToolTip("" if self._value(w, v) == w.value() else
                         f"{v:.10g} (shown rounded; kept exactly unless you edit it)")
        if p.coarse_above > 0:
            self._coarse_above = p.coarse_above
        if self.decimate_big.isChecked() != (p.coarse_above > 0):
            self.decimate_big.blockSignals(True)
            self.decimate_big.setChecked(p.coarse_above > 0)
            self.decimate_big.blockSignals(False)
        text = steps_text(p.w_closest)
        if self.schedule.text() != text:
            try:
                same = tuple(float(x) for x in self.schedule.text().replace(";", ",").split(",") if x.strip()) \
                    == tuple(p.w_closest)
            except ValueError:
                same = False
            if not same:
                self.schedule.setText(text)

    # -- solve --------------------------------------------------------------
    @property
    def running(self) -> bool:
        """True while a solve is iterating (False from its last signal on)."""
        return self.solver.busy

    @property
    def job(self):
        """The running solve's :class:`~dtviewer.app.worker.Job` (None when idle)."""
        return self.solver.job

    def solve(self) -> bool:
        """Start the solve (superseding a running one); a missing input raises the user-facing error."""
        from dtviewer.core.errors import DtviewerError

        from .actions import commit_pending_edits

        commit_pending_edits(self)          # every setting typed in the window's boxes, this panel's too
        st = self.state
        if st.source is None or st.target is None:
            raise DtviewerError("Load a source and a target mesh first.")
        if len(st.markers) < 3:
            raise DtviewerError(f"The correspondence needs at least 3 markers; there are {len(st.markers)}. "
                                "Click vertex pairs on both meshes.")
        st.set_correspondence_params(self.params())     # what the widgets show, typed or not
        params = st.correspondence_params
        from dtviewer.core.correspondence import correspond_iter

        source, target, markers = st.source, st.target, st.to_markers()
        self._inputs = st.fingerprint("correspondence")
        self._steps = len(params.w_closest)
        self.progress_items = 0
        self.bar.setRange(0, 0)
        self._running_words = "starting: reading the markers"
        self.phase.setText(self._running_words)
        self.phase.setStyleSheet("")
        self.status.emit("solving the correspondence...")
        # a big pair solves in a child process: the GUI stays live during CHOLMOD's calls
        self.solver.start(lambda: sized_work(source.n_faces + target.n_faces, correspond_iter,
                                             source, target, markers, params))
        return True

    def cancel(self) -> None:
        if self.solver.busy:
            self.phase.setText("cancelling...")
            self.solver.cancel()

    def _update_solve_button(self, *_) -> None:
        """Solve can work with both meshes loaded and no solve running (as the Solve action's rule)."""
        st = self.state
        self.solve_button.setEnabled(st.source is not None and st.target is not None and not self.solver.busy)

    def _busy_changed(self, busy: bool) -> None:
        self._update_solve_button()
        self.cancel_button.setEnabled(busy)
        if not busy:
            self._preview_timer.stop()
            self._preview_vertices = None
            self.preview.emit(None)

    def _progress(self, p) -> None:
        self.progress_items += 1
        if p.total:
            self.bar.setRange(0, p.total)
            self.bar.setValue(p.done)
        self._show_running(progress_words(p, self._steps))
        V = p.data.get("vertices")
        if V is not None:
            self._preview_vertices = V
            elapsed = (time.perf_counter() - self._last_preview) * 1000
            if elapsed >= PREVIEW_MS:
                self._draw_preview()
            elif not self._preview_timer.isActive():
                self._preview_timer.start(int(PREVIEW_MS - elapsed) + 1)

    def _show_running(self, words: str | None = None) -> None:
        """The running solve's progress in words, and, once its inputs (markers, meshes, solve
        settings) changed since it started, that its result will be out of date."""
        if words is None:
            words = self._running_words
        self._running_words = words
        why = self.running_stale_reason()
        if why:
            self.phase.setText(f"{words} -- will be out of date when it ends ({why} since it started)")
            self.phase.setStyleSheet(STALE_STYLE)
        else:
            self.phase.setText(words)
            self.phase.setStyleSheet("")

    def running_stale_reason(self) -> str:
        """Which inputs of the running solve changed since it started ("" when none, or idle)."""
        if not self.running or self._inputs is None or self.state.fingerprint("correspondence") == self._inputs:
            return ""
        from types import SimpleNamespace

        return self.state.stale_reason(res=SimpleNamespace(fingerprint=self._inputs))

    def _draw_preview(self) -> None:
        if self._preview_vertices is not None and self.solver.busy:
            self._last_preview = time.perf_counter()
            self.preview.emit(self._preview_vertices)

    def _finished(self, corr) -> None:
        self.bar.setRange(0, 1)
        self.bar.setValue(1)
        # stored with the fingerprint of the inputs it was made from: if the markers or meshes
        # changed during the solve it is out of date at once (and says so), never shown as current
        st = self.state
        self._landing = True            # the panel shows the stored result, though the job is not over yet
        try:
            made = st.set_correspondence(corr)
            self.refresh()
        finally:
            self._landing = False
        if st.correspondence is corr:
            self.landed.emit(f"correspondence solved: {len(corr.pairs)} triangle pairs"
                             + "".join(f"; {note}" for note in report_notes(corr.report)))
        else:
            why = st.stale_reason(res=made)
            self.landed.emit(f"the finished solve is out of date ({why} while it ran): "
                             + ("the correspondence in use stays current" if st.correspondence is not None
                                else "press Solve again"))
        self.solved.emit(corr)

    def _failed(self, failure) -> None:
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.phase.setText("failed")
        self.failed.emit("Correspondence", failure)

    def _cancelled(self) -> None:
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.phase.setText("cancelled")
        self.status.emit("correspondence cancelled")

    # -- the model's correspondence -------------------------------------------
    def refresh(self) -> None:
        """Show the model's correspondence: current, out of date (greyed) or none."""
        st = self.state
        status = st.status("correspondence")
        res = st.shown("correspondence")      # the current one (an undo can make an older one current)
        report = res.value.report if res is not None and getattr(res.value, "report", None) else {}
        for key, _, fmt in REPORT_ROWS:
            value = report.get(key)
            try:
                text = fmt.format(value) if value is not None else "-"
            except (ValueError, TypeError):
                text = str(value)
            self.report_labels[key].setText(text)
            self.report_labels[key].setStyleSheet(GREY if status == "stale" else "")
        # which schedule made the map: its time says "decimated" when not the full one's
        seconds = self.report_labels["seconds"]
        seconds.setToolTip(report.get("schedule", ""))
        if "coarse" in report and report.get("seconds") is not None:
            seconds.setText(f"{report['seconds']:.1f} s, decimated copy")
        partial = {}
        if res is not None and st.source is not None and st.target is not None and status == "current":
            partial = partial_map_report(st.source, st.target, res.value)
        elif report:
            partial = report
        for side, lab in self.unmatched_labels.items():
            lab.setText(unmatched_text(partial, side) if partial else "-")
            lab.setStyleSheet(GREY if status == "stale" else "")
        self.report.setTitle("Quality (out of date)" if status == "stale" else "Quality")
        self._show_verdict(status, res)
        self.solve_button.setText("Solve again" if status == "stale" else "Solve")
        if self.running and not self._landing:
            self._show_running()
            return
        if status == "stale":
            self.phase.setText(f"out of date ({st.stale_reason()}) -- Solve again")
            self.phase.setStyleSheet(STALE_STYLE)
        elif status == "current":
            self.phase.setText(f"{len(res.value.pairs)} triangle pairs")
            self.phase.setStyleSheet("")
        else:
            self.phase.setText("not solved")
            self.phase.setStyleSheet("")

    # -- the verdict and the worst regions -------------------------------------------
    def _show_verdict(self, status: str, res) -> None:
        from dtviewer.core.quality import verdict

        st = self.state
        report = res.value.report if res is not None and getattr(res.value, "report", None) else {}
        if status == "none" or not report or st.source is None:
            self.verdict.setVisible(False)
            self._set_regions([], "")
            return
        fit = st.result("distances") if status == "current" else None
        self._fit_regions = fit.value.regions if fit is not None else None
        regions = current_regions(st, fit)
        # both closed surfaces? known once per mesh (a big one's on a worker: ``ready`` refreshes)
        facts = MeshFacts.of(st)
        closed = [facts.closed(st.source), facts.closed(st.target)]
        whole = st.target is not None and all(closed)
        level, text = verdict(report, st.source.n_faces, regions, whole_target=whole)
        self.verdict_level = level
        if st.target is not None and None in closed and False not in closed \
                and verdict(report, st.source.n_faces, regions, whole_target=True) != (level, text):
            # the verdict depends on it: none until it is known
            self.verdict.setText("judging the fit: are both meshes closed surfaces? ...")
            self.verdict.setStyleSheet(GREY)
        elif status == "stale":
            self.verdict.setText(f"out of date: {text}")
            self.verdict.setStyleSheet(GREY)
        else:
            self.verdict.setText(text[0].upper() + text[1:])
            self.verdict.setStyleSheet(VERDICT_STYLE[level])
        self.verdict.setVisible(True)
        if status != "current":
            self._set_regions([], "")
        elif regions is None:
            self._set_regions([], "measuring the fit...")
        else:
            self._set_regions(regions, "no region fits badly" if not regions else "")

    def _set_regions(self, regions: list, note: str) -> None:
        # one fit's regions, under the names they have: the same list (selection kept) when renamed
        # copies of it come again, a new list (selection dropped) for another fit
        key = (id(getattr(self, "_fit_regions", None)) if regions else None, tuple(r["name"] for r in regions), note)
        if key == getattr(self, "_regions_key", None):
            return                      # the same list: keep the selection (and its highlight)
        self._regions_key = key
        self.region_items = list(regions)
        self.regions.blockSignals(True)
        self.regions.clear()
        self.regions.blockSignals(False)
        self.regionSelected.emit({})
        for reg in regions:
            item = QtWidgets.QListWidgetItem()
            what = []
            if reg["flipped"]:
                what.append(f"{reg['flipped']} flipped")
            if reg["far"]:
                what.append(f"{reg['far']} off by up to {reg['worst_pct']:.2g} %")
            text = f"{reg['name']}: {', '.join(what)}"
            row = QtWidgets.QWidget()
            h = QtWidgets.QHBoxLayout(row)
            h.setContentsMargins(2, 0, 2, 0)
            label = QtWidgets.QLabel(text)
            label.setToolTip(text)
            label.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Preferred)
            button = QtWidgets.QToolButton()
            button.setText("Centre")
            button.setToolTip(f"centre the cameras on {reg['name']}")
            button.clicked.connect(lambda *_, r=reg: self.centerRequested.emit(r))
            h.addWidget(label, 1)
            h.addWidget(button)
            item.setSizeHint(QtCore.QSize(60, max(row.sizeHint().height(), 24)))
            item.setToolTip(text)
            self.regions.addItem(item)
            self.regions.setItemWidget(item, row)
        if note:
            self.regions.addItem(note)
        rows = max(1, self.regions.count())
        self.regions.setFixedHeight(min(150, rows * 26 + 6))
        self.regions_box.setVisible(bool(regions) or bool(note))

    def _region_selected(self, row: int) -> None:
        if 0 <= row < len(self.region_items):
            reg = self.region_items[row]
            self.regionSelected.emit({"source": reg["source_vertices"], "target": reg["target_vertices"]})
        else:
            self.regionSelected.emit({})

    def region_buttons(self) -> list[QtWidgets.QToolButton]:
        """The Centre button of each listed region (tests)."""
        out = []
        for i in range(len(self.region_items)):
            w = self.regions.itemWidget(self.regions.item(i))
            out.append(w.findChild(QtWidgets.QToolButton))
        return out

    def shutdown(self) -> None:
        """Cancel and join a running solve (window closing)."""
        self.solver.shutdown()
