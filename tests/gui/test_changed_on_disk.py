"""An input changed on disk after it was loaded -- a mesh, a pose file, the markers file, the
correspondence's file, the rig's -- is told before its result is used: Save and Export ask first
(Reload, Save/Export anyway, Cancel), the export dialog's line names it and the manifest records it.
It is judged by the file's content where its stat cannot tell: a file rewritten with the same bytes
(touched) is no change; a same-size rewrite with its mtime put back is one.  Real files, rewritten
in place."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

from hosts import demo_from_files, press

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton


def _answer(qtbot, label):
    """Click ``label`` of the "Changed on disk" question as soon as it is shown; returns what was
    asked (``{"text": ...}``, empty when nothing was)."""
    seen = {}

    def click():
        box = QtWidgets.QApplication.activeModalWidget()
        if not isinstance(box, QtWidgets.QMessageBox) or box.windowTitle() != "Changed on disk":
            if not seen.get("stop"):
                QtCore.QTimer.singleShot(20, click)
            return
        seen["text"] = box.text()
        qtbot.mouseClick(next(b for b in box.buttons() if b.text().replace("&", "") == label), LEFT)

    QtCore.QTimer.singleShot(0, click)
    return seen


def _stop(seen):
    seen["stop"] = True


def _rewrite_keeping_size_and_mtime(path, data: bytes) -> None:
    """``path`` rewritten in place with ``data`` (the same length), its mtime put back: size, mtime and
    inode as they were."""
    st = os.stat(path)
    assert len(data) == st.st_size
    with open(path, "r+b") as fh:
        fh.write(data)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def _moved_obj(path, dz: float) -> bytes:
    """The OBJ at ``path`` with its first vertex's z replaced by ``dz`` written in as many characters."""
    lines = path.read_bytes().split(b"\n")
    k = next(i for i, line in enumerate(lines) if line.startswith(b"v "))
    parts = lines[k].split(b" ")
    old = parts[3]
    new = f"{dz:.{max(len(old) - 3, 1)}f}".encode()[: len(old)].ljust(len(old), b"0")
    assert len(new) == len(old) and new != old
    parts[3] = new
    lines[k] = b" ".join(parts)
    return b"\n".join(lines)


def _with_poses(window, demo, tmp_path):
    scene = demo[0]
    from dtviewer.core.meshio import write_obj

    paths = []
    for k in range(2):
        paths.append(tmp_path / f"walk-{k:02d}.obj")
        write_obj(paths[-1], scene.poses.vertices[k], scene.source.faces)
    window.load_poses(paths)
    return paths


