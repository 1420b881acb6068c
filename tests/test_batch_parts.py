"""``dtviewer batch`` tidies the ``.part`` files a killed run left in a pair's folder and beside a
correspondence, and only those: a part whose recorded writer still runs (another batch on the same
folder, a ``transfer`` into it) is kept (see dtviewer.core.atomic's writer record)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dtviewer.cli import main
from dtviewer.core.atomic import part_writer, process_start, writer_runs

import batchdata


def _writer(*, live: bool) -> tuple[subprocess.Popen, str]:
    """A process and its start time; ``live=False``: it has ended (its pid and start name a dead writer)."""
    proc = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    start = process_start(proc.pid)
    assert start != ""
    if not live:
        proc.stdin.close()
        proc.wait(timeout=60)
    assert writer_runs(proc.pid, start) is live
    return proc, start


def _part(folder: Path, name: str, proc: subprocess.Popen, start: str, tag: str) -> Path:
    """An atomic write's temporary file for ``name`` recording writer ``proc``."""
    part = folder / f".{name}.{proc.pid}-{start}-{tag}.part"
    part.write_bytes(b"v 1 2")
    assert part_writer(part) == (name, proc.pid, start)
    return part


def test_a_batch_removes_dead_writers_parts_and_keeps_live_ones(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    out = tmp_path / "out"
    assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"]) == 0
    pair, maps = out / "fat" / "bend", out / "fat" / "correspondences"
    first = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*.obj"))}
    live, live_start = _writer(live=True)
    dead, dead_start = _writer(live=False)
    try:
        kept = {
            _part(pair, "bend-1.obj", live, live_start, "live0001"),   # an output this run writes
            _part(pair, "old-1.obj", live, live_start, "live0002"),    # one it does not
            _part(maps, "tube.npz", live, live_start, "live0003"),     # the correspondence it recomputes
        }
        for folder, name, tag in ((pair, "bend-2.obj", "dead0001"), (pair, "old-1.obj", "dead0002"),
                                  (maps, "tube.npz", "dead0003")):
            _part(folder, name, dead, dead_start, tag)
        assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1", "--force"]) == 0
        assert set(out.rglob(".*.part")) == kept
        assert {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*.obj"))} == first
        assert sorted(p.name for p in pair.iterdir() if not p.name.endswith(".part")) == \
            ["bend-1.obj", "bend-2.obj", "manifest.json"]
    finally:
        live.stdin.close()
        live.wait(timeout=60)
