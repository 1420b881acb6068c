"""Export dialog: the expected files with the core's transferred frames, extras and manifest;
confirmation before overwriting; Cancel leaves nothing that looks complete."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets

pytestmark = pytest.mark.gui


@pytest.fixture
def frames(reference_frames):
    return reference_frames


def open_solved_demo(window, demo):
    window.open_demo("creature")
    window.state.set_correspondence(demo[1])
    QtWidgets.QApplication.processEvents()


def dialog_for(window, folder, fmt="obj", first=3, last=7, extras=True):
    d = window.export_dialog()
    d.format.setCurrentText(fmt)
    d.first.setValue(first)
    d.last.setValue(last)
    d.folder.setText(str(folder))
    d.extras.setChecked(extras)
    return d


def test_export_writes_the_expected_files(window, demo, frames, tmp_path, dialogs):
    from dtviewer.core.meshio import load_mesh

    scene, corr = demo
    open_solved_demo(window, demo)
    out = tmp_path / "obj"
    d = dialog_for(window, out)
    try:
        d.export_button.click()
        d.wait()
        assert d.outcome == "done", d.status.text()
        names = scene.poses.names[2:7]
        expect = {f"{n}.obj" for n in names} | {"markers.json", "markers.cons", "correspondence.npz",
                                                  "manifest.json"}
        assert {p.name for p in out.iterdir()} == expect
        assert {p.name for p in d.outputs} == expect
        for k, n in zip(range(2, 7), names):
            m = load_mesh(out / f"{n}.obj")
            np.testing.assert_array_equal(m.vertices.astype(np.float32), frames[k].astype(np.float32))
            np.testing.assert_array_equal(m.faces, scene.target.faces)
        man = json.loads((out / "manifest.json").read_text())
        assert man["format"] == "dtviewer-transfer" and man["output_format"] == "obj"
        assert [(f["index"], f["name"], f["output"]) for f in man["frames"]] == \
            [(k, n, f"{n}.obj") for k, n in zip(range(2, 7), names)]
        assert man["frame_range"] == [2, 6] and man["pins"] == []
        from dtviewer.core.correspondence import load_correspondence
        from dtviewer.core.markers import load_markers

        back = load_correspondence(out / "correspondence.npz", scene.source, scene.target)
        assert np.array_equal(back.pairs, corr.pairs)
        for name in ("markers.json", "markers.cons"):
            assert np.array_equal(load_markers(out / name).pairs, scene.markers.pairs)
        # glb: one file, every frame a morph target
        from dtviewer.core.export import read_glb

        d.format.setCurrentText("glb")
        d.folder.setText(str(tmp_path / "glb"))
        d.extras.setChecked(False)
        d.export_button.click()
        d.wait()
        assert d.outcome == "done"
        assert {p.name for p in (tmp_path / "glb").iterdir()} == {"sequence.glb", "manifest.json"}
        glb = read_glb(tmp_path / "glb" / "sequence.glb")
        np.testing.assert_allclose(glb.frames(), frames[2:7], atol=1e-5)
        assert glb.target_names == names
    finally:
        d.close()
    assert dialogs.warnings == []


def test_existing_files_need_confirmation(window, demo, tmp_path, dialogs):
    open_solved_demo(window, demo)
    out = tmp_path / "again"
    d = dialog_for(window, out, first=1, last=2, extras=False)
    try:
        assert d.start()
        d.wait()
        first = out / f"{demo[0].poses.names[0]}.obj"
        stamp = first.stat().st_mtime_ns
        first.write_text("edited by the user\n")
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
        assert d.start() is False
        assert len(dialogs.questions) == 1 and "3 of the output files already exist" in dialogs.questions[0]
        assert first.read_text() == "edited by the user\n"          # untouched
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert d.start()
        d.wait()
        assert d.outcome == "done" and "edited" not in first.read_text() and "\nf " in first.read_text()
        assert first.stat().st_mtime_ns != stamp
    finally:
        d.close()


def test_cancel_after_the_first_file_leaves_the_folder_as_it_was(window, demo, tmp_path):
    open_solved_demo(window, demo)
    out = tmp_path / "cancel"
    d = dialog_for(window, out, first=1, last=len(demo[0].poses), extras=True)
    try:
        assert d.start()
        job = d.job

        def cancel_after_first_file(p):          # runs on the worker, before its next step
            if p.phase == "export" and p.done == 1:
                job.cancel()

        job.worker.progress.connect(cancel_after_first_file, QtCore.Qt.ConnectionType.DirectConnection)
        d.wait()
        assert d.outcome == "cancelled" and "nothing was written" in d.status.text()
        # the export was staged: the folder it created is gone, no staging or .part file is left
        assert not out.exists()
    finally:
        d.close()


def test_export_needs_a_correspondence(window, tmp_path, dialogs):
    window.open_demo("creature")
    d = dialog_for(window, tmp_path / "none")
    try:
        d.export_button.click()
        assert d.job is None and not (tmp_path / "none").exists()
        assert "Solve (or load) the correspondence" in dialogs.warnings[-1][1]
    finally:
        d.close()


@pytest.mark.parametrize("fmt, reuse", [("obj", True), ("glb", True), ("npz", True), ("obj", False)])
def test_the_export_writes_the_bytes_the_command_line_writes(window, qtbot, demo, tmp_path, fmt, reuse,
                                                             monkeypatch):
    """One export path: the dialog and `dtviewer transfer` write the same files, byte for byte,
    manifest included, for the same inputs (files on disk, a saved correspondence), whether the
    dialog reuses the timeline's factorization (no second one: Transfer.prepare is never called)
    or, with no timeline session of these inputs, factorizes as the command line does."""
    import subprocess
    import sys

    from dtviewer.app import export_dialog

    from dtviewer.core.markers import save_markers
    from dtviewer.core.meshio import write_obj

    scene, corr = demo
    inputs = tmp_path / "inputs"
    write_obj(inputs / "source.obj", scene.source.vertices, scene.source.faces)
    write_obj(inputs / "target.obj", scene.target.vertices, scene.target.faces)
    for name, V in zip(scene.poses.names, scene.poses.vertices):
        write_obj(inputs / "poses" / f"{name}.obj", V, scene.source.faces)
    corr.save(inputs / "map.npz")
    save_markers(inputs / "markers.json", scene.markers)
    window.state.clear()
    window.load_source(inputs / "source.obj")
    window.load_target(inputs / "target.obj")
    window.load_poses([str(inputs / "poses")])
    window.load_markers(inputs / "markers.json")
    window.load_correspondence(inputs / "map.npz")
    QtWidgets.QApplication.processEvents()
    assert window.state.correspondence is not None
    n = len(window.state.poses)
    prepared = []
    real_prepare = export_dialog.Transfer.prepare
    monkeypatch.setattr(export_dialog.Transfer, "prepare",
                        lambda *a, **k: prepared.append(1) or real_prepare(*a, **k))
    if reuse:                                   # the timeline's session of these inputs is ready
        qtbot.waitUntil(lambda: window.state.result("transfer") is not None, timeout=30000)
    else:
        monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    d = dialog_for(window, tmp_path / "gui", fmt=fmt, first=1, last=n, extras=False)
    try:
        d.export_button.click()
        d.wait()
        assert d.outcome == "done", d.status.text()
        assert d.reused_factorization is reuse and len(prepared) == (0 if reuse else 1)
    finally:
        d.close()
    cli = subprocess.run([sys.executable, "-m", "dtviewer", "transfer", "--source", inputs / "source.obj",
                          "--target", inputs / "target.obj", "--poses", inputs / "poses", "--correspondence",
                          inputs / "map.npz", "--format", fmt, "-o", tmp_path / "cli", "-q"],
                         capture_output=True, text=True)
    assert cli.returncode == 0, cli.stderr
    gui_files = sorted(p.name for p in (tmp_path / "gui").iterdir())
    assert gui_files == sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert "manifest.json" in gui_files and len(gui_files) == (n + 1 if fmt == "obj" else 2)
    for name in gui_files:
        a, b = (tmp_path / "gui" / name).read_bytes(), (tmp_path / "cli" / name).read_bytes()
        if name == "manifest.json":
            assert json.loads(a) == json.loads(b)
        assert a == b, name
