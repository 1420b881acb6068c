"""Rig mode: a rig built in the viewer goes through the correspondence, which is part of what it is
built for.  A correspondence solved again for other inputs after the build makes the rig out of
date (the Rig dock says so and offers Build again, the export asks first); an undo back to the
correspondence it was built through makes it current again.  The project records the
correspondence's fingerprint; a rig loaded from a file, or a project without the record, is not
compared with it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from dtviewer.core.meshio import bbox_diagonal
from test_document import type_into
from test_rig_mode import _open, face  # noqa: F401 - the fixture
from test_rig_stale_export import _click_export

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton
STALE = "built through another correspondence (other solve settings)"


def _solve_with_other_settings(qtbot, window):
    """Type another smoothness weight and a short schedule into the Correspondence dock, click Solve."""
    panel, st = window.corr_panel, window.state
    window.docks["Correspondence"].raise_()
    type_into(qtbot, panel.w_smooth, "2")
    type_into(qtbot, panel.schedule, "1, 10")
    assert st.correspondence is None                         # out of date, not solved yet
    QTest.mouseClick(panel.solve_button, LEFT)
    qtbot.waitUntil(lambda: not panel.running and st.correspondence is not None, timeout=120000)
    QtWidgets.QApplication.processEvents()
    return st.correspondence


def test_a_rig_built_through_another_correspondence_is_out_of_date(window, qtbot, face, dialogs,  # noqa: F811
                                                                  tmp_path):
    from dtviewer.app.project import read_project, restore_state, save_state
    from dtviewer.app.state import AppState
    from dtviewer.core.subspace import build_target_rig, load_target_basis

    _open(window, face)
    st, panel, scene = window.state, window.rig_panel, face["scene"]
    first = AppState.built_through(face["corr"])
    source_rig = str(face["source_rig"])
    window.build_rig(source_rig)
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    built = st.rig
    assert st.rig_origin == {"built_from": source_rig, "correspondence_fingerprint": first}
    assert st.rig_build_stale() == "" and panel.again_button.isHidden()

    corr = _solve_with_other_settings(qtbot, window)
    assert corr is not face["corr"] and corr.params["w_smooth"] == 2.0 and st.rig is built
    assert st.rig_build_stale() == STALE
    assert panel.info.text().endswith(f"; out of date ({STALE}): Build again to bring it up to date")
    assert not panel.again_button.isHidden()

    # the export asks first (Cancel: nothing written)
    dialog = window.export_dialog()
    assert dialog.rig_mode.isChecked()
    asked = _click_export(qtbot, dialog, tmp_path / "cancelled", "Cancel")
    assert asked is not None and asked.startswith(f"The rig is out of date ({STALE}):")
    assert dialog.outcome == "" and not (tmp_path / "cancelled").exists()
    dialog.close()

    # saved while out of date: the project records the correspondence the rig went through
    stale_path = tmp_path / "stale.dtvproj"
    save_state(stale_path, st)
    data = json.loads(stale_path.read_text())
    assert data["rig"]["correspondence_fingerprint"] == first
    back = AppState()
    restore_state(read_project(stale_path), back, stale_path)
    assert back.rig_origin["correspondence_fingerprint"] == first and back.rig_build_stale() == STALE
    # a project written before the record: compared by its settings alone, as before
    del data["rig"]["correspondence_fingerprint"]
    old_path = tmp_path / "old.dtvproj"
    old_path.write_text(json.dumps(data))
    old = AppState()
    restore_state(read_project(old_path), old, old_path)
    assert old.rig is not None and "correspondence_fingerprint" not in old.rig_origin and old.rig_build_stale() == ""

    # undo the two setting edits: the correspondence the rig was built through is current again
    window.act["undo"].trigger()
    window.act["undo"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is face["corr"] and st.rig is built and st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()
    window.act["redo"].trigger()
    window.act["redo"].trigger()
    QtWidgets.QApplication.processEvents()
    assert st.correspondence is corr and st.rig_build_stale() == STALE and not panel.again_button.isHidden()

    # Build again (a real click): the core's rig through the new correspondence, current
    QTest.mouseClick(panel.again_button, LEFT)
    qtbot.waitUntil(lambda: st.rig is not built and not panel.building, timeout=60000)
    srig = load_target_basis(face["source_rig"], scene.source, role="source")
    expected = build_target_rig(scene.source, srig, scene.target, corr.pairs)
    diag = bbox_diagonal(scene.target.vertices)
    np.testing.assert_allclose(st.rig.basis, expected.basis, rtol=0, atol=1e-9 * diag)
    assert st.rig_origin == {"built_from": source_rig,
                             "correspondence_fingerprint": AppState.built_through(corr)}
    assert st.rig_build_stale() == "" and panel.again_button.isHidden()

    # a rig loaded from a file was not built here: no correspondence to compare, never out of date
    window.load_any([face["rig_path"]])
    QtWidgets.QApplication.processEvents()
    assert st.rig_origin == {"path": str(face["rig_path"])} and st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()
