"""Temporary files a killed writer left in the ordering cache's folder (a SIGKILL, the OOM killer, a
host of the cluster that died mid-write) are removed by the next write of any ordering: this
host's dead writers' at once, any host's once a day old; a live or another host's recent one, and
files that are not the cache's, are left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core import ordering_cache
from dtviewer.core.atomic import host_tag, process_start
from test_cache_bound import keep, pattern

pytest.importorskip("sksparse.cholmod")

ROOT = Path(__file__).resolve().parents[1]
DAY = 86400.0


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE_SIZE", raising=False)
    folder = tmp_path / "cache" / "orderings"
    folder.mkdir(parents=True)
    return folder


def other_host() -> str:
    return "h00000000" if host_tag() != "h00000000" else "h11111111"


def dead_pid() -> tuple[int, str]:
    """(pid, start) of a process of this host that ran and ended."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    start = process_start(proc.pid)
    proc.kill()
    proc.wait()
    return proc.pid, start


def part(folder: Path, key: str, writer: str, ago: float, body: bytes = b"half an npz") -> Path:
    p = folder / f".{key}.npz.{writer}-x1y2z3.part" if writer else folder / f".{key}.npz.ab12cd34.part"
    p.write_bytes(body)
    t = time.time() - ago
    os.utime(p, (t, t))
    return p


def test_killed_writers_parts_go_at_the_next_write_live_and_other_hosts_recent_ones_stay(cache):
    me = f"{os.getpid()}-{process_start(os.getpid())}{host_tag()}"
    pid, start = dead_pid()
    dead = f"{pid}-{start}{host_tag()}"
    elsewhere = f"{os.getpid()}-123{other_host()}"      # a pid that runs here means nothing there
    k = [f"{i:x}" * 64 for i in range(1, 10)]
    gone = [part(cache, k[0], dead, 5),                 # this host's killed writer: at once
            part(cache, k[1], elsewhere, 1.5 * DAY),     # another host's, a day and a half old
            part(cache, k[2], "", 2 * DAY),             # an older dtviewer's (no writer), two days old
            part(cache, k[3], me, 2 * DAY)]             # a day old whoever wrote it
    stay = [part(cache, k[4], me, 5),                   # a live writer's (this process)
            part(cache, k[5], elsewhere, 0.5 * DAY),     # another host's, half a day old
            part(cache, k[6], "", 5)]                   # no writer recorded, recent
    others = [cache / f".notes.txt.{dead}-x1y2z3.part", cache / f".{k[7][:63]}.npz.{dead}-x.part"]
    for p in others:
        p.write_bytes(b"not the cache's")
        os.utime(p, (time.time() - 3 * DAY,) * 2)
    link = cache / f".{k[8]}.npz.{dead}-x1y2z3.part"
    os.symlink(others[0], link)
    os.utime(link, (time.time() - 3 * DAY,) * 2, follow_symlinks=False)
    # the next write, of another ordering, removes them
    assert keep(0)[1] == "computed"
    assert all(p.exists() for p in stay + others) and not any(p.exists() for p in gone)
    assert link.is_symlink()
    left = {p.name for p in cache.iterdir()}
    assert left == {p.name for p in stay + others} | {link.name, f"{ordering_cache.pattern_key(pattern(0), 'metis')}.npz"}


def test_the_function_says_what_it_removed_and_a_missing_folder_is_nothing(cache, tmp_path):
    pid, start = dead_pid()
    p = part(cache, "a" * 64, f"{pid}-{start}{host_tag()}", 1)
    assert ordering_cache.remove_stale_parts(cache) == [p]
    assert ordering_cache.remove_stale_parts(tmp_path / "none") == []
    q = part(cache, "b" * 64, f"1-2{other_host()}", 3600)
    assert ordering_cache.remove_stale_parts(cache) == []
    assert ordering_cache.remove_stale_parts(cache, age=1800) == [q]


_KILLED_WRITER = """
import os, sys, time
import numpy as np
from dtviewer.core import ordering_cache

def stuck(fh, **arrays):                    # half of the file written, then the process is killed
    fh.write(b"PK" + bytes(5000))
    fh.flush()
    print("writing", flush=True)
    time.sleep(120)

np.savez_compressed = stuck
ordering_cache.write(ordering_cache.path_for(sys.argv[1]), sys.argv[1], np.arange(5000))
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="no SIGKILL here")
def test_a_sigkilled_writers_part_of_another_ordering_is_removed(cache):
    """A writer SIGKILLed mid-write leaves its temporary file; the next ordering written, of
    another pattern, removes it (before, only a write of the same file did)."""
    key = "c" * 64
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, key], env=env, stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        parts = list(cache.glob(f".{key}.npz.*.part"))
        assert len(parts) == 1 and parts[0].stat().st_size >= 5000
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
    assert parts[0].exists()
    perm, how = keep(1)
    assert how == "computed" and not parts[0].exists()
    assert sorted(p.name for p in cache.iterdir()) == [
        f"{ordering_cache.pattern_key(pattern(1), 'metis')}.npz"]
    np.testing.assert_array_equal(perm, keep(1)[0])
