"""The name a save dialog's answer is written under: a project always ends in ``.dtvproj`` (a name
with another suffix, ``horse-camel.v2``, was written as it was, and then File > Recent and a drop
refused it), an existing file of the name with the suffix added is replaced only when the user says
so, and a project is never saved over one of its own input files (``camel-reference.obj``: the
project JSON was written over the target mesh it refers to)."""

from __future__ import annotations

import json

import pytest
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

pytestmark = pytest.mark.gui


def answer_save_dialog(monkeypatch, path):
    """The real file dialog's answer: ``path`` typed in File > Save project as..."""
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        staticmethod(lambda *a, **k: (str(path), "dtviewer project (*.dtvproj)")))


def load(window, demo, tmp_path):
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "horse-reference.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "camel-reference.obj", scene.target.vertices, scene.target.faces)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "horse-reference.obj")
    window.load_target(tmp_path / "camel-reference.obj")
    st.set_markers(scene.markers)
    return st


def drop(window, path):
    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(path))])
    event = QtGui.QDropEvent(QtCore.QPointF(window.width() / 2, window.height() / 2), Qt.DropAction.CopyAction,
                             mime, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier)
    window.dropEvent(event)
    QtWidgets.QApplication.processEvents()


def test_a_project_name_with_another_suffix_gets_dtvproj_and_opens_again(window, demo, dialogs, tmp_path,
                                                                          monkeypatch):
    st = load(window, demo, tmp_path)
    answer_save_dialog(monkeypatch, tmp_path / "horse-camel.v2")
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()
    saved = tmp_path / "horse-camel.v2.dtvproj"
    assert window.errors == [] and st.project_path == saved and not (tmp_path / "horse-camel.v2").exists()
    assert json.loads(saved.read_text())["target"] == "camel-reference.obj"
    assert window.recent_menu.actions()[0].text() == f"{saved} (project)"
    st.clear()
    window.recent_menu.actions()[0].trigger()                 # File > Recent
    QtWidgets.QApplication.processEvents()
    assert window.errors == [] and st.project_path == saved and len(st.markers) == len(demo[0].markers)
    st.clear()
    drop(window, saved)
    assert window.errors == [] and st.project_path == saved and st.target.name == "camel-reference"
    # a name that already ends in .dtvproj (any case) is kept
    answer_save_dialog(monkeypatch, tmp_path / "other.DTVPROJ")
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.project_path == tmp_path / "other.DTVPROJ" and (tmp_path / "other.DTVPROJ").exists()


def test_the_name_with_its_suffix_added_replaces_a_file_only_when_asked(window, demo, dialogs, tmp_path,
                                                                       monkeypatch):
    st = load(window, demo, tmp_path)
    (tmp_path / "mine.dtvproj").write_text("{}")              # the user's, not the name typed
    answer_save_dialog(monkeypatch, tmp_path / "mine")
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()
    assert dialogs.questions == [f"mine.dtvproj already exists in {tmp_path}. Replace it?"]
    assert (tmp_path / "mine.dtvproj").read_text() == "{}" and st.project_path is None and st.dirty
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.project_path == tmp_path / "mine.dtvproj" and json.loads((tmp_path / "mine.dtvproj").read_text())[
        "source"] == "horse-reference.obj"


def test_a_project_is_never_saved_over_its_own_input_files(window, demo, dialogs, tmp_path, monkeypatch):
    st = load(window, demo, tmp_path)
    mesh = (tmp_path / "camel-reference.obj").read_bytes()
    answer_save_dialog(monkeypatch, tmp_path / "camel-reference.obj")     # the dialog's Replace? answered Yes
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()
    assert window.errors == [] and st.project_path == tmp_path / "camel-reference.obj.dtvproj"
    assert (tmp_path / "camel-reference.obj").read_bytes() == mesh
    # a save by name (a script, Ctrl+S of a project so named) is refused, naming the file
    for name, what in (("camel-reference.obj", "target mesh"), ("horse-reference.obj", "source mesh")):
        n = len(window.errors)
        window.guard("Save project", window.save_project, tmp_path / name)
        assert window.errors[n:] == [("Save project", f"{tmp_path / name}: not saved: it is the project's {what} "
                                      "file, which the project would replace; choose another name (a project's "
                                      "ends in .dtvproj).")]
    assert (tmp_path / "camel-reference.obj").read_bytes() == mesh
    demo[1].save(tmp_path / "map.npz")
    window.load_correspondence(tmp_path / "map.npz")
    n = len(window.errors)
    window.guard("Save project", window.save_project, tmp_path / "map.npz")
    assert window.errors[n:][0][1].startswith(f"{tmp_path / 'map.npz'}: not saved: it is the project's correspondence")
    assert st.project_path == tmp_path / "camel-reference.obj.dtvproj"
