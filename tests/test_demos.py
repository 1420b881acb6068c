"""The built-in demo scenes (dtviewer.demos): files, content, fallback regeneration."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

import dtviewer.demos as demos
from dtviewer.core.gradients import degenerate_faces
from dtviewer.core.markers import load_markers
from dtviewer.core.meshio import bbox_diagonal, load_mesh, validate_mesh
from dtviewer.core.transfer import Transfer
from dtviewer.demos import creature


@pytest.fixture(scope="module")
def scene():
    return demos.load_demo("creature")


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """The demo files as ``python resources/make_demo.py creature`` writes them (into a tmp folder)."""
    out = tmp_path_factory.mktemp("resources")
    spec = importlib.util.spec_from_file_location("make_demo", ROOT / "resources" / "make_demo.py")
    make_demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_demo)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(demos, "RESOURCES", out)
        assert make_demo.main(["creature"]) == 0
    return {key: out / "demo" / "creature" / fname for key, fname in creature.FILES.items()}


def test_list_demos_has_creature_and_unknown_name_is_explained():
    assert "creature" in demos.list_demos()
    with pytest.raises(ValueError, match="unknown demo 'nope'.*creature"):
        demos.load_demo("nope")


def test_resources_equal_a_fresh_generation(regenerated):
    committed = {k: demos.resources_dir("creature") / f for k, f in creature.FILES.items()}
    assert all(p.is_file() for p in committed.values()), "run: python resources/make_demo.py"
    for key in ("source", "target"):
        a, b = load_mesh(committed[key]), load_mesh(regenerated[key])
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_allclose(a.vertices, b.vertices, rtol=0, atol=2e-6)
    with np.load(committed["poses"], allow_pickle=False) as a, \
            np.load(regenerated["poses"], allow_pickle=False) as b:
        assert a["vertices"].dtype == np.float32
        np.testing.assert_allclose(a["vertices"], b["vertices"], rtol=0, atol=1e-5)
        assert a["names"].tolist() == b["names"].tolist()
    ma, mb = (json.loads(p.read_text()) for p in (committed["markers"], regenerated["markers"]))
    assert ma == mb
    assert sum(p.stat().st_size for p in committed.values()) < 2 * 1024 * 1024


def test_scene_paths_and_sizes(scene):
    assert scene.name == "creature"
    for path in (scene.source_path, scene.target_path, scene.poses_path, scene.markers_path):
        assert path.is_file() and path.parent == demos.resources_dir("creature")
    assert 1500 <= scene.source.n_vertices <= 3000
    assert 3000 <= scene.target.n_vertices <= 6000
    assert scene.source.n_vertices != scene.target.n_vertices
    assert scene.source.faces.shape != scene.target.faces.shape   # different connectivity


def _edge_counts(F):
    e = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


def _signed_volume(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


@pytest.mark.parametrize("which", ["source", "target"])
def test_meshes_are_single_closed_manifolds_without_degenerate_triangles(scene, which):
    mesh = getattr(scene, which)
    V, F = mesh.vertices, mesh.faces
    assert validate_mesh(V, F, mesh.path, allow_unreferenced=False) == []
    assert not degenerate_faces(V, F).any()
    n = len(V)
    A = sp.coo_matrix((np.ones(3 * len(F)), (F[:, [0, 1, 2]].ravel(), F[:, [1, 2, 0]].ravel())), shape=(n, n))
    n_comp, _ = connected_components(A, directed=False)
    assert n_comp == 1
    assert (_edge_counts(F) == 2).all()                     # closed, edge-manifold
    assert n - len(_edge_counts(F)) + len(F) == 2           # Euler characteristic of a sphere
    assert _signed_volume(V, F) > 0                         # consistently outward
    # every vertex's one-ring is a single fan (vertex-manifold): #faces around == #distinct neighbours
    nbrs = sp.csr_matrix((np.ones(6 * len(F)), (F[:, [0, 1, 2, 0, 1, 2]].ravel(),
                                                F[:, [1, 2, 0, 2, 0, 1]].ravel())), shape=(n, n))
    nbrs.data[:] = 1
    assert np.array_equal(np.asarray(nbrs.sum(1)).ravel(), np.bincount(F.ravel(), minlength=n))


def test_rest_poses_are_comparable(scene):
    # same orientation, standing on y = 0, facing +x, symmetric about z = 0
    for mesh in (scene.source, scene.target):
        V = mesh.vertices
        assert abs(V[:, 1].min()) < 0.02 * bbox_diagonal(V)
        assert abs(V[:, 2].max() + V[:, 2].min()) < 0.01 * bbox_diagonal(V)
        assert np.ptp(V[:, 0]) > np.ptp(V[:, 2]) * 3
    src, tgt = scene.source.vertices, scene.target.vertices
    names = scene.markers.names
    s, t = src[scene.markers.source], tgt[scene.markers.target]
    assert names[int(np.argmax(s[:, 0]))] == names[int(np.argmax(t[:, 0]))] == "nose"


def test_markers_are_named_valid_and_anatomically_matched(scene):
    m = scene.markers
    assert 15 <= len(m) <= 30
    assert all(m.names) and len(set(m.names)) == len(m.names)
    m.validate(scene.source.n_vertices, scene.target.n_vertices)
    again = load_markers(scene.markers_path, scene.source.n_vertices, scene.target.n_vertices)
    np.testing.assert_array_equal(again.pairs, m.pairs)
    src, tgt = scene.source.vertices, scene.target.vertices

    def normalized(V, idx):
        lo, hi = V.min(0), V.max(0)
        return (V[idx] - lo) / (hi - lo)

    s, t = normalized(src, m.source), normalized(tgt, m.target)
    # corresponding points sit at similar places of the two bounding boxes...
    assert np.linalg.norm(s - t, axis=1).max() < 0.3
    # ... on the same side of the animal
    side = np.abs(s[:, 2] - 0.5) > 0.15
    assert side.sum() >= 10
    assert np.array_equal(s[side, 2] > 0.5, t[side, 2] > 0.5)
    hooves = [i for i, n in enumerate(m.names) if n.startswith("hoof")]
    assert len(hooves) == 4 and (s[hooves, 1] < 0.02).all() and (t[hooves, 1] < 0.02).all()


def test_pose_sequence_articulates(scene):
    P, V = scene.poses.vertices, scene.source.vertices
    assert P.shape == (len(P), scene.source.n_vertices, 3) and len(P) >= 24
    assert scene.poses.names[0] == "walk-01" and len(set(scene.poses.names)) == len(P)
    diag = bbox_diagonal(V)
    disp = np.linalg.norm(P - V[None], axis=2).max(axis=0)              # (n,) over the sequence
    assert disp.max() > 0.10 * diag
    legs = V[:, 1] < 0.25 * V[:, 1].max()
    body = (np.abs(V[:, 0]) < 0.15) & (V[:, 1] > 0.8)
    assert legs.sum() > 100 and body.sum() > 50
    assert np.median(disp[legs]) > 4 * np.median(disp[body])
    head = V[:, 0] > V[:, 0].max() - 0.15 * np.ptp(V[:, 0])
    assert np.ptp(P[:, head, 1].mean(axis=1)) > 0.02 * diag               # the head nods
    tail = V[:, 0] < V[:, 0].min() + 0.05 * np.ptp(V[:, 0])
    assert np.ptp(P[:, tail, 2].mean(axis=1)) > 0.10 * diag               # the tail wags sideways
    # a seamless loop: last -> first is an ordinary step
    steps = np.linalg.norm(np.diff(P, axis=0), axis=2).max(axis=1)
    wrap = np.linalg.norm(P[0] - P[-1], axis=1).max()
    assert wrap <= 1.5 * steps.max()
    # poses keep the source's faces valid: no triangle collapses
    assert not any(degenerate_faces(p, scene.source.faces).any() for p in P)


def test_identity_transfer_of_the_demo_poses_is_exact(scene):
    T = Transfer(scene.source, None, source=scene.source)
    diag = bbox_diagonal(scene.source.vertices)
    for pose in scene.poses.vertices[::3]:
        assert np.abs(T.pose(pose) - pose).max() < 1e-9 * diag


def test_load_demo_regenerates_into_the_cache_when_resources_are_missing(tmp_path, monkeypatch, scene):
    monkeypatch.setattr(demos, "RESOURCES", tmp_path / "no-resources")
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "cache"))
    fresh = demos.load_demo("creature")
    cache = demos.cache_dir("creature")
    assert cache.parent == tmp_path / "cache" / "demo" and cache.name.startswith(f"creature-v{creature.VERSION}-")
    assert fresh.source_path.parent == cache and fresh.markers_path.is_file()
    np.testing.assert_array_equal(fresh.source.faces, scene.source.faces)
    np.testing.assert_allclose(fresh.target.vertices, scene.target.vertices, atol=2e-6)
    np.testing.assert_allclose(fresh.poses.vertices, scene.poses.vertices, atol=1e-5)
    np.testing.assert_array_equal(fresh.markers.pairs, scene.markers.pairs)
    # the second load reads the cache instead of generating again
    monkeypatch.setattr(creature, "build", lambda outdir: pytest.fail("regenerated a cached demo"))
    again = demos.load_demo("creature")
    np.testing.assert_array_equal(again.target.faces, fresh.target.faces)


def test_the_demo_solves_well_with_the_preset_markers(scene):
    """Press Solve on the demo: the map covers both meshes and the camel walks like the pony."""
    correspondence = pytest.importorskip("dtviewer.core.correspondence")
    corr = correspondence.correspond(scene.source, scene.target, scene.markers)
    report = corr.report
    assert report["source_coverage"] > 0.95 and report["target_coverage"] > 0.99
    assert report["mean_distance_pct"] < 0.5 and report["max_distance_pct"] < 3.0
    T = Transfer(scene.target, corr.pairs, source=scene.source)
    # the source at rest transfers to the target reference itself (all gradients are identities)
    np.testing.assert_allclose(T.pose(scene.source.vertices), scene.target.vertices, rtol=0,
                               atol=1e-9 * bbox_diagonal(scene.target.vertices))
    # in a walk frame, each marker on the camel moves like its twin on the pony (same direction)
    ratio = bbox_diagonal(scene.target.vertices) / bbox_diagonal(scene.source.vertices)
    m = scene.markers
    for frame in (4, 12, 20):
        pose = scene.poses.vertices[frame]
        out = T.pose(pose)
        ds = (pose[m.source] - scene.source.vertices[m.source]) * ratio
        dt = out[m.target] - scene.target.vertices[m.target]
        moving = np.linalg.norm(ds, axis=1) > 0.03 * bbox_diagonal(scene.target.vertices)
        assert moving.sum() >= 5
        cos = np.einsum("ij,ij->i", ds[moving], dt[moving]) / (
            np.linalg.norm(ds[moving], axis=1) * np.linalg.norm(dt[moving], axis=1))
        assert np.median(cos) > 0.9 and cos.min() > 0.5, dict(zip(np.array(m.names)[moving], cos.round(2)))
        assert not degenerate_faces(out, scene.target.faces).any()


def test_an_unwritable_cache_is_reported(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setattr(demos, "RESOURCES", tmp_path / "no-resources")
    monkeypatch.setenv("DTVIEWER_CACHE", str(blocker / "cache"))
    with pytest.raises(demos.DemoError, match="DTVIEWER_CACHE"):
        demos.load_demo("creature")
