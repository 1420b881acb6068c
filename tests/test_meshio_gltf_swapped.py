"""A glTF whose buffer file (or the .gltf itself) is made a pipe or a device after any check by
name and before it is read is refused, without waiting: each file is opened once without blocking,
checked by the descriptor opened and read from it (a pipe would block the open, or the read,
forever; /dev/zero would fill the memory).  Each load runs in a child process with a deadline, so
a reader that blocks fails the test instead of hanging it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, load_mesh

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float32)
F = np.array([[0, 1, 2], [1, 3, 2]], np.uint32)

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(),
                                reason="needs named pipes and /dev/zero")

#: the child: loads the .gltf with the file made a pipe or /dev/zero right after the reader's
#: check of it (the buffer: after _gltf_buffer_file; the .gltf: after load_mesh's own checks),
#: its memory capped so that a read of /dev/zero ends in a MemoryError rather than the machine's
CHILD = textwrap.dedent("""
    import os, resource, sys
    from dtviewer.core import meshio

    gltf, which, into = sys.argv[1], sys.argv[2], sys.argv[3]

    def swap(file):
        tmp = f"{file}.swap"
        if into == "pipe":
            os.mkfifo(tmp)
        else:
            os.symlink("/dev/zero", tmp)
        os.replace(tmp, file)

    if which == "buffer":
        checked = meshio._gltf_buffer_file
        def patched(path, index, buffer):
            out = checked(path, index, buffer)
            if out is not None:
                swap(out[0])
            return out
        meshio._gltf_buffer_file = patched
    else:                       # right after load_mesh's check of the path
        import pathlib
        checked = pathlib.Path.is_file
        def is_file(self):
            out = checked(self)
            if out and str(self) == gltf:
                swap(self)
            return out
        pathlib.Path.is_file = is_file
    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    resource.setrlimit(resource.RLIMIT_AS, (size + (1 << 30), resource.RLIM_INFINITY))
    try:
        meshio.load_mesh(gltf)
    except meshio.MeshError as exc:
        print("refused:", exc)
    else:
        print("read")
""")


def write_gltf(folder: Path, uri: str = "m.bin") -> Path:
    """A .gltf of one mesh whose buffer is the file ``uri`` (written), and its path."""
    import json

    blob = F.tobytes() + V.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4}]}],
           "buffers": [{"uri": uri, "byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": F.nbytes},
                           {"buffer": 0, "byteOffset": F.nbytes, "byteLength": V.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5125, "count": F.size, "type": "SCALAR"},
                         {"bufferView": 1, "componentType": 5126, "count": len(V), "type": "VEC3",
                          "min": V.min(0).tolist(), "max": V.max(0).tolist()}]}
    (folder / uri).write_bytes(blob)
    (folder / "m.gltf").write_text(json.dumps(doc))
    return folder / "m.gltf"


def load_swapped(gltf: Path, which: str, into: str) -> str:
    """What the child printed; fails the test when it did not end within the deadline."""
    try:
        done = subprocess.run([sys.executable, "-c", CHILD, str(gltf), which, into], capture_output=True,
                              text=True, timeout=120, cwd=gltf.parent)
    except subprocess.TimeoutExpired:
        pytest.fail(f"loading {gltf} with its {which} made a {into} did not end: the reader blocked")
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_the_unswapped_gltf_reads_as_written(tmp_path):
    m = load_mesh(write_gltf(tmp_path))
    assert np.array_equal(m.vertices, V.astype(np.float64)) and m.faces.tolist() == F.tolist()


@pytest.mark.parametrize("into", ["pipe", "zero"])
@pytest.mark.parametrize("extensions", [(), ("EXT_unknown",)], ids=["read-here", "left-to-trimesh"])
def test_a_buffer_file_made_a_pipe_or_a_device_after_its_check_is_refused_without_blocking(
        tmp_path, into, extensions):
    gltf = write_gltf(tmp_path)
    if extensions:                                  # a document this reader leaves to trimesh
        import json

        doc = json.loads(gltf.read_text())
        doc["extensionsUsed"] = list(extensions)      # optional, on the primitive
        doc["meshes"][0]["primitives"][0]["extensions"] = {e: {} for e in extensions}
        gltf.write_text(json.dumps(doc))
    said = load_swapped(gltf, "buffer", into)
    assert said == (f"refused: {gltf}: its buffer 0 ('m.bin') is not a regular file (a device or a pipe?); "
                    "give the .bin file the exporter wrote, or export a .glb.")


@pytest.mark.parametrize("into", ["pipe", "zero"])
def test_a_gltf_made_a_pipe_or_a_device_after_its_check_is_refused_without_blocking(tmp_path, into):
    gltf = write_gltf(tmp_path)
    said = load_swapped(gltf, "file", into)
    assert said == f"refused: {gltf}: is not a regular file (a device or a pipe?); give a mesh file."


def test_the_buffer_read_is_the_file_opened_and_checked(tmp_path, monkeypatch):
    # one open per buffer file: the file checked is the one read (a second open by name could meet
    # another file)
    gltf = write_gltf(tmp_path)
    opened = []
    real = os.open
    monkeypatch.setattr(os, "open", lambda p, *a, **k: opened.append(os.fspath(p)) or real(p, *a, **k))
    m = load_mesh(gltf)
    assert sorted(opened) == sorted([str(gltf), str(tmp_path / "m.bin")])
    assert np.array_equal(m.vertices, V.astype(np.float64)) and m.faces.tolist() == F.tolist()
    with pytest.raises(MeshError, match="m.bin'\\) holds 20 bytes, fewer than the buffer's byteLength"):
        (tmp_path / "m.bin").write_bytes(F.tobytes()[:20])
        load_mesh(gltf)