def test_save_asks_before_saving_a_target_changed_on_disk_and_reload_reads_it(window, demo, tmp_path, qtbot, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    proj = tmp_path / "p.dtvproj"
    seen = _answer(qtbot, "Save anyway")
    window.save_project(proj)
    _stop(seen)
    assert "text" not in seen and window.statusBar().currentMessage() == f"project saved to {proj}"
    target = tmp_path / "tgt.obj"
    new = _moved_obj(target, 0.25)
    _rewrite_keeping_size_and_mtime(target, new)          # size, mtime, inode: as they were
    st.set_transfer_settings(unmatched_weight=0.5)        # an edit to save
    written = proj.read_bytes()

    seen = _answer(qtbot, "Cancel")                       # Cancel: nothing written
    press(window, "Ctrl+S")
    assert seen["text"].startswith(f"Before saving the project: the target file {target} changed on disk after "
                                   "it was loaded.")
    assert proj.read_bytes() == written and st.dirty
    assert window.statusBar().currentMessage() == (f"saving the project cancelled: nothing written (the target file "
                                                   f"{target} changed on disk)")

    seen = _answer(qtbot, "Save anyway")                  # saved, the status line names the file
    press(window, "Ctrl+S")
    assert "text" in seen and proj.read_bytes() != written and not st.dirty
    assert window.statusBar().currentMessage().startswith(f"project saved to {proj}  (the target file {target} "
                                                          "changed on disk after it was loaded")

    old = st.target
    st.set_transfer_settings(unmatched_weight=0.25)
    written = proj.read_bytes()
    seen = _answer(qtbot, "Reload")                       # Reload: the file read again, nothing saved
    press(window, "Ctrl+S")
    qtbot.waitUntil(lambda: st.target is not old, timeout=20000)
    from dtviewer.core.meshio import load_mesh

    assert np.array_equal(st.target.vertices, load_mesh(target).vertices)
    assert not np.array_equal(st.target.vertices, old.vertices)
    assert proj.read_bytes() == written
    seen = _answer(qtbot, "Save anyway")
    press(window, "Ctrl+S")                               # nothing changed on disk now: no question
    _stop(seen)
    assert "text" not in seen and window.statusBar().currentMessage() == (
        f"project saved to {proj}  (the correspondence was made for other meshes; it is not stored in the project)")
    st.clear()


def test_a_touched_file_is_no_change(window, demo, tmp_path, qtbot, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    paths = _with_poses(window, demo, tmp_path)
    for f in [tmp_path / "tgt.obj", paths[0]]:
        f.write_bytes(f.read_bytes())                     # the same bytes written again: a new mtime
    markers = tmp_path / "m.json"
    window.save_markers(markers)
    window.load_markers(markers)
    st.rename_marker(st.markers[0].id, "renamed")
    window.save_markers(markers)                          # the window's own write over the file it loaded
    from dtviewer.app.session import changed_on_disk

    assert st.markers_file is not None and changed_on_disk(st) == {}
    d = window.export_dialog()
    try:
        assert not d.check_note.isVisible() and d.check_note.text() == ""
    finally:
        d.close()
        st.clear()


def test_every_input_changed_on_disk_is_said_by_the_export_and_its_manifest(window, demo, tmp_path, qtbot, dialogs):
    from dtviewer.core.subspace import TargetBasis

    scene, corr = demo
    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    poses = _with_poses(window, demo, tmp_path)
    markers, corr_file, rig_file = tmp_path / "m.json", tmp_path / "c.npz", tmp_path / "rig.npz"
    window.save_markers(markers)
    window.load_markers(markers)
    corr.save(corr_file)
    window.load_correspondence(corr_file)
    rng = np.random.default_rng(3)
    TargetBasis(scene.target.vertices.copy(), rng.normal(size=(2, scene.target.n_vertices, 3)) * 0.01,
                ["a", "b"]).save(rig_file)
    window.load_rig(rig_file)
    assert st.rig is not None and st.correspondence is not None and len(st.markers) == len(scene.markers)

    d = window.export_dialog()
    try:
        assert d.check_note.text() == ""
        d.close()
        # each rewritten in place, its size and mtime kept
        _rewrite_keeping_size_and_mtime(poses[1], _moved_obj(poses[1], 0.5))
        data = markers.read_bytes()
        _rewrite_keeping_size_and_mtime(markers, data.replace(b'"source": 0', b'"source": 1', 1)
                                        if b'"source": 0' in data else data[:-2] + b" }")
        for f in (corr_file, rig_file):
            b = bytearray(f.read_bytes())
            b[len(b) // 2] ^= 0xFF                        # one byte flipped inside the archive
            _rewrite_keeping_size_and_mtime(f, bytes(b))
        press(window, "Ctrl+E")
        d = window._export_dialog
        lines = d.check_note.text().split("\n")
        assert lines == [
            f"The source poses' file {poses[1]} changed on disk after they were loaded: the export uses what was "
            "loaded, not the new content, and its manifest says so (load it again to use it).",
            f"The markers file {markers} changed on disk after it was loaded: the export uses what was loaded, not "
            "the new content, and its manifest says so (load it again to use it).",
            f"The correspondence file {corr_file} changed on disk after it was loaded: the export uses what was "
            "loaded, not the new content, and its manifest says so (load it again to use it).",
            f"The rig file {rig_file} changed on disk after it was loaded: the export uses what was loaded, not the "
            "new content, and its manifest says so (load it again to use it).",
        ]
        d.rig_mode.setChecked(False)
        d.folder.setText(str(tmp_path / "out"))
        seen = _answer(qtbot, "Export anyway")
        qtbot.mouseClick(d.export_button, LEFT)
        assert seen["text"].startswith(f"Before exporting: the source poses' file {poses[1]}; the markers file "
                                       f"{markers}; the correspondence file {corr_file}; the rig file {rig_file} "
                                       "changed on disk after they were loaded.")
        d.wait()
        assert d.outcome == "done", d.status.text()
        manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
        assert manifest["changed_on_disk"] == {"poses": [str(poses[1])], "markers": str(markers),
                                               "correspondence": str(corr_file), "rig": str(rig_file)}
    finally:
        d.close()
        st.clear()


def test_export_cancelled_at_the_question_writes_nothing(window, demo, tmp_path, qtbot, dialogs):
    st = demo_from_files(window, demo, tmp_path)
    _with_poses(window, demo, tmp_path)
    target = tmp_path / "tgt.obj"
    _rewrite_keeping_size_and_mtime(target, _moved_obj(target, 0.75))
    press(window, "Ctrl+E")
    d = window._export_dialog
    try:
        line = (f"Target {target} changed on disk after it was loaded: the export uses the mesh loaded, not "
                "the file's new content, and its manifest says so (load the file again to use it).")
        assert d.check_note.isVisible() and d.check_note.text().split("\n") == [line]
        d.folder.setText(str(tmp_path / "out"))
        seen = _answer(qtbot, "Cancel")
        qtbot.mouseClick(d.export_button, LEFT)
        assert seen["text"].startswith(f"Before exporting: the target file {target} changed on disk")
        assert not d.exporter.busy and not (tmp_path / "out").exists()
        assert d.status.text() == ("nothing written: inputs changed on disk (the line above); export again once "
                                   "they are reloaded, or to export what was loaded")
    finally:
        d.close()
        st.clear()


def test_closing_answered_save_whose_changed_on_disk_question_is_cancelled_does_not_close(window, demo, tmp_path,
                                                                                         qtbot, dialogs):
    """Closing with unsaved changes, answered Save; the save asks about a target changed on disk and
    that is cancelled: nothing is saved, so the window must not close (Save project reported the
    save as done and the window closed, the changes lost)."""
    st = demo_from_files(window, demo, tmp_path)
    proj = tmp_path / "p.dtvproj"
    window.save_project(proj)
    saved = proj.read_bytes()
    st.set_transfer_settings(unmatched_weight=0.5)             # an unsaved change
    target = tmp_path / "tgt.obj"
    target.write_bytes(_moved_obj(target, 0.25))
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Save  # "Save them before closing?"
    seen = _answer(qtbot, "Cancel")
    window.ask_on_close = True
    try:
        assert window.maybe_save("closing") is False
    finally:
        window.ask_on_close = False
        _stop(seen)
    assert "text" in seen and st.dirty and proj.read_bytes() == saved
