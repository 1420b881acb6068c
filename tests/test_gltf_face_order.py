"""A GLB of a target whose materials interleave (``usemtl a``, ``b``, ``a`` ...) has one primitive
per material, which reorders the faces; the mesh's ``extras.faceRuns`` give the target's order
back, and dtviewer's reader applies them (and joins the copies made at UV seams back into their
vertices), so the target read again from its GLB has its faces and vertices in its order: a saved
correspondence (triangle indices) and the markers (vertex indices) stay valid."""

from __future__ import annotations

import json
import struct
import warnings

import numpy as np
import pytest

from dtviewer.core.export import export_sequence, read_glb
from dtviewer.core.meshio import load_mesh, load_poses
from dtviewer.core.progress import run
from test_export_uv import glb_parts, write_scene

#: the material of each quad of the grid, in file order: runs that come back
PATTERN = ["a", "b", "a", "a", "c", "b", "a", "c"]


@pytest.fixture()
def target(tmp_path):
    write_scene(tmp_path)
    lines, q = [], 0
    for line in (tmp_path / "tgt.obj").read_text().splitlines():
        if line.startswith("usemtl"):
            continue
        if line.startswith("f "):
            lines.append(f"usemtl {PATTERN[q % len(PATTERN)]}")
            q += 1
        lines.append(line)
    (tmp_path / "mixed.obj").write_text("\n".join(lines) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tmp_path, load_mesh(tmp_path / "mixed.obj")


def _export(root, tgt, out="out"):
    V = np.stack([tgt.vertices, tgt.vertices * 1.5 + 0.25])
    run(export_sequence(root / out, V, tgt.faces, ["a", "b"], "glb", surface=tgt.surface, force=True))
    return root / out / "sequence.glb"


def test_the_glb_says_the_targets_face_order(target):
    root, tgt = target
    path = _export(root, tgt)
    doc, acc = glb_parts(path)
    mesh = doc["meshes"][0]
    runs = mesh["extras"]["faceRuns"]
    # the runs, walked in order through each primitive's triangles, give the target's faces
    n = tgt.n_vertices
    source = np.concatenate([np.arange(n), mesh["extras"]["seamCopiesOf"]])
    prim_faces = [acc(p["indices"]).reshape(-1, 3).astype(np.int64) for p in mesh["primitives"]]
    at = [0] * len(prim_faces)
    walked = []
    for k, c in runs:
        walked.append(prim_faces[k][at[k]:at[k] + c])
        at[k] += c
    np.testing.assert_array_equal(source[np.concatenate(walked)], tgt.faces)
    material = np.asarray(tgt.surface.face_materials)
    assert [k for k, _ in runs] == material[np.r_[True, material[1:] != material[:-1]]].tolist()
    np.testing.assert_array_equal(read_glb(path).faces, np.concatenate(walked))


def test_the_target_read_from_its_glb_is_the_target(target):
    root, tgt = target
    path = _export(root, tgt)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        back = load_mesh(path)
    assert not any("lie exactly on" in str(w.message) for w in caught)   # no cut left at the seams
    np.testing.assert_array_equal(back.faces, tgt.faces)
    np.testing.assert_array_equal(back.vertices, tgt.vertices.astype(np.float32).astype(np.float64))
    assert back.surface.materials == tgt.surface.materials
    np.testing.assert_array_equal(back.surface.face_materials, tgt.surface.face_materials)
    U, W = back.surface.corner_uv(), tgt.surface.corner_uv()        # TEXCOORD_0 is (u, 1 - v), float32
    np.testing.assert_array_equal(np.stack([U[..., 0], 1.0 - U[..., 1]], axis=-1).astype(np.float32),
                                  np.stack([W[..., 0], 1.0 - W[..., 1]], axis=-1).astype(np.float32))
    # as a pose of the target: its vertices, in the target's order
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        poses = load_poses([path], tgt)
    np.testing.assert_array_equal(poses.vertices[0], tgt.vertices.astype(np.float32).astype(np.float64))
    # and exported again from what was read: the same GLB
    again = _export(root, back, "again")
    first, _ = glb_parts(path)
    second, _ = glb_parts(again)
    assert second["meshes"][0]["extras"] == first["meshes"][0]["extras"]
    assert [p["indices"] for p in second["meshes"][0]["primitives"]] == [p["indices"] for p in first["meshes"][0]["primitives"]]


def _rewrite(path, change):
    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    change(doc)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + n:]
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + len(rest))
                     + struct.pack("<I4s", len(text), b"JSON") + text + rest)


