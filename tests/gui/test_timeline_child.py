"""The timeline's factorization in a child process (big meshes, ``$DTVIEWER_PROCESS_ABOVE``): the
session is built around the factor the child ships back, every frame is the in-process transfer's
pose, and a cancel during the child's factorization ends the child at once."""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtWidgets

from hosts import open_solved_demo

pytestmark = pytest.mark.gui


def test_the_session_is_built_through_the_child_and_shows_the_in_process_pose(window, qtbot, demo, monkeypatch):
    from dtviewer.core.factor_process import ShippedFactor
    from dtviewer.core.linalg import Factor
    from dtviewer.core.meshio import bbox_diagonal
    from dtviewer.core.transfer import Transfer

    scene, corr = demo
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")      # every pair of meshes is big
    open_solved_demo(window, demo)
    pb = window.playback
    qtbot.waitUntil(lambda: pb.session is not None, timeout=60000)
    assert isinstance(pb.session.factor, ShippedFactor)     # made in the child, shipped back
    assert np.isfinite(pb.session.factor.child_seconds)
    inproc = Transfer(scene.target, corr.pairs, source=scene.source)
    assert isinstance(inproc._factor, Factor)
    tol = 1e-12 * bbox_diagonal(scene.target.vertices)
    for k in (0, 5, len(scene.poses) - 1):
        window.timeline.slider.setValue(k)
        qtbot.waitUntil(lambda: pb.shown == k, timeout=20000)
        shown = np.asarray(window.right.poly.points)
        np.testing.assert_allclose(shown, inproc.pose(scene.poses.vertices[k]), rtol=0, atol=tol)
    # the other solve paths of the session's transfer: a batch (the multi-column solve, the
    # in-process factor's exactly) and the single-pose solve of the reduced system
    T = pb.session.transfer
    P = scene.poses.vertices
    np.testing.assert_array_equal(T.poses(P), inproc.poses(P))
    np.testing.assert_array_equal(T.poses(P, precision="float32"), inproc.poses(P, precision="float32"))
    S = inproc.gradients(P[3])
    np.testing.assert_allclose(T.solve(S), inproc.solve(S), rtol=0, atol=tol)
    assert not factor_children()


def test_without_the_fast_extra_the_session_factorizes_in_process(window, qtbot, demo, monkeypatch,
                                                                  reference_frames):
    from dtviewer.core import factor_process
    from dtviewer.core.linalg import Factor

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    monkeypatch.setattr(factor_process, "multi_solve_available", lambda: False)
    window.state.clear()
    open_solved_demo(window, demo)
    pb = window.playback
    qtbot.waitUntil(lambda: pb.session is not None, timeout=60000)
    assert type(pb.session.factor) is Factor
    window.timeline.slider.setValue(4)
    qtbot.waitUntil(lambda: pb.shown == 4, timeout=20000)
    np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[4], rtol=0, atol=1e-9)


def test_a_cancel_during_the_childs_factorization_leaves_no_child(window, qtbot, demo, monkeypatch, tmp_path):
    """The child is in a call that keeps its interpreter locked for minutes (as CHOLMOD does):
    new inputs (the latest-wins policy) and closing the timeline's job each end it at once, and
    its private folder is removed."""
    from dtviewer.core import factor_process
    from slow_work import locked_factor_child

    started = tmp_path / "started"
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    monkeypatch.setenv("DTVIEWER_TEST_FACTOR_STARTED", str(started))
    monkeypatch.setattr(factor_process, "CHILD", locked_factor_child)
    window.state.clear()
    open_solved_demo(window, demo)
    pb = window.playback
    pids = []
    pb.worker.progress.connect(lambda item: item[0] == "build" and "pid" in item[1].data
                               and pids.append(item[1].data["pid"]))
    qtbot.waitUntil(lambda: _written(started), timeout=60000)
    folder = Path(started.read_text())
    assert folder.is_dir() and pids and os.path.exists(f"/proc/{pids[-1]}")
    first = pids[-1]
    started.unlink()
    # new inputs: the session being built is superseded, its child killed
    window.state.set_transfer_settings(unmatched_weight=0.25)
    qtbot.waitUntil(lambda: _written(started), timeout=60000)   # the new session's child
    assert not os.path.exists(f"/proc/{first}") or _zombie(first)
    assert not folder.exists()
    assert pb.session is None
    second, folder = pids[-1], Path(started.read_text())
    assert second != first
    # no inputs: the timeline's job is dropped, its child killed
    window.state.clear()
    qtbot.waitUntil(lambda: not factor_children(), timeout=5000)
    assert not os.path.exists(f"/proc/{second}")
    qtbot.waitUntil(lambda: not folder.exists(), timeout=5000)
    assert pb.session is None and not pb.worker.busy


def _written(path: Path) -> bool:
    return path.exists() and path.read_text() != ""


def factor_children():
    """The factorization's child processes running (the neutral check's may run beside them)."""
    return [p for p in multiprocessing.active_children() if p.name == "dtviewer-factor"]


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] == "Z"
    except OSError:
        return True


def test_the_export_reuses_a_shipped_factor_only_where_it_solves_as_the_command_line():
    """A factor made in the child solves one pose with its own substitution (CHOLMOD's solve to
    rounding, not in every bit) and a batch of at least MULTI_MIN poses with the in-process
    multi-column solve exactly: the export dialog reuses it only for a sequence whose every batch
    takes that path, so its files stay the command line's bytes."""
    from dtviewer.app.export_dialog import _solves_as_in_process
    from dtviewer.core.factor_process import factorize_in_child
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from meshes import bend_twist, cylinder

    V, F = cylinder(16, 12)
    poses = np.stack([bend_twist(V, bend=0.1 * k, twist=-0.05 * k) for k in range(9)])
    inproc = Transfer((V, F), None, source=(V, F))
    shipped = Transfer((V, F), None, source=(V, F), factorize=factorize_in_child)
    assert _solves_as_in_process(inproc, 1) and _solves_as_in_process(inproc, 9)
    assert not _solves_as_in_process(shipped, 9)             # too little work: single-column solves
    for T in (inproc, shipped):
        T.MULTI_SEQUENCE_WORK = 1
        T.BATCH = 4
    assert _solves_as_in_process(shipped, 8)                 # batches of 4 and 4
    assert not _solves_as_in_process(shipped, 9)             # 4, 4 and a last batch of 1
    assert not _solves_as_in_process(shipped, 3)
    np.testing.assert_array_equal(run(shipped.sequence(poses[:8])), run(inproc.sequence(poses[:8])))
    last = run(shipped.sequence(poses))[8] - run(inproc.sequence(poses))[8]
    assert np.abs(last).max() < 1e-12 * np.ptp(V, axis=0).max()
