"""The check's measurement is a property of the meshes and markers: the thresholds only judge it.

A hinge bent anywhere along a tube (also exactly at its middle, where the markers split evenly
across the joint) is reported with the angle of the bend.
"""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.check import (CONSENSUS_BANDWIDTH_DEG, check_neutral, consensus_rotation,
                                 pairwise_angles_deg, rotation_angle_deg)
from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh

from meshes import rotation

LENGTH, RADIUS, AROUND, RINGS = 6.0, 0.5, 24, 61


def tube() -> Mesh:
    """A closed tube along z (length 6, radius 0.5), ``RINGS`` rings of ``AROUND`` vertices, capped."""
    a = 2 * np.pi * np.arange(AROUND) / AROUND
    z = np.linspace(0.0, LENGTH, RINGS)
    V = np.stack([RADIUS * np.cos(a)[None].repeat(RINGS, 0), RADIUS * np.sin(a)[None].repeat(RINGS, 0),
                  z[:, None].repeat(AROUND, 1)], axis=-1).reshape(-1, 3)
    F = []
    for i in range(RINGS - 1):
        for j in range(AROUND):
            p, q = i * AROUND + j, i * AROUND + (j + 1) % AROUND
            F += [[p, q, q + AROUND], [p, q + AROUND, p + AROUND]]
    bottom, top = len(V), len(V) + 1
    for j in range(AROUND):
        F += [[bottom, (j + 1) % AROUND, j],
              [top, (RINGS - 1) * AROUND + j, (RINGS - 1) * AROUND + (j + 1) % AROUND]]
    return Mesh(np.vstack([V, [[0, 0, 0], [0, 0, LENGTH]]]), np.array(F))


def bent(mesh: Mesh, degrees: float, at: float, width: float = 0.6) -> Mesh:
    """``mesh`` with everything above ``z = at * LENGTH`` turned by ``degrees`` about the x axis
    through the hinge (blended over ``width``): the part past the joint is rigidly turned."""
    V = mesh.vertices
    z0 = at * LENGTH
    ang = np.radians(degrees) * np.clip((V[:, 2] - (z0 - width / 2)) / width, 0.0, 1.0)
    out = V.copy()
    out[:, 1] = np.cos(ang) * V[:, 1] - np.sin(ang) * (V[:, 2] - z0)
    out[:, 2] = np.sin(ang) * V[:, 1] + np.cos(ang) * (V[:, 2] - z0) + z0
    return Mesh(out, mesh.faces)


def tube_markers() -> Markers:
    """16 rings of 4 markers evenly along the tube (each vertex to itself)."""
    rings = np.linspace(2, RINGS - 3, 16).round().astype(int)
    idx = np.array([r * AROUND + j for r in rings for j in range(0, AROUND, AROUND // 4)])
    return Markers(np.stack([idx, idx], axis=1))


@pytest.fixture(scope="module")
def straight():
    return tube()


@pytest.mark.parametrize("at", [0.25, 0.5, 0.75])
@pytest.mark.parametrize("degrees", [30.0, 60.0, 90.0])
def test_hinge_reported_with_its_angle_anywhere(straight, degrees, at):
    """Before, a bend exactly at the middle read half its angle (60 degrees: 30.0, comparable),
    since a least-squares alignment lands halfway between the two halves."""
    target = bent(straight, degrees, at)
    markers = tube_markers()
    r = check_neutral(straight, target, markers, preset="body")
    assert abs(r.score - degrees) < 3.5, r.score
    # the verdict is the measurement against the threshold, and flips there
    below = check_neutral(straight, target, markers, preset="body", threshold_deg=r.score - 1.0)
    above = check_neutral(straight, target, markers, preset="body", threshold_deg=r.score + 1.0)
    assert not below.comparable and below.reasons == ["rotation"] and below.regions
    assert above.comparable and not above.regions
    for other in (below, above):
        assert abs(other.score - r.score) < 1e-9
        np.testing.assert_allclose(other.marker_angles, r.marker_angles, rtol=0, atol=1e-9)
    # the region reported is the turned part (the shorter one; at the middle, either half)
    worst = below.regions[0]
    z = straight.vertices[worst["source_vertices"], 2]
    side = np.median(z) > at * LENGTH
    if at < 0.5:
        assert not side
    elif at > 0.5:
        assert side
    assert abs(worst["angle_deg"] - degrees) < 3.5


def test_hinge_measure_invariant_to_placement(straight):
    """The measurement does not depend on how the target lies in space or on its size."""
    target = bent(straight, 60.0, 0.5)
    markers = tube_markers()
    base = check_neutral(straight, target, markers, preset="body")
    R = rotation([0.3, -1.0, 0.5], 1.1)
    moved = Mesh(2.5 * target.vertices @ R.T + [1.0, -2.0, 3.0], target.faces)
    r = check_neutral(straight, moved, markers, preset="body")
    assert abs(r.score - base.score) < 1e-6


def test_consensus_rotation_is_a_mode_not_a_mean():
    """Two equal clusters of rotations 60 degrees apart: the consensus is one of them (the
    least-squares mean lies halfway, 30 degrees from both)."""
    rng = np.random.default_rng(3)
    a = rotation([0.2, 0.9, -0.4], 0.7)
    b = rotation([1.0, 0.0, 0.0], np.radians(60.0)) @ a
    R = np.stack([a] * 10 + [b] * 10)[rng.permutation(20)]
    ref, w = consensus_rotation(R)
    to_a = float(rotation_angle_deg(ref @ a.T))
    to_b = float(rotation_angle_deg(ref @ b.T))
    assert min(to_a, to_b) < 1e-5 and abs(max(to_a, to_b) - 60.0) < 1e-5
    near = pairwise_angles_deg(np.stack([ref, *R]))[0, 1:] < 1e-5
    assert near.sum() == 10 and np.allclose(w[near], 1.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(w[~near], np.exp(-(60.0 / CONSENSUS_BANDWIDTH_DEG) ** 2), rtol=1e-4)


# ---------------------------------------------------------------------------
# real data (read in place; skipped when absent outside CI)

THRESHOLDS = (5.0, 10.0, 15.0, 20.0, 25.0, 35.0, 60.0)


def test_paper_pair_score_independent_of_threshold(horse, camel, horse_camel_markers):
    """Before, the unmodified horse and camel read 21.3 deg at threshold 5, 35.0 at 10, 50.3 at 15
    and 24.1 at 20 (the refit on the points below half the threshold)."""
    base = check_neutral(horse, camel, horse_camel_markers)
    assert base.comparable and base.score < base.threshold           # the paper's pair: comparable
    for t in THRESHOLDS:
        r = check_neutral(horse, camel, horse_camel_markers, threshold_deg=t)
        assert abs(r.score - base.score) < 1e-9, (t, r.score, base.score)
        np.testing.assert_allclose(r.marker_angles, base.marker_angles, rtol=0, atol=1e-9)
        assert r.comparable == (base.score <= t)
        assert all(reg["angle_deg"] > t for reg in r.regions)
