"""Once the user answers Yes to the recovery question, the autosaved session's poses (left unread
for the question: many frames of a big mesh) are read on a worker.  They were read on the GUI
thread inside the answer, which froze the window for seconds.  The window keeps answering while
they are read, the status line says what is being restored, and the session comes back with its
poses; poses that cannot be read are said so, the rest (meshes, markers, pins) restored."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtCore

from test_recovery_changed import close, new_window, write_meshes
from test_recovery_worker import click_when_asked

pytestmark = pytest.mark.gui


def crashed_session_with_poses(folder, state_dir, qtbot):
    """A window with meshes, four poses from poses.npz, markers and a pin, autosaved, then "crashed"."""
    scene = write_meshes(folder)
    np.savez(folder / "poses.npz", vertices=scene.poses.vertices[:4])
    win = new_window(state_dir)
    win.load_source(folder / "src.obj")
    win.load_target(folder / "tgt.obj")
    win.load_poses([folder / "poses.npz"])
    st = win.state
    st.add_marker(10, 20, "a")
    st.add_marker(30, 40)
    st.pins.add(7)
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    win._autosave_timer.stop()
    return scene, win, [(m.source, m.target, m.name) for m in st.markers]


def hold_pose_reads(monkeypatch):
    """``(gate, reads)``: meshio.load_poses off the GUI thread waits until ``gate`` is set (on the GUI
    thread it cannot wait: the test would hang); ``reads`` collects the thread of every read."""
    from dtviewer.core import meshio

    gui = threading.current_thread()
    gate, reads = threading.Event(), []
    real = meshio.load_poses

    def held_read(*args, **kwargs):
        reads.append(threading.current_thread())
        if threading.current_thread() is not gui:
            assert gate.wait(20), "the test never released the read"
        return real(*args, **kwargs)

    monkeypatch.setattr(meshio, "load_poses", held_read)
    return gate, reads


def test_the_poses_are_read_on_a_worker_after_yes_and_restored(qapp, qtbot, tmp_path, monkeypatch):
    state_dir = tmp_path / "state"
    scene, first, made = crashed_session_with_poses(tmp_path, state_dir, qtbot)
    gate, reads = hold_pose_reads(monkeypatch)
    second = new_window(state_dir)
    second.show()
    seen: list = []
    clicker = click_when_asked("Yes", seen)             # the real question, answered with a click
    ticks = []
    beat = QtCore.QTimer()
    beat.timeout.connect(lambda: ticks.append(1))
    try:
        assert second.offer_recovery(wait=False) is None
        beat.start(10)
        qtbot.waitUntil(lambda: bool(reads), timeout=20000)               # Yes clicked: the read began
        assert len(seen) == 1 and "Restore that session (meshes, poses, markers, pins, view settings)?" in seen[0]
        assert reads[0] is not threading.current_thread(), "the autosaved poses were read on the GUI thread"
        n = len(ticks)
        qtbot.waitUntil(lambda: len(ticks) >= n + 5, timeout=10000)       # the event loop runs meanwhile ...
        assert not gate.is_set() and second.state.poses is None and second.state.markers == []  # ... not restored yet
        assert second.statusBar().currentMessage() == \
            "restoring the session: reading the autosaved poses (poses.npz) ..."
        gate.set()
        qtbot.waitUntil(lambda: second.state.poses is not None, timeout=20000)
    finally:
        gate.set()
        beat.stop()
        clicker.stop()
    try:
        st = second.state
        assert len(reads) == 1 and len(seen) == 1
        np.testing.assert_array_equal(st.poses.vertices, scene.poses.vertices[:4])
        assert st.pose_specs == [str(tmp_path / "poses.npz")]
        assert [(m.source, m.target, m.name) for m in st.markers] == made and st.pins.vertices() == [7]
        np.testing.assert_array_equal(st.source.vertices, scene.source.vertices)
        np.testing.assert_array_equal(st.target.vertices, scene.target.vertices)
        assert second.statusBar().currentMessage() == "recovered the session: 2 markers and 1 pin"
        assert st.dirty and second.errors == []
        # the worker's last signal (done) follows the restore: busy until it is delivered
        qtbot.waitUntil(lambda: not second._recovery_poses.busy, timeout=5000)
        st.undo()                                       # one undo step takes the whole restore back
        assert st.source is None and st.poses is None and st.markers == []
    finally:
        close(qapp, first, second)


def test_waiting_offer_returns_once_the_poses_are_restored(qapp, qtbot, tmp_path, dialogs):
    state_dir = tmp_path / "state"
    scene, first, made = crashed_session_with_poses(tmp_path, state_dir, qtbot)
    second = new_window(state_dir)
    try:
        assert second.offer_recovery() is True
        st = second.state
        np.testing.assert_array_equal(st.poses.vertices, scene.poses.vertices[:4])
        assert [(m.source, m.target, m.name) for m in st.markers] == made and second.errors == []
    finally:
        close(qapp, first, second)


def test_poses_that_cannot_be_read_are_said_so_and_the_markers_and_pins_are_restored(qapp, qtbot, tmp_path,
                                                                                   dialogs):
    state_dir = tmp_path / "state"
    scene, first, made = crashed_session_with_poses(tmp_path, state_dir, qtbot)
    (tmp_path / "poses.npz").write_bytes(b"not a zip file")       # the poses file is broken since
    second = new_window(state_dir)
    try:
        assert second.offer_recovery() is True
        st = second.state
        assert [(m.source, m.target, m.name) for m in st.markers] == made and st.pins.vertices() == [7]
        np.testing.assert_array_equal(st.target.vertices, scene.target.vertices)
        assert st.poses is None and st.pose_specs == []
        [(title, text)] = dialogs.warnings
        assert title == "Recover" and second.errors == [(title, text)]
        assert text.startswith(f"the autosaved poses ({tmp_path / 'poses.npz'}) could not be read: ")
        assert text.endswith("The session was restored without them (meshes, markers, pins, view settings); load "
                             "the poses again with File > Load source poses.")
        said = second.statusBar().currentMessage()
        assert said.startswith("recovered the session: 2 markers and 1 pin") and \
            "the autosaved poses (poses.npz) could not be read (" in said
        # the restored markers are in this window's autosave now (the crashed one is gone)
        record = second.autosave.read()
        assert [(m.source, m.target, m.name) for m in record["markers"]] == made
    finally:
        close(qapp, first, second)


def test_meshes_loaded_while_the_poses_are_read_stop_the_restore_and_the_autosave_is_kept(qapp, qtbot, tmp_path,
                                                                                          monkeypatch, dialogs):
    """The window is usable while the poses are read: a target loaded meanwhile is not replaced by
    the restore the user said Yes to before it; nothing is restored and the autosave is offered again."""
    state_dir = tmp_path / "state"
    scene, first, made = crashed_session_with_poses(tmp_path, state_dir, qtbot)
    crashed = first.autosave.path
    gate, reads = hold_pose_reads(monkeypatch)
    second = new_window(state_dir)
    try:
        assert second.offer_recovery(wait=False) is None
        qtbot.waitUntil(lambda: bool(reads), timeout=20000)
        second.load_target(tmp_path / "tgt.obj")                 # the user goes on meanwhile
        loaded = second.state.target
        gate.set()
        qtbot.waitUntil(lambda: second._recovered is False, timeout=20000)
        st = second.state
        assert st.target is loaded and st.source is None and st.poses is None and st.markers == []
        assert second.statusBar().currentMessage() == (
            "the autosaved session was not restored (other meshes or poses were loaded while the autosaved "
            "poses were read); it is kept and offered again at the next start")
        assert crashed.exists() and second.errors == [] and len(dialogs.questions) == 1
    finally:
        gate.set()
        close(qapp, first, second)
