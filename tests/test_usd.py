"""USD output (`--format usd`): every time sample read back with pxr.Usd against the OBJ outputs,
Pixar's checks, the UsdSkel blend-shape variant evaluated by UsdSkel against the rig result, the
message naming the [usd] extra, atomic writes."""

from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import export
from dtviewer.core.meshio import load_mesh, write_obj
from dtviewer.core.subspace import TargetBasis, load_target_basis
from dtviewer.core.usd import BlendShapes, UsdError, write_usd_sequence
from dtviewer.demos import face

from meshes import bend_twist, cylinder
import usdcheck

import pxr   # CI installs the [usd] extra: these tests run there, never skip
from pxr import Usd, UsdGeom, UsdSkel


@pytest.fixture(scope="module")
def tube(tmp_path_factory):
    """A source tube, 5 bent/twisted poses, a target of the same topology but other proportions."""
    root = tmp_path_factory.mktemp("usd")
    V, F = cylinder(n_around=12, n_along=10)
    Vt = V * np.array([1.4, 0.8, 1.1]) + np.array([0.2, -0.5, 3.0])
    write_obj(root / "source.obj", V, F)
    write_obj(root / "my camel.v2.obj", Vt, F)
    names = []
    for k in range(5):
        name = f"pose {k} é" if k == 2 else f"pose-{k}"
        names.append(name)
    P = np.stack([bend_twist(V, bend=0.3 * k, twist=0.25 * k) for k in range(5)])
    np.savez(root / "poses.npz", vertices=P, names=np.asarray(names))
    return dict(root=root, source=root / "source.obj", target=root / "my camel.v2.obj",
                poses=root / "poses.npz", names=names, faces=F)


def _transfer(f, out, *extra):
    return main(["transfer", "--source", str(f["source"]), "--target", str(f["target"]),
                 "--poses", str(f["poses"]), "-o", str(out), "-q", *extra])


def _open(path):
    """A fresh stage (USD caches layers by path; a rewritten file must be reread)."""
    layer = pxr.Sdf.Layer.FindOrOpen(str(path))
    layer.Reload(force=True)
    return Usd.Stage.Open(layer)


def _mesh(stage):
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 1
    return UsdGeom.Mesh(meshes[0])


@pytest.mark.parametrize("fmt,suffix", [("usd", ".usdc"), ("usda", ".usda")])
def test_usd_time_samples_equal_the_obj_outputs(tube, tmp_path, fmt, suffix):
    assert _transfer(tube, tmp_path / "obj", "--normals") == 0
    assert _transfer(tube, tmp_path / "usd", "--format", fmt, "--fps", "30", "--normals",
                     "--meters-per-unit", "0.01") == 0
    path = tmp_path / "usd" / f"sequence{suffix}"
    assert path.exists()
    text = path.read_bytes()[:8]
    assert text.startswith(b"#usda") == (suffix == ".usda")
    assert text.startswith(b"PXR-USDC") == (suffix == ".usdc")
    stage = _open(path)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert stage.GetTimeCodesPerSecond() == 30 and stage.GetFramesPerSecond() == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 4)
    assert stage.GetDefaultPrim().GetName() == "my_camel_v2"     # the target's name, made an identifier
    mesh = _mesh(stage)
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    target = load_mesh(tube["target"])
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
    assert (counts == 3).all()
    np.testing.assert_array_equal(np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), target.faces)
    np.testing.assert_array_equal(np.asarray(mesh.GetPointsAttr().Get()), target.vertices.astype(np.float32))
    assert mesh.GetPointsAttr().GetTimeSamples() == [0, 1, 2, 3, 4]
    assert mesh.GetNormalsAttr().GetTimeSamples() == [0, 1, 2, 3, 4]
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    manifest = json.loads((tmp_path / "obj" / "manifest.json").read_text())
    for i, frame in enumerate(manifest["frames"]):
        obj = tmp_path / "obj" / frame["output"]
        X = load_mesh(obj).vertices
        P = np.asarray(mesh.GetPointsAttr().Get(i), np.float64)
        # OBJ holds float32 values printed exactly; USD stores float32: the same numbers
        np.testing.assert_allclose(P, X, rtol=0, atol=np.spacing(np.float32(np.abs(X).max())))
        N_obj = _obj_normals(obj)
        np.testing.assert_allclose(np.asarray(mesh.GetNormalsAttr().Get(i)), N_obj, rtol=0, atol=1e-6)
        lo, hi = np.asarray(mesh.GetExtentAttr().Get(i))
        np.testing.assert_array_equal(lo, P.min(axis=0).astype(np.float32))
        np.testing.assert_array_equal(hi, P.max(axis=0).astype(np.float32))
    names = list(mesh.GetPrim().GetAttribute("dtviewer:frameNames").Get())
    assert names == tube["names"]          # names from the poses, kept as text (not paths)
    assert json.loads((tmp_path / "usd" / "manifest.json").read_text())["output_format"] == fmt
    errors = usdcheck.check(path)
    assert errors == {"": []}, errors


