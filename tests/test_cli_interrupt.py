"""Ctrl-C and SIGTERM take effect at once during the long C calls the core announces (CHOLMOD's
factorization keeps the interpreter lock: no Python signal handler runs until it returns).

The program runs in a real subprocess (``python -m dtviewer``), with the factorization replaced (by a
``sitecustomize`` module) by a C call that keeps the interpreter lock and that a signal does not end
(a second lock of a mutex through ``ctypes.PyDLL``, which does not release the lock; it gives up
after two minutes).  Before the command line handled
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
from held_program import end, site_env, wait_for_mark, write_site, write_tube_job, write_tube_scene

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and the parent-death signal")

#: ``sitecustomize.py`` for every Python process of a run (the program, and batch's fork server and
#: workers): ``$HOLD`` = "MARK|module:attribute" makes that (dotted) attribute a call that holds the
#: interpreter lock, "MARK|sleep:module:attribute" one that sleeps in Python (where a signal acts at
#: once); the call touches MARK when it starts
SITE = r"""
import os

if os.environ.get("HOLD"):
    import ctypes, importlib, time
    from pathlib import Path

    where, _, target = os.environ["HOLD"].partition("|")
    mark = Path(where)
    *how, module, path = target.split(":")

    class Timespec(ctypes.Structure):
        _fields_ = [("sec", ctypes.c_long), ("nsec", ctypes.c_long)]

    def held(*args, **kwargs):
        libc = ctypes.PyDLL(None)                  # PyDLL: the call keeps the interpreter lock
        mutex = ctypes.create_string_buffer(64)    # PTHREAD_MUTEX_INITIALIZER on glibc: zeros
        libc.pthread_mutex_lock(mutex)
        mark.touch()
        libc.pthread_mutex_timedlock(mutex, ctypes.byref(Timespec(int(time.time()) + 120, 0)))
        raise SystemExit("the held call ended")

    def slept(*args, **kwargs):
        mark.touch()
        try:
            time.sleep(120)
        except KeyboardInterrupt:                  # the signal reached the work (not just ended it)
            mark.with_name("stopped").touch()
            raise

    owner = importlib.import_module(module)
    *parents, name = path.split(".")
    for parent in parents:
        owner = getattr(owner, parent)
    setattr(owner, name, slept if how == ["sleep"] else held)
