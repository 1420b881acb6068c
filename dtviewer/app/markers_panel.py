"""The marker table: id, name (editable), source vertex, target vertex.

A thin view of :class:`dtviewer.app.state.AppState`: every edit goes through
the state (and so through undo/redo); the table is rebuilt on its events.  The buttons emit
signals (``deleteRequested``, ``mirrorRequested``, ``repickRequested(side)``) the window wires to
its actions.  Selecting a row (the user's choice, not a pick in a view) emits ``centerRequested``
when the model's ``center_on_selection`` is on: only then do the cameras move.  A name is edited
by a double click on it, F2 (the window's action, :meth:`MarkersPanel.edit_name`) or a second click
on a selected row; the name column takes the room the names need (the window widens the dock to
:meth:`MarkersPanel.wanted_width`), and a cut name shows whole in its tooltip.  :meth:`warn` shows
the notes of an edit that skipped something (a mirror landing on a marker) in the panel.

An edit that keeps the rows (a rename, a moved end) updates the cells in place: resetting the table
while its editor commits would destroy the editor under Qt, which then complains that
``commitData`` was called with an editor that does not belong to this view.
"""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from .state import AppState

COLUMNS = ("id", "name", "source", "target")


class MarkerModel(QtCore.QAbstractTableModel):
    def __init__(self, state: AppState, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.on_error = None     # callable(exception) for refused edits
        self._ids: list[int] = []

    def rowCount(self, parent=QtCore.QModelIndex()) -> int:  # noqa: N802
        return 0 if parent.isValid() else len(self.state.markers)

    def columnCount(self, parent=QtCore.QModelIndex()) -> int:  # noqa: N802
        return len(COLUMNS)

    def headerData(self, section, orientation, role=Qt.ItemDataRole.DisplayRole):  # noqa: N802
        if role == Qt.ItemDataRole.DisplayRole and orientation == Qt.Orientation.Horizontal:
            return COLUMNS[section]
        return None

    def data(self, index, role=Qt.ItemDataRole.DisplayRole):
        if not index.isValid() or index.row() >= len(self.state.markers):
            return None
        m = self.state.markers[index.row()]
        if role in (Qt.ItemDataRole.DisplayRole, Qt.ItemDataRole.EditRole):
            return (m.id, m.name, m.source, m.target)[index.column()]
        if role == Qt.ItemDataRole.ToolTipRole:
            if index.column() in (2, 3):
                return "double-click to re-pick this end on its mesh (or drag the marker in the view)"
            if index.column() == 1:
                return (m.name + "\n" if m.name else "") + "double-click or F2 to rename"
        return None

    def flags(self, index):
        base = super().flags(index)
        if index.column() == 1:
            return base | Qt.ItemFlag.ItemIsEditable
        return base

    def setData(self, index, value, role=Qt.ItemDataRole.EditRole) -> bool:  # noqa: N802
        if role != Qt.ItemDataRole.EditRole or index.column() != 1:
            return False
        m = self.state.markers[index.row()]
        self.state.rename_marker(m.id, str(value))
        return True

    def reset(self) -> None:
        """Follow the model: the same rows (a rename, a moved end) only change their cells, so an
        open editor stays valid; a new set of rows resets the table."""
        ids = [m.id for m in self.state.markers]
        if ids == self._ids and ids:
            self.dataChanged.emit(self.index(0, 0), self.index(len(ids) - 1, len(COLUMNS) - 1))
            return
        self._ids = ids
        self.beginResetModel()
        self.endResetModel()


class MarkersPanel(QtWidgets.QWidget):
    """Marker table with Delete, Re-pick, Mirror and Centre controls."""

    deleteRequested = QtCore.Signal()
    mirrorRequested = QtCore.Signal()
    repickRequested = QtCore.Signal(str)
    centerRequested = QtCore.Signal()       # the user selected a row: centre the cameras on it
    renameRequested = QtCore.Signal()
    failed = QtCore.Signal(str, object)

    def __init__(self, state: AppState, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.model = MarkerModel(state, self)
        self.table = QtWidgets.QTableView(self)
        self.table.setModel(self.model)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.ExtendedSelection)
        self.table.verticalHeader().setVisible(False)
        self.table.verticalHeader().setDefaultSectionSize(22)
        self.table.setWordWrap(False)
        self.table.setMinimumWidth(240)
        self.table.setMinimumHeight(80)
        header = self.table.horizontalHeader()
        header.setStretchLastSection(False)
        for col in (0, 2, 3):
            header.setSectionResizeMode(col, QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(1, QtWidgets.QHeaderView.ResizeMode.Stretch)
        self.table.setTextElideMode(Qt.TextElideMode.ElideMiddle)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.DoubleClicked
                                   | QtWidgets.QAbstractItemView.EditTrigger.EditKeyPressed
                                   | QtWidgets.QAbstractItemView.EditTrigger.SelectedClicked)
        self.table.doubleClicked.connect(self._double_clicked)
        self.center = QtWidgets.QCheckBox("Centre cameras on the row selected")
        self.center.setToolTip("selecting a row centres both cameras on that marker; a click in a view "
                               "never moves the camera")
        self.center.setChecked(state.view.center_on_selection)
        self.center.toggled.connect(lambda on: state.set_view(center_on_selection=on))
        self.delete_button = QtWidgets.QPushButton("Delete")
        self.repick_source = QtWidgets.QPushButton("Re-pick source")
        self.repick_target = QtWidgets.QPushButton("Re-pick target")
        self.mirror_button = QtWidgets.QPushButton("Mirror")
        self.mirror_button.setToolTip("add the mirrored partner of the selected markers "
                                      "(all markers when none is selected)")
        self.info = QtWidgets.QLabel()
        self.info.setWordWrap(True)
        self.warning = QtWidgets.QLabel()
        self.warning.setWordWrap(True)
        self.warning.setStyleSheet("color: #d9822b;")
        self.warning.setVisible(False)
        buttons = QtWidgets.QGridLayout()
        buttons.addWidget(self.delete_button, 0, 0)
        buttons.addWidget(self.mirror_button, 0, 1)
        buttons.addWidget(self.repick_source, 1, 0)
        buttons.addWidget(self.repick_target, 1, 1)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.table, 1)
        layout.addLayout(buttons)
        layout.addWidget(self.center)
        layout.addWidget(self.warning)
        layout.addWidget(self.info)
        self._syncing = False
        self.table.selectionModel().selectionChanged.connect(self._selection_changed)
        self.delete_button.clicked.connect(self.deleteRequested)
        self.mirror_button.clicked.connect(self.mirrorRequested)
        self.repick_source.clicked.connect(lambda: self.repickRequested.emit("source"))
        self.repick_target.clicked.connect(lambda: self.repickRequested.emit("target"))
        ev = state.events
        ev.markers.connect(self.refresh)
        ev.selection.connect(self._selection_event)
        ev.pending.connect(self._update_info)
        ev.view.connect(self._view_changed)
        self.refresh()

    def _view_changed(self, name: str) -> None:
        if name == "center_on_selection" and self.center.isChecked() != self.state.view.center_on_selection:
            self.center.blockSignals(True)
            self.center.setChecked(self.state.view.center_on_selection)
            self.center.blockSignals(False)

    # -- state -> widget ------------------------------------------------------
    def refresh(self) -> None:
        self._syncing = True
        try:
            self.model.reset()
        finally:
            self._syncing = False
        self.warning.setVisible(False)
        self._sync_selection()
        self._update_info()

    def wanted_width(self) -> int:
        """The panel width at which every name fits its column (capped at 480 pixels)."""
        fm = self.table.fontMetrics()
        longest = max((fm.horizontalAdvance(m.name) for m in self.state.markers), default=0)
        header = self.table.horizontalHeader()
        others = sum(header.sectionSize(c) for c in (0, 2, 3))
        scroll = self.table.verticalScrollBar().sizeHint().width()
        return min(480, longest + 24 + others + scroll + 16)

    def edit_name(self, marker_id: int) -> None:
        """Open the name editor of marker ``marker_id`` (F2)."""
        row = self.state.row_of(marker_id)
        index = self.model.index(row, 1)
        self.table.setFocus()
        self.table.scrollTo(index)
        self.table.setCurrentIndex(index)
        self.table.edit(index)

    def warn(self, notes) -> None:
        """Show ``notes`` (what an edit skipped and why) in the panel until the next edit; none hides it."""
        notes = list(notes)
        self.warning.setText("\n".join(notes[:4] + ([f"... and {len(notes) - 4} more"] if len(notes) > 4 else [])))
        self.warning.setVisible(bool(notes))

    def _selection_event(self) -> None:
        """The model's selection changed: one made elsewhere (a click on a marker in a view) is the
        table's whole selection, so Del removes what the views and the status line show; the
        table's own (rows picked with Shift or Ctrl) is left as it is."""
        self._sync_selection(only=not self._selecting)

    def select_only(self) -> None:
        """The model's selected marker becomes the table's whole selection (a click on the marker
        already selected in the model, which changes no selection, still drops the other rows)."""
        self._sync_selection(only=True)

    _selecting = False                    # the table is telling the model its selection

    def _sync_selection(self, only: bool = False) -> None:
        self._syncing = True
        try:
            sel = self.table.selectionModel()
            if self.state.selected is None:
                sel.clearSelection()
            else:
                row = self.state.row_of(self.state.selected)
                current = {i.row() for i in sel.selectedRows()}
                if row not in current or (only and current != {row}):
                    sel.select(self.model.index(row, 0),
                               QtCore.QItemSelectionModel.SelectionFlag.ClearAndSelect
                               | QtCore.QItemSelectionModel.SelectionFlag.Rows)
                self.table.scrollTo(self.model.index(row, 0))
        finally:
            self._syncing = False
        has = self.state.selected is not None
        for b in (self.repick_source, self.repick_target):
            b.setEnabled(has)
        self.delete_button.setEnabled(bool(self.selected_ids()))
        # Mirror works on markers of two loaded meshes (the Mirror action's rule)
        st = self.state
        self.mirror_button.setEnabled(bool(st.markers) and st.source is not None and st.target is not None)

    def _update_info(self) -> None:
        st = self.state
        if st.repick is not None:
            text = f"Click the {st.repick[1]} mesh to move marker {st.repick[0]} (Esc cancels)."
        elif st.pending is not None:
            other = "target" if st.pending[0] == "source" else "source"
            text = f"Pending: {st.pending[0]} vertex {st.pending[1]}; click its partner on the {other}."
        else:
            text = (f"{len(st.markers)} markers. Click a vertex on one mesh, then its partner on the other; "
                    "click a marker to select it, drag it to move it.")
        self.info.setText(text)

    # -- widget -> state ------------------------------------------------------
    def selected_ids(self) -> list[int]:
        rows = sorted({i.row() for i in self.table.selectionModel().selectedRows()})
        return [self.state.markers[r].id for r in rows if r < len(self.state.markers)]

    def _selection_changed(self, *_):
        if self._syncing:
            return
        ids = self.selected_ids()
        self.delete_button.setEnabled(bool(ids))
        self._selecting = True
        try:
            self.state.select(ids[-1] if ids else None)
        finally:
            self._selecting = False
        if ids and self.state.view.center_on_selection:
            self.centerRequested.emit()

    def _double_clicked(self, index) -> None:
        if index.column() in (2, 3):
            m = self.state.markers[index.row()]
            try:
                self.state.start_repick(m.id, "source" if index.column() == 2 else "target")
            except Exception as exc:  # noqa: BLE001 - reported by the window
                self.failed.emit("Re-pick", exc)
