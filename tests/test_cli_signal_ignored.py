"""A program started with SIGINT ignored (in the background of a script: ``dtviewer ... &``) takes
Ctrl-C from its start as it does once its command runs: a SIGINT between the command line's import
and the command's start was lost (the run went on, exit 0).  A ``sitecustomize`` module holds the
import of ``argparse`` (which the command line imports once its quiet handlers are in place) in the
program: it touches a file and sleeps."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from held_program import end, site_env, wait_for_mark, write_site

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
    write_site(tmp_path, SITE)
    mark = tmp_path / "mark"
    proc = subprocess.Popen([sys.executable, "-m", "dtviewer", "--version"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
                            env=site_env(tmp_path, MARK=str(mark)))
    try:
        wait_for_mark(proc, mark, "the held import")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        end(proc)
    assert (proc.returncode, out, err.splitlines()) == (130, "", ["dtviewer: interrupted"])
