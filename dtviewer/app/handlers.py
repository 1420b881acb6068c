"""The handlers the actions table names, as a part of the main window (:class:`Handlers`).

Each handler is a few lines over the parts the window assembles: the Qt-free session functions
(:mod:`dtviewer.app.session`: loading, saving, recovery; they return a message and notes), the file
dialogs of :mod:`dtviewer.app.files`, the model's edits, the panels' and the scene's own methods,
the export dialog and the screenshot of :mod:`dtviewer.app.screenshot`.  :class:`Handlers` is mixed
into :class:`~dtviewer.app.main_window.MainWindow`, whose module keeps the assembly and the wiring;
scripts and tests call the handlers on the window (``window.load_source(path)``).
"""

from __future__ import annotations

from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import MESH_SUFFIXES

from . import actions, files, reading, session
from .state import StateError

#: what :meth:`Handlers.work_off_thread` returns for work the user cancelled
CANCELLED = object()


class ReadingBar(QtWidgets.QWidget):
    """The status bar's progress bar and Cancel button while a read that can be cancelled runs (a
    project being opened); hidden otherwise."""

    def __init__(self, job) -> None:
        super().__init__()
        self.job = job
        self.on_cancel = None               # what a click on Cancel does (default: cancel the job)
        lay = QtWidgets.QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.progress = QtWidgets.QProgressBar()
        self.progress.setMaximumWidth(120)
        self.progress.setTextVisible(False)
        self.cancel = QtWidgets.QPushButton("Cancel")
        self.cancel.clicked.connect(lambda: self.on_cancel() if self.on_cancel is not None else self.job.cancel())
        lay.addWidget(self.progress)
        lay.addWidget(self.cancel)
        self.hide()

    def start(self, what: str, cancels: str | None = None) -> None:
        self.progress.setRange(0, 0)              # busy until the first step says how many
        self.cancel.setToolTip(f"Stop {cancels}" if cancels else f"Stop {what}: nothing of it is loaded")
        self.show()

    def show_progress(self, p) -> None:
        if p.total:
            self.progress.setRange(0, p.total)
            self.progress.setValue(p.done)

    def stop(self) -> None:
        self.hide()


#: the order files of several kinds dropped together load in: each needs the ones before it
DROP_ORDER = ("mesh", "rig", "poses", "markers", "correspondence")


def dropped_kinds(paths: list[Path]) -> list[tuple[str, list[Path]]]:
    """Dropped ``paths`` grouped by kind (:func:`dtviewer.app.session.file_kind` of each), in the
    order they load (:data:`DROP_ORDER`); one group when they are of one kind (as before: several
    meshes are the source poses).  Several kinds are refused, naming the files, when the drop is
    ambiguous: a project with other files, several meshes, markers or correspondences among them.
    The first file's kind was taken for all of them: a mesh with its markers read the markers file
    as a pose, markers with a correspondence ignored the correspondence."""
    kinds = [(session.file_kind([p]), p) for p in paths]
    if len({k for k, _ in kinds}) == 1:
        return [(kinds[0][0], paths)]
    names = ", ".join(p.name for p in paths)
    if any(k == "project" for k, _ in kinds):
        raise session.SessionError(f"a project opens on its own: drop it without the other files ({names})")
    groups = {k: [p for kk, p in kinds if kk == k] for k in DROP_ORDER}
    several = [k for k, group in groups.items() if len(group) > 1 and k != "poses"]
    if several:
        what = {"mesh": "meshes", "markers": "marker files", "correspondence": "correspondences", "rig": "rigs"}
        raise session.SessionError(
            f"{', '.join(p.name for p in groups[several[0]])}: several {what[several[0]]} dropped with other kinds of "
            f"files ({names}); drop the meshes one at a time on their views (several meshes alone are the "
            "source poses), then the other files")
    return [(k, group) for k, group in groups.items() if group]


