"""Save correspondence in the viewer's usual workflow -- poses loaded, the map solved, so the Neutral
pose panel's checks are not the markers-only one a record stands for -- writes the pose check record
``dtviewer correspond`` writes: the markers-only check of the default parameters of exactly the
saved inputs runs first on the viewer's worker (progress and Cancel in the status bar).  The record is
the one ``dtviewer transfer --correspondence`` trusts and warns by exactly as ``dtviewer check``
says; it is never written when the markers changed while it ran; Cancel while the check runs
cancels the save at once, nothing written, and the status says so."""

from __future__ import annotations

import json
import threading

import pytest
from PySide6 import QtCore, QtWidgets

from test_export_check_verdicts import bent

pytestmark = pytest.mark.gui

WARNING = "not in a pose comparable to the source"


def _open(window, demo, tmp_path, qtbot, bend: bool):
    """Source, target (bent when ``bend``), three source poses and the demo's markers loaded from
    files, solved with the Correspondence dock's Solve button; the panel's check after the solve
    (dense, with the poses) arrived."""
    from dtviewer.core.markers import save_markers
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "tgt.obj", bent(scene.target) if bend else scene.target.vertices, scene.target.faces)
    (tmp_path / "poses").mkdir()
    for k in range(3):
        write_obj(tmp_path / "poses" / f"walk-{k:02d}.obj", scene.poses.vertices[k], scene.source.faces)
    save_markers(tmp_path / "markers.json", scene.markers)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "src.obj")
    window.load_target(tmp_path / "tgt.obj")
    window.load_poses(tmp_path / "poses")
    window.load_markers(tmp_path / "markers.json")
    assert st.poses is not None and len(st.markers) == len(scene.markers)
    panel = window.corr_panel
    qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: st.correspondence is not None and not panel.solver.busy, timeout=120000)
    qtbot.waitUntil(lambda: st.result("check") is not None and not window.neutral_panel.busy, timeout=60000)
    checked = st.result("check").value
    assert checked.details["dense"] and checked.best_source_pose is not None     # not a record's check
    return st


def _ask(monkeypatch, path):
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))


def _gate(monkeypatch):
    """The check the save runs waits, after its first step, until ``gate`` is set (``entered`` says
    it is there): the test acts on the window while it runs."""
    from dtviewer.core import check_record

    real = check_record.check_neutral_iter
    entered, gate = threading.Event(), threading.Event()

    def gated(*args, **kwargs):
        inner = real(*args, **kwargs)
        yield next(inner)
        entered.set()
        assert gate.wait(60)
        return (yield from inner)

    monkeypatch.setattr(check_record, "check_neutral_iter", gated)
    return entered, gate


def _meanwhile(qtbot, entered, act):
    """Call ``act()`` on the GUI thread once the gated check is running (a timer: the save's own
    event loop runs it)."""
    timer = QtCore.QTimer()
    timer.setInterval(20)

    def poll():
        if entered.is_set():
            timer.stop()
            act()

    timer.timeout.connect(poll)
    timer.start()
    return timer


