"""Every command of the viewer, declared once as data.

:data:`ACTIONS` is the one table: each :class:`Action` has an id, a label, a shortcut, the menu it
sits in (``"View/Timeline"`` for a submenu), and either a ``handler`` (the name of a method of the
window's controller, called with ``args``) or a view-setting ``field`` of the document model
(:class:`~dtviewer.app.state.ViewSettings`): a checkable toggle for a bool field, a radio item for
``field == value``.  Bound toggles follow the model by themselves (the model's ``view`` event
updates them), so menus, toolbar and panels never disagree.  From the table:

- :func:`build` makes the ``QAction`` objects, :func:`build_menus` the menu bar (in table order,
  ``SEPARATOR`` rows between groups, named placeholders for the dynamic submenus), and
  :func:`build_toolbar` the toolbar (``toolbar=True`` rows);
- every command first commits the edits typed but not yet committed in the window's boxes
  (:func:`commit_pending_edits`), so Save, Export, Solve and Quit take what the boxes show;
- :func:`guide_text` is the F1 quick guide and :func:`key_table` the README's key table (a test
  checks that the README holds exactly that table).

To add a command: add a row here (and a handler method on the window if it is not a model field).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .state import COLOR_MODES, LABEL_MODES, LABELS_ALL_UP_TO, MIRROR_AXES


@dataclass(frozen=True)
class Action:
    id: str
    label: str
    shortcut: str = ""
    menu: str = ""                 # "File", "View/Timeline", ...; "" for none (toolbar or keys only)
    handler: str = ""              # method of the window's controller
    args: tuple = ()
    field: str = ""                # a ViewSettings field: toggle (bool) or radio (value)
    value: object = None
    toolbar: bool = False
    tip: str = ""
    keys: str = ""                 # the key table row this action belongs to ("" for its own)
    doc: str = ""                  # what the key does, for the guide and the README key table
    enabled: str = ""              # a rule of ENABLED_WHEN: the action is enabled only when it holds

    @property
    def window_only(self) -> bool:
        """Whether the shortcut acts only while the main window (or one of its floating docks) is the
        active window: every shortcut without Ctrl, Alt or Meta (a key alone, or Shift and a key).
        Such a key means something else in a dialog (Esc closes it, Del and letters edit its text,
        Space presses its button) or nothing there (A, F, 1 in the quick guide), and never reaches
        the main window's views, markers or timeline from it (F1 too: the guide is opened from the
        main window).  The others (Ctrl+S, Ctrl+Z, Ctrl+Q) act from any window of the viewer."""
        return bool(self.shortcut) and not {"Ctrl", "Alt", "Meta"} & set(self.shortcut.split("+")[:-1])


SEPARATOR = "-"


def _sep(menu: str) -> Action:
    return Action(id=f"{SEPARATOR}{menu}", label="", menu=menu)


def _submenu(menu: str, name: str) -> Action:
    return Action(id=f"@{name}", label="", menu=menu)


_LABEL_LABELS = {"auto": f"&Automatic (all up to {LABELS_ALL_UP_TO} markers, then selected and hovered)",
                 "all": "A&ll markers", "selected": "&Selected and hovered marker", "none": "&None"}

_COLOR_LABELS = {"plain": "Plain", "field": "Colour field (source -> matched target)",
                 "heatmap": "Fit distance heatmap", "unmatched": "Unmatched triangles"}

#: When an action can work, from the document model (:class:`~dtviewer.app.state.AppState`): an
#: action naming a rule (``enabled=``) is disabled while it does not hold, updated on every model
#: event, so an empty window offers nothing that cannot act (Undo with nothing to undo, Solve
#: without meshes, Play without poses, F2 / F / Shift+F without a selected marker, Build rig
#: without a correspondence the blendshapes could go through).  A disabled action's shortcut does
#: nothing.  :data:`ENABLED_WHILE` holds the rules of the window's own work (Cancel solve while a
#: solve runs).
ENABLED_WHEN = {
    "any mesh": lambda st: st.source is not None or st.target is not None,
    "source": lambda st: st.source is not None,
    "target": lambda st: st.target is not None,
    "meshes": lambda st: st.source is not None and st.target is not None,
    "markers": lambda st: st.source is not None and st.target is not None and bool(st.markers),
    "selected": lambda st: st.selected is not None,
    "undo": lambda st: st.undo_stack.can_undo,
    "redo": lambda st: st.undo_stack.can_redo,
    "poses": lambda st: st.poses is not None and len(st.poses) > 0,
    "correspondence": lambda st: st.correspondence is not None,
    "transfer": lambda st: st.correspondence is not None and st.poses is not None and len(st.poses) > 0,
    # a rig is built through the correspondence, or without one between meshes of one topology
    "rig build": lambda st: st.source is not None and st.target is not None and (
        st.correspondence is not None or (st.source.faces.shape == st.target.faces.shape
                                          and np.array_equal(st.source.faces, st.target.faces))),
}

#: Rules on the window's work rather than the model: ``rule -> (holds(window), the signals after
#: which it is checked again, from the window)``.
ENABLED_WHILE = {
    "solving": (lambda w: w.corr_panel.running, lambda w: (w.corr_panel.solver.busyChanged,)),
}

ACTIONS: tuple[Action, ...] = (
    Action("open_project", "&Open project...", "Ctrl+O", "File", "open_project_dialog",
           keys="project", doc="open project"),
    Action("save_project", "&Save project", "Ctrl+S", "File", "save_project_action", keys="project", doc="save", enabled="any mesh"),
    Action("save_project_as", "Save project &as...", "Ctrl+Shift+S", "File", "save_project_dialog",
           keys="project", doc="save as", enabled="any mesh"),
    _submenu("File", "recent"),
    _sep("File"),
    Action("load_source", "Load &source...", "Ctrl+1", "File", "open_dialog", ("source",), keys="load",
           doc="load source"),
    Action("load_poses", "Load source &poses (files or .npz)...", "Ctrl+2", "File", "open_dialog", ("poses",),
           keys="load", doc="source poses", enabled="source"),
    Action("load_pose_folder", "Load source poses (&folder)...", "", "File", "open_dialog", ("pose_folder",), enabled="source"),
    Action("load_target", "Load &target...", "Ctrl+3", "File", "open_dialog", ("target",), keys="load",
           doc="target"),
    Action("load_rig", "Load target &rig (.npz or folder)...", "", "File", "load_rig_dialog",
           tip="drive the target's blendshape rig on the timeline (rig mode)", enabled="target"),
    Action("build_rig", "&Build target rig from a source rig...", "", "File", "build_rig_dialog",
           tip="transfer each source blendshape onto the target (the paper's Figure 7)", enabled="rig build"),
    _submenu("File", "demo"),
    _sep("File"),
    Action("export", "&Export transferred sequence...", "Ctrl+E", "File", "export_dialog",
           doc="export the transferred sequence", enabled="transfer"),
    Action("screenshot", "Save screens&hot...", "", "File", "open_dialog", ("screenshot",), enabled="any mesh"),
    Action("quit", "&Quit", "Ctrl+Q", "File", "close", keys="quit", doc="quit"),
    Action("undo", "&Undo", "Ctrl+Z", "Edit", "undo", keys="undo", doc="undo", enabled="undo"),
    Action("redo", "&Redo", "Ctrl+Shift+Z", "Edit", "redo", keys="undo", doc="redo", enabled="redo"),
    _sep("Edit"),
    Action("delete", "&Delete marker", "Del", "Edit", "delete_selected", keys="delete", doc="delete marker", enabled="selected"),
    Action("cancel_pick", "Cancel", "Esc", "Edit", "cancel_pick", keys="delete",
           doc="cancel a drag or a pending pick (else deselect)"),
    Action("rename", "Re&name marker", "F2", "Edit", "rename_selected", keys="rename",
           doc="rename the selected marker (or double-click it)", enabled="selected"),
    Action("link", "&Link cameras", "Ctrl+L", "View", field="link_cameras", toolbar=True, keys="camera",
           doc="link cameras"),
    Action("reset", "&Reset cameras", "Ctrl+0", "View", "reset_cameras", keys="camera", doc="reset cameras", enabled="any mesh"),
    Action("center", "&Centre on selected marker", "F", "View", "center_selected", keys="camera",
           doc="centre on the selected marker", enabled="selected"),
    Action("center_on_selection", "Centre cameras on the selected &marker", "", "View",
           field="center_on_selection",
           tip="selecting a row of the marker table centres both cameras on it (a click in a view never "
               "moves the camera)"),
    Action("view_front", "&Front view", "1", "View/Camera", "view_preset", ("front",), keys="presets",
           doc="front", enabled="any mesh"),
    Action("view_side", "&Side view", "3", "View/Camera", "view_preset", ("side",), keys="presets", doc="side", enabled="any mesh"),
    Action("view_top", "&Top view", "7", "View/Camera", "view_preset", ("top",), keys="presets",
           doc="top view", enabled="any mesh"),
    Action("frame_all", "Frame &all", "A", "View/Camera", "frame_all", keys="presets",
           doc="frame all (as posed now)", enabled="any mesh"),
    Action("frame_selected", "Frame s&elected", "Shift+F", "View/Camera", "frame_selected", keys="presets",
           doc="frame the selected marker", enabled="selected"),
    _sep("View"),
    Action("show_markers", "Show &markers", "M", "View", field="show_markers", keys="show", doc="markers"),
    Action("cycle_labels", "Next label mode", "Shift+M", "View/Labels", "cycle_labels", keys="show",
           doc="label mode"),
    *(Action(f"labels_{mode}", _LABEL_LABELS[mode], "", "View/Labels", field="label_mode", value=mode)
      for mode in LABEL_MODES),
    Action("show_deformed", "Show &deformed source over target", "D", "View", field="show_deformed",
           keys="show", doc="deformed source overlay"),
    Action("smooth", "&Smooth shading", "", "View", field="smooth_shading"),
    Action("cull", "Hide &back faces of closed meshes", "", "View", field="cull_back_faces",
           tip="Closed surfaces only: their back faces cannot be seen from outside, and skipping them "
               "makes each frame about a third cheaper under software OpenGL. Turn off to look inside "
               "a closed mesh."),
    _sep("View"),
    *(Action(f"color_{mode}", _COLOR_LABELS[mode], f"Alt+{i}", "View", field="color_mode", value=mode,
             keys="colour", doc=mode) for i, mode in enumerate(COLOR_MODES, start=1)),
    _sep("View"),
    Action("prev_pose", "&Previous pose", "PgUp", "View", "step_pose", (-1,), keys="pose", doc="previous", enabled="poses"),
    Action("next_pose", "&Next pose", "PgDown", "View", "step_pose", (1,), keys="pose", doc="next pose", enabled="poses"),
    Action("play", "&Play / pause", "Space", "View/Timeline", "timeline_play", keys="timeline",
           doc="play / pause", enabled="poses"),
    Action("frame_back", "Step &back", "Left", "View/Timeline", "timeline_step", (-1,), keys="timeline",
           doc="step", enabled="poses"),
    Action("frame_forward", "Step &forward", "Right", "View/Timeline", "timeline_step", (1,), keys="timeline", enabled="poses"),
    Action("first_frame", "&First pose", "Home", "View/Timeline", "timeline_go", (0,), keys="timeline",
           doc="first / last pose (timeline)", enabled="poses"),
    Action("last_frame", "&Last pose", "End", "View/Timeline", "timeline_go", (-1,), keys="timeline", enabled="poses"),
    Action("ghost", "&Ghost target reference", "", "View/Timeline", field="ghost_target",
           tip="draw the target reference translucent under the transferred pose"),
    _submenu("View", "panels"),
    Action("load_markers", "&Load markers...", "Ctrl+Shift+O", "Markers", "open_dialog", ("markers",),
           keys="marker files", doc="load", enabled="meshes"),
    Action("save_markers", "&Save markers...", "Ctrl+Shift+E", "Markers", "open_dialog", ("save_markers",),
           keys="marker files", doc="save markers", enabled="markers"),
    _sep("Markers"),
    Action("mirror", "&Mirror selected markers", "Ctrl+Shift+M", "Markers", "mirror_selected",
           tip="create the mirrored partner on both meshes (all markers when none selected)",
           doc="mirror markers", enabled="markers"),
    Action("repick_source", "Re-pick &source end", "Ctrl+Shift+1", "Markers", "repick", ("source",),
           keys="repick", doc="re-pick the source", enabled="selected"),
    Action("repick_target", "Re-pick &target end", "Ctrl+Shift+3", "Markers", "repick", ("target",),
           keys="repick", doc="target end", enabled="selected"),
    _sep("Markers"),
    *(Action(f"mirror_{axis}", "Mirror plane: automatic" if axis == "auto" else f"Mirror plane: {axis}",
             "", "Markers", field="mirror_axis", value=axis) for axis in MIRROR_AXES),
    Action("solve", "&Solve", "Ctrl+R", "Correspondence", "solve", toolbar=True, keys="solve", doc="solve",
           tip="compute the triangle map from the markers", enabled="meshes"),
    Action("cancel_solve", "&Cancel solve", "Ctrl+.", "Correspondence", "cancel_solve", keys="solve",
           doc="cancel", enabled="solving"),
    _sep("Correspondence"),
    Action("load_corr", "&Load correspondence...", "", "Correspondence", "open_dialog", ("correspondence",), enabled="meshes"),
    Action("save_corr", "Sa&ve correspondence...", "", "Correspondence", "open_dialog", ("save_correspondence",), enabled="correspondence"),
    Action("guide", "&Quick guide", "F1", "Help", "show_guide", keys="help", doc="quick guide"),
    Action("about", "&About dtviewer", "", "Help", "show_about"),
)

MENUS = ("File", "Edit", "View", "Markers", "Correspondence", "Help")
BY_ID = {a.id: a for a in ACTIONS if a.label}

# The key table's rows, in the README's order; each row joins the shortcuts and docs of its actions.
KEY_ROWS = ("project", "load", "undo", "delete", "rename", "mirror", "repick", "marker files", "solve",
            "colour", "show", "camera", "presets", "pose", "timeline", "export", "help", "quit")


def _row_of(a: Action) -> str:
    return a.keys or a.id


_COMMA_ROWS = ("delete", "show", "camera", "presets", "timeline")


def key_rows() -> list[tuple[str, str]]:
    """``(keys, what they do)`` per row of the key table, from :data:`ACTIONS`. Within a row, an
    action without ``doc`` joins the previous one's keys ("Left / Right": step)."""
    rows = []
    for row in KEY_ROWS:
        items = [a for a in ACTIONS if a.label and a.shortcut and _row_of(a) == row]
        if row == "colour":
            rows.append((f"{items[0].shortcut}…{items[-1].shortcut.split('+')[-1]}",
                         "colouring: " + ", ".join(a.doc for a in items)))
            continue
        groups: list[list[Action]] = []
        for a in items:
            if a.doc or not groups:
                groups.append([a])
            else:
                groups[-1].append(a)
        sep = ", " if row in _COMMA_ROWS else " / "
        rows.append((sep.join(" / ".join(a.shortcut for a in g) for g in groups),
                     sep.join(g[0].doc for g in groups)))
    return rows


