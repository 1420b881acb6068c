"""A rig whose K x K system is badly conditioned, and weights that explode, are said (once, with the
condition number, the shapes and the fixes); the singularity test is relative to float64's precision
and blind to each shape's size."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import Mesh
from dtviewer.core.progress import run
from dtviewer.core.subspace import (EPS, SINGULAR_COND, RigWarning, SubspaceError, SubspaceTransfer, TargetBasis)

from meshes import bend_twist, cylinder

TRUTH = np.array([[0.5, 0.0, 0.0, 0.0], [1.5, 0.2, 0.0, 0.0], [-0.5, 0.0, 1.0, 0.0], [0.3, 0.3, 0.3, 0.3]])
NAMES = ["a", "b", "c", "d"]


def _bump(V, centre, radius, offset):
    w = np.exp(-np.sum((V - centre) ** 2, axis=1) / radius ** 2)[:, None]
    return w * np.asarray(offset, float)


@pytest.fixture(scope="module")
def scene():
    V, F = cylinder(16, 10)
    B = np.stack([_bump(V, V[i], 0.45, off) for i, off in
                  ((20, [0.0, 0.2, 0.1]), (75, [0.1, -0.15, 0.0]), (130, [0.0, 0.1, -0.2]), (150, [-0.1, 0.0, 0.15]))])
    copy = B[0] + 1e-7 * np.random.default_rng(1).standard_normal(B[0].shape)
    poses = np.concatenate([V[None] + np.tensordot(TRUTH, B, 1), bend_twist(V, 0.0, 0.5)[None]])
    return Mesh(V, F, "cyl"), B, np.concatenate([B, copy[None]]), poses


def _scaled_gram(T):
    A, _ = T.dense_system(T.source.vertices)
    G = A.T @ A
    s = 1 / np.sqrt(np.diag(G))
    return G * s[:, None] * s[None]


def _solve(mesh, basis, names, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        T = SubspaceTransfer(mesh, TargetBasis(mesh.vertices, basis, names), None, source=mesh, **kw)
    return T, [str(w.message) for w in caught if issubclass(w.category, RigWarning)]


def test_near_duplicate_shapes_are_warned_with_the_condition_and_the_pair(scene):
    mesh, B, dup, poses = scene
    T, said = _solve(mesh, dup, NAMES + ["a_copy"])
    C = _scaled_gram(T)
    cond = np.linalg.cond(C)
    assert cond > 1e10
    assert said == [
        f"rig: the rig's 5 x 5 system is badly conditioned (condition number {cond:.2g}, above 1e+06): blendshapes "
        f"'a', 'a_copy' are nearly dependent as far as triangle shapes go (the closest pair: 'a' and 'a_copy', "
        f"correlation 1 - {1 - C[0, 4]:.2g}); a frame the rig cannot express gets huge, opposing weights on them: "
        "pass --bounded or --tikhonov 1e-6, or remove one of them"]
    # the fixes it names: no warning, and weights within the artists' range for the twist
    for kw in ({"bounds": (0.0, 1.0)}, {"tikhonov": 1e-6}):
        Tf, said = _solve(mesh, dup, NAMES + ["a_copy"], **kw)
        assert said == []
        assert np.abs(Tf.weights(poses[4])).max() < 1.0
    # removing the copy: the rig's weights are the truth
    Tr, said = _solve(mesh, B, NAMES)
    assert said == []
    np.testing.assert_allclose(Tr.weights_many(poses[:4]), TRUTH, rtol=0, atol=1e-9)


def test_exploding_weights_are_warned_once_naming_the_frame(scene):
    mesh, B, dup, poses = scene
    T, _ = _solve(mesh, dup, NAMES + ["a_copy"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        W, X = run(T.sequence(poses, batch=2, names=["w05", "w15", "wneg", "wall", "twist"]))
    said = [str(w.message) for w in caught if issubclass(w.category, RigWarning)]
    big = np.abs(W).max(axis=1) > 10
    assert big.tolist() == [False, False, False, False, True]
    k = int(np.argmax(np.abs(W[4])))
    assert said == [
        f"rig: frame twist: blendshape {(NAMES + ['a_copy'])[k]!r} gets weight {W[4, k]:.4g}, beyond +-10 (ten times "
        "the 0..1 range of artists' weights; 1 of 5 frames): the rig cannot express that frame (the rig is badly "
        "conditioned), so its weights are no use for editing (the meshes still follow the solve); pass --bounded "
        "(weights in [0, 1]) or --tikhonov 1e-6"]
    Tr, _ = _solve(mesh, B, NAMES)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(Tr.sequence(poses))
    assert [w for w in caught if issubclass(w.category, RigWarning)] == []


def test_singular_threshold_is_float64_precision_and_scale_free(scene):
    mesh, B, dup, poses = scene
    assert SINGULAR_COND == 1e-4 / EPS
    # a tiny shape that is independent of the others is no singularity: its weight is recovered
    tiny = B.copy()
    tiny[3] *= 1e-7
    T, said = _solve(mesh, tiny, NAMES)
    assert said == []
    np.testing.assert_allclose(T.weights_many(poses[:4]) * [1, 1, 1, 1e-7], TRUTH, rtol=0, atol=1e-9)
    # a copy closer than float64 can tell apart is singular, with its condition number
    close = np.concatenate([B, (B[0] + 1e-10 * np.random.default_rng(2).standard_normal(B[0].shape))[None]])
    with pytest.raises(SubspaceError, match=r"^rig: the rig is singular for this transfer \(condition number "
                                            r"[0-9.e+]+, above 4\.5e\+11: its weights would keep fewer than 4 digits "
                                            r"in float64\): blendshape\(s\) '(a|a_copy)', '(a|a_copy)' are"):
        _solve(mesh, close, NAMES + ["a_copy"])
