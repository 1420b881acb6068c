"""Scrubbing a big target: an uncached frame is previewed at once on the interaction proxy (the
proxy-level transfer, dtviewer.core.proxy_transfer) and the full frame replaces it when solved;
export, the cache and picking only ever see full frames; new inputs build a new proxy transfer.

The creature demo's camel (8,196 triangles) stands in for a million-triangle target: the view's
proxy threshold is lowered to 4,000 triangles and the proxy's size to about 1,500."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtCore import Qt

pytestmark = pytest.mark.gui


@pytest.fixture
def big(window, qtbot, demo, monkeypatch):
    """The demo, solved, in a window whose target view treats the camel as big (a proxy), nothing
    precomputed (every frame must be solved on request)."""
    from dtviewer.app import proxy

    monkeypatch.setattr(proxy, "PROXY_TRIANGLES", 1500)
    monkeypatch.setattr(proxy, "IDLE_MS", 120)
    window.right.proxy_above = 4000
    window.left.proxy_above = 2000            # the source (the horse, 4,544 triangles) too
    window.open_demo("creature")
    pb = window.playback
    pb.precompute = False
    window.state.set_correspondence(demo[1])
    qtbot.waitUntil(lambda: pb.session is not None and window.right.proxy is not None
                    and window.left.proxy is not None, timeout=30000)
    qtbot.waitUntil(pb.preview_ready, timeout=30000)
    qtbot.waitUntil(lambda: window.right.idle and window.left.idle, timeout=10000)
    assert pb.session.cache == {}
    yield window
    window.right.proxy_above = window.left.proxy_above = None
    pb.precompute = True
    window.pins.clear()
    window.open_demo("creature")          # the next user of the window gets a view without a proxy


def slider_point(slider, value) -> QtCore.QPoint:
    """The widget pixel of ``slider``'s handle centre at ``value``."""
    opt = QtWidgets.QStyleOptionSlider()
    slider.initStyleOption(opt)
    style = slider.style()
    handle = style.subControlRect(QtWidgets.QStyle.ComplexControl.CC_Slider, opt,
                                  QtWidgets.QStyle.SubControl.SC_SliderHandle, slider)
    groove = style.subControlRect(QtWidgets.QStyle.ComplexControl.CC_Slider, opt,
                                  QtWidgets.QStyle.SubControl.SC_SliderGroove, slider)
    span = groove.width() - handle.width()
    x = groove.x() + handle.width() // 2 + QtWidgets.QStyle.sliderPositionFromValue(
        slider.minimum(), slider.maximum(), value, span)
    return QtCore.QPoint(x, handle.center().y())


def drag_to(qtbot, slider, values):
    """Press the handle, move it through ``values`` (an event-loop pass after each), keep it held."""
    qtbot.mousePress(slider, Qt.MouseButton.LeftButton, pos=slider_point(slider, slider.value()))
    for v in values:
        qtbot.mouseMove(slider, slider_point(slider, v))
        QtWidgets.QApplication.processEvents()
    return slider_point(slider, values[-1])


def proxy_points(view) -> np.ndarray:
    return np.asarray(view._proxy_poly.points, np.float64).copy()


def check_preview(window, demo, reference_frames, before):
    """Pose 9 is previewed on the proxy (its full frame not solved yet)."""
    from dtviewer.core.proxy_transfer import ProxyTransfer
    from dtviewer.core.transfer import Transfer

    scene, corr = demo
    pb, view, slider = window.playback, window.right, window.timeline.slider
    assert slider.isSliderDown() and slider.value() == 9
    assert pb.previewed[-1] == 9 and pb.preview == 9 and view.previewing and view.proxy_shown
    assert not view.actor.GetVisibility() and view._proxy_actor.GetVisibility()
    # what is drawn is the core's proxy transfer of pose 9, built independently of the viewer ...
    core = ProxyTransfer(Transfer(scene.target, corr.pairs, source=scene.source), view.proxy.faces,
                         view.proxy.vertex_map)
    P = proxy_points(view)
    diag = float(np.linalg.norm(np.ptp(scene.target.vertices, axis=0)))
    np.testing.assert_allclose(P, core.pose(scene.poses.vertices[9]), rtol=0, atol=1e-9 * diag)
    # ... an approximation of the full frame (within 3 % of the diagonal), not the reference
    err = np.linalg.norm(P - reference_frames[9][view.proxy.vertex_map], axis=1)
    assert err.max() <= 0.03 * diag < np.linalg.norm(P - scene.target.vertices[view.proxy.vertex_map], axis=1).max()
    # the full mesh was not given the approximation (it keeps the reference), and the label says preview
    assert np.array_equal(np.asarray(view.points), before)
    assert window.timeline.frame_label.text().endswith("(preview)")
    assert "approximation" in window.timeline.frame_label.toolTip()


