"""Partial maps: target triangles the source does not reach (a face mask driving a whole head)."""

from __future__ import annotations

import numpy as np
import pytest

import partial_head as ph
from test_transfer import _full_solution
from dtviewer.core.correspondence import triangle_map
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import UNMATCHED_WEIGHT, Transfer, TransferError, transfer


@pytest.fixture(scope="module")
def same():
    """The mask cut from the head (source), the whole head (target), the mask's own triangles as map."""
    V, F, D = ph.head(4)
    keep = ph.mask_faces(F, D)
    Vm, Fm, idx = ph.cut(V, F, keep)
    pairs = np.stack([np.arange(len(Fm)), np.flatnonzero(keep)], 1)
    return dict(V=V, F=F, D=D, source=(Vm, Fm), idx=idx, pairs=pairs)


@pytest.fixture(scope="module")
def remeshed(same):
    """The same mask onto another triangulation of the head (4x the triangles), map by closest triangles."""
    Vt, Ft, Dt = ph.head(5, rotation=ph._rotation([0.3, 1.0, 0.2], 0.5))
    Vm, Fm = same["source"]
    pairs = triangle_map(Vm, Fm, Vt, Ft, 0.05 * bbox_diagonal(Vt))
    return dict(V=Vt, F=Ft, D=Dt, pairs=pairs)


def _groups(F, pairs, n):
    """inner (matched, >= 3 edges from the border), band (<= 2 edges), outer (unmatched, >= 3 edges)."""
    matched = np.zeros(len(F), bool)
    matched[pairs[:, 1]] = True
    hops = ph.ring_distance(F, ph.border_vertices(F, matched), n)
    in_matched = np.zeros(n, bool)
    in_matched[F[matched].ravel()] = True
    return in_matched & (hops >= 3), hops <= 2, ~in_matched & (hops >= 3)


def test_unmatched_triangles_are_regularized_by_default(same):
    assert UNMATCHED_WEIGHT > 0
    T = Transfer((same["V"], same["F"]), same["pairs"], source=same["source"])
    assert T.unmatched_weight == UNMATCHED_WEIGHT
    keep = np.zeros(len(same["F"]), bool)
    keep[same["pairs"][:, 1]] = True
    np.testing.assert_array_equal(T.unmatched, np.flatnonzero(~keep))


def test_mask_onto_the_whole_head_gives_the_posed_head(same):
    """Same geometry, poses deforming only the masked part: the answer is the posed whole head, exactly,
    in the mask, across its border and on the rest of the head."""
    V, F, D = same["V"], same["F"], same["D"]
    diag = bbox_diagonal(V)
    T = Transfer((V, F), same["pairs"], source=same["source"])
    inner, band, outer = _groups(F, same["pairs"], len(V))
    for name in ph.POSES:
        answer = ph.pose(V, D, name)
        assert np.abs(answer - V).max() > 0.01 * diag        # the pose really moves the face
        assert np.abs(answer[~inner] - V[~inner]).max() == 0  # ... and only the mask's inside
        err = np.linalg.norm(T.pose(answer[same["idx"]]) - answer, axis=1)
        assert err.max() <= 1e-9 * diag, name
        assert err[band].mean() <= err[inner].mean() + 1e-12 * diag


def test_before_partial_maps_the_same_pair_was_wrong(same):
    """w_u = 0 (the system before): the head outside the mask got no equation and the placement
    followed the whole mask's centroid: errors of percents of the head."""
    V, F, D = same["V"], same["F"], same["D"]
    T = Transfer((V, F), same["pairs"], source=same["source"], unmatched_weight=0.0)
    answer = ph.pose(V, D, "jaw_open")
    err = np.linalg.norm(T.pose(answer[same["idx"]]) - answer, axis=1)
    assert err.max() > 0.01 * bbox_diagonal(V)


def test_remeshed_head_equals_the_posed_head_outside_a_band_without_a_seam(same, remeshed):
    """Other triangulation of the head: the map is approximate near the border and the mask's inside is
    resampled, so the answer holds to a tolerance; the border band is no worse than the inside."""
    V, F, D = remeshed["V"], remeshed["F"], remeshed["D"]
    diag = bbox_diagonal(V)
    inner, band, outer = _groups(F, remeshed["pairs"], len(V))
    assert 0.3 < len(np.unique(remeshed["pairs"][:, 1])) / len(F) < 0.6
    T = Transfer((V, F), remeshed["pairs"], source=same["source"])
    T0 = Transfer((V, F), remeshed["pairs"], source=same["source"], unmatched_weight=0.0)
    Vs, Ds = same["V"], same["D"]
    for name in ph.POSES:
        answer = ph.pose(V, D, name)
        P = ph.pose(Vs, Ds, name)[same["idx"]]
        err = np.linalg.norm(T.pose(P) - answer, axis=1)
        assert err[band].mean() <= err[inner].mean(), name
        assert err[outer].max() <= 1e-3 * diag, name          # the rest of the head keeps its place
        moved = np.linalg.norm(answer - V, axis=1).max()
        assert err.max() < 0.2 * moved, name                  # far better than leaving the head undeformed
        before = np.linalg.norm(T0.pose(P) - answer, axis=1)
        assert before[outer].max() > 10 * err[outer].max()    # w_u = 0 misplaced the unmatched head


