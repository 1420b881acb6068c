"""The main window: source and target side by side, markers, correspondence.

Layout: a splitter with two :class:`MeshView` (source left, target right),
docks for the marker table and the correspondence panel (more docks can be
added with :meth:`MainWindow.add_dock`), a pose toolbar, menus with
shortcuts and a status bar showing the mesh and vertex under the cursor.

All state lives in :class:`dtviewer.app.state.AppState`; this module only
wires widgets to it.  Every user action runs through :meth:`MainWindow.guard`,
which turns a ValueError/OSError (bad file, refused edit) into a dialog: the
event loop never sees an exception.
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

from dtviewer.core.meshio import MESH_SUFFIXES

from . import colors
from .autosave import Autosave, RecentFiles
from .correspondence_panel import COLOR_MODES, CorrespondencePanel
from .markers_panel import MarkersPanel
from .neutral_panel import NeutralPanel
from .pins import PinsPanel
from .playback import PinList
from .state import SIDES, AppState, StateError
from .timeline import PlaybackController, TimelinePanel
from .worker import Job
from .views import MeshView, numpy_to_qimage

MESH_FILTER = "Meshes (" + " ".join(f"*{s}" for s in MESH_SUFFIXES) + ");;All files (*)"
POSE_FILTER = "Poses (" + " ".join(f"*{s}" for s in MESH_SUFFIXES) + " *.npz);;All files (*)"
MARKER_FILTER = "Markers (*.json *.cons);;All files (*)"
PROJECT_FILTER = "dtviewer project (*.dtvproj);;All files (*)"
CORR_FILTER = "Correspondence (*.npz);;All files (*)"
AUTOSAVE_MS = 400


class MainWindow(QtWidgets.QMainWindow):
    """The viewer window. ``state_dir`` overrides where autosave/recent files live; ``canvas``
    picks how the views draw (``image`` or ``gl``, see :mod:`dtviewer.app.canvas`)."""

    def __init__(self, state: AppState | None = None, state_dir=None, canvas: str | None = None) -> None:
        super().__init__()
        self.state = state or AppState()
        self.autosave = Autosave(state_dir)
        self.recent = RecentFiles(state_dir)
        self.ask_on_close = True
        self.interactive = True                     # False: errors go to stderr, no dialogs (--screenshot)
        self.errors: list[tuple[str, str]] = []   # (title, message) of every dialog shown
        self._shown: dict[str, object] = {"source": None, "target": None}
        self.pins = PinList()                       # pinned target vertices (the timeline's constraints)
        self.setWindowTitle("dtviewer")
        self.resize(1400, 820)
        self.setAcceptDrops(True)

        self.left = MeshView("source", canvas=canvas)
        self.right = MeshView("target", canvas=canvas)
        self.views = {"source": self.left, "target": self.right}
        for view in self.views.values():
            view.set_smooth_shading(self.state.view.smooth_shading)
            view.set_back_face_culling(self.state.view.cull_back_faces)
        self.splitter = QtWidgets.QSplitter(Qt.Orientation.Horizontal)
        self.splitter.addWidget(self.left)
        self.splitter.addWidget(self.right)
        self.splitter.setSizes([1, 1])
        self.setCentralWidget(self.splitter)
        for side, view in self.views.items():
            view.vertex_clicked.connect(lambda v, s=side: self.on_vertex_clicked(s, v))
            view.hovered.connect(lambda v, s=side: self.on_hover(s, v))
        self._camera_observer = None

        self.hover_label = QtWidgets.QLabel("")
        self.statusBar().addPermanentWidget(self.hover_label)
        self.docks: dict[str, QtWidgets.QDockWidget] = {}
        self.markers_panel = MarkersPanel(self.state)
        self.corr_panel = CorrespondencePanel(self)
        self.playback = PlaybackController(self)
        self._source_render_timer = QtCore.QTimer(self)   # see show_pose
        self._source_render_timer.setSingleShot(True)
        self._source_render_timer.timeout.connect(lambda: self.left.render())
        self._build_actions()
        self._build_menus()
        self._build_pose_bar()
        self.add_dock(self.markers_panel, "Markers", Qt.DockWidgetArea.LeftDockWidgetArea)
        self.add_dock(self.corr_panel, "Correspondence", Qt.DockWidgetArea.RightDockWidgetArea)
        self.timeline = TimelinePanel(self)
        self.add_dock(self.timeline, "Timeline", Qt.DockWidgetArea.BottomDockWidgetArea)
        self.markers_panel.delete_button.clicked.connect(self.delete_selected)
        self.markers_panel.mirror_button.clicked.connect(self.mirror_selected)
        self.markers_panel.repick_source.clicked.connect(lambda: self.repick("source"))
        self.markers_panel.repick_target.clicked.connect(lambda: self.repick("target"))

        self._markers_timer = QtCore.QTimer(self)
        self._markers_timer.setSingleShot(True)
        self._markers_timer.timeout.connect(self.refresh_markers_now)
        self._autosave_timer = QtCore.QTimer(self)
        self._autosave_timer.setSingleShot(True)
        self._autosave_timer.timeout.connect(lambda: self.autosave.write(self.state))
        st = self.state
        st.subscribe("meshes", self._meshes_changed)
        st.subscribe("markers", self._markers_changed)
        st.subscribe("pending", self.refresh_markers)
        st.subscribe("selection", self._selection_changed)
        st.subscribe("correspondence", self._correspondence_changed)
        st.subscribe("dirty", self._update_title)
        self._build_gui2_panels()
        self._update_title()
        self._update_recent_menu()
        self.statusBar().showMessage("Load a source and a target (File menu or drag and drop), "
                                     "or open the demo (File > Open demo).")

    # ------------------------------------------------------------------ docks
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

    # ---------------------------------------------------------------- actions
    def _action(self, text, slot, shortcut=None, checkable=False, checked=False, tip=None):
        act = QtGui.QAction(text, self)
        if shortcut:
            act.setShortcut(QtGui.QKeySequence(shortcut))
            act.setShortcutContext(Qt.ShortcutContext.ApplicationShortcut)
        if checkable:
            act.setCheckable(True)
            act.setChecked(checked)
            act.toggled.connect(lambda on: self.guard(text, slot, on))
        else:
            act.triggered.connect(lambda *_: self.guard(text, slot))
        if tip:
            act.setStatusTip(tip)
        return act

    def _build_actions(self) -> None:
        a = self._action
        self.act = {
            "open_project": a("&Open project...", self.open_project_dialog, "Ctrl+O"),
            "save_project": a("&Save project", self.save_project_action, "Ctrl+S"),
            "save_project_as": a("Save project &as...", self.save_project_dialog, "Ctrl+Shift+S"),
            "load_source": a("Load &source...", lambda: self._open_dialog("source"), "Ctrl+1"),
            "load_poses": a("Load source &poses (files or .npz)...", self.load_poses_dialog, "Ctrl+2"),
            "load_pose_folder": a("Load source poses (&folder)...", self.load_pose_folder_dialog),
            "load_target": a("Load &target...", lambda: self._open_dialog("target"), "Ctrl+3"),
            "screenshot": a("Save screens&hot...", self.screenshot_dialog),
            "export": a("&Export transferred sequence...", self.export_dialog, "Ctrl+E"),
            "quit": a("&Quit", self.close, "Ctrl+Q"),
            "undo": a("&Undo", self.undo, "Ctrl+Z"),
            "redo": a("&Redo", self.redo, "Ctrl+Shift+Z"),
            "delete": a("&Delete marker", self.delete_selected, "Del"),
            "cancel_pick": a("Cancel pick", self.state.cancel_pick, "Esc"),
            "link": a("&Link cameras", self.set_link_cameras, "Ctrl+L", checkable=True),
            "reset": a("&Reset cameras", self.reset_cameras, "Ctrl+0"),
            "center": a("&Centre on selected marker", self.center_selected, "F"),
            "show_markers": a("Show &markers", self.set_show_markers, "M", checkable=True, checked=True),
            "show_labels": a("Show marker &labels", self.set_show_labels, "Shift+M", checkable=True,
                             checked=True),
            "show_deformed": a("Show &deformed source over target", self.set_show_deformed, "D",
                               checkable=True, checked=True),
            "cull": a("Hide &back faces of closed meshes", self.set_cull_back_faces, checkable=True,
                      checked=True),
            "smooth": a("&Smooth shading", self.set_smooth_shading, checkable=True, checked=True),
            "prev_pose": a("&Previous pose", lambda: self.step_pose(-1), "PgUp"),
            "next_pose": a("&Next pose", lambda: self.step_pose(1), "PgDown"),
            "play": a("&Play / pause", lambda: self.timeline.toggle_play(), "Space"),
            "frame_back": a("Step &back", lambda: self.timeline.step(-1), "Left"),
            "frame_forward": a("Step &forward", lambda: self.timeline.step(1), "Right"),
            "first_frame": a("&First pose", lambda: self.timeline.go(0), "Home"),
            "last_frame": a("&Last pose", lambda: self.timeline.go(-1), "End"),
            "load_markers": a("&Load markers...", self.load_markers_dialog, "Ctrl+Shift+O"),
            "save_markers": a("&Save markers...", self.save_markers_dialog, "Ctrl+Shift+E"),
            "mirror": a("&Mirror selected markers", self.mirror_selected, "Ctrl+Shift+M",
                        tip="create the mirrored partner on both meshes (all markers when none selected)"),
            "repick_source": a("Re-pick &source end", lambda: self.repick("source"), "Ctrl+Shift+1"),
            "repick_target": a("Re-pick &target end", lambda: self.repick("target"), "Ctrl+Shift+3"),
            "solve": a("&Solve", self.corr_panel.solve, "Ctrl+R"),
            "cancel_solve": a("&Cancel solve", self.corr_panel.cancel, "Ctrl+."),
            "load_corr": a("&Load correspondence...", self.load_correspondence_dialog),
            "save_corr": a("Sa&ve correspondence...", self.save_correspondence_dialog),
            "guide": a("&Quick guide", self.show_guide, "F1"),
            "about": a("&About dtviewer", self.show_about),
        }
        self.mode_actions: dict[str, QtGui.QAction] = {}
        group = QtGui.QActionGroup(self)
        for i, (key, label) in enumerate(COLOR_MODES, start=1):
            act = QtGui.QAction(label, self, checkable=True)
            act.setShortcut(QtGui.QKeySequence(f"Alt+{i}"))
            act.setChecked(key == "plain")
            act.triggered.connect(lambda *_, k=key: self.guard("colour", self.set_color_mode, k))
            group.addAction(act)
            self.mode_actions[key] = act
        self.axis_actions: dict[str, QtGui.QAction] = {}
        axis_group = QtGui.QActionGroup(self)
        for key in ("auto", "x", "y", "z"):
            act = QtGui.QAction(f"Mirror plane: {key}" if key != "auto" else "Mirror plane: automatic",
                                self, checkable=True)
            act.setChecked(key == "auto")
            act.triggered.connect(lambda *_, k=key: self.set_mirror_axis(k))
            axis_group.addAction(act)
            self.axis_actions[key] = act

    def _build_menus(self) -> None:
        mb = self.menuBar()
        act = self.act
        f = mb.addMenu("&File")
        for key in ("open_project", "save_project", "save_project_as"):
            f.addAction(act[key])
        self.recent_menu = f.addMenu("Open &recent")
        f.addSeparator()
        for key in ("load_source", "load_poses", "load_pose_folder", "load_target"):
            f.addAction(act[key])
        self.demo_menu = f.addMenu("Open &demo")
        try:
            from dtviewer.demos import list_demos

            names = list_demos()
        except Exception:  # noqa: BLE001 - demos are optional
            names = []
        for name in names:
            self.demo_menu.addAction(name, lambda n=name: self.guard("Demo", self.open_demo, n))
        f.addSeparator()
        f.addAction(act["export"])
        f.addAction(act["screenshot"])
        f.addAction(act["quit"])
        e = mb.addMenu("&Edit")
        for key in ("undo", "redo", None, "delete", "cancel_pick"):
            e.addSeparator() if key is None else e.addAction(act[key])
        v = mb.addMenu("&View")
        for key in ("link", "reset", "center", None, "show_markers", "show_labels", "show_deformed", "smooth", "cull"):
            v.addSeparator() if key is None else v.addAction(act[key])
        act["cull"].setStatusTip("Closed surfaces only: their back faces cannot be seen from outside, and "
                                 "skipping them makes each frame about a third cheaper under software "
                                 "OpenGL. Turn off to look inside a closed mesh.")
        v.addSeparator()
        for mode in self.mode_actions.values():
            v.addAction(mode)
        v.addSeparator()
        v.addAction(act["prev_pose"])
        v.addAction(act["next_pose"])
        self.timeline_menu = v.addMenu("&Timeline")
        for key in ("play", "frame_back", "frame_forward", "first_frame", "last_frame"):
            self.timeline_menu.addAction(act[key])
        self.panels_menu = v.addMenu("&Panels")
        m = mb.addMenu("&Markers")
        for key in ("load_markers", "save_markers", None, "mirror", "repick_source", "repick_target",
                    "delete"):
            m.addSeparator() if key is None else m.addAction(act[key])
        m.addSeparator()
        for axis in self.axis_actions.values():
            m.addAction(axis)
        c = mb.addMenu("&Correspondence")
        for key in ("solve", "cancel_solve", None, "load_corr", "save_corr"):
            c.addSeparator() if key is None else c.addAction(act[key])
        h = mb.addMenu("&Help")
        h.addAction(act["guide"])
        h.addAction(act["about"])

    def _build_pose_bar(self) -> None:
        bar = QtWidgets.QToolBar("Poses", self)
        bar.setObjectName("toolbar-poses")
        bar.addWidget(QtWidgets.QLabel(" Pose: "))
        self.pose_combo = QtWidgets.QComboBox()
        self.pose_combo.setMinimumContentsLength(18)
        self.pose_combo.currentIndexChanged.connect(
            lambda i: self.guard("Pose", self.show_pose, i - 1))
        bar.addAction(self.act["prev_pose"])
        bar.addWidget(self.pose_combo)
        bar.addAction(self.act["next_pose"])
        bar.addSeparator()
        bar.addAction(self.act["solve"])
        bar.addAction(self.act["link"])
        self.addToolBar(Qt.ToolBarArea.TopToolBarArea, bar)
        self.pose_bar = bar

    # ------------------------------------------------------------ error guard
    def guard(self, title: str, fn, *args, **kwargs):
        """Run ``fn``; a ValueError/OSError (or any bug) becomes a dialog, never a traceback."""
        try:
            return fn(*args, **kwargs)
        except StateError as exc:
            self.statusBar().showMessage(str(exc), 8000)
        except (ValueError, OSError) as exc:
            msg = str(exc) or type(exc).__name__
            if isinstance(exc, OSError) and getattr(exc, "filename", None) and exc.strerror:
                msg = f"{exc.filename}: {exc.strerror}"
            self.show_error(title.replace("&", "").rstrip("."), msg)
        except Exception as exc:  # noqa: BLE001 - last line of defence
            import traceback

            traceback.print_exc()
            self.show_error("Internal error", f"{type(exc).__name__}: {exc}")
        return None

    def show_error(self, title: str, message: str) -> None:
        """A warning dialog (or, with ``interactive`` False, a line on stderr)."""
        self.errors.append((title, message))
        if not self.interactive:
            import sys

            print(f"dtviewer: {title}: {message}", file=sys.stderr)
            return
        QtWidgets.QMessageBox.warning(self, title, message)

    # ---------------------------------------------------------------- loading
    def _load_mesh_file(self, path):
        from dtviewer.core.meshio import load_mesh

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mesh = load_mesh(path)
        notes = [str(w.message) for w in caught]
        return mesh, notes

    def load_source(self, path) -> None:
        mesh, notes = self._load_mesh_file(path)
        notes += self.state.set_mesh("source", mesh)
        self.recent.add(path)
        self._update_recent_menu()
        self._status(f"source: {mesh.name} ({mesh.n_vertices} vertices)", notes)

    def load_target(self, path) -> None:
        mesh, notes = self._load_mesh_file(path)
        notes += self.state.set_mesh("target", mesh)
        self.recent.add(path)
        self._update_recent_menu()
        self._status(f"target: {mesh.name} ({mesh.n_vertices} vertices)", notes)

    def load_poses(self, specs) -> None:
        from dtviewer.core.meshio import load_poses

        if self.state.source is None:
            raise ValueError("Load the source reference before its poses (File > Load source).")
        specs = [str(s) for s in ([specs] if isinstance(specs, (str, os.PathLike)) else specs)]
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            poses = load_poses(specs, self.state.source)
        self.state.set_poses(poses, specs)
        self._status(f"{len(poses)} source poses loaded")

    def load_markers(self, path) -> None:
        from dtviewer.core.markers import load_markers

        st = self.state
        if st.source is None or st.target is None:
            raise ValueError(f"{path}: load the source and the target before their markers.")
        markers = load_markers(path, st.source.n_vertices, st.target.n_vertices)
        st.set_markers(markers)
        self.recent.add(path)
        self._update_recent_menu()
        self._status(f"{len(markers)} markers loaded from {Path(path).name}")

    def save_markers(self, path) -> None:
        from dtviewer.core.markers import save_markers

        save_markers(path, self.state.to_markers())
        self._status(f"{len(self.state.markers)} markers saved to {path}")

    def load_correspondence(self, path) -> None:
        from dtviewer.core.correspondence import load_correspondence

        st = self.state
        if st.source is None or st.target is None:
            raise ValueError(f"{path}: load the source and the target before their correspondence.")
        corr = load_correspondence(path, st.source, st.target, st.to_markers() if st.markers else None)
        st.set_correspondence(corr, Path(path))
        self._status(f"correspondence loaded: {len(corr.pairs)} triangle pairs")

    def save_correspondence(self, path) -> None:
        corr = self.state.correspondence
        if corr is None:
            raise ValueError("There is no correspondence to save: press Solve first.")
        corr.save(path)
        self.state.correspondence_path = Path(path)
        self._status(f"correspondence saved to {path}")

    def open_project(self, path) -> None:
        from .project import read_project, restore_state

        if not self.maybe_save("opening another project"):
            return
        project = read_project(path)
        notes = restore_state(project, self.state, path)
        self._restore_pins(project, notes)
        self._sync_view_settings()
        self.recent.add(path)
        self._update_recent_menu()
        self._status(f"project {Path(path).name} opened", notes)

    def save_project(self, path) -> None:
        from .project import save_state

        notes = save_state(path, self.state, pins=list(self.pins))
        self.autosave.clear()
        self.recent.add(path)
        self._update_recent_menu()
        self._status(f"project saved to {path}", notes)

    def open_demo(self, name: str = "creature") -> None:
        from dtviewer.demos import load_demo

        if not self.maybe_save("opening the demo"):
            return
        scene = load_demo(name)
        st = self.state
        st.clear()
        st.set_mesh("source", scene.source)
        st.set_mesh("target", scene.target)
        st.set_poses(scene.poses, [str(scene.poses_path)])
        st.set_markers(scene.markers, "demo markers")
        st.undo_stack.clear()
        st.mark_clean()
        self._status(f"demo {name!r}: {len(scene.markers)} preset markers. Press Solve (Ctrl+R), then "
                     "step through the poses (PgUp/PgDown).")

    def load_any(self, paths, side: str | None = None) -> None:
        """Load dropped files by kind: project, markers, correspondence, poses or meshes."""
        paths = [Path(p) for p in paths]
        if not paths:
            return
        first = paths[0]
        suffix = first.suffix.lower()
        if suffix == ".dtvproj":
            self.open_project(first)
        elif suffix in (".cons", ".json"):
            self.load_markers(first)
        elif suffix == ".npz":
            with np.load(first, allow_pickle=False) as z:
                is_corr = "pairs" in z.files and "deformed" in z.files
            self.load_correspondence(first) if is_corr else self.load_poses([str(p) for p in paths])
        elif first.is_dir() or len(paths) > 1:
            self.load_poses([str(p) for p in paths])
        elif suffix in MESH_SUFFIXES:
            if side is None:
                side = "source" if self.state.source is None or self.state.target is not None else "target"
            (self.load_source if side == "source" else self.load_target)(first)
        else:
            raise ValueError(f"{first}: unknown file kind {suffix or '(no suffix)'!r}; drop a mesh "
                             f"({', '.join(MESH_SUFFIXES)}), poses (.npz or a folder), markers "
                             "(.cons, .json), a correspondence (.npz) or a project (.dtvproj).")

    def _status(self, message: str, notes=()) -> None:
        notes = list(notes)
        self.statusBar().showMessage(message + (f"  ({'; '.join(notes)})" if notes else ""), 10000)

    # ---------------------------------------------------------------- dialogs
    def _dir(self) -> str:
        items = self.recent.list()
        return str(Path(items[0]).parent) if items else str(Path.cwd())

    def _open_dialog(self, side: str) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, f"Load {side} reference", self._dir(),
                                                        MESH_FILTER)
        if path:
            (self.load_source if side == "source" else self.load_target)(path)

    def load_poses_dialog(self) -> None:
        paths, _ = QtWidgets.QFileDialog.getOpenFileNames(self, "Load source poses", self._dir(), POSE_FILTER)
        if paths:
            self.load_poses(paths)

    def load_pose_folder_dialog(self) -> None:
        path = QtWidgets.QFileDialog.getExistingDirectory(self, "Folder of source poses", self._dir())
        if path:
            self.load_poses([path])

    def load_markers_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Load markers", self._dir(), MARKER_FILTER)
        if path:
            self.load_markers(path)

    def save_markers_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save markers", self._dir(), MARKER_FILTER)
        if path:
            if not Path(path).suffix:
                path += ".json"
            self.save_markers(path)

    def load_correspondence_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Load correspondence", self._dir(), CORR_FILTER)
        if path:
            self.load_correspondence(path)

    def save_correspondence_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save correspondence", self._dir(), CORR_FILTER)
        if path:
            if not path.endswith(".npz"):
                path += ".npz"
            self.save_correspondence(path)

    def open_project_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open project", self._dir(), PROJECT_FILTER)
        if path:
            self.open_project(path)

    def save_project_action(self) -> bool:
        if self.state.project_path is None:
            return self.save_project_dialog()
        self.save_project(self.state.project_path)
        return True

    def save_project_dialog(self) -> bool:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save project", self._dir(), PROJECT_FILTER)
        if not path:
            return False
        if not path.endswith(".dtvproj"):
            path += ".dtvproj"
        self.save_project(path)
        return True

    def screenshot_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Save screenshot", self._dir(), "PNG (*.png)")
        if path:
            self.save_screenshot(path)

    def _update_recent_menu(self) -> None:
        self.recent_menu.clear()
        items = self.recent.list()
        for p in items:
            self.recent_menu.addAction(p, lambda p=p: self.guard("Open", self.open_recent, p))
        self.recent_menu.setEnabled(bool(items))

    def open_recent(self, path: str) -> None:
        p = Path(path)
        if not p.exists():
            raise ValueError(f"{p}: the file no longer exists.")
        if p.suffix.lower() in MESH_SUFFIXES:
            self.load_any([p], "source" if self.state.source is None else "target")
        else:
            self.load_any([p])

    def show_guide(self) -> None:
        QtWidgets.QMessageBox.information(self, "Quick guide", GUIDE)

    def show_about(self) -> None:
        from dtviewer import __version__

        QtWidgets.QMessageBox.about(self, "About dtviewer",
                                    f"dtviewer {__version__}\nDeformation transfer for triangle meshes "
                                    "(Sumner & Popovic, SIGGRAPH 2004).")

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

    # ------------------------------------------------------------ state sync
    def _meshes_changed(self) -> None:
        st = self.state
        for side, view in self.views.items():
            mesh = st.mesh(side)
            if self._shown[side] is not mesh:
                self._shown[side] = mesh
                view.set_mesh(mesh)
        self.pose_combo.blockSignals(True)
        self.pose_combo.clear()
        self.pose_combo.addItem("reference")
        if st.poses is not None:
            self.pose_combo.addItems(list(st.poses.names))
        index = st.view.pose_index + 1 if st.poses is not None else 0
        self.pose_combo.setCurrentIndex(min(max(index, 0), self.pose_combo.count() - 1))
        self.pose_combo.blockSignals(False)
        if self.state.view.link_cameras:
            self._link(True)
        if st.source is not None:
            self.show_pose(st.view.pose_index)      # the views show the selected pose (or reference)
        self.apply_colors()
        self.refresh_markers()

    def _markers_changed(self) -> None:
        self.refresh_markers()
        self._autosave_timer.start(AUTOSAVE_MS)
        self.act["undo"].setText(f"&Undo {self.state.undo_stack.undo_text}".rstrip())
        self.act["redo"].setText(f"&Redo {self.state.undo_stack.redo_text}".rstrip())

    def _selection_changed(self) -> None:
        self.refresh_markers()
        if self.state.selected is not None and self.markers_panel.center.isChecked():
            self.center_selected()

    def refresh_markers(self) -> None:
        """Redraw the marker glyphs once, on the next event-loop pass (edits coalesce)."""
        if not self._markers_timer.isActive():
            self._markers_timer.start(0)

    def refresh_markers_now(self) -> None:
        self._markers_timer.stop()
        st = self.state
        moving = st.repick[0] if st.repick is not None else None
        for side, view in self.views.items():
            if st.mesh(side) is None:
                continue
            items = []
            for m in st.markers:
                kind = "selected" if m.id == st.selected else "committed"
                if m.id == moving and st.repick[1] == side:
                    kind = "pending"
                items.append((m.vertex(side), m.id, kind))
            if st.pending is not None and st.pending[0] == side:
                items.append((st.pending[1], -1, "pending"))
            view.set_markers(items, labels=st.view.show_labels, visible=st.view.show_markers)

    def _correspondence_changed(self) -> None:
        self.apply_colors()
        self.update_overlay()
        st = self.state
        shown = self._shown["source"] is st.source and self._shown["target"] is st.target
        if shown and st.source is not None and st.view.pose_index >= 0:
            self.show_pose(st.view.pose_index)     # transfer (or untransfer) the shown pose

    def _update_title(self) -> None:
        name = Path(self.state.project_path).name if self.state.project_path else "untitled"
        self.setWindowTitle(f"dtviewer - {name}[*]")
        self.setWindowModified(self.state.dirty)

    def _sync_view_settings(self) -> None:
        v = self.state.view
        for key, act in (("link", v.link_cameras), ("show_markers", v.show_markers),
                         ("show_labels", v.show_labels), ("show_deformed", v.show_deformed),
                         ("cull", v.cull_back_faces), ("smooth", v.smooth_shading)):
            self.act[key].blockSignals(True)
            self.act[key].setChecked(act)
            self.act[key].blockSignals(False)
        if v.color_mode in self.mode_actions:
            self.mode_actions[v.color_mode].setChecked(True)
            b = self.corr_panel.mode_buttons[v.color_mode]
            b.blockSignals(True)
            b.setChecked(True)
            b.blockSignals(False)
        if v.mirror_axis in self.axis_actions:
            self.axis_actions[v.mirror_axis].setChecked(True)
        self.corr_panel.show_deformed.blockSignals(True)
        self.corr_panel.show_deformed.setChecked(v.show_deformed)
        self.corr_panel.show_deformed.blockSignals(False)
        self._link(v.link_cameras)
        for view in self.views.values():
            view.set_back_face_culling(v.cull_back_faces)
            view.set_smooth_shading(v.smooth_shading)
        self.apply_colors()
        self.update_overlay()
        self.refresh_markers()

    # -------------------------------------------------------------- markers
    def on_vertex_clicked(self, side: str, vertex: int) -> None:
        if side == "target" and self.pins_panel.wants_click():
            msg = self.guard("Pin", self.pins_panel.toggle, vertex)
            if msg:
                self.statusBar().showMessage(msg, 6000)
            return
        msg = self.guard("Pick", self.state.pick, side, vertex)
        if msg:
            self.statusBar().showMessage(msg, 8000)

    def on_hover(self, side: str, vertex: int) -> None:
        if vertex < 0:
            self.hover_label.setText("")
            return
        owner = self.state.owner(side, vertex)
        extra = f"  marker {owner.id}{' ' + owner.name if owner.name else ''}" if owner else ""
        mesh = self.state.mesh(side)
        self.hover_label.setText(f"{side} {mesh.name if mesh else ''}: vertex {vertex}{extra}")

    def undo(self) -> None:
        text = self.state.undo()
        self.statusBar().showMessage(f"undo {text}" if text else "nothing to undo", 4000)

    def redo(self) -> None:
        text = self.state.redo()
        self.statusBar().showMessage(f"redo {text}" if text else "nothing to redo", 4000)

    def delete_selected(self) -> None:
        ids = self.markers_panel.selected_ids() or ([self.state.selected] if self.state.selected is not None
                                                    else [])
        if ids:
            n = self.state.delete_markers(ids)
            self.statusBar().showMessage(f"deleted {n} marker(s)", 4000)

    def mirror_selected(self) -> None:
        ids = self.markers_panel.selected_ids() or None
        added, notes = self.state.mirror_markers(ids)
        msg = f"mirrored: {len(added)} marker(s) added"
        self._status(msg, notes[:3] + ([f"... {len(notes) - 3} more"] if len(notes) > 3 else []))

    def set_mirror_axis(self, axis: str) -> None:
        self.state.view.mirror_axis = axis

    def repick(self, side: str) -> None:
        if self.state.selected is None:
            raise StateError("select a marker in the table first")
        self.state.start_repick(self.state.selected, side)
        self.statusBar().showMessage(f"click the {side} mesh to move marker {self.state.selected}")

    # --------------------------------------------------------------- views
    def set_link_cameras(self, on: bool) -> None:
        self.state.view.link_cameras = bool(on)
        self._link(bool(on))

    def _link(self, on: bool) -> None:
        from vtkmodules.vtkRenderingCore import vtkCamera

        left, right = self.left.plotter.renderer, self.right.plotter.renderer
        shared = left.GetActiveCamera()
        if self._camera_observer is not None:
            shared.RemoveObserver(self._camera_observer)
            self._camera_observer = None
        if on:
            right.SetActiveCamera(shared)
            self._rendering_linked = False

            def sync(*_):
                if self._rendering_linked:
                    return
                self._rendering_linked = True
                try:
                    right.ResetCameraClippingRange()
                    left.ResetCameraClippingRange()
                    self.right.render()
                    self.left.render()
                finally:
                    self._rendering_linked = False

            self._camera_observer = shared.AddObserver("ModifiedEvent", sync)
            sync()
        elif right.GetActiveCamera() is shared:
            cam = vtkCamera()
            cam.DeepCopy(shared)
            right.SetActiveCamera(cam)
            self.right.render()

    def reset_cameras(self) -> None:
        if self.state.view.link_cameras:
            bounds = [v.poly.bounds for v in self.views.values() if v.poly is not None]
            if bounds:
                b = np.array(bounds)
                merged = [b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max(), b[:, 4].min(),
                          b[:, 5].max()]
                self.left.plotter.reset_camera(bounds=merged, render=False)
                self.left.render()
                self.right.render()
            return
        for v in self.views.values():
            v.reset_camera()

    def center_selected(self) -> None:
        st = self.state
        if st.selected is None:
            return
        m = st.marker(st.selected)
        self.left.center_on(m.source)
        if not st.view.link_cameras:
            self.right.center_on(m.target)

    def set_show_markers(self, on: bool) -> None:
        self.state.view.show_markers = bool(on)
        self.refresh_markers()

    def set_show_labels(self, on: bool) -> None:
        self.state.view.show_labels = bool(on)
        self.refresh_markers()

    def set_smooth_shading(self, on: bool) -> None:
        self.state.view.smooth_shading = bool(on)
        for view in self.views.values():
            view.set_smooth_shading(bool(on))
        session = self.playback.session
        if session is not None:
            session.want_normals = bool(on)     # the worker computes them with each frame

    def set_cull_back_faces(self, on: bool) -> None:
        self.state.view.cull_back_faces = bool(on)
        for view in self.views.values():
            view.set_back_face_culling(bool(on))

    def set_show_deformed(self, on: bool) -> None:
        self.state.view.show_deformed = bool(on)
        for widget in (self.act["show_deformed"], self.corr_panel.show_deformed):
            widget.blockSignals(True)
            widget.setChecked(bool(on))
            widget.blockSignals(False)
        self.update_overlay()

    def set_color_mode(self, mode: str) -> None:
        if mode not in dict(COLOR_MODES):
            raise ValueError(f"unknown colour mode {mode!r}")
        self.state.view.color_mode = mode
        self.mode_actions[mode].setChecked(True)
        b = self.corr_panel.mode_buttons[mode]
        if not b.isChecked():
            b.blockSignals(True)
            b.setChecked(True)
            b.blockSignals(False)
        self.apply_colors()

    def apply_colors(self) -> None:
        """Colour both meshes by ``state.view.color_mode`` (plain without a correspondence)."""
        st = self.state
        mode = st.view.color_mode
        corr = st.correspondence
        src, tgt = st.source, st.target
        if src is None or tgt is None or corr is None or mode == "plain":
            if src is not None and mode == "field" and corr is None:
                self.left.set_colors("field", point_rgb=colors.smooth_field(src.vertices))
            elif src is not None:
                self.left.set_colors("plain")
            if tgt is not None:
                self.right.set_colors("plain")
        elif mode == "field":
            field = colors.smooth_field(src.vertices)
            self.left.set_colors("field", point_rgb=field)
            face = colors.face_colors(field, src.faces)
            self.right.set_colors("field", cell_rgb=colors.transfer_face_colors(face, corr.pairs, tgt.n_faces))
        elif mode == "unmatched":
            self.left.set_colors("unmatched", cell_rgb=colors.unmatched_colors(corr.pairs, src.n_faces, 0))
            self.right.set_colors("unmatched", cell_rgb=colors.unmatched_colors(corr.pairs, tgt.n_faces, 1))
        elif mode == "heatmap":
            if self.corr_panel.request_distances():
                d = self.corr_panel.distances
                diag = float(np.linalg.norm(np.ptp(tgt.vertices, axis=0))) or 1.0
                self.left.set_colors("heatmap", point_rgb=colors.heat_colors(d, vmax=max(
                    float(np.percentile(d, 95)), 1e-3 * diag)))
                self.statusBar().showMessage(
                    f"fit distance: mean {d.mean() / diag * 100:.3f} %, max {d.max() / diag * 100:.3f} % "
                    "of the target diagonal (blue 0, red >= 95th percentile)", 10000)
            else:
                self.left.set_colors("plain")
            self.right.set_colors("plain")
        self.refresh_markers()

    def update_overlay(self) -> None:
        st = self.state
        corr = st.correspondence
        if self.corr_panel.running:
            return
        if corr is None or st.source is None or st.view.pose_index >= 0:
            self.right.set_overlay(None)
        else:
            self.right.set_overlay(corr.deformed, st.source.faces, visible=st.view.show_deformed)

    # ---------------------------------------------------------------- poses
    def set_pose(self, index: int) -> None:
        """Select source pose ``index`` (0-based; -1 the reference) in the pose bar."""
        n = self.pose_combo.count() - 1
        if not -1 <= index < n:
            raise ValueError(f"pose {index + 1}: there are {n} source poses (0 is the reference).")
        self.pose_combo.setCurrentIndex(index + 1)

    def step_pose(self, delta: int) -> None:
        n = self.pose_combo.count()
        if n <= 1:
            raise StateError("no source poses loaded (File > Load source poses)")
        self.pose_combo.setCurrentIndex((self.pose_combo.currentIndex() + delta) % n)

    def show_pose(self, index: int) -> None:
        """Show source pose ``index`` (-1: the reference) and, with a correspondence, its transfer.

        The transferred frame comes from the timeline's :class:`PlaybackController`: at once when
        cached, else when the worker has solved it (only the newest request is drawn)."""
        st = self.state
        if st.source is None:
            return
        st.view.pose_index = index if st.poses is not None and 0 <= index < len(st.poses) else -1
        index = st.view.pose_index
        self.playback.reset()
        # An uncached transfer is being solved: the source view waits for it, so that both poses
        # appear together (and the target as early as possible); a fallback timer bounds the wait.
        waiting = False
        if st.target is not None:
            if index < 0 or st.correspondence is None:
                self.playback.cancel_wanted()
                self.right.set_points(st.target.vertices)
                self._target_points_changed()
            else:
                waiting = not self.playback.show(index) and self.playback.active
        pair = self.playback.normals(index) if index >= 0 and st.correspondence is not None else None
        self.left.set_points(st.source.vertices if index < 0 else st.poses.vertices[index],
                             render=not waiting, normals=None if pair is None else pair[1])
        if waiting:
            self._source_render_timer.start(250)
        else:
            self._source_render_timer.stop()
        self.update_overlay()
        self.timeline.sync(index)
        if self.pose_combo.currentIndex() != index + 1:
            self.pose_combo.blockSignals(True)
            self.pose_combo.setCurrentIndex(index + 1)
            self.pose_combo.blockSignals(False)
        if index >= 0 and not self.timeline.playing:   # the timeline's label says it while playing
            name = st.poses.names[index]
            how = " (transferred onto the target)" if st.correspondence is not None else \
                " (solve the correspondence to transfer it)"
            self.statusBar().showMessage(f"pose {index + 1}/{len(st.poses)}: {name}{how}", 5000)

    # ------------------------------------------------ timeline, pins, check, export
    def _build_gui2_panels(self) -> None:
        """Timeline wiring (after the window's own state subscriptions, so these run later)."""
        for key in ("play", "frame_back", "frame_forward", "first_frame", "last_frame"):
            self.act[key].setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        st = self.state
        st.subscribe("meshes", self.timeline.meshes_changed)
        st.subscribe("meshes", self.timeline.inputs_changed)
        st.subscribe("correspondence", self.timeline.inputs_changed)
        self.playback.frameDrawn.connect(lambda i: self._target_points_changed())
        self.playback.frameDrawn.connect(lambda i: self._render_waiting_source())
        self.timeline.meshes_changed()
        self.pins_panel = PinsPanel(self)
        self.add_dock(self.pins_panel, "Pins", Qt.DockWidgetArea.LeftDockWidgetArea)
        st.subscribe("meshes", self.pins_panel.meshes_changed)
        self.pins.subscribe(self._pins_changed)
        self.pins_panel.meshes_changed()
        self.neutral_panel = NeutralPanel(self)
        self.add_dock(self.neutral_panel, "Neutral pose", Qt.DockWidgetArea.RightDockWidgetArea)
        self._tabified = False           # see showEvent
        self._asked_size = None

    def _tabify_docks(self) -> None:
        """Tabs beside the existing docks: stacking them would raise the window's minimum height."""
        self._tabified = True
        self.tabifyDockWidget(self.docks["Markers"], self.docks["Pins"])
        self.tabifyDockWidget(self.docks["Correspondence"], self.docks["Neutral pose"])
        self.docks["Markers"].raise_()
        self.docks["Correspondence"].raise_()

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
                self.resize(self._asked_size)
        super().showEvent(event)

    def _pins_changed(self) -> None:
        """A new pin set: one new factorization (on the worker), then the shown pose again."""
        self.state._other_dirty = True
        self.state.emit("dirty")
        if self.state.source is not None and self._shown["target"] is self.state.target:
            self.show_pose(self.state.view.pose_index)

    def _restore_pins(self, project, notes: list) -> None:
        from .playback import Pin

        tgt = self.state.target
        pins = [Pin.from_dict(p) for p in project.pins]
        bad = [p for p in pins if tgt is None or p.vertex >= tgt.n_vertices]
        if bad:
            notes.append(f"{len(bad)} pins skipped: beyond the target's vertices")
        self.pins.replace([p for p in pins if p not in bad])
        self.state.mark_clean()

    def export_dialog(self):
        """Open the export dialog (non-modal); returns it."""
        from .export_dialog import ExportDialog

        dialog = ExportDialog(self)
        dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose, False)
        self._export_dialog = dialog
        dialog.show()
        return dialog

    def _render_waiting_source(self) -> None:
        if self._source_render_timer.isActive():
            self._source_render_timer.stop()
            self.left.render()

    def _target_points_changed(self) -> None:
        """The target view's points moved (a frame, or the reference)."""
        pins = getattr(self, "pins_panel", None)
        if pins is not None:
            pins.update_positions()

    # ------------------------------------------------------------ screenshot
    def render_all(self) -> None:
        self.playback.flush()            # the shown pose's transfer, when it is being solved
        QtWidgets.QApplication.processEvents()
        self.refresh_markers_now()
        for view in self.views.values():
            view.canvas.draw()

    def grab_image(self) -> QtGui.QImage:
        """The whole window as an image. An image canvas paints its frame and labels as any widget
        does; a GL canvas's frame is read back from its render window and painted in."""
        self.render_all()
        pixmap = self.grab()
        image = pixmap.toImage().convertToFormat(QtGui.QImage.Format.Format_RGB888)
        ratio = pixmap.devicePixelRatio()
        painter = QtGui.QPainter(image)
        try:
            for view in self.views.values():
                if view.canvas.kind != "gl":
                    continue
                arr = view.image()
                top_left = view.widget.mapTo(self, QtCore.QPoint(0, 0))
                target = QtCore.QRectF(top_left.x() * ratio, top_left.y() * ratio,
                                       view.widget.width() * ratio, view.widget.height() * ratio)
                painter.drawImage(target, numpy_to_qimage(arr))
        finally:
            painter.end()
        return image

    def save_screenshot(self, path) -> Path:
        path = Path(path)
        image = self.grab_image()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.part.png")
        if not image.save(str(tmp), "PNG"):
            raise OSError(f"{path}: could not write the PNG")
        os.replace(tmp, path)
        self._status(f"screenshot saved to {path}")
        return path

    # ----------------------------------------------------------- recovery
    def offer_recovery(self) -> bool:
        """If an autosave of markers exists, offer to restore it; True when restored."""
        rec = self.autosave.read()
        if rec is None:
            return False
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(rec.get("time", 0)))
        answer = QtWidgets.QMessageBox.question(
            self, "Recover markers",
            f"{len(rec['markers'])} markers were autosaved at {when} and not saved since "
            f"(source {rec.get('source')}, target {rec.get('target')}).\nRecover them?",
            QtWidgets.QMessageBox.StandardButton.Yes | QtWidgets.QMessageBox.StandardButton.No)
        if answer != QtWidgets.QMessageBox.StandardButton.Yes:
            self.autosave.clear()
            return False

        def restore():
            st = self.state
            for side in SIDES:
                p = rec.get(side)
                mesh = st.mesh(side)
                if p and (mesh is None or mesh.path is None or Path(mesh.path).resolve() != Path(p).resolve()):
                    if Path(p).exists():
                        (self.load_source if side == "source" else self.load_target)(p)
            if st.source is not None and st.target is not None:
                from dtviewer.core.markers import Markers

                pairs = np.array([[m.source, m.target] for m in rec["markers"]], np.int64).reshape(-1, 2)
                Markers(pairs).validate(st.source.n_vertices, st.target.n_vertices, self.autosave.path)
            st.set_markers(rec["markers"], "recover markers")
            self._status(f"recovered {len(rec['markers'])} markers")
            return True

        return bool(self.guard("Recover markers", restore))

    # -------------------------------------------------------------- closing
    def maybe_save(self, why: str = "closing") -> bool:
        """Ask to save unsaved changes; False when the user cancels."""
        if not self.ask_on_close or not self.state.dirty:
            return True
        buttons = (QtWidgets.QMessageBox.StandardButton.Save | QtWidgets.QMessageBox.StandardButton.Discard
                   | QtWidgets.QMessageBox.StandardButton.Cancel)
        answer = QtWidgets.QMessageBox.question(self, "Unsaved changes",
                                                f"The project has unsaved changes. Save them before {why}?",
                                                buttons)
        if answer == QtWidgets.QMessageBox.StandardButton.Cancel:
            return False
        if answer == QtWidgets.QMessageBox.StandardButton.Save:
            return bool(self.guard("Save project", self.save_project_action))
        return True

    def closeEvent(self, event) -> None:  # noqa: N802
        if not self.maybe_save():
            event.ignore()
            return
        self.shutdown()
        event.accept()

    def shutdown(self) -> None:
        """Stop jobs, clear the autosave (this is a clean exit) and close the VTK views."""
        if getattr(self, "_shut", False):
            return
        self._shut = True
        self._autosave_timer.stop()
        self._markers_timer.stop()
        self.corr_panel.shutdown()
        self.timeline.pause()
        self.playback.shutdown()
        self.neutral_panel.shutdown()
        Job.shutdown_all()               # superseded checks, exports, distance maps still running
        self.autosave.clear()
        for view in self.views.values():
            view.close_view()


GUIDE = """Markers: click a vertex on the source, then its partner on the target (or the other way round).
A click picks; a drag rotates. Esc cancels a pending pick.
Select a row in the marker table to highlight the pair; double-click a vertex cell (or use
Markers > Re-pick) to move that end. Del deletes, Ctrl+Z / Ctrl+Shift+Z undo and redo.
Markers > Mirror adds the mirrored partner of the selected markers (meshes symmetric about a plane).

Correspondence: Ctrl+R solves (at least 3 markers); the deformed source is drawn over the target while it
converges. Alt+1..4 switch the colouring: plain, colour field, fit heatmap, unmatched triangles.
PgUp / PgDown step through the source poses (transferred onto the target once solved).
Ctrl+L links the two cameras. Ctrl+S saves the project (paths, markers, correspondence, view)."""