def test_extras_that_do_not_fit_are_not_applied(target):
    """Runs whose counts are not the primitives' (a file edited since), or copies that are not at
    their vertex's position: the file is read as it holds it, primitive after primitive."""
    root, tgt = target
    path = _export(root, tgt)
    doc, acc = glb_parts(path)
    prims = doc["meshes"][0]["primitives"]
    as_held = np.concatenate([acc(p["indices"]).reshape(-1, 3).astype(np.int64) for p in prims])

    def bad_runs(d):
        d["meshes"][0]["extras"]["faceRuns"][0][1] += 1

    def bad_copies(d):
        copies = d["meshes"][0]["extras"]["seamCopiesOf"]
        copies[0] = (copies[0] + 1) % d["meshes"][0]["extras"]["targetVertices"]

    _rewrite(path, bad_runs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(path)
    source = np.concatenate([np.arange(tgt.n_vertices), doc["meshes"][0]["extras"]["seamCopiesOf"]])
    assert back.n_vertices == tgt.n_vertices          # the copies still fit: joined
    np.testing.assert_array_equal(back.faces, source[as_held])
    path = _export(root, tgt, "out2")
    _rewrite(path, bad_copies)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(path)
    assert back.n_vertices == len(source)             # not joined
    walked = read_glb(path).faces
    np.testing.assert_array_equal(back.faces, walked)
    np.testing.assert_array_equal(source[walked], tgt.faces)


@pytest.mark.parametrize("runs", [
    "negative", "fraction", "short pair", "a mapping", "a string", "zero count", "unknown primitive"])
def test_runs_that_are_not_whole_pairs_fitting_the_primitives_are_not_applied(target, runs):
    """Both readers (load_mesh's and read_glb) take the faces as the file holds them, primitive
    after primitive, when the runs are not pairs of whole numbers (counts of at least 1) summing to
    each primitive's triangles: never an error, never a face twice or left out."""
    root, tgt = target
    path = _export(root, tgt)
    doc, acc = glb_parts(path)
    good = doc["meshes"][0]["extras"]["faceRuns"]
    (k0, c0), rest = good[0], good[1:]
    bad = {"negative": [[k0, c0 + 1], [k0, -1]] + rest, "fraction": [[k0, c0 - 0.5], [k0, 0.5]] + rest,
           "short pair": [[k0]] + rest, "a mapping": {"0": 1}, "a string": "0,2",
           "zero count": [[k0, 0]] + good, "unknown primitive": [[9, 1]] + good}[runs]

    def change(d):
        d["meshes"][0]["extras"]["faceRuns"] = bad

    _rewrite(path, change)
    source = np.concatenate([np.arange(tgt.n_vertices), doc["meshes"][0]["extras"]["seamCopiesOf"]])
    as_held = np.concatenate([acc(p["indices"]).reshape(-1, 3).astype(np.int64)
                              for p in doc["meshes"][0]["primitives"]])
    np.testing.assert_array_equal(read_glb(path).faces, as_held)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(path)
    np.testing.assert_array_equal(back.faces, source[as_held])


def _reorder_triangles(path, prim: int) -> None:
    """What an optimizing tool does (a vertex-cache reorder), keeping the mesh's extras: the
    triangles of primitive ``prim`` in reverse order, in place in the BIN chunk."""
    data = bytearray(path.read_bytes())
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    acc = doc["accessors"][doc["meshes"][0]["primitives"][prim]["indices"]]
    view = doc["bufferViews"][acc["bufferView"]]
    dt = {5125: "<u4", 5123: "<u2", 5121: "u1"}[acc["componentType"]]
    start = 20 + n + 8 + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    size = acc["count"] * np.dtype(dt).itemsize
    T = np.frombuffer(bytes(data[start:start + size]), dt).reshape(-1, 3)
    assert len(T) > 1
    data[start:start + size] = np.ascontiguousarray(T[::-1]).tobytes()
    path.write_bytes(bytes(data))


def test_runs_kept_by_a_tool_that_reordered_the_triangles_are_not_applied(target):
    """The runs' counts still fit, but the triangles are not those they were written for (the
    faceRunsOf digest): both readers take the file as it holds it, primitive after primitive."""
    root, tgt = target
    path = _export(root, tgt)
    _reorder_triangles(path, 0)
    doc, acc = glb_parts(path)
    mesh = doc["meshes"][0]
    as_held = np.concatenate([acc(p["indices"]).reshape(-1, 3).astype(np.int64) for p in mesh["primitives"]])
    walked = read_glb(path).faces
    np.testing.assert_array_equal(walked, as_held)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = load_mesh(path)
    source = np.concatenate([np.arange(tgt.n_vertices), mesh["extras"]["seamCopiesOf"]])
    np.testing.assert_array_equal(back.faces, source[as_held])
