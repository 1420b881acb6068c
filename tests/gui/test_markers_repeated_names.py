"""The viewer lets two markers share a name (typed in the table) and saves them as typed; the file it
saves reads back through File > Load markers: the same pairs, the repeated name numbered
(``nose (2)``), with the reader's warning naming both markers, shown in the window (a dialog and
the status line; it went to the viewer's stderr only)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from PySide6.QtCore import Qt

from dtviewer.core.markers import MarkerWarning, load_markers
from test_editing import gidx, load_grids, settle, type_name

pytestmark = pytest.mark.gui


def test_markers_named_alike_in_the_table_save_and_load_back(window, qtbot, tmp_path, dialogs):
    load_grids(window)
    st = window.state
    st.add_marker(gidx(2, 2, 6), gidx(3, 1, 4))
    st.add_marker(gidx(6, 4, 6), gidx(8, 3, 4))
    st.select(None)
    settle()
    table = window.markers_panel.table
    for row in (0, 1):                                   # as an artist does: click the name cell, F2, type
        rect = table.visualRect(window.markers_panel.model.index(row, 1))
        qtbot.mouseClick(table.viewport(), Qt.MouseButton.LeftButton,
                         pos=rect.center())
        settle()
        window.act["rename"].trigger()
        settle()
        type_name(qtbot, window, "nose")
    assert [m.name for m in st.markers] == ["nose", "nose"]
    pairs = [[m.source, m.target] for m in st.markers]
    path = tmp_path / "m.json"
    window.save_markers(path)
    assert [item.get("name") for item in json.loads(path.read_text())["markers"]] == ["nose", "nose"]
    st.set_markers([])
    with pytest.warns(MarkerWarning) as core:                  # what the reader says (the command line prints it)
        load_markers(path)
    said = str(core[0].message)
    assert said.startswith(f"{path}: markers 0 and 1 are both named 'nose': marker 1 is read as 'nose (2)'")
    with warnings.catch_warnings(record=True) as escaped:
        warnings.simplefilter("always")
        window.load_markers(path)
    assert [[m.source, m.target] for m in st.markers] == pairs
    assert [m.name for m in st.markers] == ["nose", "nose (2)"]
    # said in the window (a dialog and the status line), not on the viewer's stderr
    assert dialogs.warnings == [("Markers renamed", said)]
    assert window.statusBar().currentMessage() == f"2 markers loaded from m.json  ({said})"
    assert not [w for w in escaped if issubclass(w.category, MarkerWarning)]
    np.testing.assert_array_equal(st.to_markers().pairs, pairs)
