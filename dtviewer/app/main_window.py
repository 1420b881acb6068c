"""The main window: the assembly of the viewer's parts.

Source and target :class:`~dtviewer.app.views.MeshView` side by side, drawn from the document
model (:class:`~dtviewer.app.state.AppState`) by the :class:`~dtviewer.app.scene.Scene`; the
docks (markers, pins, correspondence, neutral pose, timeline) are panels that talk to the model and
emit signals, wired here; the actions, menus, toolbar and F1 guide come from the table in
:mod:`dtviewer.app.actions`; loading and recovery are the Qt-free functions of
:mod:`dtviewer.app.session`; errors take the one path of :mod:`dtviewer.app.errors`.  This module
holds the wiring and the handlers the actions name (each a few lines), window sizing, closing and
drag and drop.
"""

from __future__ import annotations

from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import MESH_SUFFIXES

from . import actions, files, session
from .autosave import Autosave, RecentFiles
from .correspondence_panel import CorrespondencePanel
from .errors import ErrorReporter
from .markers_panel import MarkersPanel
from .neutral_panel import NeutralPanel
from .pins import PinsPanel
from .rig_panel import RigPanel, is_rig_npz
from .scene import Scene
from .state import AppState, StateError
from .timeline import PlaybackController, TimelinePanel
from .views import MeshView
from .worker import Job

AUTOSAVE_MS = 400
DEFAULT_SIZE = (1400, 820)
# docks: (title, area, tab group) -- docks of one group share a tab bar, so the window's minimum
# size stays that of one dock per side
DOCKS = (("Markers", "left", 0), ("Pins", "left", 0), ("Correspondence", "right", 1),
         ("Neutral pose", "right", 1), ("Timeline", "bottom", 2), ("Rig", "bottom", 3))
AREAS = {"left": Qt.DockWidgetArea.LeftDockWidgetArea, "right": Qt.DockWidgetArea.RightDockWidgetArea,
         "bottom": Qt.DockWidgetArea.BottomDockWidgetArea}


def _scrolled(widget: QtWidgets.QWidget) -> QtWidgets.QScrollArea:
    """A dock's panel in a scroll area: a short screen scrolls it instead of overlapping it."""
    area = QtWidgets.QScrollArea()
    area.setWidget(widget)
    area.setWidgetResizable(True)
    area.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
    area.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
    return area


