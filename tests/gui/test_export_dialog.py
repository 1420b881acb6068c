"""Export dialog: the expected files with the core's transferred frames, extras and manifest;
confirmation before overwriting; Cancel leaves nothing that looks complete."""

from __future__ import annotations

import json
import os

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


@pytest.mark.parametrize("fmt, reuse", [("obj", True), ("glb", True), ("npz", True), ("obj", False),
                                        ("obj", "child"), ("glb", "child")])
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
    if reuse is True:                           # the timeline's session of these inputs is ready
        qtbot.waitUntil(lambda: window.state.result("transfer") is not None, timeout=30000)
    else:
        monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    if reuse == "child":                        # big meshes: the whole export in a child process
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    d = dialog_for(window, tmp_path / "gui", fmt=fmt, first=1, last=n, extras=False)
    try:
        d.export_button.click()
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert d.reused_factorization is (reuse is True) and d.in_child is (reuse == "child")
        assert len(prepared) == (1 if reuse is False else 0)      # a child's factorization is its own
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
            # the viewer records the checks it ran before the export (its Neutral pose panel's, the fit's);
            # the command line, given no markers, has none: the rest is the same
            gui, cli_manifest = json.loads(a), json.loads(b)
            assert cli_manifest.pop("pose_check") == {"from": "none", "comparable": None, "summary": None}
            assert gui.pop("pose_check")["from"] in ("viewer", "none") and "fit_quality" in gui
            gui.pop("fit_quality")
            assert gui == cli_manifest
            continue
        assert a == b, name


# ---------------------------------------------------------------------------
# big meshes: the export in a child process, in step with the dialog


def child_export(window, demo, monkeypatch, hold=None, step=None):
    """The demo solved, the dialog exporting in a child (every mesh "big"), the timeline's factor
    not reused; with ``hold``, the child waits at ``step`` (see dtviewer.core.export_process)."""
    from dtviewer.app import export_dialog

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    if hold is not None:
        hold.mkdir()
        monkeypatch.setenv("DTVIEWER_TEST_EXPORT_HOLD", f"{step}@{hold}")
    open_solved_demo(window, demo)


def held_pid(qtbot, hold) -> int:
    qtbot.waitUntil(lambda: (hold / "held").exists(), timeout=300000)
    return int((hold / "held").read_text().split()[0])


def export_children():
    import multiprocessing

    return [p for p in multiprocessing.active_children() if p.name == "dtviewer-export"]


def staged_files(out):
    (staging,) = [p for p in out.iterdir() if p.name.startswith(".dtviewer-staging-")]
    return sorted(p.name for p in staging.iterdir())


def test_cancel_while_the_child_waits_to_commit_writes_nothing_and_says_so(window, qtbot, demo, tmp_path,
                                                                            monkeypatch):
    """The child has staged every file and asks to move them in: Cancel (a click) now ends it, the
    folder it made is gone and the dialog says that nothing was written."""
    hold = tmp_path / "hold"
    child_export(window, demo, monkeypatch, hold, "commit")
    out = tmp_path / "made" / "cancel"
    d = dialog_for(window, out, first=1, last=len(demo[0].poses), extras=True)
    try:
        d.export_button.click()
        pid = held_pid(qtbot, hold)
        assert d.in_child and pid != os.getpid()
        names = demo[0].poses.names
        assert staged_files(out) == sorted([f"{n}.obj" for n in names] + ["markers.json", "markers.cons",
                                                                          "correspondence.npz"])
        d.cancel_button.click()
        d.wait(60000)
        assert d.outcome == "cancelled", d.status.text()
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)"
        assert not (tmp_path / "made").exists() and not export_children()
    finally:
        d.close()


