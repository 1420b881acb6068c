"""An ``.npz`` rig with an all-zero blendshape (a copy of the neutral: it moves nothing) is read as a
folder rig with a copy of the neutral is: that shape is left out with a warning naming it (its name
and its index in the file), and the other shapes keep their names, so the outputs (weights.csv's
columns, the rig GLB's morph targets) say truthfully which shape each weight belongs to.  Before, the
rig was accepted and the solve refused it as singular.  A rig of only zero deltas is refused."""

from __future__ import annotations

import csv
import warnings

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import MeshWarning, load_mesh, write_obj
from dtviewer.core.subspace import SubspaceError, TargetBasis, load_target_basis
from dtviewer.demos import face


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = face.generate(frames=4)
    root = tmp_path_factory.mktemp("rig-npz")
    src, tgt = root / "source.obj", root / "target.obj"
    write_obj(src, d.source_vertices, d.source_faces)
    write_obj(tgt, d.source_vertices * 1.25, d.source_faces)
    poses = root / "poses.npz"
    np.savez(poses, vertices=d.poses, names=np.asarray(d.pose_names))
    target = load_mesh(tgt)
    basis = d.basis * 1.25
    return dict(root=root, source=src, target=tgt, mesh=target, poses=poses, basis=basis,
                names=list(face.SHAPES))


def _load(path, mesh):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rig = load_target_basis(path, mesh)
    return rig, [str(w.message) for w in caught if issubclass(w.category, MeshWarning)]


@pytest.mark.parametrize("named", [True, False], ids=["names", "no-names"])
def test_an_all_zero_blendshape_is_left_out_with_a_warning_naming_it(files, named):
    target, B, names = files["mesh"], files["basis"].copy(), files["names"]
    B[1] = 0.0
    p = files["root"] / f"zero-{named}.npz"
    np.savez(p, neutral=target.vertices, basis=B, **({"names": np.asarray(names)} if named else {}))
    rig, said = _load(p, target)
    label = names[1] if named else "shape01"
    keep = [k for k in range(len(B)) if k != 1]
    assert rig.names == ([names[k] for k in keep] if named else [f"shape{k:02d}" for k in keep])
    np.testing.assert_array_equal(rig.basis, B[keep])
    assert said == [f"{p}: blendshape {label!r} (index 1) is the neutral itself (a delta of zero everywhere), not "
                    "a blendshape (a shape that moves nothing); it was left out of the rig, the others keep their "
                    "names"]


def test_the_npz_and_the_folder_rig_of_the_same_shapes_agree(files, tmp_path):
    """Both leave the neutral copy out with a warning, and keep the others' names and deltas."""
    target, B, names = files["mesh"], files["basis"].astype(np.float32).astype(np.float64), files["names"]
    B[2] = 0.0
    p = tmp_path / "rig.npz"
    np.savez(p, neutral=target.vertices, basis=B, names=np.asarray(names))
    folder = tmp_path / "shapes"
    for name, X in zip(names, target.vertices[None] + B):
        write_obj(folder / f"{name}.obj", X, target.faces)
    from_npz, said_npz = _load(p, target)
    from_folder, said_folder = _load(folder, target)
    order = [from_folder.names.index(n) for n in from_npz.names]
    assert sorted(from_npz.names) == sorted(from_folder.names) == sorted(n for k, n in enumerate(names) if k != 2)
    np.testing.assert_allclose(from_folder.basis[order], from_npz.basis, rtol=0, atol=1e-6)
    assert len(said_npz) == len(said_folder) == 1
    for said in (said_npz, said_folder):
        assert "the neutral" in said[0] and "not a blendshape (a shape that moves nothing)" in said[0] \
            and "left out of the rig" in said[0]


def test_only_zero_deltas_are_refused(files, tmp_path):
    p = tmp_path / "flat.npz"
    np.savez(p, neutral=files["mesh"].vertices, basis=np.zeros((3, files["mesh"].n_vertices, 3)))
    with pytest.raises(SubspaceError, match=r"flat\.npz: holds no blendshapes: every delta in basis is zero"):
        load_target_basis(p, files["mesh"])


def test_the_transfer_writes_the_other_shapes_under_their_names(files, tmp_path, capsys):
    target, B, names = files["mesh"], files["basis"].copy(), files["names"]
    B[0] = 0.0
    p = tmp_path / "rig.npz"
    TargetBasis(target.vertices, B, names).save(p)
    out = tmp_path / "out"
    assert main(["transfer", "--source", str(files["source"]), "--target", str(files["target"]), "--poses",
                 str(files["poses"]), "--target-basis", str(p), "-o", str(out), "-q"]) == 0
    err = capsys.readouterr().err
    assert f"blendshape {names[0]!r} (index 0) is the neutral itself" in err
    with open(out / "weights.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["frame", *names[1:]]
    # the same weights as the rig without that shape
    ref = tmp_path / "ref.npz"
    TargetBasis(target.vertices, B[1:], names[1:]).save(ref)
    assert main(["transfer", "--source", str(files["source"]), "--target", str(files["target"]), "--poses",
                 str(files["poses"]), "--target-basis", str(ref), "-o", str(tmp_path / "r"), "-q"]) == 0
    assert (out / "weights.csv").read_bytes() == (tmp_path / "r" / "weights.csv").read_bytes()