class MainWindow(QtWidgets.QMainWindow):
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
        self._demo_rig = None           # the face demo's source rig, built once the correspondence is solved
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
        self.setCentralWidget(self.splitter)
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
            self.add_dock(panels[title] if title in ("Timeline", "Rig") else _scrolled(panels[title]), title,
                          AREAS[area])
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
        self.playback.failed.connect(lambda f: self.report("Transfer", f))
        self.playback.message.connect(self.show_status)
        scene.status.connect(self.show_status)
        scene.failed.connect(self.report)
        for signal in (ev.meshes, ev.correspondence, ev.pins, ev.transfer):
            signal.connect(self.timeline.inputs_changed)
        for signal in (ev.meshes, ev.markers, ev.pins, ev.transfer, ev.solve_settings):
            signal.connect(self._edited)
        ev.markers.connect(self._update_undo_texts)
        ev.transfer.connect(self._update_undo_texts)
        ev.solve_settings.connect(self._update_undo_texts)
        ev.meshes.connect(self._meshes_changed)
        ev.pose.connect(self._pose_changed)
        ev.results.connect(self._results_changed)
        ev.dirty.connect(self._update_title)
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

    def _run(self, fn, *args, remember=None):
        """A session function: its message and notes to the status bar; notes that need action
        (an out-of-date result) also in a dialog."""
        message, notes = fn(self.state, *args)
        if remember is not None:
            self.recent.add(remember)
            self._update_recent_menu()
        self.show_status(message, notes)
        urgent = [n for n in notes if "out of date" in n]
        if urgent and self.interactive:
            QtWidgets.QMessageBox.information(self, "Out of date", "\n".join(urgent))

    # ---------------------------------------------------------------- loading
    def load_source(self, path) -> None:
        self._run(session.load_reference, "source", path, remember=path)
        self.user_session = True

    def load_target(self, path) -> None:
        self._run(session.load_reference, "target", path, remember=path)
        self.user_session = True

    def load_poses(self, specs) -> None:
        self._run(session.load_poses, specs)

    def load_markers(self, path) -> None:
        self._run(session.load_markers, path, remember=path)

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

    def build_rig_dialog(self) -> None:
        self.show_rig_dock()
        self.rig_panel.build_dialog()

    def load_correspondence(self, path) -> None:
        self._run(session.load_correspondence, path)

    def save_correspondence(self, path) -> None:
        self._run(session.save_correspondence, path)

    def open_project(self, path) -> None:
        if not self.maybe_save("opening another project"):
            return
        self._run(session.open_project, path, remember=path)
        self.user_session = True
        self.scene.restore_cameras(self.state.view.cameras)

    def save_project(self, path) -> None:
        self.state.view.cameras = self.scene.cameras()
        self._run(session.save_project, path, remember=path)
        self.autosave.clear()

    def open_demo(self, name: str = "creature") -> None:
        if not self.maybe_save("opening the demo"):
            return
        self._run(session.open_demo, name)
        self.user_session = False
        # a demo with a source rig (the face) opens in rig mode: once the correspondence is solved,
        # the target's rig is built from the source's blendshapes (Figure 7) and driven
        src = self.state.source.path if self.state.source is not None else None
        rig = Path(src).with_name("source-rig.npz") if src is not None else None
        self._demo_rig = rig if rig is not None and rig.exists() else None
        if self._demo_rig is not None:
            self.show_rig_dock()
            self.rig_panel.info.setText("rig mode: press Solve (Ctrl+R); the target's rig is then built from "
                                        f"the source's blendshapes ({self._demo_rig.name})")
            self._maybe_build_demo_rig()

    def _maybe_build_demo_rig(self) -> None:
        st = self.state
        if getattr(self, "_demo_rig", None) is None or st.correspondence is None or st.rig is not None \
                or self.rig_panel.building:
            return
        path, self._demo_rig = self._demo_rig, None
        self.guard("Build rig", self.build_rig, path)

    def load_any(self, paths, side: str | None = None) -> None:
        """Load dropped files by kind: project, markers, correspondence, poses or meshes."""
        paths = [Path(p) for p in paths]
        if not paths:
            return
        kind = session.file_kind(paths)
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

    def open_recent(self, path: str) -> None:
        p = Path(path)
        if not p.exists():
            raise session.SessionError(f"{p}: the file no longer exists.")
        if p.suffix.lower() in MESH_SUFFIXES:
            self.load_any([p], "source" if self.state.source is None else "target")
        else:
            self.load_any([p])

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
        handler(chosen)
        return True

    def open_project_dialog(self) -> None:
        self.open_dialog("project")

    def save_project_action(self) -> bool:
        if self.state.project_path is None:
            return self.save_project_dialog()
        self.save_project(self.state.project_path)
        return True

    def save_project_dialog(self) -> bool:
        return bool(self.open_dialog("save_project"))

    def _update_recent_menu(self) -> None:
        self.recent_menu.clear()
        items = self.recent.list()
        for p in items:
            self.recent_menu.addAction(p, lambda p=p: self.guard("Open", self.open_recent, p))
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
        """Open the export dialog (non-modal); returns it."""
        from .export_dialog import ExportDialog

        dialog = ExportDialog(self.state, self.playback, self.timeline.fps.value(), self)
        dialog.failed.connect(self.report)
        dialog.status_message.connect(self.show_status)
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
        if index >= 0 and not self.timeline.playing:   # the timeline's label says it while playing
            how = " (transferred onto the target)" if st.correspondence is not None else \
                " (out of date: solve again to transfer it)" if st.status("correspondence") == "stale" else \
                " (solve the correspondence to transfer it)"
            self.statusBar().showMessage(f"{st.poses.label(index)}{how}", 5000)

    def _results_changed(self, kind: str = "correspondence") -> None:
        if kind != "correspondence":
            return
        st = self.state
        stale = st.status("correspondence") == "stale"
        current = st.correspondence is not None
        self.act["export"].setEnabled(current)
        self.act["export"].setStatusTip("the correspondence is out of date: solve again before exporting"
                                        if stale else "")
        self.act["save_corr"].setEnabled(current)
        self.act["solve"].setText("&Solve again" if stale else "&Solve")

    def _edited(self) -> None:
        if self.state.dirty:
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
            self._autosave_timer.stop()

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
            view.canvas.draw()

    def save_screenshot(self, path) -> Path:
        from .screenshot import save_screenshot

        path = save_screenshot(self, path)
        self.show_status(f"screenshot saved to {path}")
        return path

    # ----------------------------------------------------------- recovery
    def offer_recovery(self) -> bool:
        """If an autosave exists, say exactly what can be restored and ask; True when restored."""
        plan = session.recovery_plan(self.autosave.read(), self.state, self.user_session)
        if plan is None:
            return False
        B = QtWidgets.QMessageBox.StandardButton
        if plan.missing:
            QtWidgets.QMessageBox.warning(self, "Recover unsaved work", plan.text + "\nThe autosave is kept.")
            return False
        answer = QtWidgets.QMessageBox.question(self, "Recover unsaved work", plan.text, B.Yes | B.No)
        if answer != B.Yes:
            self.autosave.clear()
            return False
        ok = bool(self.guard("Recover", lambda: self._run(session.apply_recovery, plan) or True))
        if ok:
            self.user_session = True
        return ok

    # ------------------------------------------------------------ window size
    def _fit_to_screen(self, width: int, height: int) -> None:
        """Resize to ``width x height`` but never beyond the available screen (the frame included)."""
        screen = self.screen() or QtGui.QGuiApplication.primaryScreen()
        # (Qt's offscreen platform, a screenshot without a display, has a small made-up screen)
        if screen is not None and QtGui.QGuiApplication.platformName() != "offscreen":
            avail = screen.availableGeometry()
            frame_w, frame_h = 2, 30       # window-manager decorations before the first show
            width = min(width, avail.width() - frame_w)
            height = min(height, avail.height() - frame_h)
        self.resize(width, height)

    def fit_size(self, width: int, height: int) -> None:
        """The size asked for, at most the available screen (``--size``, tests)."""
        self._fit_to_screen(width, height)
        self._asked_size = self.size() if self._asked_size is not None else None

    def _tabify_docks(self) -> None:
        """Tabs beside the existing docks: stacking them would raise the window's minimum height."""
        self._tabified = True
        groups: dict[int, list[str]] = {}
        for title, _, group in DOCKS:
            groups.setdefault(group, []).append(title)
        for titles in groups.values():
            for other in titles[1:]:
                self.tabifyDockWidget(self.docks[titles[0]], self.docks[other])
            self.docks[titles[0]].raise_()
        self.resizeDocks([self.docks["Markers"], self.docks["Correspondence"]], [300, 330],
                         Qt.Orientation.Horizontal)

    def event(self, event) -> bool:
        if event.type() == QtCore.QEvent.Type.Polish and self._asked_size is None:
            self._asked_size = self.size()      # before show() grows it to fit the untabbed docks
        return super().event(event)

    def showEvent(self, event) -> None:  # noqa: N802 - Qt API
        # Tabified on the first show, not in __init__: a second tab group made while the window is
        # hidden gets a stray copy of its tab bar from Qt, which shows once the window is resized.
        # show() has grown the window to fit the docks stacked: back to the size asked for.
        if not self._tabified:
            self._tabify_docks()
            if self._asked_size is not None:
                self._fit_to_screen(self._asked_size.width(), self._asked_size.height())
        super().showEvent(event)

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
    def maybe_save(self, why: str = "closing") -> bool:
        """Ask to save unsaved changes; False when the user cancels."""
        if not self.ask_on_close or not self.state.dirty:
            return True
        B = QtWidgets.QMessageBox.StandardButton
        answer = QtWidgets.QMessageBox.question(self, "Unsaved changes",
                                                f"The project has unsaved changes. Save them before {why}?",
                                                B.Save | B.Discard | B.Cancel)
        if answer == B.Cancel:
            return False
        if answer == B.Save:
            return bool(self.guard("Save project", self.save_project_action))
        return True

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
        self._autosave_timer.stop()
        self.scene.shutdown()
        self.corr_panel.shutdown()
        self.timeline.pause()
        self.playback.shutdown()
        self.neutral_panel.shutdown()
        self.rig_panel.shutdown()
        Job.shutdown_all()               # superseded checks, exports, distance maps still running
        self.autosave.clear()
        for view in self.views.values():
            view.close_view()
