"""The built-in "face" demo (dtviewer.demos.face) and the subspace transfer on it."""

from __future__ import annotations

import json

import numpy as np
import pytest

import dtviewer.demos as demos
from dtviewer.core.align import fit_similarity
from dtviewer.core.gradients import degenerate_faces
from dtviewer.core.meshio import bbox_diagonal, load_mesh
from dtviewer.core.subspace import SubspaceTransfer, build_target_rig, load_target_basis
from dtviewer.core.transfer import Transfer
from dtviewer.demos import face


@pytest.fixture(scope="module")
def scene():
    return demos.load_demo("face")


@pytest.fixture(scope="module")
def rig_file(scene):
    return scene.source_path.parent / face.FILES["rig"]


def test_face_is_listed_and_matches_a_fresh_generation(tmp_path, scene, rig_file):
    assert "face" in demos.list_demos()
    fresh = face.build(tmp_path)
    for key in ("source", "target"):
        a, b = load_mesh(getattr(scene, f"{key}_path")), load_mesh(fresh[key])
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_allclose(a.vertices, b.vertices, rtol=0, atol=2e-6)
    with np.load(scene.poses_path) as a, np.load(fresh["poses"]) as b:
        np.testing.assert_allclose(a["vertices"], b["vertices"], rtol=0, atol=1e-6)
    with np.load(rig_file) as a, np.load(fresh["rig"]) as b:
        for k in ("neutral", "basis", "weights"):
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-9)
    assert json.loads(scene.markers_path.read_text()) == json.loads(fresh["markers"].read_text())


def test_scene_content(scene, rig_file):
    assert len(scene.poses) >= 24
    assert scene.source.n_vertices != scene.target.n_vertices
    assert scene.source.faces.shape != scene.target.faces.shape
    for mesh in (scene.source, scene.target):
        assert not degenerate_faces(mesh.vertices, mesh.faces).any()
    m = scene.markers
    assert len(m) >= 12 and len(set(m.names)) == len(m)
    # markers sit on the same landmark: a similarity takes the source's onto the target's closely
    # (the faces' proportions differ, so not exactly), relative to the size of the marked face
    ps, pt = scene.source.vertices[m.source], scene.target.vertices[m.target]
    sim = fit_similarity(ps, pt)
    size = np.linalg.norm(np.ptp(pt, axis=0))
    assert np.linalg.norm(sim.apply(ps) - pt, axis=1).max() < 0.08 * size
    rig = load_target_basis(rig_file, scene.source)
    assert rig.names == list(face.SHAPES) and rig.K >= 8
    with np.load(rig_file) as z:
        W = z["weights"]
        assert z["frames"].tolist() == scene.poses.names
    assert W.shape == (len(scene.poses), rig.K) and W.min() >= 0 and W.max() <= 1
    assert (W.max(axis=0) > 0.3).all()           # every blendshape is used by the animation
    # each pose is exactly the rig at the animation's weights (stored as float32)
    np.testing.assert_allclose(scene.poses.vertices, rig.evaluate(W), rtol=0, atol=2e-6)
    # every blendshape moves the face, none collapses a triangle
    for X in rig.shapes():
        assert not degenerate_faces(X, scene.source.faces).any()
    assert (np.abs(rig.basis).max(axis=(1, 2)) > 0.02).all()


def test_subspace_on_itself_recovers_the_animation(scene, rig_file):
    rig = load_target_basis(rig_file, scene.source)
    with np.load(rig_file) as z:
        W = z["weights"]
    T = SubspaceTransfer(scene.source, rig, source=scene.source, objective="edge")
    np.testing.assert_allclose(T.weights_many(scene.poses.vertices), W, rtol=0, atol=1e-4)


