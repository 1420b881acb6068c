"""``dtviewer batch`` tidies the ``.part`` files a killed run left in a pair's folder and beside a
correspondence, and only those: a part whose recorded writer still runs (another batch on the same
folder, a ``transfer`` into it) is kept (see dtviewer.core.atomic's writer record)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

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


#: dtviewer.core.batch.UNRECORDED_PART_AGE
DAY = 24 * 3600


def _unrecorded(folder: Path, name: str, tag: str, *, age: float) -> Path:
    """An older dtviewer's temporary file for ``name`` (``.<name>.<8 random>.part``, no writer in
    its name), last written ``age`` seconds ago."""
    import os
    import time

    part = folder / f".{name}.{tag}.part"
    part.write_bytes(b"v 1 2")
    assert part_writer(part) is None
    os.utime(part, (time.time() - age, time.time() - age))
    return part


@pytest.mark.parametrize("force", [False, True], ids=["skipped", "redone"])
def test_an_older_version_s_parts_go_when_a_day_old_and_not_open(tmp_path, force):
    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    out = tmp_path / "out"
    assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"]) == 0
    pair, maps = out / "fat" / "bend", out / "fat" / "correspondences"
    first = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*.obj"))}
    gone = {
        _unrecorded(pair, "old-1.obj", "abcd1234", age=2 * DAY),    # an output this run does not write
        _unrecorded(pair, "bend-1.obj", "efgh_567", age=DAY + 60),  # one it writes
        _unrecorded(maps, "tube.npz", "qrst7890", age=2 * DAY),     # beside the correspondence
        _unrecorded(out, "batch-report.json", "uvwx1234", age=2 * DAY),
    }
    held = _unrecorded(pair, "old-3.obj", "mnop3456", age=2 * DAY)
    kept = {
        _unrecorded(pair, "old-2.obj", "ijkl9012", age=DAY - 600),  # written less than a day ago
        _unrecorded(maps, "tube.npz", "yz012345", age=60),
        held,                                                       # open in a live process
        _unrecorded(pair, "notes", "x", age=2 * DAY),               # not a dtviewer name: '.notes.x.part'
    }
    reader = subprocess.Popen([sys.executable, "-c", "import sys; f = open(sys.argv[1], 'rb'); print('open', "
                               "flush=True); sys.stdin.read()", str(held)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert reader.stdout.readline() == "open\n"
        assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1",
                     *(["--force"] if force else [])]) == 0
        assert set(out.rglob(".*.part")) == kept
        assert not any(p.exists() for p in gone)
        assert {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*.obj"))} == first
        report = (out / "batch-report.json").read_text()
        assert ('"status": "done"' in report) is force and ('"status": "skipped"' in report) is not force
    finally:
        reader.stdin.close()
        reader.wait(timeout=60)
    assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"]) == 0
    assert set(out.rglob(".*.part")) == kept - {held}           # closed now: it goes
