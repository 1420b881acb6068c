"""The timeline, where the poses are transferred, says when the Neutral pose check of the current
inputs finds the references NOT COMPARABLE (the verdict sits in a dock often behind a tab): a short
note on its line (the first reason and its figure), the verdict and the fix in its tooltip; gone
while the check is out of date (a marker edit), back when the check of the new inputs says so again,
never there for a comparable pair."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from test_export_check_verdicts import open_pair

pytestmark = pytest.mark.gui


def test_the_timeline_says_a_not_comparable_neutral_pose(window, demo, tmp_path, dialogs, qtbot):
    from dtviewer.core.check import check_neutral, verdict_text
    from dtviewer.core.correspondence import correspond

    st = open_pair(window, demo, tmp_path, True)
    timeline = window.timeline
    try:
        corr = correspond(st.source, st.target, st.to_markers())
        st.set_correspondence(corr)
        qtbot.waitUntil(lambda: st.result("check") is not None, timeout=60000)
        QtWidgets.QApplication.processEvents()
        expected = check_neutral(st.source, st.target, st.to_markers(), corr, poses=st.poses, preset="auto")
        assert not expected.comparable and expected.reasons[0] == "rotation"
        note = f"neutral pose NOT COMPARABLE (local rotation {expected.score:.1f} deg > {expected.threshold:g} deg)"
        full = (f"Neutral pose: NOT COMPARABLE ({verdict_text(expected).removeprefix('not comparable: ')}): every "
                "transferred frame carries the difference. Fix: pose the target like the source (the Neutral "
                "pose panel's regions, or its 'Use pose k as source reference').")
        qtbot.waitUntil(lambda: timeline.info.text().endswith(f"; {note}"), timeout=60000)
        assert full in timeline.info.toolTip().split("\n")
        # the line says the timeline's own state first (the check's note follows it)
        assert timeline.info.text().split("; ")[0] != note

        # a marker edit: the verdict is out of date, so the note goes at once ...
        m = st.markers[0]
        face = st.target.faces[0]
        st.move_marker(m.id, "target", int(face[0] if m.target != face[0] else face[1]))
        assert st.result("check") is None
        assert "NOT COMPARABLE" not in timeline.info.text() and "NOT COMPARABLE" not in timeline.info.toolTip()
        # ... and comes back with the check of the new markers (still not comparable)
        qtbot.waitUntil(lambda: st.result("check") is not None, timeout=60000)
        QtWidgets.QApplication.processEvents()
        again = st.result("check").value
        assert not again.comparable
        assert timeline.info.text().endswith(
            f"; neutral pose NOT COMPARABLE (local rotation {again.score:.1f} deg > {again.threshold:g} deg)")
    finally:
        st.clear()


def test_a_comparable_pair_has_no_note(window, demo, tmp_path, dialogs, qtbot):
    from dtviewer.core.correspondence import correspond

    st = open_pair(window, demo, tmp_path, False)
    try:
        st.set_correspondence(correspond(st.source, st.target, st.to_markers()))
        qtbot.waitUntil(lambda: st.result("check") is not None and window.timeline.info.text() != "",
                        timeout=60000)
        QtWidgets.QApplication.processEvents()
        assert st.result("check").value.comparable
        assert "neutral pose" not in window.timeline.info.text()
        assert "NOT COMPARABLE" not in window.timeline.info.toolTip()
    finally:
        st.clear()
