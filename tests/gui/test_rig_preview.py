"""Rig mode on a big target: an uncached frame's first picture is the rig's result at the interaction
proxy's vertices (its weights solved exactly, applied to the proxy's rows of the rig), drawn on the
proxy and labelled as a preview until the full frame replaces it; while the slider is held only
previews are made; never cached, exported or picked from; not made with previews off or in the
free display.

The creature demo's camel (8,196 triangles) stands in for a million-triangle target, as in
test_timeline_preview.py: the view's proxy threshold is lowered and the proxy made small."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt

from test_timeline_preview import drag_to, proxy_points

pytestmark = pytest.mark.gui


def bumps(V: np.ndarray, K: int):
    """A target rig of ``K`` smooth bumps on ``V (n, 3)``."""
    from dtviewer.core.subspace import TargetBasis

    rng = np.random.default_rng(1)
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    B = np.empty((K,) + V.shape)
    for k in range(K):
        w = np.exp(-((V - V[rng.integers(len(V))]) ** 2).sum(axis=1) / (0.2 * diag) ** 2)
        B[k] = w[:, None] * (0.05 * diag * rng.normal(size=3))
    return TargetBasis(V.copy(), B, [f"bump-{k}" for k in range(K)])


@pytest.fixture
def big_rig(window, qtbot, demo, monkeypatch):
    """The demo solved in a window whose target view has a proxy, a rig of 4 bumps on the camel,
    nothing precomputed."""
    from dtviewer.app import proxy

    monkeypatch.setattr(proxy, "PROXY_TRIANGLES", 1500)
    monkeypatch.setattr(proxy, "IDLE_MS", 120)
    window.right.proxy_above = 4000
    window.left.proxy_above = 2000
    window.open_demo("creature")
    pb = window.playback
    pb.precompute = False
    st = window.state
    st.set_correspondence(demo[1])
    rig = bumps(st.target.vertices, 4)
    st.set_rig(rig, {"path": "test"})
    qtbot.waitUntil(lambda: window.rig_panel.rig_session() is not None and window.right.proxy is not None,
                    timeout=60000)
    qtbot.waitUntil(pb.worker_previews, timeout=30000)
    qtbot.waitUntil(lambda: window.right.idle and window.left.idle, timeout=10000)
    assert pb.session.cache == {}
    yield window, rig
    window.timeline.slider.setSliderDown(False)
    window.right.proxy_above = window.left.proxy_above = None
    pb.precompute = True
    pb.previews = True
    st.set_rig(None, None)
    window.open_demo("creature")


def core_rig_frame(demo, rig, index):
    """The core's rig result of pose ``index`` (its own SubspaceTransfer, not the viewer's)."""
    from dtviewer.core.subspace import SubspaceTransfer

    scene, corr = demo
    solver = SubspaceTransfer(scene.target, rig, corr.pairs, source=scene.source)
    core_rig_frame.weights = solver.weights(scene.poses.vertices[index])
    return rig.evaluate(core_rig_frame.weights)


def hold_full_frames(monkeypatch, session):
    """The session's full rig frames wait for the returned event (the previews do not)."""
    gate = threading.Event()
    frame = session._rig_frame

    def held(index):
        gate.wait(30)
        return frame(index)

    monkeypatch.setattr(session, "_rig_frame", held)
    return gate


def test_an_uncached_rig_frame_is_previewed_on_the_proxy_then_replaced(big_rig, qtbot, demo, monkeypatch):
    (window, rig), (scene, _) = big_rig, demo
    pb, view, tl, bar = window.playback, window.right, window.timeline, window.statusBar()
    session = pb.session
    before = np.asarray(view.points).copy()
    gate = hold_full_frames(monkeypatch, session)
    try:
        qtbot.mouseClick(tl.next_button, Qt.MouseButton.LeftButton)      # reference -> pose 0
        qtbot.waitUntil(lambda: pb.preview == 0, timeout=20000)
        assert view.previewing and view.proxy_shown and pb.shown is None
        full = core_rig_frame(demo, rig, 0)
        diag = float(np.linalg.norm(np.ptp(scene.target.vertices, axis=0)))
        # the rig's result at the proxy's vertices: the full frame's points there
        np.testing.assert_allclose(proxy_points(view), full[view.proxy.vertex_map], rtol=0, atol=1e-9 * diag)
        assert np.abs(full - scene.target.vertices).max() > 1e-3 * diag        # a pose, not the neutral
        # the full mesh keeps its points (nothing picked or exported from the preview), nothing cached
        assert np.array_equal(np.asarray(view.points), before) and session.cache == {}
        assert tl.frame_label.text().endswith("(preview)")
        assert bar.currentMessage().startswith(window.state.poses.label(0) + " (preview")
    finally:
        gate.set()
    qtbot.waitUntil(lambda: pb.shown == 0, timeout=20000)
    assert pb.preview is None and not view.previewing
    np.testing.assert_allclose(np.asarray(view.points), full, rtol=0, atol=1e-9 * diag)
    assert session.solves == 1 and not tl.frame_label.text().endswith("(preview)")
    # the weights the preview solved are the core's (and the full frame used them)
    np.testing.assert_allclose(session.weights[0], core_rig_frame.weights, rtol=0, atol=1e-12)


