"""A batch pair whose pose folder is refused (two files of one pose, an ``.npz`` beside the mesh
files) fails before its solver is built: the refusal came from reading the poses, after the
target's factorization, the costliest step of a pair, was done for nothing. The message is the one
``dtviewer transfer --poses FOLDER`` prints."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core import batch
from dtviewer.core.meshio import MeshError, load_mesh, load_poses, pose_paths, write_ply

import batchdata


@pytest.mark.parametrize("extra", ["bend-2.ply", "cache.npz"])
def test_a_refused_pose_folder_fails_the_pair_before_its_solver_is_built(tmp_path, monkeypatch, extra):
    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    bend = lib["data"] / "bend"
    ref = load_mesh(lib["data"] / "tube.obj")
    if extra.endswith(".ply"):
        write_ply(bend / extra, ref.vertices, ref.faces)
    else:
        np.savez(bend / extra, vertices=ref.vertices[None])
    tasks = {(t.character, t.clip): t for t in batch.plan(batch.load_job(lib["job"]), tmp_path / "out")[1]}
    task = tasks["stretched", "bend"]
    with pytest.raises(MeshError) as cli:
        load_poses(task.poses, load_mesh(task.source), load_mesh(task.target))
    built = []
    monkeypatch.setattr(batch, "_solver", lambda *a, **k: built.append(a) or pytest.fail("solver built"))
    record = batch.run_pair(task)
    assert built == []
    assert (record["status"], record["error"], record["factorized"]) == ("failed", str(cli.value), False)


def test_pose_paths_are_the_files_load_poses_reads(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    data = lib["data"]
    (data / "bend" / "tube.obj").write_bytes((data / "tube.obj").read_bytes())   # the source's own file
    src = load_mesh(data / "bend" / "tube.obj")
    with pytest.warns(UserWarning, match="the source reference, matched by"):
        seq = load_poses([data / "bend"], src)
    assert pose_paths([data / "bend"], data / "bend" / "tube.obj") == seq.paths == \
        [data / "bend" / f"bend-{k}.obj" for k in (1, 2, 3)]
    with pytest.raises(MeshError) as info:
        pose_paths([data / "bend" / "tube.*"], str(data / "bend" / "tube.obj"))
    assert str(info.value) == (f"{data / 'bend' / 'tube.*'}: matches only the source reference "
                               f"{data / 'bend' / 'tube.obj'}; pass the pose files.")
