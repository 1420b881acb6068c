"""After Ctrl-C / SIGTERM a headless command ends at once, once its clean-up has run and its line is
printed: not through the interpreter's finalization, which, with native threads still in flight (an
export's writer threads, BLAS and CHOLMOD pools in the work process of ``commands._calls``), crashed
about 1 run in 10 of ``dtviewer transfer --markers`` with a segmentation fault (exit 139).  A real
``python -m dtviewer transfer``; a ``sitecustomize`` module holds the export's first step (it
touches a file and sleeps) and registers an exit hook that records whether the finalization ran."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and /proc")

SITE = r"""
import os
from pathlib import Path

if os.environ.get("MARK"):
    import atexit, time

    mark = Path(os.environ["MARK"])
    atexit.register(lambda: mark.with_name(f"finalized-{os.getpid()}").touch())

    import dtviewer.commands.transfer as transfer

    def slow(*args, **kwargs):
        mark.touch()
        time.sleep(120)

    transfer.say_partial = slow
"""


@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "dtviewer: interrupted"),
                                             (signal.SIGTERM, 143, "dtviewer: terminated")],
                         ids=["ctrl-c", "sigterm"])
def test_an_interrupted_command_ends_without_the_interpreter_s_finalization(tmp_path, sig, code, line):
    V, F = cylinder(n_around=12, n_along=10, radius=0.3, length=2.0)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.3, 0.8], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.4, 0.2), bend_twist(V, 0.8, 0.1)]))
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "sitecustomize.py").write_text(SITE)
    (tmp_path / "out").mkdir()
    mark = tmp_path / "mark"
    path = os.pathsep.join([str(tmp_path / "site"), *filter(None, [os.environ.get("PYTHONPATH")])])
    proc = subprocess.Popen([sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "src.obj"),
                             "--target", str(tmp_path / "tgt.obj"), "--poses", str(tmp_path / "poses.npz"),
                             "-o", str(tmp_path / "out" / "poses"), "-q"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path / "state"), "PYTHONPATH": path,
                                 "MARK": str(mark)})
    try:
        t0 = time.monotonic()
        while not mark.exists():
            if proc.poll() is not None or time.monotonic() - t0 > 120:
                pytest.fail(f"the held step never started: {proc.communicate()}")
            time.sleep(0.02)
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("the signal did not end the command")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    assert (proc.returncode, err.splitlines()) == (code, [line])
    assert sorted(p.name for p in (tmp_path / "out").rglob("*")) == []        # the clean-up did run
    assert sorted(p.name for p in tmp_path.glob("finalized-*")) == []        # the finalization did not