def _obj_normals(path):
    rows = [line.split()[1:] for line in path.read_text().splitlines() if line.startswith("vn ")]
    return np.array(rows, float)


@pytest.fixture(scope="module")
def rig_files(tmp_path_factory):
    """The face demo: source, poses, a target of the same topology (scaled, moved) and its rig."""
    d = face.generate(frames=6)
    root = tmp_path_factory.mktemp("usd-rig")
    write_obj(root / "source.obj", d.source_vertices, d.source_faces)
    Vt = d.source_vertices * 1.25 + np.array([0.3, -0.2, 0.1])
    write_obj(root / "target.obj", Vt, d.source_faces)
    np.savez(root / "poses.npz", vertices=d.poses, names=np.asarray(d.pose_names))
    names = list(face.SHAPES)
    names[0] = "1 jaw open!"                                     # not an identifier: made one
    TargetBasis(load_mesh(root / "target.obj").vertices, d.basis * 1.25, names).save(root / "rig.npz")
    return dict(source=root / "source.obj", target=root / "target.obj", poses=root / "poses.npz",
                rig=root / "rig.npz", names=d.pose_names)


def test_usd_blendshape_variant_evaluates_to_the_rig_result(rig_files, tmp_path):
    f = rig_files
    common = ["--target-basis", str(f["rig"]), "--normals"]
    assert _transfer(f, tmp_path / "obj", *common) == 0
    assert _transfer(f, tmp_path / "usd", "--format", "usd", *common) == 0
    path = tmp_path / "usd" / "sequence.usdc"
    rig = load_target_basis(f["rig"], load_mesh(f["target"]))
    with open(tmp_path / "usd" / "weights.csv", newline="") as fh:
        W = np.array([[float(x) for x in row[1:]] for row in list(csv.reader(fh))[1:]])
    frames = len(f["names"])
    stage = _open(path)
    root = stage.GetDefaultPrim()
    assert root.IsA(UsdSkel.Root)
    vset = root.GetVariantSets().GetVariantSet("deformation")
    assert vset.GetVariantNames() == ["blendshapes", "points"]
    assert vset.GetVariantSelection() == "points"
    mesh = _mesh(stage)
    obj_frames = [load_mesh(tmp_path / "obj" / json.loads((tmp_path / "obj" / "manifest.json").read_text())
                            ["frames"][i]["output"]).vertices for i in range(frames)]
    for i in range(frames):          # the points variant: the rig's result as time samples
        np.testing.assert_allclose(np.asarray(mesh.GetPointsAttr().Get(i)), obj_frames[i], rtol=0, atol=1e-6)

    vset.SetVariantSelection("blendshapes")     # on the in-memory stage only
    mesh = _mesh(stage)
    assert mesh.GetPointsAttr().GetTimeSamples() == []           # not posed twice
    np.testing.assert_allclose(np.asarray(mesh.GetPointsAttr().Get()), rig.neutral, rtol=0, atol=1e-6)
    binding = UsdSkel.BindingAPI(mesh.GetPrim())
    tokens = list(binding.GetBlendShapesAttr().Get())
    assert tokens[0] == "_1_jaw_open_" and tokens[1:] == list(face.SHAPES)[1:]
    cache = UsdSkel.Cache()
    skel_root = UsdSkel.Root(root)
    cache.Populate(skel_root, Usd.PrimDefaultPredicate)
    (skel_binding,) = cache.ComputeSkelBindings(skel_root, Usd.PrimDefaultPredicate)
    anim = cache.GetSkelQuery(skel_binding.GetSkeleton()).GetAnimQuery()
    (skinning,) = skel_binding.GetSkinningTargets()
    assert skinning.HasBlendShapes()
    shapes = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(skinning.GetPrim()))
    point_indices = shapes.ComputeBlendShapePointIndices()
    offsets = shapes.ComputeSubShapePointOffsets()
    lo_hi = root.GetAttribute("extent")
    for i in range(frames):
        weights = skinning.GetBlendShapeMapper().Remap(anim.ComputeBlendShapeWeights(i))
        np.testing.assert_allclose(np.asarray(weights), W[i], rtol=0, atol=1e-7)
        sub_weights, shape_idx, sub_idx = shapes.ComputeSubShapeWeights(weights)
        points = mesh.GetPointsAttr().Get(i)
        assert shapes.ComputeDeformedPoints(sub_weights, shape_idx, sub_idx, point_indices, offsets, points)
        P = np.asarray(points, np.float64)
        expected = rig.evaluate(W[i])
        scale = np.abs(expected).max()
        np.testing.assert_allclose(P, expected, rtol=0, atol=4e-6 * scale)     # float32 offsets and weights
        np.testing.assert_allclose(P, obj_frames[i], rtol=0, atol=4e-6 * scale)
        lo, hi = np.asarray(lo_hi.Get(i))
        np.testing.assert_allclose(lo, expected.min(axis=0), atol=1e-6 * scale)
        np.testing.assert_allclose(hi, expected.max(axis=0), atol=1e-6 * scale)
    errors = usdcheck.check(path)
    assert errors == {"blendshapes": [], "points": []}, errors


