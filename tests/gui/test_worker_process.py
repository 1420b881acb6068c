"""Big solves run in a child process (app.worker.InProcess): the GUI keeps its interpreter while
CHOLMOD holds the child's, a cancel ends the child at once, and the results, progress and errors
are the ones the same generator gives on a thread."""

from __future__ import annotations

import multiprocessing
import time

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui


@pytest.fixture(scope="module")
def creature():
    from dtviewer.demos import load_demo

    return load_demo("creature")


def _run(qtbot, factory):
    from dtviewer.app.worker import Job

    job = Job(factory)
    got = {"progress": [], "finished": [], "failed": [], "cancelled": 0}
    job.progress.connect(got["progress"].append)
    job.finished.connect(got["finished"].append)
    job.failed.connect(got["failed"].append)
    job.cancelled.connect(lambda: got.__setitem__("cancelled", got["cancelled"] + 1))
    return job, got


def test_a_child_gives_the_threads_result_and_progress(qtbot, creature):
    from dtviewer.app.worker import InProcess
    from dtviewer.core.correspondence import correspond_iter

    sc = creature
    job, got = _run(qtbot, lambda: InProcess(correspond_iter, (sc.source, sc.target, sc.markers)))
    with qtbot.waitSignal(job.done, timeout=60000):
        job.start()
    job.wait()
    thread, tgot = _run(qtbot, lambda: correspond_iter(sc.source, sc.target, sc.markers))
    with qtbot.waitSignal(thread.done, timeout=60000):
        thread.start()
    thread.wait()
    (a,), (b,) = got["finished"], tgot["finished"]
    np.testing.assert_array_equal(a.deformed, b.deformed)
    np.testing.assert_array_equal(a.pairs, b.pairs)
    assert [(p.phase, p.done, p.total) for p in got["progress"]] == \
           [(p.phase, p.done, p.total) for p in tgot["progress"]]
    assert got["failed"] == [] and not multiprocessing.active_children()


def test_a_childs_bad_input_is_the_users_one_line(qtbot, creature):
    from dtviewer.app.worker import InProcess
    from dtviewer.core.correspondence import correspond_iter
    from dtviewer.core.markers import Markers

    sc = creature
    two = Markers(sc.markers.pairs[:2])
    job, got = _run(qtbot, lambda: InProcess(correspond_iter, (sc.source, sc.target, two)))
    with qtbot.waitSignal(job.done, timeout=60000):
        job.start()
    job.wait()
    (failure,) = got["failed"]
    assert failure.user and "marker" in failure.message.lower()
    assert "in the worker process" in failure.details          # the child's traceback, for the log


def test_cancel_ends_the_child_at_once(qtbot, creature):
    from dtviewer.app.worker import InProcess
    from dtviewer.core.correspondence import CorrespondenceParams, correspond_iter

    sc = creature
    slow = CorrespondenceParams(w_closest=(10.0,) * 400)
    job, got = _run(qtbot, lambda: InProcess(correspond_iter, (sc.source, sc.target, sc.markers, slow)))
    job.start()
    qtbot.waitUntil(lambda: len(got["progress"]) >= 3, timeout=60000)
    t0 = time.perf_counter()
    with qtbot.waitSignal(job.done, timeout=10000):
        job.cancel()
    assert time.perf_counter() - t0 < 5
    job.wait()
    assert got["cancelled"] == 1 and got["finished"] == [] and got["failed"] == []
    qtbot.waitUntil(lambda: not multiprocessing.active_children(), timeout=5000)


def test_a_cancel_does_not_wait_for_a_call_that_cannot_be_interrupted(qtbot):
    """The child runs a call that keeps its interpreter locked for minutes: the GUI's timers keep
    firing meanwhile, and a cancel ends the child instead of waiting for the call to end (a job
    on a thread can only stop after it)."""
    from dtviewer.app.worker import InProcess
    from slow_work import locked_call

    job, got = _run(qtbot, lambda: InProcess(locked_call, (40,)))
    ticks = []
    timer = QtCore.QTimer()
    timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
    timer.start(20)
    job.start()
    qtbot.waitUntil(lambda: len(got["progress"]) == 1, timeout=60000)
    n = len(ticks)
    qtbot.wait(500)                                  # the child is in the locked call
    assert len(ticks) > n                            # the GUI's event loop kept running
    with qtbot.waitSignal(job.done, timeout=20000):
        job.cancel()
    timer.stop()
    job.wait()
    assert got["cancelled"] == 1 and got["finished"] == [] and len(got["progress"]) == 1
    qtbot.waitUntil(lambda: not multiprocessing.active_children(), timeout=5000)


def test_the_viewer_solves_a_big_pair_in_a_child(window, qtbot, creature, monkeypatch):
    """Above the threshold (lowered here) Solve runs the correspondence in a child: the panel's
    progress and result are what the thread gives."""
    from dtviewer.core.correspondence import correspond

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    window.open_demo("creature")
    panel = window.corr_panel
    children = []
    real = multiprocessing.context.SpawnProcess.start

    def start(self):
        children.append(self.name)
        return real(self)

    monkeypatch.setattr(multiprocessing.context.SpawnProcess, "start", start)
    QTest.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.state.correspondence is not None, timeout=60000)
    assert "dtviewer-work" in children
    ref = correspond(creature.source, creature.target, creature.markers)
    np.testing.assert_array_equal(window.state.correspondence.deformed, ref.deformed)
    assert window.errors == []