def test_scrubbing_draws_the_proxy_frame_first_and_the_full_frame_replaces_it(big, qtbot, demo, reference_frames,
                                                                              monkeypatch):
    from dtviewer.app import timeline

    monkeypatch.setattr(timeline, "SCRUB_SETTLE_MS", 60_000)      # the slider never rests in this test
    window = big
    pb, view, slider = window.playback, window.right, window.timeline.slider
    before = np.asarray(view.points).copy()                  # the reference (pose -1)
    # the worker held back while the drag is looked at (the demo's frames solve in milliseconds)
    gate = pb.session._lock
    gate.acquire()
    try:
        end = drag_to(qtbot, slider, [3, 6, 9])
        check_preview(window, demo, reference_frames, before)
        # held and moving: no full frame is asked for (it would queue the frame the drag stops on
        # behind one it passed); the release asks for the one it rests on
        assert pb.loop._pending is None and pb.session.solves == 0
    finally:
        gate.release()
    qtbot.mouseRelease(slider, Qt.MouseButton.LeftButton, pos=end)
    qtbot.waitUntil(lambda: pb.shown == 9, timeout=20000)     # asked for by the release (nothing else would)
    assert pb.preview is None and not view.previewing
    np.testing.assert_allclose(np.asarray(view.points), reference_frames[9], rtol=0, atol=1e-9)
    qtbot.waitUntil(lambda: view.idle, timeout=5000)
    assert view.actor.GetVisibility() and not view._proxy_actor.GetVisibility()
    np.testing.assert_allclose(np.asarray(view.poly.points), reference_frames[9], rtol=0, atol=1e-9)
    assert not window.timeline.frame_label.text().endswith("(preview)")
    # the drawn proxy now shows the full frame's own vertices, not the approximation
    assert np.array_equal(proxy_points(view), np.asarray(view.points)[view.proxy.vertex_map])


def test_the_background_pass_waits_while_the_slider_is_held(big, qtbot):
    window = big
    pb, slider = window.playback, window.timeline.slider
    pb.precompute = True
    pb.loop.precompute(True)
    end = drag_to(qtbot, slider, [2])
    assert pb.scrubbing and pb.loop._precompute is False
    qtbot.mouseRelease(slider, Qt.MouseButton.LeftButton, pos=end)
    assert not pb.scrubbing and pb.loop._precompute is True
    qtbot.waitUntil(lambda: len(pb.session.cache) == window.timeline.n_frames, timeout=60000)