class Handlers:
    """Loading, saving, dialogs, editing, view and timeline commands, rendering, recovery."""

    # ---------------------------------------------------------------- loading
    def _run(self, fn, *args, remember=None, role=None):
        """A session function: its message and notes to the status bar; notes that need action
        also in a dialog: an out-of-date result ("Out of date"), a file not loaded (a
        :class:`~dtviewer.app.reading.Notice`, under its title)."""
        message, notes = fn(self.state, *args)
        if remember is not None:
            self.recent.add(remember, role)
            self._update_recent_menu()
        self.show_status(message, notes)
        urgent: dict[str, list[str]] = {}
        for note in notes:
            title = note.title if isinstance(note, reading.Notice) else "Out of date" if "out of date" in note else ""
            if title:
                urgent.setdefault(title, []).append(note)
        for title, texts in urgent.items():
            if self.interactive:
                QtWidgets.QMessageBox.information(self, title, "\n".join(texts))
            else:                           # no dialog (--screenshot): on stderr and above the views
                self.show_notice(title, texts)

    def load_source(self, path) -> None:
        self._load_reference("source", path)

    def load_target(self, path) -> None:
        self._load_reference("target", path)

    def _load_reference(self, side: str, path) -> None:
        """The mesh read on a worker (the window stays live meanwhile: 1 s at 700,000 triangles),
        then made the model's; a load of that side asked for meanwhile supersedes this one (nothing of
        it lands).  Each side is read on a worker of its own: the other side's mesh, the poses or a
        save's pose check asked for meanwhile dropped this read, without a word."""
        read = self.off_thread(f"reading {Path(path).name}", session.read_reference, path,
                               slot=f"_{side}_read")
        if read is None:
            return
        self._run(session.load_reference, side, path, read[0], remember=path, role=side)
        self.user_session = True

    def off_thread(self, what: str, fn, *args, slot: str = "_off_thread"):
        """``(fn(*args),)`` computed on a worker thread while this one keeps handling events; its
        exception raised here; None when another call superseded it (or the window closes).
        ``slot``: the worker (:meth:`work_off_thread`)."""
        from dtviewer.core.progress import Progress

        def work():
            yield Progress("read", 0, 1, what)
            return fn(*args)

        return self.work_off_thread(what, work, slot=slot)

    def work_off_thread(self, what: str, factory, cancellable: bool = False, cancels: str | None = None,
                        slot: str = "_off_thread"):
        """``(result,)`` of the generator ``factory()`` run on a worker thread (the viewer's
        :class:`~dtviewer.app.worker.LatestJob` policy) while this one keeps handling events, its
        progress said in the status bar; its exception raised here; None when another call
        superseded it (or another session was opened, or the window closes); :data:`CANCELLED`
        when the user cancelled it (``cancellable``: a progress bar and a Cancel button in the
        status bar meanwhile; ``cancels``: what its tooltip says Cancel stops, by default ``what``, of
        which nothing is loaded).  ``slot``: the worker, the attribute holding it; a call supersedes
        the earlier ones of its slot only (the source poses have their own: a mesh read meanwhile
        dropped them, or they the mesh, without a word)."""
        from .worker import LatestJob

        job = getattr(self, slot, None)
        if job is None:
            job = LatestJob("read", self, session=self.state)
            setattr(self, slot, job)
        got, mine = {}, [0]

        def ok(result):
            if job.generation == mine[0]:
                got["result"] = result

        def bad(failure):
            if job.generation == mine[0]:
                got["failure"] = failure

        def stopped():
            if job.generation == mine[0]:
                got["cancelled"] = True

        def step(p):
            if job.generation == mine[0]:
                self.statusBar().showMessage(p.message + " ...")
                if cancellable:
                    self._reading_bar(job).show_progress(p)

        def cancel_now():
            # at once, not at the worker's next step (a big file is one read): the read is dropped,
            # its thread ends by itself and nothing of it lands (the model was never touched)
            if job.generation == mine[0]:
                got["cancelled"] = True
                job.drop()

        for signal, slot in ((job.finished, ok), (job.failed, bad), (job.cancelled, stopped), (job.progress, step)):
            signal.connect(slot)
        self.statusBar().showMessage(what + " ...")
        gen = mine[0] = job.start(factory)
        bar = None
        if cancellable:
            bar = self._reading_bar(job)
            bar.on_cancel = cancel_now
            bar.start(what, cancels)
        elif slot == "_off_thread":
            self._reading_bar(job).stop()    # this read supersedes one that could be cancelled
        try:
            while job.busy and job.generation == gen:
                QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.WaitForMoreEvents, 50)
        finally:
            for signal, slot in ((job.finished, ok), (job.failed, bad), (job.cancelled, stopped),
                                 (job.progress, step)):
                signal.disconnect(slot)
            if bar is not None and (job.generation == gen or not job.busy):
                bar.stop()              # not when a newer read that can be cancelled holds it
        if "failure" in got:
            raise got["failure"].exc
        if "cancelled" in got:
            return CANCELLED
        return (got["result"],) if "result" in got else None

    def _reading_bar(self, job) -> "ReadingBar":
        """The status bar's progress bar and Cancel button of the reads that can be cancelled (made once)."""
        bar = getattr(self, "_read_bar", None)
        if bar is None:
            bar = self._read_bar = ReadingBar(job)
            self.statusBar().addPermanentWidget(bar)
        bar.job = job if job is not None else bar.job
        return bar

    def load_poses(self, specs) -> None:
        """The poses read, and their files hashed (what tells a change on disk later), on a worker
        (the window live meanwhile), then made the model's; poses read for a source or target that
        was replaced meanwhile are not loaded (the status says so)."""
        one = [specs] if isinstance(specs, (str, Path)) else list(specs)
        source, target, read = self.state.source, self.state.target, None
        if source is not None:
            what = f"reading the poses {Path(one[0]).name}" + (f" and {len(one) - 1} more" if len(one) > 1 else "")
            read = self.off_thread(what, session.read_source_poses, one, source, target, slot="_poses_read")
            if read is None:
                return                                      # superseded, or another session opened
            if self.state.source is not source or self.state.target is not target:
                self.show_status("the poses were not loaded: the source or the target was replaced while they "
                                 "were read; load them again")
                return
        # one folder, glob or .npz is the whole sequence: remembered (a list of files is not one file)
        self._run(session.load_poses, specs, None if read is None else read[0],
                  remember=one[0] if len(one) == 1 else None, role="poses")

    def load_markers(self, path) -> None:
        self._run(session.load_markers, path, remember=path, role="markers")

    def save_markers(self, path) -> None:
        self._run(session.save_markers, path)

    def _rig_loaded(self) -> None:
        if self.state.rig is not None:
            self.show_rig_dock()

    def show_rig_dock(self) -> None:
        """Show the Rig dock with room for its curves."""
        dock = self.docks["Rig"]
        if not dock.isVisible():
            dock.setVisible(True)
            if not self.tab_when_too_tall(dock, self.docks["Timeline"]):     # a short (HiDPI) screen: a tab
                self.resizeDocks([self.docks["Timeline"], dock], [70, max(280, self.height() * 2 // 5)],
                                 Qt.Orientation.Vertical)

    def load_rig(self, path) -> None:
        """The target's blendshape rig (.npz or folder): rig mode on the timeline."""
        self.rig_panel.load_rig(path)

    def build_rig(self, source_rig_path) -> bool:
        """Build the target's rig from a source rig (worker job, progress and Cancel in the Rig dock)."""
        self.show_rig_dock()
        return self.rig_panel.build_rig(source_rig_path)

    def load_rig_dialog(self) -> None:
        self.show_rig_dock()
        self.rig_panel.load_dialog()

    def _build_rig_again(self, source_rig_path) -> None:
        """The export dialog's Build again (its rig out of date): the Rig dock's build, errors reported."""
        try:
            self.build_rig(source_rig_path)
        except Exception as exc:  # noqa: BLE001 - reported by the window
            self.report("Build rig", exc)

    def build_rig_dialog(self) -> None:
        self.show_rig_dock()
        self.rig_panel.build_dialog()

    def load_correspondence(self, path) -> None:
        st = self.state
        source, target = st.source, st.target
        corr = None
        if source is not None and target is not None:      # read on a worker, the window live meanwhile
            # a worker of its own: a save's pose check chosen meanwhile dropped this read without a word
            got = self.off_thread(f"reading {Path(path).name}", session.read_correspondence, path, source, target,
                                  slot="_correspondence_read")
            if got is None:
                return                                     # superseded, or another session opened
            if st.source is source and st.target is target:
                corr = got[0]                              # else read again for the meshes loaded meanwhile
        self._run(session.load_correspondence, path, corr)

    def save_correspondence(self, path) -> None:
        """Save the correspondence with the pose check record ``dtviewer transfer`` trusts: when none
        is current (the panel checked with poses or the map), the markers-only check of exactly the
        saved inputs runs first on a worker (progress and Cancel in the status bar; the window live
        meanwhile); its Cancel cancels the save at once (nothing written, the status says so); stopped
        by other work or failed, the file is saved without it and the status says so."""
        check, failure = self._save_check("the correspondence")
        if check is CANCELLED:
            self.show_status(f"saving the correspondence was cancelled: nothing was written ({Path(path).name} "
                             "is as it was)")
            return False
        self._run(session.save_correspondence, path, check)
        if failure is not None:
            self.report("Pose check", failure)
        return True

    def _save_check(self, what: str, needed: bool = True):
        """``(check, failure)``: the pose check a correspondence saved now needs first
        (:func:`~dtviewer.app.session.save_check`; None when none is needed or not ``needed``), run
        on a worker with progress and Cancel, its record or why it has none filled in; ``failure``
        the exception of a check that failed (reported after the save, which goes on).  ``check`` is
        :data:`CANCELLED` when the user pressed Cancel: the save is cancelled, at once (the check's
        thread is dropped, as a cancelled read is, and ends by itself), before anything is written;
        also when another session was opened while it ran (nothing of that one is written there)."""
        check, failure = session.save_check(self.state) if needed else None, None
        if check is None:
            return None, None
        from dtviewer.core import check_record

        from .worker import sized_work

        def work(c=check):
            return sized_work(c.triangles, check_record.record_iter, c.source, c.target, c.markers, c.hashes)

        sid = self.state.session_id
        while True:
            try:
                got = self.work_off_thread(f"checking the reference poses for {what} saved", work, cancellable=True,
                                           cancels=f"the save: the pose check {what} needs first is stopped and "
                                           "nothing is written")
            except Exception as exc:  # noqa: BLE001 - the save goes on; reported after it
                got, failure = None, exc
            if got is CANCELLED or self.state.session_id != sid:
                # cancelled, or another session opened meanwhile (a project, the demo, File > New): the save
                # would write that session into the file chosen for the one shown at the click
                return CANCELLED, None
            if got is not None or failure is not None or getattr(self, "_shut", False) \
                    or not check.current(self.state):
                break
            # superseded by other work of the worker (another save's check, chosen meanwhile) for the same
            # inputs: run again, or this file was written without the record that one got
        if got is not None:
            check.record = got[0]
        else:
            check.why = "the pose check failed" if failure is not None else "the pose check was stopped by other work"
        return check, failure

    def open_project(self, path) -> None:
        """The project and its files read on a worker (seconds on big meshes; the window live
        meanwhile, its progress and a Cancel button in the status bar), then made the session:
        until then the window's session stays whole and current.  What the user edits meanwhile
        is not replaced without asking (:meth:`_open_over_edits`)."""
        if not self.maybe_save("opening another project"):
            return
        name = Path(path).name
        before, sid = session.session_edits(self.state), self.state.session_id
        from .project import MissingInput

        located: dict = {}              # {missing mesh: the file the user located for it}
        while True:
            try:
                read = self.work_off_thread(f"opening {name}", lambda: session.read_project_iter(path, located),
                                            cancellable=True)
                break
            except MissingInput as missing:
                chosen = self._locate_missing(missing)
                if chosen is None or missing.file in located:
                    raise
                located[missing.file] = chosen         # read again, that mesh from the file located
        if read is None:                               # superseded, or another session opened
            if self.state.session_id == sid and not getattr(self, "_shut", False):
                # by a save's pose check (the worker's other work): not silently
                self.show_status(f"{name} was not opened: a save's pose check started on the worker while "
                                 "its files were read; open it again")
            return
        if read is CANCELLED:
            self.show_status(f"opening {name} was cancelled: nothing of it was loaded, the window is as it was")
            return
        edited = session.session_edits_since(self.state, before)
        if edited and self.state.dirty and not self._open_over_edits(name, edited):
            return
        self._run(session.open_project, path, read[0], remember=path, role="project")
        self.user_session = True
        self.scene.restore_cameras(self.state.view.cameras)

    def _locate_missing(self, missing) -> str | None:
        """A project's source or target mesh is in none of its places (:class:`MissingInput`): the
        message, and whether to locate the file (a file dialog); the file chosen, or None (not
        asked without a user, not a mesh, declined)."""
        if not self.interactive or missing.key not in ("source", "target"):
            return None
        B = QtWidgets.QMessageBox.StandardButton
        if QtWidgets.QMessageBox.question(self, "Mesh not found", f"{missing}\n\nLocate the {missing.key} mesh "
                                          "now? The project then opens with it, and Save refers to it there.",
                                          B.Yes | B.No, B.Yes) != B.Yes:
            return None
        chosen = files.ask(self, missing.key, str(Path(missing.file).parent if Path(missing.file).parent.exists()
                                                  else self._dir(missing.key)), Path(missing.file).name)
        return str(chosen) if chosen else None

    def _open_over_edits(self, name: str, edited: str) -> bool:
        """The user edited ``edited`` while the project ``name`` was read: ask before the open
        replaces those edits (Save, Discard or Cancel, as closing asks); False: not opened, the
        edits kept, the status line says so."""
        B = QtWidgets.QMessageBox.StandardButton
        answer = QtWidgets.QMessageBox.question(
            self, "Unsaved changes", f"While {name} was being read, you edited {edited}. Opening it replaces "
            "the session, and those edits with it. Save them first?", B.Save | B.Discard | B.Cancel, B.Cancel)
        if answer == B.Save and self.guard("Save project", self.save_project_action):
            return True
        if answer == B.Discard:
            return True
        self.show_status(f"{name} was not opened (you edited {edited} while it was read): your edits are kept; "
                         "open it again to replace them")
        return False

    def save_project(self, path) -> bool:
        """Save the project; inputs changed on disk since they were read are asked about first
        (:meth:`changed_on_disk_ok`): Reload, Save anyway or Cancel. A correspondence it writes
        beside it gets the pose check record the command line trusts (:meth:`_save_check`, as
        Save correspondence; its Cancel cancels the save).  False: not saved (closing then does
        not go on as if it were)."""
        from .project import own_files, writes_correspondence

        if self.interactive and session.project_changed_on_disk(self.state, path):
            B = QtWidgets.QMessageBox.StandardButton
            if QtWidgets.QMessageBox.question(
                    self, "Project changed on disk",
                    f"{Path(path).name} changed on disk since this window opened or saved it (another window "
                    "or program saved it). Saving replaces that version with this window's session, and "
                    "what was saved there is lost. Save anyway?", B.Yes | B.No, B.No) != B.Yes:
                self.show_status(f"saving the project cancelled: nothing written ({path} changed on disk; "
                                 "open it in another window to compare, or Save project as another file)")
                return False
        told = self.changed_on_disk_ok(session.changed_on_disk(self.state, own_files(path)),
                                       "saving the project", "save")
        if told is None:
            return False
        check, failure = self._save_check("the project's correspondence", writes_correspondence(path, self.state))
        if check is CANCELLED:
            self.show_status(f"saving the project was cancelled: nothing was written ({Path(path).name} and its "
                             "files are as they were)")
            return False
        self.state.view.cameras = self.scene.cameras()
        self._run(session.save_project, path, told, check, remember=path, role="project")
        self.autosave.clear()
        if failure is not None:
            self.report("Pose check", failure)
        return True

    def changed_on_disk_ok(self, changed: dict, doing: str, verb: str) -> bool | None:
        """Before ``doing`` (a save, an export) with inputs ``changed`` on disk since they were read
        (:func:`session.changed_on_disk`): ask (:func:`files.ask_changed_on_disk`).  True: go on, the
        user was told; False: nothing changed on disk (or no dialog: --screenshot); None: not now
        (cancelled, or reloading them: :meth:`reload_changed`)."""
        if not changed or not self.interactive:
            return False
        answer = files.ask_changed_on_disk(self, changed, doing, verb)
        if answer == "reload":
            self.reload_changed(changed)
        elif answer == "cancel":
            files_ = "; ".join(session.changed_on_disk_text(r, f) for r, f in changed.items())
            self.show_status(f"{doing} cancelled: nothing written ({files_} changed on disk)")
        return True if answer == "anyway" else None

    def reload_changed(self, changed: dict) -> None:
        """Read the inputs ``changed`` on disk again, each as File > Load reads it (the meshes on a
        worker, the rig by its panel)."""
        stamps = session.input_stamps(self.state)
        for side in ("source", "target"):
            if side in changed:
                self._load_reference(side, stamps[side].name)
        rest = {k: v for k, v in changed.items() if k not in ("source", "target", "rig")}
        if rest:
            self._run(session.reload_changed, rest)
        if "rig" in changed and self.state.rig is not None:
            self.rig_panel.load_rig(stamps["rig"].name)

    def open_demo(self, name: str = "creature") -> None:
        if not self.maybe_save("opening the demo"):
            return
        self._run(session.open_demo, name)
        # its line ("27 preset markers. Press Solve ...") is about the inputs as opened: replaced by what
        # is true once they change (a correspondence set, the markers deleted)
        self._work_said = (self.statusBar().currentMessage(), "correspondence", self._work_key("correspondence"))
        self.user_session = False
        # a demo with a source rig (the face) opens in rig mode: once the correspondence is solved,
        # the target's rig is built from the source's blendshapes (Figure 7) and driven
        src = self.state.source.path if self.state.source is not None else None
        rig = Path(src).with_name("source-rig.npz") if src is not None else None
        self.rig_panel.demo_rig = rig if rig is not None and rig.exists() else None
        self.rig_panel.demo_source = self.state.source
        if self.rig_panel.demo_rig is not None:
            self.show_rig_dock()
            self.rig_panel.info.setText("rig mode: press Solve (Ctrl+R); the target's rig is then built from "
                                        f"the source's blendshapes ({self.rig_panel.demo_rig.name})")
            self._maybe_build_demo_rig()

    def _maybe_build_demo_rig(self) -> None:
        """The face demo's rig build (:meth:`RigPanel.build_demo_rig`), in the Rig dock once started."""
        if self.rig_panel.build_demo_rig():
            self.show_rig_dock()

    def load_any(self, paths, side: str | None = None) -> None:
        """Load dropped files by kind: project, markers, correspondence, rig, poses or meshes."""
        paths = [Path(p) for p in paths]
        if not paths:
            return
        groups = dropped_kinds(paths)
        if len(groups) > 1:                # a mesh with its markers, markers and a correspondence, ...
            for kind, group in groups:
                self.load_any(group, side)
            return
        if len(paths) > 1 and groups[0][0] == "mesh" and self.state.source is None:
            raise session.SessionError(
                f"{len(paths)} meshes were dropped together ({', '.join(p.name for p in paths[:3])}"
                f"{', ...' if len(paths) > 3 else ''}): several meshes are the source poses, and no source is "
                "loaded; drop the source reference on the left view and the target on the right view, one at "
                "a time, then the poses")
        kind, paths = files.drop_kind(self, self.state, paths, side)   # a folder: the target's rig or source poses
        if kind is None:
            return
        if kind == "project":
            self.open_project(paths[0])
        elif kind == "markers":
            self.load_markers(paths[0])
        elif kind == "correspondence":
            self.load_correspondence(paths[0])
        elif kind == "rig":
            self.load_rig(paths[0])
        elif kind == "poses":
            self.load_poses([str(p) for p in paths])
        else:
            if side is None:
                side = "source" if self.state.source is None or self.state.target is not None else "target"
            (self.load_source if side == "source" else self.load_target)(paths[0])

    def open_recent(self, path: str, role: str | None = None) -> None:
        """Open a recent file as what it was opened as (``role``, see :class:`~.autosave.RecentFiles`);
        an entry without one (an older version's) by its kind."""
        p = Path(path)
        if not p.exists():
            raise session.SessionError(f"{p}: the file no longer exists.")
        if role in ("source", "target"):
            (self.load_source if role == "source" else self.load_target)(p)
        elif role == "poses":
            self.load_poses([str(p)])
        elif role == "markers":
            self.load_markers(p)
        elif role == "project":
            self.open_project(p)
        elif p.suffix.lower() in MESH_SUFFIXES:
            self.load_any([p], "source" if self.state.source is None else "target")
        else:
            self.load_any([p])

    # ------------------------------------------------------- status of work
    _work_said = None     # (the line shown, its kind, the inputs it was true of) of the last work line

    def wire_work_status(self) -> None:
        """The status lines of background work (a solve that landed) are replaced as soon as the inputs they were about change (:meth:`show_work_status`)."""
        ev = self.state.events
        for signal in (ev.meshes, ev.markers, ev.pins, ev.transfer, ev.solve_settings, ev.correspondence,
                       ev.results, ev.rig, ev.new_session):
            signal.connect(lambda *_: self._replace_superseded_status())

    def _work_key(self, kind: str) -> tuple:
        st = self.state
        return (st.fingerprint("correspondence"), st.status("correspondence"),
                st.fingerprint(kind) if kind != "correspondence" else None)

    def show_work_status(self, kind: str, message: str) -> None:
        """A status line about work on the current inputs (``kind``: "correspondence" for the
        solve's, another result kind for work on its inputs): shown, and replaced by what is true
        then as soon as those inputs change (an edit, another session, the correspondence out of
        date), not left for its timeout."""
        self.show_status(message)
        self._work_said = (self.statusBar().currentMessage(), kind, self._work_key(kind))

    def _replace_superseded_status(self) -> None:
        said = self._work_said
        if said is None:
            return
        bar = self.statusBar()
        if bar.currentMessage() != said[0]:
            self._work_said = None          # another line replaced it (or it timed out)
            return
        if self._work_key(said[1]) == said[2]:
            return
        self._work_said = None
        line = self.state_line()
        if line:                        # true of the inputs now: replaced in its turn when they change
            self.show_work_status("correspondence", line)
        else:
            bar.clearMessage()

    def state_line(self) -> str:
        """The status line for the correspondence as it is now: what to do when it is out of date
        ("" when it is current or not made: nothing to replace a superseded line with)."""
        st = self.state
        if st.status("correspondence") == "stale":
            return f"the correspondence is out of date ({st.stale_reason()}): Solve again to transfer the poses"
        return ""

    # ---------------------------------------------------------------- dialogs
    def _dir(self, kind: str = "") -> str:
        """Where a file dialog of ``kind`` starts: the project's folder; else, to open a file, the
        folder of the meshes loaded; else the last folder used; else the working folder."""
        return str(files.start_folder(self.state, kind, self.recent.list()))

    def open_dialog(self, kind: str):
        """Ask for a file of ``kind`` (see :data:`dtviewer.app.files.KINDS`) and open or save it; a
        save dialog proposes a name made from the meshes (``pony-camel.dtvproj``)."""
        chosen = files.ask(self, kind, self._dir(kind), files.default_name(self.state, kind))
        if not chosen:
            return False
        handler = {"source": self.load_source, "target": self.load_target, "poses": self.load_poses,
                   "pose_folder": self.load_poses, "markers": self.load_markers,
                   "save_markers": self.save_markers, "correspondence": self.load_correspondence,
                   "save_correspondence": self.save_correspondence, "project": self.open_project,
                   "save_project": self.save_project, "screenshot": self.save_screenshot}[kind]
        return handler(chosen) is not False         # a save cancelled (nothing written) is False

    def open_project_dialog(self) -> None:
        self.open_dialog("project")

    def save_project_action(self) -> bool:
        if self.state.project_path is None:
            return self.save_project_dialog()
        # a project opened under a name without .dtvproj (File > Recent and a drop refuse it) is saved
        # under the name with it, as Save As names it, an existing file of that name replaced only if asked
        path = files.saved_name("save_project", str(self.state.project_path))
        if path != str(self.state.project_path) and Path(path).exists() and not files.replace_ok(self, path):
            return False
        return self.save_project(Path(path))

    def save_project_dialog(self) -> bool:
        return bool(self.open_dialog("save_project"))

    def _update_recent_menu(self) -> None:
        self.recent_menu.clear()
        items = self.recent.entries()
        for p, role in items:
            self.recent_menu.addAction(f"{p} ({role})" if role else p,
                                       lambda p=p, r=role: self.guard("Open", self.open_recent, p, r))
        self.recent_menu.setEnabled(bool(items))

    def show_guide(self) -> QtWidgets.QDialog:
        """The quick guide (F1): the workflow in paragraphs that wrap, and every key (non-modal)."""
        dialog = getattr(self, "_guide", None)
        if dialog is None:
            dialog = QtWidgets.QDialog(self)
            dialog.setWindowTitle("Quick guide")
            text = QtWidgets.QTextBrowser(dialog)
            text.setHtml(actions.guide_html())
            text.setOpenExternalLinks(False)
            close = QtWidgets.QPushButton("Close")
            close.clicked.connect(dialog.close)
            layout = QtWidgets.QVBoxLayout(dialog)
            layout.addWidget(text)
            layout.addWidget(close, 0, Qt.AlignmentFlag.AlignRight)
            avail = (self.screen() or QtGui.QGuiApplication.primaryScreen()).availableGeometry()
            dialog.resize(min(720, avail.width() - 40), min(640, avail.height() - 60))
            self._guide = dialog
        dialog.show()
        dialog.raise_()
        return dialog

    def show_about(self) -> None:
        from dtviewer import __version__

        QtWidgets.QMessageBox.about(self, "About dtviewer",
                                    f"dtviewer {__version__}\nDeformation transfer for triangle meshes "
                                    "(Sumner & Popovic, SIGGRAPH 2004).")

    def export_dialog(self):
        """Open the export dialog (non-modal); returns it.  While an export runs its dialog is
        shown again (its folder is locked until it ends, and only it can cancel it)."""
        from .export_dialog import ExportDialog

        running = getattr(self, "_export_dialog", None)
        if running is not None and running.exporter.busy:
            running.show()
            running.raise_()
            running.activateWindow()
            return running
        dialog = ExportDialog(self.state, self.playback, self.timeline.fps.value(), self)
        dialog.failed.connect(self.report)
        dialog.status_message.connect(self.show_status)
        dialog.build_rig_again.connect(self._build_rig_again)
        dialog.ask_changed_on_disk = lambda changed: self.changed_on_disk_ok(changed, "exporting", "export")
        dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose, False)
        self._export_dialog = dialog
        dialog.show()
        return dialog

    # ------------------------------------------------------------ handlers
    def solve(self) -> bool:
        return self.corr_panel.solve()

    def cancel_solve(self) -> None:
        self.corr_panel.cancel()

    def undo(self) -> None:
        text = self.state.undo()
        self.statusBar().showMessage(f"undo {text}" if text else "nothing to undo", 4000)

    def redo(self) -> None:
        text = self.state.redo()
        self.statusBar().showMessage(f"redo {text}" if text else "nothing to redo", 4000)

    def cancel_pick(self) -> None:
        """Esc: abandon a marker drag, else a pending pick or re-pick, else the selection."""
        if any(view.cancel_drag() for view in self.views.values()):
            self.statusBar().showMessage("drag cancelled: the marker stays where it was", 4000)
            return
        if self.state.pending is not None or self.state.repick is not None:
            self.state.cancel_pick()
            self.statusBar().showMessage("pick cancelled", 4000)
        elif self.state.selected is not None:
            self.state.select(None)

    def rename_selected(self) -> None:
        """F2: edit the selected marker's name in the table."""
        if self.state.selected is None:
            raise StateError("select a marker to rename (click it in a view or in the table)")
        self.docks["Markers"].show()
        self.docks["Markers"].raise_()
        self.markers_panel.edit_name(self.state.selected)

    def rename_at(self, side: str, vertex: int) -> None:
        """A double click on a marker in a view: select it and edit its name."""
        owner = self.state.owner(side, vertex)
        if owner is not None:
            self.state.select(owner.id)
            self.rename_selected()

    def cycle_labels(self) -> None:
        """Shift+M: the next label mode (automatic, all, selected and hovered, none)."""
        from .state import LABEL_MODES

        modes = list(LABEL_MODES)
        mode = modes[(modes.index(self.state.view.label_mode) + 1) % len(modes)]
        self.state.set_view(label_mode=mode)
        self.statusBar().showMessage("labels: " + actions.BY_ID[f"labels_{mode}"].label.replace("&", ""), 4000)

    def view_preset(self, name: str) -> None:
        self.scene.view_preset(name)

    def frame_all(self) -> None:
        self.scene.frame_all()

    def frame_selected(self) -> None:
        self.scene.frame_selected()

    def center_on_region(self, region: dict) -> None:
        """Centre both cameras on a region of the fit (the correspondence panel's buttons)."""
        self.left.center_on_point(region["source_center"])
        if not self.state.view.link_cameras:
            self.right.center_on_point(region["target_center"])
        self.show_status(f"centred on {region['name']}")

    def _fit_markers_dock(self) -> None:
        """Widen the markers dock (within the window) so that the names fit their column."""
        dock = self.docks.get("Markers")
        if dock is None or not dock.isVisible() or dock.isFloating():
            return
        want = self.markers_panel.wanted_width()
        have = dock.width()
        room = max(0, self.width() // 3)
        if want > have and have < room:
            self.resizeDocks([dock], [min(want, room)], Qt.Orientation.Horizontal)

    def delete_selected(self) -> None:
        ids = self.markers_panel.selected_ids() or ([self.state.selected] if self.state.selected is not None
                                                    else [])
        if ids:
            n = self.state.delete_markers(ids)
            self.statusBar().showMessage(f"deleted {n} marker(s)", 4000)

    def mirror_selected(self) -> None:
        added, notes = self.state.mirror_markers(self.markers_panel.selected_ids() or None)
        self.show_status(f"mirrored: {len(added)} marker(s) added",
                         notes[:3] + ([f"... {len(notes) - 3} more"] if len(notes) > 3 else []))
        self.markers_panel.warn(notes)          # a skipped mirror is said where the user looks

    def repick(self, side: str) -> None:
        if self.state.selected is None:
            raise StateError("select a marker in the table first")
        self.state.start_repick(self.state.selected, side)
        self.statusBar().showMessage(f"click the {side} mesh to move marker {self.state.selected}")

    def reset_cameras(self) -> None:
        self.scene.link.reset()

    def center_selected(self) -> None:
        self.scene.center_selected()

    def set_pose(self, index: int) -> None:
        """Show source pose ``index`` (0-based; -1 the reference)."""
        self.state.set_pose_index(index)

    def step_pose(self, delta: int) -> None:
        n = len(self.state.poses) if self.state.poses is not None else 0
        if n == 0:
            raise StateError("no source poses loaded (File > Load source poses)")
        self.state.set_pose_index((self.state.view.pose_index + 1 + delta) % (n + 1) - 1)

    def timeline_play(self) -> None:
        self.timeline.toggle_play()

    def timeline_step(self, delta: int) -> None:
        self.timeline.step(delta)

    def timeline_go(self, index: int) -> None:
        self.timeline.go(index)

    # convenience setters (scripts, benchmarks): the model's view settings
    def set_color_mode(self, mode: str) -> None:
        self.state.set_view(color_mode=mode)

    def set_show_labels(self, on: bool) -> None:
        """Labels on (the automatic mode) or off (scripts, benchmarks)."""
        self.state.set_view(label_mode="auto" if on else "none")

    def set_show_markers(self, on: bool) -> None:
        self.state.set_view(show_markers=on)

    def on_vertex_clicked(self, side: str, vertex: int) -> None:
        if side == "target" and self.pins_panel.wants_click(self.right.click_modifiers):
            msg = self.guard("Pin", self.pins_panel.toggle, vertex)
        else:
            msg = self.guard("Pick", self.state.pick, side, vertex)
            if self.state.selected is not None and self.state.owner(side, vertex) is not None:
                self.markers_panel.select_only()     # the marker clicked is the selection, in the table too
        if msg:
            self.statusBar().showMessage(msg, 8000)

    def on_hover(self, side: str, vertex: int) -> None:
        self.scene.hover(side, vertex)
        if vertex < 0:
            self.hover_label.setText("")
            return
        owner = self.state.owner(side, vertex)
        extra = f"  marker {owner.id}{' ' + owner.name if owner.name else ''} (click selects, drag moves)" \
            if owner else ""
        mesh = self.state.mesh(side)
        self.hover_label.setText(f"{side} {mesh.name if mesh else ''}: vertex {vertex}{extra}")

    def on_drag(self, side: str, vertex: int, to: int) -> None:
        """A marker end is being dragged: show where it would land."""
        owner = self.state.owner(side, vertex)
        if owner is None:
            return
        if self.state.selected != owner.id:
            self.state.select(owner.id)
        self.scene.drag(side, vertex, to)
        taken = self.state.owner(side, to) if to >= 0 else None
        if to < 0:
            text = f"moving marker {owner.id}'s {side} end: over no vertex (release to leave it)"
        elif taken is not None and taken.id != owner.id:
            text = f"{side} vertex {to} already carries marker {taken.id}: it cannot go there"
        else:
            text = f"moving marker {owner.id}'s {side} end to vertex {to} (release to drop, Esc cancels)"
        self.statusBar().showMessage(text, 8000)

    def on_drop(self, side: str, vertex: int, to: int) -> None:
        """The drag ended: move the end (one undo step), or leave it when dropped on nothing."""
        self.scene.drag(side, -1, -1)
        owner = self.state.owner(side, vertex)
        if owner is None or to < 0 or to == vertex:
            return
        self.guard("Move marker", self.state.move_marker, owner.id, side, to)   # refused: a status line
        if self.state.marker(owner.id).vertex(side) == to:
            self.statusBar().showMessage(f"moved marker {owner.id}'s {side} end to vertex {to} "
                                         "(Ctrl+Z undoes)", 8000)

    # ------------------------------------------------------------ rendering
    def refresh_markers(self) -> None:
        self.scene.refresh_markers()

    def refresh_markers_now(self) -> None:
        self.scene.refresh_markers_now()

    def apply_colors(self) -> None:
        self.scene.apply_colors()

    def render_all(self) -> None:
        self.rig_panel.flush()           # rig mode: the rig built and every frame's weights solved
        self.playback.flush()            # the shown pose's transfer, when it is being solved
        QtWidgets.QApplication.processEvents()
        self.scene.refresh_markers_now()
        for view in self.views.values():
            view.show_full()             # a big mesh's full mesh, not its interaction proxy
            view.canvas.draw()

    def save_screenshot(self, path) -> Path:
        from .screenshot import save_screenshot

        path = save_screenshot(self, path)
        self.show_status(f"screenshot saved to {path}")
        return path

    # ----------------------------------------------------------- recovery
    def offer_recovery(self, wait: bool = True, record: dict | None = None) -> bool | None:
        """If an autosave exists, say exactly what can be restored and ask; True when restored.

        What can be restored is worked out on a worker (:func:`session.recovery_plan_iter` reads
        and hashes the autosaved session's files and the loaded meshes: seconds on million-triangle
        meshes, which froze the window at start-up); the question is asked on the GUI thread once it
        is there, for the meshes loaded then (loaded meanwhile: worked out again); on Yes the
        autosaved poses are read on a worker as well (:func:`session.recovery_poses_iter`), the
        session restored once they are there.  ``wait``: spin the event loop until it is answered
        and restored (or not) and return whether it restored; False (the start-up)
        returns None at once, the question following.  ``record``: the autosave to offer (worked
        out again for other meshes: the one first read, not this session's own autosave, which
        the work done meanwhile has written)."""
        from .worker import LatestJob

        record = record or self.autosave.read()
        if not record:
            return False
        job = getattr(self, "_recovery", None)
        if job is None:
            job = self._recovery = LatestJob("recovery", self)
            job.finished.connect(self._recovery_planned)
            job.failed.connect(lambda f: self.report("Recover", f))
        self._recovery_for = (self.state.source, self.state.target, self.user_session)
        self._recovery_record = record
        self._recovered = None
        source, target, user = self._recovery_for
        job.start(lambda: session.recovery_plan_iter(record, source, target, user))
        if not wait:
            return None
        while job.busy or self._restoring_job().busy:   # asked inside (when the plan is delivered), then
            job.wait()                                   # the poses read on Yes
            self._restoring_job().wait()
        return bool(self._recovered)

    def _restoring_job(self):
        """The worker reading the autosaved poses once the user has answered Yes (made once)."""
        from .worker import LatestJob

        job = getattr(self, "_recovery_poses", None)
        if job is None:
            job = self._recovery_poses = LatestJob("recovery-poses", self, session=self.state)
            job.progress.connect(lambda p: self.statusBar().showMessage(p.message + " ..."))  # until it is read
            job.finished.connect(self._recovery_read)
            job.failed.connect(self._recovery_unread)
            job.cancelled.connect(self._recovery_stopped)
        return job

    def cancel_recovery(self) -> None:
        """The window closes: the plan being worked out is dropped (no question after it)."""
        for job in (getattr(self, "_recovery", None), getattr(self, "_recovery_poses", None)):
            if job is not None:
                job.shutdown(10000)

    def _recovery_planned(self, plan) -> None:
        source, target, user = self._recovery_for
        if self.state.source is not source or self.state.target is not target or self.user_session != user:
            self.offer_recovery(wait=False, record=self._recovery_record)  # other meshes loaded meanwhile: for them
            return
        self._recovered = self._ask_recovery(plan)

    def _ask_recovery(self, plan) -> bool | None:
        """Say what ``plan`` can restore and ask (GUI thread); True when restored, None when it is
        being restored (the autosaved poses read on a worker: the window stays usable meanwhile)."""
        if plan is None:
            return False
        B = QtWidgets.QMessageBox.StandardButton
        if plan.missing:               # kept for later (the files may come back) or discarded
            held = self.autosave.hold(plan.record)
            answer = QtWidgets.QMessageBox.question(
                self, "Recover unsaved work", plan.text + f"\n\nKeep the autosave for later? Yes keeps it in "
                f"{held}: it is offered again at the next start (e.g. once the files are back). No discards it.",
                B.Yes | B.No, B.Yes)
            if answer == B.No:
                self.autosave.discard(plan.record)
                self.show_status(f"the autosave was discarded ({held.name})")
            return False
        answer = QtWidgets.QMessageBox.question(self, "Recover unsaved work", plan.text, B.Yes | B.No)
        if answer != B.Yes:
            self.autosave.discard(plan.record)
            return False
        if plan.poses_unread:          # many frames of a big mesh: seconds, read on a worker
            self._restoring = (plan, self.state.source, self.state.target, self.state.poses,
                               session.recovery_edits(self.state))
            self._restoring_job().start(lambda: session.recovery_poses_iter(plan))
            return None
        return self._restore(plan)

    def _restore(self, plan, poses_unread: str | None = None) -> bool:
        ok = bool(self.guard("Recover", lambda: self._run(session.apply_recovery, plan, poses_unread) or True))
        if ok:
            self.user_session = True
            self.autosave.adopt(plan.record, self.state)
        return ok                     # not restored: the autosave is kept for the next start

    def _inputs_kept(self) -> bool:
        """The meshes and poses are the ones the user said Yes over (not replaced while the poses were read)."""
        source, target, poses = self._restoring[1:4]
        st = self.state
        return st.source is source and st.target is target and st.poses is poses

    def _over_edits(self) -> bool:
        """Whether the restore goes on once the poses are read: nothing was edited meanwhile (markers,
        pins, transfer settings, the rig), or the user says to replace those edits; on No it stops,
        the edits and the autosave kept.  The restore replaced them without a word (Undo only brought
        them back)."""
        edited = session.edits_since(self.state, self._restoring[4])
        if not edited:
            return True
        B = QtWidgets.QMessageBox.StandardButton
        answer = QtWidgets.QMessageBox.question(self, "Recover unsaved work", session.over_edits_question(edited),
                                                B.Yes | B.No, B.No)
        if answer == B.Yes:
            return True
        self._recovery_stopped(f"you edited {edited} while the autosaved poses were read")
        return False

    def _recovery_read(self, plan) -> None:
        if not self._inputs_kept():
            self._recovery_stopped("other meshes or poses were loaded while the autosaved poses were read")
            return
        if not self._over_edits():
            return
        self._recovered = self._restore(plan)

    def _recovery_unread(self, failure) -> None:
        """The autosaved poses cannot be read: the rest is restored (markers, pins, meshes, view) and
        the failure reported, saying what was not restored."""
        plan = self._restoring[0]
        if not self._inputs_kept():
            self._recovery_stopped("other meshes or poses were loaded while the autosaved poses were read")
            return
        if not self._over_edits():
            return
        self._recovered = self._restore(plan, poses_unread=failure.message)
        if self._recovered and not failure.user:
            self.report("Recover", failure)        # an internal error: its dialog (the status line says the rest)
        elif self._recovered:
            self.report("Recover", session.SessionError(
                f"the autosaved poses ({', '.join(plan.record['poses'])}) could not be read: {failure.message}. "
                "The session was restored without them (meshes, markers, pins, view settings); load the "
                "poses again with File > Load source poses."))

    def _recovery_stopped(self, why: str = "another session was opened") -> None:
        """The restore was stopped before the poses were read: nothing restored, the autosave kept."""
        self._recovered = False
        self.show_status(f"the autosaved session was not restored ({why}); it is kept and offered "
                         "again at the next start")

    def running_work(self) -> list[str]:
        """The work that closing the window (or replacing the session) would stop, and lose."""
        export = getattr(self, "_export_dialog", None)
        return [what for what, busy in (("the correspondence solve", self.corr_panel.solver.busy),
                                        ("the rig build", self.rig_panel.building),
                                        ("the export", export is not None and export.exporter.busy)) if busy]

    def maybe_save(self, why: str = "closing") -> bool:
        """Ask before ``why`` stops running work (a solve, a rig build, an export), then to save
        unsaved changes (a value typed in a box, committed first, among them); False when the user cancels."""
        actions.commit_pending_edits(self)
        if not self.ask_on_close:
            return True
        B = QtWidgets.QMessageBox.StandardButton
        running = self.running_work()
        if running:
            what = " and ".join(running)
            it = "it" if len(running) == 1 else "them"
            answer = QtWidgets.QMessageBox.question(
                self, "Work in progress", f"{what[0].upper()}{what[1:]} {'is' if len(running) == 1 else 'are'} still "
                f"running. {why.capitalize()} now stops {it}, and nothing of {it} is kept. {why.capitalize()} anyway?",
                B.Yes | B.No, B.No)
            if answer != B.Yes:
                return False
        if not self.state.dirty:
            return True
        answer = QtWidgets.QMessageBox.question(self, "Unsaved changes",
                                                f"The project has unsaved changes. Save them before {why}?",
                                                B.Save | B.Discard | B.Cancel)
        if answer == B.Cancel:
            return False
        if answer == B.Save:
            return bool(self.guard("Save project", self.save_project_action))
        return True
