"""Rig mode: a rig-mode export of a rig out of date (built with other transfer settings than the
current ones) is not written silently.  The click on Export asks, naming what is out of date:
Cancel writes nothing, Export free vertices writes the free transfer with the current settings,
Build again builds the rig with them (nothing written); the export of the rebuilt rig records the
settings it was built with, which are the current ones."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtCore
from PySide6.QtTest import QTest

from dtviewer.core.meshio import bbox_diagonal
from test_rig_mode import _click_when_asked, _open, face  # noqa: F401 - the fixture
from test_rig_stale_settings import _core_rig, _type_unmatched_weight

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton
STALE = "built with unmatched w 0.1 (now 1)"


def _click_export(qtbot, dialog, out, answer):
    """Export to ``out`` as OBJ without the extras by a click on Export, answering ``answer`` to the
    out-of-date rig's question; returns the question's text (None when none was asked)."""
    dialog.folder.setText(str(out))
    dialog.format.setCurrentText("obj")
    dialog.extras.setChecked(False)
    seen = _click_when_asked(qtbot, answer)
    QTest.mouseClick(dialog.export_button, LEFT)
    qtbot.wait(100)
    return seen.get("text")


def test_an_out_of_date_rig_is_not_exported_silently(window, qtbot, face, dialogs, tmp_path):  # noqa: F811
    from dtviewer.core.rig_export import read_rig_csv
    from dtviewer.core.subspace import SubspaceTransfer

    _open(window, face)
    st, panel, scene = window.state, window.rig_panel, face["scene"]
    window.build_rig(str(face["source_rig"]))
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    built = st.rig
    _type_unmatched_weight(qtbot, window, "1")
    assert st.rig is built and st.rig_build_stale() == STALE

    dialog = window.export_dialog()
    assert dialog.rig_mode.isChecked()
    # Cancel: nothing written, the dialog says why
    asked = _click_export(qtbot, dialog, tmp_path / "cancelled", "Cancel")
    assert asked is not None and asked.startswith(f"The rig is out of date ({STALE}):")
    assert not dialog.exporter.busy and dialog.outcome == "" and not (tmp_path / "cancelled").exists()
    assert dialog.status.text() == (f"nothing written: the rig is out of date ({STALE}); build it again "
                                    "(Rig dock) or export the free vertices")

    # Export free vertices: rig mode off, the free transfer with the current weight
    asked = _click_export(qtbot, dialog, tmp_path / "free", "Export free vertices")
    assert asked is not None and STALE in asked and not dialog.rig_mode.isChecked()
    dialog.wait(300000)
    assert dialog.outcome == "done", dialog.status.text()
    m = json.loads((tmp_path / "free" / "manifest.json").read_text())
    assert "mode" not in m and m["unmatched_weight"] == 1.0 and not (tmp_path / "free" / "weights.csv").exists()

    # Build again: nothing written, the rig built again with w = 1, current
    dialog.rig_mode.setChecked(True)
    asked = _click_export(qtbot, dialog, tmp_path / "again", "Build again")
    assert asked is not None and STALE in asked and not (tmp_path / "again").exists()
    assert dialog.status.text().startswith("nothing written: the rig is being built again")
    qtbot.waitUntil(lambda: st.rig is not built and not panel.building, timeout=60000)
    diag = bbox_diagonal(scene.target.vertices)
    expected = _core_rig(face, 1.0)
    np.testing.assert_allclose(st.rig.basis, expected.basis, rtol=0, atol=1e-9 * diag)
    assert st.rig_build_stale() == ""

    # the current rig exports without a question; its manifest records the weight it was built with
    out = tmp_path / "rig"
    dialog.folder.setText(str(out))
    QTest.mouseClick(dialog.export_button, LEFT)
    dialog.wait(300000)
    assert dialog.outcome == "done", dialog.status.text()
    m = json.loads((out / "manifest.json").read_text())
    assert m["mode"] == "subspace" and m["rig_built"] is True and m["unmatched_weight"] == 1.0
    assert m["keep_cuts"] is False
    _, frames, W = read_rig_csv(out / "weights.csv")
    T = SubspaceTransfer(scene.target, expected, face["corr"].pairs, source=scene.source, unmatched_weight=1.0)
    for k in (0, len(scene.poses) - 1):
        np.testing.assert_allclose(W[k], T.weights(scene.poses.vertices[k]), rtol=0, atol=1e-6)
    dialog.close()
