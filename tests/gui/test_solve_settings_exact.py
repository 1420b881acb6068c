"""The Correspondence panel keeps the model's exact solve settings: a setting its spin boxes
round (a correspondence made with ``--w-identity 0.00005 --w-smooth 1.23456``) is what Solve
again uses, with no extra undo step, until the user edits that box."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui


def retype(box, text):
    """Replace the box's text by typing ``text`` and Tab out of it, as a user edits a setting (the
    window active, so that Tab moves the focus: the box commits on leaving it, not per keystroke)."""
    box.window().activateWindow()
    QTest.qWaitForWindowActive(box.window())
    box.setFocus()
    box.selectAll()
    QTest.keyClicks(box, text)
    QTest.keyClick(box, QtCore.Qt.Key.Key_Tab)
    QtWidgets.QApplication.processEvents()


def test_solve_again_uses_the_exact_settings_the_boxes_round_until_one_is_edited(window, qtbot, dialogs):
    from dtviewer.core.correspondence import CorrespondenceParams

    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    exact = CorrespondenceParams(w_smooth=1.23456, w_identity=0.00005, w_closest=(1.0, 10.0),
                                 map_threshold=0.0123456)
    st.set_correspondence_params(exact, undoable=False)     # as a loaded correspondence's
    QtWidgets.QApplication.processEvents()
    assert panel.w_smooth.text() == "1.235" and panel.map_threshold.text() == "0.012"
    assert panel.w_identity.text() == "0.000050"
    assert panel.w_smooth.toolTip() == "1.23456 (shown rounded; kept exactly unless you edit it)"
    solved = []
    panel.solved.connect(solved.append)
    try:
        steps = len(st.undo_stack._done)
        qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
        qtbot.waitUntil(lambda: not panel.running and len(solved) == 1, timeout=120000)
        p = st.correspondence_params
        assert (p.w_smooth, p.w_identity, p.map_threshold, tuple(p.w_closest)) == (1.23456, 0.00005, 0.0123456,
                                                                                  (1.0, 10.0))
        assert len(st.undo_stack._done) == steps                  # no "solve settings" step
        made = solved[0].params
        assert (made["w_smooth"], made["w_identity"], made["map_threshold"]) == (1.23456, 0.00005, 0.0123456)
        assert st.correspondence is solved[0]
        # the user edits w smooth: that one takes the typed value, the others stay exact
        box = panel.w_smooth
        retype(box, "2.5")
        p = st.correspondence_params
        assert (p.w_smooth, p.w_identity, p.map_threshold) == (2.5, 0.00005, 0.0123456)
        assert st.status("correspondence") == "stale" and box.toolTip() == ""
    finally:
        panel.solved.disconnect(solved.append)
        st.set_correspondence_params(CorrespondenceParams(), undoable=False)


def test_solve_again_and_another_setting_edit_keep_w_closest_steps_the_text_would_round(window, qtbot, dialogs):
    """Steps made with ``--w-closest 1.23456789,1000`` are shown with every digit: Solve again and
    an edit of w smooth keep them exact (a 6-digit text made them 1.23457)."""
    from dtviewer.core.correspondence import CorrespondenceParams

    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    steps = (1.23456789, 1000.0)
    st.set_correspondence_params(CorrespondenceParams(w_closest=steps), undoable=False)
    QtWidgets.QApplication.processEvents()
    assert panel.schedule.text() == "1.23456789, 1000"
    assert tuple(float(x) for x in panel.schedule.text().split(",")) == steps
    solved = []
    panel.solved.connect(solved.append)
    try:
        qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
        qtbot.waitUntil(lambda: not panel.running and len(solved) == 1, timeout=120000)
        assert tuple(st.correspondence_params.w_closest) == steps
        assert tuple(solved[0].params["w_closest"]) == steps and st.correspondence is solved[0]
        retype(panel.w_smooth, "2.5")
        p = st.correspondence_params
        assert p.w_smooth == 2.5 and tuple(p.w_closest) == steps
    finally:
        panel.solved.disconnect(solved.append)
        st.set_correspondence_params(CorrespondenceParams(), undoable=False)
