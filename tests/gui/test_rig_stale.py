"""Rig mode: the weight curves and the rig fit error never show results of other inputs.  New source
poses, new pins or another correspondence make a new rig session (built on the worker); until it
has solved a frame, the curves show nothing for it -- not the weights and fit error of the inputs
before the change -- and then the new session's own values."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from test_rig_mode import _open, _rig_session, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def hold_builds(monkeypatch):
    """New free-transfer sessions (every new rig session builds one) wait for the returned event."""
    from dtviewer.app.playback import TransferSession

    gate = threading.Event()
    prepare = TransferSession.prepare

    def held(*args, **kwargs):
        gate.wait(30)
        return (yield from prepare(*args, **kwargs))

    monkeypatch.setattr(TransferSession, "prepare", staticmethod(held))
    return gate


def solved_curves(qtbot, window, face):  # noqa: F811
    _open(window, face)
    window.load_any([face["rig_path"]])
    s = _rig_session(qtbot, window)
    curves = window.rig_panel.curves
    qtbot.waitUntil(lambda: np.isfinite(curves.weights()).all() and np.isfinite(curves.fit_error()).all(),
                    timeout=30000)
    return s, curves


@pytest.mark.parametrize("edit", ["poses", "pins", "correspondence"])
def test_the_curves_show_nothing_of_the_inputs_before_an_edit(window, qtbot, face, dialogs, monkeypatch,  # noqa: F811
                                                              edit):
    from dtviewer.app.state import Pin
    from dtviewer.core.meshio import PoseSequence

    old, curves = solved_curves(qtbot, window, face)
    st, scene = window.state, face["scene"]
    n = len(scene.poses)
    gate = hold_builds(monkeypatch)
    try:
        if edit == "poses":               # the same poses in the other order: other weights per frame
            P = scene.poses
            st.set_poses(PoseSequence(P.vertices[::-1].copy(), list(P.names)[::-1], [None] * n), [])
        elif edit == "pins":
            window.pins.replace([Pin(0, "reference")])
        else:
            from dataclasses import replace

            corr = face["corr"]           # the same map less a few pairs: another correspondence
            st.set_correspondence(replace(corr, pairs=corr.pairs[: len(corr.pairs) - 50].copy()))
        qtbot.wait(300)
        assert window.rig_panel.rig_session() is None          # the new session is being built
        W, fit = curves.weights(), curves.fit_error()
        assert W.shape[0] == n and np.isnan(W).all() and np.isnan(fit).all()
    finally:
        gate.set()
    s = _rig_session(qtbot, window)
    assert s is not old
    qtbot.waitUntil(lambda: np.isfinite(curves.weights()).all(), timeout=30000)
    np.testing.assert_array_equal(curves.weights(), s.weights)
    if edit == "poses":
        np.testing.assert_allclose(s.weights, old.weights[::-1], rtol=0, atol=1e-9)
