"""atomic_write's temporary files: a writer killed before its rename leaves a hidden ``.part``; the
next write of the same file removes it, and never a live writer's (the name records the writer)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

from dtviewer.core.atomic import atomic_write, host_tag, part_writer, process_start
from meshes import bend_twist, cylinder

#: the child: write a GLB sequence through the direct API (export.write_glb_sequence), and stop for
#: good at the sync before the rename -- the whole file written in the .part -- saying so in a file
CHILD = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, sys.argv[3])
    from meshes import bend_twist, cylinder
    import dtviewer.core.atomic as atomic
    from dtviewer.core.export import write_glb_sequence

    def held(fd):
        Path(sys.argv[2]).write_text(str(os.getpid()))
        while True:
            time.sleep(60)

    atomic.os.fsync = held
    V, F = cylinder(8, 6)
    write_glb_sequence(sys.argv[1], V, F, np.stack([bend_twist(V, 0.1 * k, 0.05 * k) for k in range(1, 4)]),
                       ["a", "b", "c"])
""")


def _held_writer(out: Path, tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    """The child writing ``out``, held before its rename; it and its ``.part`` file."""
    ready = tmp_path / f"ready-{len(list(tmp_path.glob('ready-*')))}"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(ready), str(Path(__file__).parent)],
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120          # a bound on a stuck child, not a timing assert
    while not ready.exists():
        if proc.poll() is not None:
            raise AssertionError(proc.stderr.read().decode())
        assert time.monotonic() < deadline, "the child did not reach the rename"
        time.sleep(0.02)
    parts = sorted(out.parent.glob(f".{out.name}.*.part"))
    assert len(parts) == 1 and not out.exists(), sorted(p.name for p in out.parent.iterdir())
    assert part_writer(parts[0]) == (out.name, proc.pid, process_start(proc.pid) + host_tag())
    return proc, parts[0]


def _kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


def _write(out: Path) -> np.ndarray:
    from dtviewer.core.export import write_glb_sequence

    V, F = cylinder(8, 6)
    frames = np.stack([bend_twist(V, 0.2 * k, 0.1 * k) for k in range(1, 5)])
    write_glb_sequence(out, V, F, frames, ["w", "x", "y", "z"])
    return frames


def test_a_killed_writers_part_is_removed_by_the_next_write_of_the_file(tmp_path):
    """SIGKILL during the final sync of a direct write_glb_sequence leaves the whole file as a hidden
    .part naming the dead writer; the next write of the same output removes it and writes the file."""
    from dtviewer.core.export import read_glb

    out = tmp_path / "anim" / "sequence.glb"
    proc, part = _held_writer(out, tmp_path)
    _kill(proc)
    assert part.is_file() and part.stat().st_size > 0           # what the kill leaves
    frames = _write(out)
    assert sorted(p.name for p in out.parent.iterdir()) == ["sequence.glb"]
    np.testing.assert_allclose(read_glb(out).frames(), frames, atol=1e-5)


def test_a_live_writers_part_is_left_and_its_write_still_ends(tmp_path):
    """While another process writes the same output (held before its rename), a write of it here
    leaves that writer's .part alone; once the writer is killed, the next write removes it."""
    out = tmp_path / "sequence.glb"
    proc, part = _held_writer(out, tmp_path)
    try:
        _write(out)
        assert part.is_file() and out.is_file()
        assert sorted(p.name for p in tmp_path.glob(".sequence.glb.*.part")) == [part.name]
    finally:
        _kill(proc)
    _write(out)
    assert not part.exists() and not list(tmp_path.glob(".*.part"))


def test_which_parts_a_write_removes(tmp_path):
    """Removed: a dead writer's (a pid that no longer runs; a running pid that started at another
    time: a later process that got it).  Kept: this process's (another thread may be writing it), a
    running process's, an older dtviewer's name that records no writer, another output's, a link."""
    out = tmp_path / "a.txt"
    me, start = os.getpid(), process_start(os.getpid())
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    parent = os.getppid()
    names = {
        "dead": f".a.txt.{dead.pid}-{process_start(dead.pid)}-k1ll3d_x.part",
        "reused": f".a.txt.{me}-{int(start or 0) + 12345}-r3us3d.part",
        "mine": f".a.txt.{me}-{start}-l1v3abcd.part",
        "running": f".a.txt.{parent}-{process_start(parent)}-p4r3nt00.part",
        "older": ".a.txt.x1y2z3w4.part",
        "other": f".b.txt.{dead.pid}-{process_start(dead.pid)}-0th3r000.part",
    }
    for name in names.values():
        (tmp_path / name).write_text("partial")
    (tmp_path / f".a.txt.{dead.pid}--l1nk0000.part").symlink_to(tmp_path / names["older"])
    with atomic_write(out) as fh:
        fh.write("complete\n")
    gone = {"dead"} | ({"reused"} if start else set())       # no /proc: the start time is unknown
    left = sorted(p.name for p in tmp_path.iterdir() if p.name != "a.txt")
    assert left == sorted([n for k, n in names.items() if k not in gone] + [f".a.txt.{dead.pid}--l1nk0000.part"])
    assert out.read_text() == "complete\n"


def test_another_hosts_part_in_a_shared_folder_is_never_removed(tmp_path, monkeypatch):
    """On a folder shared by a cluster's hosts (an ordering cache, a batch's output), another host's
    writer cannot be judged by its pid here: its .part is left alone; this host's dead writer's, and
    an earlier dtviewer's name without the host, are judged as before."""
    import dtviewer.core.atomic as atomic

    out = tmp_path / "cache.npz"
    dead = 2 ** 22 + 12345                                        # above any pid this test machine gives
    assert not atomic.writer_runs(dead, "1")
    other = "h" + ("0" * 8 if host_tag() != "h" + "0" * 8 else "1" * 8)
    theirs = tmp_path / f".cache.npz.{dead}-1{other}-abc123.part"
    mine = tmp_path / f".cache.npz.{dead}-1{host_tag()}-def456.part"
    older = tmp_path / f".cache.npz.{dead}-1-ghi789.part"
    for p in (theirs, mine, older):
        p.write_bytes(b"half")
    assert part_writer(theirs) == ("cache.npz", dead, "1" + other)
    assert atomic.writer_runs(dead, "1" + other) and not atomic.writer_runs(dead, "1" + host_tag())
    with atomic_write(out, "wb") as fh:
        fh.write(b"whole")
    assert out.read_bytes() == b"whole"
    assert theirs.exists() and not mine.exists() and not older.exists()
