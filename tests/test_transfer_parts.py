"""A target of several parts (connected components: eyes, teeth, a prop) moves each part with the
source region it maps to.  Before, every part followed the whole source's centroid: two parts
moving against each other came out moving together (relative motion 2 came out as 0.18)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import Mesh, bbox_diagonal
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder, rotation


def two_parts():
    V, F = cylinder(12, 8)
    W = V + [3.0, 0.0, 0.0]
    return Mesh(np.vstack([V, W]), np.vstack([F, F + len(V)])), len(V)


def pose(mesh, n, lift=2.0):
    """The first part bent, the second lifted by ``lift`` (parts moving against each other)."""
    P = mesh.vertices.copy()
    P[:n] = bend_twist(P[:n], 0.4, 0.2)
    P[n:] += [0.0, lift, 0.0]
    return P


@pytest.mark.parametrize("many", [False, True])
def test_each_part_of_a_self_transfer_lands_where_the_pose_puts_it(many):
    mesh, n = two_parts()
    T = Transfer(mesh, None, source=mesh)
    P = pose(mesh, n)
    X = T.poses(np.stack([P] * 20))[0] if many else T.pose(P)      # batched and single placement
    # gradients fix each part up to a translation; each part's follows its own source region
    assert np.abs(X - P).max() <= 1e-9 * bbox_diagonal(mesh.vertices)


def test_a_part_follows_the_source_region_it_maps_to_on_a_partial_map():
    """Partly matched: the second part's pairs cover half of it, the rest keeps its shape; it still
    follows its own pairs' source triangles (the median rule), not the first part's."""
    mesh, n = two_parts()
    m = len(mesh.faces) // 2
    keep = np.r_[np.arange(m), m + np.arange(m // 2)]            # half of the second part unmatched
    pairs = np.stack([keep, keep], axis=1)
    T = Transfer(mesh, pairs, source=mesh, unmatched_weight=0.1)
    P = mesh.vertices.copy()
    P[n:] += [0.0, 2.0, 0.0]                                     # the second part lifted, unbent
    X = T.pose(P)
    assert np.abs(X - P).max() <= 1e-9 * bbox_diagonal(mesh.vertices)


def test_one_part_targets_keep_the_centroid_rule_bit_for_bit():
    """A target of one part has no per-part rule: the same numbers as the global one."""
    V, F = cylinder(12, 8)
    mesh = Mesh(V, F)
    T = Transfer(mesh, None, source=mesh)
    assert not T._placement
    P = bend_twist(V, 0.4, 0.2) + [0.3, -0.2, 0.1]
    X = T.pose(P)
    d = T.displacement(P)
    assert d.shape == (3,)
    np.testing.assert_allclose(X.mean(axis=0) - V.mean(axis=0), d, rtol=0, atol=1e-12)


def body_and_prop():
    """A cylinder (the body, wholly matched by the map) and a small tetrahedron beside it (a prop
    the map does not reach): ``(target, body alone, body vertex count, pairs)``."""
    V, F = cylinder(12, 8)
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 0.1 + [1.5, 0.4, -0.2]
    tf = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]) + len(V)
    target = Mesh(np.vstack([V, tet]), np.vstack([F, tf]))
    pairs = np.stack([np.arange(len(F))] * 2, axis=1)
    return target, Mesh(V, F), len(V), pairs


@pytest.mark.parametrize("anchor", ["none", "centroid", "vertex:5"])
@pytest.mark.parametrize("many", [False, True])
def test_an_unreached_prop_does_not_move_the_wholly_matched_body(anchor, many):
    """A prop the map does not reach (4 unmatched triangles of another part) leaves the body placed
    as without it: before, any unmatched triangle switched the whole target to the median rule, and
    with ``--anchor none`` the body's centroid moved (3 % of the diagonal on camel + a prop)."""
    target, body, n, pairs = body_and_prop()
    P = bend_twist(body.vertices, 0.5, 0.3) + [0.3, -0.2, 0.1]
    with_prop = Transfer(target, pairs, source=body, anchor=anchor, unmatched_weight=0.1)
    alone = Transfer(body, pairs, source=body, anchor=anchor)
    assert with_prop._partial and with_prop._part_lambda[0] == 1.0   # the body: the centroid rule
    X = with_prop.poses(np.stack([P] * 20))[0] if many else with_prop.pose(P)
    want = alone.poses(np.stack([P] * 20))[0] if many else alone.pose(P)
    diag = bbox_diagonal(target.vertices)
    assert np.abs(X[:n] - want).max() <= 1e-9 * diag
    prop, ref = X[n:], target.vertices[n:]
    # the prop keeps its shape (its identity term; turned as the body under it turns)
    pc, rc = prop - prop.mean(0), ref - ref.mean(0)
    U, _, Wt = np.linalg.svd(rc.T @ pc)
    assert np.abs(pc - rc @ (U @ Wt)).max() <= 1e-9 * diag
    # ... and follows the body: a rigid motion of the body carries it rigidly, turned too (before,
    # with --anchor none, it stayed at its reference while the body moved; then it was not turned)
    R = rotation([0.2, 1.0, 0.3], 0.7)
    Xr = with_prop.pose(body.vertices @ R.T + [0.3, -0.2, 0.1])
    t = Xr[0] - R @ target.vertices[0]
    assert np.abs(Xr[:n] - (body.vertices @ R.T + t)).max() <= 1e-9 * diag
    assert np.abs(Xr[n:] - (ref @ R.T + t)).max() <= 1e-9 * diag


def test_a_partly_matched_part_follows_the_wholly_matched_one():
    """Two parts, the second half unmatched: the first, wholly matched (and the larger of equal
    ones), takes the anchor rule (none: its centroid stays); the second follows it with its own
    motion against it (here none: it stays where the first one's placement puts the pose)."""
    mesh, n = two_parts()
    m = len(mesh.faces) // 2
    keep = np.r_[np.arange(m), m + np.arange(m // 2)]
    T = Transfer(mesh, np.stack([keep, keep], axis=1), source=mesh, unmatched_weight=0.1, anchor="none")
    assert T._placement and T._root == 0 and list(T._part_lambda) == [1.0, 0.0]
    P = mesh.vertices.copy()
    P[:n] = bend_twist(P[:n], 0.4, 0.2)
    X = T.pose(P)
    first = Transfer(Mesh(mesh.vertices[:n], mesh.faces[:m]), None, source=Mesh(mesh.vertices[:n], mesh.faces[:m]),
                     anchor="none").pose(P[:n])
    assert np.abs(X[:n] - first).max() <= 1e-9 * bbox_diagonal(mesh.vertices)
    assert np.abs(X[n:] - (P[n:] + X[0] - P[0])).max() <= 1e-9 * bbox_diagonal(mesh.vertices)
