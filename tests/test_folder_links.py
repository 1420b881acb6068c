"""A poses folder (or a rig's) that holds a link to a missing file: the frame is refused, not
silently left out.  Clip libraries on a studio's file server are often folders of links; one whose
share is not mounted or whose file was moved made the sequence one frame shorter, exit 0, no word
(named through a glob the same link was refused: ``no such file``)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import MeshError, expand_pose_paths, load_mesh, load_poses, pose_folder_files, write_obj

from meshes import bend_twist, cylinder


def linked_folder(tmp_path):
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "ref.obj", V, F)
    store = tmp_path / "store"
    poses = tmp_path / "poses"
    poses.mkdir()
    for k in (1, 2, 3):
        write_obj(store / f"frame_{k}.obj", bend_twist(V, 0.3 * k, 0.1), F)
        os.symlink(store / f"frame_{k}.obj", poses / f"frame_{k}.obj")
    (store / "frame_2.obj").unlink()              # the share's file moved: the link dangles
    return poses


def test_a_dangling_link_in_a_poses_folder_is_refused_naming_it(tmp_path):
    poses = linked_folder(tmp_path)
    with pytest.raises(MeshError) as err:
        expand_pose_paths([poses])
    text = str(err.value)
    assert text.startswith(f"{poses / 'frame_2.obj'}: ") and str(tmp_path / "store" / "frame_2.obj") in text
    with pytest.raises(MeshError, match="frame_2.obj"):
        load_poses(poses, load_mesh(tmp_path / "ref.obj"))
    with pytest.raises(MeshError, match="frame_2.obj"):
        pose_folder_files(poses, item="blendshape")


def test_links_that_resolve_are_poses_as_before(tmp_path):
    poses = linked_folder(tmp_path)
    (poses / "frame_2.obj").unlink()
    assert expand_pose_paths([poses]) == [poses / "frame_1.obj", poses / "frame_3.obj"]
    seq = load_poses(poses, load_mesh(tmp_path / "ref.obj"))
    assert seq.names == ["frame_1", "frame_3"]
    np.testing.assert_array_equal(seq.vertices[1], load_mesh(tmp_path / "store" / "frame_3.obj").vertices)


def test_transfer_of_a_folder_with_a_dangling_link_exits_2_and_writes_nothing(tmp_path, capsys):
    poses = linked_folder(tmp_path)
    out = tmp_path / "out"
    ref = str(tmp_path / "ref.obj")
    code = main(["transfer", "--source", ref, "--target", ref, "--poses", str(poses), "-o", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"dtviewer: error: {poses / 'frame_2.obj'}: ")
    assert not out.exists()