def test_cancel_after_the_child_committed_says_the_export_is_complete(window, qtbot, demo, tmp_path, monkeypatch):
    """The child has moved the files in (the manifest last) and has not said so yet: Cancel (a
    click) comes too late, and the dialog says what was written: the complete export."""
    hold = tmp_path / "hold"
    child_export(window, demo, monkeypatch, hold, "committed")
    out = tmp_path / "late"
    d = dialog_for(window, out, first=2, last=6, extras=False)
    try:
        d.export_button.click()
        held_pid(qtbot, hold)
        expect = {f"{n}.obj" for n in demo[0].poses.names[1:6]} | {"manifest.json"}
        assert set(json.loads((out / "manifest.json").read_text())["files"]) == expect - {"manifest.json"}
        d.cancel_button.click()
        assert d.status.text() == "cancelling..."
        (hold / "release").write_text("")
        d.wait(60000)
        assert d.outcome == "done", d.status.text()
        assert d.status.text() == (f"done: 6 files written to {out} (the cancel came too late to stop it: the "
                                   "export is complete)")
        assert {p.name for p in d.outputs} == expect
        assert {p.name for p in out.iterdir()} == expect          # no lock, no staging folder left
        assert not export_children()
    finally:
        d.close()


def test_a_killed_export_process_leaves_nothing_and_is_reported(window, qtbot, demo, tmp_path, monkeypatch,
                                                                dialogs):
    """The child dies (killed, as the out-of-memory killer would) after writing files into its
    staging folder: the folder it made is gone, the dialog says nothing was written, and the
    window reports an internal error with a log entry (no traceback on the screen)."""
    import signal

    log = tmp_path / "errors.log"
    monkeypatch.setenv("DTVIEWER_LOG", str(log))
    hold = tmp_path / "hold"
    child_export(window, demo, monkeypatch, hold, "export:2")
    out = tmp_path / "made" / "killed"
    d = dialog_for(window, out, first=1, last=len(demo[0].poses), extras=True)
    shown = len(window.errors)
    try:
        d.export_button.click()
        pid = held_pid(qtbot, hold)
        assert (out / ".dtviewer.lock").exists() and staged_files(out)
        os.kill(pid, signal.SIGKILL)
        d.wait(60000)
        assert d.outcome == "failed"
        said = (f"the export's process ended unexpectedly (killed by SIGKILL; it may have run out of memory): "
                f"nothing was written ({out} is as it was)")
        assert d.status.text() == f"failed: ExportProcessError: {said}"
        assert window.errors[shown:] == [("Internal error", f"internal error: ExportProcessError: {said}")]
        assert "ExportProcessError" in log.read_text() and "while: viewer: Export" in log.read_text()
        assert not (tmp_path / "made").exists() and not export_children()
    finally:
        if window.reporter.last_dialog is not None:
            window.reporter.last_dialog.close()
        d.close()


@pytest.mark.parametrize("mode", ["thread", "child"])
def test_the_window_keeps_responding_while_the_child_factorizes(window, qtbot, demo, tmp_path, monkeypatch, mode):
    """The factorization keeps its interpreter locked for a while (as CHOLMOD's does: a
    regular-expression call that never releases it, the child's start and end written to a file).
    A 20 ms timer stamps the event loop: in a child, it keeps ticking through that call (its longest
    gap is under half of the call); on the dialog's thread, the baseline, it does not tick inside it
    (a tick at either edge, while the call starts or ends, at most)."""
    import time

    from dtviewer.app import export_dialog
    from slow_work import locked_factorize

    stamps = tmp_path / "stamps"
    monkeypatch.setenv("DTVIEWER_TEST_LOCKED_STAMPS", str(stamps))
    monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    if mode == "child":
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
        real = export_dialog.export_in_child

        def with_locked_factorization(*args, prepare, **kwargs):
            return real(*args, prepare=(prepare[0], {**prepare[1], "factorize": locked_factorize}), **kwargs)

        monkeypatch.setattr(export_dialog, "export_in_child", with_locked_factorization)
    else:
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
        real_prepare = export_dialog.Transfer.prepare
        monkeypatch.setattr(export_dialog.Transfer, "prepare",
                            lambda *a, **k: real_prepare(*a, **k, factorize=locked_factorize))
    open_solved_demo(window, demo)
    ticks = []
    timer = QtCore.QTimer()
    timer.setInterval(20)
    timer.timeout.connect(lambda: ticks.append(time.monotonic()))
    d = dialog_for(window, tmp_path / "out", first=1, last=4, extras=False)
    try:
        timer.start()
        qtbot.waitUntil(lambda: len(ticks) >= 3, timeout=10000)
        d.export_button.click()
        d.wait(300000)
        timer.stop()
        assert d.outcome == "done", d.status.text()
        assert d.in_child is (mode == "child")
    finally:
        timer.stop()
        d.close()
    t0, t1 = map(float, stamps.read_text().split())
    assert ticks[0] < t0 and ticks[-1] > t1
    inside = [t0] + [t for t in ticks if t0 < t < t1] + [t1]
    longest = max(b - a for a, b in zip(inside, inside[1:]))
    if mode == "child":
        assert longest < 0.5 * (t1 - t0), (longest, t1 - t0, len(inside) - 2)
    else:                                     # frozen: at most a tick at an edge of the call
        assert longest > 0.8 * (t1 - t0), (longest, t1 - t0, len(inside) - 2)


