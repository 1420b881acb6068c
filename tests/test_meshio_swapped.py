"""A mesh file (or a pose file) made a pipe or a device right after the reader checked its path is
refused, without waiting: the file is opened once without blocking, checked by the descriptor opened
and read from it (a pipe would block the read forever, /dev/zero would fill the memory).  Each load
runs in a child process with a deadline, so a reader that blocks fails the test instead of hanging
it.  (The glTF's buffers: tests/test_meshio_gltf_swapped.py.)"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh, write_mesh

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(),
                                reason="needs named pipes and /dev/zero")

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float64)
F = np.array([[0, 1, 2], [1, 3, 2]])

#: the child: loads MESH (as a pose of REFERENCE when given) with MESH made a pipe or /dev/zero
#: right after the first check of its path (Path.is_file), its memory capped so that a read of
#: /dev/zero ends in a MemoryError rather than the machine's
CHILD = textwrap.dedent("""
    import os, pathlib, resource, sys
    from dtviewer.core import meshio

    mesh, into, reference = sys.argv[1], sys.argv[2], sys.argv[3:]
    swapped = []

    def swap(file):
        tmp = f"{file}.swap"
        if into == "pipe":
            os.mkfifo(tmp)
        else:
            os.symlink("/dev/zero", tmp)
        os.replace(tmp, file)
        swapped.append(file)

    checked = pathlib.Path.is_file
    def is_file(self):
        out = checked(self)
        if out and str(self) == mesh and not swapped:
            swap(self)
        return out
    pathlib.Path.is_file = is_file
    ref = meshio.load_mesh(reference[0]) if reference else None
    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    resource.setrlimit(resource.RLIMIT_AS, (size + (1 << 30), resource.RLIM_INFINITY))
    try:
        meshio.load_poses([mesh], ref) if ref is not None else meshio.load_mesh(mesh)
    except meshio.MeshError as exc:
        print("refused:", exc)
    else:
        print("read")
    assert swapped, "the path was never checked"
""")


def write(folder: Path, suffix: str) -> Path:
    path = folder / f"m{suffix}"
    if suffix == ".off":
        path.write_text(f"OFF\n{len(V)} {len(F)} 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in V)
                        + "".join(f"3 {a} {b} {c}\n" for a, b, c in F))
    elif suffix == ".stl":
        import trimesh

        path.write_bytes(trimesh.exchange.stl.export_stl(trimesh.Trimesh(V, F, process=False)))
    else:
        write_mesh(path, V, F)
    return path


def load_swapped(mesh: Path, into: str, reference: Path | None = None) -> str:
    """What the child printed; fails the test when it did not end within the deadline."""
    try:
        done = subprocess.run([sys.executable, "-W", "ignore", "-c", CHILD, str(mesh), into,
                               *([str(reference)] if reference else [])],
                              capture_output=True, text=True, timeout=120, cwd=mesh.parent)
    except subprocess.TimeoutExpired:
        pytest.fail(f"loading {mesh} made a {into} did not end: the reader blocked")
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off", ".stl"])
def test_the_unswapped_files_read_as_written(tmp_path, suffix):
    m = load_mesh(write(tmp_path, suffix))
    np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-7)
    assert m.faces.tolist() == F.tolist()


@pytest.mark.parametrize("into", ["pipe", "zero"])
@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off", ".stl"])
def test_a_mesh_made_a_pipe_or_a_device_after_its_check_is_refused_without_blocking(tmp_path, suffix, into):
    mesh = write(tmp_path, suffix)
    assert load_swapped(mesh, into) == f"refused: {mesh}: is not a regular file (a device or a pipe?); give a mesh file."


@pytest.mark.parametrize("into", ["pipe", "zero"])
def test_an_obj_pose_made_a_pipe_or_a_device_after_its_check_is_refused_without_blocking(tmp_path, into):
    (tmp_path / "ref").mkdir()
    reference = write(tmp_path / "ref", ".obj")
    pose = write(tmp_path, ".obj")
    assert load_swapped(pose, into, reference) == \
        f"refused: {pose}: is not a regular file (a device or a pipe?); give a mesh file."
