"""File > Load source poses (folder) with the paper's folder (horse-reference, horse-01 ... horse-10,
camel-reference): the loaded references' own files in it are no poses and are left out, the
target's as the source's always was, with a note naming them. It failed on camel-reference.obj's
vertex count, and a project storing the folder could not reopen."""

from __future__ import annotations

import os

import numpy as np
import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def left_out(folder, what, name):
    return (f"{name}: the {what} reference, matched by {folder}; it is not a pose, so it was left out of the "
            "frames (name the file on its own to keep it)")


def test_the_papers_folder_loads_the_ten_horse_poses(window, dialogs, horse_camel_dir, horse_poses, tmp_path,
                                                     monkeypatch):
    st = window.state
    st.clear()
    window.load_source(horse_camel_dir / "horse-reference.obj")
    window.load_target(horse_camel_dir / "camel-reference.obj")
    n = len(window.errors)
    asked = []
    monkeypatch.setattr(QtWidgets.QFileDialog, "getExistingDirectory",
                        staticmethod(lambda parent, title, start, *a: asked.append(title) or str(horse_camel_dir)))
    window.act["load_pose_folder"].trigger()                   # File > Load source poses (folder)...
    QtWidgets.QApplication.processEvents()
    assert asked == ["Folder of source poses"]
    assert window.errors[n:] == [] and dialogs.warnings == []
    assert list(st.poses.names) == [f"horse-{k:02d}" for k in range(1, 11)]
    np.testing.assert_array_equal(st.poses.vertices, horse_poses.vertices)
    assert st.pose_specs == [str(horse_camel_dir)]
    status = window.statusBar().currentMessage()
    assert status.startswith("10 source poses loaded")
    assert left_out(horse_camel_dir, "target", "camel-reference.obj") in status
    assert left_out(horse_camel_dir, "source", "horse-reference.obj") in status
    # saved, the project stores the folder and reopens with the same ten poses
    path = tmp_path / "horse-camel.dtvproj"
    window.save_project(path)
    assert window.errors[n:] == []
    st.clear()
    window.open_project(path)
    assert window.errors[n:] == [] and len(st.pose_specs) == 1 and os.path.samefile(st.pose_specs[0], horse_camel_dir)
    assert list(st.poses.names) == [f"horse-{k:02d}" for k in range(1, 11)]
    np.testing.assert_array_equal(st.poses.vertices, horse_poses.vertices)
