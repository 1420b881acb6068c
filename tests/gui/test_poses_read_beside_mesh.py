"""File > Load poses reads its files on a worker (the window live meanwhile, for seconds on a long
big sequence), and a mesh loaded meanwhile is read on a worker too.  The two reads shared one
worker, the later superseding the earlier without a word: a target dropped while the poses were
read left the poses not loaded and nothing said (the status line told the target loaded), and poses
asked for while a mesh was read left that mesh not loaded, silently."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtCore

from hosts import demo_from_files
from test_poses_hashed_on_worker import _write_poses

pytestmark = pytest.mark.gui


def _meanwhile(monkeypatch, module, name, then):
    """``module.name`` (a read run on a worker) held until the GUI thread has run ``then()``."""
    real = getattr(module, name)
    started, done = threading.Event(), threading.Event()

    def held(*args):
        if not started.is_set():          # the first read only: the one asked for meanwhile is not held
            started.set()
            assert done.wait(60)
        return real(*args)

    monkeypatch.setattr(module, name, held)

    def tick():
        if started.is_set() and not done.is_set():
            timer.stop()
            try:
                then()
            finally:
                done.set()

    timer = QtCore.QTimer()
    timer.timeout.connect(tick)
    timer.start(5)
    return timer


def test_a_target_loaded_while_the_poses_are_read_does_not_drop_them_unsaid(window, demo, tmp_path, monkeypatch,
                                                                              dialogs):
    from dtviewer.app import session
    from dtviewer.core.meshio import load_mesh, write_obj

    scene = demo[0]
    st = demo_from_files(window, demo, tmp_path)
    paths = _write_poses(scene, tmp_path / "poses")
    write_obj(tmp_path / "tgt2.obj", scene.target.vertices + 0.5, scene.target.faces)
    timer = _meanwhile(monkeypatch, session, "read_source_poses", lambda: window.load_target(tmp_path / "tgt2.obj"))
    window.load_poses(paths)
    timer.stop()
    np.testing.assert_array_equal(st.target.vertices, load_mesh(tmp_path / "tgt2.obj").vertices)   # the target loaded
    # the poses were read for the previous target: not loaded, and said so
    assert st.poses is None
    assert window.statusBar().currentMessage() == ("the poses were not loaded: the source or the target was "
                                                   "replaced while they were read; load them again")


def test_poses_loaded_while_a_mesh_is_read_do_not_drop_the_mesh(window, demo, tmp_path, monkeypatch, dialogs):
    from dtviewer.app import session
    from dtviewer.core.meshio import load_mesh, write_obj

    scene = demo[0]
    st = demo_from_files(window, demo, tmp_path)
    paths = _write_poses(scene, tmp_path / "poses")
    write_obj(tmp_path / "tgt2.obj", scene.target.vertices + 0.5, scene.target.faces)
    timer = _meanwhile(monkeypatch, session, "read_reference", lambda: window.load_poses(paths))
    window.load_target(tmp_path / "tgt2.obj")
    timer.stop()
    assert st.poses is not None and len(st.poses) == 3                               # the poses loaded
    np.testing.assert_array_equal(st.poses.vertices[2], load_mesh(paths[2]).vertices)
    np.testing.assert_array_equal(st.target.vertices, load_mesh(tmp_path / "tgt2.obj").vertices)   # and the target
    assert st.target.path is not None and Path(st.target.path).name == "tgt2.obj"


def test_a_source_loaded_while_the_target_is_read_drops_neither(window, demo, tmp_path, monkeypatch, dialogs):
    """The source and the target read at once (the window live while a big target is read): both are
    loaded; the later read left the earlier mesh not loaded, without a word."""
    from dtviewer.app import session
    from dtviewer.core.meshio import load_mesh, write_obj

    scene = demo[0]
    st = demo_from_files(window, demo, tmp_path)
    write_obj(tmp_path / "src2.obj", scene.source.vertices - 0.25, scene.source.faces)
    write_obj(tmp_path / "tgt2.obj", scene.target.vertices + 0.5, scene.target.faces)
    timer = _meanwhile(monkeypatch, session, "read_reference", lambda: window.load_source(tmp_path / "src2.obj"))
    window.load_target(tmp_path / "tgt2.obj")
    timer.stop()
    np.testing.assert_array_equal(st.source.vertices, load_mesh(tmp_path / "src2.obj").vertices)
    np.testing.assert_array_equal(st.target.vertices, load_mesh(tmp_path / "tgt2.obj").vertices)
    assert Path(st.source.path).name == "src2.obj" and Path(st.target.path).name == "tgt2.obj"
