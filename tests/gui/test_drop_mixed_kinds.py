"""Files of several kinds dropped together load each as its kind, in the order they need (the mesh,
then its markers, then the correspondence), and an ambiguous mix is refused naming the files.  The
first file's kind was taken for all of them: a target dropped with its markers was read as source
poses ("camel.obj has 4100 vertices but the reference has 2274; a pose must be ..."), markers
dropped with a correspondence left the correspondence out without a word, and two meshes dropped
together on an empty window were told "Load the source reference before its poses"."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def drop(window, paths, view):
    """A real drop of ``paths`` (file URLs) on the middle of ``view``, as the window receives it."""
    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(p)) for p in paths])
    pos = QtCore.QPointF(view.mapTo(window, view.rect().center()))
    event = QtGui.QDropEvent(pos, Qt.DropAction.CopyAction, mime, Qt.MouseButton.LeftButton,
                             Qt.KeyboardModifier.NoModifier)
    window.dropEvent(event)
    QtWidgets.QApplication.processEvents()


@pytest.fixture
def files(window, demo, tmp_path):
    """The demo's meshes, markers and correspondence as files in ``tmp_path``; the window emptied."""
    demo_from_files(window, demo, tmp_path)
    window.save_markers(tmp_path / "m.json")
    window.save_correspondence(tmp_path / "c.npz")
    window.state.clear()
    window.errors.clear()
    return tmp_path


def test_a_target_dropped_with_its_markers_loads_both(window, demo, files, dialogs):
    st = window.state
    drop(window, [files / "src.obj"], window.left)
    drop(window, [files / "tgt.obj", files / "m.json"], window.right)
    assert window.errors == []
    assert st.source.path == files / "src.obj" and st.target.path == files / "tgt.obj" and st.poses is None
    assert [(m.source, m.target) for m in st.markers] == [tuple(p) for p in demo[0].markers.pairs.tolist()]
    st.clear()


def test_markers_dropped_with_a_correspondence_load_both(window, demo, files, dialogs):
    st = window.state
    window.load_source(files / "src.obj")
    window.load_target(files / "tgt.obj")
    drop(window, [files / "c.npz", files / "m.json"], window.right)
    assert window.errors == [] and len(st.markers) == len(demo[0].markers)
    assert st.status("correspondence") == "current" and np.array_equal(st.correspondence.pairs, demo[1].pairs)
    st.clear()


def test_two_meshes_on_an_empty_window_say_what_to_do(window, files, dialogs):
    drop(window, [files / "src.obj", files / "tgt.obj"], window.left)
    assert window.errors == [("Open", "2 meshes were dropped together (src.obj, tgt.obj): several meshes are the "
                                      "source poses, and no source is loaded; drop the source reference on the left "
                                      "view and the target on the right view, one at a time, then the poses")]
    assert window.state.source is None and window.state.target is None


def test_a_project_with_other_files_is_refused_naming_them(window, files, dialogs):
    (files / "p.dtvproj").write_text("{}")
    drop(window, [files / "p.dtvproj", files / "m.json"], window.left)
    assert window.errors == [("Open", "a project opens on its own: drop it without the other files "
                                      "(p.dtvproj, m.json)")]
    assert window.state.source is None
