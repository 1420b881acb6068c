"""Pose arguments: a path that exists is that file, even with ``[``, ``]``, ``*`` or ``?`` in its
name; only a path that does not exist is a pattern."""

from __future__ import annotations

import pytest

from dtviewer.core.meshio import MeshError, expand_pose_paths, write_obj
from meshes import cylinder


def test_existing_files_with_pattern_characters_are_those_files(tmp_path):
    V, F = cylinder(6, 3)
    (tmp_path / "take[1]").mkdir()
    names = ["walk [final].obj", "pose?.obj", "take[1]/horse-02.obj", "take[1]/horse-10.obj"]
    for name in names:
        write_obj(tmp_path / name, V, F)
    paths = [str(tmp_path / n) for n in names]
    assert expand_pose_paths(paths) == [tmp_path / n for n in names]
    # the folder with brackets in its name, and a pattern escaping them, in natural order
    assert expand_pose_paths([str(tmp_path / "take[1]")]) == [tmp_path / n for n in names[2:]]
    assert expand_pose_paths([str(tmp_path / "take[[]1]" / "horse-*.obj")]) == [tmp_path / n for n in names[2:]]


def test_a_pattern_that_matches_nothing_says_how_to_write_a_bracket(tmp_path):
    with pytest.raises(MeshError, match=r"take\[1\]/h\*\.obj: no such file, and as a pattern it matches no file; "
                                        r"in a pattern \[ \] match one character .*write \[\[\] for a '\['"):
        expand_pose_paths([str(tmp_path / "take[1]" / "h*.obj")])
