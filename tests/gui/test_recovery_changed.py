"""Crash recovery when a mesh file changed on disk since the autosave: the markers (vertex numbers)
are offered onto the file as it is now when its vertex count is the same, saying it changed; an
autosave that cannot be restored is kept through the next session (its own autosaves, its clean
exit) until the user restores or discards it."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def write_meshes(folder, target_vertices=None):
    from dtviewer.core.meshio import write_obj
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    write_obj(folder / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(folder / "tgt.obj", scene.target.vertices if target_vertices is None else target_vertices,
              scene.target.faces)
    return scene


def crashed_session(folder, state_dir, qtbot):
    """A window that loads the files, places markers and a pin, is autosaved, then "crashes" (its
    autosave timer stopped, never shut down). Returns the window and the markers it made."""
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=state_dir)
    win.ask_on_close = False
    win.load_source(folder / "src.obj")
    win.load_target(folder / "tgt.obj")
    st = win.state
    st.add_marker(10, 20, "a")
    st.add_marker(30, 40)
    st.add_marker(50, 60, "c")
    st.pins.add(7)
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    win._autosave_timer.stop()
    return win, [(m.source, m.target, m.name) for m in st.markers]


def new_window(state_dir):
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=state_dir)
    win.ask_on_close = False
    return win


def close(qapp, *windows):
    for w in windows:
        w._autosave_timer.stop()
        w.shutdown()
        w.deleteLater()
    qapp.processEvents()


def test_a_changed_mesh_file_with_the_same_vertices_gets_its_markers_back_saying_so(qapp, qtbot, tmp_path,
                                                                                   dialogs):
    from dtviewer.core.meshio import load_mesh

    scene = write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first, made = crashed_session(tmp_path, state_dir, qtbot)
    moved = scene.target.vertices.copy()
    moved[0] += 0.125                          # the target file is edited: one vertex moved
    write_meshes(tmp_path, moved)
    second = new_window(state_dir)
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        asked = dialogs.questions[-1]
        assert ("The target file tgt.obj changed since the session was autosaved (it still has "
                f"{scene.target.n_vertices} vertices)") in asked
        assert "check that they still sit where they should" in asked
        st = second.state
        assert [(m.source, m.target, m.name) for m in st.markers] == made and st.pins.vertices() == [7]
        np.testing.assert_array_equal(st.target.vertices, load_mesh(tmp_path / "tgt.obj").vertices)
        said = second.statusBar().currentMessage()
        assert said.startswith("recovered the session: 3 markers and 1 pin") and \
            "tgt.obj changed since the session was autosaved: the markers and pins were restored by vertex " \
            "number onto it as it is now" in said
        assert st.dirty and second.errors == []
    finally:
        close(qapp, first, second)


def test_an_autosave_that_cannot_be_restored_is_kept_until_the_user_discards_it(qapp, qtbot, tmp_path, dialogs):
    from dtviewer.core.meshio import write_obj

    scene = write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first, made = crashed_session(tmp_path, state_dir, qtbot)
    # the target file now holds another mesh (the source's): the markers' numbers mean nothing on it
    assert scene.source.n_vertices != scene.target.n_vertices
    write_obj(tmp_path / "tgt.obj", scene.source.vertices, scene.source.faces)
    second = new_window(state_dir)
    try:
        assert not second.offer_recovery()             # Yes: kept for later
        text = dialogs.questions[-1]
        assert (f"the target file tgt.obj changed since the session was autosaved ({scene.source.n_vertices} vertices now, "
                f"{scene.target.n_vertices} then)") in text and "offered again at the next start" in text
        # this session works, is autosaved, saves and exits cleanly: the old work is still there
        second.open_demo("creature")
        second.state.rename_marker(second.state.markers[0].id, "renamed")
        qtbot.waitUntil(lambda: "renamed" in [m.name for m in (second.autosave.read() or {}).get("markers", [])],
                        timeout=5000)      # this session's own autosave
        second.save_project(tmp_path / "new.dtvproj")
        close(qapp, second)
        assert not second.autosave.path.exists() and len(second.autosave.held()) == 1
        third = new_window(state_dir)
        n = len(dialogs.questions)
        assert not third.offer_recovery()
        assert f"{len(made)} markers and 1 pin" in dialogs.questions[n]
        # the file comes back: the work is offered and, this time, discarded by the user
        write_meshes(tmp_path)
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
        fourth = new_window(state_dir)
        assert not fourth.offer_recovery()
        assert f"{len(made)} markers and 1 pin" in dialogs.questions[-1]
        assert fourth.autosave.read() is None and sorted(p.name for p in state_dir.iterdir()) == ["recent.json"]
        close(qapp, third, fourth)
    finally:
        close(qapp, first)


def test_an_autosave_whose_file_is_gone_says_where_it_is_kept_and_the_user_can_discard_it(qapp, qtbot, tmp_path,
                                                                                         dialogs):
    import json

    write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first, made = crashed_session(tmp_path, state_dir, qtbot)
    (tmp_path / "tgt.obj").unlink()                     # the target file is moved away
    B = QtWidgets.QMessageBox.StandardButton
    second = new_window(state_dir)
    try:
        dialogs.answer = B.Yes                          # keep it for later
        assert not second.offer_recovery()
        asked = dialogs.questions[-1]
        assert f"{tmp_path / 'tgt.obj'} is missing" in asked
        [held] = second.autosave.held()
        assert f"Yes keeps it in {held}: it is offered again at the next start" in asked and "No discards it" in asked
        assert [(m["source"], m["target"], m["name"]) for m in json.loads(held.read_text())["markers"]] == made
        close(qapp, second)
        third = new_window(state_dir)
        n = len(dialogs.questions)
        dialogs.answer = B.No                           # discard it
        assert not third.offer_recovery()
        assert f"Yes keeps it in {held}:" in dialogs.questions[n]
        assert third.autosave.read() is None and not held.exists()
        assert third.statusBar().currentMessage() == f"the autosave was discarded ({held.name})"
        close(qapp, third)
        fourth = new_window(state_dir)                  # nothing is offered any more
        n = len(dialogs.questions), len(dialogs.warnings)
        assert not fourth.offer_recovery() and (len(dialogs.questions), len(dialogs.warnings)) == n
        close(qapp, fourth)
    finally:
        close(qapp, first)


def test_two_windows_on_one_state_folder_keep_their_own_autosaves_and_a_crash_is_offered(qapp, qtbot, tmp_path,
                                                                                        dialogs):
    """A clean exit deletes only its own autosave; the window that did not close cleanly is the one
    offered; the autosave of a session still running in another process is not offered."""
    import json
    import subprocess
    import sys

    write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    one, made_one = crashed_session(tmp_path, state_dir, qtbot)
    two = new_window(state_dir)
    others = None
    try:
        two.load_source(tmp_path / "src.obj")
        two.load_target(tmp_path / "tgt.obj")
        for k in range(5):
            two.state.add_marker(100 + k, 200 + k, f"two-{k}")
        qtbot.waitUntil(lambda: two.autosave.path.exists(), timeout=5000)
        two._autosave_timer.stop()
        one.state.add_marker(70, 80, "later")           # one autosaves again: two's file is untouched
        one.autosave.write(one.state)
        names = lambda p: [m["name"] for m in json.loads(p.read_text())["markers"]]
        assert names(one.autosave.path) == [n for _, _, n in made_one] + ["later"]
        assert names(two.autosave.path) == [f"two-{k}" for k in range(5)]
        close(qapp, one)                                 # one exits cleanly: only its own file goes
        assert not one.autosave.path.exists()
        assert names(two.autosave.path) == [f"two-{k}" for k in range(5)]
        # two "crashes"; a session still running in another process has autosaved too
        others = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        running = json.loads(two.autosave.path.read_text())
        running.update(pid=others.pid, started=None, time=running["time"] + 10,
                       markers=[{"id": 1, "source": 1, "target": 1, "name": "running"}])
        (state_dir / "session-autosave-running.json").write_text(json.dumps(running))
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        three = new_window(state_dir)
        three.user_session = False
        assert three.offer_recovery(), (dialogs.warnings, three.errors)
        assert [m.name for m in three.state.markers] == [f"two-{k}" for k in range(5)]
        assert not two.autosave.path.exists()            # restored: it is three's autosave now
        assert (state_dir / "session-autosave-running.json").exists()
        close(qapp, three)
        others.kill()
        others.wait()
        four = new_window(state_dir)                      # the other process is gone: its work is offered
        assert [m.name for m in four.autosave.read()["markers"]] == ["running"]
        close(qapp, four)
    finally:
        if others is not None and others.poll() is None:
            others.kill()
            others.wait()
        close(qapp, two)


def test_recovery_reads_the_poses_only_once_the_user_restores_them(qapp, qtbot, tmp_path, dialogs, monkeypatch):
    """The question is asked without reading the autosaved session's poses (a studio's 60 frames
    of a big mesh): they are read on Yes, and restored exactly."""
    import numpy as np

    from dtviewer.core import meshio

    scene = write_meshes(tmp_path)
    np.savez(tmp_path / "poses.npz", vertices=scene.poses.vertices[:4])
    state_dir = tmp_path / "state"
    first = new_window(state_dir)
    first.load_source(tmp_path / "src.obj")
    first.load_target(tmp_path / "tgt.obj")
    first.load_poses([tmp_path / "poses.npz"])
    first.state.add_marker(10, 20, "a")
    qtbot.waitUntil(lambda: first.autosave.path.exists(), timeout=5000)
    first._autosave_timer.stop()
    reads, asked = [], []
    real = meshio.load_poses
    monkeypatch.setattr(meshio, "load_poses", lambda *a, **k: reads.append(a[0]) or real(*a, **k))

    def question(parent, title, text, *a, **k):
        asked.append(len(reads))
        return QtWidgets.QMessageBox.StandardButton.Yes

    monkeypatch.setattr(QtWidgets.QMessageBox, "question", staticmethod(question))
    second = new_window(state_dir)
    try:
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        assert asked == [0] and reads == [[str(tmp_path / "poses.npz")]]
        st = second.state
        np.testing.assert_array_equal(st.poses.vertices, scene.poses.vertices[:4])
        assert st.pose_specs == [str(tmp_path / "poses.npz")] and [m.name for m in st.markers] == ["a"]
    finally:
        close(qapp, first, second)
