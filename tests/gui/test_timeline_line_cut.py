"""The timeline's line is cut where it is too long for its room (150-200 % scaling: a 1366x768 screen
is 911x512 or 683x384 logical pixels) after the last clause that fits, with an ellipsis, or elided
at its end, with the full text in its tooltip; it was clipped at the label's edge, mid-word, and its
tooltip did not hold it."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def settle(qtbot):
    for _ in range(3):
        QtWidgets.QApplication.processEvents()
    qtbot.wait(400)                           # the docks' layout follows the width 300 ms after a resize
    QtWidgets.QApplication.processEvents()


@pytest.mark.parametrize("size", [(911, 512), (683, 384)])
def test_the_timeline_line_is_cut_after_a_clause_with_the_full_text_in_its_tooltip(window, qtbot, dialogs, demo,
                                                                                  size):
    scene, corr = demo
    window.open_demo("creature")
    st, info = window.state, window.timeline.info
    st.set_correspondence(corr)
    m = st.markers[0]
    st.move_marker(m.id, "target", m.target + 1)               # the correspondence out of date: a long line
    assert st.status("correspondence") == "stale"
    full = (f"correspondence out of date ({st.stale_reason()}): the poses are not transferred until you solve "
            "again")
    try:
        window.resize(*size)
        settle(qtbot)
        tl = window.timeline
        metrics = info.fontMetrics()

        def fits():
            return metrics.horizontalAdvance(info.shown) <= info.contentsRect().width()

        # no room beside the controls (282 and 54 pixels there): the line has a row of its own
        assert tl._row3.indexOf(info) >= 0 and tl._row2.indexOf(info) < 0
        assert info.text() == full and fits()
        assert info.shown == full or (info.shown.endswith("…") and info.toolTip() == full)
        # a line of clauses (as the rig-stale note follows the line) keeps its first ones whole
        note = "rig out of date (built with unmatched w 0.1 (now 1)): the frames are its until it is built again"
        longer = f"{full}; {note}; {note.replace('0.1 (now 1)', '1 (now 0.1)')}"
        tl._say(longer, note)
        assert info.text() == longer and fits() and info.shown != longer
        assert info.shown in (f"{full}; {note}; …", f"{full}; …") or \
            (info.shown.endswith("…") and full.startswith(info.shown[:-1]))
        assert info.toolTip() == f"{longer}\n{note}"          # the full text, then the tip
        window.resize(1800, 820)                               # room beside the controls: back there, whole
        settle(qtbot)
        tl._say(full)
        assert tl._row2.indexOf(info) >= 0 and info.shown == info.text() == full and info.toolTip() == ""
    finally:
        window.resize(1400, 820)
        settle(qtbot)
