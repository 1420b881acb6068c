"""dtviewer.core.atomic.StagedFiles: several files written as one unit (a project and its derived
files).  Nothing under a final name changes before the commit, a failure leaves no temporary file
and names the final file, and a long name still fits beside the temporary of its own writer."""

from __future__ import annotations

import errno
import os

import pytest

from dtviewer.core import atomic
from dtviewer.core.atomic import OutputError, StagedFiles, atomic_write_bytes, atomic_write_json


def test_a_failure_before_the_commit_changes_no_final_file_and_names_it(tmp_path, monkeypatch):
    a, b = tmp_path / "p.corr.npz", tmp_path / "p.dtvproj"
    a.write_bytes(b"old a")
    b.write_bytes(b"old b")
    real = os.fsync

    def full(fd):
        if ".p.dtvproj." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(atomic.os, "fsync", full)
    with pytest.raises(OutputError) as info:
        with StagedFiles() as files:
            atomic_write_bytes(files.path(a), b"new a")
            atomic_write_json(files.path(b), {"new": True})
            files.commit()
    assert str(info.value).startswith(f"{b}: ") and ".part" not in str(info.value)
    assert a.read_bytes() == b"old a" and b.read_bytes() == b"old b"
    assert sorted(os.listdir(tmp_path)) == ["p.corr.npz", "p.dtvproj"]


def test_the_commit_renames_in_order_and_leaving_without_it_removes_the_temporaries(tmp_path):
    a, b = tmp_path / "p.rig.npz", tmp_path / "sub" / "q.dtvproj"
    with StagedFiles() as files:
        atomic_write_bytes(files.path(a), b"A")
        atomic_write_bytes(files.path(b), b"B")
        assert not a.exists() and not b.exists()
    assert sorted(os.listdir(tmp_path)) == ["sub"] and os.listdir(tmp_path / "sub") == []
    with StagedFiles() as files:
        atomic_write_bytes(files.path(a), b"A")
        atomic_write_bytes(files.path(b), b"B")
        files.commit()
    assert a.read_bytes() == b"A" and b.read_bytes() == b"B" and files.committed
    assert sorted(os.listdir(tmp_path)) == ["p.rig.npz", "sub"] and os.listdir(tmp_path / "sub") == ["q.dtvproj"]


def test_a_long_name_fits_beside_its_writer_s_temporary(tmp_path):
    final = tmp_path / ("a-long-project-name-" * 10 + ".dtvproj")         # 208 characters
    with StagedFiles() as files:
        atomic_write_json(files.path(final), {"ok": 1})
        files.commit()
    assert final.read_text() == '{"ok": 1}\n' and os.listdir(tmp_path) == [final.name]


@pytest.mark.parametrize("name", ["p.corr.npz", "a-long-project-name-" * 10 + ".corr.npz"])
def test_what_a_killed_save_left_is_removed_by_the_next_save(tmp_path, name):
    """A save killed while it wrote a staged file (the viewer crashed, SIGKILL) leaves the staged
    temporary and the one its writer (atomic_write) made beside it, which holds the partial bytes.
    The next save of that file removed the first only when its name was not shortened, and the
    second never (its name starts with the staged one's, not with the final name's)."""
    import signal
    import subprocess
    import sys

    final = tmp_path / name
    script = (
        "import os, signal, sys\n"
        "from dtviewer.core.atomic import StagedFiles, atomic_write\n"
        "with StagedFiles() as files:\n"
        "    with atomic_write(files.path(sys.argv[1]), 'wb') as fh:\n"
        "        fh.write(b'partial'); fh.flush()\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", script, str(final)], capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert len(os.listdir(tmp_path)) == 2            # the staged temporary and its writer's
    with StagedFiles() as files:
        atomic_write_bytes(files.path(final), b"whole")
        files.commit()
    assert final.read_bytes() == b"whole" and os.listdir(tmp_path) == [final.name]
