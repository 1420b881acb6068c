"""Ctrl-C on ``dtviewer batch`` (SIGINT to the whole process group, as a terminal sends it) prints one
line and exits 130 (the installed ``dtviewer`` program), whenever it comes: while multiprocessing's fork server imports its preload (it
printed a KeyboardInterrupt traceback), and while a worker runs a pair (the worker, which imports
the program's main module, printed its own "dtviewer: interrupted", and "dtviewer: terminated"
when the batch ended it).  A real ``python -m dtviewer batch``; a ``sitecustomize`` module makes
the moment certain: it touches a file and sleeps, in the fork server before its preload or in the
worker's pair."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups, /proc")

SITE = r"""
import os
from pathlib import Path

where = os.environ.get("SLOW")
if where:
    import time

    mark = Path(os.environ["MARK"])
    with open("/proc/self/cmdline", "rb") as fh:
        forkserver = b"multiprocessing.forkserver" in fh.read()
    if where == "forkserver" and forkserver:          # before the fork server's preload
        mark.touch()
        time.sleep(4)
    elif where == "pair" and forkserver:              # the workers it forks run a slow pair
        import dtviewer.core.batch as batch

        def slow(*args, **kwargs):
            mark.touch()
            time.sleep(120)

        batch._transfer_pair = slow
"""


@pytest.fixture
def scene(tmp_path):
    V, F = cylinder(n_around=12, n_along=10, radius=0.3, length=2.0)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.3, 0.8], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.4, 0.2), bend_twist(V, 0.8, 0.1)]))
    (tmp_path / "job.toml").write_text(f"""version = 1
[sources]
tube = "{tmp_path / 'src.obj'}"
[[characters]]
name = "tall"
target = "{tmp_path / 'tgt.obj'}"
[[clips]]
name = "bend"
source = "tube"
poses = "{tmp_path / 'poses.npz'}"
""")
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "sitecustomize.py").write_text(SITE)
    return tmp_path


@pytest.mark.parametrize("where", ["forkserver", "pair"])
def test_ctrl_c_on_the_batch_s_process_group_is_one_line(scene, where):
    mark, out = scene / "mark", scene / "out"
    path = os.pathsep.join([str(scene / "site"), *filter(None, [os.environ.get("PYTHONPATH")])])
    # the installed program: a worker imports its main module (a file, not `-m dtviewer`'s)
    program = Path(sys.executable).parent / "dtviewer"
    if not program.exists():
        pytest.skip("the dtviewer program is not installed beside this Python")
    proc = subprocess.Popen([str(program), "batch", str(scene / "job.toml"), "-o", str(out),
                             "--workers", "1", "-q"], cwd=scene, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            env={**os.environ, "DTVIEWER_STATE_DIR": str(scene / "state"), "PYTHONPATH": path,
                                 "SLOW": where, "MARK": str(mark)})
    try:
        t0 = time.monotonic()
        while not mark.exists():
            if proc.poll() is not None or time.monotonic() - t0 > 120:
                pytest.fail(f"the slow step never started: {proc.communicate()}")
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("Ctrl-C did not end the batch")
        assert (proc.returncode, err.splitlines()) == (130, [
            f"dtviewer: interrupted; finished pairs are kept, rerun to resume ({out / 'batch-report.json'})"])
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
