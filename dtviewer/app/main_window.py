"""The main window: the assembly of the viewer's parts.

Source and target :class:`~dtviewer.app.views.MeshView` side by side, drawn from the document
model (:class:`~dtviewer.app.state.AppState`) by the :class:`~dtviewer.app.scene.Scene`; the
docks (markers, pins, correspondence, neutral pose, timeline) are panels that talk to the model and
emit signals, wired here; the actions, menus, toolbar and F1 guide come from the table in
:mod:`dtviewer.app.actions`; loading and recovery are the Qt-free functions of
:mod:`dtviewer.app.session`; errors take the one path of :mod:`dtviewer.app.errors`.  This module
holds the assembly and the wiring, the window's answers to model events (title, pose menu, which
actions are enabled), drag and drop and closing; the handlers the actions name are
:class:`~dtviewer.app.handlers.Handlers`, the docks and the window's size
:mod:`dtviewer.app.layout`.
"""

from __future__ import annotations

from pathlib import Path

from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from . import actions
from .autosave import Autosave, RecentFiles
from .correspondence_panel import CorrespondencePanel
from .errors import ErrorReporter
from .handlers import Handlers
from .layout import AREAS, DEFAULT_SIZE, DOCKS, FitsTheScreen, NoticeBar, central_area, scrolled
from .markers_panel import MarkersPanel
from .neutral_panel import NeutralPanel
from .pins import PinsPanel
from .rig_panel import RigPanel
from .scene import Scene
from .state import AppState
from .timeline import PlaybackController, TimelinePanel
from .views import MeshView
from .worker import Job

AUTOSAVE_MS = 400

#: the status line's ending for a shown pose whose transfer is drawn (its full frame) ...
TRANSFERRED = " (transferred onto the target)"
#: ... and for one whose full frame is being solved while its approximation is drawn (a big target)
PREVIEWED = (" (preview: an approximation drawn on the target's interaction proxy while its transfer "
             "is solved)")
#: ... for one whose transfer failed: what the target view shows instead
UNSOLVED = " could not be transferred ({failure}): the target view shows {shows}, not this pose"
#: ... and for one whose transfer is not drawn yet (being solved, or factorized after an edit)
SOLVING = " (being transferred: the target view shows {shows} until it is drawn)"


