"""A source pose taken as the source reference ("Use pose k as source reference") is saved as pose k
of the poses.  Loading the poses again keeps it a pose of the new poses when it is one of them (the
project stores it as such); when it is not, the save is refused in a dialog naming the project and
the fix, and nothing is written: a project never silently loses its source (it reopened without
source and poses, and without a word)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def save_as(window, path, monkeypatch):
    """File > Save project as..., the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()


def pose_files(window, demo, tmp_path):
    """The creature's source and target as files, its first six poses as pose files."""
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "tgt.obj", scene.target.vertices, scene.target.faces)
    (tmp_path / "poses").mkdir()
    paths = []
    for k in range(6):
        paths.append(str(tmp_path / "poses" / f"pose{k:02d}.obj"))
        write_obj(paths[-1], scene.poses.vertices[k], scene.source.faces)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "src.obj")
    window.load_target(tmp_path / "tgt.obj")
    st.set_markers(scene.markers)
    return st, paths


def test_the_pose_reference_stays_a_pose_of_the_poses_loaded_again(window, demo, dialogs, tmp_path, monkeypatch):
    st, paths = pose_files(window, demo, tmp_path)
    window.load_poses(paths[:4])
    st.use_pose_as_source(2)                               # "Use pose 3 as source reference"
    reference = st.source.vertices.copy()
    window.load_poses([paths[5], paths[0], paths[2]])      # other poses, pose02 among them (now the third)
    assert st.source_origin == (2, tmp_path / "src.obj")
    window.load_poses([paths[2], paths[3]])                # and again: now the first
    assert st.source_origin == (0, tmp_path / "src.obj")
    save_as(window, tmp_path / "p.dtvproj", monkeypatch)
    assert window.errors == [] and not st.dirty
    data = json.loads((tmp_path / "p.dtvproj").read_text())
    assert data["source"] == "src.obj" and data["source_pose"] == 0
    assert data["poses"] == ["poses/pose02.obj", "poses/pose03.obj"]
    st.clear()
    window.open_project(tmp_path / "p.dtvproj")
    assert window.errors == [] and len(st.poses) == 2 and len(st.markers) == len(demo[0].markers)
    np.testing.assert_array_equal(st.source.vertices, reference)
    assert st.source_origin == (0, tmp_path / "src.obj")


def test_a_pose_reference_not_among_the_poses_is_not_saved_silently(window, demo, dialogs, tmp_path, monkeypatch):
    st, paths = pose_files(window, demo, tmp_path)
    window.load_poses(paths[:4])
    st.use_pose_as_source(2)
    name = st.source.name
    window.load_poses([paths[4], paths[5]])                # pose02 is not one of them
    assert st.source_origin is None and st.source.path is None
    n = len(window.errors)
    save_as(window, tmp_path / "p.dtvproj", monkeypatch)
    assert window.errors[n:] == [("Save project as", f"{tmp_path / 'p.dtvproj'}: not saved: the source reference "
                                  f"{name!r} (a pose of source poses that are no longer loaded) has no file, so the "
                                  "project cannot store it; load the source from its file, or take a pose of the "
                                  "loaded source poses as the source reference (Neutral pose dock), then save again.")]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poses", "src.obj", "tgt.obj"]     # nothing written
    assert st.dirty and st.project_path is None
    # the window asks before closing and a Save there is refused the same way: closing is cancelled
    window.ask_on_close = True
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Save
        assert window.maybe_save() is False
    finally:
        window.ask_on_close = False
    assert not (tmp_path / "p.dtvproj").exists()
