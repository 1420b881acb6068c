"""Correspondence: solve on a worker thread with a live preview, inspect, load and save.

The solve runs :func:`dtviewer.core.correspondence.correspond_iter` in a
:class:`dtviewer.app.worker.Job`.  Progress items carry the current deformed
source; the preview (a wireframe over the target) is redrawn at most every
:data:`PREVIEW_MS` milliseconds, in place, on the GUI thread.
"""

from __future__ import annotations

import time

import numpy as np
from PySide6 import QtCore, QtWidgets

from . import colors
from .worker import Job

PREVIEW_MS = 100

COLOR_MODES = (("plain", "Plain"), ("field", "Colour field (source -> matched target)"),
               ("heatmap", "Fit distance heatmap"), ("unmatched", "Unmatched triangles"))

REPORT_ROWS = (("pairs", "Triangle pairs", "{:d}"),
               ("source_coverage", "Source coverage", "{:.1%}"),
               ("target_coverage", "Target coverage", "{:.1%}"),
               ("mean_distance_pct", "Mean distance", "{:.3f} % of diag"),
               ("p95_distance_pct", "95th pct distance", "{:.3f} % of diag"),
               ("max_distance_pct", "Max distance", "{:.3f} % of diag"),
               ("marker_residual_max", "Max marker residual", "{:.3g}"),
               ("flipped", "Flipped triangles", "{:d}"),
               ("seconds", "Solve time", "{:.1f} s"))


def distance_iter(deformed: np.ndarray, target_vertices: np.ndarray, target_faces: np.ndarray):
    """Generator: per-vertex distance of the deformed source to the target (for the heatmap)."""
    from dtviewer.core.progress import Progress

    yield Progress("distance", 0, 1, "fit distance")
    return colors.surface_distance(deformed, target_vertices, target_faces)