def test_cancel_acts_inside_the_childs_locked_factorization(window, qtbot, demo, tmp_path, monkeypatch):
    """The child's factorization keeps its interpreter locked for hours (a regular-expression call
    that never releases it, as a huge CHOLMOD factorization would): a click on Cancel during it
    ends the child at once -- the dialog says nothing was written, the folder it made is gone."""
    from dtviewer.app import export_dialog
    from slow_work import locked_factorize

    started = tmp_path / "started"
    monkeypatch.setenv("DTVIEWER_TEST_LOCKED_STARTED", str(started))
    monkeypatch.setenv("DTVIEWER_TEST_LOCKED_LENGTH", "44")
    monkeypatch.setenv("DTVIEWER_TEST_LOCKED_STAMPS", str(tmp_path / "stamps"))
    child_export(window, demo, monkeypatch)
    real = export_dialog.export_in_child
    monkeypatch.setattr(export_dialog, "export_in_child", lambda *a, prepare, **k: real(
        *a, prepare=(prepare[0], {**prepare[1], "factorize": locked_factorize}), **k))
    out = tmp_path / "made" / "locked"
    d = dialog_for(window, out, first=1, last=3, extras=False)
    try:
        d.export_button.click()
        qtbot.waitUntil(lambda: started.exists(), timeout=300000)
        pid = int(started.read_text())
        assert (out / ".dtviewer.lock").exists() and os.path.exists(f"/proc/{pid}")
        d.cancel_button.click()
        d.wait(60000)
        assert d.outcome == "cancelled", d.status.text()
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)"
        assert not (tmp_path / "made").exists() and not export_children()
        assert not (tmp_path / "stamps").exists()            # the locked call never ended
    finally:
        d.close()


def test_escape_during_an_export_cancels_it_and_the_dialog_stays(window, qtbot, demo, tmp_path, monkeypatch):
    """Escape (a real key press) while the child waits to commit is a Cancel: the dialog stays
    open and says so, Ctrl+E's handler shows this dialog again rather than a second one, the export
    ends cancelled with nothing written; once it has ended, Escape closes the dialog."""
    from PySide6.QtTest import QTest

    hold = tmp_path / "hold"
    child_export(window, demo, monkeypatch, hold, "commit")
    out = tmp_path / "made" / "escape"
    d = dialog_for(window, out, first=1, last=3, extras=False)
    try:
        d.export_button.click()
        held_pid(qtbot, hold)
        QTest.keyClick(d.focusWidget() or d, QtCore.Qt.Key.Key_Escape)       # where a key press goes
        assert d.isVisible() and d.status.text() == "cancelling..."
        assert window.export_dialog() is d
        d.wait(60000)
        assert d.outcome == "cancelled", d.status.text()
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)"
        assert d.isVisible()
        assert not (tmp_path / "made").exists() and not export_children()
        QTest.keyClick(d.focusWidget() or d, QtCore.Qt.Key.Key_Escape)
        assert not d.isVisible()
        assert window.export_dialog() is not d
    finally:
        d.close()
        window._export_dialog.close()


