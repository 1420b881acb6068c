"""The parts' rigid fits turn by a closed form (Horn's quaternion: the largest eigenvector of a
4 x 4 symmetric matrix, elementwise over thousands of fits) instead of one 3 x 3 SVD each
(:func:`dtviewer.core.transfer._rotations`, 10-14x faster on 5,000 hair cards): the same rotation
as the SVD's to 1e-12 where it is determined (random, planar, flat-card, reflected and
near-degenerate covariances), the SVD's own answer where it is not (rank 1, zero), and the same
placement to 1e-9 of the diagonal on the placement tests' meshes and the horse with cards."""

from __future__ import annotations

import numpy as np
import pytest

import placement_scene as ps
from dtviewer.core import transfer as tr
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder, rotation

RNG_SEED = 7
#: a card's six triangles over its 8 vertices (4 rows of 2: 3 quads), as placement_scene.cards makes them
QUADS = np.array([[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6]])


def _turns(rng, m: int) -> np.ndarray:
    """``m`` random rotations ``(m, 3, 3)``."""
    Q, _ = np.linalg.qr(rng.normal(size=(m, 3, 3)))
    Q[np.linalg.det(Q) < 0, :, 0] *= -1.0
    return Q


def _covariances(singular, m: int = 4000, seed: int = RNG_SEED):
    """``m`` covariances ``U diag(singular) V^T`` (random turns, random scales 1e-3..1e3) and their
    best rotations, exactly ``V U^T``: a negative last entry is a reflected set (``det C < 0``,
    Kabsch's ``d = -1``)."""
    rng = np.random.default_rng(seed)
    U, V = _turns(rng, m), _turns(rng, m)
    scale = rng.uniform(-3.0, 3.0, size=(m, 1, 1))
    C = U @ (np.diag(singular)[None] * 10.0 ** scale) @ V.transpose(0, 2, 1)
    return C, V @ U.transpose(0, 2, 1)


def _rotation_errors(R: np.ndarray) -> tuple[float, float]:
    return (float(np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max()),
            float(np.abs(np.linalg.det(R) - 1.0).max()))


def test_random_covariances_turn_as_the_svd_turns_them():
    rng = np.random.default_rng(RNG_SEED)
    C = rng.normal(size=(20000, 3, 3)) * 10.0 ** rng.uniform(-3, 3, size=(20000, 1, 1))
    R = tr._rotations(C)
    assert np.abs(R - tr._svd_rotations(C)).max() <= 1e-12
    assert max(_rotation_errors(R)) <= 1e-14
    assert (np.linalg.det(C) < 0).mean() > 0.4          # reflected ones among them
    # stacked shapes keep their shape, (p, b, 3, 3) as the fits give them; more than one chunk
    assert np.abs(tr._rotations(C.reshape(100, 200, 3, 3)) - R.reshape(100, 200, 3, 3)).max() == 0.0
    assert len(C) > 2 * tr.ROTATION_CHUNK


@pytest.mark.parametrize("name, singular", [
    ("general", [1.0, 0.6, 0.3]),
    ("planar (a flat patch)", [1.0, 0.4, 0.0]),
    ("a flat card (long and narrow)", [1.0, 0.02, 0.0]),
    ("nearly planar", [1.0, 0.5, 1e-10]),
    ("reflected", [1.0, 0.5, -0.2]),
    ("reflected, planar", [1.0, 0.3, -0.0]),
    ("near-degenerate: narrow", [1.0, 2e-3, 0.0]),
    ("near-degenerate: reflected", [1.0, 0.3 + 2e-2, -0.3]),
])
def test_determined_rotations_are_exact_and_the_svds(name, singular):
    """The closed form's rotation is the exact one to 1e-12, and the SVD's to 1e-12 (the SVD's own
    error grows as the second and third singular values meet on a reflected set: 3e-12 at a gap of
    1e-3, the closed form's 3e-13, so that case is kept to a gap of 2e-2 here)."""
    C, exact = _covariances(singular)
    R = tr._rotations(C)
    assert np.abs(R - exact).max() <= 1e-12
    assert np.abs(R - tr._svd_rotations(C)).max() <= 1e-12
    assert max(_rotation_errors(R)) <= 1e-14


@pytest.mark.parametrize("name, singular", [
    ("rank 1: collinear points", [1.0, 0.0, 0.0]),
    ("rank 1 to rounding", [1.0, 1e-9, 1e-12]),
    ("reflected, second and third equal", [1.0, 0.3, -0.3]),
    ("reflected, 1e-5 apart", [1.0, 0.3 + 1e-5, -0.3]),
])
def test_undetermined_rotations_are_the_svds_exactly(name, singular):
    """Where the best rotation is not determined (a turn about the line is free) the answer is the
    SVD's, bit for bit: what the fits gave before."""
    C, _ = _covariances(singular, m=500)
    assert np.array_equal(tr._rotations(C), tr._svd_rotations(C))


