"""Placement of what the gradients leave free: each connected part's translation.

A part follows the solved surface of the part it sits on (its host's nearest triangles' rigid
motion, reference to solved) plus the source's motion of the part against its own neighbourhood;
the root part takes the anchor rule, with a pair rule linear in the pose on a partly matched
target (see dtviewer.core.transfer's docstring).  Before: each matched part moved by its source
vertices' mean displacement times the size ratio (eyes off the head by 1-2 eye radii on a target
of other proportions), ``--anchor none``/``vertex:K`` left every other part at its reference, an
unmatched part moved with the whole source's centroid, and a partly matched target was placed by
per-coordinate medians whose middle pair changed from frame to frame (jitter; a whole target
shifted by one unmatched triangle)."""

from __future__ import annotations

import numpy as np
import pytest

import placement_scene as ps
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder, rotation

R0 = rotation([0.3, 1.0, 0.2], 0.6)
SHIFT = np.array([0.2, -0.1, 0.3])


@pytest.fixture(scope="module")
def S():
    return ps.scene()


def _rigid_offsets(S, X, R):
    """Per part: how far its vertices are from the body's rigid motion ``R`` (the translation read
    off body vertex 0)."""
    V = S["V"]
    t = X[0] - R @ V[0]
    return np.array([np.abs(X[sl] - (V[sl] @ R.T + t)).max() for sl in S["parts"]])


@pytest.mark.parametrize("anchor", ["centroid", "none", "vertex:5"])
@pytest.mark.parametrize("many", [False, True])
def test_a_rigid_pose_carries_every_part_rigidly(S, anchor, many):
    """The source (other proportions) turned and moved as a whole: the target's body, eyes and the
    hat the map does not reach move by the body's rigid motion exactly, the hat turned too (before:
    the eyes 1-17 % of the diagonal off, the hat 21-25 %; with none / vertex:K the eyes stayed at
    their reference; then the hat's centroid exact but the hat unturned, 2.0 % off)."""
    V, F = S["V"], S["F"]
    T = Transfer((V, F), S["pairs"], source=S["source"], anchor=anchor)
    P = S["source"][0] @ R0.T + SHIFT
    X = T.poses(np.stack([P] * 6))[2] if many else T.pose(P)
    diag = bbox_diagonal(V)
    assert (_rigid_offsets(S, X, R0) <= 1e-9 * diag).all()
    if anchor == "none":                                        # the body's centroid stays
        body = S["parts"][0]
        np.testing.assert_allclose(X[body].mean(0), V[body].mean(0), rtol=0, atol=1e-9 * diag)
    if anchor == "vertex:5":
        np.testing.assert_allclose(X[5], V[5], rtol=0, atol=1e-12)


@pytest.mark.parametrize("bend", [0.4, 0.8])
def test_parts_stay_where_the_bent_body_carries_them(S, bend):
    """The body bent and twisted, the source's eyes carried by its head: each target part's centroid
    within a quarter of an eye radius of where the nearest target body vertices' rigid motion
    carries it (measured 0.03-0.2; before 1.1-4.3 eye radii)."""
    V, F = S["V"], S["F"]
    T = Transfer((V, F), S["pairs"], source=S["source"])
    X = T.pose(ps.body_pose(S, S["source"][0], bend, 0.5))
    for sl in S["parts"][1:]:
        R, t = ps.carried(V, X, S["parts"][0], V[sl].mean(0))
        assert np.linalg.norm(X[sl].mean(0) - (R @ V[sl].mean(0) + t)) <= 0.25 * ps.EYE_RADIUS


def test_parts_moving_on_the_body_keep_their_own_motion_exactly():
    """Self-transfer: the eyes turn in their sockets and move outwards while the body bends: the
    result is the pose (their motion against the head is the source's, carried by the head)."""
    S = ps.scene(hat=False)
    V, F = S["V"], S["F"]
    T = Transfer((V, F), None, source=(V, F))
    P = ps.body_pose(S, V, 0.7, 0.4)
    for sl in S["parts"][1:]:
        c = P[sl].mean(0)
        P[sl] = (P[sl] - c) @ rotation([0, 0, 1], 0.5).T + c + [0.0, 0.02, 0.01]
    diag = bbox_diagonal(V)
    for X in (T.pose(P), T.poses(np.stack([P, V, P]))[2]):
        assert np.abs(X - P).max() <= 1e-9 * diag


