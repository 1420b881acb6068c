"""Pins dock: target vertices held while the poses play (feet on the ground, the back of a head).

A pin is a core positional constraint of the transfer
(:class:`dtviewer.core.transfer.Transfer` ``constraints=``): the target
vertex is eliminated from the unknowns and its position per frame enters
the right-hand side, so frames never refactorize.  Changing the *set* of
pinned vertices builds the transfer once more (on the timeline's worker).

The pins are an input of the document model (``state.pins``; every edit can be undone, a new
target drops them).  Modes (see :mod:`dtviewer.app.playback`): ``reference`` holds the vertex at
its target-reference position; ``follow`` moves it with its matched source vertex, scaled to the
target.

Picking: tick "Pin mode" and click the target view, or Shift+click the target view at any time;
clicking a pinned vertex unpins it.  The window draws the pins as yellow points on the target view.
"""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from .errors import ReportsFailures
from .state import PIN_MODES


class PinsPanel(ReportsFailures, QtWidgets.QWidget):
    """List of pins, the mode for new pins, pin-mode picking, remove / clear."""

    failed = QtCore.Signal(str, object)

    def __init__(self, state, parent=None) -> None:
        super().__init__(parent)
        self.state = state

        self.pin_mode = QtWidgets.QCheckBox("Pin mode: click the target to pin")
        self.pin_mode.setToolTip("click the target view to pin or unpin a vertex (or Shift+click at any time)")
        self.new_mode = QtWidgets.QComboBox()
        self.new_mode.addItems(PIN_MODES)
        self.new_mode.setToolTip("reference: held at the target reference position; follow: moves with "
                                 "its matched source vertex, scaled to the target")
        self.table = QtWidgets.QTableWidget(0, 2)
        self.table.setHorizontalHeaderLabels(["target vertex", "mode"])
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setMinimumHeight(60)
        self.remove_button = QtWidgets.QPushButton("Remove")
        self.clear_button = QtWidgets.QPushButton("Clear")
        self.mode_button = QtWidgets.QPushButton("Toggle mode")
        self.info = QtWidgets.QLabel("")
        self.info.setWordWrap(True)

        form = QtWidgets.QFormLayout()
        form.addRow("New pins", self.new_mode)
        row = QtWidgets.QHBoxLayout()
        for b in (self.mode_button, self.remove_button, self.clear_button):
            row.addWidget(b)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addWidget(self.pin_mode)
        layout.addLayout(form)
        layout.addWidget(self.table, 1)
        layout.addLayout(row)
        layout.addWidget(self.info)
        self.remove_button.clicked.connect(lambda: self._guard("Pins", self.remove_selected))
        self.clear_button.clicked.connect(lambda: self._guard("Pins", state.pins.clear))
        self.mode_button.clicked.connect(lambda: self._guard("Pins", self.toggle_selected_mode))
        state.events.pins.connect(self.refresh)
        self.refresh()

    # -- edits --------------------------------------------------------------
    def wants_click(self, modifiers=Qt.KeyboardModifier.NoModifier) -> bool:
        """True when a click on the target view (with ``modifiers``) pins instead of picking."""
        return self.pin_mode.isChecked() or bool(modifiers & Qt.KeyboardModifier.ShiftModifier)

    def toggle(self, vertex: int) -> str:
        added = self.state.pins.toggle(vertex, self.new_mode.currentText())
        return f"target vertex {vertex} {'pinned (' + self.new_mode.currentText() + ')' if added else 'unpinned'}"

    def selected_vertices(self) -> list[int]:
        pins = self.state.pins
        rows = sorted({i.row() for i in self.table.selectedIndexes()})
        return [pins.pins[r].vertex for r in rows if r < len(pins)]

    def remove_selected(self) -> None:
        self.state.pins.remove(self.selected_vertices())

    def toggle_selected_mode(self) -> None:
        pins = self.state.pins
        for v in self.selected_vertices():
            p = pins.pins[pins.find(v)]
            pins.set_mode(v, PIN_MODES[(PIN_MODES.index(p.mode) + 1) % len(PIN_MODES)])

    # -- display ------------------------------------------------------------
    def refresh(self) -> None:
        pins = self.state.pins
        self.table.setRowCount(len(pins))
        for r, p in enumerate(pins):
            self.table.setItem(r, 0, QtWidgets.QTableWidgetItem(str(p.vertex)))
            self.table.setItem(r, 1, QtWidgets.QTableWidgetItem(p.mode))
        n = len(pins)
        self.info.setText(f"{n} pinned vertices; the transfer is refactorized once per change of the set"
                          if n else "no pins: Shift+click the target (or tick Pin mode) to pin a vertex")
