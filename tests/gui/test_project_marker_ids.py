"""A project whose markers repeat an id (hand-edited, or another writer) is refused when opened, with
the one-line error naming the file and the fix: it opened without a word, and then Delete (or a
rename) on the second of the two markers acted on the first one."""

from __future__ import annotations

import json

import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def write(path, demo, ids):
    scene = demo[0]
    markers = [{"id": i, "source": s, "target": t, "name": n}
               for i, (s, t), n in zip(ids, [(10, 20), (30, 40), (50, 60)], ["first", "second", "third"])]
    path.write_text(json.dumps({"format": "dtviewer-project", "version": 5, "source": str(scene.source_path),
                                "target": str(scene.target_path), "poses": [], "markers": markers}))
    return path


def open_project(window, path, monkeypatch):
    """File > Open project, the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()


def test_a_project_with_a_repeated_marker_id_is_refused_naming_the_file(window, demo, dialogs, tmp_path,
                                                                         monkeypatch):
    window.open_demo("creature")
    st = window.state
    before = [(m.id, m.source, m.target) for m in st.markers]
    bad = write(tmp_path / "p.dtvproj", demo, [0, 0, 1])
    n = len(window.errors)
    open_project(window, bad, monkeypatch)
    assert window.errors[n:] == [("Open project", f"{bad}: marker 1 has the id 0 of marker 0; give each marker "
                                  "its own 'id' (or remove every 'id': the markers are then numbered in order).")]
    assert [(m.id, m.source, m.target) for m in st.markers] == before and st.project_path is None


def test_with_its_own_ids_delete_removes_the_selected_marker(window, demo, dialogs, tmp_path, monkeypatch):
    good = write(tmp_path / "p.dtvproj", demo, [0, 5, 1])
    n = len(window.errors)
    open_project(window, good, monkeypatch)
    st = window.state
    assert window.errors[n:] == [] and [m.name for m in st.markers] == ["first", "second", "third"]
    table = window.markers_panel.table
    table.setFocus()
    table.selectRow(1)
    QtWidgets.QApplication.processEvents()
    assert st.selected == 5
    window.act["delete"].trigger()
    QtWidgets.QApplication.processEvents()
    assert [(m.id, m.name) for m in st.markers] == [(0, "first"), (1, "third")]
