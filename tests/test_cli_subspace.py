"""``dtviewer transfer --target-basis / --source-basis``: outputs, weights.csv, GLB animation, errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.export import read_glb
from dtviewer.core.meshio import load_mesh, write_obj
from dtviewer.core.subspace import SubspaceTransfer, TargetBasis, load_target_basis
from dtviewer.demos import face

SCALE = 1.25


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The face demo's source, rig and animation; a target = the source scaled and moved (same topology)."""
    d = face.generate(frames=6)
    root = tmp_path_factory.mktemp("subspace-cli")
    src = root / "source.obj"
    tgt = root / "target.obj"
    write_obj(src, d.source_vertices, d.source_faces)
    Vt = d.source_vertices * SCALE + np.array([0.3, -0.2, 0.1])
    write_obj(tgt, Vt, d.source_faces)
    poses = root / "poses.npz"
    np.savez(poses, vertices=d.poses, names=np.asarray(d.pose_names))
    src_rig = root / "source-rig.npz"
    TargetBasis(d.source_vertices, d.basis, list(face.SHAPES)).save(src_rig)
    tgt_rig = root / "target-rig.npz"
    TargetBasis(load_mesh(tgt).vertices, d.basis * SCALE, list(face.SHAPES)).save(tgt_rig)
    return dict(root=root, source=src, target=tgt, poses=poses, source_rig=src_rig, target_rig=tgt_rig,
                weights=d.weights, names=d.pose_names)


def _args(f, out, *extra):
    return ["transfer", "--source", str(f["source"]), "--target", str(f["target"]), "--poses", str(f["poses"]),
            "-o", str(out), "-q", *extra]


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [r[0] for r in rows[1:]], np.array([[float(x) for x in r[1:]] for r in rows[1:]])


