"""Judging a correspondence: fit per vertex and triangle, worst regions named after markers, a
verdict in words with a warning when many triangles are flipped."""

from __future__ import annotations

import numpy as np

from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh, bbox_diagonal
from dtviewer.core.quality import LIMITS, fit_details, verdict
from meshes import grid


def _sheet(nx=12, ny=10):
    V, F = grid(nx, ny)
    return Mesh(V, F, name="sheet")


def _identity_pairs(mesh):
    idx = np.arange(len(mesh.faces))
    return np.stack([idx, idx], axis=1)


def test_a_perfect_fit_is_zero_everywhere_and_good():
    m = _sheet()
    fit = fit_details(m, m, m.vertices, _identity_pairs(m))
    np.testing.assert_allclose(fit.source_distance, 0.0, atol=1e-12)
    np.testing.assert_allclose(fit.target_distance, 0.0, atol=1e-12)
    assert not fit.flipped.any() and fit.regions == []
    assert fit.diagonal == bbox_diagonal(m.vertices)
    report = {"flipped": 0, "p95_distance_pct": 0.0, "source_coverage": 1.0, "target_coverage": 1.0}
    assert verdict(report, len(m.faces), fit.regions, whole_target=True) == \
        ("good", "good: 100 % covered, fit within 0 % of the size")


def test_a_lifted_and_flipped_patch_is_found_named_after_its_marker_and_measured():
    m = _sheet()
    X = m.vertices.copy()
    corner = (X[:, 0] < 0.5) & (X[:, 1] < 0.4)        # a patch at the corner, lifted off the sheet
    X[corner, 2] = 0.2
    faces = np.flatnonzero(corner[m.faces].all(axis=1))
    F = m.faces.copy()
    F[faces] = F[faces][:, ::-1]                       # and turned over
    src = Mesh(m.vertices, F, name="src")
    diag = bbox_diagonal(m.vertices)
    fit = fit_details(src, m, X, _identity_pairs(m),
                      Markers(np.array([[int(np.flatnonzero(corner)[0]), 0], [int(len(X) - 1), 1]]),
                              names=["left hoof", "tail"]))
    np.testing.assert_allclose(fit.source_distance[corner], 0.2, atol=1e-9)
    np.testing.assert_allclose(fit.source_distance_pct[corner], 0.2 / diag * 100, atol=1e-9)
    assert np.array_equal(np.flatnonzero(fit.flipped), faces)
    assert len(fit.regions) == 1
    reg = fit.regions[0]
    assert reg["name"] == "near left hoof" and reg["flipped"] == len(faces)
    assert set(reg["source_vertices"]) >= set(np.flatnonzero(corner))


def test_a_region_near_an_unnamed_marker_is_named_by_its_number():
    """Markers from a .cons file have no names: the region is near "marker 1" (its row), where it
    was only its place in the bounding box ("-x -y")."""
    m = _sheet()
    X = m.vertices.copy()
    corner = (X[:, 0] < 0.5) & (X[:, 1] < 0.4)
    X[corner, 2] = 0.2
    far = int(len(X) - 1)
    fit = fit_details(m, m, X, _identity_pairs(m),
                      Markers(np.array([[far, 1], [int(np.flatnonzero(corner)[0]), 0]]), names=["", ""]))
    assert [r["name"] for r in fit.regions] == ["near marker 1"]
    assert fit.regions[0]["place"] != fit.regions[0]["name"]


def test_many_flipped_triangles_are_a_warning_in_words():
    n = 10_000
    report = {"flipped": 1_769, "p95_distance_pct": 0.3, "source_coverage": 1.0, "target_coverage": 1.0}
    level, text = verdict(report, n, [{"name": "near left ear"}, {"name": "near forelock"}], whole_target=True)
    assert level == "poor" and text == ("poor: 18 % of the triangles are flipped -- add markers near left ear, "
                                        "forelock, then solve again")
    report["flipped"] = int(0.05 * n)                  # between the two limits: check
    level, text = verdict(report, n, None, whole_target=True)
    assert level == "check" and text.startswith("check: 5.0 % of the triangles are flipped")
    assert "add markers near the regions listed" in text
    report["flipped"] = int(LIMITS["flipped_share"][0] * n)
    assert verdict(report, n, None, whole_target=True)[0] == "good"


def test_a_partial_map_is_said_not_failed():
    report = {"flipped": 0, "p95_distance_pct": 0.1, "source_coverage": 1.0, "target_coverage": 0.29}
    level, text = verdict(report, 100, None, whole_target=False)
    assert level == "good" and "71 % of the target is not reached by the source" in text
    level, _ = verdict(report, 100, None, whole_target=True)
    assert level == "poor"
