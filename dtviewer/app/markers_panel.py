"""The marker table: id, name (editable), source vertex, target vertex.

A thin view of :class:`dtviewer.app.state.AppState`: every edit goes through
the state (and so through undo/redo); the table is rebuilt on its events.  The buttons emit
signals (``deleteRequested``, ``mirrorRequested``, ``repickRequested(side)``) the window wires to
its actions; "Centre camera on selection" is the model's ``center_on_selection`` setting.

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
        if role == Qt.ItemDataRole.ToolTipRole and index.column() in (2, 3):
            return "double-click to re-pick this end on its mesh"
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
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.horizontalHeader().setSectionResizeMode(1, QtWidgets.QHeaderView.ResizeMode.Stretch)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.EditKeyPressed
                                   | QtWidgets.QAbstractItemView.EditTrigger.SelectedClicked)
        self.table.doubleClicked.connect(self._double_clicked)
        self.center = QtWidgets.QCheckBox("Centre camera on selection")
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
        layout.addWidget(self.info)
        self._syncing = False
        self.table.selectionModel().selectionChanged.connect(self._selection_changed)
        self.delete_button.clicked.connect(self.deleteRequested)
        self.mirror_button.clicked.connect(self.mirrorRequested)
        self.repick_source.clicked.connect(lambda: self.repickRequested.emit("source"))
        self.repick_target.clicked.connect(lambda: self.repickRequested.emit("target"))
        ev = state.events
        ev.markers.connect(self.refresh)
        ev.selection.connect(self._sync_selection)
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
            self.table.resizeColumnToContents(0)
        finally:
            self._syncing = False
        self._sync_selection()
        self._update_info()

    def _sync_selection(self) -> None:
        self._syncing = True
        try:
            sel = self.table.selectionModel()
            if self.state.selected is None:
                sel.clearSelection()
            else:
                row = self.state.row_of(self.state.selected)
                current = {i.row() for i in sel.selectedRows()}
                if row not in current:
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

    def _update_info(self) -> None:
        st = self.state
        if st.repick is not None:
            text = f"Click the {st.repick[1]} mesh to move marker {st.repick[0]} (Esc cancels)."
        elif st.pending is not None:
            other = "target" if st.pending[0] == "source" else "source"
            text = f"Pending: {st.pending[0]} vertex {st.pending[1]}; click its partner on the {other}."
        else:
            text = f"{len(st.markers)} markers. Click a vertex on one mesh, then its partner on the other."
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
        self.state.select(ids[-1] if ids else None)

    def _double_clicked(self, index) -> None:
        if index.column() in (2, 3):
            m = self.state.markers[index.row()]
            try:
                self.state.start_repick(m.id, "source" if index.column() == 2 else "target")
            except Exception as exc:  # noqa: BLE001 - reported by the window
                self.failed.emit("Re-pick", exc)