def test_usd_missing_extra_names_it(tube, tmp_path, monkeypatch, capsys):
    for name in [m for m in sys.modules if m == "pxr" or m.startswith("pxr.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "pxr", None)      # `import pxr` now raises ImportError
    out = tmp_path / "out"
    assert _transfer(tube, out, "--format", "usd") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "usd-core" in err and "[usd]" in err and "pip install 'dtviewer[usd]'" in err
    assert not out.exists()                            # refused before any work was written
    V, F = cylinder()
    with pytest.raises(UsdError, match=r"\[usd\] extra"):
        next(export.export_sequence(tmp_path / "api", V[None], F, ["a"], "usd"))
    assert not (tmp_path / "api").exists()


def test_usd_write_is_atomic_and_validated(tmp_path):
    V, F = cylinder()
    P = np.stack([V, bend_twist(V), bend_twist(V, 0.9, 0.2)])
    path = tmp_path / "seq.usdc"
    write_usd_sequence(path, F, P, ["a", "b", "c"])
    before = path.read_bytes()
    gen = export.export_sequence(tmp_path, P[::-1], F, ["c", "b", "a"], "usd", force=True)
    (tmp_path / "sequence.usdc").write_bytes(before)
    next(gen)
    gen.close()                                        # cancelled midway (the GUI's Cancel)
    assert (tmp_path / "sequence.usdc").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq.usdc", "sequence.usdc"]   # no temp left
    bad = P.copy()
    bad[1, 3, 0] = np.nan
    with pytest.raises(UsdError, match="NaN"):
        write_usd_sequence(path, F, bad, ["a", "b", "c"])
    with pytest.raises(UsdError, match="3 names for 2 frames"):
        write_usd_sequence(path, F, P[:2], ["a", "b", "c"])
    with pytest.raises(UsdError, match="fps"):
        write_usd_sequence(path, F, P, ["a", "b", "c"], fps=0)
    with pytest.raises(UsdError, match=r"\.usdc, \.usda"):
        write_usd_sequence(tmp_path / "seq.obj", F, P, ["a", "b", "c"])
    B = np.stack([P[1] - V, P[2] - V])
    with pytest.raises(UsdError, match="weights must be"):
        write_usd_sequence(path, F, P, ["a", "b", "c"], blendshapes=BlendShapes(V, B, ["x", "y"], np.zeros((2, 2))))
    assert path.read_bytes() == before                 # every refusal left the file as it was
    # the stage reads back what the last good write stored
    stage = _open(path)
    np.testing.assert_array_equal(np.asarray(_mesh(stage).GetPointsAttr().Get(2)), P[2].astype(np.float32))