@pytest.mark.parametrize("bend", [True, False], ids=["not-comparable", "comparable"])
def test_save_correspondence_records_the_check_the_command_line_trusts(window, demo, tmp_path, dialogs, qtbot,
                                                                       monkeypatch, capsys, bend):
    from dtviewer.cli import main
    from dtviewer.core import check_record
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, bend)
    try:
        out = tmp_path / "saved.npz"
        _ask(monkeypatch, out)
        window.act["save_corr"].trigger()
        QtWidgets.QApplication.processEvents()
        assert "check" not in st.correspondence.report           # the model's correspondence is unchanged
        saved = load_correspondence(out, st.source, st.target)
        hashes = check_record.hashes_of(st.source, st.target, st.to_markers())
        rec, why = check_record.trusted_record(saved.report, hashes)
        assert why == "" and rec is not None and rec["ran"] is True
        # dtviewer correspond's record of these inputs, but its run time
        expected = check_record.make_record(st.source, st.target, st.to_markers())
        assert {k: v for k, v in rec.items() if k != "seconds"} == \
            {k: v for k, v in expected.items() if k != "seconds"}
        assert window.statusBar().currentMessage().startswith(
            f"correspondence saved to {out} (pose check: {check_record.verdict_word(rec)})")

        # dtviewer check on the same files: its verdict is the record's
        capsys.readouterr()
        files = ["--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "tgt.obj")]
        code = main(["check", *files, "--markers", str(tmp_path / "markers.json"), "--json"])
        said = json.loads(capsys.readouterr().out)
        assert code == (0 if said["comparable"] else 1)
        assert said["comparable"] is rec["comparable"] is (not bend)
        assert said["score"] == pytest.approx(rec["score"], abs=1e-9)

        # dtviewer transfer --correspondence (no --markers) goes by the record: warns exactly when not comparable
        assert main(["transfer", *files, "--poses", str(tmp_path / "poses"), "--correspondence", str(out),
                     "-o", str(tmp_path / "out"), "-q"]) == 0
        err = capsys.readouterr().err
        warned = [line for line in err.splitlines() if WARNING in line]
        assert len(warned) == (0 if said["comparable"] else 1)
        if warned:
            assert f"({check_record.differs_text(rec)}, recorded in {out})" in warned[0]
        assert "records no pose check" not in err and "records a pose check" not in err
        manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
        assert manifest["pose_check"]["from"] == "recorded"
        assert manifest["pose_check"]["comparable"] is said["comparable"]
    finally:
        st.clear()


def test_no_record_when_the_markers_change_while_the_check_runs(window, demo, tmp_path, dialogs, qtbot,
                                                                monkeypatch):
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        solved = st.correspondence
        entered, gate = _gate(monkeypatch)
        m = st.markers[0]
        moved = int(st.target.faces[0][0]) if m.target != st.target.faces[0][0] else int(st.target.faces[0][1])

        def edit():
            st.move_marker(m.id, "target", moved)       # the markers the check runs for are no longer loaded
            gate.set()

        out = tmp_path / "saved.npz"
        _ask(monkeypatch, out)
        timer = _meanwhile(qtbot, entered, edit)
        window.act["save_corr"].trigger()
        timer.stop()
        assert entered.is_set() and st.markers[0].target == moved
        saved = load_correspondence(out, st.source, st.target)
        # the correspondence as it was when Save was chosen, for its own markers, with no record
        assert saved.markers_hash == solved.markers_hash and "check" not in saved.report
        assert (saved.pairs == solved.pairs).all()
        status = window.statusBar().currentMessage()
        assert "records no pose check (the meshes or markers changed while it ran)" in status
    finally:
        gate.set()
        st.clear()


def test_cancel_of_the_check_cancels_the_save_at_once(window, demo, tmp_path, dialogs, qtbot, monkeypatch):
    """Cancel while the check is inside its step (held there until the save has returned): the save
    returns at once, before that step ends, and writes nothing -- a file of that name left as it
    was; it waited for the step (about a second on the horse and camel) and then saved the file
    without its record."""
    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        entered, gate = _gate(monkeypatch)
        clicked = []

        def cancel():
            bar = window._read_bar
            assert bar.isVisible() and "nothing is written" in bar.cancel.toolTip()
            qtbot.mouseClick(bar.cancel, QtCore.Qt.MouseButton.LeftButton)
            clicked.append(True)

        out = tmp_path / "saved.npz"
        out.write_bytes(b"an older file")
        _ask(monkeypatch, out)
        timer = _meanwhile(qtbot, entered, cancel)
        window.act["save_corr"].trigger()
        timer.stop()
        assert clicked and not gate.is_set()            # returned while the check is still in its step
        assert not window._read_bar.isVisible()
        assert out.read_bytes() == b"an older file"
        assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("saved")) == ["saved.npz"]
        assert window.statusBar().currentMessage() == ("saving the correspondence was cancelled: nothing was "
                                                       "written (saved.npz is as it was)")
    finally:
        gate.set()
        st.clear()


def test_a_projects_own_correspondence_file_records_the_check_too(window, demo, tmp_path, dialogs, qtbot,
                                                                  monkeypatch):
    from dtviewer.app.project import correspondence_path_for
    from dtviewer.core import check_record
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        project = tmp_path / "shot.dtvproj"
        _ask(monkeypatch, project)
        window.act["save_project_as"].trigger()
        own = load_correspondence(correspondence_path_for(project), st.source, st.target)
        rec, why = check_record.trusted_record(own.report, check_record.hashes_of(st.source, st.target,
                                                                                  st.to_markers()))
        assert why == ""
        expected = check_record.make_record(st.source, st.target, st.to_markers())
        assert {k: v for k, v in rec.items() if k != "seconds"} == \
            {k: v for k, v in expected.items() if k != "seconds"}
        assert not rec["comparable"]
        # saved again, the project's own file is kept as it is: no check runs for it
        started = window._off_thread.started
        window.save_project(project)
        assert window._off_thread.started == started
        assert load_correspondence(correspondence_path_for(project), st.source, st.target).report["check"] == rec

        # Save As another project, the check cancelled: the save is cancelled, nothing of it written
        entered, gate = _gate(monkeypatch)

        def cancel():
            qtbot.mouseClick(window._read_bar.cancel, QtCore.Qt.MouseButton.LeftButton)

        other = tmp_path / "other.dtvproj"
        _ask(monkeypatch, other)
        timer = _meanwhile(qtbot, entered, cancel)
        st.set_transfer_settings(unmatched_weight=0.5)            # an unsaved change
        assert st.dirty and window.save_project_dialog() is False
        timer.stop()
        assert entered.is_set() and not gate.is_set()
        assert not other.exists() and not correspondence_path_for(other).exists()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith("other")]
        assert st.dirty and st.project_path == project               # still the first project's, unsaved
        assert window.statusBar().currentMessage() == ("saving the project was cancelled: nothing was written "
                                                       "(other.dtvproj and its files are as they were)")
        gate.set()
        # closing, answered Save, the check cancelled: not saved, so the window does not close
        st.project_path = None            # as a session never saved: Save asks for the file (other.dtvproj)
        entered, gate = _gate(monkeypatch)
        timer = _meanwhile(qtbot, entered, cancel)
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Save
        window.ask_on_close = True
        try:
            assert window.maybe_save("closing") is False
        finally:
            window.ask_on_close = False
            timer.stop()
            gate.set()
        assert entered.is_set() and not other.exists() and st.dirty
    finally:
        st.clear()
