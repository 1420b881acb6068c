"""What an autosave can restore is worked out on a worker: reading and hashing the autosaved
session's mesh files (seconds on million-triangle meshes) froze the window at start-up before the
question.  The window keeps answering while the files are read, the question comes once that is
done (a real message box, answered with a click) and the session is restored as before."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from test_recovery_changed import close, crashed_session, new_window, write_meshes

pytestmark = pytest.mark.gui


def click_when_asked(label: str, seen: list):
    """Click the button ``label`` of the modal message box once it is shown; its text into ``seen``."""

    def look():
        box = QtWidgets.QApplication.activeModalWidget()
        if isinstance(box, QtWidgets.QMessageBox) and box.isVisible():
            seen.append(box.text())
            next(b for b in box.buttons() if b.text().replace("&", "") == label).click()

    timer = QtCore.QTimer()
    timer.timeout.connect(look)
    timer.start(30)
    return timer


def test_the_recovery_reads_and_hashes_on_a_worker_and_still_restores(qapp, qtbot, tmp_path, monkeypatch):
    from dtviewer.app import session
    from dtviewer.core import correspondence

    scene = write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first, made = crashed_session(tmp_path, state_dir, qtbot)
    gui = threading.current_thread()
    gate, threads = threading.Event(), []
    load, hash_ = session._load_mesh, correspondence.mesh_hash

    def held_load(path):
        threads.append(("read", threading.current_thread()))
        assert gate.wait(10), "the test never released the read"
        return load(path)

    def counted_hash(*args, **kwargs):
        threads.append(("hash", threading.current_thread()))
        return hash_(*args, **kwargs)

    monkeypatch.setattr(session, "_load_mesh", held_load)
    monkeypatch.setattr(correspondence, "mesh_hash", counted_hash)
    second = new_window(state_dir)
    second.show()
    seen: list = []
    clicker = click_when_asked("Yes", seen)
    ticks = []
    beat = QtCore.QTimer()
    beat.timeout.connect(lambda: ticks.append(1))
    try:
        assert second.offer_recovery(wait=False) is None        # returns at once: the start-up goes on
        beat.start(10)
        qtbot.waitUntil(lambda: len(ticks) >= 5 and bool(threads), timeout=10000)     # the event loop runs ...
        assert seen == [] and second.state.markers == []         # ... while the file is read: not asked yet
        gate.set()
        qtbot.waitUntil(lambda: len(second.state.markers) == len(made), timeout=20000)
    finally:
        gate.set()
        beat.stop()
    try:
        kinds = sorted({k for k, _ in threads})
        assert kinds == ["hash", "read"] and [k for k, _ in threads].count("read") == 2
        assert all(t is not gui for _, t in threads), [(k, t.name) for k, t in threads]
        assert len(seen) == 1 and seen[0].startswith("Unsaved work was autosaved at ") and \
            "Restore that session (meshes, poses, markers, pins, view settings)?" in seen[0]
        st = second.state
        assert [(m.source, m.target, m.name) for m in st.markers] == made and st.pins.vertices() == [7]
        np.testing.assert_array_equal(st.target.vertices, scene.target.vertices)
        np.testing.assert_array_equal(st.source.faces, scene.source.faces)
        assert second.statusBar().currentMessage().startswith("recovered the session: 3 markers and 1 pin")
        assert st.dirty and second.errors == []
    finally:
        close(qapp, first, second)
        clicker.stop()


def test_meshes_loaded_while_the_plan_is_worked_out_get_a_plan_of_their_own(qapp, qtbot, tmp_path, monkeypatch,
                                                                            dialogs):
    """The command line's meshes land while the autosave is read: the question is about them (the
    very meshes the markers were made on: only the markers and pins are restored onto them)."""
    from dtviewer.app import session

    write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first, made = crashed_session(tmp_path, state_dir, qtbot)
    gate = threading.Event()
    load = session._load_mesh

    def held_load(path):
        if threading.current_thread() is not threading.main_thread():
            gate.wait(10)
        return load(path)

    monkeypatch.setattr(session, "_load_mesh", held_load)
    second = new_window(state_dir)
    try:
        assert second.offer_recovery(wait=False) is None
        second.load_source(tmp_path / "src.obj")                   # on the GUI thread, while it is read
        second.load_target(tmp_path / "tgt.obj")
        gate.set()
        qtbot.waitUntil(lambda: len(second.state.markers) == len(made), timeout=20000)
        assert len(dialogs.questions) == 1 and "made on the meshes loaded now (src, tgt)" in dialogs.questions[0]
        st = second.state
        assert [(m.source, m.target, m.name) for m in st.markers] == made and st.pins.vertices() == [7]
        assert second.errors == []
    finally:
        gate.set()
        close(qapp, first, second)
