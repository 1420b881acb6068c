"""A dropped folder is told apart as the source's poses or the target's rig by all its meshes, not
by its first one, and the loaded meshes' own files in it are left out: the paper's folder
(horse-reference, horse-01 ... horse-10, camel-reference) dropped on the source view was taken for
the target's rig (camel-reference.obj came first) and failed with a vertex-count error about
horse-01.obj. A folder whose meshes are not all of one kind is refused naming which fit what, and
the question for a folder that fits both defaults to the kind of the view it was dropped on."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets

pytestmark = pytest.mark.gui


def drop(window, paths, view):
    """A real drag enter and drop of ``paths`` over the centre of ``view``."""
    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(p)) for p in paths])
    pos = QtCore.QPointF(view.mapTo(window, view.rect().center()))
    args = (QtCore.Qt.DropAction.CopyAction, mime, QtCore.Qt.MouseButton.NoButton,
            QtCore.Qt.KeyboardModifier.NoModifier)
    with warnings.catch_warnings():          # PySide6 marks the QPoint constructor deprecated, the only one
        warnings.simplefilter("ignore", DeprecationWarning)
        enter = QtGui.QDragEnterEvent(pos.toPoint(), *args)
    QtWidgets.QApplication.sendEvent(window, enter)
    assert enter.isAccepted()
    QtWidgets.QApplication.sendEvent(window, QtGui.QDropEvent(pos, *args))
    QtWidgets.QApplication.processEvents()


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_papers_folder_dropped_loads_the_horse_poses(window, dialogs, horse_camel_dir, horse_poses, side):
    st = window.state
    st.clear()
    window.load_source(horse_camel_dir / "horse-reference.obj")
    window.load_target(horse_camel_dir / "camel-reference.obj")
    n = len(window.errors)
    drop(window, [horse_camel_dir], getattr(window, side))
    assert window.errors[n:] == [] and dialogs.warnings == [] and st.rig is None
    assert list(st.poses.names) == [f"horse-{k:02d}" for k in range(1, 11)]
    np.testing.assert_array_equal(st.poses.vertices, horse_poses.vertices)
    assert st.pose_specs == [str(horse_camel_dir / f"horse-{k:02d}.obj") for k in range(1, 11)]


def test_a_folder_of_poses_and_blendshapes_is_refused_naming_them(window, dialogs, demo, tmp_path):
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    st = window.state
    st.clear()
    window.load_source(scene.source_path)
    window.load_target(scene.target_path)
    folder = tmp_path / "mixed"
    folder.mkdir()
    write_obj(folder / "a-smile.obj", scene.target.vertices + 0.01, scene.target.faces)   # first: the target's
    for k in range(2):
        write_obj(folder / f"walk-{k}.obj", scene.poses.vertices[k], scene.source.faces)
    n = len(window.errors)
    drop(window, [folder], window.left)
    assert window.errors[n:] == [("Open", f"{folder} (dropped on the source view): its meshes are not all of one "
                                  f"kind: 2 of the source's {scene.source.n_vertices} vertices (walk-0.obj, "
                                  f"walk-1.obj); 1 of the target's {scene.target.n_vertices} vertices (a-smile.obj). "
                                  "A folder of source poses holds only the source's poses, a rig's only the "
                                  "target's blendshapes: drop the files themselves (select them), or put them in a "
                                  "folder of their own.")]
    assert st.poses is None and st.rig is None


def test_the_question_for_a_folder_that_fits_both_defaults_to_the_views_kind(window, qtbot, dialogs, demo,
                                                                            tmp_path):
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    st = window.state
    st.clear()
    window.load_source(scene.target_path)           # the same topology on both sides
    window.load_target(scene.target_path)
    folder = tmp_path / "shapes"
    folder.mkdir()
    for k in range(2):
        write_obj(folder / f"s{k}.obj", scene.target.vertices + 0.01 * (k + 1), scene.target.faces)
    for view, default in ((window.left, "Source poses"), (window.right, "Target rig")):
        seen = {}

        def press_enter():
            box = QtWidgets.QApplication.activeModalWidget()
            if not isinstance(box, QtWidgets.QMessageBox):
                QtCore.QTimer.singleShot(20, press_enter)
                return
            seen["default"] = box.defaultButton().text()
            seen["text"] = box.text()
            qtbot.keyClick(box, QtCore.Qt.Key.Key_Return)          # the default answer

        QtCore.QTimer.singleShot(0, press_enter)
        drop(window, [folder], view)
        assert seen["default"] == default
        side = "source" if view is window.left else "target"
        assert seen["text"] == (f"shapes: its meshes have {scene.target.n_vertices} vertices, as the source and the "
                                f"target do (dropped on the {side} view). Load it as the target's blendshape rig "
                                "or as source poses?")
        if side == "source":
            assert st.poses is not None and len(st.poses) == 2 and st.rig is None
        else:
            assert st.rig is not None and st.rig.K == 2
