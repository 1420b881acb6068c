"""Ctrl-C / SIGTERM while USD's ``pxr`` is imported stops the command (130 / 143).  pxr's loader runs
Python code from C++ (its plugins' registration) and prints an exception raised there as a warning:
the signal's exception was swallowed there, and the run went on to its end with exit 0 and tracebacks
on screen.  Here a stand-in ``pxr`` package does what that loader does (the signal comes while its
code runs, and it catches and prints whatever is raised), in a real subprocess, deterministically."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

FAKE_PXR = r"""
import os, signal, sys, types

def _register_plugins():          # what pxr does: Python called from C++, whose errors become warnings
    try:
        os.kill(os.getpid(), int(os.environ["SIGNUM"]))
        for _ in range(100000):
            pass
    except BaseException as exc:
        print("swallowed", type(exc).__name__)

_register_plugins()
Sdf = Usd = UsdGeom = UsdSkel = Vt = types.SimpleNamespace()
print("imported")
"""

SCRIPT = r"""
import sys
sys.path.insert(0, sys.argv[1])
from dtviewer import cli
from dtviewer.core.usd import require_pxr

with cli._Signals():
    try:
        require_pxr()
        print("no interrupt")
    except KeyboardInterrupt as exc:
        print("interrupted", exc.exit_code)
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_pxr_import_stops_the_command_after_the_import(tmp_path, signum):
    (tmp_path / "pxr").mkdir()
    (tmp_path / "pxr" / "__init__.py").write_text(FAKE_PXR)
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True, text=True,
                          cwd=root, timeout=120, env={**__import__("os").environ, "SIGNUM": str(int(signum))})
    assert proc.returncode == 0, proc.stderr
    # the import ran to its end untouched, then the signal took effect
    assert proc.stdout.splitlines() == ["imported", f"interrupted {128 + signum}"], proc.stdout + proc.stderr
