"""A value typed into a setting box but not committed (no Enter, no focus change: Xvfb without a
window manager has none) is what Save, Export and Quit take: the window commits pending edits
before every command, and closing never starts new work after its shutdown."""

from __future__ import annotations

import json

import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from hosts import demo_from_files, press

pytestmark = pytest.mark.gui


def type_into(window, box, text):
    """Select the box's text and type ``text``, as a user does, with no Enter and no Tab."""
    window.activateWindow()
    box.setFocus()
    QtWidgets.QApplication.processEvents()
    (box.lineEdit() if isinstance(box, QtWidgets.QAbstractSpinBox) else box).selectAll()
    QTest.keyClicks(box, text)
    QtWidgets.QApplication.processEvents()


def write_poses(demo, folder, n=3):
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    paths = []
    for k in range(n):
        p = folder / f"walk-{k:02d}.obj"
        write_obj(p, scene.poses.vertices[k], scene.source.faces)
        paths.append(p)
    return paths


def test_ctrl_s_saves_the_typed_w_closest_steps(window, demo, tmp_path, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    proj = tmp_path / "p.dtvproj"
    window.save_project(proj)
    assert not st.dirty
    old_steps = tuple(st.correspondence_params.w_closest)
    type_into(window, window.corr_panel.schedule, "1, 20, 300")
    assert tuple(st.correspondence_params.w_closest) == old_steps != (1.0, 20.0, 300.0)   # not committed
    press(window, "Ctrl+S")
    saved = json.loads(proj.read_text())
    assert tuple(st.correspondence_params.w_closest) == (1.0, 20.0, 300.0)
    assert tuple(saved["solve"]["w_closest"]) == (1.0, 20.0, 300.0)
    assert not st.dirty and not window.isWindowModified()
    st.clear()


def test_ctrl_s_saves_the_typed_unmatched_weight(window, demo, tmp_path, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    proj = tmp_path / "p.dtvproj"
    window.save_project(proj)
    type_into(window, window.timeline.unmatched, "2.5")
    assert window.timeline.unmatched.text() == "unmatched w 2.5"
    assert st.transfer_settings.unmatched_weight != 2.5                   # not committed yet
    press(window, "Ctrl+S")
    saved = json.loads(proj.read_text())
    assert st.transfer_settings.unmatched_weight == 2.5
    assert window.timeline.unmatched.text() == "unmatched w 2.500"
    assert saved["transfer"]["unmatched_weight"] == 2.5
    assert not st.dirty and not window.isWindowModified()
    st.clear()


def test_ctrl_e_exports_with_the_typed_unmatched_weight(window, demo, tmp_path, dialogs, qtbot):
    st = demo_from_files(window, demo, tmp_path)
    window.load_poses(write_poses(demo, tmp_path))
    QtWidgets.QApplication.processEvents()
    type_into(window, window.timeline.unmatched, "1.5")
    assert st.transfer_settings.unmatched_weight != 1.5
    press(window, "Ctrl+E")
    d = window._export_dialog
    try:
        assert st.transfer_settings.unmatched_weight == 1.5
        assert window.timeline.unmatched.text() == "unmatched w 1.500"
        d.folder.setText(str(tmp_path / "out"))
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        d.wait()
        manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
        assert manifest["unmatched_weight"] == 1.5
    finally:
        d.close()
        st.clear()