def test_while_the_slider_is_held_only_previews_are_made(big_rig, qtbot, demo, monkeypatch):
    from dtviewer.app import timeline

    (window, rig), (scene, _) = big_rig, demo
    # the full frame of a slider that rests is asked for after a minute here: a loaded machine's
    # slow event-loop passes are no rests
    monkeypatch.setattr(timeline, "SCRUB_SETTLE_MS", 60000)
    pb, view, slider = window.playback, window.right, window.timeline.slider
    session = pb.session
    n = len(pb.previewed)
    pos = drag_to(qtbot, slider, [3, 4, 5])
    qtbot.waitUntil(lambda: pb.preview == 5, timeout=20000)
    assert set(pb.previewed[n:]) <= {3, 4, 5} and pb.previewed[-1] == 5
    np.testing.assert_allclose(proxy_points(view), core_rig_frame(demo, rig, 5)[view.proxy.vertex_map],
                               rtol=0, atol=1e-9)
    assert session.solves == 0 and session.cache == {}          # no full frame solved behind the drag
    qtbot.mouseRelease(slider, Qt.MouseButton.LeftButton, pos=pos)
    qtbot.waitUntil(lambda: pb.shown == 5, timeout=20000)
    assert session.solves == 1 and list(session.cache) == [5]


def test_no_rig_preview_with_previews_off_or_in_the_free_display(big_rig, qtbot):
    window, _ = big_rig
    pb, view, tl = window.playback, window.right, window.timeline
    pb.previews = False
    n = len(pb.previewed)
    tl.slider.setValue(2)
    qtbot.waitUntil(lambda: pb.shown == 2, timeout=20000)
    assert len(pb.previewed) == n and not view.previewing
    pb.previews = True
    i = window.rig_panel.display.findData("free")
    window.rig_panel.display.setCurrentIndex(i)
    QtWidgets.QApplication.processEvents()
    assert not pb.worker_previews()
    tl.slider.setValue(6)
    qtbot.waitUntil(lambda: pb.shown == 6, timeout=30000)
    assert len(pb.previewed) == n
    window.rig_panel.display.setCurrentIndex(window.rig_panel.display.findData("rig"))


def test_the_ghost_is_not_drawn_over_a_preview(big_rig, qtbot, monkeypatch):
    window, _ = big_rig
    pb, view, panel = window.playback, window.right, window.rig_panel
    panel.display.setCurrentIndex(panel.display.findData("both"))
    window.timeline.slider.setValue(1)
    qtbot.waitUntil(lambda: pb.shown == 1 and "rig-ghost" in view.plotter.actors, timeout=30000)
    np.testing.assert_array_equal(np.asarray(panel._ghost_poly.points), pb.session.free.cached(1).astype(np.float32))
    gate = hold_full_frames(monkeypatch, pb.session)
    try:
        qtbot.mouseClick(window.timeline.next_button, Qt.MouseButton.LeftButton)     # pose 2
        qtbot.waitUntil(lambda: pb.preview == 2, timeout=20000)
        assert "rig-ghost" not in view.plotter.actors          # frame 1's ghost is not drawn over frame 2
    finally:
        gate.set()
    qtbot.waitUntil(lambda: pb.shown == 2 and "rig-ghost" in view.plotter.actors, timeout=30000)
    np.testing.assert_array_equal(np.asarray(panel._ghost_poly.points), pb.session.free.cached(2).astype(np.float32))
    panel.display.setCurrentIndex(panel.display.findData("rig"))
