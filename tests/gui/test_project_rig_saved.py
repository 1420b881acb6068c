"""A project's own rig file (``<name>.rig.npz``, a rig built in the viewer) holds the rig shown when
the project is saved: after an undo back to an earlier rig, saving writes that rig again.  The
undo brought back the earlier rig with the file name of its first save, which a later rig had
replaced meanwhile: the project reopened with the later rig, silently."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui, QtWidgets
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


def test_saving_after_an_undo_to_an_earlier_built_rig_saves_that_rig(window, qtbot, demo, tmp_path, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    first, second = bumps(st.target, 2, 0.01), bumps(st.target, 3, 0.02)
    project = tmp_path / "p.dtvproj"
    st.set_rig(first, {"built_from": str(tmp_path / "a-source-rig.npz")})       # as a build ends
    window.save_project(project)
    st.set_rig(second, {"built_from": str(tmp_path / "another-source-rig.npz")})
    window.save_project(project)
    window.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is window, timeout=5000)
    QTest.keyClick(window.right, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)   # Undo: the first rig
    assert st.rig is first and st.dirty
    QTest.keyClick(window.right, Qt.Key.Key_S, Qt.KeyboardModifier.ControlModifier)   # Save project
    assert not st.dirty
    window.open_project(project)
    assert st.rig is not None and st.rig.K == first.K and st.rig_origin["built_from"].endswith("a-source-rig.npz")
    np.testing.assert_array_equal(st.rig.basis, first.basis)
    # and saving the reopened project again leaves its file as it is: the rig read from it
    before = (tmp_path / "p.rig.npz").stat().st_mtime_ns
    st.rename_marker(st.markers[0].id, "renamed")
    window.save_project(project)
    assert (tmp_path / "p.rig.npz").stat().st_mtime_ns == before
