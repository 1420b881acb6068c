"""A project is saved with the correspondence and the rig the window shows even when the file it
came from is gone since it was loaded or saved (deleted by another program): after the "Changed on
disk" question's "Save anyway", the save writes the project's own ``<name>.corr.npz`` /
``<name>.rig.npz`` and says so.  It referred to the missing files, and the project reopened
without them ("Not loaded")."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hosts import demo_from_files, press
from test_changed_on_disk import _answer, _stop

pytestmark = pytest.mark.gui


def bumps(target, k: int, scale: float):
    from dtviewer.core.subspace import TargetBasis

    basis = np.zeros((k,) + target.vertices.shape)
    for j in range(k):
        basis[j, j::k, j % 3] = scale * (j + 1)
    return TargetBasis(target.vertices.copy(), basis, [f"b{j}" for j in range(k)])


def test_a_deleted_correspondence_and_rig_file_are_saved_with_the_project(window, demo, tmp_path, dialogs, qtbot):
    st = demo_from_files(window, demo, tmp_path)
    ext = tmp_path / "ext"
    ext.mkdir()
    window.save_correspondence(ext / "corr.npz")
    rig = bumps(st.target, 3, 0.01)
    rig.save(ext / "rig.npz")
    window.load_rig(ext / "rig.npz")
    assert st.correspondence_path == ext / "corr.npz" and st.rig is not None
    pairs, blend = st.correspondence.pairs.copy(), st.rig.basis.copy()
    (ext / "corr.npz").unlink()
    (ext / "rig.npz").unlink()
    project = tmp_path / "p.dtvproj"
    st.rename_marker(st.markers[0].id, "renamed")          # something to save
    st.project_path = project
    seen = _answer(qtbot, "Save anyway")
    press(window, "Ctrl+S")
    _stop(seen)
    assert "corr.npz" in seen["text"]                     # asked first, naming the file gone
    saved = json.loads(project.read_text())
    assert saved["correspondence"] == "p.corr.npz" and (tmp_path / "p.corr.npz").is_file()
    assert saved["rig"]["path"] == "p.rig.npz" and (tmp_path / "p.rig.npz").is_file()
    line = window.statusBar().currentMessage()
    assert "corr.npz is gone or changed" in line and "rig.npz is gone or changed" in line
    st.clear()
    window.open_project(project)
    assert window.errors == [] and st.status("correspondence") == "current"
    assert np.array_equal(st.correspondence.pairs, pairs) and np.array_equal(st.rig.basis, blend)
    st.clear()


def test_a_correspondence_file_still_there_stays_referenced(window, demo, tmp_path, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    ext = tmp_path / "ext"
    ext.mkdir()
    window.save_correspondence(ext / "corr.npz")
    window.save_project(tmp_path / "p.dtvproj")
    assert json.loads((tmp_path / "p.dtvproj").read_text())["correspondence"] == "ext/corr.npz"
    assert not (tmp_path / "p.corr.npz").exists()
    st.clear()
