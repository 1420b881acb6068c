"""A watchdog for the GUI tests: a modal dialog nobody answers (a question a test did not expect,
opened with ``exec()``) would block the test run forever under Xvfb, where no one can click it.
:class:`ModalWatch` closes such a dialog after ``limit`` seconds and records it, so the test fails
naming the dialog instead of hanging the suite (tests/gui/conftest.py's autouse fixture)."""

from __future__ import annotations

import time


class ModalWatch:
    """Polls the application's active modal widget every ``every_ms``; one open for more than
    ``limit`` seconds is rejected (closed) and recorded in :attr:`stuck` as ``(title, text)``."""

    def __init__(self, limit: float = 60.0, every_ms: int = 250) -> None:
        from PySide6 import QtCore

        self.limit = limit
        self.stuck: list[tuple[str, str]] = []
        self._seen = None
        self._since = 0.0
        self._timer = QtCore.QTimer()
        self._timer.setInterval(every_ms)
        self._timer.timeout.connect(self._poll)
        self._timer.start()

    def _poll(self) -> None:
        from PySide6 import QtWidgets

        w = QtWidgets.QApplication.activeModalWidget()
        if w is None:
            self._seen = None
            return
        if w is not self._seen:
            self._seen, self._since = w, time.monotonic()
            return
        if time.monotonic() - self._since > self.limit:
            text = w.text() if isinstance(w, QtWidgets.QMessageBox) else ""
            self.stuck.append((w.windowTitle(), text))
            self._seen = None
            if isinstance(w, QtWidgets.QDialog):
                w.reject()
            else:
                w.close()

    def stop(self) -> None:
        self._timer.stop()