def test_the_range_follows_the_poses_loaded_while_the_dialog_is_open(window, demo, tmp_path, dialogs):
    """The dialog is not modal: poses loaded while it is open set its range's bounds (a range that
    ended at the last frame still does) and the export writes every new frame; a range beyond the
    poses is refused with the user's one line, nothing written."""
    from dtviewer.core.errors import DtviewerError
    from dtviewer.core.meshio import PoseSequence

    open_solved_demo(window, demo)
    st = window.state
    n = len(st.poses)
    out = tmp_path / "more"
    d = window.export_dialog()
    d.folder.setText(str(out))
    d.extras.setChecked(False)
    try:
        assert (d.first.value(), d.last.value(), d.last.maximum()) == (1, n, n)
        names = [f"p{i:02d}" for i in range(2 * n)]
        st.set_poses(PoseSequence(np.concatenate([st.poses.vertices, st.poses.vertices]), names, [None] * (2 * n)))
        assert (d.first.maximum(), d.last.maximum(), d.first.value(), d.last.value()) == (2 * n, 2 * n, 1, 2 * n)
        assert d.status.text() == f"{2 * n} source poses; no pins"
        d.export_button.click()
        d.wait()
        assert d.outcome == "done", d.status.text()
        assert sorted(p.name for p in out.iterdir()) == sorted([f"{m}.obj" for m in names] + ["manifest.json"])
        d.first.setValue(4)
        st.set_poses(PoseSequence(st.poses.vertices[:2].copy(), ["a", "b"], [None, None]))
        assert (d.first.maximum(), d.last.maximum(), d.first.value(), d.last.value()) == (2, 2, 2, 2)
        d.folder.setText(str(tmp_path / "fewer"))
        d.last.setRange(1, 5)                   # a range the poses no longer have
        d.last.setValue(5)
        said = "Frames 2 to 5: the source has 2 poses; choose frames from 1 to 2."
        with pytest.raises(DtviewerError) as err:
            d.plan()
        assert str(err.value) == said
        shown = len(dialogs.warnings)
        d.export_button.click()
        assert d.job is None or not d.exporter.busy
        assert len(dialogs.warnings) == shown + 1 and said in dialogs.warnings[-1][1]
        assert not (tmp_path / "fewer").exists()
    finally:
        d.close()


def test_inputs_changed_during_the_export_are_said_at_its_end(window, qtbot, demo, tmp_path, monkeypatch):
    """A pin added while the child exports: the files hold the inputs at the click (no pin in the
    manifest), and the dialog's last line says the inputs have changed since."""
    hold = tmp_path / "hold"
    child_export(window, demo, monkeypatch, hold, "export:1")
    out = tmp_path / "changed"
    d = dialog_for(window, out, first=1, last=3, extras=False)
    try:
        d.export_button.click()
        held_pid(qtbot, hold)
        window.state.pins.add(5)
        (hold / "release").write_text("")
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert d.status.text() == (f"done: 4 files written to {out}; they hold the inputs as they were at the click "
                                   "on Export, which have changed since: export again for the current ones")
        assert json.loads((out / "manifest.json").read_text())["pins"] == []
    finally:
        d.close()
        window.state.pins.clear()


