"""Neutral-pose panel: are the two references in a comparable pose?

Runs :func:`dtviewer.core.check.check_neutral_iter` (markers, the current correspondence when there is
one, and the source poses to find the best-matching one) as a
:class:`~dtviewer.app.worker.LatestJob` whenever the meshes, markers or correspondence change,
debounced by :data:`DEBOUNCE_MS`.  The result is a derived result of the document model, stored
with its fingerprint: while the inputs have changed since, the verdict is greyed "out of date"
until the new check arrives (a superseded check's result is dropped by the worker policy).
Shows the verdict (the same as ``dtviewer check``'s: the local rotation and stretch against the
preset's thresholds, and whether a source pose matches the target clearly better than the
reference), the preset and why it was chosen, and the offending regions; selecting a region emits
``regionSelected({"source": ids, "target": ids})`` (the window highlights them).  The preset box
chooses the thresholds (auto: from the data, or face, or body).  When a source pose matches the
target clearly better than the source reference, "Use pose k as source reference" replaces the
source reference by that pose (same topology; the markers stay, the correspondence goes out of
date -- solve again).  With the face preset and source poses, the check also says whether the
source reference is the rest pose of its own poses (a smile or raised brows the target cannot
show): then the regions not at rest follow the others in the list, and the button offers the pose
at rest.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtWidgets

from dtviewer.core.check import check_neutral_iter

from .errors import ReportsFailures
from .worker import LatestJob, sized_work

DEBOUNCE_MS = 300
OK_STYLE = "font-weight: bold; color: #2e9e4f;"
WARN_STYLE = "font-weight: bold; color: #d9822b;"
IDLE_STYLE = "font-weight: bold; color: #888;"


def score_text(result) -> str:
    """The panel's line of figures: the preset, rotation and stretch against their thresholds."""
    stretch = (f"threshold {result.stretch_threshold:g} %" if result.stretch_threshold is not None
               else "not judged")
    return (f"{result.preset} preset: rotation {result.score:.1f} deg (threshold {result.threshold:g} deg), "
            f"stretch {result.stretch_score:.0f} % ({stretch})")


def verdict_text(result) -> str:
    """The panel's verdict line for a CheckResult."""
    if result.comparable:
        return "Comparable reference poses"
    best = result.best_source_pose
    pose = (f"source pose {best['index'] + 1} ({best['name']}) matches the target clearly better than the "
            "source reference" if best is not None and best["clearly_better"] else "")
    rest = rest_text(result) if "rest" in result.reasons else ""
    n = len(result.regions)
    if result.reasons == ["pose"]:
        return f"Warning: {pose}; transferred poses will carry the difference"
    if result.reasons == ["rest"]:
        return f"Warning: {rest}; transferred poses will carry the difference"
    if set(result.reasons) == {"pose", "rest"}:
        return f"Warning: {pose}, and {rest}; transferred poses will carry the difference"
    return (f"Warning: the reference poses differ ({n} region{'s' if n != 1 else ''})"
            + (f", and {pose}" if pose else "") + (f", and {rest}" if rest else "")
            + "; transferred poses will carry the difference")


def rest_text(result) -> str:
    """What the rest-pose test found, in the panel's words."""
    r = result.rest_pose
    where = r["regions"][0]["name"] if r["regions"] else "some region"
    text = f"the source reference is not the rest pose of its poses (at {where})"
    c = r["closest_pose"]
    if c["at_rest"]:
        text += f"; source pose {c['index'] + 1} ({c['name']}) is at rest"
    return text


def offered_pose(result) -> dict | None:
    """The source pose the panel offers as the reference: the one matching the target clearly
    better, else (the reference not at rest) the pose at rest; None when there is none."""
    if result is None:
        return None
    best = result.best_source_pose
    if best is not None and best["clearly_better"]:
        return {"index": best["index"], "name": best["name"],
                "why": f"severity {best['severity']:.2f} against {result.severity:.2f} for the reference"}
    rest = result.rest_pose
    if rest is not None and "rest" in result.reasons and rest["closest_pose"]["at_rest"]:
        c = rest["closest_pose"]
        return {"index": c["index"], "name": c["name"],
                "why": f"at rest: severity {c['severity']:.2f} from the poses' rest state against "
                       f"{rest['severity']:.2f} for the reference"}
    return None


