"""A batch pair whose mesh is a ``.gltf`` with its buffer in a ``.bin`` beside it is redone when only
the ``.bin`` changes: the pair's key held the ``.gltf``'s bytes alone, so a target re-exported with
the same JSON (same accessors and bounds, other vertices) was skipped and kept the old mesh's
results."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dtviewer.cli import main
from dtviewer.core.batch import file_sha256
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder


def write_gltf(path: Path, V, F) -> None:
    V = np.asarray(V, np.float32)
    T = np.asarray(F, np.uint32)
    blob = V.tobytes() + T.tobytes()
    path.with_suffix(".bin").write_bytes(blob)
    path.write_text(json.dumps({
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"uri": path.with_suffix(".bin").name, "byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": V.nbytes},
                        {"buffer": 0, "byteOffset": V.nbytes, "byteLength": T.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(V), "type": "VEC3",
                       "min": V.min(0).tolist(), "max": V.max(0).tolist()},
                      {"bufferView": 1, "componentType": 5125, "count": T.size, "type": "SCALAR"}]}))


def library(root: Path):
    V, F = cylinder(10, 6)
    write_obj(root / "tube.obj", V, F)
    write_gltf(root / "char.gltf", V * np.array([1.2, 1.0, 1.2]), F)
    (root / "poses").mkdir()
    for k in (1, 2):
        write_obj(root / "poses" / f"bend-{k}.obj", bend_twist(V, 0.3 * k, 0.2), F)
    job = root / "job.toml"
    job.write_text('version = 1\n[options]\nformat = "npz"\n[sources]\ntube = "tube.obj"\n'
                   '[[characters]]\nname = "char"\ntarget = "char.gltf"\n'
                   '[[clips]]\nname = "bend"\nsource = "tube"\nposes = "poses"\n')
    return job, V, F


def _status(out: Path) -> list[str]:
    return [r["status"] for r in json.loads((out / "batch-report.json").read_text())["pairs"]]


def test_a_changed_gltf_buffer_redoes_the_pair(tmp_path):
    job, V, F = library(tmp_path)
    out = tmp_path / "out"
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    before = (out / "char" / "bend" / "sequence.npz").read_bytes()
    gltf_bytes = (tmp_path / "char.gltf").read_bytes()
    W = V * np.array([1.2, 1.0, 1.2])
    W[len(W) // 2] *= np.array([0.9, 1.0, 0.9])            # inside the bounds: the .gltf stays the same
    blob = np.asarray(W, np.float32).tobytes() + np.asarray(F, np.uint32).tobytes()
    (tmp_path / "char.bin").write_bytes(blob)
    assert (tmp_path / "char.gltf").read_bytes() == gltf_bytes
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    assert _status(out) == ["done"]
    fresh = tmp_path / "fresh"
    assert main(["batch", str(job), "-o", str(fresh), "-q", "--workers", "1"]) == 0
    after = (out / "char" / "bend" / "sequence.npz").read_bytes()
    assert after == (fresh / "char" / "bend" / "sequence.npz").read_bytes() and after != before
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    assert _status(out) == ["skipped"]                       # unchanged again: skipped as before


def test_file_sha256_of_a_gltf_covers_its_buffers_and_nothing_else_changes(tmp_path):
    V, F = cylinder(6, 3)
    write_gltf(tmp_path / "m.gltf", V, F)
    h = file_sha256(tmp_path / "m.gltf")
    data = bytearray((tmp_path / "m.bin").read_bytes())
    data[0] ^= 1
    (tmp_path / "m.bin").write_bytes(bytes(data))
    assert file_sha256(tmp_path / "m.gltf") != h
    obj = tmp_path / "m.obj"
    write_obj(obj, V, F)
    import hashlib
    assert file_sha256(obj) == hashlib.sha256(obj.read_bytes()).hexdigest()     # other files: their bytes
