"""Hidden files in a poses folder are no poses: a folder copied from a Mac share holds
``._frame_1.obj`` (AppleDouble metadata, binary) beside each file and ``.DS_Store``; the first was
read as an OBJ and stopped the run with "the file holds no triangle mesh".  They are left out as a
glob's ``*`` leaves them out, and as other files that are no poses (``notes.txt``) are."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from dtviewer.core.meshio import expand_pose_paths, load_mesh, load_poses, write_obj

from meshes import bend_twist, cylinder

APPLE_DOUBLE = b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        " + bytes(16)


def mac_folder(tmp_path):
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "ref.obj", V, F)
    poses = tmp_path / "poses"
    for k in (1, 2):
        write_obj(poses / f"frame_{k}.obj", bend_twist(V, 0.3 * k, 0.1), F)
        (poses / f"._frame_{k}.obj").write_bytes(APPLE_DOUBLE)
    (poses / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1" + bytes(32))
    (poses / "._cache.npz").write_bytes(APPLE_DOUBLE)
    return poses


def test_hidden_files_of_a_poses_folder_are_left_out(tmp_path):
    poses = mac_folder(tmp_path)
    assert expand_pose_paths([poses]) == [poses / "frame_1.obj", poses / "frame_2.obj"]
    assert expand_pose_paths([str(poses / "*")]) == [poses / "frame_1.obj", poses / "frame_2.obj"]
    seq = load_poses(poses, load_mesh(tmp_path / "ref.obj"))
    assert seq.names == ["frame_1", "frame_2"]
    for k in (1, 2):
        np.testing.assert_array_equal(seq.vertices[k - 1], load_mesh(poses / f"frame_{k}.obj").vertices)


def test_transfer_of_a_folder_copied_from_a_mac(tmp_path):
    poses = mac_folder(tmp_path)
    ref = tmp_path / "ref.obj"
    out = subprocess.run([sys.executable, "-m", "dtviewer", "transfer", "--source", str(ref), "--target",
                          str(ref), "--poses", str(poses), "-o", str(tmp_path / "out"), "--format", "npz", "-q"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "._frame" not in out.stderr and ".DS_Store" not in out.stderr
    with np.load(tmp_path / "out" / "sequence.npz", allow_pickle=False) as z:
        assert list(z["names"]) == ["frame_1", "frame_2"]
