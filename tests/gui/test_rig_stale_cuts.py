"""Rig mode: 'Keep cuts open' is part of what a rig is built for only where it changes the rig, on
a target (or source) with coincident vertices (tests/gui/test_rig_cuts.py: the lips).  On meshes
without any, building again with the box ticked gives the same rig, so ticking it leaves the rig
current: the Rig dock offers no Build again and the export does not ask."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.weld import weld
from test_rig_mode import _open, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def test_keep_cuts_on_meshes_without_coincident_vertices_leaves_the_rig_current(window, qtbot, face,  # noqa: F811
                                                                                dialogs):
    _open(window, face)
    st, panel, scene = window.state, window.rig_panel, face["scene"]
    assert weld(scene.target.vertices) is None and weld(scene.source.vertices) is None   # no cuts at all
    source_rig = str(face["source_rig"])
    window.build_rig(source_rig)
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    built = st.rig
    assert not st.transfer_settings.keep_cuts and st.rig_build_stale() == ""

    box = window.timeline.cuts_box                       # a real click on 'Keep cuts open'
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=box.rect().center())
    assert st.transfer_settings.keep_cuts and st.rig is built
    assert st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()

    # building again with the box ticked gives the same rig: that is why it is not out of date
    window.build_rig(source_rig)
    qtbot.waitUntil(lambda: st.rig is not built and not panel.building, timeout=60000)
    diag = bbox_diagonal(scene.target.vertices)
    assert st.rig_origin["keep_cuts"] is True
    np.testing.assert_allclose(st.rig.basis, built.basis, rtol=0, atol=1e-9 * diag)
    assert st.rig_build_stale() == ""
    # ... and unticking it after that build leaves the new rig current too
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=box.rect().center())
    assert not st.transfer_settings.keep_cuts and st.rig_build_stale() == "" and panel.again_button.isHidden()
    # the unmatched weight still counts wherever it is
    st.set_transfer_settings(unmatched_weight=1.0)
    assert st.rig_build_stale() == "built with unmatched w 0.1 (now 1)"
