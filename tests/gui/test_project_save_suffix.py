"""Ctrl+S on a project opened under a name without ``.dtvproj`` (``horse-camel.v2``, written before
the suffix rule or by hand) saves it under the name with the suffix, as Save As names it: it was
saved under the name as it was, which File > Recent and a drop then refused. An existing file of
the suffixed name is replaced only after a question."""

from __future__ import annotations

import json
import shutil

import pytest
from PySide6 import QtWidgets

from hosts import press

pytestmark = pytest.mark.gui


def opened_v2(window, demo, tmp_path):
    """A project saved as p.dtvproj, copied to ``horse-camel.v2`` and opened from there, then edited."""
    from dtviewer.app.project import save_state
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "horse.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "camel.obj", scene.target.vertices, scene.target.faces)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "horse.obj")
    window.load_target(tmp_path / "camel.obj")
    st.set_markers(scene.markers)
    save_state(tmp_path / "p.dtvproj", st)
    (tmp_path / "p.dtvproj").rename(tmp_path / "horse-camel.v2")
    window.open_project(tmp_path / "horse-camel.v2")
    assert window.errors == [] and st.project_path == tmp_path / "horse-camel.v2" and not st.dirty
    st.set_transfer_settings(unmatched_weight=0.25)
    assert st.dirty
    return st, (tmp_path / "horse-camel.v2").read_bytes()


def test_ctrl_s_saves_a_project_named_without_the_suffix_with_it(window, demo, dialogs, tmp_path):
    st, before = opened_v2(window, demo, tmp_path)
    press(window, "Ctrl+S")
    saved = tmp_path / "horse-camel.v2.dtvproj"
    assert window.errors == [] and dialogs.questions == [] and not st.dirty
    assert st.project_path == saved and (tmp_path / "horse-camel.v2").read_bytes() == before
    data = json.loads(saved.read_text())
    assert data["transfer"]["unmatched_weight"] == 0.25 and data["target"] == "camel.obj"
    assert window.recent_menu.actions()[0].text() == f"{saved} (project)"
    st.clear()
    window.recent_menu.actions()[0].trigger()                 # File > Recent opens it
    QtWidgets.QApplication.processEvents()
    assert window.errors == [] and st.project_path == saved and st.transfer_settings.unmatched_weight == 0.25


def test_an_existing_suffixed_file_is_replaced_only_after_a_question(window, demo, dialogs, tmp_path):
    st, before = opened_v2(window, demo, tmp_path)
    saved = tmp_path / "horse-camel.v2.dtvproj"
    shutil.copy(tmp_path / "horse-camel.v2", saved)            # another project of that name already there
    other = saved.read_bytes()
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
    press(window, "Ctrl+S")
    assert dialogs.questions == [f"horse-camel.v2.dtvproj already exists in {tmp_path}. Replace it?"]
    assert saved.read_bytes() == other and (tmp_path / "horse-camel.v2").read_bytes() == before
    assert st.dirty and st.project_path == tmp_path / "horse-camel.v2"
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    press(window, "Ctrl+S")
    assert len(dialogs.questions) == 2 and window.errors == [] and not st.dirty and st.project_path == saved
    assert json.loads(saved.read_text())["transfer"]["unmatched_weight"] == 0.25
    assert (tmp_path / "horse-camel.v2").read_bytes() == before