@pytest.mark.parametrize("mode", ["thread", "child"])
def test_the_exports_warnings_are_shown_in_the_dialog_and_the_window(window, qtbot, demo, tmp_path, monkeypatch,
                                                                     dialogs, mode):
    """An export that replaces another one which had more frames warns that the old files are left
    in the folder (StagedOutput's commit).  Whether the export runs on the dialog's thread or in a
    child process, the dialog shows that warning under its last line and the window's status bar
    says it: the warnings the core's export raises for the same two exports, word for word."""
    import warnings

    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    scene, corr = demo
    from dtviewer.app import export_dialog

    monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    if mode == "child":
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0")
    else:
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
    open_solved_demo(window, demo)
    # what the core's export says for the same two exports (frames 1-5, then 2-3 over them)
    core_out = tmp_path / "core"
    T = Transfer(scene.target, corr.pairs, source=scene.source, anchor="centroid")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for a, b in ((0, 5), (1, 3)):
            run(export_transfer_iter(core_out, scene.target, scene.poses.vertices[a:b], scene.poses.names[a:b],
                                     transfer=T, fmt="obj", indices=list(range(a, b)), force=True))
    out = tmp_path / "gui"
    expected = [str(w.message).replace(str(core_out), str(out)) for w in caught]
    assert len(expected) == 1 and "were left in the folder" in expected[0]
    d = dialog_for(window, out, first=1, last=5, extras=False)
    try:
        d.export_button.click()
        d.wait(120000)
        assert d.outcome == "done" and d.warnings == [] and not d.warning.isVisible()
        d.first.setValue(2)
        d.last.setValue(3)
        d.export_button.click()                  # the overwrite is confirmed (dialogs.answer: Yes)
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert d.in_child is (mode == "child")
        assert d.warnings == expected
        assert d.status.text() == f"done: 3 files written to {out} (1 warning: below)"
        assert d.warning.isVisible() and d.warning.text() == f"warning: {expected[0]}"
        assert window.statusBar().currentMessage() == f"{d.status.text()}  ({expected[0]})"
    finally:
        d.close()


@pytest.mark.parametrize("mode", ["thread", "child"])
def test_the_pins_positions_are_computed_off_the_gui_thread(window, qtbot, demo, tmp_path, monkeypatch, mode):
    """With pins (one following the source, one held at the reference), the pins' positions of
    every frame -- the "follow" pin's nearest-vertex search and the meshes' sizes, a few tenths of
    a second on a million triangles -- are computed on the export's worker thread, not at the
    click on the GUI thread, whether the export runs there or in a child; the frames are the
    core's export with the viewer's pins, byte for byte."""
    import threading

    from dtviewer.app import export_dialog, playback
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    scene, corr = demo
    monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0" if mode == "child" else str(10**9))
    open_solved_demo(window, demo)
    st = window.state
    st.pins.add(5, "follow")
    st.pins.add(40, "reference")
    threads = []

    class Recording(playback.PinPositions):         # the dialog's (the timeline keeps its own)
        def __init__(self, *a, **k):
            threads.append(threading.current_thread())
            super().__init__(*a, **k)

    monkeypatch.setattr(export_dialog, "PinPositions", Recording)
    out = tmp_path / "gui"
    d = dialog_for(window, out, first=2, last=6, extras=False)
    try:
        d.export_button.click()
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert d.in_child is (mode == "child")
        assert len(threads) == 1 and threads[0] is not threading.main_thread()
        pins = tuple(st.pins)
    finally:
        d.close()
        st.pins.clear()
    positions = playback.PinPositions(pins, scene.source, scene.target, corr.deformed)
    T = Transfer(scene.target, corr.pairs, source=scene.source, anchor="centroid", constraints=[5, 40])
    core = tmp_path / "core"
    run(export_transfer_iter(core, scene.target, scene.poses.vertices[1:6], scene.poses.names[1:6], transfer=T,
                             fmt="obj", indices=list(range(1, 6)), constraint_positions=positions))
    frames = [f"{n}.obj" for n in scene.poses.names[1:6]]
    assert sorted(p.name for p in out.iterdir()) == sorted(frames + ["manifest.json"])
    for name in frames:
        assert (out / name).read_bytes() == (core / name).read_bytes(), name
    assert json.loads((out / "manifest.json").read_text())["pins"] == [p.to_dict() for p in pins]


