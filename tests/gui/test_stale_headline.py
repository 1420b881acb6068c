"""The Correspondence panel's headline when the inputs change while a solve runs: it says the result
will be out of date while the solve still runs, and "out of date (...) -- Solve again" once it
ends (it kept the last progress words, "done", in black with a full bar)."""

from __future__ import annotations

import threading

import pytest
from PySide6 import QtCore, QtWidgets


@pytest.fixture
def gated(monkeypatch):
    """The real solve, held after its first progress item until ``gate`` is set."""
    import dtviewer.core.correspondence as correspondence

    real = correspondence.correspond_iter
    gate, held = threading.Event(), threading.Event()

    def correspond_iter(*args, **kwargs):
        gen = real(*args, **kwargs)
        yield next(gen)
        held.set()
        gate.wait(120)
        return (yield from gen)

    monkeypatch.setattr(correspondence, "correspond_iter", correspond_iter)
    yield gate, held
    gate.set()


def _start(window, qtbot, gated):
    gate, held = gated
    window.open_demo("creature")
    panel = window.corr_panel
    qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    assert panel.running
    qtbot.waitUntil(held.is_set, timeout=60000)
    qtbot.waitUntil(lambda: panel.progress_items >= 1, timeout=10000)
    return gate, panel


def test_an_edit_during_the_solve_says_so_then_and_after(window, qtbot, dialogs, gated):
    from dtviewer.app.correspondence_panel import STALE_STYLE

    gate, panel = _start(window, qtbot, gated)
    st = window.state
    words = panel.phase.text()
    assert "out of date" not in words and panel.phase.styleSheet() == ""
    st.delete_markers([st.markers[0].id])
    QtWidgets.QApplication.processEvents()
    # still running: the headline says the result will be out of date, and why
    assert panel.running
    assert panel.phase.text() == f"{words} -- will be out of date when it ends (the markers changed since it started)"
    assert panel.phase.styleSheet() == STALE_STYLE
    gate.set()
    qtbot.waitUntil(lambda: not panel.running, timeout=120000)
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "stale"
    assert panel.phase.text() == "out of date (the markers changed) -- Solve again"
    assert panel.phase.styleSheet() == STALE_STYLE
    assert panel.solve_button.text() == "Solve again" and panel.solve_button.isEnabled()
    # the marker back: the finished solve's inputs again, so its result is current
    st.undo()
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "current"
    assert panel.phase.text() == f"{len(st.correspondence.pairs)} triangle pairs" and panel.phase.styleSheet() == ""


def test_an_edit_undone_during_the_solve_leaves_it_current(window, qtbot, dialogs, gated):
    gate, panel = _start(window, qtbot, gated)
    st = window.state
    words = panel.phase.text()
    st.delete_markers([st.markers[0].id])
    QtWidgets.QApplication.processEvents()
    assert "will be out of date" in panel.phase.text()
    st.undo()
    QtWidgets.QApplication.processEvents()
    assert panel.phase.text() == words and panel.phase.styleSheet() == ""
    gate.set()
    qtbot.waitUntil(lambda: not panel.running, timeout=120000)
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "current"
    assert panel.phase.text() == f"{len(st.correspondence.pairs)} triangle pairs"
    assert panel.solve_button.text() == "Solve"


OUT_OF_DATE = "the correspondence is out of date (the markers changed): Solve again to transfer the poses"


def test_the_status_line_of_a_landed_solve_goes_when_the_inputs_change(window, qtbot, dialogs):
    """'correspondence solved: N triangle pairs' stayed on the status bar for its 10 s after a marker
    edit made the correspondence out of date."""
    window.open_demo("creature")
    st, panel, bar = window.state, window.corr_panel, window.statusBar()
    qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not panel.running, timeout=120000)
    QtWidgets.QApplication.processEvents()
    assert bar.currentMessage() == f"correspondence solved: {len(st.correspondence.pairs)} triangle pairs"
    m = st.markers[0]
    st.move_marker(m.id, "target", (m.target + 1) % st.target.n_vertices)
    QtWidgets.QApplication.processEvents()
    assert bar.currentMessage() == OUT_OF_DATE
    st.undo()                       # current again: the out-of-date line is not left either
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "current" and bar.currentMessage() != OUT_OF_DATE


def test_the_line_of_a_solve_that_ended_out_of_date_goes_when_it_is_current(window, qtbot, dialogs, gated):
    gate, panel = _start(window, qtbot, gated)
    st, bar = window.state, window.statusBar()
    st.delete_markers([st.markers[0].id])
    gate.set()
    qtbot.waitUntil(lambda: not panel.running, timeout=120000)
    QtWidgets.QApplication.processEvents()
    said = bar.currentMessage()
    assert said == "the finished solve is out of date (the markers changed while it ran): press Solve again"
    st.undo()                       # the solve's inputs again: its result is current, the line goes
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "current" and bar.currentMessage() != said


def test_the_demo_line_goes_when_its_markers_go(window, qtbot, dialogs):
    """'demo 'creature': 27 preset markers. Press Solve ...' stayed after every marker was deleted."""
    window.open_demo("creature")
    st, bar = window.state, window.statusBar()
    opened = bar.currentMessage()
    assert opened.startswith(f"demo 'creature': {len(st.markers)} preset markers")
    st.delete_markers([m.id for m in st.markers])
    QtWidgets.QApplication.processEvents()
    assert bar.currentMessage() != opened and "preset markers" not in bar.currentMessage()
