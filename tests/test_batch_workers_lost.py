"""The local pool's workers and the batch process: a worker killed mid-batch (the kernel's OOM
killer picks the biggest process, a worker holding a factorized character) used to fail every pair
of the batch with ``internal error: BrokenProcessPool``; now the pool is started again and the pairs
not finished are run again.  And a batch process killed with SIGKILL used to leave its fork server
and workers running for ever, still finishing the pairs queued to them; now they end with it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from dtviewer.core.batch import (LOST_ALONE, LOST_ALONE_RUNS, POOL_RESTARTS, LocalExecutor, _lost_too, _not_run,
                                 batch_iter,
                                 load_job)

import batchdata
from test_batch import PAIRS, _report, tree

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return batchdata.write_library(tmp_path_factory.mktemp("lib"))


@pytest.fixture(scope="module")
def clean_run(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "out"
    executor = LocalExecutor(1)
    work = batch_iter(load_job(library["job"]), out, executor)
    try:
        while True:
            next(work)
    except StopIteration:
        pass
    return out


def test_a_killed_worker_s_pairs_are_run_again_on_a_new_pool(library, clean_run, tmp_path):
    out = tmp_path / "out"
    executor = LocalExecutor(1)
    work = batch_iter(load_job(library["job"]), out, executor)
    killed = []
    try:
        while True:
            item = next(work)
            if not killed and item.data.get("kind") == "pair":
                workers = list(executor.pool._processes.values())
                assert len(workers) == 1
                os.kill(workers[0].pid, signal.SIGKILL)          # as the OOM killer would
                workers[0].join(30)
                killed.append(workers[0].pid)
    except StopIteration as stop:
        report = stop.value
    assert killed
    assert {(r["character"], r["clip"]): r["status"] for r in report.pairs} == {p: "done" for p in PAIRS}
    assert not report.failed and _report(out)["summary"] == {"done": 6, "skipped": 0, "failed": 0}
    assert tree(out) == tree(clean_run)
    assert not list(out.rglob(".*.part")) and not list(out.rglob(".dtviewer-staging-*"))


def test_workers_dying_under_different_pairs_do_not_use_up_the_batch_s_tries(library, clean_run, tmp_path):
    # four workers killed, each serving another task: every pair is done (the tries are each pair's; they
    # were the batch's, and the pairs left when the fourth pool broke failed, 3 of the 6)
    out = tmp_path / "out"
    executor = LocalExecutor(1)
    work = batch_iter(load_job(library["job"]), out, executor)
    kills = 0
    try:
        while True:
            next(work)                                   # a task finished: kill the worker serving the next
            if kills <= POOL_RESTARTS:
                for proc in list(executor.pool._processes.values()):
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.join(30)
                kills += 1
    except StopIteration as stop:
        report = stop.value
    assert kills == POOL_RESTARTS + 1 == 4
    assert [r["status"] for r in report.correspondences] == ["computed"]
    assert [r["status"] for r in report.pairs] == ["done"] * 6
    assert tree(out) == tree(clean_run)


KILLER = """
import os
if os.environ.get("KILL_CLIP") or os.environ.get("KILL_CHARACTER"):
    import dtviewer.core.batch as batch
    _run_pair = batch.run_pair
    _batch = os.environ.setdefault("KILL_BATCH_PID", str(os.getpid()))

    _replace = os.replace
    _killing = []

    def replace(*args, **kwargs):            # the pair's first file moved into place: mid-export
        if _killing:
            # as the OOM killer ends a worker whose pair needs too much, each time (and its export's process)
            os.kill(_killing[0], 9)
            os.kill(os.getpid(), 9)
        return _replace(*args, **kwargs)

    os.replace = replace

    def run_pair(task, force=False):
        _killing[:] = []
        if (task.clip == os.environ.get("KILL_CLIP") or task.character == os.environ.get("KILL_CHARACTER")) \
                and str(os.getpid()) != os.environ["KILL_BATCH_PID"]:
            with open(os.environ["KILL_LOG"], "a") as fh:
                fh.write(task.character + "/" + task.clip + "\\n")
            _killing.append(os.getpid())
        return _run_pair(task, force)

    batch.run_pair = run_pair
