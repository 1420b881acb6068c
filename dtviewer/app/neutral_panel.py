"""Neutral-pose panel: are the two references in a comparable pose?

Runs :func:`dtviewer.core.check.check_neutral` (markers, the correspondence
when there is one, and the source poses to find the best-matching one) on a
worker whenever the meshes, markers or correspondence change, debounced by
:data:`DEBOUNCE_MS`; a result computed for inputs that changed meanwhile is
dropped.  Shows the verdict, the score against the threshold and the
offending regions; selecting a region highlights its vertices on both
meshes.  When a source pose matches the target's pose better than the
source reference does, "Use pose k as source reference" replaces the source
reference by that pose (same topology; the markers stay, the correspondence
is dropped because it was made for the old reference -- solve again).
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from PySide6 import QtCore, QtWidgets

from .worker import Job

DEBOUNCE_MS = 300
REGION_COLOR = (1.0, 0.2, 0.25)
OK_STYLE = "font-weight: bold; color: #2e9e4f;"
WARN_STYLE = "font-weight: bold; color: #d9822b;"
IDLE_STYLE = "font-weight: bold; color: #888;"


def check_iter(source, target, markers, correspondence, poses):
    """Generator running the check: one Progress, then the CheckResult."""
    from dtviewer.core.check import check_neutral
    from dtviewer.core.progress import Progress

    yield Progress("check", 0, 1, "checking the reference poses")
    return check_neutral(source, target, markers, correspondence, poses=poses)


class NeutralPanel(QtWidgets.QWidget):
    """Verdict, score, regions and the best-source-pose action."""

    checked = QtCore.Signal(object)      # the CheckResult shown (or None)

    def __init__(self, window, parent=None) -> None:
        super().__init__(parent)
        self.window = window
        self.state = window.state
        self.result = None
        self.runs = 0                        # checks started
        self.generation = 0
        self.job: Job | None = None
        self.highlighted: dict[str, np.ndarray] = {}
        self._inputs = None
        self._timer = QtCore.QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self.run)

        self.verdict = QtWidgets.QLabel("no check yet")
        self.verdict.setStyleSheet(IDLE_STYLE)
        self.verdict.setWordWrap(True)
        self.score = QtWidgets.QLabel("")
        self.score.setWordWrap(True)
        self.regions = QtWidgets.QListWidget()
        self.regions.setToolTip("select a region to highlight its vertices on both meshes")
        self.best_button = QtWidgets.QPushButton("Use best source pose as reference")
        self.best_button.setEnabled(False)
        self.recheck = QtWidgets.QPushButton("Check again")
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.verdict)
        layout.addWidget(self.score)
        layout.addWidget(QtWidgets.QLabel("Offending regions:"))
        layout.addWidget(self.regions, 1)
        layout.addWidget(self.best_button)
        layout.addWidget(self.recheck)
        self.regions.currentRowChanged.connect(lambda r: self.window.guard("Region", self.highlight, r))
        self.best_button.clicked.connect(lambda: self.window.guard("Source reference", self.use_best_pose))
        self.recheck.clicked.connect(self.run)
        for event in ("meshes", "markers", "correspondence"):
            self.state.subscribe(event, self.schedule)

    # -- running ------------------------------------------------------------
    def inputs(self):
        st = self.state
        return (st.source, st.target, tuple((m.source, m.target) for m in st.markers), st.correspondence,
                st.poses)

    def schedule(self) -> None:
        """Inputs changed: check again after :data:`DEBOUNCE_MS` of quiet."""
        self._timer.start(DEBOUNCE_MS)

    @property
    def busy(self) -> bool:
        return self._timer.isActive() or self.job is not None

    def run(self) -> None:
        self._timer.stop()
        st = self.state
        self.generation += 1
        gen = self.generation
        self._inputs = self.inputs()
        if st.source is None or st.target is None or len(st.markers) < 4:
            self._show(None, "place at least 4 markers (feet, head, tail...) to check the reference poses"
                       if st.source is not None and st.target is not None else "load a source and a target")
            return
        source, target, markers, corr, poses = st.source, st.target, st.to_markers(), st.correspondence, st.poses
        if self.job is not None:
            self.job.cancel()                 # its result is dropped anyway (older generation)
        job = Job(lambda: check_iter(source, target, markers, corr, poses), self)
        job.finished.connect(lambda r, g=gen: self._finished(g, r))
        job.failed.connect(lambda msg, g=gen: self._failed(g, msg))
        job.done.connect(lambda j=job: self._job_done(j))
        self.job = job
        self.runs += 1
        self.verdict.setText("checking...")
        self.verdict.setStyleSheet(IDLE_STYLE)
        job.start()

    def _job_done(self, job) -> None:
        job.wait(5000)
        if self.job is job:
            self.job = None

    def _finished(self, gen: int, result) -> None:
        if gen != self.generation:
            return                                # stale: the inputs changed since
        self._show(result)

    def _failed(self, gen: int, message: str) -> None:
        if gen == self.generation:
            self._show(None, f"check failed: {message}")

    def shutdown(self) -> None:
        self._timer.stop()
        if self.job is not None:
            self.job.cancel()
            # the worker's done -> thread.quit is queued to this (blocked) thread: quit directly
            self.job.thread.quit()
            self.job.wait(30000)

    # -- display ------------------------------------------------------------
    def _show(self, result, message: str = "") -> None:
        self.result = result
        self.regions.blockSignals(True)
        self.regions.clear()
        self.regions.blockSignals(False)
        self.highlight(-1)
        self.best_button.setEnabled(False)
        self.best_button.setText("Use best source pose as reference")
        if result is None:
            self.verdict.setText(message)
            self.verdict.setStyleSheet(IDLE_STYLE)
            self.score.setText("")
            self.checked.emit(None)
            return
        if result.comparable:
            self.verdict.setText("Comparable reference poses")
            self.verdict.setStyleSheet(OK_STYLE)
        else:
            self.verdict.setText(f"Warning: the reference poses differ ({len(result.regions)} "
                                 f"region{'s' if len(result.regions) != 1 else ''}); transferred poses "
                                 "will carry the difference")
            self.verdict.setStyleSheet(WARN_STYLE)
        self.score.setText(f"score {result.score:.1f} deg (threshold {result.threshold:.1f} deg)")
        for reg in result.regions:
            self.regions.addItem(f"{reg['name']}: {reg['angle_deg']:.0f} deg, {len(reg['markers'])} markers, "
                                 f"{len(reg['source_vertices'])}/{len(reg['target_vertices'])} vertices")
        best = result.best_source_pose
        if best is not None and best["score"] < result.score and not result.comparable:
            self.best_button.setText(f"Use pose {best['index'] + 1} ({best['name']}, score "
                                     f"{best['score']:.1f}) as source reference")
            self.best_button.setEnabled(True)
        self.checked.emit(result)

    def highlight(self, row: int) -> None:
        """Mark region ``row``'s vertices on both views (-1 clears)."""
        self.highlighted = {}
        regions = self.result.regions if self.result is not None else []
        for side, view in self.window.views.items():
            if "check-region" in view.plotter.actors:
                view.plotter.remove_actor("check-region", render=False)
            if 0 <= row < len(regions) and view.poly is not None:
                idx = np.asarray(regions[row][f"{side}_vertices"], np.int64)
                self.highlighted[side] = idx
                if idx.size:
                    cloud = pv.PolyData(np.asarray(view.poly.points)[idx].copy())
                    view.plotter.add_mesh(cloud, name="check-region", color=REGION_COLOR, point_size=6,
                                          render_points_as_spheres=True, pickable=False,
                                          reset_camera=False, render=False)
            view.render()

    # -- action -------------------------------------------------------------
    def use_best_pose(self) -> None:
        """Replace the source reference by the best-matching source pose."""
        st = self.state
        best = self.result.best_source_pose if self.result is not None else None
        if best is None or st.poses is None or st.source is None:
            raise ValueError("no better-matching source pose: load the source poses first")
        k = int(best["index"])
        had_corr = st.correspondence is not None
        notes = st.use_pose_as_source(k)
        msg = (f"The source reference is now pose {k + 1} ({best['name']}); the markers are kept."
               + (" The correspondence was cleared (it was made for the previous reference): press Solve "
                  "again." if had_corr else "")
               + (f" A saved project remembers it as pose {k + 1} of the source poses."
                  if st.source_origin is not None and st.pose_specs else
                  " The source or its poses came from no file, so a project cannot store this "
                  "reference."))
        self.window._status(msg, [n for n in notes if "correspondence" not in n])
        QtWidgets.QMessageBox.information(self.window, "Source reference replaced", msg)
