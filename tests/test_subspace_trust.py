"""Rig mode says when its answer cannot be trusted: a basis of positions instead of deltas, a
blendshape named like weights.csv's frame column, a folder shape of other topology."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import Mesh, MeshError, write_obj
from dtviewer.core.rig_export import csv_columns
from dtviewer.core.subspace import SubspaceError, SubspaceTransfer, TargetBasis, load_target_basis

from meshes import cylinder, four_bumps

TRUTH = np.array([[0.5, 0.0, 0.0, 0.0], [1.5, 0.2, 0.0, 0.0], [-0.5, 0.0, 1.0, 0.0], [0.3, 0.3, 0.3, 0.3]])


@pytest.fixture(scope="module")
def rig():
    """A capped cylinder, four smooth bumps as its rig, poses made with the weights ``TRUTH``."""
    V, F = cylinder(16, 10)
    B = four_bumps(V)
    return Mesh(V, F, "cyl"), B


def test_basis_of_positions_is_refused_and_its_deltas_give_the_truth(rig, tmp_path):
    mesh, B = rig
    N = mesh.vertices
    absolute = tmp_path / "abs.npz"
    np.savez(absolute, neutral=N, basis=N[None] + B, names=np.array(["a", "b", "c", "d"]))
    with pytest.raises(SubspaceError) as info:
        load_target_basis(absolute, mesh)
    ratio = max(np.linalg.norm(b) / np.linalg.norm(N + b) for b in B)
    assert str(info.value) == (
        f"{absolute}: basis holds positions, not deltas: for every blendshape |basis - neutral| is at most "
        f"{100 * ratio:.2g} % of |basis| (the neutral plus a small offset); save basis as each blendshape "
        "minus the neutral (basis = shapes - neutral).")
    # one shape written as a position is named
    mixed = tmp_path / "mixed.npz"
    np.savez(mixed, neutral=N, basis=np.concatenate([B[:2], N[None] + B[2:3], B[3:]]),
             names=np.array(["a", "b", "c", "d"]))
    with pytest.raises(SubspaceError, match=r"mixed.npz: basis holds positions, not deltas: for blendshape 'c' "):
        load_target_basis(mixed, mesh)
    # the fix the message names: the deltas, whose weights are the truth
    fixed = tmp_path / "fixed.npz"
    np.savez(fixed, neutral=N, basis=(N[None] + B) - N[None], names=np.array(["a", "b", "c", "d"]))
    T = SubspaceTransfer(mesh, load_target_basis(fixed, mesh), None, source=mesh)
    poses = N[None] + np.tensordot(TRUTH, B, 1)
    np.testing.assert_allclose(T.weights_many(poses), TRUTH, rtol=0, atol=1e-9)


def test_csv_columns_are_unique_against_frame():
    assert csv_columns(["frame", "a", "frame_2", "Frame"]) == ["frame_2", "a", "frame_2_2", "Frame"]
    assert csv_columns(["a", "b"]) == ["a", "b"]


def test_weights_csv_of_a_shape_named_frame(rig, tmp_path):
    mesh, B = rig
    root = tmp_path
    write_obj(root / "cyl.obj", mesh.vertices, mesh.faces)
    poses = mesh.vertices[None] + np.tensordot(TRUTH, B, 1)
    np.savez(root / "poses.npz", vertices=poses, names=np.array(["p0", "p1", "p2", "p3"]))
    TargetBasis(mesh.vertices, B, ["frame", "b", "c", "d"]).save(root / "rig.npz")
    out = root / "out"
    assert main(["transfer", "--source", str(root / "cyl.obj"), "--target", str(root / "cyl.obj"), "--poses",
                 str(root / "poses.npz"), "--target-basis", str(root / "rig.npz"), "-o", str(out), "-q"]) == 0
    with open(out / "weights.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["frame", "frame_2", "b", "c", "d"]
    assert [r[0] for r in rows[1:]] == ["p0", "p1", "p2", "p3"]
    np.testing.assert_allclose(np.array([[float(x) for x in r[1:]] for r in rows[1:]]), TRUTH, rtol=0, atol=1e-6)


def test_folder_shape_of_other_topology_is_called_a_blendshape(rig, tmp_path):
    mesh, B = rig
    folder = tmp_path / "shapes"
    folder.mkdir()
    write_obj(folder / "a.obj", mesh.vertices + B[0], mesh.faces)
    F = mesh.faces.copy()
    F[3] = F[3, ::-1]
    write_obj(folder / "b.obj", mesh.vertices + B[1], F)
    with pytest.raises(MeshError) as info:
        load_target_basis(folder, mesh)
    assert str(info.value) == (
        f"{folder / 'b.obj'}: its faces differ from the reference's (face 3 is {F[3].tolist()} vs "
        f"{mesh.faces[3].tolist()}); export blendshapes with the reference's topology and vertex order.")
