"""Export dialog: write the transferred frames (File > Export transferred sequence, Ctrl+E).

Format (:data:`dtviewer.core.export.FORMATS`), frame range (1-based, both
ends included), output folder, fps (glb), normals, and optionally the
markers (``markers.json`` and ``markers.cons``) and the correspondence
(``correspondence.npz``).  Only a *current* correspondence is exported: an out-of-date one (the
markers or meshes changed since it was solved) is refused with a message to solve again.  The work
runs as a :class:`~dtviewer.app.worker.LatestJob` (the viewer's one worker policy):
frames not cached by the timeline are solved with an independent
:class:`~dtviewer.app.playback.TransferSession` (same inputs and pins), then
:func:`dtviewer.core.export.export_sequence` writes each file into a
staged, locked folder (:class:`dtviewer.core.atomic.StagedOutput`) that is
moved into place with ``manifest.json`` (the CLI's format) last: a cancelled
or failed export leaves the folder as it was.
Existing outputs are only overwritten after a confirmation.

In rig mode (a rig loaded, "Rig mode" ticked) the export writes what ``dtviewer transfer
--target-basis`` writes, through the same function
(:func:`dtviewer.core.rig_export.export_rig_sequence`): the rig's meshes, ``weights.csv``, the rig
GLB (morph targets = blendshapes, animation = weights), ``fit-error.csv`` when the timeline has
the fit error of every exported frame, and the manifest; the weights are solved as the command line
solves them (:meth:`~dtviewer.core.subspace.SubspaceTransfer.sequence`), so ``weights.csv`` is
byte-identical to the command line's for the same inputs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtWidgets

from dtviewer.core import export
from dtviewer.core.errors import DtviewerError
from dtviewer.core.progress import Progress
from dtviewer.core.transfer import unmatched_triangles

from .worker import LatestJob


def export_iter(outdir: Path, session_args: dict, cached: dict, indices: list[int], names: list[str], fmt: str,
                *, force: bool, normals: bool, fps: float, markers=None, correspondence=None,
                manifest: dict):
    """Generator: lock and stage the folder, solve the frames (reusing ``cached``), write them and the
    extras, then commit with the manifest (:class:`dtviewer.core.atomic.StagedOutput`)."""
    from dtviewer.core.atomic import StagedOutput

    from .playback import TransferSession

    extras = (["markers.json", "markers.cons"] if markers is not None else []) + \
        (["correspondence.npz"] if correspondence is not None else [])
    planned = export.output_names(names, fmt) + extras
    with StagedOutput(outdir, planned, force=force, manifest=export.MANIFEST, error=export.ExportError) as out:
        frames = []
        session = None
        for k, i in enumerate(indices):
            X = cached.get(i)
            if X is None:
                if session is None:
                    session = TransferSession(**session_args)
                X = session.compute(i)
            frames.append(X)
            yield Progress("transfer", k + 1, len(indices), f"solving frame {i + 1} ({k + 1} of {len(indices)})")
        target = session_args["target"]
        outputs = yield from export.export_sequence(out, np.stack(frames), target.faces, names, fmt,
                                                    normals=normals, fps=fps, reference=target.vertices)
        if markers is not None:
            from dtviewer.core.markers import save_markers

            for name in ("markers.json", "markers.cons"):
                save_markers(out.path(name), markers)
            yield Progress("extras", 1, 2, "markers")
        if correspondence is not None:
            correspondence.save(out.path("correspondence.npz"))
            yield Progress("extras", 2, 2, "correspondence")
        out.commit(export.manifest_data(outputs, names, indices=indices, output_format=fmt, fps=fps,
                                        extra={**manifest.pop("extra", {}), "extras": extras}, **manifest))
    return list(outputs) + [outdir / e for e in extras] + [outdir / export.MANIFEST]


def export_rig_iter(outdir: Path, target, source, pairs, rig, settings, poses, indices: list[int],
                    names: list[str], fmt: str, *, force: bool, normals: bool, fps: float, fit=None,
                    markers=None, correspondence=None, manifest: dict, unmatched_weight: float | None = None):
    """Generator: solve the rig's weights of the frames (as the CLI does), then stage the extras and
    the rig-mode folder (:func:`dtviewer.core.rig_export.export_rig_sequence`) and commit them with
    the manifest."""
    from dtviewer.core.atomic import StagedOutput
    from dtviewer.core.rig_export import export_rig_sequence, rig_output_names
    from dtviewer.core.subspace import SubspaceTransfer

    yield Progress("rig", 0, len(indices), "precomputing the rig's solve")
    kwargs = {} if unmatched_weight is None else {"unmatched_weight": unmatched_weight}
    solver = SubspaceTransfer(target, rig, pairs, source=source, objective=settings.objective,
                              bounds=settings.bounds, tikhonov=settings.tikhonov, **kwargs)
    weights, vertices = yield from solver.sequence(poses[indices])
    extras = (["markers.json", "markers.cons"] if markers is not None else []) + \
        (["correspondence.npz"] if correspondence is not None else [])
    planned = rig_output_names(names, fmt, fit_error=fit is not None) + extras
    with StagedOutput(outdir, planned, force=force, manifest=export.MANIFEST, error=export.ExportError) as out:
        if markers is not None:
            from dtviewer.core.markers import save_markers

            for name in ("markers.json", "markers.cons"):
                save_markers(out.path(name), markers)
        if correspondence is not None:
            correspondence.save(out.path("correspondence.npz"))
        extra = {**manifest.pop("extra", {}), "extras": extras}
        written = yield from export_rig_sequence(out, target.faces, rig, weights, vertices, names, fmt,
                                                 normals=normals, fps=fps, name=target.name, fit_error=fit,
                                                 indices=indices, manifest_extra=extra, **manifest)
    return list(written[:-1]) + [outdir / e for e in extras] + [written[-1]]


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
    if p.phase == "pose":
        return f"solving the rig's weights: frame {p.done} of {p.total}"
    return f"{p.message} ({p.done} of {p.total})" if p.total else p.message


class ExportDialog(QtWidgets.QDialog):
    """Format, range, folder, progress, Export / Cancel."""

    status_message = QtCore.Signal(str)
    failed = QtCore.Signal(str, object)

    def __init__(self, state, playback=None, fps: float = 24.0, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.playback = playback        # the timeline's controller: its cached frames are reused
        self.setWindowTitle("Export transferred sequence")
        self.exporter = LatestJob("export", self)
        self.exporter.progress.connect(self._progress)
        self.exporter.finished.connect(self._finished)
        self.exporter.failed.connect(self._failed)
        self.exporter.cancelled.connect(self._cancelled)
        self.exporter.busyChanged.connect(self._busy_changed)
        self.outputs: list[Path] | None = None
        self.outcome = ""             # "", "done", "cancelled", "failed"
        n = len(self.state.poses) if self.state.poses is not None else 0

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
        pins = len(state.pins)
        self.status = QtWidgets.QLabel(f"{n} source poses; {'pins: ' + str(pins) if pins else 'no pins'}")
        self.status.setWordWrap(True)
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
        layout.addWidget(self.bar)
        layout.addWidget(self.status)
        layout.addLayout(buttons)
        self.export_button.clicked.connect(self._start_clicked)
        self.cancel_button.clicked.connect(self.cancel_or_close)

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
        outdir, indices, names, fmt = self.plan()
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
        corr = st.correspondence
        pins = tuple(st.pins)
        weight = st.transfer_settings.unmatched_weight
        session_args = dict(source=st.source, target=st.target, pairs=corr.pairs, poses=st.poses.vertices,
                            pins=pins, deformed=corr.deformed, unmatched_weight=weight)
        kept = st.result("transfer")        # the timeline's session for exactly these inputs
        cached = dict(kept.value.cache) if kept is not None else {}
        extras = self.extras.isChecked()
        manifest = dict(source=st.source.path or st.source.name, target=st.target.path or st.target.name,
                        correspondence=st.correspondence_path, anchor="centroid",
                        source_paths=[st.poses.paths[i] if st.poses.paths else None for i in indices],
                        extra={"pins": [p.to_dict() for p in pins], "frame_range": [indices[0], indices[-1]],
                               "unmatched_weight": weight,
                               "target_unmatched": len(unmatched_triangles(st.target.vertices, st.target.faces,
                                                                           corr.pairs)) / st.target.n_faces})
        markers = st.to_markers() if extras and st.markers else None
        normals, fps = self.normals.isChecked(), self.fps.value()
        if self.rig_export:
            return self._start_rig(outdir, indices, names, fmt, force, manifest, markers,
                                   corr if extras else None, normals, fps)
        self.outcome = ""
        self.outputs = None
        self.bar.setRange(0, 0)
        self.export_button.setEnabled(False)
        self.cancel_button.setText("Cancel")
        self.status.setText(f"exporting {len(indices)} frames as {fmt} to {outdir}...")
        self.exporter.start(lambda: export_iter(outdir, session_args, cached, indices, names, fmt, force=force,
                                                normals=normals, fps=fps, markers=markers,
                                                correspondence=corr if extras else None, manifest=manifest))
        return True

    @property
    def rig_export(self) -> bool:
        """Whether this export writes the rig-mode outputs."""
        return self.state.rig is not None and self.rig_mode.isChecked()

    def _start_rig(self, outdir, indices, names, fmt, force, manifest, markers, corr, normals, fps) -> bool:
        st = self.state
        rig, settings = st.rig, st.rig_settings
        kept = st.result("rig")            # the timeline's rig session: its fit error, when complete
        fit = None
        if kept is not None and np.isfinite(kept.value.fit[indices]).all():
            fit = (kept.value.fit[indices, 0].copy(), kept.value.fit[indices, 1].copy())
        origin = dict(st.rig_origin or {})
        manifest["extra"].update({"rig": origin.get("path") or origin.get("built_from"),
                                  "rig_built": "built_from" in origin, "objective": settings.objective,
                                  "bounded": settings.bounded, "tikhonov": settings.tikhonov})
        manifest.pop("source_paths", None)
        manifest["source_paths"] = [st.poses.paths[i] if st.poses.paths else None for i in indices]
        self.outcome = ""
        self.outputs = None
        self.bar.setRange(0, 0)
        self.export_button.setEnabled(False)
        self.cancel_button.setText("Cancel")
        self.status.setText(f"exporting {len(indices)} frames of the rig ({rig.K} blendshapes) as {fmt} "
                            f"to {outdir}...")
        source, target, pairs, V = st.source, st.target, st.correspondence.pairs, st.poses.vertices
        self.exporter.start(lambda: export_rig_iter(outdir, target, source, pairs, rig, settings, V, indices,
                                                    names, fmt, force=force, normals=normals, fps=fps, fit=fit,
                                                    markers=markers, correspondence=corr, manifest=manifest,
                                                    unmatched_weight=st.transfer_settings.unmatched_weight))
        return True

    def cancel_or_close(self) -> None:
        if self.exporter.busy:
            self.status.setText("cancelling...")
            self.exporter.cancel()
        else:
            self.reject()

    def _progress(self, p) -> None:
        if p.total:
            self.bar.setRange(0, p.total)
            self.bar.setValue(p.done)
        self.status.setText(export_words(p))

    def _finished(self, outputs) -> None:
        self.outcome = "done"
        self.outputs = [Path(p) for p in outputs]
        self.bar.setRange(0, 1)
        self.bar.setValue(1)
        self.status.setText(f"done: {len(self.outputs)} files written to {self.outputs[-1].parent}")
        self.status_message.emit(self.status.text())

    def _failed(self, failure) -> None:
        self.outcome = "failed"
        self.status.setText(f"failed: {failure.message}")
        self.failed.emit("Export", failure)

    def _cancelled(self) -> None:
        self.outcome = "cancelled"
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.status.setText("cancelled: nothing was written (the folder is as it was)")

    def _busy_changed(self, busy: bool) -> None:
        self.export_button.setEnabled(not busy)
        self.cancel_button.setText("Cancel" if busy else "Close")

    def wait(self, timeout_ms: int = 60000) -> None:
        """Spin the event loop until the export ends (tests, scripts)."""
        self.exporter.wait(timeout_ms)

    def closeEvent(self, event) -> None:  # noqa: N802
        self.exporter.shutdown()
        super().closeEvent(event)
