"""Neutral-pose comparability check (dtviewer.core.check)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.core.check import (DEFAULT_THRESHOLD_DEG, CheckError, NeutralCheck, check_neutral,
                                 farthest_point_sample, kabsch_batch, rotation_angle_deg)
from dtviewer.core.gradients import frames, inverse_frames
from dtviewer.core.markers import MarkerError, Markers
from dtviewer.core.meshio import Mesh, PoseSequence

import facelike
from meshes import rotation


def self_markers(vertices: np.ndarray, k: int = 150) -> Markers:
    """A farthest-point spread of ``k`` vertices, each mapped to itself."""
    idx = farthest_point_sample(vertices, k)
    return Markers(np.stack([idx, idx], axis=1))


def posed(horse, horse_poses, k: int) -> Mesh:
    """Horse pose ``horse-{k:02d}`` as a mesh (k is 1-based)."""
    return Mesh(horse_poses.vertices[k - 1], horse.faces, name=horse_poses.names[k - 1])


def moved_vertices(reference: Mesh, pose: np.ndarray) -> np.ndarray:
    """Ground truth (independent of the check): per-vertex rotation angle (degrees) of the
    pose relative to the rotation of the torso, from the per-triangle deformation gradients
    of the known identity correspondence (polar rotation, averaged over incident triangles).

    The torso is the set of vertices within 0.15 bounding-box diagonals of the centroid.
    """
    V0 = reference.vertices
    torso = np.linalg.norm(V0 - V0.mean(0), axis=1) < 0.15 * np.linalg.norm(np.ptp(V0, axis=0))
    R0 = kabsch_batch(V0[torso][None], pose[torso][None])[0]
    G = frames(pose, reference.faces) @ inverse_frames(frames(V0, reference.faces))
    U, _, Vt = np.linalg.svd(G)
    ang = rotation_angle_deg((U @ Vt) @ R0.T)
    total = np.zeros(len(V0))
    count = np.zeros(len(V0))
    for c in range(3):
        np.add.at(total, reference.faces[:, c], ang)
        np.add.at(count, reference.faces[:, c], 1)
    return total / np.maximum(count, 1)


def region_mask(result, n: int, key: str = "source_vertices") -> np.ndarray:
    mask = np.zeros(n, bool)
    for r in result.regions:
        mask[r[key]] = True
    return mask


# ---------------------------------------------------------------------------
# real data


def test_horse_camel_comparable(horse, camel, horse_camel_markers):
    r = check_neutral(horse, camel, horse_camel_markers)
    assert r.comparable
    assert r.threshold == DEFAULT_THRESHOLD_DEG
    # measured 30.1 deg against the rotation most of the body shares (21.5 against the least-squares
    # alignment, which halves a difference between two halves): under the threshold, far from zero
    # (different characters)
    assert 5.0 < r.score < 0.9 * r.threshold
    assert r.regions == []
    assert len(r.marker_angles) == len(horse_camel_markers)
    assert r.best_source_pose is None


def test_invariant_to_similarity_of_either_mesh(horse, camel, horse_camel_markers):
    base = check_neutral(horse, camel, horse_camel_markers)
    R = rotation([1.0, -2.0, 0.5], 2.1)
    moved_t = Mesh(3.7 * camel.vertices @ R.T + [10.0, -4.0, 2.0], camel.faces)
    moved_s = Mesh(0.2 * horse.vertices @ rotation([0, 1, 1], -0.9).T - 5.0, horse.faces)
    for s, t in ((horse, moved_t), (moved_s, camel), (moved_s, moved_t)):
        r = check_neutral(s, t, horse_camel_markers)
        assert abs(r.score - base.score) < 1e-6
        assert np.allclose(r.marker_angles, base.marker_angles, atol=1e-6)


def test_rigid_scaled_copy_is_perfect(horse):
    markers = self_markers(horse.vertices, 107)
    R = rotation([0.3, 1.0, -0.4], 1.3)
    copy = Mesh(2.5 * horse.vertices @ R.T + [1.0, 2.0, 3.0], horse.faces)
    r = check_neutral(horse, copy, markers)
    assert r.comparable and r.regions == []
    assert r.score < 1e-4  # degrees; arccos near 1 limits the precision
    assert r.details["alignment_scale"] == pytest.approx(2.5, rel=1e-12)


def test_anisotropic_stretch_is_comparable(horse):
    markers = self_markers(horse.vertices, 107)
    # a fatter (x 1.4), lower (y 0.85), longer (z 1.3) animal
    stretched = Mesh(horse.vertices * [1.4, 0.85, 1.3], horse.faces)
    r = check_neutral(horse, stretched, markers)
    assert r.comparable and r.regions == []
    assert r.score < 0.5 * r.threshold


@pytest.mark.parametrize("k", [1, 9])
def test_posed_horse_not_comparable_regions_are_the_moved_parts(horse, horse_poses, k):
    target = posed(horse, horse_poses, k)
    r = check_neutral(horse, target, self_markers(horse.vertices))
    assert not r.comparable
    assert r.score > 1.3 * r.threshold
    assert r.regions and all(reg["angle_deg"] > r.threshold for reg in r.regions)
    assert [reg["angle_deg"] for reg in r.regions] == sorted((reg["angle_deg"] for reg in r.regions), reverse=True)
    truth = moved_vertices(horse, target.vertices)
    found = region_mask(r, horse.n_vertices)
    # same topology: a region's target vertices are nearly its source vertices (the
    # geodesic cells differ slightly, as the pose stretches the surface)
    on_target = region_mask(r, horse.n_vertices, "target_vertices")
    assert (found & on_target).sum() / (found | on_target).sum() > 0.9
    # the reported vertices moved (precision), and what moved a lot is reported (recall)
    precision = (truth[found] > 20).mean()
    recall = found[truth > 60].mean()
    print(f"horse-{k:02d}: score {r.score:.1f}, precision {precision:.2f}, recall {recall:.2f}")
    assert precision > 0.8, precision
    assert recall > 0.6, recall
    # the rest of the body (not reported) mostly turned less than the threshold
    assert np.median(truth[~found]) < r.threshold


def test_every_posed_horse_fails(horse, horse_poses):
    markers = self_markers(horse.vertices, 107)
    check = NeutralCheck(horse, horse, markers)
    assert check.score() == pytest.approx(0.0, abs=1e-4)
    scores = [NeutralCheck(horse, posed(horse, horse_poses, k), markers).score() for k in range(1, 11)]
    assert min(scores) > 1.3 * DEFAULT_THRESHOLD_DEG, scores


@pytest.mark.parametrize("k", [3, 8])
def test_best_source_pose_is_the_target_pose(horse, horse_poses, k):
    target = posed(horse, horse_poses, k)
    r = check_neutral(horse, target, self_markers(horse.vertices, 107), poses=horse_poses)
    assert not r.comparable
    best = r.best_source_pose
    assert best["index"] == k - 1
    assert best["name"] == f"horse-{k:02d}"
    assert best["score"] < 1e-4 and best["comparable"]
    assert len(r.pose_scores) == len(horse_poses)
    others = [s for i, s in enumerate(r.pose_scores) if i != k - 1]
    assert min(others) > r.threshold


def test_dense_path_identity_map_agrees(horse, horse_poses):
    """An identity triangle map is a valid correspondence for same-topology meshes."""
    target = posed(horse, horse_poses, 9)
    markers = self_markers(horse.vertices, 107)
    identity = np.stack([np.arange(horse.n_faces)] * 2, axis=1)
    dense = NeutralCheck(horse, target, markers, identity)
    assert dense.k > len(markers) and dense.density > 3
    r = dense.result()
    assert not r.comparable and r.details["dense"]
    truth = moved_vertices(horse, target.vertices)
    found = region_mask(r, horse.n_vertices)
    assert (truth[found] > 20).mean() > 0.8
    assert found[truth > 60].mean() > 0.6
    same = check_neutral(horse, Mesh(horse.vertices * 1.7, horse.faces), markers, identity)
    assert same.comparable and same.score < 1e-4


def test_horse_camel_with_correspondence(horse, camel, horse_camel_markers):
    correspondence = pytest.importorskip("dtviewer.core.correspondence")
    corr = correspondence.correspond(horse, camel, horse_camel_markers)
    r = check_neutral(horse, camel, horse_camel_markers, corr)
    assert r.details["dense"] and r.details["control_points"] > 3 * len(horse_camel_markers)
    assert r.comparable and r.regions == []


# ---------------------------------------------------------------------------
# synthetic face: an opened jaw


@pytest.fixture(scope="module")
def face():
    V, F = facelike.head()
    return Mesh(V, F, name="closed")


def test_open_jaw_is_flagged_and_the_region_is_the_jaw(face):
    markers = self_markers(face.vertices, 80)
    closed = check_neutral(face, face.copy(), markers)
    assert closed.comparable and closed.score < 1e-4
    opened = Mesh(facelike.open_jaw(face.vertices, 45.0), face.faces, name="open")
    r = check_neutral(face, opened, markers)
    assert not r.comparable
    assert len(r.regions) == 1
    region = r.regions[0]
    assert region["angle_deg"] == pytest.approx(45.0, abs=5.0)
    jaw = facelike.jaw_vertices(face.vertices)
    moving = facelike.jaw_weight(face.vertices) > 0
    got = np.asarray(region["target_vertices"])
    assert moving[got].mean() > 0.95          # the region is in the jaw
    assert np.isin(jaw, got).mean() > 0.8     # and covers most of it
    in_jaw = np.isin(markers.target, jaw)
    assert set(np.flatnonzero(in_jaw)) >= set(region["markers"]) - set(np.flatnonzero(moving[markers.target]))
    assert "-y" in region["name"] and "+z" in region["name"]  # low and in front


def test_open_jaw_best_pose(face):
    """Among source poses with the jaw opened by 0..50 deg, the 30-deg one matches a 30-deg target."""
    markers = self_markers(face.vertices, 80)
    angles = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0]
    poses = PoseSequence(np.stack([facelike.open_jaw(face.vertices, a) for a in angles]),
                         [f"jaw-{a:g}" for a in angles], [None] * len(angles))
    target = Mesh(facelike.open_jaw(face.vertices, 30.0) * 2.0, face.faces)
    r = check_neutral(face, target, markers, poses=poses)
    assert r.best_source_pose["index"] == 3 and r.best_source_pose["name"] == "jaw-30"
    assert r.best_source_pose["score"] < 1e-4
    assert np.all(np.diff(r.pose_scores[:4]) < 0) and np.all(np.diff(r.pose_scores[3:]) > 0)


# ---------------------------------------------------------------------------
# results and bad input


def test_to_dict_is_json(face):
    markers = self_markers(face.vertices, 60)
    opened = Mesh(facelike.open_jaw(face.vertices, 50.0), face.faces)
    d = check_neutral(face, opened, markers).to_dict()
    back = json.loads(json.dumps(d))
    assert back == d
    for key in ("comparable", "score", "threshold", "regions", "best_source_pose"):
        assert key in back
    assert back["comparable"] is False and back["best_source_pose"] is None
    assert set(back["regions"][0]) >= {"name", "markers", "source_vertices", "target_vertices", "angle_deg"}


def test_threshold_parameter(face):
    markers = self_markers(face.vertices, 80)
    opened = Mesh(facelike.open_jaw(face.vertices, 20.0), face.faces)
    loose = check_neutral(face, opened, markers)
    strict = check_neutral(face, opened, markers, threshold_deg=10.0)
    assert loose.comparable and not strict.comparable
    assert strict.threshold == 10.0 and strict.regions


def test_bad_input(face):
    few = Markers(np.array([[0, 0], [5, 5], [9, 9]]))
    with pytest.raises(CheckError, match="at least 4"):
        check_neutral(face, face, few)
    with pytest.raises(MarkerError, match="vertices"):
        check_neutral(face, face, Markers(np.array([[0, 0], [1, 1], [2, 2], [10**6, 3]])))
    markers = self_markers(face.vertices, 30)
    with pytest.raises(CheckError, match="poses"):
        check_neutral(face, face, markers, poses=np.zeros((2, 5, 3)))
    with pytest.raises(CheckError, match="triangle"):
        check_neutral(face, face, markers, np.array([[0, face.n_faces + 5]]))
    with pytest.raises(TypeError, match="unknown"):
        check_neutral(face, face, markers, wrong=1)
    with pytest.raises(CheckError, match="threshold"):
        check_neutral(face, face, markers, threshold_deg=0)


def test_chunked_dijkstra_equals_one_call(horse):
    from scipy.sparse.csgraph import dijkstra

    from dtviewer.core.check import DIJKSTRA_CHUNK, dijkstra_rows, edge_graph

    G = edge_graph(horse.vertices, horse.faces)
    sources = np.arange(0, horse.n_vertices, 97)[: 3 * DIJKSTRA_CHUNK + 5]
    cols = np.arange(0, horse.n_vertices, 13)
    for limit in (np.inf, 0.2):
        whole = dijkstra(G, directed=True, indices=sources, limit=limit)[:, cols]
        np.testing.assert_array_equal(dijkstra_rows(G, sources, cols, limit), whole)
