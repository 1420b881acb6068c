"""Faults: ``transfer`` killed (SIGKILL) or terminated (SIGTERM) at random points, Ctrl-C during
start-up, two writers into one output.

After every fault the output folder keeps the promise: a folder with a manifest is one complete,
consistent export (every file it lists is there and holds that run's result), and after SIGTERM or
Ctrl-C no temporary file, staging folder or lock is left; a rerun cleans what SIGKILL left.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh, write_obj
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

DTVIEWER = [sys.executable, "-m", "dtviewer"]
ANCHORS = ("centroid", "none")


def env(tmp: Path) -> dict:
    return {**{k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"},
            "DTVIEWER_STATE_DIR": str(tmp / "state")}


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """A cylinder of 3,600 vertices, 40 poses in an .npz, and each anchor's complete export."""
    d = tmp_path_factory.mktemp("faults")
    V, F = cylinder(36, 99)
    write_obj(d / "src.obj", V, F)
    write_obj(d / "tgt.obj", V * [1.0, 1.4, 0.7], F)
    poses = np.stack([bend_twist(V, 0.05 * k, 0.02 * k) for k in range(1, 41)])
    np.savez(d / "poses.npz", vertices=poses)
    expected, seconds = {}, {}
    for anchor in ANCHORS:
        t0 = time.perf_counter()
        out = subprocess.run(transfer_cmd(d, d / f"ref-{anchor}", anchor), capture_output=True, text=True,
                             env=env(d), timeout=300)
        seconds[anchor] = time.perf_counter() - t0
        assert out.returncode == 0, out.stderr
        expected[anchor] = {p.name: p.read_bytes() for p in (d / f"ref-{anchor}").glob("*.obj")}
    return d, expected, seconds


def transfer_cmd(d: Path, out: Path, anchor: str, *extra) -> list[str]:
    return [*DTVIEWER, "transfer", "--source", str(d / "src.obj"), "--target", str(d / "tgt.obj"),
            "--poses", str(d / "poses.npz"), "-o", str(out), "--anchor", anchor, "--normals", "-q", *extra]


def hidden(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.name.startswith(".") or p.name.endswith(".part"))


