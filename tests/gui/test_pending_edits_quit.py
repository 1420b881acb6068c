"""Ctrl+Q with a value typed into a setting box but not committed: the close commits it before
asking about unsaved changes, and starts no work after its shutdown.  (A module of its own: a
second main window's application shortcuts would make Ctrl+Q ambiguous.)"""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets
from PySide6.QtTest import QTest

from hosts import demo_from_files, press
from test_pending_edits import type_into, write_poses

pytestmark = pytest.mark.gui


def test_ctrl_q_commits_the_typed_value_asks_and_starts_nothing_after_shutdown(qapp, demo, tmp_path,
                                                                              dialogs, monkeypatch, qtbot):
    """Before: the close found nothing to save, and the box committed its text while the views
    closed, after the timeline had stopped: a factorization started on a thread the process then
    destroyed running (SIGABRT), and the edit was lost."""
    from dtviewer.app import worker
    from dtviewer.app.main_window import MainWindow

    started_after = []
    real_start = worker.LatestJob.start

    def start(self, *a, **k):
        if getattr(win, "_shut", False):
            started_after.append(self.name)
        return real_start(self, *a, **k)

    monkeypatch.setattr(worker.LatestJob, "start", start)
    win = MainWindow(state_dir=tmp_path / "state")
    win.resize(1366, 740)
    win.show()
    qapp.processEvents()
    try:
        st = demo_from_files(win, demo, tmp_path)
        win.load_poses(write_poses(demo, tmp_path))
        win.save_project(tmp_path / "p.dtvproj")
        qtbot.waitUntil(lambda: win.playback.session is not None and not win.running_work(), timeout=60000)
        assert not st.dirty
        type_into(win, win.timeline.unmatched, "3")
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Discard
        press(win, "Ctrl+Q")
        assert not win.isVisible(), (dialogs.questions, dialogs.warnings, win.errors)
        assert dialogs.questions == ["The project has unsaved changes. Save them before closing?"]
        assert st.transfer_settings.unmatched_weight == 3.0           # committed before the question
        for _ in range(20):
            QTest.qWait(10)
        assert started_after == []
        assert not any(j.is_running() for j in worker.Job.running)
        assert not win.autosave.path.exists()
    finally:
        worker.Job.shutdown_all()
        win.shutdown()
        win.deleteLater()
        qapp.processEvents()
