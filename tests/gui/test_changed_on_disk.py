"""A source or target file changed on disk after it was loaded: Save says so (the project names
that file, which no longer holds the mesh used, so its reopen would leave the correspondence out),
and the export dialog says so and its manifest records it."""

from __future__ import annotations

import json

import pytest
from PySide6 import QtCore

from hosts import demo_from_files, press

pytestmark = pytest.mark.gui


def test_save_says_the_target_file_changed_on_disk(window, demo, tmp_path, dialogs):
    from dtviewer.core.meshio import write_obj

    st = demo_from_files(window, demo, tmp_path)
    proj = tmp_path / "p.dtvproj"
    window.save_project(proj)
    assert window.statusBar().currentMessage() == f"project saved to {proj}"
    assert dialogs.warnings == []
    scene = demo[0]
    write_obj(tmp_path / "tgt.obj", scene.target.vertices * 1.5 + 0.3, scene.target.faces)   # another mesh
    st.set_transfer_settings(unmatched_weight=0.5)          # an edit to save
    press(window, "Ctrl+S")
    target = tmp_path / "tgt.obj"
    text = (f"the target file {target} changed on disk after it was loaded: the project names that file, "
            "which no longer holds the mesh used here, so reopening the project reads the new content and "
            "leaves out the correspondence made on the mesh used. Load the file again (File > Load target) "
            "to work on its new content, or put the mesh used back in that file.")
    assert dialogs.warnings == [("Changed on disk", text)]
    assert window.statusBar().currentMessage().startswith(f"project saved to {proj}  ({text}")
    st.clear()


def test_export_manifest_says_the_target_file_changed_on_disk(window, demo, tmp_path, dialogs, qtbot):
    from dtviewer.core.meshio import write_obj

    st = demo_from_files(window, demo, tmp_path)
    scene = demo[0]
    paths = []
    for k in range(2):
        paths.append(tmp_path / f"walk-{k:02d}.obj")
        write_obj(paths[-1], scene.poses.vertices[k], scene.source.faces)
    window.load_poses(paths)
    d = window.export_dialog()
    try:
        assert "changed on disk" not in d.check_note.text()
        d.close()
        write_obj(tmp_path / "tgt.obj", scene.target.vertices * 1.5 + 0.3, scene.target.faces)
        press(window, "Ctrl+E")
        d = window._export_dialog
        target = tmp_path / "tgt.obj"
        line = (f"Target {target} changed on disk after it was loaded: the export uses the mesh loaded, not "
                "the file's new content, and its manifest says so (load the file again to use it).")
        assert d.check_note.isVisible() and line in d.check_note.text().split("\n")
        d.folder.setText(str(tmp_path / "out"))
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        d.wait()
        assert d.outcome == "done", d.status.text()
        manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
        assert manifest["changed_on_disk"] == {"target": str(target)}
    finally:
        d.close()
        st.clear()