class MainWindow(Handlers, FitsTheScreen, QtWidgets.QMainWindow):
    """The viewer window. ``state_dir`` overrides where autosave/recent files live; ``canvas``
    picks how the views draw (``image`` or ``gl``, see :mod:`dtviewer.app.canvas`);
    ``persistent=False`` (``--screenshot``) reads and writes neither the autosave nor the recent
    files."""

    def __init__(self, state: AppState | None = None, state_dir=None, canvas: str | None = None,
                 persistent: bool = True) -> None:
        super().__init__()
        self.state = st = state or AppState()
        self.autosave = Autosave(state_dir, enabled=persistent)
        self.recent = RecentFiles(state_dir, enabled=persistent)
        self.reporter = ErrorReporter(self)
        self.reporter.status = lambda msg: self.statusBar().showMessage(msg, 8000)
        self.ask_on_close = True
        self.user_session = False       # meshes the user asked for are loaded (recovery asks first)
        self.setWindowTitle("dtviewer")
        self.setAcceptDrops(True)
        self.setDockOptions(QtWidgets.QMainWindow.DockOption.AnimatedDocks
                            | QtWidgets.QMainWindow.DockOption.AllowTabbedDocks)
        self._fit_to_screen(*DEFAULT_SIZE)

        # views and what they show
        self.left = MeshView("source", canvas=canvas)
        self.right = MeshView("target", canvas=canvas)
        self.views = {"source": self.left, "target": self.right}
        self.splitter = QtWidgets.QSplitter(Qt.Orientation.Horizontal)
        self.splitter.addWidget(self.left)
        self.splitter.addWidget(self.right)
        self.splitter.setSizes([1, 1])
        self.splitter.setChildrenCollapsible(False)
        self.notice = NoticeBar()         # above the views: a dialog's notes when there is none
        self.setCentralWidget(central_area(self.notice, self.splitter))
        self.playback = PlaybackController(st, self.right, self)
        self.scene = Scene(st, self.left, self.right, self.playback, self)

        # panels
        self.markers_panel = MarkersPanel(st)
        self.pins_panel = PinsPanel(st)
        self.corr_panel = CorrespondencePanel(st)
        self.neutral_panel = NeutralPanel(st)
        self.timeline = TimelinePanel(st, self.playback)
        self.rig_panel = RigPanel(st, self.playback, self.right)
        panels = {"Markers": self.markers_panel, "Pins": self.pins_panel, "Correspondence": self.corr_panel,
                  "Neutral pose": self.neutral_panel, "Timeline": self.timeline, "Rig": self.rig_panel}

        # actions, menus, toolbar (from the table)
        self.act = actions.build(self, self, st, self.guard)
        self.menus = actions.build_menus(self.menuBar(), self.act)
        self.recent_menu, self.demo_menu, self.panels_menu = (self.menus[k] for k in ("@recent", "@demo", "@panels"))
        self.mode_actions = {a.value: self.act[a.id] for a in actions.ACTIONS if a.field == "color_mode"}
        self._build_toolbar()
        self._build_demo_menu()

        self.docks: dict[str, QtWidgets.QDockWidget] = {}
        for title, area, _ in DOCKS:
            self.add_dock(panels[title] if title == "Timeline" else scrolled(panels[title]), title,
                          AREAS[area])
        self.panels_menu.addSeparator()      # back to the layout the window's width calls for
        self.panels_menu.addAction("&Arrange panels for the window", self.arrange_docks)
        # the Rig dock under the timeline (its curves want the width), shown once a rig is loaded
        self.splitDockWidget(self.docks["Timeline"], self.docks["Rig"], Qt.Orientation.Vertical)
        self.docks["Rig"].setVisible(False)
        self.hover_label = QtWidgets.QLabel("")
        self.statusBar().addPermanentWidget(self.hover_label)
        self._wire(panels)
        self._autosave_timer = QtCore.QTimer(self)
        self._autosave_timer.setSingleShot(True)
        self._autosave_timer.timeout.connect(lambda: self.autosave.write(self.state))
        self._tabified = False           # see showEvent
        self._asked_size = None
        self._update_title()
        self._update_recent_menu()
        self._results_changed()
        self.statusBar().showMessage("Load a source and a target (File menu or drag and drop), "
                                     "or open the demo (File > Open demo).")

    # ------------------------------------------------------------------ wiring
    def _wire(self, panels: dict) -> None:
        st, ev, scene = self.state, self.state.events, self.scene
        for side, view in self.views.items():
            view.vertex_clicked.connect(lambda v, s=side: self.on_vertex_clicked(s, v))
            view.vertex_double_clicked.connect(lambda v, s=side: self.guard("Rename", self.rename_at, s, v))
            view.hovered.connect(lambda v, s=side: self.on_hover(s, v))
            view.drag_moved.connect(lambda v, to, s=side: self.on_drag(s, v, to))
            view.drag_finished.connect(lambda v, to, s=side: self.on_drop(s, v, to))
        for panel in panels.values():
            panel.failed.connect(self.report)
        for panel in (self.corr_panel, self.neutral_panel, self.rig_panel):
            panel.status.connect(self.show_status)
        ev.rig.connect(self.timeline.inputs_changed)
        ev.rig.connect(self._rig_loaded)
        ev.correspondence.connect(self._maybe_build_demo_rig)
        self.markers_panel.deleteRequested.connect(lambda: self.guard("Delete", self.delete_selected))
        self.markers_panel.mirrorRequested.connect(lambda: self.guard("Mirror", self.mirror_selected))
        self.markers_panel.repickRequested.connect(lambda side: self.guard("Re-pick", self.repick, side))
        self.corr_panel.preview.connect(scene.draw_preview)
        self.neutral_panel.regionSelected.connect(scene.highlight)
        # "Use pose k as source reference" says what it did in the status bar: no box to click away
        self.neutral_panel.informed.connect(lambda t, m: self.show_status(m))
        self.markers_panel.centerRequested.connect(lambda: self.guard("Centre", self.scene.center_selected))
        self.markers_panel.renameRequested.connect(lambda: self.guard("Rename", self.rename_selected))
        self.corr_panel.centerRequested.connect(self.center_on_region)
        self.corr_panel.regionSelected.connect(scene.highlight)
        ev.markers.connect(self._fit_markers_dock)
        self.timeline.busyChanged.connect(scene.suppress_labels)
        self.timeline.solveRequested.connect(lambda: self.guard("Solve", self.solve))
        # the timeline's Build rig again (the rig out of date) is the Rig dock's Build again
        self.timeline.buildRigRequested.connect(
            lambda: self.guard("Build rig", self.build_rig, (self.state.rig_origin or {})["built_from"]))
        self.rig_panel.builder.busyChanged.connect(self.timeline.set_rig_building)
        self.playback.failed.connect(lambda f: self.report("Transfer", f))
        # the solve's line about its result goes when the inputs change
        self.corr_panel.landed.connect(lambda m: self.show_work_status("correspondence", m))
        self.wire_work_status()
        # the target view drew the shown pose's preview or full frame, took the preview off, failed
        for signal in (self.playback.previewDrawn, self.playback.frameDrawn, self.playback.previewEnded,
                       self.playback.frameFailed):
            signal.connect(lambda *_: self._say_pose())
        scene.status.connect(self.show_status)
        scene.failed.connect(self.report)
        for signal in (ev.meshes, ev.correspondence, ev.pins, ev.transfer):
            signal.connect(self.timeline.inputs_changed)
        for signal in (ev.meshes, ev.correspondence, ev.markers, ev.pins, ev.transfer, ev.results):
            signal.connect(lambda *_: self._say_pose())     # after the timeline's reset
        for signal in (ev.meshes, ev.markers, ev.pins, ev.transfer, ev.solve_settings, ev.rig):
            signal.connect(self._edited)
        ev.markers.connect(self._update_undo_texts)
        ev.transfer.connect(self._update_undo_texts)
        ev.solve_settings.connect(self._update_undo_texts)
        ev.meshes.connect(self._meshes_changed)
        ev.pose.connect(self._pose_changed)
        ev.results.connect(self._results_changed)
        ev.dirty.connect(self._update_title)
        ev.new_session.connect(self.notice.clear_notes)
        self.timeline.meshes_changed()

    def add_dock(self, widget: QtWidgets.QWidget, title: str,
                 area=Qt.DockWidgetArea.RightDockWidgetArea, name: str | None = None) -> QtWidgets.QDockWidget:
        """Add ``widget`` as a dockable panel (toggle in View > Panels); returns the dock."""
        dock = QtWidgets.QDockWidget(title, self)
        dock.setObjectName(name or f"dock-{title.lower().replace(' ', '-')}")
        dock.setWidget(widget)
        self.addDockWidget(area, dock)
        self.panels_menu.addAction(dock.toggleViewAction())
        self.docks[title] = dock
        return dock

    def _build_toolbar(self) -> None:
        bar = QtWidgets.QToolBar("Poses", self)
        bar.setObjectName("toolbar-poses")
        bar.addWidget(QtWidgets.QLabel(" Pose: "))
        self.pose_combo = QtWidgets.QComboBox()
        self.pose_combo.setMinimumContentsLength(14)
        self.pose_combo.setSizeAdjustPolicy(QtWidgets.QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
        self.pose_combo.currentIndexChanged.connect(lambda i: self.guard("Pose", self.set_pose, i - 1))
        bar.addAction(self.act["prev_pose"])
        bar.addWidget(self.pose_combo)
        bar.addAction(self.act["next_pose"])
        bar.addSeparator()
        for key in actions.toolbar_actions():
            bar.addAction(self.act[key])
        self.addToolBar(Qt.ToolBarArea.TopToolBarArea, bar)
        self.pose_bar = bar

    def _build_demo_menu(self) -> None:
        try:
            from dtviewer.demos import list_demos

            names = list_demos()
        except Exception:  # noqa: BLE001 - demos are optional
            names = []
        for name in names:
            self.demo_menu.addAction(name, lambda n=name: self.guard("Demo", self.open_demo, n))

    @property
    def pins(self):
        """The model's pins (``state.pins``)."""
        return self.state.pins

    # ------------------------------------------------------------ errors, status
    @property
    def errors(self) -> list[tuple[str, str]]:
        """(title, message) of every error reported."""
        return self.reporter.shown

    @property
    def interactive(self) -> bool:
        return self.reporter.interactive

    @interactive.setter
    def interactive(self, on: bool) -> None:
        self.reporter.interactive = bool(on)

    def guard(self, title: str, fn, *args, **kwargs):
        """Run ``fn``; an error becomes a dialog (a refused edit a status line), never a traceback."""
        return self.reporter.guard(title, fn, *args, **kwargs)

    def report(self, title: str, error) -> None:
        if not (isinstance(error, BaseException) and self.reporter.refused(error)):
            self.reporter.report(title, error)

    def show_error(self, title: str, message: str) -> None:
        self.reporter.report(title, message)

    def show_status(self, message: str, notes=()) -> None:
        notes = list(notes)
        self.statusBar().showMessage(message + (f"  ({'; '.join(notes)})" if notes else ""), 10000)

    _status = show_status

    def show_notice(self, title: str, texts) -> None:
        """Notes the user must act on where no dialog can show them (:class:`~.layout.NoticeBar`)."""
        self.notice.add(title, texts)

    # ------------------------------------------------------------ model -> window
    def _meshes_changed(self) -> None:
        st = self.state
        self.pose_combo.blockSignals(True)
        self.pose_combo.clear()
        self.pose_combo.addItem("reference")
        if st.poses is not None:
            self.pose_combo.addItems(list(st.poses.names))
        self.pose_combo.setCurrentIndex(st.view.pose_index + 1 if st.poses is not None else 0)
        self.pose_combo.blockSignals(False)

    def _pose_changed(self) -> None:
        st = self.state
        index = st.view.pose_index
        if self.pose_combo.currentIndex() != index + 1:
            self.pose_combo.blockSignals(True)
            self.pose_combo.setCurrentIndex(index + 1)
            self.pose_combo.blockSignals(False)
        self._say_pose(changed=True)

    _pose_said = None                     # what the status line said last about the shown pose

    def _pose_line(self) -> tuple[str, int] | None:
        """The status line about the shown pose as the target view and the inputs are now, and its
        timeout (0: until they change); None for the reference (nothing to say)."""
        st, pb = self.state, self.playback
        index = st.view.pose_index
        if st.poses is None or not 0 <= index < len(st.poses):
            return None
        label = st.poses.label(index)
        if st.correspondence is None:
            return label + (" (out of date: solve again to transfer it)" if st.status("correspondence") == "stale"
                            else " (solve the correspondence to transfer it)"), 5000
        if pb.unsolved == index:
            return label + UNSOLVED.format(failure=pb.failure, shows=pb.shows_text()), 0
        if pb.preview == index:
            return label + PREVIEWED, 0
        if pb.solving(index):
            return label + SOLVING.format(shows=pb.shows_text()), 0
        return label + TRANSFERRED, 5000

    def _say_pose(self, changed: bool = False) -> None:
        """One rule for the status line about the shown pose: a line it said is replaced (or cleared)
        as soon as the pose, the target view or the inputs make it untrue. A new pose is said (except
        while playing: the timeline's label says it), a failed one always; another message is left."""
        bar = self.statusBar()
        said = bar.currentMessage()
        ours = bool(said) and said == self._pose_said
        line = self._pose_line()
        failed = (line is not None and self.playback.unsolved == self.state.view.pose_index
                  and self.state.correspondence is not None)
        if changed and self.timeline.playing and not failed:
            line = None                   # the timeline's label says the frames played
        if line is not None and (failed or ours or changed):
            if line[0] != said or changed:
                bar.showMessage(*line)
            self._pose_said = line[0]
        elif ours:
            bar.clearMessage()            # about a pose not shown any more, or one not true any more
            self._pose_said = None

    def _results_changed(self, kind: str = "correspondence") -> None:
        if kind != "correspondence":
            return
        st = self.state
        stale = st.status("correspondence") == "stale"
        self.act["export"].setStatusTip("the correspondence is out of date: solve again before exporting"
                                        if stale else "")
        self.act["solve"].setText("&Solve again" if stale else "&Solve")

    def _edited(self) -> None:
        if self.state.dirty and not getattr(self, "_shut", False):
            self._autosave_timer.start(AUTOSAVE_MS)

    def _update_undo_texts(self) -> None:
        self.act["undo"].setText(f"&Undo {self.state.undo_stack.undo_text}".rstrip())
        self.act["redo"].setText(f"&Redo {self.state.undo_stack.redo_text}".rstrip())

    def _update_title(self) -> None:
        name = Path(self.state.project_path).name if self.state.project_path else "untitled"
        self.setWindowTitle(f"dtviewer - {name}[*]")
        self.setWindowModified(self.state.dirty)
        self._update_undo_texts()
        if not self.state.dirty:
            # nothing unsaved (an undo back to the saved state too): no autosave of edits taken back
            self._autosave_timer.stop()
            self.autosave.clear()

    # ----------------------------------------------------------- drag & drop
    def dragEnterEvent(self, event) -> None:  # noqa: N802
        if event.mimeData().hasUrls():
            event.acceptProposedAction()

    def dragMoveEvent(self, event) -> None:  # noqa: N802
        if event.mimeData().hasUrls():
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:  # noqa: N802
        paths = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
        pos = event.position().toPoint()
        side = None
        for s, view in self.views.items():
            if view.rect().contains(view.mapFrom(self, pos)):
                side = s
        event.acceptProposedAction()
        self.guard("Open", self.load_any, paths, side)

    # -------------------------------------------------------------- closing
    def closeEvent(self, event) -> None:  # noqa: N802
        if not self.maybe_save():
            event.ignore()
            return
        self.shutdown()
        event.accept()

    def shutdown(self) -> None:
        """Stop and join every job, clear the autosave (this is a clean exit), close the views."""
        if getattr(self, "_shut", False):
            return
        self._shut = True
        actions.freeze_edits(self)       # nothing typed changes the model (or starts work) from now on
        self._autosave_timer.stop()
        self.scene.shutdown()
        self.corr_panel.shutdown()
        self.timeline.pause()
        self.playback.shutdown()
        self.neutral_panel.shutdown()
        self.rig_panel.shutdown()
        self.cancel_recovery()
        Job.shutdown_all()               # superseded checks, exports, distance maps still running
        self.autosave.clear()
        for view in self.views.values():
            view.close_view()
