"""A program started with SIGINT ignored (in the background of a script: ``dtviewer ... &``) takes
Ctrl-C from its start as it does once its command runs: a SIGINT between the command line's import
and the command's start was lost (the run went on, exit 0).  A ``sitecustomize`` module holds the
import of ``argparse`` (which the command line imports once its quiet handlers are in place) in the
program: it touches a file and sleeps."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc, preexec_fn")

SITE = r"""
import os, sys
from pathlib import Path

if os.environ.get("MARK") and "argparse" not in sys.modules:
    import importlib.abc, time

    class Slow(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name == "argparse" and "dtviewer.cli" in sys.modules:
                sys.meta_path.remove(self)
                Path(os.environ["MARK"]).touch()
                time.sleep(3)
            return None

    sys.meta_path.insert(0, Slow())
"""


def test_ctrl_c_early_in_a_program_started_with_sigint_ignored_stops_it(tmp_path):
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "sitecustomize.py").write_text(SITE)
    mark = tmp_path / "mark"
    path = os.pathsep.join([str(tmp_path / "site"), *filter(None, [os.environ.get("PYTHONPATH")])])
    proc = subprocess.Popen([sys.executable, "-m", "dtviewer", "--version"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
                            env={**os.environ, "PYTHONPATH": path, "MARK": str(mark)})
    try:
        t0 = time.monotonic()
        while not mark.exists():
            if proc.poll() is not None or time.monotonic() - t0 > 120:
                pytest.fail(f"the held import never started: {proc.communicate()}")
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    assert (proc.returncode, out, err.splitlines()) == (130, "", ["dtviewer: interrupted"])
