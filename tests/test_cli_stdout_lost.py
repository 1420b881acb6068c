"""The standard output a finished command could not write is an error, not exit 0.

The program ends a headless command with ``os._exit`` (no interpreter finalization, see
``cli._leave``). Python's standard output into a file or a pipe is block-buffered, so a command's
last lines ("wrote ...", check's report) are written only by the final flush; the program flushed
it with the error suppressed, so a full disk or a reader gone left the lines lost and exit 0, where
Python itself exits 120 naming the error."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/dev/full, POSIX pipes")


@pytest.fixture
def scene(tmp_path):
    V, F = cylinder(8, 10)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.4, 0.7], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.05, 0.02)]))
    return tmp_path


def _command(d, out):
    # `python -m dtviewer` is the program (cli._started_as_dtviewer): it ends with os._exit
    return [sys.executable, "-m", "dtviewer", "transfer", "--source", str(d / "src.obj"),
            "--target", str(d / "tgt.obj"), "--poses", str(d / "poses.npz"), "-o", str(out),
            "--anchor", "none"]


def _env(d):
    # the user's usual setting: a buffered standard output
    return {**{k: v for k, v in os.environ.items() if k not in ("PYTHONUNBUFFERED", "PYTHONWARNINGS")},
            "DTVIEWER_STATE_DIR": str(d / "state")}


def test_a_full_disk_under_the_standard_output_is_an_error_naming_it(scene):
    with open("/dev/full", "w") as full:
        proc = subprocess.run(_command(scene, scene / "out"), stdout=full, stderr=subprocess.PIPE,
                              text=True, env=_env(scene), timeout=300)
    assert (proc.returncode, proc.stderr.splitlines()[-1]) == (
        2, "dtviewer: error: the standard output: no space left on the device; free some space or "
           "write to another disk"), proc.stderr
    assert (scene / "out" / "manifest.json").exists()     # the files themselves are written


def test_a_reader_gone_before_the_last_line_is_141(scene):
    read, write = os.pipe()
    os.close(read)                      # the reader is gone before anything is written
    try:
        proc = subprocess.run(_command(scene, scene / "out"), stdout=write, stderr=subprocess.PIPE,
                              text=True, env=_env(scene), timeout=300)
    finally:
        os.close(write)
    assert proc.returncode == 141, proc.stderr
    assert "error" not in proc.stderr, proc.stderr
