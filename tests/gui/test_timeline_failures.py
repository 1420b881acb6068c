"""A frame whose transfer fails: the timeline's label and the status line say that the frame was not
solved and name what the target view shows instead (the last full frame, one solved before the last
change, or the target reference); playback stops there; a session that cannot be built is said the
same way and waited for by nothing."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt

from hosts import open_solved_demo

pytestmark = pytest.mark.gui

FAIL = "cannot be solved (a test's failure)"


def fail_frames(monkeypatch, frames, when=lambda session: True):
    """Every session's ``compute`` raises a user-facing error for the pose indices in ``frames`` (for the
    sessions ``when`` accepts); the other frames solve as before."""
    from dtviewer.app.playback import TransferSession
    from dtviewer.core.errors import DtviewerError

    solve = TransferSession.compute

    def compute(self, index):
        if int(index) in frames and when(self):
            raise DtviewerError(f"frame {index} {FAIL}")
        return solve(self, index)

    monkeypatch.setattr(TransferSession, "compute", compute)


def click(qtbot, button):
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton)


@pytest.fixture
def solved(window, qtbot, demo):
    """The demo solved, nothing precomputed, pose 1 shown (solved from pose 0 by two clicks on '>')."""
    open_solved_demo(window, demo, precompute=False)
    pb, tl = window.playback, window.timeline
    qtbot.waitUntil(lambda: pb.session is not None, timeout=30000)
    tl.slider.setValue(-1)
    for k in (0, 1):
        click(qtbot, tl.next_button)
        qtbot.waitUntil(lambda: pb.shown == k, timeout=20000)
    yield window
    tl.pause()
    pb.precompute = True


def test_a_frame_that_fails_is_named_as_failed_and_the_frame_shown_is_said(solved, qtbot, dialogs, monkeypatch,
                                                                          demo, reference_frames, tmp_path):
    window, (scene, _) = solved, demo
    pb, tl, bar, view = window.playback, window.timeline, window.statusBar(), window.right
    n, names = len(reference_frames), scene.poses.names
    fail_frames(monkeypatch, {2})
    click(qtbot, tl.next_button)
    qtbot.waitUntil(lambda: pb.unsolved == 2, timeout=20000)
    QtWidgets.QApplication.processEvents()
    assert window.state.view.pose_index == 2 and pb.shown == 1 and pb.showing == 1
    # the picture is frame 2's (pose index 1), and that is what the label and the status line say
    np.testing.assert_allclose(np.asarray(view.poly.points), reference_frames[1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(window.left.poly.points), scene.poses.vertices[2])
    assert tl.frame_label.text() == f"frame 3 of {n}: {names[2]} (failed: frame 2 shown)"
    assert f"frame 2 {FAIL}" in tl.frame_label.toolTip() and "not this frame" in tl.frame_label.toolTip()
    assert bar.currentMessage() == (f"{scene.poses.label(2)} could not be transferred (frame 2 {FAIL}): "
                                    f"the target view shows frame 2 of {n}, not this pose")
    assert any(f"frame 2 {FAIL}" in text for _, text in window.errors)        # and reported
    qtbot.wait(1000)
    window.grab().save(str(tmp_path / "failed.png"))
    assert bar.currentMessage().startswith(f"{scene.poses.label(2)} could not be transferred")   # not timed out
    # the next frame solves: label and status line are the plain ones again
    click(qtbot, tl.next_button)
    qtbot.waitUntil(lambda: pb.shown == 3, timeout=20000)
    assert pb.unsolved is None
    assert tl.frame_label.text() == f"frame 4 of {n}: {names[3]}"
    assert bar.currentMessage() == f"{scene.poses.label(3)} (transferred onto the target)"
    # back to the failing frame: it is asked for again, fails again and says frame 4 is shown
    click(qtbot, tl.prev_button)
    qtbot.waitUntil(lambda: pb.unsolved == 2, timeout=20000)
    assert tl.frame_label.text() == f"frame 3 of {n}: {names[2]} (failed: frame 4 shown)"
    np.testing.assert_allclose(np.asarray(view.poly.points), reference_frames[3], rtol=0, atol=1e-9)
    # the reference: the target reference is shown, as the label says
    click(qtbot, tl.first_button)
    qtbot.waitUntil(lambda: pb.shown == 0, timeout=20000)
    tl.slider.setValue(-1)
    assert tl.frame_label.text() == f"reference ({n} poses)"
    np.testing.assert_array_equal(np.asarray(view.poly.points), scene.target.vertices)
    click(qtbot, tl.last_button)                       # pose n - 1 solves, so from the reference ...
    qtbot.waitUntil(lambda: pb.shown == n - 1, timeout=20000)
    tl.slider.setValue(-1)
    tl.slider.setValue(2)                              # ... to the failing one straight away
    qtbot.waitUntil(lambda: pb.unsolved == 2, timeout=20000)
    assert tl.frame_label.text() == f"frame 3 of {n}: {names[2]} (failed: reference shown)"
    np.testing.assert_array_equal(np.asarray(view.poly.points), scene.target.vertices)


def test_playback_stops_on_a_frame_that_fails(solved, qtbot, dialogs, monkeypatch, demo):
    window, (scene, _) = solved, demo
    pb, tl = window.playback, window.timeline
    n = len(scene.poses)
    fail_frames(monkeypatch, {4})
    click(qtbot, tl.play_button)
    assert tl.playing
    qtbot.waitUntil(lambda: pb.unsolved == 4, timeout=30000)
    QtWidgets.QApplication.processEvents()
    assert not tl.playing and tl.play_button.text() == "Play"      # stopped on it, not waiting for ever
    assert window.state.view.pose_index == 4 and pb.shown == 3
    assert tl.frame_label.text().endswith(f"(failed: frame 4 shown)")


def test_a_frame_that_fails_after_an_edit_says_the_picture_is_from_before_it(solved, qtbot, dialogs, monkeypatch,
                                                                            demo, reference_frames):
    window, (scene, _) = solved, demo
    pb, tl, bar = window.playback, window.timeline, window.statusBar()
    n = len(reference_frames)
    # frame 2 (pose index 1) is shown; with a new unmatched weight it cannot be solved
    fail_frames(monkeypatch, {1}, when=lambda s: s.unmatched_weight == 0.5)
    old = pb.session
    tl.unmatched.setValue(0.5)
    qtbot.waitUntil(lambda: pb.unsolved == 1, timeout=30000)
    assert pb.session is not old and pb.showing_old
    np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[1], rtol=0, atol=1e-9)
    assert tl.frame_label.text() == f"frame 2 of {n}: {scene.poses.names[1]} (failed: old frame 2 shown)"
    assert bar.currentMessage().endswith(f"the target view shows frame 2 of {n} as solved before the last "
                                         "change, not this pose")
    # the undo brings the old inputs back, and with them their frame: it is current again
    window.state.undo()
    qtbot.waitUntil(lambda: pb.session is old and pb.shown == 1, timeout=30000)
    assert not pb.showing_old and tl.frame_label.text() == f"frame 2 of {n}: {scene.poses.names[1]}"


def test_a_transfer_that_cannot_be_built_is_said_and_not_waited_for(window, qtbot, dialogs, monkeypatch, demo):
    import time

    from dtviewer.app.playback import TransferSession

    scene, corr = demo
    n = len(scene.poses)

    from dtviewer.core.errors import DtviewerError

    def prepare(*args, **kwargs):
        raise DtviewerError("the transfer cannot be built (a test's failure)")
        yield

    monkeypatch.setattr(TransferSession, "prepare", staticmethod(prepare))
    window.open_demo("creature")
    pb, tl = window.playback, window.timeline
    tl.slider.setValue(-1)
    window.state.set_correspondence(corr)
    assert tl.info.text() == "factorizing the transfer..."
    qtbot.waitUntil(lambda: pb.broken != "", timeout=20000)
    assert any("cannot be built" in text for _, text in window.errors)
    assert tl.info.text() == "the transfer could not be built: the transfer cannot be built (a test's failure)"
    click(qtbot, tl.next_button)
    assert window.state.view.pose_index == 0 and pb.unsolved == 0
    assert tl.frame_label.text() == f"frame 1 of {n}: {scene.poses.names[0]} (failed: reference shown)"
    assert "cannot be built" in window.statusBar().currentMessage()
    np.testing.assert_array_equal(np.asarray(window.right.poly.points), scene.target.vertices)
    start = time.monotonic()
    assert pb.flush(120_000) is False
    assert time.monotonic() - start < 30.0         # returned on the failure, not on the 2-minute timeout
    monkeypatch.undo()
    window.open_demo("creature")                   # the next test gets a window that transfers
