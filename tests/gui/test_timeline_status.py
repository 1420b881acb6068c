"""The status line about the shown pose says what is true of the pose, the target view and the inputs
now: a line about a pose being transferred or one that failed goes when the reference is shown, and
one about a failed frame becomes the out-of-date line when an edit makes the correspondence stale."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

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


def test_the_timeline_s_factorization_never_replaces_the_line_of_an_export_s_end(window, qtbot, demo, tmp_path,
                                                                               monkeypatch, dialogs):
    """The timeline's factorization goes on in the background while an export fails (here it starts
    only then, as on a loaded machine, where it ended after the export had): its progress is said on
    the timeline's own line, and the status bar keeps the export's end, which it alone says once the
    dialog is closed.  Its progress lines ("assembling 8,821 triangle pairs", then "transfer
    factorized in ...") replaced the export's line (the export dialog test failed so once)."""
    import threading

    from dtviewer.app import export_dialog, playback
    from dtviewer.core.errors import DtviewerError
    from test_export_dialog import dialog_for

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
    ended = threading.Event()
    real_prepare = playback.TransferSession.prepare.__func__

    def held_prepare(cls, *a, **k):       # the timeline's build: once the export has ended
        ended.wait(60)
        return (yield from real_prepare(cls, *a, **k))

    def failing(*a, **k):
        raise DtviewerError("frame 1 cannot be written: the disk is full")
        yield

    monkeypatch.setattr(playback.TransferSession, "prepare", classmethod(held_prepare))
    monkeypatch.setattr(export_dialog, "export_transfer_iter", failing)
    said = []
    window.playback.message.connect(said.append)
    d = None
    try:
        window.open_demo("creature")
        window.state.set_correspondence(demo[1])
        QtWidgets.QApplication.processEvents()
        d = dialog_for(window, tmp_path / "out", first=1, last=4, extras=False)
        d.export_button.click()
        d.wait(60000)
        assert d.outcome == "failed"
        line = "export failed: frame 1 cannot be written: the disk is full"
        assert window.statusBar().currentMessage() == line
        ended.set()
        qtbot.waitUntil(lambda: window.playback.session is not None
                        and window.timeline.info.text().startswith("factorized in"), timeout=60000)
        assert said[0] == f"assembling {len(demo[1].pairs):,} triangle pairs" and said[-1].startswith("transfer factorized in")
        assert window.statusBar().currentMessage() == line
    finally:
        ended.set()
        window.playback.message.disconnect(said.append)
        if d is not None:
            d.close()
