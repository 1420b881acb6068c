"""Poses whose vertices are not in the reference's order (an ``.npz`` from another exporter: the
same vertex count, no faces to compare) are said as such, instead of "exported in another unit"
(their edges' median ratio is a chord's to an edge's)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core import meshio
from dtviewer.core.meshio import MeshWarning, load_mesh, load_poses, scrambled_poses

LOOK = "its vertices look out of the reference"


def _said(call):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        out = call()
    return out, [str(w.message) for w in got if issubclass(w.category, MeshWarning)]


def _npz(path, frames, names=None):
    np.savez(path, vertices=np.asarray(frames, np.float64), **({"names": np.array(names)} if names else {}))
    return path


def test_renumbered_npz_pose_is_said_as_out_of_order_not_another_unit(horse, horse_camel_dir, tmp_path):
    ref = load_mesh(horse_camel_dir / "horse-reference.obj")
    pose = load_mesh(horse_camel_dir / "horse-03.obj").vertices
    perm = np.random.default_rng(0).permutation(len(pose))
    path = _npz(tmp_path / "clip.npz", [pose, pose[perm], pose], ["a", "b", "c"])
    seq, said = _said(lambda: load_poses([path], ref))
    assert len(seq) == 3 and len(said) == 1
    assert said[0].startswith(f"{path}: frame 2 of 3 (b): {LOOK}")
    assert "another unit" not in said[0] and "keeping the reference's vertex order" in said[0]
    spread, off = scrambled_poses(seq.vertices, ref)
    assert off.tolist() == [1] and spread[1] > 15 and spread[[0, 2]].max() < 1.4


def test_real_poses_a_unit_and_a_hidden_part_are_not(horse_camel_dir, tmp_path):
    ref = load_mesh(horse_camel_dir / "horse-reference.obj")
    paths = sorted(horse_camel_dir.glob("horse-0*.obj"))
    seq, said = _said(lambda: load_poses(paths, ref))
    assert said == [] and scrambled_poses(seq.vertices, ref)[1].size == 0
    # the poses in centimetres: the unit's warning, not this one
    cm = _npz(tmp_path / "cm.npz", 100 * seq.vertices)
    _, said = _said(lambda: load_poses([cm], ref))
    assert len(said) == 1 and "another unit" in said[0] and LOOK not in said[0]
    # 40 % of the horse shrunk to a thousandth (a part hidden): its collapsed edges are left out
    X = seq.vertices[0].copy()
    sel = X[:, 0] < np.percentile(X[:, 0], 40)
    X[sel] = X[sel].mean(0) + 1e-3 * (X[sel] - X[sel].mean(0))
    hidden = _npz(tmp_path / "hidden.npz", [X])
    _, said = _said(lambda: load_poses([hidden], ref))
    assert not any(LOOK in s for s in said)


def test_a_tenth_of_the_vertices_swapped_is_said(horse_camel_dir, tmp_path):
    ref = load_mesh(horse_camel_dir / "horse-reference.obj")
    X = ref.vertices.copy()
    rng = np.random.default_rng(2)
    idx = rng.choice(len(X), len(X) // 10, replace=False)
    X[idx] = X[rng.permutation(idx)]
    _, said = _said(lambda: load_poses([_npz(tmp_path / "swap.npz", [X])], ref))
    assert len(said) == 1 and LOOK in said[0]


@pytest.mark.parametrize("stretch", [2.0, 3.0])
def test_a_strong_stretch_is_a_pose(stretch):
    """A tube stretched along its axis with its volume kept: edges along and across change apart."""
    import trimesh

    t = trimesh.creation.cylinder(0.2, 2.0, sections=32)
    V, F = trimesh.remesh.subdivide(t.vertices, t.faces)
    ref = meshio.Mesh(np.asarray(V, np.float64), np.asarray(F, np.int64))
    S = ref.vertices * [1 / np.sqrt(stretch), 1 / np.sqrt(stretch), stretch]
    spread, off = scrambled_poses(S[None], ref)
    assert off.size == 0 and abs(spread[0] - stretch ** 1.5) < 1e-9
