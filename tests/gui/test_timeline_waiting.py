"""A frame not drawn yet: once it has been waited for a moment (timeline.WAITING_MS), the label says
it is being solved and names what the target view shows meanwhile (the last frame, one solved
before the last edit while the new transfer is factorized, or the reference), and the status line
does not say "transferred" before it is; both are the plain ones when the frame is drawn."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from test_timeline_failures import click, solved  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def test_a_frame_being_solved_says_so_and_names_the_frame_shown(solved, qtbot, demo, reference_frames):  # noqa: F811
    from dtviewer.app.main_window import TRANSFERRED
    from dtviewer.app.timeline import WAITING_MS

    window, (scene, _) = solved, demo
    pb, tl, bar = window.playback, window.timeline, window.statusBar()
    n, names = len(reference_frames), scene.poses.names
    gate = pb.session._lock
    gate.acquire()                      # frame 3 (pose index 2) cannot be solved until released
    try:
        click(qtbot, tl.next_button)
        assert window.state.view.pose_index == 2 and pb.shown == 1
        assert tl.frame_label.text() == f"frame 3 of {n}: {names[2]}"        # not at once ...
        assert bar.currentMessage() == (f"{scene.poses.label(2)} (being transferred: the target view shows "
                                        f"frame 2 of {n} until it is drawn)")
        qtbot.wait(WAITING_MS + 300)
        assert tl.frame_label.text() == f"frame 3 of {n}: {names[2]} (solving: frame 2 shown)"    # ... but soon
        assert "being solved" in tl.frame_label.toolTip()
        np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[1], rtol=0, atol=1e-9)
    finally:
        gate.release()
    qtbot.waitUntil(lambda: pb.shown == 2, timeout=20000)
    assert tl.frame_label.text() == f"frame 3 of {n}: {names[2]}"
    assert bar.currentMessage() == scene.poses.label(2) + TRANSFERRED


def test_after_an_edit_the_old_frame_is_said_until_the_new_transfer_draws(solved, qtbot, demo, monkeypatch,  # noqa: F811
                                                                          reference_frames):
    from dtviewer.app.playback import TransferSession
    from dtviewer.app.timeline import WAITING_MS

    window, (scene, _) = solved, demo
    pb, tl = window.playback, window.timeline
    n = len(reference_frames)
    gate = threading.Event()
    prepare = TransferSession.prepare

    def held(*args, **kwargs):               # the new factorization waits for the gate
        gate.wait(30)
        return (yield from prepare(*args, **kwargs))

    monkeypatch.setattr(TransferSession, "prepare", staticmethod(held))
    try:
        tl.unmatched.setValue(0.25)          # a new transfer setting: a new factorization
        qtbot.wait(WAITING_MS + 300)
        assert pb.session is None and pb.showing_old
        assert tl.frame_label.text() == f"frame 2 of {n}: {scene.poses.names[1]} (solving: old frame 2 shown)"
        assert "factorized" in tl.frame_label.toolTip()
        np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[1], rtol=0, atol=1e-9)
    finally:
        gate.set()
    qtbot.waitUntil(lambda: pb.shown == 1 and pb.session is not None, timeout=30000)
    assert not pb.showing_old and tl.frame_label.text() == f"frame 2 of {n}: {scene.poses.names[1]}"
