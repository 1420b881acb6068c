"""The rig's Tikhonov weight is kept exactly when the Rig dock's box shows it rounded (it had 6
decimals: a project's 2.5e-7 read 0.000000): focus passing through the box (Tab) changes nothing, a value
typed there is taken.  Tabbing through it set the model's Tikhonov to the rounded 0.0 (an undo
step, the rig results out of date and solved again with another regularisation)."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def bumps(target, k: int, scale: float):
    from dtviewer.core.subspace import TargetBasis

    basis = np.zeros((k,) + target.vertices.shape)
    for j in range(k):
        basis[j, j::k, j % 3] = scale * (j + 1)
    return TargetBasis(target.vertices.copy(), basis, [f"b{j}" for j in range(k)])


def tab_through(window, box, text=None):
    """Focus ``box`` as Tab does, type ``text`` (select-all first) if given, then press Tab."""
    window.activateWindow()
    box.setFocus(Qt.FocusReason.TabFocusReason)
    QtWidgets.QApplication.processEvents()
    if text is not None:
        box.lineEdit().selectAll()
        QTest.keyClicks(box.lineEdit(), text)
    QTest.keyClick(box.lineEdit(), Qt.Key.Key_Tab)
    QtWidgets.QApplication.processEvents()


def test_tabbing_through_the_box_keeps_a_tikhonov_it_shows_rounded(window, demo, tmp_path, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    rig = bumps(st.target, 3, 0.01)
    rig.save(tmp_path / "rig.npz")
    window.load_rig(tmp_path / "rig.npz")
    st.set_rig_settings(tikhonov=2.5e-7)             # as a project written with it reopens
    box = window.rig_panel.tikhonov
    assert box.text() == "2.5e-07"                     # shown (it read 0.000000 at 6 decimals)
    steps = st.undo_stack.undo_text
    tab_through(window, box)
    assert st.rig_settings.tikhonov == 2.5e-7 and st.undo_stack.undo_text == steps
    tab_through(window, box, "0.001")                # typed: taken
    assert st.rig_settings.tikhonov == 0.001 and "shown rounded" not in box.toolTip()
    st.set_rig_settings(tikhonov=2.5e-7)
    tab_through(window, box, "0")                    # a 0 typed over it is a 0
    assert st.rig_settings.tikhonov == 0.0
    st.clear()