"""

TRANSFER_FACTOR = "dtviewer.core.linalg:Factor.refactor"
CORRESPOND_FACTOR = "dtviewer.core.correspondence:_System.factor"


@pytest.fixture
def scene(tmp_path):
    V = write_tube_scene(tmp_path)
    idx = np.array([0, 5, 40, 77, len(V) - 1])
    save_markers(tmp_path / "m.cons", Markers(np.stack([idx, idx], 1)))
    (tmp_path / "out").mkdir()
    write_site(tmp_path, SITE)
    return tmp_path


def _command(d: Path, kind: str) -> list[str]:
    meshes = ["--source", str(d / "src.obj"), "--target", str(d / "tgt.obj")]
    if kind == "transfer":
        return ["transfer", *meshes, "--poses", str(d / "poses.npz"), "-o", str(d / "out" / "poses"), "-q"]
    if kind == "transfer --markers":   # the correspondence solve inside the transfer's output folder
        return ["transfer", *meshes, "--poses", str(d / "poses.npz"), "--markers", str(d / "m.cons"),
                "-o", str(d / "out" / "poses"), "-q"]
    return ["correspond", *meshes, "--markers", str(d / "m.cons"), "-o", str(d / "out" / "corr.npz"), "-q"]


def _start(d: Path, patch: str, command: list[str]) -> subprocess.Popen:
    """The program, once the patched call has started."""
    mark = d / "held"
    # its own process group: what is left of it (batch's fork server and workers) is ended at the end
    proc = subprocess.Popen([sys.executable, "-m", "dtviewer", *command], cwd=d, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=site_env(d, DTVIEWER_STATE_DIR=str(d / "state"), HOLD=f"{mark}|{patch}"))
    wait_for_mark(proc, mark, "the patched call")
    return proc


def _run_and_signal(d: Path, patch: str, command: list[str], sig: int) -> tuple[int, str]:
    """Start the program, send ``sig`` once the patched call runs; its exit code and standard error
    (the test fails if the program has not ended 20 s later: the held call lasts two minutes)."""
    proc = _start(d, patch, command)
    try:
        try:
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            pytest.fail(f"signal {sig} did not end the program during the held call")
        return proc.returncode, err
    finally:
        end(proc)


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "dtviewer: interrupted"),
                                             (signal.SIGTERM, 143, "dtviewer: terminated")],
                         ids=["ctrl-c", "sigterm"])
@pytest.mark.parametrize("kind, patch", [("transfer", TRANSFER_FACTOR), ("correspond", CORRESPOND_FACTOR),
                                         ("transfer --markers", CORRESPOND_FACTOR),
                                         # the transfer's factorization, after the correspondence's calls
                                         ("transfer --markers", TRANSFER_FACTOR)],
                         ids=["transfer", "correspond", "transfer-markers", "transfer-markers-then-factor"])
def test_a_signal_during_the_factorization_exits_at_once_and_leaves_nothing(scene, kind, patch, sig, code,
                                                                            line):
    returncode, err = _run_and_signal(scene, patch, _command(scene, kind), sig)
    assert (returncode, err.splitlines()) == (code, [line])
    assert sorted(p.name for p in (scene / "out").rglob("*")) == []      # no lock, staging folder, .part


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "dtviewer: interrupted"),
                                             (signal.SIGTERM, 143, "dtviewer: terminated")],
                         ids=["ctrl-c", "sigterm"])
def test_a_signal_after_the_factorization_stops_the_work_where_it_is(scene, sig, code, line):
    """After the first long call the work goes on in a child process; a signal outside such a call
    reaches it, and it stops and cleans up as always (here while the export's first step sleeps)."""
    returncode, err = _run_and_signal(scene, "sleep:dtviewer.commands.transfer:say_partial",
                                      _command(scene, "transfer"), sig)
    assert (returncode, err.splitlines()) == (code, [line])
    assert (scene / "stopped").exists()
    assert sorted(p.name for p in (scene / "out").rglob("*")) == []


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie waiting for its new parent to reap it does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return False


def test_a_killed_program_leaves_no_work_process_behind(scene):
    """kill -9 of the program during the held call: its work process dies with it (it would
    otherwise hold the output's lock for two minutes), and a rerun can write the output."""
    proc = _start(scene, TRANSFER_FACTOR, _command(scene, "transfer"))
    try:
        children = _children(proc.pid)
        assert len(children) == 1
        proc.kill()
        proc.communicate(timeout=20)
        t0 = time.monotonic()
        while _alive(children[0]) and time.monotonic() - t0 < 20:
            time.sleep(0.02)
        assert not _alive(children[0])
    finally:
        end(proc)
    again = subprocess.run([sys.executable, "-m", "dtviewer", *_command(scene, "transfer")], cwd=scene,
                           capture_output=True, text=True, timeout=120,
                           env={**os.environ, "DTVIEWER_STATE_DIR": str(scene / "state")})
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in (scene / "out" / "poses").iterdir()) == ["manifest.json", "poses-0001.obj",
                                                                          "poses-0002.obj"]


def test_ctrl_c_during_a_batch_worker_s_factorization_ends_the_batch_at_once(scene):
    """The worker running the pair is inside the held call; Ctrl-C on the batch ends the worker
    too, instead of waiting for its pair, and what the worker had made is removed."""
    write_tube_job(scene, ("tall", "short"))
    out = scene / "out" / "batch"
    returncode, err = _run_and_signal(scene, TRANSFER_FACTOR, ["batch", str(scene / "job.toml"), "-o", str(out),
                                                               "--workers", "1", "-q"], signal.SIGINT)
    assert returncode == 130, err
    assert err.splitlines() == [f"dtviewer: interrupted; finished pairs are kept, rerun to resume "
                                f"({out / 'batch-report.json'})"]
    # nothing but the report: no folder of the pair that ran, none made for the pair still queued
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == ["batch-report.json"]


def test_a_work_process_killed_by_a_signal_ends_the_program_by_that_signal(scene):
    """The work process killed (the kernel's out-of-memory killer sends SIGKILL): the program ends
    as if it had been killed itself, as it did when it was one process."""
    proc = _start(scene, TRANSFER_FACTOR, _command(scene, "transfer"))
    try:
        children = _children(proc.pid)
        assert len(children) == 1
        os.kill(children[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=20)
        assert (proc.returncode, err) == (-signal.SIGKILL, "")
    finally:
        end(proc)
