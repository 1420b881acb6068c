"""The viewer's one error path.

- A **user-facing error** (:class:`dtviewer.core.errors.DtviewerError`, and ``OSError`` of a file
  the user named) shows its one-line message in a warning dialog (:meth:`ErrorReporter.report`).
- **Anything else** raised by a worker or a slot is an internal error: the traceback is written to
  the error log (:func:`write_log`) and a dialog says so in one line (what failed, not the user's
  files, where the log is); the traceback is only behind its collapsed "Show details" and its "Copy
  details" button, which puts it on the clipboard (:class:`InternalErrorDialog`).

:func:`guard` runs a callable under this policy; actions, panels and workers all go through the
window's :class:`ErrorReporter`, so the event loop never sees an exception.
"""

from __future__ import annotations

import sys
from html import escape
from pathlib import Path

from PySide6 import QtGui, QtWidgets

from dtviewer.core.errors import DtviewerError, is_user_error, log_internal_error, log_path, user_message  # noqa: F401

from .worker import Failure


class ReportsFailures:
    """Mixin of the panels: ``_guard(title, fn, ...)`` runs an action and reports any error it
    raises through the panel's ``failed(title, exc)`` signal (the window shows it), never raising
    into Qt's event loop."""

    def _guard(self, title, fn, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - reported by the window
            self.failed.emit(title, exc)
        return None


def write_log(failure: Failure, where: str = "viewer") -> Path | None:
    """Append the internal error to the error log the command line writes too
    (:func:`dtviewer.core.errors.log_internal_error`: version, platform, what was being done, the
    traceback; :func:`~dtviewer.core.errors.log_path`); returns the path, None when it cannot be
    written (logging never raises)."""
    return log_internal_error(failure.exc, where).log_path


class InternalErrorDialog(QtWidgets.QDialog):
    """"Internal error": one line -- what failed, that it is not the user's files, where the log
    is -- and the traceback only behind a collapsed "Show details" (and "Copy details", which puts
    it on the clipboard); the log file holds it too."""

    def __init__(self, parent, title: str, failure: Failure, log: Path | None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Internal error")
        self.failure = failure
        self.text = QtWidgets.QLabel(
            f"<b>{escape(title)}</b> failed because of an internal error in dtviewer, not your files; "
            + (f"the details are in {escape(str(log))}, please send that file with a report."
               if log else "the details could not be written to the log (use Copy details).")
            )
        self.text.setWordWrap(True)
        self.text.setTextInteractionFlags(self.text.textInteractionFlags()
                                          | QtGui.Qt.TextInteractionFlag.TextSelectableByMouse)
        self.details = QtWidgets.QPlainTextEdit(failure.details)
        self.details.setReadOnly(True)
        self.details.setMinimumHeight(140)
        self.details.setVisible(False)                # collapsed: the traceback is for the log
        self.details_button = QtWidgets.QPushButton("Show details")
        self.details_button.setCheckable(True)
        self.details_button.toggled.connect(self.show_details)
        self.copy_button = QtWidgets.QPushButton("Copy details")
        self.copy_button.clicked.connect(self.copy_details)
        close = QtWidgets.QPushButton("Close")
        close.setDefault(True)
        close.clicked.connect(self.accept)
        row = QtWidgets.QHBoxLayout()
        row.addWidget(self.details_button)
        row.addWidget(self.copy_button)
        row.addStretch(1)
        row.addWidget(close)
        layout = QtWidgets.QVBoxLayout(self)
        layout.addWidget(self.text)
        layout.addWidget(self.details, 1)
        layout.addLayout(row)
        self.setMinimumWidth(480)

    def show_details(self, shown: bool) -> None:
        self.details.setVisible(shown)
        self.details_button.setText("Hide details" if shown else "Show details")
        self.adjustSize()

    def copy_details(self) -> None:
        QtWidgets.QApplication.clipboard().setText(self.failure.details)


class ErrorReporter:
    """Shows errors for a window: dialogs when ``interactive``, else one line on stderr each.

    ``shown`` lists ``(title, message)`` of every error reported; ``last_dialog`` is the newest
    internal-error dialog (opened window-modal, without blocking the caller)."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        self.parent = parent
        self.interactive = True
        self.shown: list[tuple[str, str]] = []
        self.last_dialog: InternalErrorDialog | None = None
        self.status = None          # callable(str): where refused edits (StateError) are said

    def refused(self, exc: BaseException) -> bool:
        """A refused edit (:class:`~dtviewer.app.state.StateError`) goes to the status bar."""
        from .state import StateError

        if isinstance(exc, StateError) and self.status is not None:
            self.status(user_message(exc))
            return True
        return False

    def report(self, title: str, error) -> None:
        """``error``: an exception, a :class:`Failure` or a message (a user-facing one)."""
        title = title.replace("&", "").rstrip(".")
        failure = error if isinstance(error, Failure) else Failure.of(error) \
            if isinstance(error, BaseException) else None
        if failure is None or failure.user:
            message = str(error) if failure is None else failure.message
            self.shown.append((title, message))
            if not self.interactive:
                print(f"dtviewer: {title}: {message}", file=sys.stderr)
                return
            QtWidgets.QMessageBox.warning(self.parent, title, message)
            return
        log = write_log(failure, f"viewer: {title}")
        message = f"internal error: {type(failure.exc).__name__}: {failure.exc}"
        self.shown.append(("Internal error", message))
        if not self.interactive:
            print(f"dtviewer: {title}: {message}" + (f" (details in {log})" if log else ""), file=sys.stderr)
            return
        self.last_dialog = InternalErrorDialog(self.parent, title, failure, log)
        self.last_dialog.open()

    def guard(self, title: str, fn, *args, **kwargs):
        """Run ``fn``; any exception is reported (see the module docstring) and None returned."""
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - the last line of defence of every action
            if not self.refused(exc):
                self.report(title, exc)
        return None


def message_of(exc: BaseException) -> str:
    return user_message(exc)