def test_no_spread_turns_by_the_identity_as_before():
    """A set of one point, or of coincident points: a zero covariance (the SVD's answer, the
    identity); non-finite entries are the SVD's business too (it raises)."""
    C = np.zeros((tr.ROTATION_MIN, 3, 3))
    assert np.array_equal(tr._rotations(C), np.broadcast_to(np.eye(3), C.shape))
    assert np.array_equal(tr._rotations(C), tr._svd_rotations(C))
    Y0 = np.zeros((4, 3))
    R, mu = tr._rigid_fit(Y0, np.full((1, 4, 3), 2.0))
    assert np.array_equal(R[0], np.eye(3)) and np.array_equal(mu[0], [2.0, 2.0, 2.0])
    bad = np.full((tr.ROTATION_MIN, 3, 3), np.nan)
    with pytest.raises(np.linalg.LinAlgError):
        tr._svd_rotations(bad)
    with pytest.raises(np.linalg.LinAlgError):
        tr._rotations(bad)


def test_a_flat_card_moved_rigidly_is_fitted_exactly():
    """A card's six triangle centroids (coplanar) and a mirrored copy: the fit of the rigid motion
    is the motion (to 1e-12), the mirrored one the SVD's best rotation."""
    rows = np.array([0.0, 1.0, 2.0, 3.0]) / 3.0
    pts = np.array([[x, y, 0.0] for x in rows for y in (-0.15, 0.15)])
    tri = pts[QUADS].mean(axis=1)                  # (6, 3) coplanar centroids
    Y0c = tri - tri.mean(0)
    turns = np.stack([rotation([0.3, 1.0, 0.2], a) for a in np.linspace(-3.0, 3.0, tr.ROTATION_MIN)])
    Y = np.einsum("bij,kj->bki", turns, tri) + [0.4, -0.2, 1.0]
    R, mu = tr._rigid_fit(Y0c, Y)
    assert np.abs(R - turns).max() <= 1e-12
    mirrored = Y * [1.0, 1.0, -1.0]
    R, _ = tr._rigid_fit(Y0c, mirrored)
    C = np.einsum("ki,bkj->bij", Y0c, mirrored - mirrored.mean(axis=1, keepdims=True))
    assert np.abs(R - tr._svd_rotations(C)).max() <= 1e-12


# -- the placement, the closed form against the SVD it replaces -----------------------------------

def _both(monkeypatch, build, poses):
    """``build()``'s transfer's poses (a batch, and the first alone), with the closed form and with
    the SVD fits it replaced."""
    T = build()
    new = [T.poses(np.stack(poses)), T.pose(poses[0])]
    with monkeypatch.context() as m:
        m.setattr(tr, "_rotations", tr._svd_rotations)
        T = build()
        old = [T.poses(np.stack(poses)), T.pose(poses[0])]
    return new, old


def _same(new, old, diag):
    for a, b in zip(new, old):
        assert np.abs(a - b).max() <= 1e-9 * diag


@pytest.mark.parametrize("anchor", ["centroid", "none", "vertex:5"])
def test_the_placement_scene_is_placed_as_before(monkeypatch, anchor):
    S = ps.scene()
    V, F = S["V"], S["F"]
    Ps = [S["source"][0] @ rotation([0.3, 1.0, 0.2], 0.6).T + [0.2, -0.1, 0.3]]
    Ps += [ps.body_pose(S, S["source"][0], b, 0.5) + [0.1 * b, 0.0, 0.0] for b in (0.2, 0.8, 1.2)]
    new, old = _both(monkeypatch, lambda: Transfer((V, F), S["pairs"], source=S["source"], anchor=anchor), Ps)
    _same(new, old, bbox_diagonal(V))


def _tube_with_cards(count: int):
    """A tube with ``count`` cards (8 vertices, 6 triangles) off its surface, a few stacked on
    each other (a card whose host is a card: a flat host)."""
    Vb, Fb = cylinder(40, 20)
    rng = np.random.default_rng(RNG_SEED)
    Vc, Fc, _ = ps.cards(Vb, Fb, count, seed=RNG_SEED)
    top = Vc[:8] + [0.0, 0.0, 0.004]
    V = np.vstack([Vb, Vc, top, top + [0.0, 0.0, 0.004]])
    F = np.vstack([Fb, Fc + len(Vb), QUADS + len(Vb) + len(Vc), QUADS + len(Vb) + len(Vc) + 8])
    moves = [rng.normal(scale=0.002, size=V.shape) for _ in range(3)]
    return V, F, len(Vb), moves


