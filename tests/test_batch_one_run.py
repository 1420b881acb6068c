"""One batch at a time writes an output folder, and its report is the run's: a second ``dtviewer
batch`` into a folder another is writing was not refused (both ran; each failed about half the
pairs after solving them, at the pair's lock, and the last to end wrote a report of failures whose
outputs were complete); and a rerun killed midway left the previous run's report, all ``done``,
beside pairs now made of other inputs."""

from __future__ import annotations

import json

from dtviewer.cli import main
from dtviewer.core.atomic import OutputLock
from dtviewer.core.batch import LocalExecutor, batch_iter, load_job

import batchdata


def test_a_batch_into_a_folder_another_is_writing_is_refused_before_any_work(tmp_path, capsys):
    lib = batchdata.write_library(tmp_path / "lib")
    out = tmp_path / "out"
    out.mkdir()
    with OutputLock(out, folder=True):                 # another dtviewer writing the folder
        code = main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith(f"dtviewer: error: {out}: another dtviewer is writing this output")
    assert sorted(p.name for p in out.iterdir()) == []       # no pair folder, no report
    assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"]) == 0   # free again


def test_a_rerun_removes_the_previous_report_until_it_has_its_own(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib")
    out = tmp_path / "out"
    assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"]) == 0
    report = out / "batch-report.json"
    assert json.loads(report.read_text())["summary"]["done"] == 6
    work = batch_iter(load_job(lib["job"]), out, LocalExecutor(1), force=True)
    next(work)                                           # the rerun under way, as a kill would find it
    assert not report.exists()
    work.close()                                         # interrupted: the run's own report
    data = json.loads(report.read_text())
    assert data["interrupted"] is True and data["summary"]["done"] <= 1