"""


def _killing_batch(library, tmp_path, workers: int, **kill) -> tuple[dict, Counter, Path]:
    """Run the batch with a worker killed each time it runs a pair of ``KILL_CLIP`` or ``KILL_CHARACTER``
    (while it writes); returns ``{pair: (status, error)}``, the runs of the killed pairs, OUTDIR."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(KILLER)
    log = tmp_path / "kills.log"
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(site), "KILL_LOG": str(log), **kill}
    env.pop("KILL_BATCH_PID", None)
    proc = subprocess.run([str(BIN / "dtviewer"), "batch", str(library["job"]), "-o", str(out), "--workers",
                           str(workers), "-q"], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stderr
    report = _report(out)
    status = {(r["character"], r["clip"]): (r["status"], r.get("error")) for r in report["pairs"]}
    assert [r["status"] for r in report["correspondences"]] == ["computed"]
    return status, Counter(log.read_text().splitlines()), out


def _left(clean: dict, status: dict) -> dict:
    """The clean run's files without those of the pairs that failed."""
    gone = tuple(f"{c}/{k}/" for (c, k), s in status.items() if s[0] == "failed")
    return {k: v for k, v in clean.items() if not k.startswith(gone)}


def test_a_pair_that_kills_its_worker_each_time_fails_with_its_character_s_pairs_left(library, clean_run, tmp_path):
    # one clip's worker dies each time it runs it (while it writes), on a pool of 2: that clip's pairs fail
    # once they ended their worker LOST_ALONE_RUNS times alone, leaving nothing of theirs (they were each
    # lost 1 + POOL_RESTARTS times); the others are done, their characters' too (the next of them is
    # solved: it was the clip's, not the character's), and the dead workers' staging folders, .part files
    # and locks were left in the pair folders
    status, runs, out = _killing_batch(library, tmp_path, 2, KILL_CLIP="twist")
    for (c, k), s in status.items():
        if k == "twist":
            assert s == ("failed", LOST_ALONE)
        else:
            assert s[0] in ("done", "skipped") and s[1] is None   # (skipped: complete before its pool broke)
    assert set(status) == set(PAIRS)
    # LOST_ALONE_RUNS runs alone each, and one beside another pair before them if it happened to have one
    assert set(runs) == {"stretched/twist", "fat/twist"}
    assert all(LOST_ALONE_RUNS <= n <= LOST_ALONE_RUNS + 1 < POOL_RESTARTS + 1 for n in runs.values())
    assert tree(out) == _left(tree(clean_run), status)
    assert not list(out.rglob("*twist*")) and not list(out.rglob(".*"))


def test_a_character_whose_pair_kills_its_worker_alone_twice_fails_its_other_pairs_at_once(library, clean_run,
                                                                                          tmp_path):
    # a character too big for the machine: each of its pairs' workers dies (the OOM killer); its first pair
    # fails after LOST_ALONE_RUNS runs, its next after one run alone (two of its clips end the worker: the
    # character's, not one clip's), its other pairs at once, without running (each was run
    # 1 + POOL_RESTARTS times: 12 lost solves here, now 3)
    status, runs, out = _killing_batch(library, tmp_path, 1, KILL_CHARACTER="fat")
    assert status == {p: ("failed", LOST_ALONE) if p == ("fat", "bend") else
                      ("failed", _lost_too("fat/bend")) if p == ("fat", "twist") else
                      ("failed", _not_run("fat/bend")) if p[0] == "fat" else ("done", None) for p in PAIRS}
    assert runs == {"fat/bend": LOST_ALONE_RUNS, "fat/twist": 1} and LOST_ALONE_RUNS == 2
    assert tree(out) == _left(tree(clean_run), status)
    assert (out / "fat" / "correspondences").is_dir()
    assert sorted(p.name for p in (out / "fat").iterdir()) == ["correspondences"]
    assert not list(out.rglob(".*"))


def test_a_clip_that_kills_its_worker_alone_does_not_fail_its_character_s_other_clips(library, clean_run, tmp_path):
    # one clip ends its worker each time (a clip too long for the machine: its poses and its frames are
    # held whole), the character's other clips do not: they were failed at once, 'not run', with the claim
    # that their solve of the same character would end it too; now the next one runs, is done, and so
    # are the rest, on every rerun alike
    status, runs, out = _killing_batch(library, tmp_path, 1, KILL_CLIP="bend")
    assert status == {p: ("failed", LOST_ALONE) if p[1] == "bend" else ("done", None) for p in PAIRS}
    assert runs == {"stretched/bend": LOST_ALONE_RUNS, "fat/bend": LOST_ALONE_RUNS}
    assert tree(out) == _left(tree(clean_run), status)


def _group(pgid: int) -> set[int]:
    """The live (not zombie) processes of process group ``pgid``."""
    found = set()
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.add(int(d))
    return found


def test_the_pool_ends_with_a_batch_killed_by_sigkill(library, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([str(BIN / "dtviewer"), "batch", str(library["job"]), "-o", str(out), "--workers", "1",
                             "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while not list(out.glob("*/*/manifest.json")):
            assert proc.poll() is None, "the batch ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert len(_group(proc.pid)) >= 3           # the batch, its fork server and worker, the resource tracker
        os.kill(proc.pid, signal.SIGKILL)           # the batch process alone, not its group
        proc.wait()
        deadline = time.monotonic() + 60
        while _group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _group(proc.pid) == set()
    finally:
        left = _group(proc.pid)
        if left:
            os.killpg(proc.pid, signal.SIGKILL)


def test_a_killed_dask_worker_s_error_names_memory_not_an_internal_error():
    from distributed.scheduler import KilledWorker

    from dtviewer.core.batch import _failure, lost_dask_worker

    assert _failure(KilledWorker("run_pair-1234", None, 3)) == {"status": "failed", "error": lost_dask_worker(4)}
    assert lost_dask_worker(4).startswith("the Dask workers this was handed to ended abruptly (4 of them) before it "
                                          "finished (killed: by the system or their nanny when memory ran out?); "
                                          "give each worker more memory")
