"""The viewer's rig build (RigSession.prepare) is the precompute's long work: its progress items,
its cancel between them, and the session the constructor builds."""

from __future__ import annotations

import numpy as np

from dtviewer.app.playback import TransferSession
from dtviewer.app.rig_session import RigSession, RigSettings
from dtviewer.core.subspace import SubspaceTransfer

from test_rig_session import scene  # noqa: F401  (the fixture)


def test_rig_build_yields_the_precompute_and_gives_the_constructors_session(scene):  # noqa: F811
    src, tgt, M, rig, poses = scene
    free = TransferSession(src, tgt, M, poses)
    gen = RigSession.prepare(free, rig, RigSettings("full", False, 0.0))
    seen = []
    while True:
        try:
            seen.append(next(gen))
        except StopIteration as stop:
            session = stop.value
            break
    assert [p.phase for p in seen] == ["precompute"] * len(seen)
    assert [p.done for p in seen] == list(range(1, seen[0].total + 1))
    ref = RigSession(free, rig, RigSettings("full", False, 0.0))
    np.testing.assert_allclose(session.compute(2), ref.compute(2), rtol=0, atol=1e-12)
    np.testing.assert_allclose(session.weights[2], SubspaceTransfer(tgt, rig, M, source=src, objective="full")
                               .weights(poses[2]), rtol=0, atol=1e-12)


def test_rig_build_cancels_between_steps(scene, monkeypatch):  # noqa: F811
    src, tgt, M, rig, poses = scene
    steps = []
    fold, factor = SubspaceTransfer._fold, SubspaceTransfer._factor_gram
    monkeypatch.setattr(SubspaceTransfer, "_fold", lambda self, q, Hp: (steps.append("fold"), fold(self, q, Hp)))
    monkeypatch.setattr(SubspaceTransfer, "_factor_gram", lambda self: (steps.append("factor"), factor(self)))
    gen = RigSession.prepare(TransferSession(src, tgt, M, poses), rig, RigSettings("full", False, 0.0))
    assert next(gen).done == 1 and steps == []          # the map checked, nothing folded yet
    assert next(gen).done == 2 and steps == ["fold"]
    gen.close()
    assert steps == ["fold"]                            # no factorization after the cancel
