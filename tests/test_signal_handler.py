"""The command line's SIGINT/SIGTERM handler imports nothing: a signal can arrive while a module is
half imported (Ctrl-C during start-up hit `typing` as it loaded), and an import in the handler then
failed on it ("partially initialized module 'typing' has no attribute 'ClassVar'"): the command
exited 70, an internal error, instead of 130."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = r"""
import os, signal, sys, types
from dtviewer import cli

with cli._Signals():
    half = types.ModuleType("typing")          # a module half imported when the signal comes
    saved = sys.modules.get("typing")
    sys.modules["typing"] = half
    try:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass
        print("no interrupt")
    except KeyboardInterrupt as exc:
        print("interrupted", getattr(exc, "exit_code", None))
    except BaseException as exc:
        print("other", type(exc).__name__, exc)
    finally:
        if saved is not None:
            sys.modules["typing"] = saved
        else:
            del sys.modules["typing"]
"""


def test_a_signal_during_an_import_is_an_interrupt_not_an_internal_error():
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, cwd=root,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "interrupted 130", proc.stdout + proc.stderr
