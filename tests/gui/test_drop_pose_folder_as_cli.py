"""A dropped folder of source poses is read as the command line reads it (``--poses FOLDER``): a
Mac's hidden ``._frame_1.obj`` (AppleDouble metadata, no mesh) is no pose, and two files of one
pose (``frame_2.obj`` and a stale ``frame_2.ply``) are refused. The viewer listed the folder
itself: the hidden file was read as a mesh, and with the loaded meshes' own files in the folder
the rest was loaded by name, so both files of one pose became two frames."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from test_drop_folder_kind import drop

pytestmark = pytest.mark.gui


def pose_folder(tmp_path, scene, duplicate: bool):
    """A data folder: the source's and the target's own files, two poses, a Mac's ``._frame_1.obj``
    (and a second file of pose 2)."""
    from dtviewer.core.meshio import write_obj, write_ply

    folder = tmp_path / "take"
    folder.mkdir()
    write_obj(folder / "source.obj", scene.source.vertices, scene.source.faces)
    write_obj(folder / "target.obj", scene.target.vertices, scene.target.faces)
    for k in range(2):
        write_obj(folder / f"frame_{k + 1}.obj", scene.poses.vertices[k], scene.source.faces)
    (folder / "._frame_1.obj").write_bytes(b"\x00\x05\x16\x07\x00\x02\x00\x00Mac OS X        " + bytes(64))
    if duplicate:
        write_ply(folder / "frame_2.ply", scene.poses.vertices[0], scene.source.faces)
    return folder


def load_pair(window, folder):
    window.state.clear()
    window.load_source(folder / "source.obj")
    window.load_target(folder / "target.obj")
    return window.state


def test_a_hidden_file_in_a_dropped_folder_is_no_pose(window, dialogs, demo, tmp_path):
    from dtviewer.core.meshio import load_poses

    folder = pose_folder(tmp_path, demo[0], duplicate=False)
    st = load_pair(window, folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the references left out, said in the window too
        cli = load_poses([folder], st.source, st.target)
    assert list(cli.names) == ["frame_1", "frame_2"]
    n = len(window.errors)
    drop(window, [folder], window.left)
    assert window.errors[n:] == [] and st.rig is None
    assert list(st.poses.names) == list(cli.names)
    np.testing.assert_array_equal(st.poses.vertices, cli.vertices)
    assert st.pose_specs == [str(folder / "frame_1.obj"), str(folder / "frame_2.obj")]


def test_two_files_of_one_pose_in_a_dropped_folder_are_refused_as_on_the_command_line(window, dialogs, demo,
                                                                                       tmp_path):
    from dtviewer.core.meshio import MeshError, load_poses

    folder = pose_folder(tmp_path, demo[0], duplicate=True)
    st = load_pair(window, folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(MeshError) as cli:
            load_poses([folder], st.source, st.target)
    assert "frame_2.obj and frame_2.ply: 2 files of the one pose 'frame_2'" in str(cli.value)
    n = len(window.errors)
    drop(window, [folder], window.left)
    assert window.errors[n:] == [("Open", str(cli.value))]
    assert st.poses is None and st.rig is None
