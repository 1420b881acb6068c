"""Ctrl-C and SIGTERM take effect at once during the long C calls the core announces (CHOLMOD's
factorization keeps the interpreter lock: no Python signal handler runs until it returns).

The program runs in a real subprocess, with the factorization replaced by a C call that keeps the
interpreter lock and that a signal does not end (a second lock of a mutex through ``ctypes.PyDLL``,
which does not release the lock; it gives up after two minutes).  Before the command line handled
this, the signal waited for the end of that call."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.markers import Markers, save_markers
from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and the parent-death signal")

#: runs the program (argv[0] "dtviewer": its own signal handling) with ``PATCH`` (module, class,
#: method) holding the interpreter lock; touches MARK when the held call starts
SCRIPT = r"""
import ctypes, importlib, sys, time
from pathlib import Path

mark = Path(sys.argv[1])
module, cls, name = sys.argv[2].split(":")
sys.argv = ["dtviewer", *sys.argv[3:]]


class Timespec(ctypes.Structure):
    _fields_ = [("sec", ctypes.c_long), ("nsec", ctypes.c_long)]


def held(*args, **kwargs):
    libc = ctypes.PyDLL(None)                  # PyDLL: the call keeps the interpreter lock
    mutex = ctypes.create_string_buffer(64)    # PTHREAD_MUTEX_INITIALIZER on glibc: zeros
    libc.pthread_mutex_lock(mutex)
    mark.touch()
    libc.pthread_mutex_timedlock(mutex, ctypes.byref(Timespec(int(time.time()) + 120, 0)))
    raise SystemExit("the held call ended")


setattr(getattr(importlib.import_module(module), cls), name, held)
from dtviewer import cli

raise SystemExit(cli.main())
"""

TRANSFER_FACTOR = "dtviewer.core.linalg:Factor:refactor"
CORRESPOND_FACTOR = "dtviewer.core.correspondence:_System:factor"


@pytest.fixture
def scene(tmp_path):
    V, F = cylinder(n_around=12, n_along=10, radius=0.3, length=2.0)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.3, 0.8], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.4, 0.2), bend_twist(V, 0.8, 0.1)]))
    idx = np.array([0, 5, 40, 77, len(V) - 1])
    save_markers(tmp_path / "m.cons", Markers(np.stack([idx, idx], 1)))
    (tmp_path / "out").mkdir()
    return tmp_path


def _command(d: Path, kind: str) -> list[str]:
    meshes = ["--source", str(d / "src.obj"), "--target", str(d / "tgt.obj")]
    if kind == "transfer":
        return ["transfer", *meshes, "--poses", str(d / "poses.npz"), "-o", str(d / "out" / "poses"), "-q"]
    if kind == "transfer --markers":   # the correspondence solve inside the transfer's output folder
        return ["transfer", *meshes, "--poses", str(d / "poses.npz"), "--markers", str(d / "m.cons"),
                "-o", str(d / "out" / "poses"), "-q"]
    return ["correspond", *meshes, "--markers", str(d / "m.cons"), "-o", str(d / "out" / "corr.npz"), "-q"]


def _run_and_signal(d: Path, patch: str, command: list[str], sig: int) -> tuple[int, str]:
    """Start the program, send ``sig`` once the held call runs; its exit code and standard error
    (the test fails if the program has not ended 20 s later: the held call lasts two minutes)."""
    mark = d / "held"
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(mark), patch, *command], cwd=d,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "DTVIEWER_STATE_DIR": str(d / "state")})
    try:
        try:
            t0 = time.monotonic()
            while not mark.exists():
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() - t0 < 120, "the factorization never started"
                time.sleep(0.02)
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            pytest.fail(f"signal {sig} did not end the program during the held call")
        return proc.returncode, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "dtviewer: interrupted"),
                                             (signal.SIGTERM, 143, "dtviewer: terminated")],
                         ids=["ctrl-c", "sigterm"])
@pytest.mark.parametrize("kind, patch", [("transfer", TRANSFER_FACTOR), ("correspond", CORRESPOND_FACTOR),
                                         ("transfer --markers", CORRESPOND_FACTOR)],
                         ids=["transfer", "correspond", "transfer-markers"])
def test_a_signal_during_the_factorization_exits_at_once_and_leaves_nothing(scene, kind, patch, sig, code,
                                                                            line):
    returncode, err = _run_and_signal(scene, patch, _command(scene, kind), sig)
    assert (returncode, err.splitlines()) == (code, [line])
    assert sorted(p.name for p in (scene / "out").rglob("*")) == []      # no lock, staging folder, .part
