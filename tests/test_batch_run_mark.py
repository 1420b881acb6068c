"""Two hosts' batches into one output folder: its lock is a ``flock``, which some network file systems
honour only within one host, so both could run (each failing pairs at their locks, or writing them
over).  A second guard, ``OUTDIR/.dtviewer-batch.json`` (host, pid, start; its modification time a
heartbeat), refuses another host's batch while it is fresh, is taken over when stale, and at once when
its host is this one and its process no longer runs."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from dtviewer.cli import main
from dtviewer.core import atomic, batch
from dtviewer.core.batch import RUN_MARK, STALE_SECONDS, LocalExecutor, RunMark, batch_iter, load_job

import batchdata


def _mark(out, host: str, pid: int, start: str = "", token: str = "0123456789abcdef") -> bytes:
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"format": "dtviewer-batch-run", "version": 1, "host": host, "pid": pid,
                       "process_start": start, "started": "2026-12-24 21:00:00 +0000", "token": token})
    (out / RUN_MARK).write_text(text)
    return text.encode()


def _age(path, seconds: float) -> None:
    st = path.stat()
    os.utime(path, (st.st_atime - seconds, st.st_mtime - seconds))


def _batch(job, out) -> int:
    return main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"])


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return batchdata.write_library(tmp_path_factory.mktemp("lib"), frames=(2, 2, 2))


def test_another_host_s_fresh_mark_refuses_the_batch_naming_the_host_and_pid(library, tmp_path, capsys):
    out = tmp_path / "out"
    text = _mark(out, "render-07", 4242)
    assert _batch(library["job"], out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"dtviewer: error: {out}: another dtviewer batch is writing this output folder "
                          "(pid 4242 on render-07, since 2026-12-24 21:00:00 +0000; its last heartbeat ")
    assert sorted(p.name for p in out.iterdir()) == [RUN_MARK]       # no pair, no report; the mark kept
    assert (out / RUN_MARK).read_bytes() == text
    # still fresh a minute short of stale
    _age(out / RUN_MARK, STALE_SECONDS - 60)
    assert _batch(library["job"], out) == 2


def test_another_host_s_stale_mark_is_taken_over_and_said(library, tmp_path, capsys):
    out = tmp_path / "out"
    _mark(out, "render-07", 4242)
    _age(out / RUN_MARK, STALE_SECONDS + 120)                        # no heartbeat for 12 minutes
    assert _batch(library["job"], out) == 0
    err = capsys.readouterr().err
    assert (f"dtviewer: warning: {out}: taken over from another dtviewer batch: the batch of pid 4242 on "
            "render-07, since 2026-12-24 21:00:00 +0000 has not been heard from for 12 minutes") in err
    assert json.loads((out / "batch-report.json").read_text())["summary"] == {"done": 6, "skipped": 0, "failed": 0}
    assert not (out / RUN_MARK).exists() and not list(out.glob(".dtviewer-batch.*"))


def test_this_host_s_mark_of_a_process_that_ended_is_taken_over_at_once(library, tmp_path, capsys):
    out = tmp_path / "out"
    proc = subprocess.Popen(["true"])
    proc.wait()                                                       # a pid that no longer runs
    _mark(out, atomic._host_name(), proc.pid, "1")
    assert _batch(library["job"], out) == 0                           # fresh, and taken over
    assert f"the batch of pid {proc.pid} on {atomic._host_name()}" in capsys.readouterr().err
    assert not (out / RUN_MARK).exists()


def test_this_host_s_mark_of_a_running_process_refuses(library, tmp_path, capsys):
    out = tmp_path / "out"
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        _mark(out, atomic._host_name(), sleeper.pid, atomic.process_start(sleeper.pid))
        _age(out / RUN_MARK, STALE_SECONDS + 120)                    # its process runs: age says nothing
        assert _batch(library["job"], out) == 2
        assert f"another dtviewer batch is writing this output folder (pid {sleeper.pid} on " \
               f"{atomic._host_name()}" in capsys.readouterr().err
    finally:
        sleeper.kill()
        sleeper.wait()


def test_the_mark_is_the_running_batch_s_and_its_heartbeat_renews_it(library, tmp_path, monkeypatch):
    out = tmp_path / "out"
    work = batch_iter(load_job(library["job"]), out, LocalExecutor(1))
    next(work)
    info = json.loads((out / RUN_MARK).read_text())
    assert (info["host"], info["pid"], info["process_start"]) == (atomic._host_name(), os.getpid(),
                                                                  atomic.process_start(os.getpid()))
    work.close()
    assert not (out / RUN_MARK).exists()
    # seen from another host (a faked name): the mark of this process is another host's, and fresh
    mark = RunMark(out).acquire()
    try:
        monkeypatch.setattr(atomic, "_host_name", lambda: "render-08")
        with pytest.raises(atomic.OutputBusy, match=f"pid {os.getpid()} on "):
            RunMark(out).acquire()
        _age(mark.path, STALE_SECONDS + 60)
        before = mark.path.stat().st_mtime
        assert mark.beat() and mark.path.stat().st_mtime > before + STALE_SECONDS   # fresh again
        with pytest.raises(atomic.OutputBusy):
            RunMark(out).acquire()
        mark.path.unlink()                                            # removed: made again by the beat
        assert mark.beat() and json.loads(mark.path.read_text())["token"] == mark.token
        # taken over by another host's batch: the beat says so, and this batch stops
        _age(mark.path, STALE_SECONDS + 60)
        other = RunMark(out)
        with pytest.warns(UserWarning, match="has not been heard from"):
            other.acquire()
        assert not mark.beat() and mark.lost["token"] == other.token
        with pytest.raises(atomic.OutputBusy, match="took this output folder over"):
            mark.check()
        mark.release()
        assert json.loads(other.path.read_text())["token"] == other.token   # not removed by the one it replaced
        other.release()
    finally:
        mark.release()
    assert not (out / RUN_MARK).exists()
    assert batch.HEARTBEAT_SECONDS < STALE_SECONDS / 10
