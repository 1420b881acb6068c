"""A target's OBJ objects (``o`` lines, as Blender writes them) in USD exports: a Mesh prim per object
under the target's root, named after it (what usdview's tree, Blender's USD importer, Houdini and
Maya list as objects), each with the points its faces use, its faces, its texture coordinates,
colours, normals and material subsets, time-sampled every frame; ``dtviewer:targetVertices`` and
``dtviewer:targetFaces`` give the target's order back.  Before, USD held the target as one Mesh
prim and warned that the objects were not exported.  Read back with pxr: every frame's vertices and
the faces are the target's, exactly."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("pxr")

from pxr import Usd, UsdGeom, UsdShade, UsdSkel  # noqa: E402

from dtviewer.core.export import export_sequence, vertex_normals  # noqa: E402
from dtviewer.core.meshio import load_mesh  # noqa: E402
from dtviewer.core.progress import run  # noqa: E402
from dtviewer.core.usd import BlendShapes, usd_sequence_iter  # noqa: E402
from test_gltf_objects import seamed_text  # noqa: E402
from test_obj_objects import write_target  # noqa: E402
import usdcheck  # noqa: E402


def target(tmp_path, text=None):
    path = write_target(tmp_path, seamed_text() if text is None else text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_mesh(path, validate=False)


def object_meshes(stage):
    root = stage.GetDefaultPrim()
    return [UsdGeom.Mesh(p) for p in root.GetChildren() if p.IsA(UsdGeom.Mesh)]


def read_back(stage, n: int, m: int, time=Usd.TimeCode.Default()):
    """The target's ``(vertices (n, 3) float32, faces (m, 3))`` from the object meshes' points and
    faces, through their ``dtviewer:targetVertices`` / ``targetFaces``; every vertex and face given,
    a vertex two objects share the same in both."""
    V = np.full((n, 3), np.nan, np.float32)
    F = np.full((m, 3), -1, np.int64)
    for mesh in object_meshes(stage):
        prim = mesh.GetPrim()
        tv = np.asarray(prim.GetAttribute("dtviewer:targetVertices").Get())
        tf = np.asarray(prim.GetAttribute("dtviewer:targetFaces").Get())
        P = np.asarray(mesh.GetPointsAttr().Get(time), np.float32)
        seen = ~np.isnan(V[tv, 0])
        assert np.array_equal(V[tv][seen], P[seen])
        V[tv] = P
        F[tf] = tv[np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)]
    assert not np.isnan(V).any() and (F >= 0).all()
    return V, F


@pytest.mark.parametrize("fmt", ["usda", "usd"])
def test_each_object_is_a_named_mesh_prim_and_reads_back_as_the_target(tmp_path, fmt):
    mesh = target(tmp_path)
    s = mesh.surface
    n, m = mesh.n_vertices, mesh.n_faces
    X = mesh.vertices[None] + np.random.default_rng(5).normal(0, 0.1, (3, n, 3))
    run(export_sequence(tmp_path / "out", X, mesh.faces, ["p1", "p2", "p3"], fmt, surface=s,
                        reference=mesh.vertices, normals=True, name="cubes"))
    path = tmp_path / "out" / ("sequence.usda" if fmt == "usda" else "sequence.usdc")
    stage = Usd.Stage.Open(str(path))
    meshes = object_meshes(stage)
    assert [p.GetName() for p in stage.GetDefaultPrim().GetChildren()] == ["CubeA", "CubeB", "Materials"]
    assert [x.GetPrim().GetCustomDataByKey("dtviewer:name") for x in meshes] == ["CubeA", "CubeB"]
    # each object holds the points its faces use (the vertex no face uses: the first's), not every vertex
    assert [len(x.GetPointsAttr().Get()) for x in meshes] == [8 + 1, 8 + 1]     # (CubeB: 3 of CubeA)
    V, F = read_back(stage, n, m)
    assert np.array_equal(F, mesh.faces) and np.array_equal(V, mesh.vertices.astype(np.float32))
    N = np.zeros((n, 3), np.float32)
    for i in range(3):
        V, F = read_back(stage, n, m, Usd.TimeCode(i))
        assert np.array_equal(V, X[i].astype(np.float32))
        for x in meshes:      # normals: the whole target's (a vertex two objects share turns as one)
            tv = np.asarray(x.GetPrim().GetAttribute("dtviewer:targetVertices").Get())
            N[tv] = np.asarray(x.GetNormalsAttr().Get(Usd.TimeCode(i)))
            lo, hi = np.asarray(x.GetExtentAttr().Get(Usd.TimeCode(i)))
            P = X[i][tv].astype(np.float32)
            assert np.array_equal(lo, P.min(axis=0)) and np.array_equal(hi, P.max(axis=0))
        want = vertex_normals(X[i], mesh.faces).astype(np.float32)
        used = np.unique(mesh.faces)
        assert np.abs(N[used] - want[used]).max() <= 1e-6
    # texture coordinates per corner and materials per face, through each object's own
    uv = np.zeros((m, 3, 2), np.float32)
    material = np.full(m, -1)
    for x in meshes:
        tf = np.asarray(x.GetPrim().GetAttribute("dtviewer:targetFaces").Get())
        st = UsdGeom.PrimvarsAPI(x.GetPrim()).GetPrimvar("st")
        uv[tf] = np.asarray(st.ComputeFlattened()).reshape(-1, 3, 2)
        for subset in UsdShade.MaterialBindingAPI(x.GetPrim()).GetMaterialBindSubsets():
            bound = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial()[0]
            k = s.materials.index(bound.GetPrim().GetCustomDataByKey("dtviewer:name"))
            material[tf[np.asarray(subset.GetIndicesAttr().Get())]] = k
    assert np.array_equal(uv, s.corner_uv().astype(np.float32))
    assert np.array_equal(material, s.face_materials)
    assert usdcheck.check(path) == {"": []}


def test_the_rig_variant_binds_every_object_to_the_one_skeleton(tmp_path):
    """Rig mode: each object's blendshapes (its points' offsets) evaluated by UsdSkel give the rig's
    result at every frame, as the points variant does."""
    mesh = target(tmp_path)
    n, m = mesh.n_vertices, mesh.n_faces
    rng = np.random.default_rng(7)
    B = rng.normal(0, 0.1, (2, n, 3))
    B[1, :8] = 0.0                                   # a blendshape that moves one cube only: sparse there
    W = np.array([[0.0, 1.0], [0.5, 0.25], [1.0, 0.0]])
    rig = mesh.vertices[None] + np.einsum("fk,knc->fnc", W, B)
    path = tmp_path / "rig.usda"
    run(usd_sequence_iter(path, mesh.faces, rig, ["f1", "f2", "f3"], reference=mesh.vertices, normals=True,
                          blendshapes=BlendShapes(mesh.vertices, B, ["a", "b"], W), surface=mesh.surface))
    stage = Usd.Stage.Open(str(path))
    root = stage.GetDefaultPrim()
    vset = root.GetVariantSets().GetVariantSet("deformation")
    for i in range(3):
        V, _ = read_back(stage, n, m, Usd.TimeCode(i))
        assert np.array_equal(V, rig[i].astype(np.float32))
    vset.SetVariantSelection("blendshapes")
    cache = UsdSkel.Cache()
    skel_root = UsdSkel.Root(root)
    cache.Populate(skel_root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(skel_root, Usd.PrimDefaultPredicate)
    anim = cache.GetSkelQuery(binding.GetSkeleton()).GetAnimQuery()
    targets = binding.GetSkinningTargets()
    assert sorted(t.GetPrim().GetName() for t in targets) == ["CubeA", "CubeB"]
    for i in range(3):
        got = np.full((n, 3), np.nan)
        for skinning in targets:
            shapes = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(skinning.GetPrim()))
            weights = skinning.GetBlendShapeMapper().Remap(anim.ComputeBlendShapeWeights(i))
            sub_weights, shape_idx, sub_idx = shapes.ComputeSubShapeWeights(weights)
            points = UsdGeom.Mesh(skinning.GetPrim()).GetPointsAttr().Get(i)
            assert shapes.ComputeDeformedPoints(sub_weights, shape_idx, sub_idx,
                                                shapes.ComputeBlendShapePointIndices(),
                                                shapes.ComputeSubShapePointOffsets(), points)
            got[np.asarray(skinning.GetPrim().GetAttribute("dtviewer:targetVertices").Get())] = np.asarray(points)
        assert np.abs(got - rig[i]).max() <= 4e-6 * np.abs(rig).max()
    assert usdcheck.check(path) == {"blendshapes": [], "points": []}


def test_a_target_of_one_object_keeps_its_one_mesh_prim(tmp_path):
    mesh = target(tmp_path, seamed_text().replace(b"o CubeB\n", b""))
    assert not mesh.surface.several_objects()
    path = tmp_path / "one.usda"
    run(usd_sequence_iter(path, mesh.faces, mesh.vertices[None], ["p"], surface=mesh.surface))
    stage = Usd.Stage.Open(str(path))
    assert [p.GetName() for p in stage.GetDefaultPrim().GetChildren()] == ["Mesh", "Materials"]
    (one,) = object_meshes(stage)
    assert np.array_equal(np.asarray(one.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), mesh.faces)


def test_an_object_named_like_the_roots_own_children_is_renamed(tmp_path):
    mesh = target(tmp_path, seamed_text().replace(b"o CubeA", b"o Materials").replace(b"o CubeB", b"o 1 Skel!"))
    path = tmp_path / "names.usda"
    run(usd_sequence_iter(path, mesh.faces, mesh.vertices[None], ["p"], surface=mesh.surface))
    stage = Usd.Stage.Open(str(path))
    meshes = object_meshes(stage)
    assert [x.GetPrim().GetName() for x in meshes] == ["Materials_2", "_1_Skel_"]
    assert [x.GetPrim().GetCustomDataByKey("dtviewer:name") for x in meshes] == ["Materials", "1 Skel!"]
    assert stage.GetPrimAtPath(f"{stage.GetDefaultPrim().GetPath()}/Materials").IsA(UsdGeom.Scope)