def assert_promise(folder: Path, expected: dict) -> str | None:
    """Check the folder's promise; return the manifest's anchor (None: no manifest)."""
    man_path = folder / "manifest.json"
    if not man_path.exists():
        return None
    man = json.loads(man_path.read_text())            # complete JSON, never a half-written one
    anchor = man["anchor"]
    want = expected[anchor]
    listed = [f["output"] for f in man["frames"]]
    assert sorted(listed) == sorted(want) == sorted(man.get("files", listed))
    for name in listed:        # every file of the manifest's run, complete, none of the other run
        assert (folder / name).read_bytes() == want[name], name
    return anchor


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["kill-9", "sigterm"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_killed_force_rerun_never_breaks_the_folder_promise(big, tmp_path, sig, seed):
    d, expected, seconds = big
    rng = np.random.default_rng(seed + 100 * int(sig))
    out = tmp_path / "out"
    shutil.copytree(d / "ref-centroid", out)       # the previous, complete export
    proc = subprocess.Popen(transfer_cmd(d, out, "none", "--force"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env(tmp_path))
    time.sleep(float(rng.uniform(0.2, 1.1)) * seconds["none"])
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    anchor = assert_promise(out, expected)
    if sig == signal.SIGTERM:
        # -15: the signal came while the interpreter itself started or finalized (CPython puts the
        # default handlers back at the end of its shutdown), outside any code of ours; a shell
        # reports it as exit 143 too, and the folder still keeps its promise (checked above)
        assert proc.returncode in (0, 143, -signal.SIGTERM), (proc.returncode, err)
        assert hidden(out) == [], hidden(out)            # no .part, no staging folder, no lock
        if proc.returncode == 143:
            assert err.strip().splitlines()[-1] == "dtviewer: terminated"
    if proc.returncode == 0:
        assert anchor == "none"
    if sig == signal.SIGTERM:
        return
    # after kill -9, a rerun finishes the job and leaves nothing behind
    again = subprocess.run(transfer_cmd(d, out, "none", "--force"), capture_output=True, text=True,
                           env=env(tmp_path), timeout=300)
    assert again.returncode == 0, again.stderr
    assert assert_promise(out, expected) == "none" and hidden(out) == []


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to see the imports")
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ctrl_c_during_start_up_exits_130_without_a_traceback(big, tmp_path, seed):
    d, _, _ = big
    rng = np.random.default_rng(seed)
    exe = Path(sys.executable).with_name("dtviewer")
    cmd = [str(exe)] if exe.exists() else DTVIEWER
    proc = subprocess.Popen([*cmd, *transfer_cmd(d, tmp_path / "out", "none")[len(DTVIEWER):]],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(tmp_path))
    # wait until the heavy imports (numpy) are under way: past the interpreter's own start-up
    t0 = time.monotonic()
    while time.monotonic() - t0 < 30:
        try:
            if "numpy" in Path(f"/proc/{proc.pid}/maps").read_text():
                break
        except OSError:
            break
        time.sleep(0.002)
    time.sleep(float(rng.uniform(0.0, 0.4)))
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    if proc.returncode != 0:
        assert proc.returncode == 130 and err.strip().splitlines()[-1] == "dtviewer: interrupted", err
    assert not (tmp_path / "out").exists() or hidden(tmp_path / "out") == []


@pytest.mark.parametrize("where", ["weakref callback", "__del__"])
def test_a_signal_inside_a_callback_whose_errors_python_ignores_still_stops_the_program(tmp_path, where):
    """Seen in CI: Ctrl-C during start-up landed in importlib's module-lock weakref callback;
    Python prints an exception raised there as "Exception ignored in ..." with a traceback and
    goes on, so the interrupt was lost and a traceback was on screen. It is delivered again."""
    script = f"""
import os, signal, sys, time, weakref
sys.argv = [os.path.join(sys.prefix, "bin", "dtviewer"), "transfer"]
import dtviewer.cli as cli

class Thing:
    def __del__(self):
        if {where == "__del__"!r}:
            os.kill(os.getpid(), signal.SIGINT)     # the handler raises here, inside __del__

def callback(_):
    os.kill(os.getpid(), signal.SIGINT)             # ... or here, inside a weakref callback

with cli._Signals() as signals:
    try:
        thing = Thing()
        ref = weakref.ref(thing, callback) if {where == "weakref callback"!r} else None
        del thing
        for _ in range(500):
            time.sleep(0.01)
        print("not interrupted", flush=True)
    except KeyboardInterrupt as exc:
        print("interrupted", exc.exit_code, flush=True)
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                         env=env(tmp_path))
    assert out.stdout.split() == ["interrupted", "130"], out
    assert out.stderr == "", out


def test_ctrl_c_as_a_finished_transfer_exits_is_never_a_death_by_the_signal(big, tmp_path):
    """Seen by a tester: SIGINT just after `transfer` printed its "wrote" line (USD output) killed
    the finished program by the signal (the interpreter's finalization sets the default handler
    back, and tearing down the libraries took 0.3 s): exit 130 without any line, 3 runs in 3.
    The program now ends as soon as the command has finished: exit 0 (or 130 with its line)."""
    pytest.importorskip("pxr")
    d, _, _ = big
    exe = Path(sys.executable).with_name("dtviewer")
    cmd = [str(exe)] if exe.exists() else DTVIEWER
    for run in range(3):
        out = tmp_path / f"out{run}"
        args = [a for a in transfer_cmd(d, out, "none", "--format", "usd")[len(DTVIEWER):] if a != "-q"]
        proc = subprocess.Popen([*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env(tmp_path))
        line = proc.stdout.readline()
        assert line.startswith("wrote "), line
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode in (0, 130), (proc.returncode, err)
        if proc.returncode == 130:
            assert err.strip().splitlines()[-1] == "dtviewer: interrupted", err
        assert (out / "manifest.json").exists() and hidden(out) == []


@pytest.mark.parametrize("command,quiet", [("transfer", True), ("correspond", True), ("gui", False)])
def test_sigterm_before_main_and_after_it_returned_is_one_line_and_143(tmp_path, command, quiet):
    """The windows around main(): the interpreter loading our modules, and shutting down after the
    work is done. A SIGTERM there exits 143 with 'dtviewer: terminated' (headless commands), not a
    death by the signal (seen in CI: a SIGTERM that arrived as the run finished gave -15)."""
    script = f"""
import os, signal, sys, time
sys.argv = [os.path.join(sys.prefix, "bin", "dtviewer"), "{command}"]
import dtviewer.cli as cli
before = signal.getsignal(signal.SIGTERM)
with cli._Signals(term="{command}" != "gui"):
    pass
after = signal.getsignal(signal.SIGTERM)
print(before is cli._exit_quietly, after is cli._exit_quietly, flush=True)
os.kill(os.getpid(), signal.SIGTERM)
time.sleep(10)
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                         env=env(tmp_path))
    if quiet:
        assert out.stdout.split() == ["True", "True"], out
        assert out.returncode == 143 and out.stderr.strip() == "dtviewer: terminated", out
    else:        # the viewer keeps the default SIGTERM (Qt's own handling)
        assert out.stdout.split() == ["False", "False"], out
        assert out.returncode == -signal.SIGTERM, out


def test_a_second_writer_is_refused_while_the_first_holds_the_output(big, tmp_path):
    from dtviewer.core.atomic import OutputLock

    d, expected, _ = big
    out = tmp_path / "out"
    shutil.copytree(d / "ref-centroid", out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with OutputLock(out, folder=True):          # another dtviewer is writing this folder
        second = subprocess.run(transfer_cmd(d, out, "none", "--force"), capture_output=True, text=True,
                                env=env(tmp_path), timeout=300)
        assert second.returncode == 2
        line = second.stderr.strip().splitlines()[-1]
        assert line.startswith(f"dtviewer: error: {out}: another dtviewer is writing this output (pid "), line
        assert f"pid {os.getpid()} on {socket.gethostname()}, since " in line     # the host: a shared folder
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    done = subprocess.run(transfer_cmd(d, out, "none", "--force"), capture_output=True, text=True,
                          env=env(tmp_path), timeout=300)
    assert done.returncode == 0 and assert_promise(out, expected) == "none"


def _wait_for_line(proc, needle: str, timeout: float = 120) -> list[str]:
    """Read ``proc``'s stderr until a line holds ``needle`` (the rest is read on a thread)."""
    seen: list[str] = []
    found = threading.Event()

    def pump():
        for line in proc.stderr:
            seen.append(line)
            if needle in line:
                found.set()
        found.set()

    threading.Thread(target=pump, daemon=True).start()
    assert found.wait(timeout), seen
    return seen


def test_two_concurrent_transfers_into_one_folder(big, tmp_path):
    d, expected, _ = big
    out = tmp_path / "out"
    first = subprocess.Popen(transfer_cmd(d, out, "centroid")[:-1], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env(tmp_path))
    _wait_for_line(first, "transfer [")                  # it holds the folder now
    second = subprocess.run(transfer_cmd(d, out, "none", "--force"), capture_output=True, text=True,
                            env=env(tmp_path), timeout=300)
    first.wait(timeout=300)
    assert first.returncode == 0
    if second.returncode == 2:                           # refused while the first was writing
        assert "another dtviewer is writing this output" in second.stderr
        assert assert_promise(out, expected) == "centroid"
    else:                                                # the first had finished: --force replaced it
        assert second.returncode == 0 and assert_promise(out, expected) == "none"
    assert hidden(out) == []


def test_two_concurrent_correspond_runs_into_one_file(tmp_path):
    from dtviewer.core.markers import Markers, save_markers

    V, F = cylinder(24, 40)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", bend_twist(V * [1.0, 1.2, 0.9], 0.4, 0.0), F)
    idx = np.array([0, 11, 200, 480, 700, len(V) - 1])
    save_markers(tmp_path / "m.cons", Markers(np.stack([idx, idx], 1)))
    base = [*DTVIEWER, "correspond", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "tgt.obj"),
            "--markers", str(tmp_path / "m.cons"), "-o", str(tmp_path / "c.npz")]
    slow = ["--w-closest", ",".join(["1"] * 40)]         # a long solve: 40 closest-point steps
    first = subprocess.Popen(base + slow, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env(tmp_path))
    _wait_for_line(first, "correspond [")
    # paused while the second runs: under load the second's start-up outlasted the first's solve
    first.send_signal(signal.SIGSTOP)
    try:
        second = subprocess.run(base + ["--force", "-q"], capture_output=True, text=True,
                                env=env(tmp_path), timeout=300)
    finally:
        first.send_signal(signal.SIGCONT)
    first.communicate(timeout=300)
    assert first.returncode == 0
    assert second.returncode == 2, second.stderr
    assert "another dtviewer is writing this output" in second.stderr
    from dtviewer.core.correspondence import load_correspondence

    corr = load_correspondence(tmp_path / "c.npz", load_mesh(tmp_path / "src.obj"), load_mesh(tmp_path / "tgt.obj"))
    assert corr.params["w_closest"] == [1.0] * 40        # the first run's result, not lost
    assert hidden(tmp_path) == []


# -- an interrupt inside a lock / staging / commit step is held until the step is done ---------

def _signal_inside(monkeypatch, module, name, *, after_calls: int = 1):
    """Make ``module.name`` send this process a SIGTERM right after its ``after_calls``-th call."""
    real = getattr(module, name)
    calls = {"n": 0}

    def wrapped(*a, **k):
        out = real(*a, **k)
        calls["n"] += 1
        if calls["n"] == after_calls:
            os.kill(os.getpid(), signal.SIGTERM)
        return out

    monkeypatch.setattr(module, name, wrapped)
    return calls


def _stage_two_files(folder: Path, force: bool = False):
    from dtviewer.core.atomic import StagedOutput

    with StagedOutput(folder, ["a.txt", "b.txt"], force=force) as out:
        for n in ("a.txt", "b.txt"):
            out.path(n).write_text(f"new {n}")
        out.commit({"run": "new"})


@pytest.fixture
def term_handler():
    from dtviewer.cli import _Signals

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")
    with _Signals(term=True) as s:
        yield s


def test_sigterm_while_taking_the_lock_leaves_no_lock_file(tmp_path, monkeypatch, term_handler):
    from dtviewer.core import atomic
    from dtviewer.core.errors import Interrupted

    _signal_inside(monkeypatch, atomic.fcntl, "flock")
    with pytest.raises(Interrupted) as info:
        _stage_two_files(tmp_path / "out")
    assert info.value.exit_code == 143
    assert not (tmp_path / "out").exists() or hidden(tmp_path / "out") == []


def test_sigterm_while_making_the_staging_folder_leaves_none(tmp_path, monkeypatch, term_handler):
    from dtviewer.core import atomic
    from dtviewer.core.errors import Interrupted

    _signal_inside(monkeypatch, atomic.tempfile, "mkdtemp")
    (tmp_path / "out").mkdir()
    with pytest.raises(Interrupted):
        _stage_two_files(tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize("after", [1, 2, 3, 4])
def test_sigterm_during_the_commit_s_renames_finishes_them_first(tmp_path, monkeypatch, term_handler, after):
    """Interrupted after any rename of the commit (the manifest into staging, a file moved in): the commit completes (new manifest over the new
    files), then the interrupt is raised; nothing hidden is left."""
    from dtviewer.core import atomic
    from dtviewer.core.errors import Interrupted

    out = tmp_path / "out"
    out.mkdir()
    for n in ("a.txt", "b.txt"):
        (out / n).write_text(f"old {n}")
    (out / "manifest.json").write_text(json.dumps({"run": "old", "files": ["a.txt", "b.txt"]}))
    _signal_inside(monkeypatch, atomic.os, "replace", after_calls=after)
    with pytest.raises(Interrupted):
        _stage_two_files(out, force=True)
    man = json.loads((out / "manifest.json").read_text())
    assert man["run"] == "new" and man["files"] == ["a.txt", "b.txt"]
    assert [(out / n).read_text() for n in man["files"]] == ["new a.txt", "new b.txt"]
    assert hidden(out) == []


def test_sigterm_creating_an_atomic_file_s_temporary_leaves_none(tmp_path, monkeypatch, term_handler):
    from dtviewer.core import atomic
    from dtviewer.core.errors import Interrupted

    _signal_inside(monkeypatch, atomic.tempfile, "mkstemp")
    with pytest.raises(Interrupted):
        with atomic.atomic_write(tmp_path / "x.txt") as fh:
            fh.write("never")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_interrupts_held_by_nested_blocks_are_raised_once_at_the_outermost_end():
    from dtviewer.core.errors import Interrupted, interrupt, uninterruptible

    done = []
    with pytest.raises(Interrupted) as info:
        with uninterruptible():
            with uninterruptible():
                interrupt(15)
                done.append("inner")
            interrupt(2)          # a second one while held: the first is kept
            done.append("outer")
    assert done == ["inner", "outer"] and info.value.signum == 15
    with pytest.raises(Interrupted):
        interrupt(2)              # not held: raised at once


def test_an_interrupt_that_c_code_turned_into_another_error_is_still_the_interrupt(monkeypatch, capsys):
    """Ctrl-C inside numpy's C import surfaced as 'ImportError: PyCapsule_Import could not import
    module "datetime"' with no KeyboardInterrupt in its chain (seen under load): exit 130, not 70."""
    import argparse

    from dtviewer import cli

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals reach the main thread only")

    def func(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except KeyboardInterrupt:
            pass              # swallowed, as the C import did
        raise ImportError('PyCapsule_Import could not import module "datetime"')

    class Parser:
        def parse_args(self, argv):
            return argparse.Namespace(func=func)

    monkeypatch.setattr(cli, "build_parser", lambda *only: Parser())
    assert cli.main(["transfer"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "dtviewer: interrupted", err
