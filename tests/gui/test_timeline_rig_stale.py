"""Rig mode: the timeline says when the rig its frames come from is out of date (built here with
other transfer settings or through another correspondence than the current ones,
state.rig_build_stale), as it says so of an out-of-date correspondence: a note on its line and a
button, Build rig again, which builds it as the Rig dock's Build again does."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from dtviewer.core.meshio import bbox_diagonal
from test_rig_mode import _open, face  # noqa: F401 - the fixture
from test_rig_stale_settings import _core_rig, _type_unmatched_weight

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton
WHY = "built with unmatched w 0.1 (now 1)"


def test_the_timeline_marks_an_out_of_date_rig_and_builds_it_again(window, qtbot, face, dialogs):  # noqa: F811
    _open(window, face)
    st, timeline, panel = window.state, window.timeline, window.rig_panel
    window.build_rig(str(face["source_rig"]))
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    built = st.rig
    window.set_pose(3)
    qtbot.waitUntil(lambda: window.playback.shown == 3 and timeline.info.text().startswith("factorized"),
                    timeout=60000)
    assert "out of date" not in timeline.info.text()

    _type_unmatched_weight(qtbot, window, "1")          # a real edit: the rig was built with 0.1
    assert st.rig is built and st.rig_build_stale() == WHY
    note = f"rig out of date ({WHY}): the frames are its; Build rig again to bring it up to date"
    assert timeline.info.text().endswith(f"; {note}") and note in timeline.info.toolTip().split("\n")
    assert timeline.rig_button.isVisibleTo(timeline) and timeline.rig_button.text() == "Build rig again"
    # the line stays true when the new transfer's session is ready (its line is said anew)
    qtbot.waitUntil(lambda: window.rig_panel.rig_session() is not None
                    and window.rig_panel.rig_session().free.unmatched_weight == 1.0, timeout=60000)
    QtWidgets.QApplication.processEvents()
    text = timeline.info.text()
    assert text.startswith("factorized") and text.endswith(f"; {note}") and timeline.rig_button.isVisibleTo(timeline)

    # a real click on the timeline's Build rig again: the Rig dock builds it (no button meanwhile)
    QTest.mouseClick(timeline.rig_button, LEFT)
    assert panel.building and timeline.rig_button.isHidden()
    qtbot.waitUntil(lambda: st.rig is not built and not panel.building, timeout=60000)
    QtWidgets.QApplication.processEvents()
    diag = bbox_diagonal(face["scene"].target.vertices)
    np.testing.assert_allclose(st.rig.basis, _core_rig(face, 1.0).basis, rtol=0, atol=1e-9 * diag)
    assert st.rig_build_stale() == "" and "out of date" not in timeline.info.text()
    assert timeline.rig_button.isHidden() and "out of date" not in timeline.info.toolTip()

    # a rig loaded from a file was not built here: never marked
    window.load_any([face["rig_path"]])
    _type_unmatched_weight(qtbot, window, "0.5")
    assert st.rig_build_stale() == "" and "out of date" not in timeline.info.text() and timeline.rig_button.isHidden()
