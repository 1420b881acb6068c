"""The GUI tests' watchdog closes a modal dialog nobody answers, instead of the run hanging."""

from __future__ import annotations

import time

from modal_watch import ModalWatch


def test_an_unanswered_modal_dialog_is_closed_and_recorded(qapp):
    from PySide6 import QtWidgets

    watch = ModalWatch(limit=0.5, every_ms=50)
    box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Warning, "Changed on disk", "Save anyway?",
                                QtWidgets.QMessageBox.StandardButton.Cancel)
    t0 = time.monotonic()
    box.exec()                                   # returns only because the watch closes it
    took = time.monotonic() - t0
    watch.stop()
    assert watch.stuck == [("Changed on disk", "Save anyway?")]
    assert 0.5 <= took < 30


def test_a_dialog_answered_in_time_is_not_recorded(qapp):
    from PySide6 import QtCore, QtWidgets

    watch = ModalWatch(limit=5.0, every_ms=50)
    box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Question, "Rig or poses?", "Which?",
                                QtWidgets.QMessageBox.StandardButton.Cancel)
    QtCore.QTimer.singleShot(300, box.reject)
    box.exec()
    watch.stop()
    assert watch.stuck == []
