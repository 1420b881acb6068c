"""An output beyond the file-size limit names the limit and the fix.

A write past the process's file-size limit (``ulimit -f``, ``RLIMIT_FSIZE``: a cluster job's or a
login shell's limit) or past the file system's largest file (4 GiB on FAT32) fails with ``EFBIG``
(Python ignores ``SIGXFSZ``).  The message was the system's bare "File too large", without the fix
every user-facing error gives."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import numpy as np
import pytest

from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE, POSIX")

FIX = ("the file would be larger than this process may write (the shell's file-size limit, `ulimit -f`, "
       "or the file system's largest file, 4 GiB on FAT32); raise the limit, or write to another disk")


def _limit():
    # 8 KiB: the lock and the staging folder fit, a frame of the 1,200-vertex cylinder does not
    resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))


@pytest.mark.parametrize("fmt, name", [("obj", "pose-1.obj"), ("npz", "sequence.npz")])
def test_a_transfer_past_the_file_size_limit_names_the_output_and_the_limit(tmp_path, fmt, name):
    V, F = cylinder(40, 30)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.4, 0.7], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.05, 0.02)]),
             names=np.array(["pose-1"]))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "src.obj"),
         "--target", str(tmp_path / "tgt.obj"), "--poses", str(tmp_path / "poses.npz"), "-o", str(out),
         "--format", fmt, "-q"],
        capture_output=True, text=True, timeout=300, preexec_fn=_limit,
        env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path / "state")})
    assert (proc.returncode, proc.stderr.splitlines()) == (2, [f"dtviewer: error: {out / name}: {FIX}"])
    assert not out.exists()         # nothing half-written is left: the folder it made is removed


def test_a_usd_layer_past_the_file_size_limit_is_not_said_to_need_free_space(tmp_path):
    pytest.importorskip("pxr")
    V, F = cylinder(40, 30)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.4, 0.7], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.05 * k, 0.02) for k in range(4)]))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "src.obj"),
         "--target", str(tmp_path / "tgt.obj"), "--poses", str(tmp_path / "poses.npz"), "-o", str(out),
         "--format", "usd", "-q"],
        capture_output=True, text=True, timeout=300, preexec_fn=_limit,
        env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path / "state")})
    assert (proc.returncode, proc.stderr.splitlines()) == (2, [
        f"dtviewer: error: {out / 'sequence.usdc'}: USD could not write the layer (Error occurred writing file: "
        f"File too large): {FIX}"])
    assert not out.exists()
