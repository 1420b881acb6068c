"""Closing the window (or opening another project or the demo) while a correspondence solve or a
rig build runs asks first: the work would be stopped and its result lost, and the window had
closed without a word (with nothing unsaved yet, nothing was asked at all).  No keeps the window
and the work going; Yes closes (the work is stopped)."""

from __future__ import annotations

import threading

import pytest
from PySide6 import QtCore, QtGui, QtWidgets

pytestmark = pytest.mark.gui


def answer_when_asked(answers: dict, seen: list):
    """Press the button ``answers[title]`` in each modal message box as it is shown; (title, text)
    into ``seen``."""

    def look():
        box = QtWidgets.QApplication.activeModalWidget()
        if isinstance(box, QtWidgets.QMessageBox) and box.isVisible():
            seen.append((box.windowTitle(), box.text()))
            label = answers[box.windowTitle()]
            next(b for b in box.buttons() if b.text().replace("&", "") == label).click()

    timer = QtCore.QTimer()
    timer.timeout.connect(look)
    timer.start(30)
    return timer


def held_solve(monkeypatch):
    """The correspondence solve waits for the returned event after its first step."""
    from dtviewer.core import correspondence

    gate = threading.Event()
    real = correspondence.correspond_iter

    def held(*args, **kwargs):
        gen = real(*args, **kwargs)
        yield next(gen)
        gate.wait(30)
        return (yield from gen)

    monkeypatch.setattr(correspondence, "correspond_iter", held)
    return gate


@pytest.fixture
def solving(qapp, qtbot, tmp_path, monkeypatch):
    """A shown window with the creature demo whose solve (clicked) is held after its first step."""
    from dtviewer.app.main_window import MainWindow

    gate = held_solve(monkeypatch)
    win = MainWindow(state_dir=tmp_path / "state")
    win.show()
    win.open_demo("creature")
    yield win, gate
    gate.set()
    win.ask_on_close = False
    win.shutdown()
    win.close()
    win.deleteLater()
    qapp.processEvents()


def solve(qtbot, win):
    qtbot.mouseClick(win.corr_panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: win.corr_panel.solver.busy, timeout=5000)


RUNNING = ("The correspondence solve is still running. {why} now stops it, and nothing of it is kept. "
           "{why} anyway?")


def test_closing_while_a_solve_runs_asks_and_no_keeps_it_going(solving, qtbot):
    win, gate = solving
    assert not win.state.dirty                       # nothing unsaved: the close asked nothing before
    solve(qtbot, win)
    seen: list = []
    timer = answer_when_asked({"Work in progress": "No"}, seen)
    try:
        event = QtGui.QCloseEvent()
        win.closeEvent(event)                        # the title bar's close button, File > Quit
        assert not event.isAccepted() and win.isVisible() and win.corr_panel.solver.busy
        assert seen == [("Work in progress", RUNNING.format(why="Closing"))]
        source = win.state.source
        win.open_demo("face")                        # File > Open demo > face
        assert seen[1:] == [("Work in progress", RUNNING.format(why="Opening the demo"))]
        assert win.state.source is source and win.corr_panel.solver.busy      # not opened: No
    finally:
        timer.stop()
    gate.set()                                       # the solve goes on to its end, and is used
    qtbot.waitUntil(lambda: win.state.status("correspondence") == "current", timeout=60000)
    event = QtGui.QCloseEvent()
    n = len(seen)
    win.state.mark_clean()
    win.closeEvent(event)                            # nothing runs, nothing unsaved: no question
    assert event.isAccepted() and len(seen) == n


def test_closing_while_a_solve_runs_closes_on_yes_after_the_unsaved_changes_question(solving, qtbot):
    win, gate = solving
    win.state.rename_marker(win.state.markers[0].id, "renamed")
    solve(qtbot, win)
    seen: list = []
    timer = answer_when_asked({"Work in progress": "Yes", "Unsaved changes": "Discard"}, seen)
    try:
        event = QtGui.QCloseEvent()
        win.closeEvent(event)
    finally:
        timer.stop()
    assert event.isAccepted() and [t for t, _ in seen] == ["Work in progress", "Unsaved changes"]
    assert not win.corr_panel.solver.busy            # stopped: shut down with the window
