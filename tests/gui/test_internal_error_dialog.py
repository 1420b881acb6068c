"""The internal-error dialog says one line -- what failed, that it is not the user's files, where
the log is -- and keeps the traceback in the log and behind a collapsed "Show details" and "Copy
details" (never on screen unasked)."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui


def click(button):
    """A real left click in the middle of ``button``."""
    QTest.mouseClick(button, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, button.rect().center())
    QtWidgets.QApplication.processEvents()


def visible_text(dialog) -> str:
    """Every text the shown dialog paints: its labels and its visible text boxes."""
    parts = [w.text() for w in dialog.findChildren(QtWidgets.QLabel) if w.isVisible()]
    parts += [w.toPlainText() for w in dialog.findChildren(QtWidgets.QPlainTextEdit) if w.isVisible()]
    parts += [w.toPlainText() for w in dialog.findChildren(QtWidgets.QTextEdit) if w.isVisible()]
    return "\n".join(parts)


def test_an_internal_error_shows_one_line_and_the_traceback_only_behind_show_details(window, qtbot, tmp_path,
                                                                                    monkeypatch, qapp):
    log = tmp_path / "errors.log"
    monkeypatch.setenv("DTVIEWER_LOG", str(log))

    def mirror_bug():
        return {}["pairs"]

    window.guard("Mirror markers", mirror_bug)
    dialog = window.reporter.last_dialog
    qtbot.waitUntil(dialog.isVisible, timeout=5000)
    shown = visible_text(dialog)
    # the one line: what failed, not the user's files, where the log is
    assert "Mirror markers" in shown and "not your files" in shown and str(log) in shown
    # ...and nothing of the traceback on screen
    traceback = dialog.failure.details
    assert "Traceback (most recent call last)" in traceback and 'return {}["pairs"]' in traceback
    assert "Traceback" not in shown and "File \"" not in shown and 'return {}["pairs"]' not in shown
    assert not dialog.details.isVisible()
    # the log holds the traceback
    assert 'return {}["pairs"]' in log.read_text() and "KeyError" in log.read_text()
    # Show details opens it, exactly the traceback; a second click closes it again
    click(dialog.details_button)
    assert dialog.details.isVisible() and dialog.details.toPlainText() == traceback
    assert dialog.details_button.text() == "Hide details"
    click(dialog.details_button)
    assert not dialog.details.isVisible() and dialog.details_button.text() == "Show details"
    # Copy details puts the whole traceback on the clipboard, collapsed or not
    qapp.clipboard().clear()
    click(dialog.copy_button)
    assert qapp.clipboard().text() == traceback
    dialog.close()