@pytest.mark.parametrize("mode", ["thread", "child"])
def test_the_rig_exports_unmatched_share_is_computed_off_the_gui_thread(window, qtbot, demo, tmp_path, monkeypatch,
                                                                        mode):
    """In rig mode the manifest's share of target triangles the map leaves unmatched (a pass over the
    target, a quarter of a second on a million triangles) is computed on the export's worker thread,
    not at the click on the GUI thread, on the thread as in a child; the manifest holds the
    value the core computes, in its place among the extras."""
    import threading

    from dtviewer.app import export_dialog
    from dtviewer.core.subspace import TargetBasis
    from dtviewer.core.transfer import unmatched_triangles
    from dtviewer.core.transfer_export import unmatched_share

    scene, corr = demo
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0" if mode == "child" else str(10**9))
    open_solved_demo(window, demo)
    st = window.state
    T = scene.target.vertices
    rng = np.random.default_rng(3)
    st.set_rig(TargetBasis(T.copy(), rng.normal(scale=0.01, size=(2,) + T.shape), ["a", "b"]), {"path": "rig"})
    threads = []
    real = export_dialog.unmatched_triangles

    def recording(*a, **k):
        threads.append(threading.current_thread())
        return real(*a, **k)

    monkeypatch.setattr(export_dialog, "unmatched_triangles", recording)
    out = tmp_path / "rig"
    d = dialog_for(window, out, first=1, last=3, extras=False)
    try:
        d.rig_mode.setChecked(True)
        assert d.rig_export
        d.export_button.click()
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert d.in_child is (mode == "child")
        assert len(threads) == 1 and threads[0] is not threading.main_thread()
    finally:
        d.close()
        st.set_rig(None)
    m = json.loads((out / "manifest.json").read_text())      # the extras are top-level keys
    expected = unmatched_share(scene.target, unmatched_triangles(T, scene.target.faces, corr.pairs))
    assert m["target_unmatched"] == json.loads(json.dumps(expected))
    keys = list(m)
    assert keys[keys.index("unmatched_weight") + 1] == "target_unmatched"


@pytest.mark.parametrize("mode, step", [("thread", None), ("child", "commit"), ("child", "committed")])
def test_closing_the_dialog_during_an_export_is_its_cancel_said_in_the_window(window, qtbot, demo, tmp_path,
                                                                              monkeypatch, mode, step):
    """Closing the dialog (what its title bar's close button does: ``close()``, a QCloseEvent) while
    the export runs cancels it as the Cancel button does: the dialog goes, Ctrl+E shows it again
    while the export ends, and the window's status bar says the end: nothing written for a cancel
    before the files are moved in (on the thread and in a child), the complete export when the
    child had moved them in already; the folder holds exactly that."""
    import threading

    from dtviewer.app import export_dialog

    reached, release = threading.Event(), threading.Event()
    hold = tmp_path / "hold"
    if mode == "child":
        child_export(window, demo, monkeypatch, hold, step)
    else:
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
        real = export_dialog.export_transfer_iter

        def held(*a, **k):              # the worker waits after the export's first item
            work = real(*a, **k)
            yield next(work)
            reached.set()
            release.wait(60)
            return (yield from work)

        monkeypatch.setattr(export_dialog, "export_transfer_iter", held)
        open_solved_demo(window, demo)
    out = tmp_path / "made" / "closed"
    d = dialog_for(window, out, first=1, last=4, extras=False)
    try:
        d.export_button.click()
        if mode == "child":
            held_pid(qtbot, hold)
        else:
            qtbot.waitUntil(reached.is_set, timeout=60000)
        d.close()
        assert not d.isVisible() and d.exporter.busy and d.status.text() == "cancelling..."
        assert window.export_dialog() is d and d.isVisible()       # shown again while the export ends
        d.close()
        (hold / "release").write_text("") if mode == "child" else release.set()
        d.wait(60000)
        assert not d.isVisible()
        if step == "committed":
            expect = {f"{n}.obj" for n in demo[0].poses.names[:4]} | {"manifest.json"}
            assert d.outcome == "done", d.status.text()
            assert d.status.text() == (f"done: 5 files written to {out} (the cancel came too late to stop it: the "
                                       "export is complete)")
            assert window.statusBar().currentMessage() == d.status.text()
            assert {p.name for p in out.iterdir()} == expect
        else:
            assert d.outcome == "cancelled", d.status.text()
            assert window.statusBar().currentMessage() == \
                "export cancelled: nothing was written (the folder is as it was)"
            assert not out.exists()
        assert not export_children()
        assert window.export_dialog() is not d                  # ended: Ctrl+E opens a new one
    finally:
        release.set()
        d.close()
        window._export_dialog.close()


