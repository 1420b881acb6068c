"""Export dialog: write the transferred frames (File > Export transferred sequence, Ctrl+E).

Format (:data:`dtviewer.core.export.FORMATS`), frame range (1-based, both
ends included), output folder, fps (glb), normals, and optionally the
markers (``markers.json`` and ``markers.cons``) and the correspondence
(``correspondence.npz``).  Only a *current* correspondence is exported: an out-of-date one (the
markers or meshes changed since it was solved) is refused with a message to solve again.  The work
runs as a :class:`~dtviewer.app.worker.LatestJob` (the viewer's one worker policy):
the frames are solved and written by the command line's export,
:func:`dtviewer.core.transfer_export.export_transfer_iter` (same solver, same inputs and pins), into a
staged, locked folder (:class:`dtviewer.core.atomic.StagedOutput`) that is
moved into place with ``manifest.json`` last: a cancelled or failed export leaves the folder as it
was, and the files are byte for byte what ``dtviewer transfer`` writes for the same inputs.  When
the timeline's factorization of the current inputs is ready, the export solves with it
(:meth:`ExportDialog.current_transfer`) instead of factorizing again.  Otherwise it factorizes on
its own; on big meshes (:func:`dtviewer.app.worker.in_process_above`) the whole export --
factorization, solves and files -- runs in a child process
(:func:`dtviewer.core.export_process.export_in_child`), so CHOLMOD's call does not freeze the
window; the child waits for the dialog's answer after each item and before it moves the files in,
so a cancel before that moment leaves the folder as it was ("nothing was written" is true) and a
cancel after it ends in the complete export, said as such; a child that dies is cleaned up after
and reported (the internal-error dialog and the log).  Closing the dialog while an export runs is
its Cancel button (Escape is too, the dialog then staying open): the outcome is said in the
window's status bar.
Existing outputs are only overwritten after a confirmation.  The export's warnings (the float32
precision warning, the files of a replaced export left in the folder, ...) are kept, on the
thread as from the child (:func:`noting_warnings`), and shown under the dialog's last line and in
the window's status bar, whether the export ends written, failed or cancelled.

In rig mode (a rig loaded, "Rig mode" ticked) the export writes what ``dtviewer transfer
--target-basis`` writes, through the same function
(:func:`dtviewer.core.rig_export.solve_rig_export_iter`, then
:func:`~dtviewer.core.rig_export.export_rig_sequence`): the rig's meshes, ``weights.csv``, the rig
GLB (morph targets = blendshapes, animation = weights), ``fit-error.csv`` when the timeline has
the fit error of every exported frame, and the manifest; the weights are solved as the command line
solves them (:meth:`~dtviewer.core.subspace.SubspaceTransfer.sequence`), so ``weights.csv`` is
byte-identical to the command line's for the same inputs.  A rig built here with other transfer
settings or through another correspondence than the current ones (out of date, :meth:`~dtviewer.app.state.AppState.rig_build_stale`)
is not exported silently: the click on Export asks, naming what is out of date, and offers Build
again (the Rig dock's build with the current settings; nothing written), Export free vertices (rig
mode unticked) or Cancel; so the manifest's settings (``unmatched_weight``, ``keep_cuts``) are those
the rig was built with, as the command line's.  On big meshes (the same threshold) the
rig export runs in a child process too, in the same steps
(:func:`~dtviewer.core.export_process.export_in_child` with ``rig_job``): the subspace
precompute is one call with no step between (tens of seconds on a million triangles) that a cancel
on the thread would wait out; it does not freeze the window there (its numpy and BLAS passes
mostly release the interpreter: benchmarks/bench_export_freeze.py ``--rig``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtWidgets

from dtviewer.core import export
from dtviewer.core.errors import DtviewerError
from dtviewer.core.export_process import FramePositions, export_in_child
from dtviewer.core.transfer import Transfer, unmatched_triangles
from dtviewer.core.transfer_export import export_transfer_iter, unmatched_share

from .playback import PinPositions, map_turn
from .worker import LatestJob, in_process_above


def pose_check_first(state, corr, said: list):
    """``(corr, check)`` for an export that writes ``corr`` as ``correspondence.npz``: the file as Save
    correspondence writes it (:func:`~dtviewer.app.reading.with_check_record`: the pose check record
    ``dtviewer transfer --correspondence`` trusts, when the viewer holds one for its inputs), and the
    :class:`~dtviewer.app.session.SaveCheck` to run first when it holds none (the markers-only check of
    the meshes and markers the map was made for, as Save correspondence runs it), else None; a record
    an export made for the same inputs before is used again (its verdict's word put in ``said``)."""
    from dtviewer.core.check_record import KEY

    from .reading import with_check_record
    from .session import save_check

    written = with_check_record(state, corr)
    if KEY in written.report:
        return written, None
    check = save_check(state)
    if check is None or check.res.value is not corr:
        return written, None
    made = _RECORDS.get(_record_key(check.hashes))
    if made is not None:          # made by an export of these inputs before: the same file again
        from dataclasses import replace

        from dtviewer.core.check_record import verdict_word

        said.append(verdict_word(made))
        return replace(written, report={**written.report, KEY: made}), None
    return written, check


#: {the inputs' hashes: the pose check record an export made for them}: exporting the same map again
#: writes the same correspondence.npz (a record holds its run time) without running the check again
_RECORDS: dict = {}


def _record_key(hashes: dict) -> tuple:
    return tuple(sorted((str(k), str(v)) for k, v in hashes.items()))


def checked_first(call: dict, check, export, said: list):
    """The export ``export()`` (a generator; it reads ``call["correspondence"]``), after the pose
    check ``check`` (:func:`pose_check_first`; None: none) on this worker -- its steps yielded, so the
    export's Cancel stops it between them: nothing written -- and its record put in the correspondence
    the export writes when it is trusted for that map's inputs; ``said`` gets the verdict's word."""
    if check is not None:
        from dataclasses import replace

        from dtviewer.core.check_record import KEY, file_hashes, record_iter, trusted_record, verdict_word
        from dtviewer.core.progress import Progress

        from .worker import InProcess, child_iter

        args = (check.source, check.target, check.markers, check.hashes)
        steps = child_iter(InProcess(record_iter, args)) if in_process_above(check.triangles) else record_iter(*args)
        made = None
        try:
            while True:
                p = next(steps)
                yield Progress("check", p.done, p.total, f"checking the reference poses for correspondence.npz: "
                               f"{p.message}")
        except StopIteration as stop:
            made = stop.value
        finally:
            steps.close()
        corr = call["correspondence"]
        if made is not None and trusted_record({KEY: made}, file_hashes(corr))[0] is not None:
            call["correspondence"] = replace(corr, report={**corr.report, KEY: made})
            said.append(verdict_word(made))
            while len(_RECORDS) >= 8:
                _RECORDS.pop(next(iter(_RECORDS)))
            _RECORDS[_record_key(check.hashes)] = made
    return (yield from export())


def export_words(p) -> str:
    """An export progress item in words (``"writing camel-03.obj (3 of 10)"``)."""
    if p.phase == "transfer":
        return p.message
    if p.phase == "export":
        return f"writing {p.message}" + (f" ({p.done} of {p.total})" if p.total > 1 else "")
    if p.phase == "extras":
        return f"writing the {p.message}"
    if p.phase == "rig":
        return p.message
    if p.phase == "factorize":
        return f"factorizing the transfer: {p.message}"
    if p.phase == "pose":
        return f"solving the rig's weights: frame {p.done} of {p.total}"
    return f"{p.message} ({p.done} of {p.total})" if p.total else p.message


def _solves_as_in_process(transfer: Transfer, frames: int) -> bool:
    """Whether ``transfer`` solves a sequence of ``frames`` poses with the arithmetic of the
    factorization the command line makes: always, unless its factor was made in a child process
    (:class:`dtviewer.core.factor_process.ShippedFactor`, the timeline's on big meshes), whose
    single-pose solve is its own substitution (equal to CHOLMOD's to rounding, not in every bit);
    its multi-column solve is the command line's exactly, so it serves a sequence whose every batch
    takes that path."""
    from dtviewer.core.factor_process import ShippedFactor

    if not isinstance(transfer._factor, ShippedFactor):
        return True
    return all(multi for _, _, multi in transfer.sequence_batches(frames))


def noting_warnings(work, kept: list | None = None):
    """``work`` (an export's generator) whose warnings are kept: each step runs under
    :func:`dtviewer.core.thread_warnings.capture` (the warnings of this worker thread only, every
    one, under the commands' filters; the timeline's threads keep theirs), so a warning of the
    export -- raised in this process or, for an export in a child process, raised again here by
    :func:`~dtviewer.core.export_process.export_in_child` -- is not lost on stderr.  Yields
    ``work``'s items and returns ``(its result, the warnings' texts, each once, in order)``.  The
    texts are also put in ``kept`` as they come, so an export that fails (the warnings of the step
    that raised too) or is cancelled does not lose the ones it had."""
    from dtviewer.core.thread_warnings import capture

    def step():
        try:
            return "item", next(work)
        except StopIteration as stop:
            return "ended", stop.value
        except BaseException as exc:  # noqa: BLE001 - raised again below, its warnings kept first
            return "raised", exc

    texts: list[str] = [] if kept is None else kept
    try:
        while True:
            (kind, value), caught = capture(step)
            texts.extend(t for t in dict.fromkeys(caught) if t not in texts)
            if kind == "raised":
                raise value
            if kind == "ended":
                return value, list(texts)
            yield value
    finally:
        work.close()


def pose_check_entry(state) -> dict:
    """The manifest's ``pose_check`` (``from``, ``comparable``, ``summary``), as ``dtviewer transfer``
    writes it: ``from`` ``recorded`` when the correspondence holds a pose check record trusted for
    its meshes and markers (:func:`dtviewer.core.check_record.trusted_record`), else ``viewer``
    when the Neutral pose panel's check of the current inputs (markers, correspondence, poses) is
    done, else ``none`` (``comparable`` and ``summary`` null)."""
    from dtviewer.core.check import verdict_text
    from dtviewer.core.check_record import file_hashes, manifest_entry, trusted_record

    corr = state.correspondence
    if corr is not None:
        rec, _ = trusted_record(corr.report, file_hashes(corr))
        if rec is not None:
            return manifest_entry("recorded", rec)
    checked = state.result("check")
    if checked is not None:
        return {"from": "viewer", "comparable": bool(checked.value.comparable),
                "summary": verdict_text(checked.value)}
    return manifest_entry("none", None)


def check_verdicts(state) -> tuple[dict, list[str]]:
    """What the export records of the checks before it (``pose_check``: :func:`pose_check_entry`;
    ``fit_quality``: the correspondence's fit verdict, ``level`` and ``summary``; ``changed_on_disk``:
    ``{role: file}`` of the inputs whose files changed since they were read, when any: the source,
    the target, the markers file, the correspondence's, the rig's, and for ``poses`` the list of the
    pose files, :func:`dtviewer.app.session.changed_on_disk`) and the dialog's warning lines: one
    per verdict that is not good, naming it, its figure and the fix, and one per input changed on
    disk."""
    from .correspondence_panel import fit_verdict

    pose = pose_check_entry(state)
    fit = fit_verdict(state)
    lines = []
    if pose["comparable"] is False:
        where = "the correspondence's record" if pose["from"] == "recorded" else "the Neutral pose panel"
        lines.append(f"Neutral pose: NOT COMPARABLE ({pose['summary'].removeprefix('not comparable: ')}; "
                     f"{where}): every exported frame carries the difference. Fix: pose the target like the "
                     "source (the Neutral pose panel's regions, or its 'Use pose k as source reference').")
    if fit is not None and fit[0] != "good":
        lines.append(f"Fit: {fit[0].upper()} ({fit[1].split(': ', 1)[-1]}); the exported frames carry it.")
    from .session import changed_on_disk, changed_on_disk_text

    changed = changed_on_disk(state)
    for side, file in changed.items():
        if side in ("source", "target"):
            lines.append(f"{side.capitalize()} {file} changed on disk after it was loaded: the export uses the mesh "
                         "loaded, not the file's new content, and its manifest says so (load the file again to use it).")
        else:
            what = changed_on_disk_text(side, file)
            lines.append(f"{what[0].upper()}{what[1:]} changed on disk after {'they were' if side == 'poses' else 'it was'} "
                         "loaded: the export uses what was loaded, not the new content, and its manifest says so "
                         "(load it again to use it).")
    record = {"pose_check": pose,
              "fit_quality": None if fit is None else {"level": fit[0], "summary": fit[1]}}
    if changed:      # the manifest names those files: their content is not what was used
        record["changed_on_disk"] = changed
    return record, lines


class ExportDialog(QtWidgets.QDialog):
    """Format, range, folder, progress, Export / Cancel."""

    status_message = QtCore.Signal(str, object)     # the line, the export's warnings (a list)
    failed = QtCore.Signal(str, object)
    build_rig_again = QtCore.Signal(str)            # the source rig to build the out-of-date rig again from

    def __init__(self, state, playback=None, fps: float = 24.0, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.playback = playback        # the timeline's controller
        self.reused_factorization = False   # the last export used the timeline's factorization
        self.in_child = False               # the last export ran in a child process (big meshes)
        self._cancel_asked = False          # Cancel was pressed during the running export
        self._check_said: list = []         # the verdict of the pose check the export ran first, if any
        self.setWindowTitle("Export transferred sequence")
        self.exporter = LatestJob("export", self)
        self.exporter.progress.connect(self._progress)
        self.exporter.finished.connect(self._finished)
        self.exporter.failed.connect(self._failed)
        self.exporter.cancelled.connect(self._cancelled)
        self.exporter.busyChanged.connect(self._busy_changed)
        self.outputs: list[Path] | None = None
        self.warnings: list[str] = []  # the warnings of the last export (written, failed or cancelled)
        self._kept: list[str] = []     # the running export's, as they come
        self.outcome = ""             # "", "done", "cancelled", "failed"
        self._inputs_at_click = None  # the model's fingerprint of the running export's inputs
        n = self._pose_count()

        self.format = QtWidgets.QComboBox()
        self.format.addItems(list(export.FORMATS))
        self.first = QtWidgets.QSpinBox()
        self.last = QtWidgets.QSpinBox()
        for s in (self.first, self.last):
            s.setRange(1, max(n, 1))
        self.last.setValue(max(n, 1))
        from .files import export_folder

        self.folder = QtWidgets.QLineEdit(str(export_folder(state)))
        browse = QtWidgets.QPushButton("Browse...")
        browse.clicked.connect(self._browse)
        self.fps = QtWidgets.QDoubleSpinBox()
        self.fps.setRange(0.1, 240.0)
        self.fps.setValue(float(fps))
        self.normals = QtWidgets.QCheckBox("Write vertex normals")
        self.extras = QtWidgets.QCheckBox("Also export the markers (.json, .cons) and the correspondence (.npz)")
        self.extras.setChecked(True)
        self.rig_mode = QtWidgets.QCheckBox("Rig mode: the rig's meshes, weights.csv and the rig GLB "
                                            "(as dtviewer transfer --target-basis)")
        self.rig_mode.setVisible(state.rig is not None)
        self.rig_mode.setChecked(state.rig is not None and state.view.rig_display != "free")
        self.bar = QtWidgets.QProgressBar()
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.status = QtWidgets.QLabel(self._inputs_words())
        self.status.setWordWrap(True)
        self.warning = QtWidgets.QLabel()        # the export's warnings, when it had any
        self.warning.setWordWrap(True)
        self.warning.setStyleSheet("color: #b35900;")
        self.warning.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        self.warning.setVisible(False)
        # the checks' verdicts that are not good (the pose check, the fit), before the export
        self.check_note = QtWidgets.QLabel()
        self.check_note.setWordWrap(True)
        self.check_note.setStyleSheet("color: #b35900; font-weight: bold;")
        self.check_note.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        self.check_note.setVisible(False)
        self.export_button = QtWidgets.QPushButton("Export")
        self.export_button.setDefault(True)
        self.cancel_button = QtWidgets.QPushButton("Close")

        folder_row = QtWidgets.QHBoxLayout()
        folder_row.addWidget(self.folder, 1)
        folder_row.addWidget(browse)
        range_row = QtWidgets.QHBoxLayout()
        range_row.addWidget(self.first)
        range_row.addWidget(QtWidgets.QLabel("to"))
        range_row.addWidget(self.last)
        form = QtWidgets.QFormLayout()
        form.addRow("Format", self.format)
        form.addRow("Frames", range_row)
        form.addRow("Folder", folder_row)
        form.addRow("fps (glb)", self.fps)
        buttons = QtWidgets.QHBoxLayout()
        buttons.addStretch(1)
        buttons.addWidget(self.export_button)
        buttons.addWidget(self.cancel_button)
        layout = QtWidgets.QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.normals)
        layout.addWidget(self.extras)
        layout.addWidget(self.rig_mode)
        layout.addWidget(self.check_note)
        layout.addWidget(self.bar)
        layout.addWidget(self.status)
        layout.addWidget(self.warning)
        layout.addLayout(buttons)
        self.export_button.clicked.connect(self._start_clicked)
        self.cancel_button.clicked.connect(self.cancel_or_close)
        # the dialog is not modal: poses loaded (or pins edited) while it is open change its range
        self._following = False
        self._follow()

    #: the window's question about inputs changed on disk before an export (``changed`` -> True:
    #: export what was loaded, the manifest saying so; None: not now, reloading them or cancelled);
    #: None: no question, the warning line and the manifest say it
    ask_changed_on_disk = None

    def _show_checks(self, *_) -> None:
        """The warning line of the checks' verdicts (:func:`check_verdicts`), following the model."""
        lines = check_verdicts(self.state)[1]
        self._lines_shown = lines
        self.check_note.setText("\n".join(lines))
        self.check_note.setVisible(bool(lines))

    def _checks_as_shown(self) -> bool:
        """At the click on Export: the warning line is what the checks say now.  It follows the model's
        events, but a file changed on disk (or anything the events missed) changes no event: then
        the line is shown anew and the click refused, so nothing is exported under a line that said
        otherwise.  Inputs changed on disk are then asked about (Reload, Export anyway, Cancel)."""
        lines = check_verdicts(self.state)[1]
        if lines != getattr(self, "_lines_shown", None):
            self._show_checks()
            self.status.setText("nothing written: the warnings above changed since they were shown; read them, "
                                "then click Export again")
            return False
        from .session import changed_on_disk

        changed = changed_on_disk(self.state)
        if changed and self.ask_changed_on_disk is not None and self.ask_changed_on_disk(changed) is None:
            self.status.setText("nothing written: inputs changed on disk (the line above); export again once they "
                                "are reloaded, or to export what was loaded")
            return False
        return True

    def _pose_count(self) -> int:
        return len(self.state.poses) if self.state.poses is not None else 0

    def _inputs_words(self) -> str:
        pins = len(self.state.pins)
        return f"{self._pose_count()} source poses; {'pins: ' + str(pins) if pins else 'no pins'}"

    def _inputs_changed(self) -> None:
        """Follow the model's poses: the range's bounds are its frames (a range that ended at the
        last frame still does); the line below says the counts while no export runs."""
        n = max(self._pose_count(), 1)
        whole = self.last.value() == self.last.maximum()
        for s in (self.first, self.last):
            s.setRange(1, n)            # clamps the values
        if whole:
            self.last.setValue(n)
        if not self.exporter.busy:
            self.status.setText(self._inputs_words())

    @property
    def job(self):
        return self.exporter.job

    def _start_clicked(self) -> None:
        try:
            self.start()
        except Exception as exc:  # noqa: BLE001 - reported by the window
            self.failed.emit("Export", exc)

    def _browse(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Export folder", self.folder.text())
        if path:
            self.folder.setText(path)

    # -- plan ---------------------------------------------------------------
    def plan(self) -> tuple[Path, list[int], list[str], str]:
        """(folder, pose indices, frame names, format) for the current settings."""
        st = self.state
        if st.source is None or st.target is None or st.poses is None:
            raise DtviewerError("Load a source, its poses and a target before exporting.")
        if st.status("correspondence") == "stale":
            raise DtviewerError(f"The correspondence is out of date ({st.stale_reason()}): press Solve again "
                             "(Ctrl+R) before exporting; the target poses are its transfer.")
        if st.correspondence is None:
            raise DtviewerError("Solve (or load) the correspondence before exporting: the target poses are "
                             "its transfer.")
        a, b = self.first.value(), self.last.value()
        if a > b:
            raise DtviewerError(f"Frames {a} to {b}: the first frame comes after the last.")
        n = len(st.poses)
        if a < 1 or b > n:
            raise DtviewerError(f"Frames {a} to {b}: the source has {n} poses; choose frames from 1 to {n}.")
        text = self.folder.text().strip()
        if not text:
            raise DtviewerError("Choose an output folder.")
        indices = list(range(a - 1, b))
        return Path(text).expanduser(), indices, [st.poses.names[i] for i in indices], self.format.currentText()

    def existing(self) -> list[Path]:
        outdir, _, names, fmt = self.plan()
        if self.rig_export:
            from dtviewer.core.rig_export import rig_output_names

            planned = [outdir / n for n in rig_output_names(names, fmt, fit_error=True)] + \
                [outdir / export.MANIFEST]
        else:
            planned = export.output_paths(outdir, names, fmt) + [outdir / export.MANIFEST]
        if self.extras.isChecked():
            planned += [outdir / n for n in ("markers.json", "markers.cons", "correspondence.npz")]
        return [p for p in planned if p.exists()]

    # -- run ----------------------------------------------------------------
    def start(self) -> bool:
        """Start the export (asking before overwriting); False when nothing was started."""
        if self.exporter.busy:
            return False
        from .actions import commit_pending_edits

        commit_pending_edits(self)          # a setting typed in the window's boxes is what is exported
        outdir, indices, names, fmt = self.plan()
        if not self._checks_as_shown():
            return False
        if self.rig_export and not self._rig_current():
            return False
        force = False
        existing = self.existing()
        if existing:
            answer = QtWidgets.QMessageBox.question(
                self, "Overwrite files?",
                f"{len(existing)} of the output files already exist in {outdir} (e.g. {existing[0].name}). "
                "Overwrite them?",
                QtWidgets.QMessageBox.StandardButton.Yes | QtWidgets.QMessageBox.StandardButton.No)
            if answer != QtWidgets.QMessageBox.StandardButton.Yes:
                self.status.setText("nothing written: choose another folder, or confirm the overwrite")
                return False
            force = True
        st = self.state
        rig, extras = self.rig_export, self.extras.isChecked()
        self._inputs_at_click = (rig, extras, self._inputs_fingerprint(rig, extras))
        corr = st.correspondence
        markers = st.to_markers() if extras and st.markers else None
        normals, fps = self.normals.isChecked(), self.fps.value()
        if rig:
            return self._start_rig(outdir, indices, names, fmt, force, markers, corr if extras else None,
                                   normals, fps)
        pins = tuple(st.pins)
        weight = st.transfer_settings.unmatched_weight
        # the frames are a range: a view of the poses, not a copy of them on this thread
        source, target, poses = st.source, st.target, st.poses.vertices[indices[0]: indices[-1] + 1]
        # solved as `dtviewer transfer` solves them (its default solver, frames in batches), so the
        # files are the command line's bytes for the same inputs; the timeline's factorization of
        # these inputs is reused when it is ready and gives those bytes (a child-made factor only
        # for frames all solved by the multi-column solve); else the export factorizes on its own
        transfer = self.current_transfer()
        if transfer is not None and not _solves_as_in_process(transfer, len(indices)):
            transfer = None
        self.reused_factorization = transfer is not None
        deformed = corr.deformed

        def pin_positions():
            # on the worker thread (the job's factory runs there), not at the click: the "follow"
            # pins' nearest-vertex search and the meshes' sizes take a few tenths of a second on a
            # million triangles
            if not pins:
                return None
            # turned as the transfer carries the deformation (a Z-up target of a Y-up source)
            turn = map_turn(source, target, None if corr is None else corr.pairs)
            return PinPositions(pins, source, target, deformed, turn=turn)

        said: list = []
        written, check = pose_check_first(st, corr, said) if extras else (None, None)
        call = dict(fmt=fmt, indices=indices, force=force, normals=normals, fps=fps,
                    source_paths=[st.poses.paths[i] if st.poses.paths else None for i in indices],
                    markers=markers, correspondence=written,
                    source=source.path or source.name, target_path=target.path or target.name,
                    correspondence_path=st.correspondence_path, anchor="centroid",
                    pins=[p.to_dict() for p in pins], manifest_extra=check_verdicts(st)[0])
        prepare = ((target, corr.pairs), dict(source=source, anchor="centroid",
                                              constraints=[p.vertex for p in pins] or None, unmatched_weight=weight,
                                              keep_cuts=st.transfer_settings.keep_cuts))
        self.in_child = transfer is None and in_process_above(source.n_faces + target.n_faces)
        self._starting(f"exporting {len(indices)} frames as {fmt} to {outdir}...")
        self._check_said = said
        if self.in_child:
            # big meshes: the whole export in a child process, in step with this dialog (CHOLMOD's
            # call would keep this process's interpreter locked: the window froze)
            def in_child():
                positions = pin_positions()         # each frame's pins: plain arrays, for the child
                frames = None if positions is None else FramePositions([positions(P) for P in poses])
                return export_in_child(outdir, target, poses, names, prepare=prepare,
                                       constraint_positions=frames, **call)

            self._export(lambda: checked_first(call, check, in_child, said))
            return True
        if transfer is None:
            transfer = Transfer.prepare(*prepare[0], **prepare[1])
        self._export(lambda: self._files(checked_first(call, check, lambda: export_transfer_iter(
            outdir, target, poses, names, transfer=transfer, constraint_positions=pin_positions(), **call), said)))
        return True

    def current_transfer(self) -> Transfer | None:
        """The timeline's factorized :class:`Transfer` when it was made from the current inputs
        (meshes, poses, correspondence, pins, the transfer settings: the model's fingerprint of
        ``"transfer"``), else None.  It is the Transfer the command line builds for them (same map,
        source, centroid anchor, pins, settings and default backend); a factor made in a child
        process gives the command line's bytes only where every batch takes the multi-column solve
        (the caller checks, :func:`_solves_as_in_process`); its solves may run beside the
        timeline's (their buffers are per call)."""
        from .playback import TransferSession

        res = self.state.result("transfer")
        session = res.value if res is not None else None
        if not isinstance(session, TransferSession) or session.backend != "auto":
            return None
        T = session.transfer
        return T if T.anchor == ("centroid", None) else None

    def _export(self, work) -> None:
        """Run the export ``work()`` on the worker (``work()`` itself too: what it computes before
        the export's generator, such as the pins' positions, is not the GUI thread's), its warnings
        kept (:func:`noting_warnings`)."""
        self._kept = kept = []           # this export's warnings as they come (kept if it fails or is cancelled)
        self.exporter.start(lambda: noting_warnings(work(), kept))

    @staticmethod
    def _files(work):
        """The export's list of files written (what the dialog reports)."""
        done = yield from work
        return done.files

    def _starting(self, text: str) -> None:
        self._cancel_asked = False
        self._check_said = []          # the verdict of the pose check the export ran for its correspondence.npz
        self.outcome = ""
        self.outputs = None
        self.warnings = []
        self.warning.setVisible(False)
        self.warning.clear()
        self.bar.setRange(0, 0)
        self.export_button.setEnabled(False)
        self.cancel_button.setText("Cancel")
        self.status.setText(text)

    @property
    def rig_export(self) -> bool:
        """Whether this export writes the rig-mode outputs."""
        return self.state.rig is not None and self.rig_mode.isChecked()

    def _rig_current(self) -> bool:
        """Before a rig-mode export: a rig out of date (:meth:`~dtviewer.app.state.AppState.rig_build_stale`:
        built here for other transfer settings or another correspondence than the current ones) is not exported silently.  The
        question names what is out of date and offers *Build again* (the rig built again from its source
        rig with the current settings, in the Rig dock; nothing is written now), *Export free vertices*
        (rig mode unticked: the free transfer, which uses the current settings) or *Cancel*.  True when
        the export goes on (the rig is current, or rig mode was unticked)."""
        why = self.state.rig_build_stale()
        if not why:
            return True
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Warning, "Rig out of date",
                                    f"The rig is out of date ({why}): its blendshapes are not what a build with the "
                                    "current transfer settings and correspondence gives, and its export would "
                                    "record them beside a rig built for others. Build it again with the current "
                                    "ones, then export; or export the free vertices (rig mode off).",
                                    QtWidgets.QMessageBox.StandardButton.Cancel, self)
        again = box.addButton("Build again", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
        free = box.addButton("Export free vertices", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
        box.setDefaultButton(again)
        box.exec()
        clicked = box.clickedButton()
        if clicked is free:
            self.rig_mode.setChecked(False)
            return True
        if clicked is again:
            self.status.setText(f"nothing written: the rig is being built again with the current transfer "
                                f"settings and correspondence ({why}); export once it is built")
            self.build_rig_again.emit((self.state.rig_origin or {})["built_from"])
        else:
            self.status.setText(f"nothing written: the rig is out of date ({why}); build it again (Rig dock) "
                                "or export the free vertices")
        return False

    def _start_rig(self, outdir, indices, names, fmt, force, markers, corr, normals, fps) -> bool:
        from dtviewer.core.rig_export import solve_rig_export_iter

        st = self.state
        rig, settings = st.rig, st.rig_settings
        kept = st.result("rig")            # the timeline's rig session: its fit error, when complete
        fit = None
        if kept is not None and np.isfinite(kept.value.fit[indices]).all():
            fit = (kept.value.fit[indices, 0].copy(), kept.value.fit[indices, 1].copy())
        origin = dict(st.rig_origin or {})
        weight = st.transfer_settings.unmatched_weight
        # a rig built here is exported only with the settings it was built with (start asks first):
        # the manifest's settings are the build's, as the command line's one weight builds and solves
        built = st.rig_built_with()
        if st.rig_build_stale():                   # other settings, or another correspondence
            raise DtviewerError(f"The rig is out of date ({st.rig_build_stale()}): build it again (Rig dock, "
                                "Build again) or export the free vertices (untick rig mode).")
        pairs = st.correspondence.pairs
        extra = {"pins": [p.to_dict() for p in st.pins], "frame_range": [indices[0], indices[-1]],
                 "unmatched_weight": weight if built is None else built.unmatched_weight,
                 "target_unmatched": None,      # in its place: see with_unmatched
                 "rig": origin.get("path") or origin.get("built_from"), "rig_built": built is not None,
                 "keep_cuts": built is not None and built.keep_cuts,     # how the rig was built, as the CLI writes
                 "objective": settings.objective, "bounded": settings.bounded, "tikhonov": settings.tikhonov,
                 **check_verdicts(st)[0]}
        manifest = dict(source=st.source.path or st.source.name, target=st.target.path or st.target.name,
                        correspondence=st.correspondence_path, anchor="centroid",
                        source_paths=[st.poses.paths[i] if st.poses.paths else None for i in indices], extra=extra)
        self._starting(f"exporting {len(indices)} frames of the rig ({rig.K} blendshapes) as {fmt} to {outdir}...")
        source, target, V = st.source, st.target, st.poses.vertices
        said: list = []
        written, check = pose_check_first(st, corr, said) if corr is not None else (None, None)
        box = {"correspondence": written}
        self._check_said = said

        def with_unmatched() -> dict:
            # on the worker thread (the job's factory runs there), not at the click: the target's
            # triangles the map leaves unmatched, a pass over the mesh (a quarter of a second at
            # 1.1 M triangles)
            share = unmatched_share(target, unmatched_triangles(target.vertices, target.faces, pairs))
            return {**manifest, "extra": {**extra, "target_unmatched": share}}

        self.reused_factorization = False
        self.in_child = in_process_above(source.n_faces + target.n_faces)
        if self.in_child:
            # big meshes: the subspace precompute, the solves and the files in a child process, in
            # step with this dialog, as the free export (numpy's passes over the rig kept this
            # process's interpreter locked for seconds at a time: the window froze)
            from types import SimpleNamespace

            plain = SimpleNamespace(objective=settings.objective, bounds=settings.bounds,
                                    tikhonov=settings.tikhonov)
            job = dict(source=source, pairs=pairs, rig=rig, settings=plain, indices=indices)
            poses = V[indices[0]: indices[-1] + 1]          # the range: a view, not a copy
            self._export(lambda: checked_first(box, check, lambda: export_in_child(
                outdir, target, poses, names, rig_job=job, fmt=fmt, force=force, normals=normals, fps=fps, fit=fit,
                markers=markers, correspondence=box["correspondence"], manifest=with_unmatched(),
                unmatched_weight=weight), said))
            return True
        self._export(lambda: checked_first(box, check, lambda: solve_rig_export_iter(
            outdir, target, source, pairs, rig, settings, V, indices, names, fmt, force=force, normals=normals,
            fps=fps, fit=fit, markers=markers, correspondence=box["correspondence"], manifest=with_unmatched(),
            unmatched_weight=weight), said))
        return True

    def _inputs_fingerprint(self, rig: bool, extras: bool) -> tuple:
        """The model's fingerprint of what an export writes: the transfer's inputs (the rig's in rig
        mode), and the markers and correspondence when the extras are written."""
        st = self.state
        fp = (st.fingerprint("rig" if rig else "transfer"),)
        return fp + ((st.fingerprint("correspondence"),) if extras else ())

    def event(self, e) -> bool:
        """Escape belongs to this dialog (its Cancel / Close, see :meth:`done`), not to the main
        window's application-wide Esc shortcut, whichever of its widgets has the focus."""
        if e.type() == QtCore.QEvent.Type.ShortcutOverride and e.key() == QtCore.Qt.Key.Key_Escape \
                and not e.modifiers():
            e.accept()
            return True
        return super().event(e)

    def done(self, result: int) -> None:
        """Escape (``reject``) or an accept while an export runs is a Cancel: the dialog stays, so
        the user sees how the export ends (and can still cancel it)."""
        if self.exporter.busy:
            self.cancel_or_close()
            return
        self._unfollow()
        super().done(result)

    def _follow(self) -> None:
        if not self._following:
            self._following = True
            self.state.events.meshes.connect(self._inputs_changed)
            self.state.events.pins.connect(self._inputs_changed)
            for signal in self._check_events():
                signal.connect(self._show_checks)
            self._inputs_changed()
            self._show_checks()

    def _check_events(self) -> tuple:
        """The model's events after which the warning line is computed again: a check or a fit that
        lands, and every input (a file reloaded, a marker edited, the rig)."""
        ev = self.state.events
        return (ev.results, ev.correspondence, ev.meshes, ev.markers, ev.rig, ev.new_session)

    def _unfollow(self) -> None:
        if self._following:
            self._following = False
            for signal in (self.state.events.meshes, self.state.events.pins):
                signal.disconnect(self._inputs_changed, missing_ok=True)
            for signal in self._check_events():
                signal.disconnect(self._show_checks, missing_ok=True)

    def cancel_or_close(self) -> None:
        if self.exporter.busy:
            self._cancel_asked = True
            self.status.setText("cancelling...")
            self.exporter.cancel()
        else:
            self.reject()

    def _progress(self, p) -> None:
        if p.total:
            self.bar.setRange(0, p.total)
            self.bar.setValue(p.done)
        self.status.setText(export_words(p))

    def _finished(self, result) -> None:
        outputs, self.warnings = result
        self.outcome = "done"
        self.outputs = [Path(p) for p in outputs]
        self.bar.setRange(0, 1)
        self.bar.setValue(1)
        late = " (the cancel came too late to stop it: the export is complete)" if self._cancel_asked else ""
        changed = ""
        clicked = self._inputs_at_click
        if clicked is not None and self._inputs_fingerprint(*clicked[:2]) != clicked[2]:
            changed = ("; they hold the inputs as they were at the click on Export, which have changed "
                       "since: export again for the current ones")
        checked = f" (correspondence.npz records its pose check: {self._check_said[0]})" if self._check_said else ""
        self.status.setText(f"done: {len(self.outputs)} files written to {self.outputs[-1].parent}{late}{changed}"
                            f"{checked}{self._warnings_said()}")
        self._show_warnings()
        self.status_message.emit(self.status.text(), list(self.warnings))

    def _warnings_said(self) -> str:
        n = len(self.warnings)
        return f" ({n} warning{'s' if n > 1 else ''}: below)" if n else ""

    def _show_warnings(self) -> None:
        """The export's warnings under the line (each whole, the first 4 and how many more; all of
        them in the tooltip)."""
        notes = self.warnings
        shown = [f"warning: {t}" for t in notes[:4]] + ([f"... and {len(notes) - 4} more"] if len(notes) > 4 else [])
        self.warning.setText("\n".join(shown))
        self.warning.setToolTip("\n".join(notes))
        self.warning.setVisible(bool(notes))
        if notes and not self.isVisible():
            # closed during the export: its warnings (files rounded by float32, old files left in
            # the folder, ...) are about the files, and the status bar's line goes in seconds
            self.show()
            self.raise_()

    def _failed(self, failure) -> None:
        self.outcome = "failed"
        self.warnings = list(self._kept)       # what the export warned of before it failed
        self.status.setText(f"failed: {failure.message}{self._warnings_said()}")
        self._show_warnings()
        self.status_message.emit(f"export {self.status.text()}", list(self.warnings))
        self.failed.emit("Export", failure)

    def _cancelled(self) -> None:
        self.outcome = "cancelled"
        self.warnings = list(self._kept)       # what the export warned of before the cancel
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.status.setText(f"cancelled: nothing was written (the folder is as it was){self._warnings_said()}")
        self._show_warnings()
        self.status_message.emit(f"export {self.status.text()}", list(self.warnings))

    def _busy_changed(self, busy: bool) -> None:
        self.export_button.setEnabled(not busy)
        self.cancel_button.setText("Cancel" if busy else "Close")
        # while it runs, another project opened cancels the export of the previous session (as its
        # Cancel button does, so its end is said truly: nothing written, or complete when too late)
        if busy:
            self.state.events.new_session.connect(self._new_session)
        else:
            self.state.events.new_session.disconnect(self._new_session, missing_ok=True)

    def _new_session(self) -> None:
        if self.exporter.busy:
            self.cancel_or_close()

    def wait(self, timeout_ms: int = 60000) -> None:
        """Spin the event loop until the export ends (tests, scripts)."""
        self.exporter.wait(timeout_ms)

    def showEvent(self, event) -> None:  # noqa: N802
        self._follow()
        super().showEvent(event)

    def closeEvent(self, event) -> None:  # noqa: N802
        """Closing the dialog (its title bar's close button) while an export runs is its Cancel
        button: the export is asked to stop as a click on Cancel asks it, the dialog goes, and how the
        export ends ("cancelled: nothing was written", or complete when the cancel came too late,
        or failed) is said in the window's status bar (and in this dialog, which Ctrl+E shows again
        until the export has ended, and which comes back by itself when the export had warnings)."""
        self._unfollow()
        if self.exporter.busy:
            self.cancel_or_close()
            event.accept()              # hidden; the export's end still reaches this dialog
            return
        super().closeEvent(event)
