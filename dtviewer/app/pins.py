"""Pins dock: target vertices held while the poses play (feet on the ground, the back of a head).

A pin is a core positional constraint of the transfer
(:class:`dtviewer.core.transfer.Transfer` ``constraints=``): the target
vertex is eliminated from the unknowns and its position per frame enters
the right-hand side, so frames never refactorize.  Changing the *set* of
pinned vertices builds the transfer once more (on the timeline's worker).

Modes (see :mod:`dtviewer.app.playback`): ``reference`` holds the vertex at
its target-reference position; ``follow`` moves it with its matched source
vertex, scaled to the target.

Picking: tick "Pin mode" and click the target view, or Shift+click the
target view at any time; clicking a pinned vertex unpins it.  Pins are drawn
as yellow points on the target view, and saved in the project.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from .playback import PIN_MODES

PIN_COLOR = (1.0, 0.85, 0.1)


class PinsPanel(QtWidgets.QWidget):
    """List of pins, the mode for new pins, pin-mode picking, remove / clear."""

    def __init__(self, window, parent=None) -> None:
        super().__init__(parent)
        self.window = window
        self.state = window.state
        self.pins = window.pins
        self._target = None
        self._poly: pv.PolyData | None = None

        self.pin_mode = QtWidgets.QCheckBox("Pin mode: click the target to pin / unpin")
        self.pin_mode.setToolTip("or Shift+click the target view at any time")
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
        self.remove_button.clicked.connect(lambda: self.window.guard("Pins", self.remove_selected))
        self.clear_button.clicked.connect(lambda: self.window.guard("Pins", self.pins.clear))
        self.mode_button.clicked.connect(lambda: self.window.guard("Pins", self.toggle_selected_mode))
        self.pins.subscribe(self._pins_changed)
        self._pins_changed()
        self._release_mods = Qt.KeyboardModifier.NoModifier
        window.right.widget.installEventFilter(self)     # runs before the view's own filter

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt API
        if event.type() == QtCore.QEvent.Type.MouseButtonRelease:
            self._release_mods = event.modifiers()      # the click's modifiers (Shift+click pins)
        return False

    # -- edits --------------------------------------------------------------
    def wants_click(self) -> bool:
        """True when a click on the target view should pin instead of picking a marker."""
        return self.pin_mode.isChecked() or bool(self._release_mods & Qt.KeyboardModifier.ShiftModifier)

    def toggle(self, vertex: int) -> str:
        tgt = self.state.target
        if tgt is None or not 0 <= vertex < tgt.n_vertices:
            raise ValueError(f"target vertex {vertex} cannot be pinned: load a target first")
        added = self.pins.toggle(vertex, self.new_mode.currentText())
        return f"target vertex {vertex} {'pinned (' + self.new_mode.currentText() + ')' if added else 'unpinned'}"

    def selected_vertices(self) -> list[int]:
        rows = sorted({i.row() for i in self.table.selectedIndexes()})
        return [self.pins.pins[r].vertex for r in rows if r < len(self.pins)]

    def remove_selected(self) -> None:
        self.pins.remove(self.selected_vertices())

    def toggle_selected_mode(self) -> None:
        for v in self.selected_vertices():
            p = self.pins.pins[self.pins.find(v)]
            self.pins.set_mode(v, PIN_MODES[(PIN_MODES.index(p.mode) + 1) % len(PIN_MODES)])

    def meshes_changed(self) -> None:
        """A new target drops the pins (they are vertex ids of the previous one)."""
        tgt = self.state.target
        if tgt is not self._target:
            self._target = tgt
            self._poly = None
            self.pins.clear()
        self.update_positions()

    # -- display ------------------------------------------------------------
    def _pins_changed(self) -> None:
        self.table.setRowCount(len(self.pins))
        for r, p in enumerate(self.pins):
            self.table.setItem(r, 0, QtWidgets.QTableWidgetItem(str(p.vertex)))
            self.table.setItem(r, 1, QtWidgets.QTableWidgetItem(p.mode))
        n = len(self.pins)
        self.info.setText(f"{n} pinned vertices; the transfer is refactorized once per change of the set"
                          if n else "no pins: Shift+click the target (or tick Pin mode) to pin a vertex")
        self._poly = None
        self.update_positions()

    def update_positions(self) -> None:
        """Draw the pins at the target view's current points (in place when the set is unchanged)."""
        view = self.window.right
        if view.poly is None or not len(self.pins) or self.state.target is not view.mesh:
            if "pins" in view.plotter.actors:
                view.plotter.remove_actor("pins", render=False)
                view.render()
            self._poly = None
            return
        idx = np.asarray(self.pins.vertices(), np.int64)
        pts = np.asarray(view.poly.points)[idx]
        if self._poly is not None and "pins" in view.plotter.actors and self._poly.n_points == len(idx):
            self._poly.points[:] = pts
            self._poly.GetPoints().Modified()
            self._poly.Modified()
        else:
            self._poly = pv.PolyData(pts.copy())
            view.plotter.add_mesh(self._poly, name="pins", color=PIN_COLOR, point_size=13,
                                  render_points_as_spheres=True, pickable=False, reset_camera=False,
                                  render=False)
        view.render()