class NeutralPanel(ReportsFailures, QtWidgets.QWidget):
    """Verdict, score, regions and the best-source-pose action."""

    checked = QtCore.Signal(object)            # the CheckResult shown (or None)
    regionSelected = QtCore.Signal(object)     # {"source": (k,) ids, "target": (k,) ids}; {} clears
    informed = QtCore.Signal(str, str)         # (title, text): an information dialog
    status = QtCore.Signal(str)
    failed = QtCore.Signal(str, object)

    def __init__(self, state, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.result = None
        self.runs = 0                        # checks started
        self.checker = LatestJob("check", self, session=state)
        self.checker.finished.connect(self._finished)
        self.checker.failed.connect(self._failed)
        self.highlighted: dict[str, np.ndarray] = {}
        self._fp = None
        self._timer = QtCore.QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self.run)

        self.verdict = QtWidgets.QLabel("no check yet")
        self.verdict.setStyleSheet(IDLE_STYLE)
        self.verdict.setWordWrap(True)
        self.score = QtWidgets.QLabel("")
        self.score.setWordWrap(True)
        self.reason = QtWidgets.QLabel("")
        self.reason.setWordWrap(True)
        self.reason.setStyleSheet("color: #888;")
        self.preset = QtWidgets.QComboBox()
        from dtviewer.core.check import PRESET_NAMES

        self.preset.addItems(list(PRESET_NAMES))
        self.preset.setToolTip("thresholds for faces or bodies; auto chooses from the source poses (an expression "
                               "sequence stretches the surface more than it turns it), else from the meshes (an "
                               "open surface is a face mask)")
        self.regions = QtWidgets.QListWidget()
        self.regions.setToolTip("select a region to highlight its vertices on both meshes")
        self.best_button = QtWidgets.QPushButton("Use best source pose as reference")
        self.best_button.setEnabled(False)
        # a long label ("Use pose 1 (horse-reference, score 21.1) as source reference") must not
        # widen the dock, and so the window: the button may shrink below its text (tooltip has it)
        self.best_button.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored,
                                       QtWidgets.QSizePolicy.Policy.Fixed)
        self.best_button.setMinimumWidth(60)
        self.recheck = QtWidgets.QPushButton("Check again")
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        row = QtWidgets.QHBoxLayout()
        row.addWidget(QtWidgets.QLabel("Preset:"))
        row.addWidget(self.preset, 1)
        layout.addLayout(row)
        layout.addWidget(self.verdict)
        layout.addWidget(self.score)
        layout.addWidget(self.reason)
        layout.addWidget(QtWidgets.QLabel("Offending regions:"))
        layout.addWidget(self.regions, 1)
        layout.addWidget(self.best_button)
        layout.addWidget(self.recheck)
        self.regions.currentRowChanged.connect(lambda r: self._guard("Region", self.highlight, r))
        self.best_button.clicked.connect(lambda: self._guard("Source reference", self.use_best_pose))
        self.recheck.clicked.connect(self.run)
        self.preset.currentTextChanged.connect(lambda _: self.schedule())
        for ev in (state.events.meshes, state.events.markers, state.events.correspondence):
            ev.connect(self.schedule)

    # -- running ------------------------------------------------------------
    def schedule(self) -> None:
        """Inputs changed: show the result as out of date, check again after :data:`DEBOUNCE_MS`."""
        if self.result is not None and self._out_of_date():
            self.verdict.setStyleSheet(IDLE_STYLE)
            self.score.setText("out of date: checking again...")
            self.best_button.setEnabled(False)      # its pose index is the old poses' (or the old source's)
        self._timer.start(DEBOUNCE_MS)

    @property
    def busy(self) -> bool:
        return self._timer.isActive() or self.checker.busy

    def run(self) -> None:
        self._timer.stop()
        st = self.state
        if st.source is None or st.target is None or len(st.markers) < 4:
            self.checker.drop()
            self._fp = self._fingerprint()
            self._show(None, "place at least 4 markers (feet, head, tail...) to check the reference poses"
                       if st.source is not None and st.target is not None else "load a source and a target")
            return
        kept = st.result("check")
        preset = self.preset.currentText()
        if kept is not None and kept.value.details.get("requested_preset") == preset:
            self.checker.drop()               # an undo brought back inputs already checked
            self._fp = self._fingerprint()
            self._show(kept.value)
            return
        source, target, markers, corr, poses = st.source, st.target, st.to_markers(), st.correspondence, st.poses
        self._fp = self._fingerprint()
        self.runs += 1
        self.verdict.setText("checking...")
        self.verdict.setStyleSheet(IDLE_STYLE)
        # a big pair is checked in a child process: hover and picks stay live
        self.checker.start(lambda: sized_work(source.n_faces + target.n_faces, check_neutral_iter, source,
                                              target, markers, corr, poses=poses, preset=preset))

    def _fingerprint(self) -> tuple:
        """The model's fingerprint of the check's inputs, and the preset asked for."""
        return (self.state.fingerprint("check"), self.preset.currentText())

    def _out_of_date(self) -> bool:
        """The inputs (or the preset) changed since the last check started: its offer is the old ones'."""
        return self._fp != self._fingerprint()

    def _finished(self, result) -> None:
        self.state.store("check", result, self._fp[0])
        self._show(result)
        if self._out_of_date():     # the inputs changed while it ran: checking again
            self.schedule()

    def _failed(self, failure) -> None:
        if failure.user:
            self._show(None, f"check failed: {failure.message}")
        else:
            self._show(None, "check failed (internal error)")
            self.failed.emit("Neutral-pose check", failure)

    def shutdown(self) -> None:
        self._timer.stop()
        self.checker.shutdown()

    # -- display ------------------------------------------------------------
    def _show(self, result, message: str = "") -> None:
        self.result = result
        self.regions.blockSignals(True)
        self.regions.clear()
        self.regions.blockSignals(False)
        self.highlight(-1)
        self.best_button.setEnabled(False)
        self.best_button.setText("Use best source pose as reference")
        self.best_button.setToolTip("")
        if result is None:
            self.verdict.setText(message)
            self.verdict.setStyleSheet(IDLE_STYLE)
            self.score.setText("")
            self.reason.setText("")
            self.checked.emit(None)
            return
        self.verdict.setText(verdict_text(result))
        self.verdict.setStyleSheet(OK_STYLE if result.comparable else WARN_STYLE)
        self.score.setText(score_text(result))
        note = ""
        if result.rest_pose is not None and result.rest_pose["unjudged"]:
            note = (f"; rest pose not judged at {'; '.join(result.rest_pose['unjudged'])}: no source pose is at "
                    "rest there")
        self.reason.setText(f"({result.preset_reason}{note})")
        for reg in result.regions:
            self.regions.addItem(f"{reg['name']}: {reg['angle_deg']:.0f} deg, {reg['stretch_pct']:.0f} %, "
                                 f"{len(reg['markers'])} markers, "
                                 f"{len(reg['source_vertices'])}/{len(reg['target_vertices'])} vertices")
        for reg in self._rest_regions():
            self.regions.addItem(f"not at rest: {reg['name']}: {reg['angle_deg']:.1f} deg, {reg['stretch_pct']:.0f} % "
                                 f"from the poses' rest state, {len(reg['source_vertices'])} source vertices")
        offer = offered_pose(result)
        if offer is not None:
            self.best_button.setText(f"Use pose {offer['index'] + 1} ({offer['name']}) as source reference")
            self.best_button.setToolTip(f"{self.best_button.text()}: {offer['why']}")
            self.best_button.setEnabled(not self._out_of_date())
        self.checked.emit(result)

    def _rest_regions(self) -> list[dict]:
        """The regions where the source reference is not at rest (listed after the check's regions)."""
        r = self.result
        if r is None or r.rest_pose is None or "rest" not in r.reasons:
            return []
        return r.rest_pose["regions"]

    def highlight(self, row: int) -> None:
        """Highlight region ``row``'s vertices on both meshes (-1 clears)."""
        regions = (self.result.regions + self._rest_regions()) if self.result is not None else []
        self.highlighted = {}
        if 0 <= row < len(regions):
            self.highlighted = {side: np.asarray(regions[row][f"{side}_vertices"], np.int64)
                                for side in ("source", "target")}
        self.regionSelected.emit(dict(self.highlighted))

    # -- action -------------------------------------------------------------
    def use_best_pose(self) -> None:
        """Replace the source reference by the best-matching source pose (one undo step)."""
        from dtviewer.core.errors import DtviewerError

        st = self.state
        best = offered_pose(self.result)
        if best is None or st.poses is None or st.source is None:
            raise DtviewerError("no better-matching source pose: load the source poses first")
        if self._out_of_date():
            # the offered index belongs to the inputs the shown check was made from
            raise DtviewerError("the neutral-pose check is out of date (the meshes, markers, poses or "
                                "correspondence changed): wait for the new check, then choose the pose it offers")
        k = int(best["index"])
        if not (0 <= k < len(st.poses)) or st.poses.names[k] != best["name"]:
            raise DtviewerError(f"source pose {k + 1} is no longer {best['name']!r}: wait for the new check")
        had_corr = st.correspondence is not None
        st.use_pose_as_source(k)
        msg = (f"The source reference is now pose {k + 1} ({best['name']}); the markers are kept."
               + (" The correspondence is out of date (it was made for the previous reference): press "
                  "Solve again." if had_corr else "")
               + (f" A saved project remembers it as pose {k + 1} of the source poses."
                  if st.source_origin is not None and st.pose_specs else
                  " The source or its poses came from no file, so a project cannot store this "
                  "reference.")
               + " Undo (Ctrl+Z) brings the previous reference back.")
        self.status.emit(msg)
        self.informed.emit("Source reference replaced", msg)
