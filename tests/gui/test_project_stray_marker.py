"""A project (or an autosave) holding a marker on a vertex no face uses: such a vertex is not on the
surface, and Solve refuses the marker (labelled "markers", not the file). The project opened without
a word and Solve failed later; now File > Open project refuses it at once with the one error naming
the project file, the marker and the fix, the window left as it was. An autosave with such a marker
restores the rest of the work and says which marker it left out (losing only the marker Solve could
never use), in the recovery's question and after the restore."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def write_meshes(folder):
    """The creature's source and target files, the target with one vertex no face uses appended
    (its index: the target's vertex count)."""
    from dtviewer.core.meshio import write_obj
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    write_obj(folder / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(folder / "tgt.obj", np.vstack([scene.target.vertices, [[9.0, 9.0, 9.0]]]), scene.target.faces)
    return scene.target.n_vertices


def open_project(window, path, monkeypatch):
    """File > Open project, the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()


def project(path, folder, markers, **more):
    path.write_text(json.dumps({"format": "dtviewer-project", "version": 5, "source": str(folder / "src.obj"),
                                "target": str(folder / "tgt.obj"), "poses": [], "markers": markers, **more}))
    return path


def test_a_project_with_a_marker_on_a_stray_vertex_is_refused_naming_the_file(window, dialogs, tmp_path,
                                                                              monkeypatch):
    stray = write_meshes(tmp_path)
    window.open_demo("creature")
    st = window.state
    before = [(m.id, m.source, m.target, m.name) for m in st.markers]
    markers = [{"id": 0, "source": 10, "target": 20, "name": "nose"},
               {"id": 1, "source": 30, "target": stray, "name": "tail"},
               {"id": 2, "source": 50, "target": 60, "name": ""}]
    bad = project(tmp_path / "p.dtvproj", tmp_path, markers)
    n = len(window.errors)
    open_project(window, bad, monkeypatch)
    assert window.errors[n:] == [("Open project", (
        f"{bad}: marker 1 'tail' is on target vertex {stray}, which no face of the target mesh tgt.obj uses: it "
        "is not on the surface, so Solve could not match it; delete the marker from the project's 'markers' "
        "(or give it a vertex of the surface) and open the project again."))]
    assert [(m.id, m.source, m.target, m.name) for m in st.markers] == before and st.project_path is None
    # fixed as it says (the marker deleted), it opens with the other two
    good = project(tmp_path / "p.dtvproj", tmp_path, [markers[0], markers[2]])
    open_project(window, good, monkeypatch)
    assert len(window.errors) == n + 1                  # no new error
    assert [(m.id, m.source, m.target, m.name) for m in st.markers] == [(0, 10, 20, "nose"), (2, 50, 60, "")]
    assert st.project_path == good


def test_a_version_0_project_names_its_marker_file(window, dialogs, tmp_path, monkeypatch):
    stray = write_meshes(tmp_path)
    window.open_demo("creature")
    (tmp_path / "m.cons").write_text(f"2\n10 20\n30 {stray}\n")
    bad = tmp_path / "old.dtvproj"
    bad.write_text(json.dumps({"source_mesh": str(tmp_path / "src.obj"), "target_mesh": str(tmp_path / "tgt.obj"),
                               "marker_file": str(tmp_path / "m.cons")}))
    n = len(window.errors)
    open_project(window, bad, monkeypatch)
    assert window.errors[n:] == [("Open project", (
        f"{bad}: marker 1 is on target vertex {stray}, which no face of the target mesh tgt.obj uses: it is not "
        f"on the surface, so Solve could not match it; delete the marker from its marker file {tmp_path / 'm.cons'} "
        "(or give it a vertex of the surface) and open the project again."))]
    assert window.state.project_path is None
