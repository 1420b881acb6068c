"""One listing of a pose folder (:func:`dtviewer.core.meshio.pose_folder_files`), the poses
reader's: hidden files left out, the references' own files set aside, one file per pose. A folder
of blendshapes is listed by it too: a Mac's ``._smile.obj`` beside ``smile.obj`` was read as a
blendshape mesh (and failed); ``smile.obj`` beside a stale ``smile.ply`` is refused naming both
files, as in a folder of poses."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import Mesh, MeshError, MeshWarning, load_mesh, pose_folder_files, write_obj, write_ply
from dtviewer.core.subspace import load_target_basis

from meshes import bend_twist, cylinder

APPLE_DOUBLE = b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        " + bytes(16)


def folder_of(tmp_path, name="shapes"):
    V, F = cylinder(8, 4)
    d = tmp_path / name
    write_obj(d / "ref.obj", V, F)
    for k, stem in enumerate(("frame_10", "frame_2", "frame_1")):
        write_obj(d / f"{stem}.obj", bend_twist(V, 0.2 * (k + 1), 0.1), F)
        (d / f"._{stem}.obj").write_bytes(APPLE_DOUBLE)
    (d / ".DS_Store").write_bytes(b"\x00\x00\x00\x01Bud1" + bytes(32))
    (d / "notes.txt").write_text("take 3")
    (d / "sub.obj").mkdir()                       # a folder named like a mesh is no file
    return d, load_mesh(d / "ref.obj")


def test_the_listing_leaves_hidden_files_out_and_the_references_aside(tmp_path):
    d, ref = folder_of(tmp_path)
    files, own = pose_folder_files(d, [ref, None])
    assert files == [d / "frame_1.obj", d / "frame_2.obj", d / "frame_10.obj"]
    assert own == [d / "ref.obj"]
    assert pose_folder_files(d) == ([d / "frame_1.obj", d / "frame_2.obj", d / "frame_10.obj", d / "ref.obj"], [])


def test_the_listing_refuses_two_files_of_one_pose_unless_told_not_to_check(tmp_path):
    d, ref = folder_of(tmp_path)
    write_ply(d / "frame_2.ply", ref.vertices, ref.faces)
    with pytest.raises(MeshError) as info:
        pose_folder_files(d, [ref])
    assert str(info.value) == (f"{d}: the folder holds frame_2.obj and frame_2.ply: 2 files of the one pose "
                               "'frame_2', which would be 2 frames of that name; keep the one of this sequence and "
                               "move the other out of the folder.")
    files, _ = pose_folder_files(d, [ref], check=False)
    assert files == [d / "frame_1.obj", d / "frame_2.obj", d / "frame_2.ply", d / "frame_10.obj"]


def test_a_hidden_file_in_a_blendshape_folder_is_no_blendshape(tmp_path):
    d, ref = folder_of(tmp_path)
    with pytest.warns(MeshWarning, match=r"ref\.obj is the neutral \(the target reference ref\.obj\) itself"):
        rig = load_target_basis(d, ref)
    assert rig.names == ["frame_1", "frame_2", "frame_10"]
    want = np.stack([load_mesh(d / f"{s}.obj").vertices - ref.vertices for s in rig.names])
    np.testing.assert_array_equal(rig.basis, want)


def test_two_files_of_one_blendshape_are_refused(tmp_path):
    d, ref = folder_of(tmp_path)
    for q in d.glob("._*"):
        q.unlink()                                # the duplicate alone
    write_ply(d / "frame_2.ply", ref.vertices + 0.01, ref.faces)
    with pytest.raises(MeshError) as info:
        load_target_basis(d, Mesh(ref.vertices, ref.faces, name="camel", path=ref.path))
    assert str(info.value) == (f"{d}: the folder holds frame_2.obj and frame_2.ply: 2 files of the one blendshape "
                               "'frame_2', which would be 2 blendshapes of that name; keep the one of this set and "
                               "move the other out of the folder.")