def test_figure7_workflow_on_the_demo(scene, rig_file):
    """Correspondence from the preset markers, target rig by full transfer, then drive it."""
    correspondence = pytest.importorskip("dtviewer.core.correspondence")
    corr = correspondence.correspond(scene.source, scene.target, scene.markers)
    srig = load_target_basis(rig_file, scene.source)
    trig = build_target_rig(scene.source, srig, scene.target, corr.pairs)
    with np.load(rig_file) as z:
        W = z["weights"]
    figures = {}
    for objective in ("edge", "full"):
        T = SubspaceTransfer(scene.target, trig, corr.pairs, source=scene.source, objective=objective,
                             bounds=(0, 1))
        D = T.weights_many(scene.poses.vertices)
        assert D.min() >= 0 and D.max() <= 1
        figures[objective] = (float(np.abs(D - W).max()), float(np.sqrt(np.mean((D - W) ** 2))))
    print(f"\nface demo, weights recovered on the target (max, rms |d - w|): {figures}")
    assert figures["edge"][0] < 0.1 and figures["edge"][1] < 0.02
    assert figures["full"][0] < 0.05 and figures["full"][1] < 0.012
    # the full form's meshes stay close to the full transfer's
    T = SubspaceTransfer(scene.target, trig, corr.pairs, source=scene.source, objective="full")
    Tf = Transfer(scene.target, corr.pairs, source=scene.source)
    diag = bbox_diagonal(scene.target.vertices)
    for i in (3, 11, 20, 27):
        _, X = T.pose(scene.poses.vertices[i])
        assert np.abs(X - Tf.pose(scene.poses.vertices[i])).max() < 2e-3 * diag


def test_the_demo_is_a_partial_map_and_the_head_keeps_its_shape(scene):
    """The mask covers the face only: the head's back, ears and neck are unmatched, reported as one
    region at the back, and they follow the face without a seam."""
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.gradients import deformation_gradients
    from dtviewer.core.meshio import is_closed_outward

    head = scene.target
    assert not is_closed_outward(head.vertices, head.faces)          # open at the neck
    assert np.ptp(head.vertices[:, 2]) > 2.5 * np.ptp(scene.source.vertices[:, 2])   # a head, not a mask
    corr = correspond(scene.source, head, scene.markers)
    r = corr.report
    assert r["source_coverage"] > 0.99 and 0.5 < r["target_unmatched"] < 0.85
    assert r["target_unmatched_region_count"] == 1 and r["target_unmatched_regions"][0]["name"] == "-z"
    T = Transfer(head, corr.pairs, source=scene.source)
    T0 = Transfer(head, corr.pairs, source=scene.source, unmatched_weight=0.0)
    unmatched = T.unmatched
    assert len(unmatched) == round(r["target_unmatched"] * head.n_faces)
    diag = bbox_diagonal(head.vertices)
    V = head.vertices
    far = (V[:, 2] < np.percentile(V[:, 2], 20)) & (V[:, 1] > np.median(V[:, 1]))   # the back of the skull
    for i in (5, 13):                                   # frames with the jaw open
        P = scene.poses.vertices[i]
        X, X0 = T.pose(P), T0.pose(P)
        # unmatched triangles keep their shape: strained less than half as much as the source's most
        # strained triangle; with no equation for them (w_u = 0) the border tore, straining them more
        # than anything the source does
        source = np.linalg.norm(deformation_gradients(scene.source.vertices, P, scene.source.faces) - np.eye(3),
                                axis=(1, 2)).max()
        G = deformation_gradients(head.vertices, X, head.faces[unmatched]) - np.eye(3)
        G0 = deformation_gradients(head.vertices, X0, head.faces[unmatched]) - np.eye(3)
        worst, worst0 = np.linalg.norm(G, axis=(1, 2)).max(), np.linalg.norm(G0, axis=(1, 2)).max()
        assert worst < 0.5 * source < source < worst0, (i, worst, source, worst0)
        assert not degenerate_faces(X, head.faces).any()
        # the back of the skull keeps its shape (up to a translation)
        B = X[far] - V[far]
        assert np.linalg.norm(B - B.mean(0), axis=1).max() < 0.005 * diag