def test_elimination_stays_exact_with_the_identity_rows(same, remeshed):
    V, F = remeshed["V"], remeshed["F"]
    for w in (0.01, UNMATCHED_WEIGHT, 10.0):
        T = Transfer((V, F), remeshed["pairs"], source=same["source"], unmatched_weight=w)
        A, _ = T.full_system()
        assert A.shape[0] == 3 * (len(T.pairs) + len(T.unmatched))
        P = ph.pose(same["V"], same["D"], "jaw_open")[same["idx"]]
        S, d = T.gradients(P), T.displacement(P)
        X = T.solve(S, displacement=d)
        np.testing.assert_allclose(X, _full_solution(T, S, d), rtol=0, atol=1e-9 * bbox_diagonal(V))
        np.testing.assert_allclose(T.pose(P), X, rtol=0, atol=1e-10 * bbox_diagonal(V))


def test_factorized_once_poses_change_only_the_right_hand_side(same):
    T = Transfer((same["V"], same["F"]), same["pairs"], source=same["source"])
    factor, const = T._factor, T._rhs_constant.copy()
    for name in ph.POSES:
        T.pose(ph.pose(same["V"], same["D"], name)[same["idx"]])
    assert T._factor is factor
    np.testing.assert_array_equal(T._rhs_constant, const)


def test_identity_pose_and_rigid_motion_of_the_mask(same):
    """The mask at rest gives the head back; the mask translated moves the whole head with it."""
    V, F = same["V"], same["F"]
    Vm, _ = same["source"]
    T = Transfer((V, F), same["pairs"], source=same["source"])
    diag = bbox_diagonal(V)
    np.testing.assert_allclose(T.pose(Vm), V, rtol=0, atol=1e-9 * diag)
    shift = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(T.pose(Vm + shift), V + shift, rtol=0, atol=1e-9 * diag)
    # a smaller target head: the shift scales with the matched regions' size ratio
    Ts = Transfer((0.5 * V, F), same["pairs"], source=same["source"])
    np.testing.assert_allclose(Ts.pose(Vm + shift), 0.5 * V + 0.5 * shift, rtol=0, atol=1e-9 * diag)


def test_anchor_modes_on_a_partial_map(same):
    V, F, D = same["V"], same["F"], same["D"]
    P = ph.pose(V, D, "jaw_open")[same["idx"]] + [0.2, 0, 0]
    X = transfer(same["source"], P, (V, F), same["pairs"], anchor="vertex:0")
    assert np.abs(X[0] - V[0]).max() <= 1e-12
    answer = ph.pose(V, D, "jaw_open")
    np.testing.assert_allclose(X, answer, rtol=0, atol=1e-9)     # vertex 0 is on the back of the head
    Xn = transfer(same["source"], P, (V, F), same["pairs"], anchor="none")
    tf = F[same["pairs"][:, 1]]
    np.testing.assert_allclose(Xn[tf].mean(axis=1).mean(0), V[tf].mean(axis=1).mean(0), atol=1e-12)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "x"])
def test_bad_unmatched_weight_is_refused(same, bad):
    with pytest.raises(TransferError, match="unmatched weight"):
        Transfer((same["V"], same["F"]), same["pairs"], source=same["source"], unmatched_weight=bad)


def test_weight_zero_is_the_system_before(same):
    """w_u = 0: no identity rows, whole-mesh centroid placement; vertices only unmatched triangles use
    stay at their reference position plus the anchor's translation."""
    V, F, D = same["V"], same["F"], same["D"]
    T = Transfer((V, F), same["pairs"], source=same["source"], unmatched_weight=0.0)
    assert T.full_system()[0].shape[0] == 3 * len(T.pairs) and T._rhs_constant is None
    P = ph.pose(V, D, "brow_raise")[same["idx"]]
    X = T.pose(P)
    d = T.displacement(P)
    Vm = same["source"][0]
    np.testing.assert_allclose(d, bbox_diagonal(V) / bbox_diagonal(Vm) * (P.mean(0) - Vm.mean(0)))
    inside = np.zeros(len(V), bool)
    inside[F[same["pairs"][:, 1]].ravel()] = True
    np.testing.assert_allclose(X[~inside], V[~inside] + d, atol=1e-12)


def test_full_coverage_is_unchanged_on_horse_and_camel(horse, camel, horse_camel_markers, horse_poses):
    from dtviewer.core.correspondence import correspond

    corr = correspond(horse, camel, horse_camel_markers)
    T = Transfer(camel, corr.pairs, source=horse)
    T0 = Transfer(camel, corr.pairs, source=horse, unmatched_weight=0.0)
    assert len(T.unmatched) == 0 and T._rhs_constant is None
    diag = bbox_diagonal(camel.vertices)
    for P in horse_poses.vertices[[0, 3, 7, 9]]:
        np.testing.assert_allclose(T.pose(P), T0.pose(P), rtol=0, atol=1e-9 * diag)


def test_full_coverage_is_unchanged_on_the_creature_demo():
    from dtviewer.core.correspondence import correspond
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    corr = correspond(scene.source, scene.target, scene.markers)
    T = Transfer(scene.target, corr.pairs, source=scene.source)
    T0 = Transfer(scene.target, corr.pairs, source=scene.source, unmatched_weight=0.0)
    assert len(T.unmatched) == 0
    diag = bbox_diagonal(scene.target.vertices)
    for P in scene.poses.vertices[[3, 11, 20, 27]]:
        np.testing.assert_allclose(T.pose(P), T0.pose(P), rtol=0, atol=1e-9 * diag)
