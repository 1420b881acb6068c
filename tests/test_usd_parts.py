"""A process killed while ``write_usd_sequence`` writes (a direct API call, no export folder) left
its hidden ``.<file>.<random>.usd-part`` staging folder beside the file for ever.  The folder now
names its writer (pid and start time, in a marker file); the next write into that folder, or
``tidy_usd_parts``, removes those of dead writers, and nothing that is not dtviewer's own."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pxr")

from dtviewer.core.usd import PART_MARKER, _process_start, tidy_usd_parts, write_usd_sequence  # noqa: E402

from meshes import bend_twist, cylinder  # noqa: E402

#: the child: write a sequence, and stop for good once the layer is in the staging folder (just
#: before it is renamed to the output), saying so in a file; the parent then kills it
CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, sys.argv[3])
    from meshes import bend_twist, cylinder
    import dtviewer.core.usd as usd

    def held(written, path):
        Path(sys.argv[2]).write_text("before the rename")   # the output: never
        while True:
            time.sleep(60)

    usd.move_into_place = held
    V, F = cylinder(8, 6)
    frames = np.stack([bend_twist(V, 0.1 * k, 0.05 * k) for k in range(1, 4)])
    usd.write_usd_sequence(sys.argv[1], F, frames, ["a", "b", "c"])
""")


def _killed_writer(out: Path, tmp_path: Path) -> Path:
    """Run the child writing ``out``, SIGKILL it once the layer is staged; return its part folder."""
    ready = tmp_path / f"ready-{len(list(tmp_path.glob('ready-*')))}"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(ready), str(Path(__file__).parent)],
                            stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120          # a bound on a stuck child, not a timing assert
        while not ready.exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the child did not reach the rename"
            time.sleep(0.02)
        parts = [p for p in out.parent.iterdir() if p.name.endswith(".usd-part")]
        assert len(parts) == 1, sorted(p.name for p in out.parent.iterdir())
        marker = (parts[0] / PART_MARKER).read_text().split()
        assert marker[0] == str(proc.pid) and marker[1:] == [_process_start(proc.pid)] * (len(marker) - 1)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert parts[0].is_dir() and not out.exists()    # what the kill leaves
    return parts[0]


def _frames():
    V, F = cylinder(8, 6)
    return F, np.stack([bend_twist(V, 0.2 * k, 0.1 * k) for k in range(1, 3)])


def test_the_next_write_removes_the_part_a_killed_writer_left(tmp_path):
    folder = tmp_path / "shots"
    folder.mkdir()
    left = _killed_writer(folder / "walk.usdc", tmp_path)
    F, V = _frames()
    write_usd_sequence(folder / "run.usda", F, V, ["x", "y"])       # another file in the same folder
    assert not left.exists()
    assert sorted(p.name for p in folder.iterdir()) == ["run.usda"]
    left = _killed_writer(folder / "walk.usdc", tmp_path)
    write_usd_sequence(folder / "walk.usdc", F, V, ["x", "y"])       # the same file, written again
    assert not left.exists()
    assert sorted(p.name for p in folder.iterdir()) == ["run.usda", "walk.usdc"]


def test_tidy_removes_the_part_of_a_killed_writer_and_nothing_else(tmp_path):
    folder = tmp_path / "shots"
    folder.mkdir()
    left = _killed_writer(folder / "walk.usdc", tmp_path)
    me = f"{os.getpid()} {_process_start(os.getpid())}\n"
    dead_pid = _dead_pid()

    def part(name: str, marker: str | None, extra: tuple[str, ...] = ()) -> Path:
        p = folder / name
        p.mkdir()
        if marker is not None:
            (p / PART_MARKER).write_text(marker)
        for e in extra:
            (p / e).write_text("x")
        return p

    keep = [
        part(f".a.usdc.{os.getpid()}-live1234.usd-part", me),                    # a live writer (this one)
        part(f".b.usdc.{dead_pid}-nomark12.usd-part", None, ("layer.usdc",)),      # no marker: not known ours
        part(f".c.usdc.{dead_pid}-other123.usd-part", f"{dead_pid} 1\n", ("notes.txt",)),   # a file not ours
        part(f".d.usdc.{dead_pid}-pidxx123.usd-part", f"{dead_pid + 1} 1\n"),    # the marker's pid is not the name's
        part(f"e.usdc.{dead_pid}-hidden12.usd-part", f"{dead_pid} 1\n"),        # not the hidden name
        part(f".f.usdc.{dead_pid}.usd-part", f"{dead_pid} 1\n"),                # no random part
        part("mine", f"{dead_pid} 1\n"),
    ]
    target = folder / "target-dir"
    target.mkdir()
    (target / PART_MARKER).write_text(f"{dead_pid} 1\n")
    link = folder / f".g.usdc.{dead_pid}-linked12.usd-part"
    link.symlink_to(target, target_is_directory=True)                           # a link: never followed
    reused = part(f".h.usdc.{os.getpid()}-reused12.usd-part", f"{os.getpid()} 1\n", ("layer.usda",))
    gone = part(f".i.usdc.{dead_pid}-gone1234.usd-part", f"{dead_pid}\n", ("layer.usdc",))
    removed = tidy_usd_parts(folder)
    expected = {left, gone} | ({reused} if _process_start(os.getpid()) not in ("", "1") else set())
    assert set(removed) == expected
    assert all(not p.exists() for p in expected)
    assert all(p.exists() for p in keep) and link.is_symlink() and (target / PART_MARKER).is_file()
    assert tidy_usd_parts(folder) == []


def _dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid
