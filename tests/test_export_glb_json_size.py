"""The GLB's size check before the solve counts the JSON: every primitive lists every frame's
morph target and every mesh a weight and a name per frame, so a target of many OBJ objects over
many frames holds megabytes of JSON (about 20 MB at 100 primitives x 10,000 frames).  Before, the
check counted the binary chunk only: a GLB over the limit by its JSON passed it, the transfer was
solved, and the write refused it after.  Here the limit is lowered (monkeypatched) between the
binary chunk and the whole file; the count is a lower bound, never more than the file written."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest

from dtviewer.core import export
from dtviewer.core.errors import DtviewerError
from dtviewer.core.export import check_glb_size, export_sequence, glb_bytes, write_glb_blendshapes
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from test_export_objects_linear import interleaved_text
from test_gltf_objects import seamed_text
from test_obj_objects import write_target


def cards_text(objects: int, size: int = 9) -> bytes:
    """A grid of quads, an ``o`` line every few quads (``objects`` objects), a vertex no face uses."""
    lines = [f"v {x} {y} 0" for y in range(size) for x in range(size)] + ["v 9 9 9"]
    quads = [(y * size + x + 1, y * size + x + 2, (y + 1) * size + x + 2, (y + 1) * size + x + 1)
             for y in range(size - 1) for x in range(size - 1)]
    per = -(-len(quads) // objects)
    for k, q in enumerate(quads):
        if k % per == 0:
            lines.append(f"o card{k // per}")
        lines.append("f " + " ".join(map(str, q)))
    return ("\n".join(lines) + "\n").encode()


def target(tmp_path, text: bytes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mesh(write_target(tmp_path, text), validate=False)


def frames(mesh, count: int, seed: int = 0, still: bool = False):
    rng = np.random.default_rng(seed)
    X = mesh.vertices[None] + rng.normal(0, 0.1, (count,) + mesh.vertices.shape)
    if still:
        X[1] = mesh.vertices            # a frame that moves nothing (a sparse accessor without data)
    return X


def json_length(path) -> int:
    return struct.unpack("<I", path.read_bytes()[12:16])[0]


CASES = [("cards", lambda: cards_text(32), 40, False, ["p1"]), ("cards", lambda: cards_text(64), 7, True, ["é"]),
         ("seamed", seamed_text, 12, True, ["frame"]), ("seamed", seamed_text, 5, False, ["x" * 40]),
         ("interleaved", lambda: interleaved_text(1), 9, True, ["\u65e5\u672c"]),
         ("plain", lambda: cards_text(1), 30, False, ["p"])]


@pytest.mark.parametrize("label, text, count, normals, stem", CASES)
def test_the_json_counted_is_at_most_the_file_s(tmp_path, label, text, count, normals, stem):
    from dtviewer.core.export import glb_json_bytes

    mesh = target(tmp_path, text())
    names = [f"{stem[0]}{i}" for i in range(count)]
    X = frames(mesh, count, still=True)
    run(export_sequence(tmp_path / "out", X, mesh.faces, names, "glb", surface=mesh.surface,
                        reference=mesh.vertices, normals=normals))
    path = tmp_path / "out" / "sequence.glb"
    s = mesh.surface
    n = export.glb_vertex_count(mesh.n_vertices, s)
    counted = glb_json_bytes(n, count, names, names, normals, s.uv is not None, export.glb_colour_width(s), s)
    written = path.stat().st_size
    binary = written - json_length(path) - 28
    assert 28 < counted <= written - binary
    if label == "cards" and count >= 40:    # the primitives' lists of every frame: most of the JSON
        assert counted >= 0.6 * (written - binary)


def test_a_glb_over_the_limit_by_its_json_is_refused_before_the_solve(tmp_path, monkeypatch):
    """100 objects over 60 frames: the JSON is near the binary chunk's size.  With the limit
    between the binary chunk's size and the file's, the check (run before the solve) refuses it,
    naming the JSON; before, it passed and only the write refused it."""
    mesh = target(tmp_path, cards_text(100, size=12))
    s = mesh.surface
    count = 60
    names = [f"p{i}" for i in range(count)]
    run(export_sequence(tmp_path / "ok", frames(mesh, count), mesh.faces, names, "glb", surface=s,
                        reference=mesh.vertices))
    path = tmp_path / "ok" / "sequence.glb"
    size, json_size = path.stat().st_size, json_length(path)
    binary = glb_bytes(mesh.n_vertices, mesh.n_faces, count, count, count, False)
    assert binary == size - json_size - 28 and json_size > binary / 2
    # the check passes at the file's size, and refuses it one byte below
    monkeypatch.setattr(export, "GLB_MAX_BYTES", size)
    check_glb_size(str(tmp_path / "out" / "sequence.glb"), mesh.n_vertices, mesh.n_faces, count, False, s)
    monkeypatch.setattr(export, "GLB_MAX_BYTES", binary + json_size // 2)
    with pytest.raises(DtviewerError) as err:
        check_glb_size(str(tmp_path / "out" / "sequence.glb"), mesh.n_vertices, mesh.n_faces, count, False, s)
    assert "MiB of JSON" in str(err.value) and "each object's primitives list every frame" in str(err.value)
    assert "nothing was written" in str(err.value)
    # (the write refuses it too: after the solve, which the check spares)
    with pytest.raises(DtviewerError, match="the GLB would take"):
        run(export_sequence(tmp_path / "out", frames(mesh, count), mesh.faces, names, "glb", surface=s,
                            reference=mesh.vertices))
    assert not (tmp_path / "out" / "sequence.glb").exists()


def test_the_rig_glb_counts_its_json_before_its_morph_targets(tmp_path, monkeypatch):
    from dtviewer.core.export import glb_json_bytes

    mesh = target(tmp_path, cards_text(100, size=12))
    rng = np.random.default_rng(2)
    K, count = 40, 3
    B = rng.normal(0, 0.1, (K,) + mesh.vertices.shape)
    W = rng.random((count, K))
    targets = [f"shape{k}" for k in range(K)]
    counted = glb_json_bytes(mesh.n_vertices, K, ["f1", "f2", "f3"], targets, False, False, 0, mesh.surface)
    monkeypatch.setattr(export, "GLB_MAX_BYTES", counted - 1)
    with pytest.raises(DtviewerError, match="before any morph target's data"):
        write_glb_blendshapes(tmp_path / "rig.glb", mesh.vertices, mesh.faces, B, W, ["f1", "f2", "f3"], targets,
                              surface=mesh.surface)
    assert not (tmp_path / "rig.glb").exists()
