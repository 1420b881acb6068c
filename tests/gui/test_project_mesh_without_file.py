"""A project refers to its meshes by file: a mesh the window shows that has no file (a script's, an
edited one set from Python) cannot be stored.  Saving such a project is refused in a dialog naming
the project, the mesh and what to do (save the mesh to a file and load it from there), and nothing
is written; it was only noted in the status bar, and the project reopened without the mesh (the
target, or a source that is no pose of the loaded poses) without a word."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets

from hosts import demo_from_files, press

pytestmark = pytest.mark.gui


def save_as(window, path, monkeypatch):
    """File > Save project as..., the file dialog answering ``path``."""
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        staticmethod(lambda *a, **k: (str(path), "dtviewer project (*.dtvproj)")))
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()


def refusal(path, side, name):
    return (f"{path}: not saved: the {side} mesh {name!r} has no file, so the project cannot store it and "
            f"would reopen without it; save the mesh to a file first and load it from that file "
            f"(File > Load {side}...), then save again.")


def files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_target_without_a_file_is_not_saved_silently(window, demo, dialogs, tmp_path, monkeypatch):
    from dtviewer.core.meshio import Mesh, load_mesh, write_obj

    scene = demo[0]
    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    path = tmp_path / "p.dtvproj"
    save_as(window, path, monkeypatch)
    assert window.errors == [] and st.project_path == path and not st.dirty
    saved = path.read_bytes()
    # the target replaced by an edited mesh made in memory (no file): Ctrl+S is refused in a dialog
    edited = Mesh(st.target.vertices * 1.5, st.target.faces, name="tgt-edited")
    st.set_mesh("target", edited)
    assert st.dirty
    n = len(window.errors)
    press(window, "Ctrl+S")
    assert window.errors[n:] == [("Save project", refusal(path, "target", "tgt-edited"))]
    assert dialogs.warnings[-1] == window.errors[-1]              # a dialog, not a status-bar note
    assert path.read_bytes() == saved and files(tmp_path) == ["p.dtvproj", "src.obj", "tgt.obj"]
    assert st.dirty and st.target is edited
    # closing asks to save; Save is refused the same way, so closing is cancelled
    window.ask_on_close = True
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Save
        assert window.maybe_save() is False
    finally:
        window.ask_on_close = False
    assert window.errors[-1] == ("Save project", refusal(path, "target", "tgt-edited"))
    assert path.read_bytes() == saved
    # the fix the dialog names: the mesh saved to a file and loaded from it; the project then keeps it
    write_obj(tmp_path / "tgt-edited.obj", edited.vertices, edited.faces)
    window.load_target(tmp_path / "tgt-edited.obj")
    n = len(window.errors)
    press(window, "Ctrl+S")
    assert window.errors[n:] == [] and not st.dirty
    assert json.loads(path.read_text())["target"] == "tgt-edited.obj"
    st.clear()
    window.open_project(path)
    assert window.errors[n:] == [] and st.target.path == tmp_path / "tgt-edited.obj"
    np.testing.assert_array_equal(st.target.vertices, load_mesh(tmp_path / "tgt-edited.obj").vertices)
    assert len(st.markers) == len(scene.markers)


def test_a_source_without_a_file_is_not_saved_silently(window, demo, dialogs, tmp_path, monkeypatch):
    from dtviewer.core.meshio import Mesh, write_obj

    scene = demo[0]
    write_obj(tmp_path / "tgt.obj", scene.target.vertices, scene.target.faces)
    st = window.state
    st.clear()
    st.set_mesh("source", Mesh(scene.source.vertices, scene.source.faces, name="scripted"))
    window.load_target(tmp_path / "tgt.obj")
    st.set_markers(scene.markers)
    n = len(window.errors)
    save_as(window, tmp_path / "q.dtvproj", monkeypatch)
    assert window.errors[n:] == [("Save project as", refusal(tmp_path / "q.dtvproj", "source", "scripted"))]
    assert files(tmp_path) == ["tgt.obj"]                       # nothing written, no .corr.npz either
    assert st.dirty and st.project_path is None
