"""Pose files whose names differ only by case (``frame_1.obj`` and ``Frame_1.obj``) are no two
poses of one sequence: a case-insensitive file system (macOS, Windows) holds one file of such names,
and their order would be a guess; they are refused as two files of one pose are, naming both and
the fix.  So are the composed and decomposed forms of one accented name (macOS stores one)."""

from __future__ import annotations

import unicodedata

import pytest

from dtviewer.core.meshio import MeshError, load_mesh, load_poses, pose_folder_files, write_obj
from dtviewer.core.subspace import load_target_basis
from meshes import bend_twist, cylinder


def take(tmp_path):
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "ref.obj", V, F)
    poses = tmp_path / "poses"
    for k in range(1, 4):
        write_obj(poses / f"frame_{k}.obj", bend_twist(V, 0.2 * k, 0.1 * k), F)
    return V, F, load_mesh(tmp_path / "ref.obj"), poses


def test_names_differing_only_by_case_are_refused_naming_both(tmp_path):
    V, F, reference, poses = take(tmp_path)
    write_obj(poses / "Frame_2.obj", V + 1.0, F)
    with pytest.raises(MeshError) as info:
        load_poses(poses, reference)
    assert str(info.value) == (
        f"{poses}: the folder holds Frame_2.obj and frame_2.obj: 2 files whose names differ only by case "
        "('Frame_2', 'frame_2'), which a case-insensitive file system (macOS, Windows) holds as one file, and "
        "whose order in the sequence would be a guess; keep the one of this sequence and move the other out of "
        "the folder.")
    pattern = str(poses / "*rame_*")
    with pytest.raises(MeshError) as info:
        load_poses([pattern], reference)
    assert str(info.value).startswith(f"{pattern}: the pattern matches Frame_2.obj and frame_2.obj: 2 files whose "
                                      "names differ only by case")
    assert str(info.value).endswith("keep the one of this sequence and narrow the pattern, or move the other out.")
    # the viewer's listing of a dropped folder says the same
    with pytest.raises(MeshError) as info:
        pose_folder_files(poses, [reference])
    assert "Frame_2.obj and frame_2.obj: 2 files whose names differ only by case" in str(info.value)
    # named one by one, both are kept: the user chose them
    named = load_poses([poses / "frame_2.obj", poses / "Frame_2.obj"], reference)
    assert named.names == ["frame_2", "Frame_2"]


def test_in_another_format_too(tmp_path):
    V, F, reference, poses = take(tmp_path)
    write_obj(poses / "FRAME_3.obj", V, F)
    (poses / "FRAME_3.obj").rename(poses / "FRAME_3.OBJ")
    with pytest.raises(MeshError, match=r"holds FRAME_3\.OBJ and frame_3\.obj: 2 files whose names differ only "
                                        r"by case \('FRAME_3', 'frame_3'\)"):
        load_poses(poses, reference)


def test_composed_and_decomposed_accents_are_one_name(tmp_path):
    V, F, reference, poses = take(tmp_path)
    composed = unicodedata.normalize("NFC", "pos\u00e9_1")
    decomposed = unicodedata.normalize("NFD", composed)
    assert composed != decomposed
    write_obj(poses / f"{composed}.obj", V, F)
    write_obj(poses / f"{decomposed}.obj", V + 1.0, F)
    with pytest.raises(MeshError, match="2 files whose names differ only by case"):
        load_poses(poses, reference)


def test_a_blendshape_folder_refuses_them_too(tmp_path):
    V, F, reference, poses = take(tmp_path)
    write_obj(poses / "FRAME_1.obj", V + 0.5, F)
    with pytest.raises(MeshError) as info:
        load_target_basis(poses, reference)
    assert "FRAME_1.obj and frame_1.obj: 2 files whose names differ only by case" in str(info.value)
    assert "whose order in the set would be a guess; keep the one of this set" in str(info.value)