class CorrespondencePanel(QtWidgets.QWidget):
    """Solve / Cancel, progress, parameters, colour modes and the quality report."""

    solved = QtCore.Signal(object)        # the Correspondence, after a finished solve

    def __init__(self, window, parent=None) -> None:
        super().__init__(parent)
        self.window = window
        self.state = window.state
        self.job: Job | None = None
        self._solving = False
        self._inputs = (None, None)
        self.distance_job: Job | None = None
        self.distances: np.ndarray | None = None     # (n_s,) for the current correspondence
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
        from dtviewer.core.correspondence import CorrespondenceParams

        defaults = CorrespondenceParams()  # the widgets start at the core's documented defaults
        self.w_smooth = self._spin(defaults.w_smooth, 0.0, 1e3)
        self.w_identity = self._spin(defaults.w_identity, 1e-6, 1e3, decimals=4)
        self.map_threshold = self._spin(defaults.map_threshold, 0.001, 1.0, decimals=3)
        self.schedule = QtWidgets.QLineEdit(", ".join(f"{w:g}" for w in defaults.w_closest))
        self.schedule.setToolTip("closest-point weights w_C, one solve step each")
        form.addRow("w smooth", self.w_smooth)
        form.addRow("w identity", self.w_identity)
        form.addRow("w closest steps", self.schedule)
        form.addRow("map threshold", self.map_threshold)

        show = QtWidgets.QGroupBox("Inspect")
        vbox = QtWidgets.QVBoxLayout(show)
        self.mode_buttons: dict[str, QtWidgets.QRadioButton] = {}
        group = QtWidgets.QButtonGroup(self)
        for key, label in COLOR_MODES:
            b = QtWidgets.QRadioButton(label)
            group.addButton(b)
            self.mode_buttons[key] = b
            vbox.addWidget(b)
        self.mode_buttons["plain"].setChecked(True)
        for key, b in self.mode_buttons.items():
            b.toggled.connect(lambda on, k=key: on and self.window.guard("Colour", self.window.set_color_mode, k))
        self.show_deformed = QtWidgets.QCheckBox("Show deformed source over target")
        self.show_deformed.setChecked(True)
        self.show_deformed.toggled.connect(self.window.set_show_deformed)
        vbox.addWidget(self.show_deformed)

        report = QtWidgets.QGroupBox("Quality")
        rform = QtWidgets.QFormLayout(report)
        self.report_labels: dict[str, QtWidgets.QLabel] = {}
        for key, label, _ in REPORT_ROWS:
            lab = QtWidgets.QLabel("-")
            self.report_labels[key] = lab
            rform.addRow(label, lab)

        row = QtWidgets.QHBoxLayout()
        row.addWidget(self.solve_button)
        row.addWidget(self.cancel_button)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addLayout(row)
        layout.addWidget(self.bar)
        layout.addWidget(self.phase)
        layout.addWidget(params)
        layout.addWidget(show)
        layout.addWidget(report)
        layout.addStretch(1)
        self.solve_button.clicked.connect(self.solve)
        self.cancel_button.clicked.connect(self.cancel)
        self.state.subscribe("correspondence", self._correspondence_changed)

    @staticmethod
    def _spin(value, lo, hi, decimals=3) -> QtWidgets.QDoubleSpinBox:
        s = QtWidgets.QDoubleSpinBox()
        s.setDecimals(decimals)
        s.setRange(lo, hi)
        s.setValue(value)
        return s

    # -- parameters ---------------------------------------------------------
    def params(self):
        from dtviewer.core.correspondence import CorrespondenceParams

        try:
            steps = tuple(float(x) for x in self.schedule.text().replace(";", ",").split(",") if x.strip())
        except ValueError:
            raise ValueError(f"w closest steps {self.schedule.text()!r}: give comma-separated numbers, "
                             "e.g. 1, 10, 100, 1000, 5000") from None
        return CorrespondenceParams(w_smooth=self.w_smooth.value(), w_identity=self.w_identity.value(),
                                    w_closest=steps or (1.0,),
                                    map_threshold=self.map_threshold.value()).validate()

    # -- solve --------------------------------------------------------------
    @property
    def running(self) -> bool:
        """True while a solve is iterating (False from its last signal on)."""
        return self.job is not None and self._solving

    def solve(self) -> bool:
        """Start the solve; False (with a dialog) when inputs are missing."""
        if self.job is not None:
            return False
        st = self.state
        if st.source is None or st.target is None:
            self.window.show_error("Solve", "Load a source and a target mesh first.")
            return False
        if len(st.markers) < 3:
            self.window.show_error("Solve", f"The correspondence needs at least 3 markers; there are "
                                            f"{len(st.markers)}. Click vertex pairs on both meshes.")
            return False
        try:
            params = self.params()
        except ValueError as exc:
            self.window.show_error("Solve", str(exc))
            return False
        from dtviewer.core.correspondence import correspond_iter

        source, target, markers = st.source, st.target, st.to_markers()
        self._inputs = (source, target)
        self.job = Job(lambda: correspond_iter(source, target, markers, params), self)
        self.job.progress.connect(self._progress)
        self.job.finished.connect(self._finished)
        self.job.failed.connect(self._failed)
        self.job.cancelled.connect(self._cancelled)
        self.job.done.connect(self._job_done)
        self.progress_items = 0
        self._solving = True
        self.bar.setRange(0, 0)
        self.phase.setText("starting...")
        self.solve_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.window.statusBar().showMessage("solving the correspondence...")
        self.job.start()
        return True

    def cancel(self) -> None:
        if self.job is not None:
            self.phase.setText("cancelling...")
            self.job.cancel()

    def _progress(self, p) -> None:
        self.progress_items += 1
        if p.total:
            self.bar.setRange(0, p.total)
            self.bar.setValue(p.done)
        step = p.data.get("step")
        self.phase.setText(f"{p.phase}" + (f" step {step}" if step is not None else "")
                           + f" ({p.done}/{p.total}): {p.message}")
        V = p.data.get("vertices")
        if V is not None:
            self._preview_vertices = V
            elapsed = (time.perf_counter() - self._last_preview) * 1000
            if elapsed >= PREVIEW_MS:
                self._draw_preview()
            elif not self._preview_timer.isActive():
                self._preview_timer.start(int(PREVIEW_MS - elapsed) + 1)

    def _draw_preview(self) -> None:
        V = self._preview_vertices
        if V is None or self.state.source is None:
            return
        self._last_preview = time.perf_counter()
        view = self.window.right
        if view.overlay is not None and view.overlay.n_points == len(V):
            view.set_overlay(V, visible=True)
        else:
            view.set_overlay(V, self.state.source.faces, visible=True)

    def _finished(self, corr) -> None:
        self._solving = False
        self._preview_timer.stop()
        self._preview_vertices = None
        self.bar.setRange(0, 1)
        self.bar.setValue(1)
        if any(a is not b for a, b in zip(self._inputs, (self.state.source, self.state.target))):
            self.phase.setText("discarded: the meshes changed during the solve")
            self._restore_overlay()
            return
        self.phase.setText(f"done: {len(corr.pairs)} triangle pairs")
        self.state.set_correspondence(corr)
        self.window.statusBar().showMessage(f"correspondence solved: {len(corr.pairs)} triangle pairs",
                                            8000)
        self.solved.emit(corr)

    def _failed(self, message: str) -> None:
        self._solving = False
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.phase.setText("failed")
        self._restore_overlay()
        self.window.show_error("Correspondence", message)

    def _cancelled(self) -> None:
        self._solving = False
        self._preview_timer.stop()
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.phase.setText("cancelled")
        self._restore_overlay()
        self.window.statusBar().showMessage("correspondence cancelled", 5000)

    def _job_done(self) -> None:
        if self.job is not None:
            self.job.wait(5000)
        self.job = None
        self.solve_button.setEnabled(True)
        self.cancel_button.setEnabled(False)

    def _restore_overlay(self) -> None:
        self._preview_vertices = None
        corr = self.state.correspondence
        if corr is None:
            self.window.right.set_overlay(None)
        else:
            self.window.update_overlay()

    # -- inspection ---------------------------------------------------------
    def _correspondence_changed(self) -> None:
        corr = self.state.correspondence
        self.distances = None
        report = corr.report if corr is not None else {}
        for key, _, fmt in REPORT_ROWS:
            value = report.get(key)
            try:
                text = fmt.format(value) if value is not None else "-"
            except (ValueError, TypeError):
                text = str(value)
            self.report_labels[key].setText(text)
        if corr is None:
            if not self.running:
                self.phase.setText("not solved")
        elif not self.running:
            self.phase.setText(f"{len(corr.pairs)} triangle pairs")

    def request_distances(self) -> bool:
        """Start computing the heatmap distances if needed; True when they are ready now."""
        corr = self.state.correspondence
        if corr is None or self.state.target is None:
            return False
        if self.distances is not None:
            return True
        if self.distance_job is None:
            tgt = self.state.target
            job = Job(lambda: distance_iter(corr.deformed, tgt.vertices, tgt.faces), self)

            def got(d, corr=corr):
                if self.state.correspondence is corr:
                    self.distances = d
                    self.window.apply_colors()

            job.finished.connect(got)
            job.failed.connect(lambda msg: self.window.show_error("Heatmap", msg))
            job.done.connect(self._distance_done)
            self.distance_job = job
            self.window.statusBar().showMessage("computing fit distances...")
            job.start()
        return False

    def _distance_done(self) -> None:
        if self.distance_job is not None:
            self.distance_job.wait(5000)
        self.distance_job = None

    def shutdown(self) -> None:
        """Cancel and join running jobs (window closing)."""
        for job in (self.job, self.distance_job):
            if job is not None:
                job.cancel()
                job.wait(30000)
