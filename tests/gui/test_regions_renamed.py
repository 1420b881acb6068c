"""The worst regions of the fit are named after the markers as they are now: a marker renamed after
the fit was measured gives its new name to the Correspondence panel's regions, its verdict and the
export's fit verdict (the fit is the same: a name changes no map).  They kept the old name ("near
breast, throat" after "throat" was renamed)."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from hosts import open_solved_demo, press

pytestmark = pytest.mark.gui


def region_texts(panel) -> list[str]:
    out = []
    for row in range(panel.regions.count()):
        widget = panel.regions.itemWidget(panel.regions.item(row))
        if widget is not None:
            out.append(widget.findChild(QtWidgets.QLabel).text())
    return out


def test_a_renamed_marker_renames_the_regions_near_it(window, demo, qtbot):
    from dtviewer.app.correspondence_panel import fit_verdict

    open_solved_demo(window, demo)
    st, panel = window.state, window.corr_panel
    qtbot.waitUntil(lambda: st.result("distances") is not None and bool(region_texts(panel)), timeout=60000)
    fit = st.result("distances")
    before = region_texts(panel)
    first = fit.value.regions[0]["name"]                     # e.g. "near breast, throat"
    old = first.removeprefix("near ").split(", ")[-1]
    marker = next(m for m in st.markers if m.name == old)
    # rename it in the table as a user does: F2, type, Enter
    panel_table = window.markers_panel.table
    row = [m.id for m in st.markers].index(marker.id)
    panel_table.selectRow(row)
    press(window, "F2")
    editor = QtWidgets.QApplication.focusWidget()
    editor.selectAll()
    QTest.keyClicks(editor, "withers front")
    QTest.keyClick(editor, Qt.Key.Key_Return)
    QtWidgets.QApplication.processEvents()
    assert st.marker(marker.id).name == "withers front"
    assert st.status("correspondence") == "current" and st.result("distances") is fit      # the same fit
    after = region_texts(panel)
    renamed = first.replace(old, "withers front")
    assert after[0].startswith(renamed + ":") and after[1:] == before[1:]
    assert all(old not in t.split(":")[0] for t in after)
    level, text = fit_verdict(st)
    assert old not in text and panel.verdict.text()[1:] == text[1:]
    assert fit.value.regions[0]["name"] == first          # the fit's own record is left as it was measured
    st.clear()
