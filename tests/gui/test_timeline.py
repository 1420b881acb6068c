"""Timeline: frame k in the target view is the core's transfer of pose k; stale requests dropped;
one factorization for every frame; keys, playback, ghost; the Qt-free session and solver loop."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt

from hosts import open_solved_demo

pytestmark = pytest.mark.gui


def wait_shown(qtbot, window, index, timeout=20000):
    qtbot.waitUntil(lambda: window.playback.shown == index, timeout=timeout)


def test_slider_frame_k_is_the_cores_transferred_pose(window, qtbot, demo, reference_frames):
    open_solved_demo(window, demo)
    pb = window.playback
    assert window.right.poly.points.dtype == np.float64          # the view keeps float64: exact compare
    for k in (0, 7, 19, len(reference_frames) - 1):
        window.timeline.slider.setValue(k)
        wait_shown(qtbot, window, k)
        assert window.state.view.pose_index == k
        np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[k], rtol=0,
                                   atol=1e-9)
        np.testing.assert_array_equal(np.asarray(window.left.poly.points), demo[0].poses.vertices[k])
        assert window.timeline.frame_label.text() == f"frame {k + 1} of {len(reference_frames)}: " \
                                                     f"{demo[0].poses.names[k]}"
    # the background pass caches every frame, then a cached frame shows synchronously
    qtbot.waitUntil(lambda: pb.session is not None and len(pb.session.cache) == len(reference_frames),
                    timeout=30000)
    # the bar follows through queued progress signals: it may lag the cache by an event-loop pass
    qtbot.waitUntil(lambda: window.timeline.cache_bar.value() == len(reference_frames), timeout=5000)
    assert pb.show(3) is True and pb.shown == 3
    np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[3], atol=1e-9)


def test_in_place_update_keeps_the_actor(window, qtbot, demo):
    open_solved_demo(window, demo)
    window.set_pose(1)
    wait_shown(qtbot, window, 1)
    actor, poly = window.right.actor, window.right.poly
    for k in (2, 9, 4):
        window.set_pose(k)
        wait_shown(qtbot, window, k)
    assert window.right.actor is actor and window.right.poly is poly


def test_stale_requests_are_dropped_only_the_last_is_drawn(window, qtbot, demo, reference_frames):
    open_solved_demo(window, demo, precompute=False)      # nothing cached: every request must be solved
    pb = window.playback
    try:
        qtbot.waitUntil(lambda: pb.session is not None, timeout=20000)
        assert pb.session.cache == {}
        pb.drawn.clear()
        frames = list(range(2, 22))
        for k in frames:                                   # 20 requests in one event-loop pass
            window.timeline.slider.setValue(k)
        wait_shown(qtbot, window, frames[-1])
        qtbot.wait(200)                                    # any late result would arrive now
        assert pb.drawn == [frames[-1]], (pb.drawn, pb.session.solves, pb.loop.dropped)
        # (whether superseded requests were still solved depends on timing; the worker-side drop
        # is tested deterministically in test_solver_loop_latest_request_wins)
        np.testing.assert_allclose(np.asarray(window.right.poly.points), reference_frames[frames[-1]],
                                   atol=1e-9)
    finally:
        pb.precompute = True


def test_frames_never_refactorize(window, qtbot, demo):
    open_solved_demo(window, demo)
    pb = window.playback
    qtbot.waitUntil(lambda: pb.session is not None, timeout=20000)
    session, factor, builds = pb.session, pb.session.factor, pb.builds
    for k in (5, 6, 30, 0, 12):
        window.set_pose(k)
        wait_shown(qtbot, window, k)
    assert pb.session is session and session.factor is factor and pb.builds == builds
    assert session.transfer._factor is factor


def test_keys_step_and_jump(window, qtbot, demo):
    open_solved_demo(window, demo)
    n = len(demo[0].poses)
    window.activateWindow()
    window.set_pose(4)
    for key, expect in ((Qt.Key.Key_Right, 5), (Qt.Key.Key_Left, 4), (Qt.Key.Key_End, n - 1),
                        (Qt.Key.Key_Right, 0), (Qt.Key.Key_Home, 0)):
        window.act[{Qt.Key.Key_Right: "frame_forward", Qt.Key.Key_Left: "frame_back",
                    Qt.Key.Key_End: "last_frame", Qt.Key.Key_Home: "first_frame"}[key]].trigger()
        assert window.state.view.pose_index == expect, key
    assert window.act["frame_forward"].shortcut().toString() == "Right"
    assert window.act["last_frame"].shortcut().toString() == "End"
    window.act["prev_pose"].trigger()                      # PgUp from the first pose: the reference
    assert window.state.view.pose_index == -1
    np.testing.assert_array_equal(np.asarray(window.right.poly.points), demo[0].target.vertices)


def test_play_advances_and_loops(window, qtbot, demo):
    open_solved_demo(window, demo)
    tl = window.timeline
    n = len(demo[0].poses)
    window.set_pose(n - 3)
    seen = []
    window.playback.frameDrawn.connect(seen.append)
    tl.fps.setValue(60)
    tl.loop_box.setChecked(True)
    try:
        window.act["play"].trigger()
        assert tl.playing
        qtbot.waitUntil(lambda: 1 in seen, timeout=20000)
    finally:
        window.act["play"].trigger()
        window.playback.frameDrawn.disconnect(seen.append)
    assert not tl.playing
    start = seen.index(n - 2)
    assert seen[start:start + 4] == [n - 2, n - 1, 0, 1]        # every frame in order, wrapping
    tl.loop_box.setChecked(False)
    window.set_pose(n - 2)
    tl.play()
    qtbot.waitUntil(lambda: not tl.playing, timeout=5000)       # stops at the last frame
    assert window.state.view.pose_index == n - 1
    tl.loop_box.setChecked(True)


def test_ghost_shows_the_target_reference(window, qtbot, demo, tmp_path):
    open_solved_demo(window, demo)
    window.set_pose(6)
    wait_shown(qtbot, window, 6)
    window.timeline.ghost_box.setChecked(True)
    try:
        ghost = window.right.plotter.actors["ghost"]
        pts = ghost.GetMapper().GetInput().GetPoints()
        from vtkmodules.util.numpy_support import vtk_to_numpy

        np.testing.assert_array_equal(vtk_to_numpy(pts.GetData()), demo[0].target.vertices)
        assert ghost.GetProperty().GetOpacity() < 0.5 and not ghost.GetPickable()
        out = window.save_screenshot(tmp_path / "timeline.png")
        from PySide6 import QtGui

        shot = QtGui.QImage(str(out))
        assert (shot.width(), shot.height()) == (window.width(), window.height())
    finally:
        window.timeline.ghost_box.setChecked(False)
    assert "ghost" not in window.right.plotter.actors


def test_no_correspondence_leaves_the_target_at_rest(window, qtbot, demo):
    window.open_demo("creature")
    window.set_pose(5)
    assert not window.playback.active
    np.testing.assert_array_equal(np.asarray(window.right.poly.points), demo[0].target.vertices)
    assert "solve the correspondence" in window.timeline.info.text()


# ---------------------------------------------------------------------------
# the Qt-free model


def test_session_precompute_and_cache(demo, reference_frames):
    from dtviewer.app.playback import TransferSession
    from dtviewer.core.progress import run

    scene, corr = demo
    s = TransferSession(scene.source, scene.target, corr.pairs, scene.poses.vertices)
    s.compute(3)
    seen = []
    solved = run(s.precompute_iter(), seen.append)
    assert solved == len(reference_frames) - 1 and s.solves == len(reference_frames)
    assert [p.done for p in seen] == list(range(2, len(reference_frames) + 1))
    assert 3 not in [p.data["index"] for p in seen]
    np.testing.assert_allclose(np.stack([s.cache[i] for i in range(len(reference_frames))]),
                               reference_frames, atol=1e-9)
    gen = s.precompute_iter()                       # nothing left to do
    with pytest.raises(StopIteration):
        next(gen)
    # every solved frame carries its smooth-shading normals (target and source pose), float32
    from dtviewer.core.meshio import vertex_normals

    for i in (0, 3, len(reference_frames) - 1):
        nt, ns = s.frame_normals(i)
        assert nt.dtype == ns.dtype == np.float32
        np.testing.assert_array_equal(nt, vertex_normals(s.cache[i], scene.target.faces).astype(np.float32))
        np.testing.assert_array_equal(ns, vertex_normals(scene.poses.vertices[i], scene.source.faces)
                                      .astype(np.float32))
    off = TransferSession(scene.source, scene.target, corr.pairs, scene.poses.vertices)
    off.want_normals = False
    off.compute(2)
    assert off.frame_normals(2) is None


def test_smooth_shading_normals_follow_every_frame_and_can_be_turned_off(window, qtbot, demo, reference_frames):
    from dtviewer.core.meshio import vertex_normals

    scene = demo[0]
    open_solved_demo(window, demo)
    assert window.state.view.smooth_shading and window.act["smooth"].isChecked()

    def shown_normals(view):
        return np.asarray(view.poly.point_data["Normals"], np.float64)

    for k in (4, 11):                       # solved on demand, then from the cache
        window.set_pose(k)
        wait_shown(qtbot, window, k)
        assert window.right.smooth_shading() and window.left.smooth_shading()
        np.testing.assert_allclose(shown_normals(window.right), vertex_normals(reference_frames[k], scene.target.faces),
                                   rtol=0, atol=1e-6)
        np.testing.assert_allclose(shown_normals(window.left), vertex_normals(scene.poses.vertices[k],
                                                                              scene.source.faces), rtol=0, atol=1e-6)
    window.act["smooth"].trigger()                                        # faceted
    assert not window.state.view.smooth_shading
    for view in window.views.values():
        assert not view.smooth_shading() and "Normals" not in view.poly.point_data
    window.set_pose(6)
    wait_shown(qtbot, window, 6)
    assert "Normals" not in window.right.poly.point_data
    window.act["smooth"].trigger()                                        # smooth again, at once
    np.testing.assert_allclose(shown_normals(window.right), vertex_normals(reference_frames[6], scene.target.faces),
                               rtol=0, atol=1e-6)


def test_solver_loop_latest_request_wins(demo):
    from dtviewer.app.playback import SolverLoop, TransferSession

    scene, corr = demo
    gate = threading.Event()
    got = []
    done = threading.Event()

    def build():
        gate.wait(10)                                  # requests pile up while "factorizing"
        return TransferSession(scene.source, scene.target, corr.pairs, scene.poses.vertices)

    loop = SolverLoop(build, on_frame=lambda r, i, X: (got.append((r, i)), done.set()))
    loop.start()
    ids = [loop.request(k) for k in range(10)]
    gate.set()
    assert done.wait(20)
    loop.close()
    assert got == [(ids[-1], 9)] and loop.session.solves == 1 and loop.dropped == 9


def test_cache_bar_counts_frames_solved_on_request(window, qtbot, demo, reference_frames):
    open_solved_demo(window, demo, precompute=False)
    pb, n = window.playback, len(reference_frames)
    try:
        qtbot.waitUntil(lambda: pb.session is not None, timeout=20000)
        for k in range(n):                        # every frame solved on request: no progress events
            window.set_pose(k)
            wait_shown(qtbot, window, k)
        assert len(pb.session.cache) == n
        pb.precompute = True
        pb.loop.precompute(True)                  # nothing left to solve: the pass ends at once
        qtbot.waitUntil(lambda: window.timeline.cache_bar.value() == n, timeout=5000)
        assert window.timeline.cache_bar.maximum() == n
    finally:
        pb.precompute = True


def test_cache_bar_says_what_is_cached_before_and_after_a_solve(window, qtbot, demo, reference_frames):
    """Before a solve the bar counts the poses it will cache (it said "cached 0/1"), then fills up;
    without poses it says there are no frames."""
    n = len(reference_frames)
    window.open_demo("creature")
    bar = window.timeline.cache_bar
    assert (bar.text(), bar.maximum()) == (f"cached 0/{n}", n)
    window.state.set_correspondence(demo[1])
    qtbot.waitUntil(lambda: bar.value() == n, timeout=30000)
    assert bar.text() == f"cached {n}/{n}"
    window.state.set_poses(None)
    QtWidgets.QApplication.processEvents()
    assert bar.text() == "no frames" and bar.value() == 0