def key_table() -> str:
    """The README's key table (markdown)."""
    lines = ["| keys | action |", "| --- | --- |"]
    lines += [f"| {k} | {w} |" for k, w in key_rows()]
    return "\n".join(lines)


def unlisted_shortcuts() -> list[str]:
    """Action ids with a shortcut that no key-table row shows (the test keeps this empty)."""
    return [a.id for a in ACTIONS if a.label and a.shortcut and _row_of(a) not in KEY_ROWS]


#: The F1 guide: one paragraph per topic, each a single line (the dialog wraps them).
GUIDE = (
    ("Markers", "Hover a mesh: a white ring shows the vertex a click would pick (the visible vertex "
                "nearest the cursor). Click a vertex on one mesh, then its partner on the other; a drag "
                "rotates the view, the wheel zooms. Click a marker to select it: both ends and its row "
                "in the table light up, and the camera stays where it is. Drag a marker to move that end "
                "to another vertex; Delete removes the selected marker, Esc cancels a drag or a half-made "
                "pair. Double-click a marker (in a view or in the table) or press F2 to name it. Markers > "
                "Mirror adds the mirrored partner of the selected markers, skipping (and saying so) any "
                "that would land on a vertex already used. View > Labels shows every marker's number, "
                "only the selected and hovered one's name, or none; above "
                f"{LABELS_ALL_UP_TO} markers it switches to selected and hovered by itself."),
    ("Cameras", "Selecting a row of the marker table (or pressing F) centres the cameras on that marker; "
                "1, 3 and 7 look from the front, the side and the top, A frames the meshes as they are "
                "posed now, Shift+F comes close to the selected marker."),
    ("Correspondence", "Solve (Ctrl+R) needs at least 3 markers. It ends with a verdict in words and the "
                       "regions that fit worst, each with a button that centres the cameras on it: add "
                       "markers there and solve again. The heatmap colours both meshes by their distance "
                       "to each other, on an absolute scale (the bar in each view). When the markers or "
                       "meshes change, the result is out of date until you solve again."),
    ("Timeline", "The Timeline dock plays the source poses and their transfer onto the target: Space "
                 "plays and pauses, Left and Right step, Home and End jump to the first and the last "
                 "frame. Frames are numbered from 1; the slider's first stop is the source reference. "
                 "Frames are solved when asked for and cached in the background."),
    ("Export", "File > Export (Ctrl+E) writes the transferred frames (OBJ, PLY, NPZ, GLB, USD) with a "
               "manifest, into a folder named after the target next to the project; nothing is "
               "overwritten without asking, and Cancel leaves the folder as it was."),
    ("Pins", "Shift+click the target (or tick Pin mode) to hold a vertex while the poses play."),
)


