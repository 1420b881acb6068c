"""The Correspondence panel's "Source unmatched" row at 1366 x 740: a text wrapped to three lines is
shown on three lines.  The form inside the dock's scroll area gave the label the height of about
two (28 pixels for the 42 its text needs), cutting the first and last lines in half."""

from __future__ import annotations

import numpy as np
from PySide6 import QtWidgets
from PySide6.QtTest import QTest


class Corr:
    def __init__(self, source):
        self.pairs = np.stack([np.arange(source.n_faces)] * 2, axis=1)
        self.deformed = source.vertices.copy()
        regions = [{"name": "+x", "area_share": 0.014}]
        self.report = {"pairs": source.n_faces, "source_coverage": 0.99, "target_coverage": 0.99, "flipped": 78,
                       "p95_distance_pct": 0.1, "seconds": 2.1, "source_unmatched": 0.010,
                       "source_unmatched_area": 0.014, "source_unmatched_regions": regions,
                       "source_unmatched_region_count": 1, "target_unmatched": 0.0, "target_unmatched_regions": []}


def test_a_three_line_unmatched_row_is_shown_whole(window, qtbot, dialogs):
    size = window.size()
    try:
        window.resize(1366, 740)
        window.open_demo("creature")
        st = window.state
        st.set_correspondence(Corr(st.source))
        QTest.qWait(500)
        lab = window.corr_panel.unmatched_labels["source"]
        assert lab.text() == "1.0% of the triangles (1.4% of the area) in 1 region: +x 1.4%"
        lines = lab.heightForWidth(lab.width()) // lab.fontMetrics().lineSpacing()
        assert lines >= 3                                  # the case: it wraps to three lines here
        assert lab.height() >= lab.heightForWidth(lab.width())
        # and back to one line's height for a short text
        st.set_correspondence(None)
        QtWidgets.QApplication.processEvents()
        QTest.qWait(200)
        assert lab.text() == "-" and lab.height() < 2 * lab.fontMetrics().lineSpacing()
    finally:
        window.resize(size)