@pytest.mark.parametrize("map_", ["self", "scaled", "unmatched"])
def test_a_tube_with_cards_is_placed_as_before(monkeypatch, map_):
    V, F, nb, moves = _tube_with_cards(300)
    Ps = [np.vstack([bend_twist(V[:nb], b, t), V[nb:]]) + m for (b, t), m in zip(((0.3, 0.2), (0.9, 0.7), (1.4, -0.5)), moves)]
    stretch = np.array([1.0, 1.3, 0.8])
    if map_ == "self":
        build, poses = (lambda: Transfer((V, F), None, source=(V, F))), Ps
    elif map_ == "scaled":
        build, poses = (lambda: Transfer((V, F), None, source=(V * stretch, F))), [P * stretch for P in Ps]
    else:
        pairs = np.stack([np.arange(len(F) - 6 * 302)] * 2, axis=1)
        build = lambda: Transfer((V, F), pairs, source=(V[:nb] * stretch, F[: len(pairs)]))
        poses = [P[:nb] * stretch for P in Ps]
    T = build()
    assert len(T._attached) == 302 and max(len(lv) for lv in T._follow["levels"]) > 0
    assert len(T._follow["levels"]) >= 2                  # cards on cards
    new, old = _both(monkeypatch, build, poses)
    _same(new, old, bbox_diagonal(V))
    if map_ == "self":
        for P, X in zip(poses, new[0]):
            assert np.abs(X - P).max() <= 1e-9 * bbox_diagonal(V)


@pytest.mark.parametrize("matched", [True, False])
def test_the_horse_with_cards_is_placed_as_before(monkeypatch, horse, horse_poses, matched):
    """The benchmark's meshes (benchmarks/bench_placement.py: cards off the horse), 500 cards."""
    V, F = horse.vertices, horse.faces
    Vc, Fc, at = ps.cards(V, F, 500)
    target = (np.vstack([V, Vc]), np.vstack([F, Fc + len(V)]))
    P = horse_poses.vertices[:4]
    if matched:                        # the cards carried by their triangle's first corner, stretched
        move = P[:, F[at, 0]] - V[F[at, 0]][None]
        Ps = np.concatenate([P, (Vc.reshape(1, -1, 8, 3) + move[:, :, None, :]).reshape(len(P), -1, 3)], axis=1)
        stretch = np.array([1.0, 1.2, 0.9])
        build = lambda: Transfer(target, None, source=(target[0] * stretch, target[1]))
        Ps = Ps * stretch
    else:
        build = lambda: Transfer(target, np.stack([np.arange(len(F))] * 2, axis=1), source=horse)
        Ps = P
    new, old = _both(monkeypatch, build, list(Ps))
    _same(new, old, bbox_diagonal(target[0]))


def test_a_rigid_source_motion_carries_every_card_rigidly():
    """A source of other proportions turned and moved as a whole: every card (and the cards on
    cards) moves by the tube's rigid motion, to 1e-9 of the diagonal."""
    V, F, nb, _ = _tube_with_cards(300)
    stretch = np.array([1.0, 1.3, 0.8])
    T = Transfer((V, F), None, source=(V * stretch, F))
    R = rotation([0.3, 1.0, 0.2], 2.1)
    X = T.pose((V * stretch) @ R.T + [0.2, -0.1, 0.3])
    t = X[0] - R @ V[0]
    assert np.abs(X - (V @ R.T + t)).max() <= 1e-9 * bbox_diagonal(V)


def test_a_few_matrices_go_to_the_svd_whole():
    """Below :data:`ROTATION_MIN` matrices the SVD is the faster: the answer is its own, bit for bit."""
    C, _ = _covariances([1.0, 0.6, 0.3], m=tr.ROTATION_MIN - 1)
    assert np.array_equal(tr._rotations(C), tr._svd_rotations(C))
    assert np.abs(tr._rotations_chunk(C) - tr._svd_rotations(C)).max() <= 1e-12


@pytest.mark.parametrize("scale", [1e-300, 1e-160, 1e160, 1e300])
def test_covariances_of_extreme_magnitudes_turn_in_closed_form_without_warnings(scale):
    """A rotation does not depend on the covariance's scale: entries near 1e+-160 (whose squared
    norm under- or overflows) and beyond give the closed form's rotations of the same covariances
    at scale 1, without floating-point warnings, not the SVD fallback's."""
    import warnings

    C, exact = _covariances([1.0, 0.6, 0.3], m=300)
    C = C / np.abs(C).max(axis=(1, 2), keepdims=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        R = tr._rotations_chunk(C * scale)
    assert np.abs(R - exact).max() <= 1e-12
    assert np.abs(R - tr._rotations_chunk(C)).max() <= 1e-15
