"""A target's OBJ objects are grouped once, not found by a scan of every face per object: the GLB's
object nodes (:func:`dtviewer.core.export.glb_object_groups`), its primitives per material and the
USD's Mesh prims per object (:func:`dtviewer.core.usd.usd_objects`) with their material subsets
cost the faces' count, not objects x faces (thousands of hair cards took minutes;
benchmarks/bench_export_objects.py --objects 1000,5000 measures it).  The files are the same bytes
as the per-object scans wrote: those scans are kept here, as they were, and the exports made with
them compared byte for byte with today's, on targets whose objects and materials interleave."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.core import export as export_module
from dtviewer.core.export import export_sequence, node_name, text_name
from dtviewer.core.surface import label_runs
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from test_gltf_objects import seamed_text
from test_obj_objects import write_target


# -- the per-object scans as they were (the reference the grouping must equal) --

def old_glb_material_groups(surface):
    if surface is None or surface.face_materials is None or not surface.glb_materials():
        return None
    M = np.asarray(surface.face_materials, np.int64)
    used = np.unique(M)
    looks = surface.material_looks()
    return [(None if k < 0 else text_name(surface.materials[k]), np.flatnonzero(M == k),
             None if k < 0 else looks[k]) for k in used.tolist()]


def old_glb_object_groups(surface, node):
    groups = old_glb_material_groups(surface)
    if surface is None or not surface.several_objects():
        return groups, None
    O = np.asarray(surface.face_objects, np.int64)
    M = None if groups is None else np.asarray(surface.face_materials, np.int64)
    looks = None if groups is None else surface.material_looks()
    first = np.unique(O, return_index=True)
    pieces, objects = [], []
    for k in first[0][np.argsort(first[1], kind="stable")].tolist():
        faces = np.flatnonzero(O == k)
        name = node if k < 0 else node_name(surface.objects[k], f"object {k + 1}")
        at = len(pieces)
        if M is None:
            pieces.append((None, faces, None))
        else:
            used = np.unique(M[faces], return_index=True)
            for j in used[0][np.argsort(used[1], kind="stable")].tolist():
                pieces.append((None if j < 0 else text_name(surface.materials[j]), faces[M[faces] == j],
                               None if j < 0 else looks[j]))
        objects.append((name, list(range(at, len(pieces)))))
    return pieces, objects


def old_usd_objects(surface, F, n, name):
    from dtviewer.core.names import unique_identifiers

    if surface is None or not surface.several_objects():
        return [("Mesh", None, None, None)]
    O = np.asarray(surface.face_objects, np.int64)
    first = np.unique(O, return_index=True)
    parts = []
    for k in first[0][np.argsort(first[1], kind="stable")].tolist():
        faces = np.flatnonzero(O == k)
        parts.append((name if k < 0 else surface.objects[k], faces, np.unique(F[faces])))
    stray = np.setdiff1d(np.arange(n), np.unique(F))
    if len(stray):
        label, faces, verts = parts[0]
        parts[0] = (label, faces, np.union1d(verts, stray))
    tokens = unique_identifiers(["Materials", "Skel"] + [label for label, _, _ in parts], "object")[2:]
    return [(token, label, verts, faces) for token, (label, faces, verts) in zip(tokens, parts)]


def old_bind_materials(mesh, surface, materials, faces=None, M=None):
    from pxr import UsdGeom, UsdShade, Vt

    M = np.asarray(surface.face_materials, np.int64)
    if faces is not None:
        M = M[faces]
    binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    for k, (token, material) in materials.items():
        if (M == k).any():
            subset = binding.CreateMaterialBindSubset(token, Vt.IntArray.FromNumpy(
                np.flatnonzero(M == k).astype(np.int32)), UsdGeom.Tokens.face)
            UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(material)
    binding.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.nonOverlapping)


def interleaved_text(seed: int) -> bytes:
    """A grid of quads whose objects come back again and again (``o obj3`` ... ``o obj1`` ... ``o
    obj3``: one object's faces are not one run) with materials changing inside and across objects,
    per-corner texture coordinates (seams) and a vertex no face uses."""
    rng = np.random.default_rng(seed)
    s = 12
    lines = ["mtllib cubes.mtl"] + [f"v {x} {y} {rng.normal():.6f}" for y in range(s) for x in range(s)]
    lines += ["v 9 9 9"] + [f"vt {rng.random():.5f} {rng.random():.5f}" for _ in range(40)]
    for y in range(s - 1):
        for x in range(s - 1):
            if rng.random() < 0.3:
                lines.append(f"o obj{rng.integers(0, 9)}")
            if rng.random() < 0.2:
                lines.append(f"usemtl {'Red' if rng.random() < 0.5 else 'Material'}")
            a = y * s + x + 1
            t = rng.integers(1, 41, 4)
            lines.append(f"f {a}/{t[0]} {a + 1}/{t[1]} {a + s + 1}/{t[2]} {a + s}/{t[3]}")
    return ("\n".join(lines) + "\n").encode()


TARGETS = {"seamed cubes": seamed_text, "interleaved 1": lambda: interleaved_text(1),
           "interleaved 2": lambda: interleaved_text(2)}


def written(tmp_path, monkeypatch, text: bytes, fmt: str, normals: bool, old: bool) -> bytes:
    folder = tmp_path / ("old" if old else "new")
    folder.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(write_target(folder, text), validate=False)
    assert mesh.surface.several_objects()
    if old:
        from dtviewer.core import usd

        monkeypatch.setattr(export_module, "glb_object_groups", old_glb_object_groups)
        monkeypatch.setattr(export_module, "glb_material_groups", old_glb_material_groups)
        monkeypatch.setattr(usd, "usd_objects", old_usd_objects)
        monkeypatch.setattr(usd, "_bind_materials", old_bind_materials)
    X = mesh.vertices[None] + np.random.default_rng(3).normal(0, 0.1, (3,) + mesh.vertices.shape)
    out = folder / "out"
    run(export_sequence(out, X, mesh.faces, ["p1", "p2", "p3"], fmt, surface=mesh.surface,
                        reference=mesh.vertices, normals=normals, name="cubes"))
    monkeypatch.undo()
    name = {"glb": "sequence.glb", "usda": "sequence.usda", "usd": "sequence.usdc"}[fmt]
    return (out / name).read_bytes()


@pytest.mark.parametrize("normals", [False, True])
@pytest.mark.parametrize("fmt", ["glb", "usda", "usd"])
@pytest.mark.parametrize("label", list(TARGETS))
def test_the_export_is_the_bytes_the_per_object_scans_wrote(tmp_path, monkeypatch, label, fmt, normals):
    if fmt != "glb":
        pytest.importorskip("pxr")
    text = TARGETS[label]()
    before = written(tmp_path, monkeypatch, text, fmt, normals, old=True)
    after = written(tmp_path, monkeypatch, text, fmt, normals, old=False)
    assert len(after) > 1000 and before == after


def test_the_groups_are_the_per_object_scans_groups(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(write_target(tmp_path, interleaved_text(3)), validate=False)
    s = mesh.surface
    assert len(np.unique(s.face_objects)) >= 5 and len(np.unique(s.face_materials)) >= 2
    pieces, objects = export_module.glb_object_groups(s, "cubes")
    old_pieces, old_objects = old_glb_object_groups(s, "cubes")
    assert objects == old_objects and len(pieces) == len(old_pieces) > len(objects)
    for (m, faces, look), (m0, faces0, look0) in zip(pieces, old_pieces):
        assert m == m0 and look is look0 and faces.dtype == faces0.dtype and np.array_equal(faces, faces0)
    from dtviewer.core.usd import usd_objects

    new, old = usd_objects(s, mesh.faces, mesh.n_vertices, "cubes"), old_usd_objects(s, mesh.faces,
                                                                                     mesh.n_vertices, "cubes")
    assert [p[:2] for p in new] == [p[:2] for p in old]
    for p, q in zip(new, old):
        assert np.array_equal(p[2], q[2]) and np.array_equal(p[3], q[3])


@pytest.mark.parametrize("seed", range(5))
def test_label_runs_are_each_labels_indices_in_order(seed):
    rng = np.random.default_rng(seed)
    L = rng.integers(-1, 30, 500) * (rng.random(500) < 0.9)
    runs = label_runs(L)
    order = list(dict.fromkeys(L.tolist()))               # first appearance
    assert [k for k, _ in runs] == order
    for k, rows in runs:
        assert np.array_equal(rows, np.flatnonzero(L == k))
    by_value = label_runs(L, first=False)
    assert [k for k, _ in by_value] == sorted(order)
    for k, rows in by_value:
        assert np.array_equal(rows, np.flatnonzero(L == k))
    assert label_runs(np.zeros(0, np.int64)) == []


@pytest.mark.parametrize("label", list(TARGETS))
def test_the_glb_json_written_once_per_list_is_pygltflibs_whole_text(tmp_path, monkeypatch, label):
    """The morph targets, weights and target names every primitive and mesh repeats are written
    once and put in each place (export._glb_json); with stand-ins that the document holds anyway
    (0, 1, 2) the whole document is pygltflib's own text: the same bytes."""
    text = TARGETS[label]()
    fast = written(tmp_path, monkeypatch, text, "glb", True, old=False)
    monkeypatch.setattr(export_module, "_JSON_STAND_INS", (0, 1, 2))
    folder = tmp_path / "whole"
    folder.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(write_target(folder, text), validate=False)
    X = mesh.vertices[None] + np.random.default_rng(3).normal(0, 0.1, (3,) + mesh.vertices.shape)
    calls = []
    real = export_module._glb_json

    def spy(document, *args):
        calls.append(len(document([0], [1], [2])))
        return real(document, *args)

    monkeypatch.setattr(export_module, "_glb_json", spy)
    run(export_sequence(folder / "out", X, mesh.faces, ["p1", "p2", "p3"], "glb", surface=mesh.surface,
                        reference=mesh.vertices, normals=True, name="cubes"))
    assert len(calls) == 1 and (folder / "out" / "sequence.glb").read_bytes() == fast