def test_pose_poses_and_solve_agree_on_a_partly_matched_target_of_parts(S):
    V, F = S["V"], S["F"]
    T = Transfer((V, F), S["pairs"], source=S["source"])
    Ps = np.stack([ps.body_pose(S, S["source"][0], b, 0.3) + [0.1 * b, 0, 0] for b in (0.2, 0.5, 0.9, 1.2)])
    diag = bbox_diagonal(V)
    many = T.poses(Ps)
    for P, X in zip(Ps, many):
        assert np.abs(T.pose(P) - X).max() <= 1e-9 * diag
        assert np.abs(T.solve(T.gradients(P), displacement=T.part_displacements(P)) - X).max() <= 1e-9 * diag


def _stretched_tube(unmatched_half: bool = False, extra_face: bool = False, fine: bool = False):
    """A tube (target), the same tube stretched (source); the identity map, of the near half only
    with ``unmatched_half``; ``extra_face``: the target gets a reversed copy of one face (a
    double-sided triangle, the one triangle no pair names)."""
    V, F = cylinder(48, 36) if fine else cylinder(16, 12)
    Ft = np.vstack([F, F[400][::-1]]) if extra_face else F
    pairs = np.stack([np.arange(len(F))] * 2, axis=1)
    if unmatched_half:
        pairs = pairs[V[F].mean(axis=1)[:, 0] < 1.0]
    return (V, Ft), (V * ps.STRETCH, F), pairs


def test_one_unmatched_triangle_changes_nothing_measurable():
    """A double-sided face (a reversed copy: unmatched) on a wholly matched target: the result is the
    plain target's up to the small change of shape its identity term makes; no shift of the whole
    (before: the median rule replaced the centroid rule, and the whole tube moved by 6e-4 of the
    diagonal; now 1-2e-5 of it, as much as the shape changes).  The triangle is 1/3500 of the tube's area;
    the centroid rule counts for 1 - 3500^-1 / UNMATCHED_SHARE of the placement."""
    plain, src, pairs = _stretched_tube(fine=True)
    dup, _, _ = _stretched_tube(extra_face=True, fine=True)
    T0 = Transfer(plain, pairs, source=src)
    T1 = Transfer(dup, pairs, source=src)
    assert len(T1.unmatched) == 1
    diag = bbox_diagonal(plain[0])
    for b in (0.3, 0.9):
        P = bend_twist(src[0], b, 0.6) + [0.1, 0.3 * b, -0.2]
        d = T1.pose(P) - T0.pose(P)
        shape = np.abs(d - d.mean(0)).max()
        assert shape <= 1e-3 * diag
        assert np.linalg.norm(d.mean(0)) <= 1e-4 * diag


def test_the_placement_of_a_partly_matched_target_is_linear_in_the_pose():
    """The anchor displacement of a half-matched tube is a fixed weighted mean of the pose: that of a
    blend of two poses is the blend of theirs (before: per-coordinate medians)."""
    full_t, src, half = _stretched_tube(unmatched_half=True)
    T = Transfer(full_t, half, source=src)
    A = bend_twist(src[0], 0.9, 1.3)
    B = bend_twist(src[0], 0.2, -0.4) @ rotation([0, 0, 1], 0.8).T + [0.3, 0.0, -0.2]
    for s in (0.25, 0.5, 0.9):
        np.testing.assert_allclose(T.displacement((1 - s) * A + s * B),
                                   (1 - s) * T.displacement(A) + s * T.displacement(B), rtol=0, atol=1e-12)


def test_a_smooth_motion_stays_smooth_on_a_partly_matched_target():
    """Poses blended frame by frame (a bend, twist and turn growing) onto a half-matched tube: every
    vertex's path is as smooth as on the wholly matched tube (largest second difference 0.4x its;
    before 4.4x: the medians' middle pair changed from frame to frame)."""
    full_t, src, pairs = _stretched_tube()
    _, _, half = _stretched_tube(unmatched_half=True)
    frames = np.stack([bend_twist(src[0], s, s) @ rotation([0, 0, 1], 1.5 * s).T for s in np.linspace(0, 1, 40)])

    def jerk(pairs):
        X = Transfer(full_t, pairs, source=src).poses(frames)
        return np.linalg.norm(X[2:] - 2 * X[1:-1] + X[:-2], axis=2).max()

    assert jerk(half) <= 1.5 * jerk(pairs)