def guide_text() -> str:
    """The F1 quick guide: a paragraph per topic (no line breaks inside one), then every key."""
    return "\n\n".join(f"{title}: {text}" for title, text in GUIDE) + "\n\nKeys:\n" + \
        "\n".join(f"  {k}:  {w}" for k, w in key_rows())


def guide_html() -> str:
    """The guide as HTML for the F1 dialog."""
    from html import escape

    parts = [f"<p><b>{escape(title)}.</b> {escape(text)}</p>" for title, text in GUIDE]
    rows = "".join(f"<tr><td style='padding-right:12px'><b>{escape(k)}</b></td><td>{escape(w)}</td></tr>"
                   for k, w in key_rows())
    return "".join(parts) + f"<p><b>Keys</b></p><table>{rows}</table>"


# ---------------------------------------------------------------------------
# Qt: actions, menus, toolbar


def _pending(box) -> bool:
    """Whether the spin box's text is not its value's (typed, not committed yet)."""
    return box.cleanText() != box.textFromValue(box.value())


def commit_pending_edits(widget) -> int:
    """Commit every edit typed into a box of ``widget``'s window (its top-level ancestor: the main
    window, with its docks and dialogs) but not committed yet, as Enter would: a
    spin box takes its text as its value (``valueChanged`` when it differs) and emits
    ``editingFinished``; a line edit the user changed emits ``editingFinished``.  A box that
    commits on Enter or on leaving it (keyboard tracking off, ``editingFinished``) otherwise keeps
    the model's old value while showing the new one, and focus-out cannot be relied on (no focus
    change without a window manager, or while the window closes).  Returns how many were committed."""
    from PySide6 import QtWidgets

    if widget is None:
        return 0
    root = widget
    while root.parentWidget() is not None:
        root = root.parentWidget()
    n = 0
    # a table cell's open editor (a marker's name after F2): committed through its delegate, as
    # Enter does; its line edit's editingFinished reaches no one
    for view in root.findChildren(QtWidgets.QAbstractItemView):
        index = view.currentIndex()
        editor = view.indexWidget(index) if index.isValid() else None
        if isinstance(editor, QtWidgets.QLineEdit) and editor.isModified():
            delegate = view.itemDelegateForIndex(index)
            delegate.commitData.emit(editor)
            delegate.closeEditor.emit(editor, QtWidgets.QAbstractItemDelegate.EndEditHint.NoHint)
            n += 1
    for box in root.findChildren(QtWidgets.QAbstractSpinBox):
        if box.signalsBlocked() or not isinstance(box, (QtWidgets.QSpinBox, QtWidgets.QDoubleSpinBox)) \
                or not _pending(box):
            continue
        box.interpretText()
        box.editingFinished.emit()
        n += 1
    for edit in root.findChildren(QtWidgets.QLineEdit):
        if edit.signalsBlocked() or not edit.isModified() or isinstance(edit.parent(), QtWidgets.QAbstractSpinBox):
            continue
        edit.setModified(False)
        edit.editingFinished.emit()
        n += 1
    return n