def test_a_preview_is_never_cached_picked_or_exported(big, qtbot, demo, reference_frames, tmp_path):
    window = big
    pb, view = window.playback, window.right
    # a preview, and the worker held back so that its full frame cannot come yet
    gate = pb.session._lock
    gate.acquire()
    try:
        window.timeline.slider.setValue(12)
        assert pb.preview == 12 and view.previewing
        # idle for longer than the idle delay (120 ms here): the preview stays, the full mesh (still
        # the reference's points) is not put back on screen as if it were frame 12
        qtbot.wait(400)
        assert view.previewing and view.proxy_shown and not view.actor.GetVisibility()
        assert window.left.proxy_shown             # the source view waits with its proxy too
        # ... nor after a rotation of the view (its release starts no idle delay for a preview)
        start = QtCore.QPoint(view.widget.width() // 2, view.widget.height() // 2)
        qtbot.mousePress(view.widget, Qt.MouseButton.LeftButton, pos=start)
        for k in range(1, 4):
            qtbot.mouseMove(view.widget, start + QtCore.QPoint(12 * k, 3 * k))
            QtWidgets.QApplication.processEvents()
        qtbot.mouseRelease(view.widget, Qt.MouseButton.LeftButton, pos=start + QtCore.QPoint(36, 9))
        qtbot.wait(400)
        assert view.previewing and view.proxy_shown and not view.actor.GetVisibility()
        assert 12 not in pb.session.cache
        # a click on the target picks nothing while the approximation is drawn
        view.render_now()
        hits = []
        view.vertex_clicked.connect(hits.append)
        centre = QtCore.QPoint(view.widget.width() // 2, view.widget.height() // 2)
        assert view.pick_at(centre.x(), centre.y()) == -1
        qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, pos=centre)
        assert hits == []
    finally:
        gate.release()
    # a screenshot (what the export and the scripts draw through) waits for the full frame
    window.save_screenshot(tmp_path / "shot.png")
    assert pb.shown == 12 and pb.preview is None and not view.previewing and not view.proxy_shown
    qtbot.waitUntil(lambda: window.left.idle, timeout=5000)      # the source's full mesh follows
    np.testing.assert_allclose(np.asarray(view.poly.points), reference_frames[12], rtol=0, atol=1e-9)
    np.testing.assert_allclose(pb.session.cache[12], reference_frames[12], rtol=0, atol=1e-9)
    # picking works again, on the full frame
    v = int(np.argmax(view.visible_points(np.asarray(view.points))))
    assert view.pick_at(*view.from_world(view.points[v]).toTuple()) >= 0


def test_new_pins_build_a_new_proxy_transfer_that_holds_them(big, qtbot, demo):
    from dtviewer.app.state import Pin

    window, (scene, corr) = big, demo
    pb, view = window.playback, window.right
    old = pb.session.proxy_transfer
    pin = int(view.proxy.vertex_map[7])                      # a vertex the proxy has
    window.pins.replace([Pin(pin, "reference")])
    qtbot.waitUntil(lambda: pb.session is not None and pb.preview_ready(), timeout=30000)
    new = pb.session.proxy_transfer
    assert new is not old and new.full is pb.session.transfer
    assert new.full.constraints.tolist() == [pin]
    window.timeline.slider.setValue(20)
    assert pb.preview == 20
    # the preview holds the pin where it was pinned
    np.testing.assert_array_equal(proxy_points(view)[7], scene.target.vertices[pin])
    qtbot.waitUntil(lambda: pb.shown == 20, timeout=20000)
    np.testing.assert_array_equal(np.asarray(view.points)[pin], scene.target.vertices[pin])
    # an undo brings the unpinned session back with its own proxy transfer (no rebuild)
    window.state.undo()
    qtbot.waitUntil(lambda: pb.session is not None and pb.preview_ready(), timeout=30000)
    assert pb.session.proxy_transfer is old


def _cannot_solve(monkeypatch, session, frame: int, locked: bool = False) -> None:
    """``session.compute`` raises a ValueError for ``frame`` (from inside the session's lock, held
    back as a solve is (held_preview), when ``locked``); the other frames solve as before."""
    solve = session.compute

    def compute(index):
        if index == frame:
            with session._lock if locked else contextlib.nullcontext():
                raise ValueError(f"frame {frame} cannot be solved (a test's failure)")
        return solve(index)

    monkeypatch.setattr(session, "compute", compute)


def test_a_frame_that_cannot_be_solved_takes_its_preview_off(big, qtbot, dialogs, monkeypatch):
    window = big
    pb, view = window.playback, window.right
    session = pb.session
    _cannot_solve(monkeypatch, session, 5)
    window.timeline.slider.setValue(5)
    assert pb.preview == 5 and view.previewing
    qtbot.waitUntil(lambda: pb.preview is None, timeout=20000)
    assert any("frame 5 cannot be solved" in text for _, text in window.errors)     # reported
    assert not view.previewing and not window.timeline.frame_label.text().endswith("(preview)")
    qtbot.waitUntil(lambda: view.idle, timeout=5000)           # the full mesh (the last full frame) again
    assert view.actor.GetVisibility() and 5 not in session.cache


def held_preview(window, qtbot):
    """Click '>' (from the reference: pose 0) with the worker held back: pose 0 is previewed and its
    full frame cannot come until the returned lock is released."""
    pb = window.playback
    gate = pb.session._lock
    gate.acquire()
    qtbot.mouseClick(window.timeline.next_button, Qt.MouseButton.LeftButton)
    assert window.state.view.pose_index == 0 and pb.preview == 0 and window.right.previewing
    return gate


def test_the_status_bar_says_preview_until_the_full_frame_is_drawn(big, qtbot):
    window = big
    pb, bar = window.playback, window.statusBar()
    label = window.state.poses.label(0)
    gate = held_preview(window, qtbot)
    try:
        message = bar.currentMessage()
        assert message.startswith(label + " (preview") and "approximation" in message
        assert "transferred onto the target" not in message
        qtbot.wait(400)                            # said for as long as the preview is drawn
        assert bar.currentMessage() == message
    finally:
        gate.release()
    qtbot.waitUntil(lambda: pb.shown == 0, timeout=20000)
    assert pb.preview is None and bar.currentMessage() == label + " (transferred onto the target)"


def glyph_points(view) -> np.ndarray:
    """The marker glyphs' points, in the order of their vertices (view._glyph_sets)."""
    return np.concatenate([np.asarray(g.points, np.float64) for g, _ in view._glyph_sets])


def test_glyphs_and_pins_are_hidden_during_a_preview_and_back_on_the_full_frame(big, qtbot, demo):
    from dtviewer.app.state import Pin

    window, (scene, corr) = big, demo
    pb, view = window.playback, window.right
    pin = int(np.setdiff1d(np.arange(scene.target.n_vertices), view.proxy.vertex_map)[0])  # not on the proxy
    window.pins.replace([Pin(pin, "reference")])
    qtbot.waitUntil(lambda: pb.session is not None and pb.preview_ready(), timeout=30000)
    window.scene.refresh_markers_now()
    view.render_now()
    actors = view.plotter.actors
    names = ["markers", "pins"] + [n for n in ("selected-markers",) if n in actors]
    assert all(actors[n].GetVisibility() for n in names) and len(window.state.markers) > 0
    assert view.canvas.overlay.labels_on
    ids = np.concatenate([i for _, i in view._glyph_sets])
    gate = held_preview(window, qtbot)
    try:
        view.render_now()
        # the glyphs and the pin (at the reference's points) are not drawn over the approximation
        assert not any(actors[n].GetVisibility() for n in names)
        assert not view.canvas.overlay.labels_on and view.canvas.overlay.marks == []
        np.testing.assert_array_equal(glyph_points(view), scene.target.vertices[ids])
        qtbot.wait(400)
        view.render_now()
        assert not any(actors[n].GetVisibility() for n in names)
    finally:
        gate.release()
    qtbot.waitUntil(lambda: pb.shown == 0, timeout=20000)
    qtbot.waitUntil(lambda: view.idle, timeout=5000)
    view.render_now()
    # back with the full frame, at its points
    assert all(actors[n].GetVisibility() for n in names) and view.canvas.overlay.labels_on
    full = pb.session.cache[0]
    assert np.array_equal(np.asarray(view.points), full)
    assert np.abs(full[ids] - scene.target.vertices[ids]).max() > 1e-3     # the glyphs had to move
    np.testing.assert_array_equal(glyph_points(view), full[ids])
    np.testing.assert_array_equal(np.asarray(window.scene._pins_poly.points), full[[pin]])
    np.testing.assert_array_equal(full[pin], scene.target.vertices[pin])    # pinned where it was


def test_a_screenshot_after_a_frame_that_cannot_be_solved_returns_at_once(big, qtbot, dialogs, monkeypatch,
                                                                         tmp_path):
    import time

    window = big
    pb, view = window.playback, window.right
    session = pb.session
    _cannot_solve(monkeypatch, session, 0, locked=True)
    # flush's timeout made two minutes: a screenshot that waited for it (not for the failure) would
    # take that long, one that returns on the failure takes about a second (a hang guard with a
    # margin of 4x against any load, not a speed measurement)
    monkeypatch.setattr(type(pb).flush, "__defaults__", (120_000,))
    gate = held_preview(window, qtbot)
    gate.release()                     # the failure comes while the screenshot waits
    start = time.monotonic()
    window.save_screenshot(tmp_path / "shot.png")
    took = time.monotonic() - start
    assert took < 30.0, took           # returned on the failure, not on the timeout
    assert (tmp_path / "shot.png").is_file()
    assert any("frame 0 cannot be solved" in text for _, text in window.errors)     # reported
    assert pb.unsolved == 0 and pb.shown != 0 and pb.preview is None and not view.previewing
    assert pb.flush() is False         # asked again: the failed frame is not waited for either
    # asking for the frame again asks the worker again (it fails again here, and is reported again)
    n = len(window.errors)
    window.timeline.slider.setValue(-1)
    qtbot.mouseClick(window.timeline.next_button, Qt.MouseButton.LeftButton)
    assert pb.unsolved is None
    qtbot.waitUntil(lambda: len(window.errors) > n, timeout=20000)
    assert pb.unsolved == 0