@pytest.mark.parametrize("end", ["cancelled", "failed"])
def test_an_export_that_fails_or_is_cancelled_shows_the_warnings_it_had(window, qtbot, demo, tmp_path, monkeypatch,
                                                                        dialogs, end):
    """The export warns (a warning of its first step, raised on its worker thread), then is
    cancelled (a click on Cancel) or fails (its next step raises, with a second warning): the
    dialog's last line counts them, its warning line and the window's status bar show them word for
    word, in order, as for an export that ends written; nothing is written."""
    import threading
    import warnings

    from dtviewer.app import export_dialog
    from dtviewer.core.errors import DtviewerError, DtviewerWarning

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
    real = export_dialog.export_transfer_iter
    reached, release = threading.Event(), threading.Event()
    first, second = "frame 1 is far from the origin for its size", "frame 2 is also far from it"

    def warning_then(*a, **k):
        work = real(*a, **k)
        item = next(work)
        warnings.warn(first, DtviewerWarning)
        yield item
        reached.set()
        release.wait(60)
        if end == "failed":
            warnings.warn(second, DtviewerWarning)
            work.close()                # the export's staging removed, as a failing step's is
            raise DtviewerError("frame 2 cannot be written: the disk is full")
        return (yield from work)

    monkeypatch.setattr(export_dialog, "export_transfer_iter", warning_then)
    open_solved_demo(window, demo)
    out = tmp_path / "warned"
    d = dialog_for(window, out, first=1, last=4, extras=False)
    try:
        d.export_button.click()
        qtbot.waitUntil(reached.is_set, timeout=60000)
        if end == "cancelled":
            d.cancel_button.click()
        release.set()
        d.wait(60000)
        assert d.outcome == end, d.status.text()
        expected = [first] if end == "cancelled" else [first, second]
        assert d.warnings == expected
        n = f"{len(expected)} warning{'s' if len(expected) > 1 else ''}: below"
        line = ("cancelled: nothing was written (the folder is as it was)" if end == "cancelled" else
                "failed: frame 2 cannot be written: the disk is full")
        assert d.status.text() == f"{line} ({n})"
        assert d.warning.isVisible() and d.warning.text() == "\n".join(f"warning: {t}" for t in expected)
        assert window.statusBar().currentMessage() == f"export {d.status.text()}  ({'; '.join(expected)})"
        if end == "failed":
            assert len(dialogs.warnings) == 1 and "the disk is full" in dialogs.warnings[0][1]
        assert not out.exists()
    finally:
        release.set()
        d.close()


@pytest.mark.parametrize("warned", [True, False])
def test_a_dialog_closed_during_an_export_comes_back_for_its_warnings(window, qtbot, demo, tmp_path, monkeypatch,
                                                                      warned):
    """The dialog closed (``close()``, the title bar's button) while the export runs, the export
    cancelled by the close: when the export had warned, the dialog is shown again at its end with
    the warning under its last line (the status bar's line goes in seconds); without a warning it
    stays closed."""
    import threading
    import warnings

    from dtviewer.app import export_dialog
    from dtviewer.core.errors import DtviewerWarning

    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
    real = export_dialog.export_transfer_iter
    reached, release = threading.Event(), threading.Event()
    said = "obj output, pose 'a': coordinates are rounded by float32"

    def warning_then(*a, **k):
        work = real(*a, **k)
        item = next(work)
        if warned:
            warnings.warn(said, DtviewerWarning)
        yield item
        reached.set()
        release.wait(60)
        return (yield from work)

    monkeypatch.setattr(export_dialog, "export_transfer_iter", warning_then)
    open_solved_demo(window, demo)
    d = dialog_for(window, tmp_path / "back", first=1, last=4, extras=False)
    try:
        d.export_button.click()
        qtbot.waitUntil(reached.is_set, timeout=60000)
        d.close()
        assert not d.isVisible()
        release.set()
        d.wait(60000)
        assert d.outcome == "cancelled", d.status.text()
        assert d.isVisible() is warned
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)" + \
            (" (1 warning: below)" if warned else "")
        assert d.warnings == ([said] if warned else [])
        assert d.warning.isVisible() is warned and d.warning.text() == (f"warning: {said}" if warned else "")
    finally:
        release.set()
        d.close()
