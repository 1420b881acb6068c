"""A marker name typed into the Markers table's editor (F2) but not committed (no Enter, no focus
change) is what Save takes and what closing asks about: the window commits an open item editor
before every command, as it does a value typed into a setting box."""

from __future__ import annotations

import json

import pytest
from PySide6 import QtWidgets
from PySide6.QtTest import QTest

from hosts import demo_from_files, press

pytestmark = pytest.mark.gui


def type_name(window, row: int, text: str) -> QtWidgets.QWidget:
    """Select marker row ``row``, press F2 and type ``text`` into the name editor (no Enter)."""
    panel = window.markers_panel
    panel.table.selectRow(row)
    QtWidgets.QApplication.processEvents()
    press(window, "F2")
    editor = QtWidgets.QApplication.focusWidget()
    assert isinstance(editor, QtWidgets.QLineEdit) and editor.parent() is panel.table.viewport()
    editor.selectAll()
    QTest.keyClicks(editor, text)
    QtWidgets.QApplication.processEvents()
    return editor


def test_ctrl_s_saves_the_name_typed_in_the_table_editor(window, demo, tmp_path, dialogs):
    """Before: the project was written with the old name and the window marked clean; the name
    reached the model only when the editor later lost focus."""
    st = demo_from_files(window, demo, tmp_path)
    proj = tmp_path / "p.dtvproj"
    window.save_project(proj)
    old = st.markers[2].name
    type_name(window, 2, "left ear tip")
    assert st.markers[2].name == old != "left ear tip"                  # not committed yet
    press(window, "Ctrl+S")
    saved = json.loads(proj.read_text())
    assert st.markers[2].name == "left ear tip"
    assert saved["markers"][2]["name"] == "left ear tip"
    assert not st.dirty and not window.isWindowModified()
    st.clear()

