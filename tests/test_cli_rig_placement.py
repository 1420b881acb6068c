"""Rig mode says when the source's motion as a whole, or ``--anchor``, does not reach the meshes.

A blendshape rig's meshes are its neutral plus the weighted blendshapes: no translation.  The free
transfer places each frame by ``--anchor`` (the target follows the source's centroid by default),
rig mode did not and said nothing: a face performance whose head moves 20 % of its size came out
standing still, ``--anchor vertex:5`` or ``none`` changed no byte, and the manifest recorded the
anchor as if it had been applied (``--fit-error`` removes the best translation, so it showed
nothing either)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import bbox_diagonal, load_mesh, write_obj
from dtviewer.core.subspace import TargetBasis
from dtviewer.demos import face


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The face demo (source = target's topology, scaled and moved), its rig, and its poses moved
    as a whole by 0, 10 and 20 % of the source's diagonal along x."""
    d = face.generate(frames=3)
    root = tmp_path_factory.mktemp("rig-placement")
    write_obj(root / "source.obj", d.source_vertices, d.source_faces)
    write_obj(root / "target.obj", d.source_vertices * 1.25 + [0.3, -0.2, 0.1], d.source_faces)
    TargetBasis(load_mesh(root / "target.obj").vertices, d.basis * 1.25, list(face.SHAPES)).save(root / "rig.npz")
    names = np.asarray(d.pose_names)
    np.savez(root / "still.npz", vertices=d.poses, names=names)
    shift = np.zeros((len(d.poses), 1, 3))
    shift[:, 0, 0] = np.array([0.0, 0.1, 0.2]) * bbox_diagonal(d.source_vertices)
    np.savez(root / "moving.npz", vertices=d.poses + shift, names=names)
    return root, list(d.pose_names)


def _run(root, out, poses, capfd, *extra):
    capfd.readouterr()
    code = main(["transfer", "--source", str(root / "source.obj"), "--target", str(root / "target.obj"),
                 "--poses", str(root / poses), "--target-basis", str(root / "rig.npz"), "-o", str(out),
                 "--format", "npz", "-q", *extra])
    err = capfd.readouterr()[1]
    assert code == 0, err
    return np.load(out / "sequence.npz")["vertices"], err.splitlines()


def test_a_source_moving_as_a_whole_is_said_not_to_move_the_rig(files, tmp_path, capfd):
    root, names = files
    still, said = _run(root, tmp_path / "still", "still.npz", capfd)
    assert said == []
    moving, said = _run(root, tmp_path / "moving", "moving.npz", capfd)
    assert np.abs(moving - still).max() < 1e-12 * bbox_diagonal(still[0])     # what the warning says
    assert said == [
        f"dtviewer: warning: {root / 'source.obj'}: the source poses move as a whole by up to 20 % of its size "
        f"(frame 3 ({names[2]}); the rig's meshes 0 %): a blendshape rig carries no translation, so the rig's "
        "meshes stay where its neutral is; move the rig's node by the poses' motion, or transfer without --target-basis"]


@pytest.mark.parametrize("anchor", ["none", "vertex:5"])
def test_an_anchor_given_to_a_target_rig_is_said_to_do_nothing(files, tmp_path, capfd, anchor):
    root, _ = files
    default, _ = _run(root, tmp_path / "default", "still.npz", capfd)
    got, said = _run(root, tmp_path / "anchored", "still.npz", capfd, "--anchor", anchor)
    assert np.array_equal(got, default)
    assert said == [
        f"dtviewer: warning: --anchor {anchor}: the meshes of a --target-basis rig are its neutral plus the "
        "weighted blendshapes, which no anchor places (it places the free transfer only, which --fit-error "
        "compares after removing the best translation); leave --anchor out"]


def test_a_batch_rig_character_says_so_too(files, tmp_path, capfd):
    import json

    root, names = files
    job = tmp_path / "job.toml"
    job.write_text(f'version = 1\n[options]\nformat = "npz"\n[sources]\nface = "{root / "source.obj"}"\n'
                   f'[[characters]]\nname = "head"\ntarget = "{root / "target.obj"}"\n'
                   f'target_basis = "{root / "rig.npz"}"\n'
                   f'[[clips]]\nname = "moving"\nsource = "face"\nposes = "{root / "moving.npz"}"\n'
                   f'[[clips]]\nname = "still"\nsource = "face"\nposes = "{root / "still.npz"}"\n')
    capfd.readouterr()
    assert main(["batch", str(job), "-o", str(tmp_path / "out"), "--workers", "1", "-q"]) == 0
    err = capfd.readouterr()[1]
    line = (f"{root / 'source.obj'}: the source poses move as a whole by up to 20 % of its size (frame 3 "
            f"({names[2]}); the rig's meshes 0 %): a blendshape rig carries no translation, so the rig's meshes "
            "stay where its neutral is; move the rig's node by the poses' motion, or give the character no target_basis")
    assert [ln for ln in err.splitlines() if "warning" in ln] == [f"batch: head/moving: warning: {line}"]
    report = json.loads((tmp_path / "out" / "batch-report.json").read_text())
    pairs = {p["clip"]: p for p in report["pairs"]}
    assert pairs["moving"]["warnings"] == [line] and "warnings" not in pairs["still"]
