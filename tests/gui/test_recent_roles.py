"""File > Open recent opens each file as what it was opened as: a source mesh as the source (it
was loaded as the target when a source was loaded), a target as the target, poses as poses,
markers as markers."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt

pytestmark = pytest.mark.gui


def click_recent(qtbot, window, text):
    """Open File > Open recent as a menu and click its item ``text``."""
    menu = window.recent_menu
    menu.popup(window.mapToGlobal(window.rect().center()))
    qtbot.waitUntil(menu.isVisible)
    act = next(a for a in menu.actions() if a.text() == text)
    qtbot.mouseClick(menu, Qt.MouseButton.LeftButton, pos=menu.actionGeometry(act).center())
    QtWidgets.QApplication.processEvents()


def test_open_recent_opens_each_file_as_its_role(window, demo, tmp_path, dialogs, qtbot):
    import numpy as np

    from dtviewer.core.markers import save_markers
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "pony.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "pony-fat.obj", scene.source.vertices * 1.1, scene.source.faces)
    write_obj(tmp_path / "camel.obj", scene.target.vertices, scene.target.faces)
    poses = tmp_path / "walk"
    for k in range(2):
        write_obj(poses / f"walk-{k:02d}.obj", scene.poses.vertices[k], scene.source.faces)
    save_markers(tmp_path / "m.json", scene.markers)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "pony-fat.obj")
    window.load_source(tmp_path / "pony.obj")
    window.load_target(tmp_path / "camel.obj")
    window.load_poses([str(poses)])
    window.load_markers(tmp_path / "m.json")
    assert [a.text() for a in window.recent_menu.actions()][:5] == [
        f"{tmp_path / 'm.json'} (markers)", f"{poses} (poses)", f"{tmp_path / 'camel.obj'} (target)",
        f"{tmp_path / 'pony.obj'} (source)", f"{tmp_path / 'pony-fat.obj'} (source)"]
    click_recent(qtbot, window, f"{tmp_path / 'pony-fat.obj'} (source)")
    assert st.source.path == tmp_path / "pony-fat.obj"
    np.testing.assert_allclose(st.source.vertices, scene.source.vertices * 1.1, atol=1e-9)
    assert st.target.path == tmp_path / "camel.obj"
    st.set_markers(scene.markers)
    window.load_target(tmp_path / "pony.obj")            # another target for a moment
    click_recent(qtbot, window, f"{tmp_path / 'camel.obj'} (target)")
    assert st.target.path == tmp_path / "camel.obj" and st.source.path == tmp_path / "pony-fat.obj"
    window.load_source(tmp_path / "pony.obj")
    st.set_poses(None, [])
    assert st.poses is None
    click_recent(qtbot, window, f"{poses} (poses)")
    assert st.poses is not None and len(st.poses) == 2 and st.source.path == tmp_path / "pony.obj"
    st.set_markers([])
    click_recent(qtbot, window, f"{tmp_path / 'm.json'} (markers)")
    assert len(st.markers) == len(scene.markers)
    assert window.errors == []
    st.clear()
