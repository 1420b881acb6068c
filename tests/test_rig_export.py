"""One export path for rig mode (dtviewer.core.rig_export): what it writes, and that the CLI writes
exactly that."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import export
from dtviewer.core.export import ExportError, read_glb
from dtviewer.core.meshio import load_mesh, write_obj
from dtviewer.core.rig_export import export_rig_sequence, fit_error_csv, rig_output_paths
from dtviewer.core.progress import run
from dtviewer.core.rig_export import weights_csv
from dtviewer.core.subspace import SubspaceTransfer, TargetBasis, load_target_basis, rig_fit_error
from dtviewer.core.transfer import Transfer
from dtviewer.demos import face


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The face demo's source and rig on the source itself (identity map), 5 frames."""
    d = face.generate(frames=5)
    root = tmp_path_factory.mktemp("rig-export")
    write_obj(root / "source.obj", d.source_vertices, d.source_faces)
    write_obj(root / "target.obj", d.source_vertices * 1.1, d.source_faces)
    np.savez(root / "poses.npz", vertices=d.poses, names=np.asarray(d.pose_names))
    target = load_mesh(root / "target.obj")
    TargetBasis(target.vertices, d.basis * 1.1, list(face.SHAPES)).save(root / "rig.npz")
    return root, d


def _solve(root):
    source, target = load_mesh(root / "source.obj"), load_mesh(root / "target.obj")
    rig = load_target_basis(root / "rig.npz", target)
    with np.load(root / "poses.npz") as z:
        P, names = z["vertices"], [str(s) for s in z["names"]]
    W, V = run(SubspaceTransfer(target, rig, source=source, bounds=(0.0, 1.0)).sequence(P))
    free = np.stack([Transfer(target, source=source).pose(p) for p in P])
    return source, target, rig, W, V, names, rig_fit_error(V, free, target.vertices)


@pytest.mark.parametrize("fmt", ["obj", "glb", "npz"])
def test_the_cli_writes_what_the_core_export_writes(scene, tmp_path, fmt):
    root, _ = scene
    cli = tmp_path / "cli"
    assert main(["transfer", "--source", str(root / "source.obj"), "--target", str(root / "target.obj"),
                 "--poses", str(root / "poses.npz"), "--target-basis", str(root / "rig.npz"), "--bounded",
                 "--fit-error", "--format", fmt, "-o", str(cli), "-q"]) == 0
    source, target, rig, W, V, names, fit = _solve(root)
    core = tmp_path / "core"
    written = run(export_rig_sequence(core, target.faces, rig, W, V, names, fmt, fit_error=fit, name=target.name))
    assert written[-1].name == "manifest.json"
    assert sorted(p.name for p in written) == sorted(p.name for p in rig_output_paths(core, names, fmt,
                                                                                       fit_error=True))
    for p in written:
        if p.name in ("manifest.json", "fit-error.csv"):
            continue
        assert (cli / p.name).read_bytes() == p.read_bytes(), p.name
    # the fit error is round-off here (the rig expresses every frame): the free transfers of the CLI
    # (batched) and of _solve (one pose at a time) agree to round-off, not bit for bit
    cli_fit = np.loadtxt(cli / "fit-error.csv", delimiter=",", skiprows=1, usecols=(1, 2))
    np.testing.assert_allclose(cli_fit, np.stack(fit, axis=1), rtol=0, atol=1e-9)
    assert sorted(q.name for q in cli.iterdir()) == sorted(p.name for p in written)
    assert (core / "weights.csv").read_text() == weights_csv(names, rig.names, W)
    assert (core / "fit-error.csv").read_text() == fit_error_csv(names, *fit)
    glb = read_glb(core / ("sequence.glb" if fmt == "glb" else "animation.glb"))
    np.testing.assert_allclose(glb.weights, W, rtol=0, atol=1e-6)
    m_cli = json.loads((cli / "manifest.json").read_text())
    m_core = json.loads((core / "manifest.json").read_text())
    for key in ("mode", "blendshapes", "weights", "fit_error", "glb", "output_format"):
        assert m_cli[key] == m_core[key], key
    strip = [{k: v for k, v in f.items() if k != "source_pose"} for f in m_cli["frames"]]
    assert strip == [{k: v for k, v in f.items() if k != "source_pose"} for f in m_core["frames"]]
    assert m_cli["bounded"] is True and m_cli["rig"] == str(root / "rig.npz")


def test_refuses_existing_outputs_and_bad_results_before_writing(scene, tmp_path):
    root, _ = scene
    _, target, rig, W, V, names, fit = _solve(root)
    out = tmp_path / "o"
    run(export_rig_sequence(out, target.faces, rig, W, V, names, "obj"))
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    with pytest.raises(ExportError, match="already exists"):
        run(export_rig_sequence(out, target.faces, rig, W, V, names, "obj"))
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    bad = W.copy()
    bad[2, 3] = np.nan
    fresh = tmp_path / "nan"
    with pytest.raises(ExportError, match=f"frame '{names[2]}'.*not finite"):
        run(export_rig_sequence(fresh, target.faces, rig, bad, V, names, "obj"))
    assert not fresh.exists()
    with pytest.raises(ExportError, match="weights have shape"):
        run(export_rig_sequence(fresh, target.faces, rig, W[:, :-1], V, names, "obj"))


def test_a_failure_midway_leaves_the_previous_export_whole(scene, tmp_path, monkeypatch):
    """The export is staged and moved in with its manifest last: a failure midway leaves the folder
    as it was (the previous export, manifest included), never a mix."""
    root, _ = scene
    _, target, rig, W, V, names, _ = _solve(root)
    out = tmp_path / "o"
    run(export_rig_sequence(out, target.faces, rig, W, V, names, "ply"))
    assert (out / "manifest.json").exists()
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export, "write_glb_blendshapes", boom)
    with pytest.raises(OSError):
        run(export_rig_sequence(out, target.faces, rig, W * 0.5, V, names, "ply", force=True))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("fmt", export.FORMATS)
def test_no_frames_is_the_same_export_error_in_every_format(tmp_path, fmt):
    """The rig GLB of 0 frames was an internal ValueError (a zero-size reduction for its bounds);
    every format now refuses it as export_sequence does, and nothing is written."""
    from meshes import cylinder

    V, F = cylinder(8, 6)
    B = np.zeros((2,) + V.shape)
    B[0, :5, 2] = 0.1
    B[1, 5:9, 0] = 0.1
    rig = TargetBasis(V, B, ["a", "b"])
    out = tmp_path / "o"
    with pytest.raises(ExportError) as info:
        run(export_rig_sequence(out, F, rig, np.zeros((0, 2)), np.zeros((0, len(V), 3)), [], fmt))
    assert str(info.value) == "no frames to export; nothing was written. Give at least one pose."
    with pytest.raises(ExportError) as plain:        # the message of a plain export
        run(export.export_sequence(tmp_path / "p", np.zeros((0, len(V), 3)), F, [], fmt))
    assert str(plain.value) == str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
