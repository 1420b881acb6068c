"""A click on a marker in a view makes that marker the selection (the table follows): Del then
removes the one marker the status line and the views show, not the rows selected in the table
before the click."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

from hosts import press
from meshes import gidx
from test_window import click_vertex, load_grids

pytestmark = pytest.mark.gui


def click_row(qtbot, table, row, modifier=Qt.KeyboardModifier.NoModifier):
    rect = table.visualRect(table.model().index(row, 0))
    qtbot.mouseClick(table.viewport(), Qt.MouseButton.LeftButton, modifier, rect.center())
    QtWidgets.QApplication.processEvents()


def test_a_click_on_a_marker_in_a_view_selects_only_it_and_del_deletes_only_it(window, qtbot, dialogs):
    load_grids(window)
    st, panel = window.state, window.markers_panel
    pairs = [(gidx(3, 2, 6), gidx(6, 3, 4)), (gidx(5, 4, 6), gidx(2, 1, 4)), (gidx(1, 1, 6), gidx(1, 1, 4)),
             (gidx(6, 1, 6), gidx(8, 2, 4))]
    for s, t in pairs:
        st.add_marker(s, t)
    QtWidgets.QApplication.processEvents()
    ids = [m.id for m in st.markers]
    table = panel.table
    click_row(qtbot, table, 0)
    click_row(qtbot, table, 2, Qt.KeyboardModifier.ShiftModifier)      # rows 0..2 selected in the table
    assert panel.selected_ids() == ids[:3]
    click_vertex(qtbot, window.left, pairs[1][0])                       # marker 1, in the source view
    assert st.selected == ids[1]
    assert panel.selected_ids() == [ids[1]]
    press(window, "Del")
    assert [m.id for m in st.markers] == [ids[0], ids[2], ids[3]]
    assert window.statusBar().currentMessage() == "deleted 1 marker(s)"
    # a click on the marker the model has selected already (the table's last row selected) too
    click_row(qtbot, table, 0)
    click_row(qtbot, table, 1, Qt.KeyboardModifier.ShiftModifier)
    assert panel.selected_ids() == [ids[0], ids[2]] and st.selected == ids[2]
    click_vertex(qtbot, window.right, pairs[2][1])                      # marker 2, in the target view
    assert st.selected == ids[2] and panel.selected_ids() == [ids[2]]
    press(window, "Del")
    assert [m.id for m in st.markers] == [ids[0], ids[3]]
    # a selection made in the table stays the table's: shift-click extends it, Del removes all of it
    click_row(qtbot, table, 0)
    click_row(qtbot, table, 1, Qt.KeyboardModifier.ShiftModifier)
    assert panel.selected_ids() == [ids[0], ids[3]]
    press(window, "Del")
    assert [m.id for m in st.markers] == []
    st.clear()
