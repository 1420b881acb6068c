"""A .gltf's buffers in files of their own are checked before they are read: a path relative to
the .gltf (it may go up a folder), a regular file (a device such as /dev/zero would fill the
memory, a pipe would never end), at least the buffer's byteLength, of which exactly that much is
read.  Refusals name the .gltf, the buffer and the fix."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, load_mesh

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float32)
F = np.array([[0, 1, 2], [1, 3, 2]], np.uint32)


def write_gltf(path, uri, *, byte_length=None, extensions=()):
    """A .gltf of one mesh whose buffer (indices, then positions) is the file ``uri`` names."""
    blob = F.tobytes() + V.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4}]}],
           "buffers": [{"uri": uri, "byteLength": len(blob) if byte_length is None else byte_length}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": F.nbytes},
                           {"buffer": 0, "byteOffset": F.nbytes, "byteLength": V.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5125, "count": F.size, "type": "SCALAR"},
                         {"bufferView": 1, "componentType": 5126, "count": len(V), "type": "VEC3",
                          "min": V.min(0).tolist(), "max": V.max(0).tolist()}]}
    if extensions:          # an optional extension of the primitive: a document this reader leaves to trimesh
        doc["extensionsUsed"] = list(extensions)
        doc["meshes"][0]["primitives"][0]["extensions"] = {e: {} for e in extensions}
    path.write_text(json.dumps(doc))
    return blob


def test_a_buffer_next_to_or_above_the_gltf_is_read_as_written(tmp_path):
    (tmp_path / "scene").mkdir()
    for uri in ("mesh%20data.bin", "../shared.bin"):
        path = tmp_path / "scene" / "m.gltf"
        blob = write_gltf(path, uri)
        (path.parent / uri.replace("%20", " ")).write_bytes(blob + b"\0" * 8)   # padded past byteLength
        m = load_mesh(path)
        assert np.array_equal(m.vertices, V.astype(np.float64)) and m.faces.tolist() == F.tolist()


@pytest.mark.parametrize("uri", ["/dev/zero", "file:///dev/zero", "C:/mesh.bin", "http://example.com/m.bin"])
def test_a_buffer_uri_that_is_not_a_relative_path_is_refused(tmp_path, uri):
    write_gltf(tmp_path / "m.gltf", uri)
    with pytest.raises(MeshError, match=r"m\.gltf: its buffer 0 \(.*\) is not a path relative to the \.gltf; "
                                        r"keep the \.bin file next to the \.gltf"):
        load_mesh(tmp_path / "m.gltf")


@pytest.mark.parametrize("kind", ["device", "pipe", "folder"])
@pytest.mark.parametrize("extensions", [(), ("EXT_unknown",)], ids=["read-here", "left-to-trimesh"])
def test_a_buffer_that_is_not_a_regular_file_is_refused_without_reading_it(tmp_path, kind, extensions):
    write_gltf(tmp_path / "m.gltf", "m.bin", extensions=extensions)
    if kind == "device":
        os.symlink("/dev/zero", tmp_path / "m.bin")
    elif kind == "pipe":
        os.mkfifo(tmp_path / "m.bin")
    else:
        (tmp_path / "m.bin").mkdir()
    with pytest.raises(MeshError, match=r"m\.gltf: its buffer 0 \('m\.bin'\) is not a regular file"):
        load_mesh(tmp_path / "m.gltf")


def test_a_buffer_file_shorter_than_its_byte_length_is_refused(tmp_path):
    blob = write_gltf(tmp_path / "m.gltf", "m.bin")
    (tmp_path / "m.bin").write_bytes(blob[:-4])
    with pytest.raises(MeshError, match=rf"its buffer 0 \('m\.bin'\) holds {len(blob) - 4} bytes, fewer than "
                                        rf"the buffer's byteLength {len(blob)}; the \.bin file is truncated"):
        load_mesh(tmp_path / "m.gltf")
    write_gltf(tmp_path / "m.gltf", "m.bin", byte_length="many")
    with pytest.raises(MeshError, match=r"declares byteLength 'many', not a byte count"):
        load_mesh(tmp_path / "m.gltf")


@pytest.mark.parametrize("extensions", [(), ("EXT_unknown",)], ids=["read-here", "left-to-trimesh"])
def test_two_buffers_of_one_file_each_get_their_own_byte_length(tmp_path, extensions):
    """Buffer 0 is the file's indices only (its byteLength), buffer 1 the whole file, the positions
    after the indices: each buffer is as long as it declares, not as long as the first buffer read
    from that file (which refused the positions as past the end of their buffer)."""
    blob = write_gltf(tmp_path / "m.gltf", "m.bin", extensions=extensions)
    (tmp_path / "m.bin").write_bytes(blob)
    doc = json.loads((tmp_path / "m.gltf").read_text())
    doc["buffers"] = [{"uri": "m.bin", "byteLength": F.nbytes}, {"uri": "m.bin", "byteLength": len(blob)}]
    doc["bufferViews"][1]["buffer"] = 1
    (tmp_path / "m.gltf").write_text(json.dumps(doc))
    m = load_mesh(tmp_path / "m.gltf")
    assert np.array_equal(m.vertices, V.astype(np.float64)) and m.faces.tolist() == F.tolist()
