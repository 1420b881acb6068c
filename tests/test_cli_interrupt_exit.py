"""After Ctrl-C / SIGTERM a headless command ends at once, once its clean-up has run and its line is
printed: not through the interpreter's finalization, which, with native threads still in flight (an
export's writer threads, BLAS and CHOLMOD pools in the work process of ``commands._calls``), crashed
about 1 run in 10 of ``dtviewer transfer --markers`` with a segmentation fault (exit 139).  A real
``python -m dtviewer transfer``; a ``sitecustomize`` module holds the export's first step (it
touches a file and sleeps) and registers an exit hook that records whether the finalization ran."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from held_program import end, site_env, wait_for_mark, write_site, write_tube_scene

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and /proc")

SITE = r"""
import os
from pathlib import Path

if os.environ.get("MARK"):
    import atexit, time

    mark = Path(os.environ["MARK"])
    atexit.register(lambda: mark.with_name(f"finalized-{os.getpid()}").touch())

    import dtviewer.commands.transfer as transfer

    def slow(*args, **kwargs):
        mark.touch()
        time.sleep(120)

    transfer.say_partial = slow
"""


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "dtviewer: interrupted"),
                                             (signal.SIGTERM, 143, "dtviewer: terminated")],
                         ids=["ctrl-c", "sigterm"])
def test_an_interrupted_command_ends_without_the_interpreter_s_finalization(tmp_path, sig, code, line):
    write_tube_scene(tmp_path)
    write_site(tmp_path, SITE)
    (tmp_path / "out").mkdir()
    mark = tmp_path / "mark"
    proc = subprocess.Popen([sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "src.obj"),
                             "--target", str(tmp_path / "tgt.obj"), "--poses", str(tmp_path / "poses.npz"),
                             "-o", str(tmp_path / "out" / "poses"), "-q"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=site_env(tmp_path, DTVIEWER_STATE_DIR=str(tmp_path / "state"), MARK=str(mark)))
    try:
        wait_for_mark(proc, mark, "the held step")
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("the signal did not end the command")
    finally:
        end(proc)
    assert (proc.returncode, err.splitlines()) == (code, [line])
    assert sorted(p.name for p in (tmp_path / "out").rglob("*")) == []        # the clean-up did run
    assert sorted(p.name for p in tmp_path.glob("finalized-*")) == []        # the finalization did not
