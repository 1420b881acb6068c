"""The export dialog's optional ``correspondence.npz`` carries the pose check record Save
correspondence writes (``report.check``: the markers-only check of the default parameters of exactly
the map's meshes and markers), so that ``dtviewer transfer --correspondence`` on it trusts it and
warns as the verdict says; it carried none, so the command line could not trust it. In the usual
workflow (poses loaded, the map solved) the viewer holds no such record: the export runs the check
first on its worker, as part of the export (its progress in the dialog; its Cancel stops it and
nothing is written)."""

from __future__ import annotations

import json
import threading

import pytest
from PySide6 import QtCore

from test_check_record_save import WARNING, _gate, _meanwhile, _open

pytestmark = pytest.mark.gui


def _dialog(window, out, fresh=True):
    """The export dialog for ``out`` (obj, the extras); ``fresh``: the records earlier exports made
    forgotten, so that this one runs the check."""
    from dtviewer.app import export_dialog

    if fresh:
        export_dialog._RECORDS.clear()
    d = window.export_dialog()
    d.folder.setText(str(out))
    d.extras.setChecked(True)
    d.format.setCurrentText("obj")
    return d


@pytest.mark.parametrize("bend", [True, False], ids=["not-comparable", "comparable"])
def test_the_exported_correspondence_records_the_check_the_command_line_trusts(window, demo, tmp_path, dialogs,
                                                                             qtbot, capsys, monkeypatch, bend):
    from dtviewer.cli import main
    from dtviewer.core import check_record
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, bend)
    try:
        out = tmp_path / "export"
        d = _dialog(window, out)
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert "check" not in st.correspondence.report           # the model's correspondence is unchanged
        saved = load_correspondence(out / "correspondence.npz", st.source, st.target)
        rec, why = check_record.trusted_record(saved.report, check_record.hashes_of(st.source, st.target,
                                                                                    st.to_markers()))
        assert why == "" and rec is not None and rec["ran"] is True
        expected = check_record.make_record(st.source, st.target, st.to_markers())
        assert {k: v for k, v in rec.items() if k != "seconds"} == \
            {k: v for k, v in expected.items() if k != "seconds"}
        assert (saved.pairs == st.correspondence.pairs).all()
        assert f"(correspondence.npz records its pose check: {check_record.verdict_word(rec)})" in d.status.text()
        d.close()
        # exported again: the same record (a record holds its run time), the check not run again
        monkeypatch.setattr(check_record, "record_iter", None)
        d = _dialog(window, tmp_path / "again", fresh=False)
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert (tmp_path / "again" / "correspondence.npz").read_bytes() == (out / "correspondence.npz").read_bytes()
        assert f"(correspondence.npz records its pose check: {check_record.verdict_word(rec)})" in d.status.text()
        d.close()
        monkeypatch.undo()

        # dtviewer transfer --correspondence (no --markers) on it goes by the record
        capsys.readouterr()
        files = ["--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "tgt.obj")]
        assert main(["transfer", *files, "--poses", str(tmp_path / "poses"), "--correspondence",
                     str(out / "correspondence.npz"), "-o", str(tmp_path / "cli"), "-q"]) == 0
        err = capsys.readouterr().err
        assert len([line for line in err.splitlines() if WARNING in line]) == (1 if bend else 0)
        assert "records no pose check" not in err and "records a pose check" not in err
        manifest = json.loads((tmp_path / "cli" / "manifest.json").read_text())
        assert manifest["pose_check"]["from"] == "recorded" and manifest["pose_check"]["comparable"] is (not bend)
    finally:
        st.clear()


def test_cancel_during_the_check_writes_nothing(window, demo, tmp_path, dialogs, qtbot, monkeypatch):
    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        entered, gate = _gate(monkeypatch)
        out = tmp_path / "export"
        d = _dialog(window, out)
        seen = []

        def cancel():
            seen.append(d.status.text())
            qtbot.mouseClick(d.cancel_button, QtCore.Qt.MouseButton.LeftButton)
            gate.set()

        # once the check is inside its step and its progress is shown
        checking = threading.Event()
        follow = QtCore.QTimer()
        follow.timeout.connect(lambda: entered.is_set() and d.status.text().startswith("checking")
                               and checking.set())
        follow.start(10)
        timer = _meanwhile(qtbot, checking, cancel)
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        qtbot.waitUntil(lambda: bool(seen), timeout=60000)
        d.wait(60000)
        timer.stop()
        follow.stop()
        assert seen[0].startswith("checking the reference poses for correspondence.npz: ")
        assert d.outcome == "cancelled" and not out.exists()
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)"
        d.close()
    finally:
        gate.set()
        st.clear()


def test_on_big_meshes_the_check_runs_in_a_child_and_its_record_is_the_same(window, demo, tmp_path, dialogs,
                                                                             qtbot, monkeypatch):
    """Above the child-process threshold (lowered here) the check runs in a child process, as
    Save correspondence's does (its main step held the interpreter): the same record."""
    from dtviewer.app import worker
    from dtviewer.core import check_record
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, True)
    real, pids = worker.child_iter, []

    def recorded(spec, *a, **k):
        pids.append(spec.function.__name__)
        return real(spec, *a, **k)

    try:
        monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "10")
        monkeypatch.setattr(worker, "child_iter", recorded)
        out = tmp_path / "export"
        d = _dialog(window, out)
        qtbot.mouseClick(d.export_button, QtCore.Qt.MouseButton.LeftButton)
        d.wait(180000)
        assert d.outcome == "done" and pids == ["record_iter"], d.status.text()
        assert not [p for p in __import__("multiprocessing").active_children() if p.name == "dtviewer-work"]
        saved = load_correspondence(out / "correspondence.npz", st.source, st.target)
        rec, why = check_record.trusted_record(saved.report, check_record.hashes_of(st.source, st.target,
                                                                                    st.to_markers()))
        expected = check_record.make_record(st.source, st.target, st.to_markers())
        assert why == "" and {k: v for k, v in rec.items() if k != "seconds"} == \
            {k: v for k, v in expected.items() if k != "seconds"}
        d.close()
    finally:
        st.clear()