def freeze_edits(root) -> None:
    """The boxes under ``root`` emit nothing any more (the window is closing: a text committed
    when the focus leaves it as the views close must not change the model or start work)."""
    from PySide6 import QtWidgets

    for box in root.findChildren(QtWidgets.QAbstractSpinBox) + root.findChildren(QtWidgets.QLineEdit):
        box.blockSignals(True)


def build(window, controller, state, guard) -> dict:
    """QActions for every row of :data:`ACTIONS` (by id). ``guard(title, fn, *args)`` runs handlers."""
    from PySide6 import QtGui
    from PySide6.QtCore import Qt

    acts: dict[str, QtGui.QAction] = {}
    groups: dict[str, QtGui.QActionGroup] = {}
    for a in ACTIONS:
        if not a.label:
            continue
        act = QtGui.QAction(a.label, window)
        if a.shortcut:
            act.setShortcut(QtGui.QKeySequence(a.shortcut))
            act.setShortcutContext(Qt.ShortcutContext.WindowShortcut if a.window_only
                                   else Qt.ShortcutContext.ApplicationShortcut)
        if a.tip:
            act.setStatusTip(a.tip)
            act.setToolTip(a.tip)
        title = a.label.replace("&", "").rstrip(".")
        if a.field:
            act.setCheckable(True)
            if a.value is None:
                act.setChecked(bool(getattr(state.view, a.field)))
                act.toggled.connect(lambda on, f=a.field, t=title: (commit_pending_edits(window),
                                                                     guard(t, state.set_view, **{f: on})))
            else:
                group = groups.setdefault(a.field, QtGui.QActionGroup(window))
                group.addAction(act)
                act.setChecked(getattr(state.view, a.field) == a.value)
                act.triggered.connect(lambda *_, f=a.field, v=a.value, t=title: (
                    commit_pending_edits(window), guard(t, state.set_view, **{f: v})))
        else:
            act.triggered.connect(lambda *_, h=a.handler, args=a.args, t=title:
                                  (commit_pending_edits(window), guard(t, getattr(controller, h), *args)))
        acts[a.id] = act

    def sync(name: str) -> None:
        for a in ACTIONS:
            if a.field == name and a.id in acts:
                want = bool(getattr(state.view, name)) if a.value is None else getattr(state.view, name) == a.value
                if acts[a.id].isChecked() != want:
                    acts[a.id].blockSignals(True)
                    acts[a.id].setChecked(want)
                    acts[a.id].blockSignals(False)

    state.events.view.connect(sync)
    window._sync_actions = sync          # kept alive with the window (psygnal holds callbacks weakly)

    def update_enabled(*_) -> None:
        for a in ACTIONS:
            if a.enabled and a.id in acts:
                holds = ENABLED_WHILE[a.enabled][0](controller) if a.enabled in ENABLED_WHILE else \
                    ENABLED_WHEN[a.enabled](state)
                acts[a.id].setEnabled(bool(holds))

    ev = state.events
    for signal in (ev.meshes, ev.markers, ev.selection, ev.pins, ev.transfer, ev.solve_settings,
                   ev.correspondence, ev.results, ev.pose, ev.rig, ev.dirty, ev.new_session):
        signal.connect(update_enabled)
    for _, signals in ENABLED_WHILE.values():
        for signal in signals(controller):
            signal.connect(update_enabled)
    window._update_enabled = update_enabled
    update_enabled()
    return acts


def build_menus(menubar, acts: dict) -> dict:
    """The menu bar from the table; returns ``{"File": QMenu, ..., "@recent": QMenu, ...}``."""
    menus: dict[str, object] = {}

    def menu(path: str):
        if path not in menus:
            parent, _, name = path.rpartition("/")
            container = menu(parent) if parent else menubar
            menus[path] = container.addMenu("&" + name if not parent else "&" + name)
        return menus[path]

    for top in MENUS:
        menu(top)
    names = {"recent": "Open &recent", "demo": "Open &demo", "panels": "&Panels"}
    for a in ACTIONS:
        if not a.menu:
            continue
        m = menu(a.menu)
        if a.id.startswith(SEPARATOR):
            m.addSeparator()
        elif a.id.startswith("@"):
            menus[a.id] = m.addMenu(names[a.id[1:]])
        else:
            m.addAction(acts[a.id])
    return menus


def toolbar_actions() -> list[str]:
    return [a.id for a in ACTIONS if a.toolbar]