def test_target_basis_writes_meshes_weights_and_glb(files, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(_args(files, out, "--target-basis", str(files["target_rig"]), "--json")) == 0
    summary = json.loads(capsys.readouterr().out)
    header, frames, W = _read_csv(out / "weights.csv")
    assert header == ["frame", *face.SHAPES]
    assert frames == files["names"]
    # same mesh up to a similarity, rig = the source's deltas scaled: the edge form is exact
    np.testing.assert_allclose(W, files["weights"], rtol=0, atol=1e-5)
    # and equal to the in-process solver
    target = load_mesh(files["target"])
    rig = load_target_basis(files["target_rig"], target)
    T = SubspaceTransfer(target, rig, source=load_mesh(files["source"]))
    with np.load(files["poses"]) as z:
        P = z["vertices"]
    expect = np.stack([T.weights(p) for p in P])
    np.testing.assert_allclose(W, expect, rtol=0, atol=1e-8)
    # meshes = the rig evaluated at the weights
    for i, name in enumerate(files["names"]):
        X = load_mesh(out / f"{name}.obj").vertices
        np.testing.assert_allclose(X, rig.evaluate(expect[i]), rtol=0, atol=1e-6)
    # the GLB: morph targets = the rig, animation = the weights
    g = read_glb(out / "animation.glb")
    assert g.target_names == list(face.SHAPES) and g.frame_names == files["names"]
    np.testing.assert_allclose(g.weights, W, rtol=0, atol=1e-6)
    np.testing.assert_allclose(g.targets, rig.basis, rtol=0, atol=1e-5)
    np.testing.assert_allclose(g.times, np.arange(len(W)) / 24.0, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(g.faces, target.faces)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["mode"] == "subspace" and manifest["blendshapes"] == list(face.SHAPES)
    assert summary["blendshapes"] == len(face.SHAPES) and len(summary["per_pose_seconds"]) == len(W)


def test_source_basis_builds_the_rig_then_drives_it(files, tmp_path):
    out = tmp_path / "built"
    assert main(_args(files, out, "--source-basis", str(files["source_rig"]), "--objective", "full",
                      "--format", "glb", "--fps", "30")) == 0
    target = load_mesh(files["target"])
    rig = load_target_basis(out / "target-rig.npz", target)
    # Figure 7: the full transfer of each source blendshape onto the scaled copy is the scaled blendshape
    with np.load(files["source_rig"]) as z:
        np.testing.assert_allclose(rig.basis, z["basis"] * SCALE, rtol=0, atol=1e-8)
    _, _, W = _read_csv(out / "weights.csv")
    np.testing.assert_allclose(W, files["weights"], rtol=0, atol=1e-5)
    g = read_glb(out / "sequence.glb")
    np.testing.assert_allclose(g.weights, W, rtol=0, atol=1e-6)
    np.testing.assert_allclose(g.times, np.arange(len(W)) / 30.0, rtol=0, atol=1e-6)
    assert not list(out.glob("*.obj"))


def test_bounded_and_tikhonov(files, tmp_path):
    # poses pushed beyond the rig's range: bounded weights stay in [0, 1]
    with np.load(files["poses"]) as z:
        P = z["vertices"]
    V0 = load_mesh(files["source"]).vertices
    far = files["root"] / "far.npz"
    np.savez(far, vertices=V0 + 2.5 * (P - V0) - 0.8 * (P[::-1] - V0))
    out = tmp_path / "b"
    args = _args(files, out, "--target-basis", str(files["target_rig"]), "--bounded")
    args[args.index(str(files["poses"]))] = str(far)
    assert main(args) == 0
    _, _, W = _read_csv(out / "weights.csv")
    assert W.min() >= 0.0 and W.max() <= 1.0 and (W == 1.0).any() and (W == 0.0).any()
    out2 = tmp_path / "t"
    assert main(_args(files, out2, "--target-basis", str(files["target_rig"]), "--tikhonov", "0.5")) == 0
    _, _, W2 = _read_csv(out2 / "weights.csv")
    assert np.linalg.norm(W2) < np.linalg.norm(files["weights"])


def test_folder_rig(files, tmp_path):
    target = load_mesh(files["target"])
    rig = load_target_basis(files["target_rig"], target)
    folder = tmp_path / "shapes"
    for name, X in zip(rig.names, rig.shapes()):
        write_obj(folder / f"{name}.obj", X, target.faces)
    out = tmp_path / "o"
    assert main(_args(files, out, "--target-basis", str(folder))) == 0
    header, _, W = _read_csv(out / "weights.csv")
    assert sorted(header[1:]) == sorted(face.SHAPES)
    order = [header[1:].index(n) for n in face.SHAPES]
    np.testing.assert_allclose(W[:, order], files["weights"], rtol=0, atol=1e-5)


def test_errors_exit_2_with_the_file_named(files, tmp_path, capsys):
    def err(*extra, out=None):
        code = main(_args(files, out or tmp_path / "e", *extra))
        return code, capsys.readouterr().err

    code, msg = err("--bounded")
    assert code == 2 and "--bounded" in msg and "--target-basis" in msg
    code, msg = err("--target-basis", str(files["target_rig"]), "--source-basis", str(files["source_rig"]))
    assert code == 2 and "give one" in msg
    code, msg = err("--target-basis", str(files["source_rig"]))   # the source's rig: wrong neutral
    assert code == 2 and "source-rig.npz" in msg and "neutral differs" in msg
    bad = tmp_path / "bad.npz"
    np.savez(bad, neutral=np.zeros((3, 3)), basis=np.zeros((1, 3, 3)))
    code, msg = err("--target-basis", str(bad))
    assert code == 2 and "bad.npz" in msg and "vertices" in msg
    code, msg = err("--target-basis", str(tmp_path / "missing.npz"))
    assert code == 2 and "missing.npz" in msg
    code, msg = err("--target-basis", str(files["target_rig"]), "--tikhonov", "-1")
    assert code == 2 and "--tikhonov" in msg
    out = tmp_path / "again"
    assert main(_args(files, out, "--target-basis", str(files["target_rig"]))) == 0
    capsys.readouterr()
    code, msg = err("--target-basis", str(files["target_rig"]), out=out)
    assert code == 2 and "already exists" in msg and "--force" in msg
    assert main(_args(files, out, "--target-basis", str(files["target_rig"]), "--force")) == 0
    assert "Traceback" not in msg


def _fit_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [r[0] for r in rows[1:]], np.array([[float(x) for x in r[1:]] for r in rows[1:]])


def test_fit_error_is_zero_where_the_rig_expresses_the_pose_and_not_where_it_cannot(files, tmp_path, capsys):
    """--fit-error: fit-error.csv per frame; the full rig reproduces every frame (same mesh up to a
    similarity), a rig without jaw_open fails exactly on the frames that open the jaw."""
    target = load_mesh(files["target"])
    source = load_mesh(files["source"])
    full = load_target_basis(files["target_rig"], target)
    out = tmp_path / "fit"
    assert main(_args(files, out, "--target-basis", str(files["target_rig"]), "--fit-error", "--json")) == 0
    summary = json.loads(capsys.readouterr().out)
    header, frames, E = _fit_csv(out / "fit-error.csv")
    assert header == ["frame", "mean_pct", "max_pct"] and frames == files["names"]
    assert E.max() <= 1e-4
    np.testing.assert_allclose(summary["fit_error"]["max_pct"], E[:, 1], rtol=1e-8, atol=0)
    assert json.loads((out / "manifest.json").read_text())["fit_error"] == "fit-error.csv"

    jaw = list(face.SHAPES).index("jaw_open")
    keep = [k for k in range(full.K) if k != jaw]
    partial = tmp_path / "no-jaw.npz"
    TargetBasis(full.neutral, full.basis[keep], [full.names[k] for k in keep]).save(partial)
    out2 = tmp_path / "fit2"
    assert main(_args(files, out2, "--target-basis", str(partial), "--fit-error")) == 0
    _, _, E2 = _fit_csv(out2 / "fit-error.csv")
    opens = files["weights"][:, jaw] > 0.05
    closed = files["weights"][:, jaw] == 0
    assert opens.any() and closed.any()
    assert E2[opens, 1].min() > 0.1 and E2[closed, 1].max() <= 1e-4
    # the file holds what the core computes from the written weights and the free transfer
    from dtviewer.core.subspace import rig_fit_error
    from dtviewer.core.transfer import Transfer

    _, _, W = _read_csv(out2 / "weights.csv")
    with np.load(files["poses"]) as z:
        P = z["vertices"]
    rig = load_target_basis(partial, target)
    free = Transfer(target, source=source)
    mean, worst = rig_fit_error(rig.evaluate(W), np.stack([free.pose(p) for p in P]), target.vertices)
    np.testing.assert_allclose(E2[:, 0], mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(E2[:, 1], worst, rtol=1e-6, atol=1e-9)
    # without --fit-error there is no such file, and the option needs a rig
    out3 = tmp_path / "nofit"
    assert main(_args(files, out3, "--target-basis", str(partial))) == 0
    assert not (out3 / "fit-error.csv").exists()
    assert json.loads((out3 / "manifest.json").read_text())["fit_error"] is None
    capsys.readouterr()
    assert main(_args(files, tmp_path / "x", "--fit-error")) == 2
    assert "--fit-error" in capsys.readouterr().err


def test_source_rig_errors_name_the_source(files, tmp_path, capsys):
    """--source-basis with the target's rig: the message says it is checked against the source."""
    code = main(_args(files, tmp_path / "s", "--source-basis", str(files["target_rig"])))
    err = capsys.readouterr().err
    assert code == 2 and "target-rig.npz" in err and "the source reference" in err
