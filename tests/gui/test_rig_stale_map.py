"""Rig mode: the correspondence a rig is built through is its triangle map as well as its inputs.
The rig records the hash of the map's pairs beside the correspondence's fingerprint (meshes,
markers, solve settings), so another map of the same inputs (another file, an edited one) makes
the rig out of date, and the map it was built through, loaded again, makes it current.  A project
written before the map's hash is compared by the inputs alone, as before."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from PySide6 import QtWidgets

from dtviewer.core.meshio import bbox_diagonal
from test_rig_mode import _open, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui

STALE = "built through another correspondence (another triangle map of the same inputs)"


def _edited_map(face, path):  # noqa: F811
    """The face's correspondence with the target triangles of a tenth of its pairs moved to their
    neighbours: the same meshes, markers and solve settings, another map."""
    corr = face["corr"]
    pairs = corr.pairs.copy()
    n_target = face["scene"].target.n_faces
    rows = np.arange(0, len(pairs), 10)
    pairs[rows, 1] = (pairs[rows, 1] + 1) % n_target
    edited = replace(corr, pairs=pairs)
    edited.save(path)
    return edited


def test_another_map_of_the_same_inputs_makes_the_rig_out_of_date(window, qtbot, face, dialogs,  # noqa: F811
                                                                  tmp_path):
    from dtviewer.app.project import read_project, restore_state, save_state
    from dtviewer.app.state import AppState, map_fingerprint
    from dtviewer.core.subspace import build_target_rig, load_target_basis

    _open(window, face)
    st, panel, scene = window.state, window.rig_panel, face["scene"]
    source_rig = str(face["source_rig"])
    window.build_rig(source_rig)
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    built = st.rig
    record = st.rig_origin["correspondence_fingerprint"]
    assert record == list(AppState.correspondence_fingerprint(face["corr"])) + [map_fingerprint(face["corr"])]
    assert st.rig_build_stale() == ""

    edited = _edited_map(face, tmp_path / "edited.corr.npz")
    window.load_any([tmp_path / "edited.corr.npz"])            # as a drop
    QtWidgets.QApplication.processEvents()
    loaded = st.correspondence
    assert loaded is not face["corr"] and np.array_equal(loaded.pairs, edited.pairs)
    assert st.result("correspondence").fingerprint == tuple(record[:4])     # the same inputs ...
    assert st.rig_build_stale() == STALE                                     # ... another map
    assert panel.info.text().endswith(f"; out of date ({STALE}): Build again to bring it up to date")
    assert not panel.again_button.isHidden()
    # the rig built through that map is another rig: why it is out of date
    srig = load_target_basis(face["source_rig"], scene.source, role="source")
    other = build_target_rig(scene.source, srig, scene.target, edited.pairs)
    diag = bbox_diagonal(scene.target.vertices)
    assert np.abs(other.basis - built.basis).max() > 1e-6 * diag

    # saved and reopened: the project records the map's hash, the rig reopens out of date
    path = tmp_path / "p.dtvproj"
    save_state(path, st)
    data = json.loads(path.read_text())
    assert data["rig"]["correspondence_fingerprint"] == record
    back = AppState()
    restore_state(read_project(path), back, path)
    assert back.rig_build_stale() == STALE
    # a project written before the map's hash (four entries): compared by the inputs alone, as before
    data["rig"]["correspondence_fingerprint"] = record[:4]
    old_path = tmp_path / "old.dtvproj"
    old_path.write_text(json.dumps(data))
    old = AppState()
    restore_state(read_project(old_path), old, old_path)
    assert old.rig is not None and old.rig_origin["correspondence_fingerprint"] == record[:4]
    assert old.rig_build_stale() == ""

    # the map it was built through, loaded again (a new object of the same pairs): current again
    window.load_any([face["root"] / "corr.npz"])
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is not face["corr"] and st.rig is built
    assert st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()
