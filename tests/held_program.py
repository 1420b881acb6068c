"""The program run in a real subprocess that a ``sitecustomize`` module holds at a chosen moment
(the module touches a mark file there): its files, its environment, the wait for the mark and the
end of what is left of its process group."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import write_obj
from meshes import bend_twist, cylinder


def write_tube_scene(d: Path) -> np.ndarray:
    """``src.obj`` (a tube), ``tgt.obj`` (the tube stretched) and ``poses.npz`` (two bent poses) in
    ``d``; the tube's vertices."""
    V, F = cylinder(n_around=12, n_along=10, radius=0.3, length=2.0)
    write_obj(d / "src.obj", V, F)
    write_obj(d / "tgt.obj", V * [1.0, 1.3, 0.8], F)
    np.savez(d / "poses.npz", vertices=np.stack([bend_twist(V, 0.4, 0.2), bend_twist(V, 0.8, 0.1)]))
    return V


def write_tube_job(d: Path, characters: tuple[str, ...] = ("tall",)) -> None:
    """``d/job.toml``: the clip "bend" (the poses of :func:`write_tube_scene`) on each of
    ``characters`` (each the stretched tube)."""
    src, tgt, poses = d / "src.obj", d / "tgt.obj", d / "poses.npz"
    parts = ["version = 1", "[sources]", f'tube = "{src}"']
    for name in characters:
        parts += ["[[characters]]", f'name = "{name}"', f'target = "{tgt}"']
    parts += ["[[clips]]", 'name = "bend"', 'source = "tube"', f'poses = "{poses}"']
    (d / "job.toml").write_text("\n".join(parts) + "\n")


def write_site(d: Path, text: str) -> None:
    """``text`` as ``d/site/sitecustomize.py`` (loaded by a program run with :func:`site_env`)."""
    (d / "site").mkdir()
    (d / "site" / "sitecustomize.py").write_text(text)


def site_env(d: Path, **variables: str) -> dict[str, str]:
    """This environment with ``d/site`` first on PYTHONPATH, and ``variables``."""
    path = os.pathsep.join([str(d / "site"), *filter(None, [os.environ.get("PYTHONPATH")])])
    return {**os.environ, "PYTHONPATH": path, **variables}


def wait_for_mark(proc: subprocess.Popen, mark: Path, what: str) -> None:
    """Until ``mark`` exists; the test fails when the program ends first or 120 s pass."""
    t0 = time.monotonic()
    while not mark.exists():
        if proc.poll() is not None or time.monotonic() - t0 > 120:
            pytest.fail(f"{what} never started: {end(proc)}")
        time.sleep(0.02)


def end(proc: subprocess.Popen) -> tuple:
    """Kill what is left of the program's process group; its (remaining) output."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    return proc.communicate(timeout=60)
