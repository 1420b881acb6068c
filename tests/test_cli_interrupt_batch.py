"""Ctrl-C on ``dtviewer batch`` (SIGINT to the whole process group, as a terminal sends it) prints one
line and exits 130 (the installed ``dtviewer`` program), whenever it comes: while multiprocessing's fork server imports its preload (it
printed a KeyboardInterrupt traceback), and while a worker runs a pair (the worker, which imports
the program's main module, printed its own "dtviewer: interrupted", and "dtviewer: terminated"
when the batch ended it).  A real ``python -m dtviewer batch``; a ``sitecustomize`` module makes
the moment certain: it touches a file and sleeps, in the fork server before its preload or in the
worker's pair."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from held_program import end, site_env, wait_for_mark, write_site, write_tube_job, write_tube_scene

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups, /proc")

SITE = r"""
import os
from pathlib import Path

where = os.environ.get("SLOW")
if where:
    import time

    mark = Path(os.environ["MARK"])
    with open("/proc/self/cmdline", "rb") as fh:
        forkserver = b"multiprocessing.forkserver" in fh.read()
    if where == "forkserver" and forkserver:          # before the fork server's preload
        mark.touch()
        time.sleep(4)
    elif where == "pair" and forkserver:              # the workers it forks run a slow pair
        import dtviewer.core.batch as batch

        def slow(*args, **kwargs):
            mark.touch()
            time.sleep(120)

        batch._transfer_pair = slow
"""


@pytest.fixture
def scene(tmp_path):
    write_tube_scene(tmp_path)
    write_tube_job(tmp_path)
    write_site(tmp_path, SITE)
    return tmp_path


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("where", ["forkserver", "pair"])
def test_ctrl_c_on_the_batch_s_process_group_is_one_line(scene, where, sig):
    """Also (seen by a tester): a signal while the first task's submit started the workers (the
    fork server's preload) was raised outside the driver's clean-up: the batch waited for the
    running correspondence to finish, wrote no report although its line names it, and a SIGTERM
    said "interrupted" and exited 130."""
    mark, out = scene / "mark", scene / "out"
    # the installed program: a worker imports its main module (a file, not `-m dtviewer`'s)
    program = Path(sys.executable).parent / "dtviewer"
    if not program.exists():
        pytest.skip("the dtviewer program is not installed beside this Python")
    proc = subprocess.Popen([str(program), "batch", str(scene / "job.toml"), "-o", str(out),
                             "--workers", "1", "-q"], cwd=scene, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            env=site_env(scene, DTVIEWER_STATE_DIR=str(scene / "state"), SLOW=where, MARK=str(mark)))
    try:
        wait_for_mark(proc, mark, "the slow step")
        os.killpg(proc.pid, sig)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("Ctrl-C did not end the batch")
        word = "terminated" if sig == signal.SIGTERM else "interrupted"
        assert (proc.returncode, err.splitlines()) == (128 + sig, [
            f"dtviewer: {word}; finished pairs are kept, rerun to resume ({out / 'batch-report.json'})"])
        report = json.loads((out / "batch-report.json").read_text())
        assert report["interrupted"] is True and [p["status"] for p in report["pairs"]] == []
    finally:
        end(proc)
