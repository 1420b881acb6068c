"""Rig mode of the timeline, without Qt (dtviewer.app.rig_session)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from dtviewer.app.playback import SolverLoop, TransferSession
from dtviewer.app.rig_session import RigSession, RigSettings
from dtviewer.core.errors import DtviewerError
from dtviewer.core.meshio import Mesh
from dtviewer.core.subspace import SubspaceTransfer, build_target_rig, rig_fit_error
from dtviewer.core.transfer import Transfer

from test_subspace import _extra, source_rig, subdivide
from meshes import cylinder


@pytest.fixture(scope="module")
def scene():
    V, F = cylinder(12, 8)
    from dtviewer.core.subspace import TargetBasis

    srig = TargetBasis(V, source_rig(V), [f"s{k}" for k in range(5)])
    V2, F2, parent = subdivide(V, F, jitter=0.15)
    tgt = Mesh(V2 * np.array([1.3, 0.8, 1.1]), F2, "target")
    src = Mesh(V, F, "source")
    M = np.stack([parent, np.arange(len(F2))], axis=1)
    rig = build_target_rig(src, srig, tgt, M)
    rng = np.random.default_rng(3)
    W = rng.uniform(0, 1, (6, 5))
    poses = srig.evaluate(W)
    poses[4] += 0.5 * _extra(V)        # a frame the rig cannot express
    return src, tgt, M, rig, poses


def _session(scene, settings=RigSettings()):
    src, tgt, M, rig, poses = scene
    return RigSession(TransferSession(src, tgt, M, poses), rig, settings)


def test_a_requested_frame_solves_the_rig_only_unless_the_free_frame_is_shown(scene):
    src, tgt, M, rig, poses = scene
    s = _session(scene, RigSettings("full", True, 0.0))
    ref = SubspaceTransfer(tgt, rig, M, source=src, objective="full", bounds=(0.0, 1.0))
    X = s.compute(2)
    d = ref.weights(poses[2])
    np.testing.assert_array_equal(s.weights[2], d)
    np.testing.assert_array_equal(X, rig.evaluate(d))
    assert s.free.solves == 0 and not s.complete(2)          # scrubbing in rig mode: no free solve
    assert s.cached(2) is X and s.frame_normals(2)[0].shape == tgt.vertices.shape
    s.need_free = True                                       # "both": the ghost is needed
    assert s.cached(2) is None
    s.compute(2)
    assert s.free.solves == 1 and s.cached(2) is X and s.complete(2)
    np.testing.assert_allclose(s.free.cached(2), Transfer(tgt, M, source=src).pose(poses[2]), atol=1e-10)


def test_the_background_pass_completes_every_frame_with_its_fit_error(scene):
    src, tgt, M, rig, poses = scene
    s = _session(scene)
    s.compute(1)
    records = []
    gen = s.precompute_iter()
    for p in gen:
        records.append(p)
    assert [p.data["index"] for p in records] == list(range(len(poses)))
    assert [p.done for p in records] == list(range(1, len(poses) + 1))
    ref = SubspaceTransfer(tgt, rig, M, source=src)
    np.testing.assert_allclose(s.weights, np.stack([ref.weights(P) for P in poses]), rtol=0, atol=1e-12)
    free = np.stack([Transfer(tgt, M, source=src).pose(P) for P in poses])
    mean, worst = rig_fit_error(np.stack([s.cache[i] for i in range(len(poses))]), free, tgt.vertices)
    np.testing.assert_allclose(s.fit[:, 0], mean, rtol=1e-9)
    np.testing.assert_allclose(s.fit[:, 1], worst, rtol=1e-9)
    assert s.fit[4, 1] == s.fit[:, 1].max() and s.fit[4, 1] > 5 * np.delete(s.fit[:, 1], 4).max()
    assert records[4].data["max_pct"] == s.fit[4, 1]
    assert s.solves == len(poses)                            # frame 1 was not solved twice


def test_the_solver_loop_serves_a_rig_session(scene):
    """The timeline's worker loop (latest request wins, cache when idle) runs a RigSession as it is."""
    src, tgt, M, rig, poses = scene
    frames, done = [], threading.Event()
    loop = SolverLoop(lambda: _session(scene), on_frame=lambda rid, i, X: frames.append((i, X)),
                      on_cached=lambda n: done.set())
    loop.start()
    loop.request(3)
    loop.precompute(True)
    assert done.wait(30)
    loop.close()
    s = loop.session
    assert frames and frames[0][0] == 3 and frames[0][1] is s.cache[3]
    assert np.isfinite(s.fit).all() and np.isfinite(s.weights).all()


def test_settings_validate_and_round_trip():
    s = RigSettings("full", True, 1e-4)
    assert RigSettings.from_dict(s.to_dict()) == s and s.bounds == (0.0, 1.0)
    assert RigSettings.from_dict(None) == RigSettings()
    for bad in ({"objective": "nope"}, {"tikhonov": -1}, {"tikhonov": "x"}, [1, 2]):
        with pytest.raises(DtviewerError):
            RigSettings.from_dict(bad)
