"""A poses folder (or glob) is one sequence: each pose in one file.  A stale ``frame_2.ply`` of
another take beside ``frame_2.obj`` was read as a second frame named ``frame_2`` (the OBJ export
wrote ``frame_2-2.obj``), and an unrelated ``cache.npz`` beside OBJ frames had its frames added:
both are refused, naming the files and the fix.  Frames in several formats with one file each
are still one sequence, and the references' own files are no part of the rule."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import MeshError, load_mesh, load_poses, write_obj, write_ply

import batchdata
from meshes import bend_twist, cylinder


def take(tmp_path):
    """``poses/frame_1..4.obj`` of a tube, and the tube reference beside the folder."""
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "ref.obj", V, F)
    poses = tmp_path / "poses"
    for k in range(1, 5):
        write_obj(poses / f"frame_{k}.obj", bend_twist(V, 0.2 * k, 0.1 * k), F)
    return V, F, load_mesh(tmp_path / "ref.obj"), poses


def test_a_stale_file_of_a_frame_in_another_format_is_refused(tmp_path):
    V, F, reference, poses = take(tmp_path)
    write_ply(poses / "frame_2.ply", V + [30.0, 0.0, 0.0], F)          # another take's export
    with pytest.raises(MeshError) as info:
        load_poses(poses, reference)
    assert str(info.value) == (
        f"{poses}: the folder holds frame_2.obj and frame_2.ply: 2 files of the one pose 'frame_2', which "
        "would be 2 frames of that name; keep the one of this sequence and move the other out of the folder.")
    pattern = str(poses / "frame_*")
    with pytest.raises(MeshError) as info:
        load_poses([pattern], reference)
    assert str(info.value) == (
        f"{pattern}: the pattern matches frame_2.obj and frame_2.ply: 2 files of the one pose 'frame_2', "
        "which would be 2 frames of that name; keep the one of this sequence and narrow the pattern, or "
        "move the other out.")
    # the suffix's case makes no other pose: frame_3.OBJ beside frame_3.obj is the same pose twice
    (poses / "frame_2.ply").unlink()
    write_obj(poses / "frame_3.OBJ", V, F)
    with pytest.raises(MeshError, match=r"holds frame_3\.OBJ and frame_3\.obj: 2 files of the one pose 'frame_3'"):
        load_poses(poses, reference)
    # named one by one, both are kept: the user chose them
    named = load_poses([poses / "frame_3.obj", poses / "frame_3.OBJ"], reference)
    assert named.names == ["frame_3", "frame_3"]


def test_an_npz_beside_mesh_frames_is_refused(tmp_path):
    V, F, reference, poses = take(tmp_path)
    np.savez(poses / "cache.npz", vertices=np.stack([V, V]))
    with pytest.raises(MeshError) as info:
        load_poses(poses, reference)
    assert str(info.value) == (
        f"{poses}: the folder holds both a pose sequence .npz (cache.npz) and pose mesh files (frame_1.obj, "
        "frame_2.obj, frame_3.obj and 1 more); the poses are one or the other: move the .npz out of the "
        "folder (pass an .npz on its own to use it).")
    pattern = str(poses / "*")
    with pytest.raises(MeshError, match=r"the pattern matches both a pose sequence \.npz \(cache\.npz\) .*: "
                                        r"narrow the pattern to the mesh files \(pass an \.npz on its own"):
        load_poses([pattern], reference)
    # the .npz on its own is its frames
    assert load_poses([poses / "cache.npz"], reference).names == ["cache-0001", "cache-0002"]


def test_frames_in_several_formats_are_one_sequence(tmp_path):
    V, F, reference, poses = take(tmp_path)
    (poses / "frame_2.obj").unlink()
    write_ply(poses / "frame_2.ply", bend_twist(V, 0.4, 0.2), F)
    shutil.move(poses / "frame_3.obj", poses / "frame_3.OBJ")
    (poses / "notes.txt").write_text("take 4, approved\n")                # no pose file: skipped
    shutil.copy(tmp_path / "ref.obj", poses / "ref.obj")                  # the reference's copy: a pose
    seq = load_poses(poses, reference)
    files = ["frame_1.obj", "frame_2.ply", "frame_3.OBJ", "frame_4.obj", "ref.obj"]
    assert seq.names == [f.rsplit(".", 1)[0] for f in files]
    for k, f in enumerate(files):
        np.testing.assert_array_equal(seq.vertices[k], load_mesh(poses / f).vertices)


def test_the_references_beside_an_npz_are_no_mix(tmp_path):
    V, F = cylinder(8, 4)
    data = tmp_path / "data"
    write_obj(data / "src.obj", V, F)
    write_obj(data / "tgt.obj", V * 1.5, F)
    frames = np.stack([bend_twist(V, 0.3 * k, 0.0) for k in (1, 2, 3)])
    np.savez(data / "walk.npz", vertices=frames)
    source, target = load_mesh(data / "src.obj"), load_mesh(data / "tgt.obj")
    with pytest.warns(UserWarning, match="it is not a pose, so it was left out"):
        seq = load_poses(data, source, target)
    assert seq.names == ["walk-0001", "walk-0002", "walk-0003"]
    np.testing.assert_array_equal(seq.vertices, frames)


def test_transfer_refuses_the_folder_before_writing(tmp_path):
    V, F, reference, poses = take(tmp_path)
    write_ply(poses / "frame_2.ply", V, F)
    out = subprocess.run([sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "ref.obj"),
                          "--target", str(tmp_path / "ref.obj"), "--poses", str(poses), "-o",
                          str(tmp_path / "out"), "-q"], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1] == (
        f"dtviewer: error: {poses}: the folder holds frame_2.obj and frame_2.ply: 2 files of the one pose "
        "'frame_2', which would be 2 frames of that name; keep the one of this sequence and move the other "
        "out of the folder.")
    assert not (tmp_path / "out").exists()


def test_batch_fails_the_pair_of_such_a_folder(tmp_path, capsys):
    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    bend = lib["data"] / "bend"
    V, F = cylinder(**batchdata.SOURCE)
    write_ply(bend / "bend-2.ply", V, F)                                  # a stale export of frame 2
    out = tmp_path / "out"
    main(["batch", str(lib["job"]), "-o", str(out), "--workers", "1", "-q"])
    capsys.readouterr()
    report = json.loads((out / "batch-report.json").read_text())
    status = {(r["character"], r["clip"]): r for r in report["pairs"]}
    message = (f"{bend}: the folder holds bend-2.obj and bend-2.ply: 2 files of the one pose 'bend-2', "
               "which would be 2 frames of that name; keep the one of this sequence and move the other out "
               "of the folder.")
    for character in ("stretched", "fat"):
        assert status[character, "bend"]["status"] == "failed"
        assert message in status[character, "bend"]["error"]
        assert status[character, "wave"]["status"] == "done"
        assert not (out / character / "bend" / "manifest.json").exists()
