"""The status line about the shown pose says what is true of the pose, the target view and the inputs
now: a line about a pose being transferred or one that failed goes when the reference is shown, and
one about a failed frame becomes the out-of-date line when an edit makes the correspondence stale."""

from __future__ import annotations

import pytest

from test_timeline_failures import FAIL, click, fail_frames, solved  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def test_the_line_about_a_pose_being_transferred_goes_with_the_pose(solved, qtbot, demo, reference_frames):  # noqa: F811
    window, (scene, _) = solved, demo
    pb, tl, bar = window.playback, window.timeline, window.statusBar()
    n = len(reference_frames)
    gate = pb.session._lock
    gate.acquire()                      # frame 3 (pose index 2) cannot be solved until released
    try:
        click(qtbot, tl.next_button)
        assert window.state.view.pose_index == 2 and pb.shown == 1
        assert bar.currentMessage() == (f"{scene.poses.label(2)} (being transferred: the target view shows "
                                        f"frame 2 of {n} until it is drawn)")
        tl.slider.setValue(-1)          # back to the reference before it is drawn
        assert tl.frame_label.text() == f"reference ({n} poses)"
        assert bar.currentMessage() == ""
    finally:
        gate.release()
    qtbot.wait(300)
    assert bar.currentMessage() == "" and window.state.view.pose_index == -1


def test_the_line_about_a_failed_frame_goes_with_the_pose_and_with_the_inputs(solved, qtbot, dialogs, monkeypatch,  # noqa: F811
                                                                             demo, reference_frames):
    window, (scene, _) = solved, demo
    pb, tl, bar, st = window.playback, window.timeline, window.statusBar(), window.state
    n = len(reference_frames)
    failed = (f"{scene.poses.label(2)} could not be transferred (frame 2 {FAIL}): the target view shows "
              f"frame 2 of {n}, not this pose")
    fail_frames(monkeypatch, {2})
    click(qtbot, tl.next_button)
    qtbot.waitUntil(lambda: pb.unsolved == 2, timeout=20000)
    qtbot.waitUntil(lambda: bar.currentMessage() == failed, timeout=5000)
    tl.slider.setValue(-1)                                  # the reference: nothing failed is shown
    assert tl.frame_label.text() == f"reference ({n} poses)" and bar.currentMessage() == ""
    tl.slider.setValue(2)                                   # the failing frame again ...
    qtbot.waitUntil(lambda: pb.unsolved == 2, timeout=20000)
    assert bar.currentMessage() == failed.replace(f"frame 2 of {n}", "the target reference")
    st.add_marker(5, 5, "new")                              # ... and an edit that makes the solve stale
    assert st.status("correspondence") == "stale" and st.correspondence is None
    assert tl.frame_label.text() == f"frame 3 of {n}: {scene.poses.names[2]}"
    assert bar.currentMessage() == f"{scene.poses.label(2)} (out of date: solve again to transfer it)"
