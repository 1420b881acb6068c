"""What dtviewer writes, read back the way other programs read it: names that are not valid text,
glTF's structural rules (times, sizes), USD's rules, normals and winding, edge cases of the target.

Each test here failed before the fix it names, or pins a property an outside reader depends on."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder, write_rig_scene

REPLACEMENT = "\ufffd"


def _strings(obj):
    """Every string in a JSON value (keys too)."""
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield k
            yield from _strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v)


def strict_json(data: bytes):
    """JSON as a strict reader takes it: UTF-8, and no string holding a lone surrogate (which
    Python's json accepts as a \\udcxx escape, and Rust's serde_json, for one, refuses)."""
    doc = json.loads(data.decode("utf-8"))
    bad = [s for s in _strings(doc) if any(0xD800 <= ord(c) <= 0xDFFF for c in s)]
    assert bad == []
    return doc


def glb_json_bytes(path) -> bytes:
    data = Path(path).read_bytes()
    (n,) = struct.unpack("<I", data[12:16])
    return data[20:20 + n]


# ---------------------------------------------------------------------------
# names from file names that are not valid UTF-8


@pytest.fixture
def undecodable(tmp_path):
    """A tube, three pose files of which one's name is not UTF-8 (b'a-\\xff.obj'), and a rig
    folder of two blendshapes, one named b'smile-\\xff.obj'."""
    V, F = cylinder(8, 6)
    write_obj(tmp_path / "ref.obj", V, F)
    poses = tmp_path / "poses"
    rig = tmp_path / "rig"
    poses.mkdir()
    rig.mkdir()
    try:
        bad = os.fsdecode(bytes(poses) + b"/a-\xff.obj")
        write_obj(bad, bend_twist(V, 0.2, 0.1), F)
    except (OSError, UnicodeError):
        pytest.skip("this filesystem takes only valid UTF-8 file names")
    write_obj(poses / "b.obj", bend_twist(V, 0.4, 0.2), F)
    write_obj(poses / "c.obj", bend_twist(V, 0.6, 0.3), F)
    write_obj(os.fsdecode(bytes(rig) + b"/smile-\xff.obj"), bend_twist(V, 0.5, 0.0), F)
    write_obj(rig / "twist.obj", bend_twist(V, 0.0, 0.5), F)
    return tmp_path


def _run(root, out, *extra):
    return main(["transfer", "--source", str(root / "ref.obj"), "--target", str(root / "ref.obj"),
                 "--poses", str(root / "poses"), "-o", str(out), "-q", *extra])


@pytest.mark.parametrize("fmt", ["obj", "npz", "glb", "usd", "usda"])
def test_a_pose_file_name_that_is_not_utf8_gives_valid_text_in_every_output(undecodable, fmt):
    out = undecodable / f"out-{fmt}"
    assert _run(undecodable, out, "--format", fmt) == 0
    want = [f"a-{REPLACEMENT}", "b", "c"]
    manifest = strict_json((out / "manifest.json").read_bytes())
    assert [f["name"] for f in manifest["frames"]] == want
    assert manifest["frames"][0]["source_pose"].endswith(f"a-{REPLACEMENT}.obj")
    if fmt == "obj":
        assert sorted(p.name for p in out.iterdir()) == ["a-_.obj", "b.obj", "c.obj", "manifest.json"]
    elif fmt == "npz":
        with np.load(out / "sequence.npz", allow_pickle=False) as z:
            assert z["names"].tolist() == want
    elif fmt == "glb":
        doc = strict_json(glb_json_bytes(out / "sequence.glb"))
        assert doc["meshes"][0]["extras"]["targetNames"] == want
        assert doc["animations"][0]["extras"]["frameNames"] == want
    else:
        from pxr import Usd

        path = out / ("sequence.usdc" if fmt == "usd" else "sequence.usda")
        if fmt == "usda":
            path.read_bytes().decode("utf-8")
        stage = Usd.Stage.Open(str(path))
        mesh = stage.GetDefaultPrim().GetChild("Mesh")
        assert list(mesh.GetAttribute("dtviewer:frameNames").Get()) == want


@pytest.mark.parametrize("fmt", ["obj", "usda"])
def test_a_rig_blendshape_file_name_that_is_not_utf8_gives_valid_text_in_every_output(undecodable, fmt):
    out = undecodable / f"rig-{fmt}"
    assert _run(undecodable, out, "--format", fmt, "--target-basis", str(undecodable / "rig")) == 0
    shapes = [f"smile-{REPLACEMENT}", "twist"]
    frames = [f"a-{REPLACEMENT}", "b", "c"]
    manifest = strict_json((out / "manifest.json").read_bytes())
    assert manifest["blendshapes"] == shapes
    rows = (out / "weights.csv").read_bytes().decode("utf-8").splitlines()
    assert rows[0] == "frame," + ",".join(shapes)
    assert [r.split(",")[0] for r in rows[1:]] == frames
    doc = strict_json(glb_json_bytes(out / "animation.glb"))
    assert doc["meshes"][0]["extras"]["targetNames"] == shapes
    assert doc["animations"][0]["extras"]["frameNames"] == frames


# ---------------------------------------------------------------------------
# glTF: key times, the 4 GiB limit of a GLB


@pytest.fixture
def tube_frames(rng):
    V, F = cylinder(8, 6)
    frames = np.stack([bend_twist(V, 0.1 * k, 0.05 * k) for k in range(1, 6)])
    frames += rng.normal(scale=1e-3, size=frames.shape)    # every vertex moves: dense targets
    return V, F, frames, [f"f{k}" for k in range(1, 6)]


@pytest.mark.parametrize("fps", [1e300, 1e-40])
def test_an_fps_whose_float32_key_times_are_not_increasing_is_refused_before_writing(tmp_path, tube_frames, fps):
    """fps 1e300 gave times all 0.0 (the validator's ANIMATION_SAMPLER_INPUT_ACCESSOR_NON_INCREASING),
    1e-40 times of inf (a ValueError from the JSON writer: an internal error)."""
    from dtviewer.core.export import ExportError, write_glb_sequence

    V, F, frames, names = tube_frames
    with pytest.raises(ExportError, match="strictly increasing"):
        write_glb_sequence(tmp_path / "s.glb", V, F, frames, names, fps)
    assert list(tmp_path.iterdir()) == []
    root = tmp_path / "cli"
    write_obj(root / "ref.obj", V, F)
    np.savez(root / "poses.npz", vertices=frames)
    assert main(["transfer", "--source", str(root / "ref.obj"), "--target", str(root / "ref.obj"), "--poses",
                 str(root / "poses.npz"), "-o", str(root / "out"), "--format", "glb", "--fps", repr(fps),
                 "-q"]) == 2
    assert not (root / "out").exists()


@pytest.mark.parametrize("normals", [False, True])
def test_glb_bytes_is_the_binary_chunk_written(tmp_path, tube_frames, normals):
    from dtviewer.core.export import glb_bytes, write_glb_sequence

    V, F, frames, names = tube_frames
    data = write_glb_sequence(tmp_path / "s.glb", V, F, frames, names, normals=normals).read_bytes()
    (n_json,) = struct.unpack("<I", data[12:16])
    n_bin, kind = struct.unpack("<I4s", data[20 + n_json:28 + n_json])
    assert kind == b"BIN\0" and len(data) == 28 + n_json + n_bin
    assert n_bin == glb_bytes(len(V), len(F), len(frames), len(frames), len(frames), normals)


def test_a_glb_over_4_gib_is_refused_before_writing(tmp_path, tube_frames, monkeypatch):
    """The GLB header holds the file's length in 32 bits: past 4 GiB pygltflib's struct.pack failed
    (an internal error after the whole solve)."""
    from dtviewer.core import export

    V, F, frames, names = tube_frames
    monkeypatch.setattr(export, "GLB_MAX_BYTES", 4000)      # this small file is past it
    with pytest.raises(export.ExportError, match="at most 4 GiB"):
        export.write_glb_sequence(tmp_path / "s.glb", V, F, frames, names)
    assert list(tmp_path.iterdir()) == []


def test_a_transfer_export_whose_glb_cannot_hold_the_frames_is_refused_before_solving(tmp_path):
    from dtviewer.core.export import ExportError
    from dtviewer.core.meshio import Mesh
    from dtviewer.core.transfer_export import export_transfer_iter
    from meshes import grid

    V, F = grid(250, 240)                    # 60,491 vertices: 726 kB per frame
    target = Mesh(V, F, name="big")
    frames = 6000                            # 4.1 GiB of morph targets, 137 MiB of weights
    poses = np.broadcast_to(V, (frames,) + V.shape)    # never solved: no memory taken

    class Unused:
        def __getattr__(self, name):
            raise AssertionError("the transfer ran")

    with pytest.raises(ExportError, match=r"6000 frames of a 60491-vertex mesh take 4\.2 GiB"):
        next(export_transfer_iter(tmp_path / "out", target, poses, [f"f{k}" for k in range(frames)],
                                  transfer=Unused(), fmt="glb"))
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------
# every format read back by another program's reader: vertex count and order, faces and winding,
# each frame's values to the format's precision, normals


@pytest.fixture(scope="module")
def quad_scene(tmp_path_factory):
    """A source and a target of one topology written as OBJ quads (triangulated on read) with a
    vertex no face uses (the last), 4 poses, and the transfer written in every format with normals."""
    from meshes import grid

    root = tmp_path_factory.mktemp("formäts 日本")           # a path that is not ASCII, with a space
    V, F = grid(8, 5)
    nq = len(F) // 2
    quads = np.concatenate([F[:nq], F[nq:, 2:3]], axis=1)       # (a b c), (a c d) -> a b c d

    def write_quads(path, X):
        lines = ["v %.17g %.17g %.17g" % tuple(v) for v in X]
        lines += ["f " + " ".join(str(i + 1) for i in q) for q in quads]
        path.write_text("\n".join(lines) + "\n")

    stray = np.array([[3.0, -2.0, 0.5]])
    Vs = np.vstack([V, stray])
    Vt = np.vstack([V * [1.3, 0.7, 1.0] + [0.2, 0.1, -0.3], stray])
    write_quads(root / "source.obj", Vs)
    write_quads(root / "target.obj", Vt)
    bend = [np.vstack([V + np.outer(0.3 * k * np.sin(2 * V[:, 0]), [0.2, 0.3, 1.0]), stray]) for k in range(1, 5)]
    np.savez(root / "poses.npz", vertices=np.stack(bend), names=np.asarray([f"bend {k}" for k in range(1, 5)]))
    out = {}
    for fmt in ("npz", "obj", "ply", "glb", "usda"):
        out[fmt] = root / fmt
        assert main(["transfer", "--source", str(root / "source.obj"), "--target", str(root / "target.obj"),
                     "--poses", str(root / "poses.npz"), "-o", str(out[fmt]), "--format", fmt,
                     "--normals", "--fps", "30", "-q"]) == 0
    with np.load(out["npz"] / "sequence.npz", allow_pickle=False) as z:
        frames = z["vertices"]
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [2, 3, 0]]], axis=1).reshape(-1, 3)
    return dict(root=root, out=out, frames=frames, target=Vt, faces=triangles, names=[f"bend {k}" for k in range(1, 5)])


def _area_normals(X, F):
    """Area-weighted unit vertex normals of the winding (right-handed: counter-clockwise is front),
    from trimesh's face normals and areas (zero rows for vertices no face uses)."""
    import trimesh

    m = trimesh.Trimesh(X, F, process=False)
    N = np.zeros_like(np.asarray(X, np.float64))
    for k in range(3):
        np.add.at(N, F[:, k], m.face_normals * m.area_faces[:, None])
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, length, out=np.zeros_like(N), where=length > 0)


def test_the_written_faces_are_the_targets_quads_as_fan_triangles_in_file_order(quad_scene):
    from dtviewer.core.meshio import load_mesh

    target = load_mesh(quad_scene["root"] / "target.obj")
    np.testing.assert_array_equal(target.faces, quad_scene["faces"])
    assert target.n_vertices == len(quad_scene["target"])


def test_obj_and_ply_read_by_trimesh_hold_the_frames_as_float32_in_the_targets_order(quad_scene):
    import trimesh

    frames, F = quad_scene["frames"], quad_scene["faces"]
    manifest = json.loads((quad_scene["out"]["obj"] / "manifest.json").read_text())
    assert [f["name"] for f in manifest["frames"]] == quad_scene["names"]
    for fmt in ("obj", "ply"):
        outputs = [quad_scene["out"][fmt] / f["output"] for f in
                   json.loads((quad_scene["out"][fmt] / "manifest.json").read_text())["frames"]]
        assert [p.name for p in outputs] == [f"bend_{k}.{fmt}" for k in range(1, 5)]
        for X, path in zip(frames, outputs):
            m = trimesh.load(path, process=False, maintain_order=True, force="mesh")
            np.testing.assert_array_equal(m.faces, F)                          # order and winding
            # trimesh's OBJ reader leaves out a vertex no face uses (its PLY reader keeps it): the
            # file holds it, in its place (the text read here)
            kept = len(X) if fmt == "ply" else len(X) - 1
            np.testing.assert_array_equal(np.asarray(m.vertices).astype(np.float32), X[:kept].astype(np.float32))
            if fmt == "obj":
                rows = [line.split()[1:] for line in path.read_text().splitlines() if line.startswith("v ")]
                np.testing.assert_array_equal(np.array(rows, np.float64).astype(np.float32), X.astype(np.float32))


def _obj_normals(path):
    return np.array([line.split()[1:] for line in path.read_text().splitlines() if line.startswith("vn ")], float)


def _ply_columns(path):
    """A binary little-endian PLY's vertex properties by name (a reader of its own, from the header)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[1] == "format binary_little_endian 1.0"
    n = int(next(h for h in header if h.startswith("element vertex")).split()[2])
    props = [h.split()[2] for h in header[header.index(f"element vertex {n}") + 1:] if h.startswith("property float")]
    block = np.frombuffer(data, "<f4", n * len(props), end).reshape(n, len(props))
    return {p: block[:, k] for k, p in enumerate(props)}


def test_obj_and_ply_normals_are_unit_and_follow_the_winding(quad_scene):
    frames, F = quad_scene["frames"], quad_scene["faces"]
    used = np.zeros(len(frames[0]), bool)
    used[F.ravel()] = True
    for k, X in enumerate(frames):
        want = _area_normals(X.astype(np.float32).astype(np.float64), F)
        obj = _obj_normals(quad_scene["out"]["obj"] / f"bend_{k + 1}.obj")
        cols = _ply_columns(quad_scene["out"]["ply"] / f"bend_{k + 1}.ply")
        ply = np.stack([cols["nx"], cols["ny"], cols["nz"]], axis=1).astype(np.float64)
        np.testing.assert_array_equal(np.stack([cols["x"], cols["y"], cols["z"]], 1), X.astype(np.float32))
        for N, tol in ((obj, 1e-6), (ply, 1e-6)):      # OBJ prints 6 digits; PLY stores float32
            assert N.shape == X.shape
            np.testing.assert_allclose(N[used], want[used], rtol=0, atol=tol)
            np.testing.assert_allclose(np.linalg.norm(N[used], axis=1), 1.0, rtol=0, atol=tol)
            assert (N[~used] == 0).all()               # a vertex no face uses has no normal


def test_glb_read_by_pygltflib_holds_the_target_and_one_morph_target_per_frame(quad_scene):
    import pygltflib

    frames, F, Vt = quad_scene["frames"], quad_scene["faces"], quad_scene["target"]
    path = quad_scene["out"]["glb"] / "sequence.glb"
    g = pygltflib.GLTF2.load_binary(str(path))
    blob = g.binary_blob()

    def accessor(i, dtype, width):
        a = g.accessors[i]
        assert a.sparse is None and a.byteOffset in (0, None)
        v = g.bufferViews[a.bufferView]
        assert v.byteOffset % 4 == 0 and v.byteStride is None
        assert v.byteLength == a.count * width * np.dtype(dtype).itemsize
        return np.frombuffer(blob, dtype, a.count * width, v.byteOffset).reshape(a.count, width)

    prim = g.meshes[0].primitives[0]
    assert prim.mode == pygltflib.TRIANGLES and g.scenes[g.scene].nodes == [0] and g.nodes[0].mesh == 0
    base = accessor(prim.attributes.POSITION, "<f4", 3)
    np.testing.assert_array_equal(base, Vt.astype(np.float32))                 # count and order
    np.testing.assert_array_equal(accessor(prim.indices, "<u2", 1).reshape(-1, 3), F)
    N0 = accessor(prim.attributes.NORMAL, "<f4", 3).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(N0, axis=1), 1.0, rtol=0, atol=1e-6)   # unit, as glTF requires
    used = np.zeros(len(Vt), bool)
    used[F.ravel()] = True
    np.testing.assert_allclose(N0[used], _area_normals(base.astype(np.float64), F)[used], rtol=0, atol=1e-6)
    assert len(prim.targets) == len(frames) == len(g.meshes[0].weights)
    b64 = base.astype(np.float64)
    for X, t in zip(frames, prim.targets):
        acc = g.accessors[t["POSITION"]]
        D = accessor(t["POSITION"], "<f4", 3)
        assert acc.min == D.min(0).tolist() and acc.max == D.max(0).tolist()  # required, exact
        # base + delta is the frame up to the float32 rounding of the delta alone
        assert (np.abs(b64 + D - X) <= 2.0 ** -24 * np.abs(X - b64) + 1e-300).all()
        N = N0 + accessor(t["NORMAL"], "<f4", 3)
        np.testing.assert_allclose(N[used], _area_normals(X, F)[used], rtol=0, atol=1e-6)
        # unit at every vertex of every frame, also the one no face uses (it was 0 0 0 at weight 1)
        np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, rtol=0, atol=1e-6)
    (anim,) = g.animations
    (ch,) = anim.channels
    smp = anim.samplers[ch.sampler]
    assert (ch.target.node, ch.target.path, smp.interpolation) == (0, "weights", "LINEAR")
    times = accessor(smp.input, "<f4", 1).ravel()
    np.testing.assert_array_equal(times, (np.arange(len(frames)) / 30.0).astype(np.float32))
    assert (np.diff(times) > 0).all()
    assert g.accessors[smp.input].min == [0.0] and g.accessors[smp.input].max == [float(times[-1])]
    weights = accessor(smp.output, "<f4", 1).reshape(len(frames), len(frames))
    np.testing.assert_array_equal(weights, np.eye(len(frames)))                # frame i at t = i / fps


def test_usd_read_by_pxr_holds_every_frame_as_float32_time_samples(quad_scene):
    from pxr import Usd, UsdGeom

    from pxr import Tf

    frames, F = quad_scene["frames"], quad_scene["faces"]
    mark = Tf.Error.Mark()
    mark.SetMark()
    stage = Usd.Stage.Open(str(quad_scene["out"]["usda"] / "sequence.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 30 == stage.GetFramesPerSecond()
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, len(frames) - 1)
    mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh"))
    assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded     # counter-clockwise is front
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3] * len(F)
    np.testing.assert_array_equal(np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), F)
    points = mesh.GetPointsAttr()
    assert points.GetTimeSamples() == list(range(len(frames)))
    np.testing.assert_array_equal(np.asarray(points.Get()), quad_scene["target"].astype(np.float32))
    used = np.zeros(len(frames[0]), bool)
    used[F.ravel()] = True
    bound = UsdGeom.BBoxCache(Usd.TimeCode(0), [UsdGeom.Tokens.default_])
    for i, X in enumerate(frames):
        P = np.asarray(points.Get(i))
        np.testing.assert_array_equal(P, X.astype(np.float32))
        lo, hi = np.asarray(mesh.GetExtentAttr().Get(i))
        # the boundable rule: the authored extent is what UsdGeom computes from the points
        np.testing.assert_array_equal(np.stack([lo, hi]), np.asarray(UsdGeom.Boundable.ComputeExtentFromPlugins(
            mesh, Usd.TimeCode(i))))
        bound.SetTime(Usd.TimeCode(i))
        box = bound.ComputeWorldBound(stage.GetDefaultPrim()).ComputeAlignedRange()
        np.testing.assert_array_equal([box.GetMin(), box.GetMax()], [P.min(0), P.max(0)])
        N = np.asarray(mesh.GetNormalsAttr().Get(i), np.float64)
        np.testing.assert_allclose(N[used], _area_normals(P.astype(np.float64), F)[used], rtol=0, atol=1e-6)
    assert mark.IsClean(), [e.commentary for e in mark.GetErrors()]    # USD posted no error reading it


# ---------------------------------------------------------------------------
# frame counts: none, one, many


@pytest.mark.parametrize("fmt", ["obj", "ply", "npz", "glb", "usd", "usda"])
def test_no_frames_is_refused_in_every_format_and_nothing_is_written(tmp_path, fmt):
    """Before, obj/ply made an empty folder and npz a sequence.npz of 0 frames, which the pose
    reader refuses ("holds no frames"): a file dtviewer wrote that it cannot read back."""
    from dtviewer.core.export import ExportError, export_sequence
    from dtviewer.core.progress import run

    V, F = cylinder(8, 6)
    with pytest.raises(ExportError, match="no frames"):
        run(export_sequence(tmp_path / "out", np.zeros((0, len(V), 3)), F, [], fmt, reference=V))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("fmt", ["obj", "npz", "glb", "usda"])
def test_one_frame_is_a_complete_export(tmp_path, fmt):
    from dtviewer.core.export import export_sequence, read_glb
    from dtviewer.core.meshio import load_mesh, load_npz_poses
    from dtviewer.core.progress import run

    V, F = cylinder(8, 6)
    X = bend_twist(V, 0.4, 0.3)
    (path,) = run(export_sequence(tmp_path, X[None], F, ["only"], fmt, reference=V, fps=25))
    if fmt == "obj":
        np.testing.assert_array_equal(load_mesh(path).vertices.astype(np.float32), X.astype(np.float32))
    elif fmt == "npz":
        np.testing.assert_array_equal(load_npz_poses(path).vertices[0], X)
    elif fmt == "glb":
        g = read_glb(path)
        assert g.times.tolist() == [0.0] and g.weights.tolist() == [[1.0]]
        assert (np.abs(g.frames()[0] - X) <= 2.0 ** -24 * np.abs(X - V.astype(np.float32)) + 1e-300).all()
    else:
        from pxr import Usd, UsdGeom

        stage = Usd.Stage.Open(str(path))
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, 0)
        points = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh")).GetPointsAttr()
        assert points.GetTimeSamples() == [0]
        np.testing.assert_array_equal(np.asarray(points.Get(0)), X.astype(np.float32))


def test_a_vertex_no_face_uses_moves_only_with_the_poses_placement(quad_scene, tmp_path):
    """What the reader's warning says: the unused vertex keeps its reference position, moved only
    by the placement (with --anchor centroid, the surface's mean displacement; with none, not at all)."""
    frames, Vt = quad_scene["frames"], quad_scene["target"]
    diag = np.linalg.norm(np.ptp(Vt[:-1], axis=0))
    moved = frames[:, -1] - Vt[-1]
    np.testing.assert_allclose(moved, (frames[:, :-1] - Vt[:-1]).mean(axis=1), rtol=0, atol=1e-9 * diag)
    assert np.abs(moved).max() > 0.05 * diag                   # it does move with the mesh
    root = quad_scene["root"]
    assert main(["transfer", "--source", str(root / "source.obj"), "--target", str(root / "target.obj"),
                 "--poses", str(root / "poses.npz"), "-o", str(tmp_path), "--format", "npz", "--anchor", "none",
                 "-q"]) == 0
    with np.load(tmp_path / "sequence.npz", allow_pickle=False) as z:
        assert (z["vertices"][:, -1] == Vt[-1]).all()


# ---------------------------------------------------------------------------
# units: glTF's is the metre


def test_meters_per_unit_scales_the_glb_node_in_plain_and_rig_mode(tmp_path):
    """--meters-per-unit was written into USD only: a centimetre target exported as GLB showed 100
    times too big in Blender and engines (glTF's unit is the metre), silently."""
    from test_export import issues, validate

    write_rig_scene(tmp_path, "ref.obj", "rig")
    rig = tmp_path / "rig"
    base = ["transfer", "--source", str(tmp_path / "ref.obj"), "--target", str(tmp_path / "ref.obj"),
            "--poses", str(tmp_path / "poses.npz"), "-q"]
    runs = {"plain": ([], "sequence.glb"), "plain-cm": (["--meters-per-unit", "0.01"], "sequence.glb"),
            "rig-cm": (["--meters-per-unit", "0.01", "--target-basis", str(rig)], "animation.glb")}
    paths = []
    for name, (extra, glb) in runs.items():
        fmt = ["--format", "obj"] if name.startswith("rig") else ["--format", "glb"]
        assert main(base + fmt + extra + ["-o", str(tmp_path / name)]) == 0
        paths.append(tmp_path / name / glb)
    nodes = [json.loads(glb_json_bytes(p))["nodes"] for p in paths]
    assert "scale" not in nodes[0][0]                           # metres: no scale (the bytes as before)
    assert nodes[1][0]["scale"] == [0.01] * 3 and nodes[2][0]["scale"] == [0.01] * 3
    for p, r in validate(paths).items():
        assert r["issues"]["numErrors"] == 0 and r["issues"]["numWarnings"] == 0, issues(r)
    # the vertices are unchanged: the node carries the unit
    from dtviewer.core.export import read_glb
    np.testing.assert_array_equal(read_glb(paths[1]).base, read_glb(paths[0]).base)


@pytest.mark.parametrize("mpu", [0.0, -1.0, float("nan"), float("inf"), 1e39, 1e-46])
def test_a_bad_meters_per_unit_is_refused_before_the_glb_is_written(tmp_path, mpu):
    """1e39 was refused as "must be a positive number"; 1e-46 was written as a node scale that is 0
    in float32 (the mesh invisible in every engine)."""
    from dtviewer.core.export import ExportError, write_glb_sequence

    V, F = cylinder(8, 6)
    with pytest.raises(ExportError, match="meters per unit") as caught:
        write_glb_sequence(tmp_path / "s.glb", V, F, V[None], ["a"], meters_per_unit=mpu)
    if mpu in (1e39, 1e-46):
        assert "32-bit float (1.18e-38 to 3.4e+38); choose a value in that range" in str(caught.value)
    assert list(tmp_path.iterdir()) == []


def test_the_smallest_and_largest_float32_scales_are_written_as_given(tmp_path):
    from dtviewer.core.export import FLOAT32_TINY, write_glb_sequence
    from dtviewer.core.atomic import FLOAT32_MAX

    V, F = cylinder(8, 6)
    for mpu in (FLOAT32_TINY, FLOAT32_MAX):
        path = tmp_path / f"s{mpu:g}.glb"
        write_glb_sequence(path, V, F, V[None], ["a"], meters_per_unit=mpu)
        data = path.read_bytes()
        n = int.from_bytes(data[12:16], "little")
        scale = json.loads(data[20:20 + n])["nodes"][0]["scale"]
        assert np.float32(scale[0]) == np.float32(mpu) and np.float32(scale[0]) > 0


def test_usd_refuses_values_beyond_float32_before_writing(tmp_path):
    """write_usd_sequence checked only NaN and inf: 1e39 was stored as inf in the points (and a rig's
    offsets as inf in the blend shapes), a stage every reader rejects or draws empty."""
    from dtviewer.core.usd import BlendShapes, UsdError, write_usd_sequence

    V, F = cylinder(8, 6)
    far = V[None].copy()
    far[0, 3, 1] = 1e39
    with pytest.raises(UsdError, match="float32"):
        write_usd_sequence(tmp_path / "a.usda", F, far, ["a"])
    B = np.zeros((1,) + V.shape)
    B[0, 2, 0] = -1e39
    with pytest.raises(UsdError, match="float32"):
        write_usd_sequence(tmp_path / "b.usda", F, V[None], ["a"],
                           blendshapes=BlendShapes(V, B, ["s"], np.ones((1, 1))))
    assert list(tmp_path.iterdir()) == []


def test_the_glb_container_follows_the_spec_by_hand(quad_scene):
    """The GLB rules an engine's loader relies on, checked without the validator: header length,
    chunk types and 4-byte padding (JSON with spaces), the buffer's byteLength, every view and
    accessor inside its buffer and aligned to its component size, min/max on every POSITION."""
    data = (quad_scene["out"]["glb"] / "sequence.glb").read_bytes()
    magic, version, length = struct.unpack("<4sII", data[:12])
    assert (magic, version, length) == (b"glTF", 2, len(data))
    n_json, kind = struct.unpack("<I4s", data[12:20])
    assert kind == b"JSON" and n_json % 4 == 0
    text = data[20:20 + n_json]
    assert text.rstrip(b" ").endswith(b"}") and set(text[len(text.rstrip(b" ")):]) <= {0x20}
    doc = strict_json(text)
    n_bin, kind = struct.unpack("<I4s", data[20 + n_json:28 + n_json])
    assert kind == b"BIN\0" and n_bin % 4 == 0 and 28 + n_json + n_bin == len(data)
    (buffer,) = doc["buffers"]
    assert "uri" not in buffer and n_bin - 3 <= buffer["byteLength"] <= n_bin
    size = {5123: 2, 5125: 4, 5126: 4}
    width = {"SCALAR": 1, "VEC3": 3}
    for v in doc["bufferViews"]:
        assert v["buffer"] == 0 and v["byteOffset"] % 4 == 0
        assert v["byteOffset"] + v["byteLength"] <= buffer["byteLength"]
    for a in doc["accessors"]:
        if "bufferView" in a:
            v = doc["bufferViews"][a["bufferView"]]
            offset = a.get("byteOffset", 0)
            assert (v["byteOffset"] + offset) % size[a["componentType"]] == 0
            assert offset + a["count"] * width[a["type"]] * size[a["componentType"]] <= v["byteLength"]
    prim = doc["meshes"][0]["primitives"][0]
    for i in [prim["attributes"]["POSITION"]] + [t["POSITION"] for t in prim["targets"]]:
        assert len(doc["accessors"][i]["min"]) == 3 == len(doc["accessors"][i]["max"])
    assert doc["accessors"][prim["indices"]]["count"] == 3 * len(quad_scene["faces"])
    assert doc["asset"]["version"] == "2.0" and doc["scene"] == 0
    from test_export import issues, validate          # and the Khronos validator agrees (CI has it)

    (report,) = validate([quad_scene["out"]["glb"] / "sequence.glb"]).values()
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, issues(report)


@pytest.mark.parametrize("scale, warns", [(1e-42, True), (1e-30, False), (1.0, False)])
def test_tiny_coordinates_warn_where_float32_rounds_them(scale, warns):
    """float32 keeps 7 digits down to 1.2e-38 and fewer below (subnormals): the warning follows the
    actual spacing, so a mesh 1e-42 across (rounded by several % of its size) warns, 1e-30 does not."""
    import warnings

    from dtviewer.core.errors import DtviewerWarning
    from dtviewer.core.export import warn_precision

    V, _ = cylinder(8, 6)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warn_precision(V[None] * scale, ["tiny"], "obj")
    assert [w.category for w in caught] == ([DtviewerWarning] if warns else [])


# ---------------------------------------------------------------------------
# rig mode: the weights are one set of numbers in the CSV, the rig GLB and the USD file


def test_rig_weights_agree_in_the_csv_the_glb_and_usd_and_drive_the_written_meshes(tmp_path):
    from pxr import Usd, UsdSkel

    from dtviewer.core.export import read_glb

    V, F = cylinder(8, 6)
    write_obj(tmp_path / "ref.obj", V, F)
    P = np.stack([bend_twist(V, 0.15 * k, 0.1 * (4 - k)) for k in range(1, 5)])
    np.savez(tmp_path / "poses.npz", vertices=P)
    rig = tmp_path / "rig"
    rig.mkdir()
    for name, (b, t) in {"bend": (0.6, 0.0), "twist": (0.0, 0.4), "both": (0.3, 0.3)}.items():
        write_obj(rig / f"{name}.obj", bend_twist(V, b, t), F)
    out = tmp_path / "out"
    assert main(["transfer", "--source", str(tmp_path / "ref.obj"), "--target", str(tmp_path / "ref.obj"),
                 "--poses", str(tmp_path / "poses.npz"), "--target-basis", str(rig), "--format", "usda",
                 "--fps", "12", "-o", str(out), "-q"]) == 0
    rows = (out / "weights.csv").read_text(encoding="utf-8").splitlines()
    header = rows[0].split(",")
    csv_w = np.array([[float(x) for x in r.split(",")[1:]] for r in rows[1:]])
    assert header[0] == "frame" and len(csv_w) == len(P)
    g = read_glb(out / "animation.glb")
    assert g.target_names == header[1:]
    np.testing.assert_array_equal(g.times, (np.arange(len(P)) / 12.0).astype(np.float32))
    ulp = np.spacing(np.abs(csv_w).astype(np.float32)).astype(np.float64)
    assert (np.abs(g.weights - csv_w) <= ulp).all()             # float32 of the same weights
    stage = Usd.Stage.Open(str(out / "sequence.usda"))
    root = stage.GetDefaultPrim()
    root.GetVariantSets().GetVariantSet("deformation").SetVariantSelection("blendshapes")
    anim = UsdSkel.Animation(stage.GetPrimAtPath(root.GetPath().AppendPath("Skel/Anim")))
    assert list(anim.GetBlendShapesAttr().Get()) == header[1:]
    for i in range(len(P)):
        np.testing.assert_array_equal(np.asarray(anim.GetBlendShapeWeightsAttr().Get(i)), g.weights[i])
    # the meshes written are the rig at those weights: neutral + sum_k w_k B_k (float32 of it)
    root.GetVariantSets().GetVariantSet("deformation").SetVariantSelection("points")
    points = stage.GetPrimAtPath(root.GetPath().AppendChild("Mesh")).GetAttribute("points")
    for i in range(len(P)):
        rig_pose = g.base.astype(np.float64) + np.einsum("k,knc->nc", csv_w[i], g.targets.astype(np.float64))
        X = np.asarray(points.Get(i), np.float64)
        np.testing.assert_allclose(X, rig_pose, rtol=0, atol=4 * np.spacing(np.float32(np.abs(rig_pose).max())))


def test_usd_is_staged_beside_its_output_not_in_the_system_temporary_folder(tmp_path, monkeypatch):
    """The layer was exported into the system's temporary folder first: a small or full /tmp (often
    a RAM disk) failed a big export after the whole solve, and a killed run left the layer there,
    where no later run removes it. Now it is staged in the output's folder (an export's staging
    folder), so even a system temporary folder that cannot be written does not matter."""
    import tempfile

    from dtviewer.core.usd import write_usd_sequence

    V, F = cylinder(8, 6)
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("")
    monkeypatch.setattr(tempfile, "tempdir", str(blocked))
    out = tmp_path / "out"
    path = write_usd_sequence(out / "s.usdc", F, np.stack([V, bend_twist(V, 0.3, 0.2)]), ["a", "b"])
    assert sorted(p.name for p in out.iterdir()) == ["s.usdc"]        # nothing else left beside it
    from pxr import Usd

    assert Usd.Stage.Open(str(path)).GetEndTimeCode() == 1


@pytest.mark.parametrize("fmt, frames", [("usd", 10_000), ("glb", 2_000)])
def test_many_frames_keep_one_sample_or_key_per_frame_in_order(tmp_path, fmt, frames):
    from dtviewer.core.export import export_sequence, read_glb
    from dtviewer.core.progress import run

    V, F = cylinder(6, 4)
    rng = np.random.default_rng(5)
    X = V[None] + rng.normal(scale=1e-2, size=(frames,) + V.shape)
    (path,) = run(export_sequence(tmp_path, X, F, [f"p{i:05d}" for i in range(frames)], fmt, reference=V, fps=24))
    if fmt == "usd":
        from pxr import Usd, UsdGeom

        stage = Usd.Stage.Open(str(path))
        points = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh")).GetPointsAttr()
        assert points.GetTimeSamples() == list(range(frames)) and stage.GetEndTimeCode() == frames - 1
        for i in (0, 1, frames // 2, frames - 1):
            np.testing.assert_array_equal(np.asarray(points.Get(i)), X[i].astype(np.float32))
    else:
        g = read_glb(path)
        assert len(g.targets) == frames and (np.diff(g.times) > 0).all()
        np.testing.assert_array_equal(g.times, (np.arange(frames) / 24.0).astype(np.float32))
        np.testing.assert_array_equal(g.weights, np.eye(frames, dtype=np.float32))
        for i in (0, frames - 1):
            assert (np.abs(g.frames()[i] - X[i]) <= 2.0 ** -24 * np.abs(X[i] - V.astype(np.float32)) + 1e-300).all()


def test_usd_blendshape_normal_offsets_cover_the_vertices_that_turn_without_moving(tmp_path):
    """A blend shape stored sparse listed only the vertices it moves, and its normalOffsets only
    theirs: the ring of vertices around a local shape (a smile), whose normals turn though they do
    not move, kept the neutral's normals in the blendshapes variant (a shading seam)."""
    from pxr import Usd, UsdSkel

    from dtviewer.core.meshio import VertexNormals
    from dtviewer.core.usd import BlendShapes, write_usd_sequence

    V, F = cylinder(12, 10)
    B = np.zeros((2,) + V.shape)
    local = np.flatnonzero((np.abs(V[:, 0] - 1.0) < 0.25) & (V[:, 1] > 0.1))       # a patch of the tube
    assert 0 < len(local) < len(V) // 4
    B[0, local] = 0.2 * V[local] * [0.0, 1.0, 1.0]                                  # pushed outwards
    B[1] = bend_twist(V, 0.3, 0.2) - V                                               # every vertex
    W = np.eye(2)
    frames = V[None] + np.einsum("fk,knc->fnc", W, B)
    path = write_usd_sequence(tmp_path / "rig.usda", F, frames, ["smile", "bend"], reference=V, normals=True,
                              blendshapes=BlendShapes(V, B, ["smile", "bend"], W))
    stage = Usd.Stage.Open(str(path))
    root = stage.GetDefaultPrim()
    root.GetVariantSets().GetVariantSet("deformation").SetVariantSelection("blendshapes")
    mesh = root.GetChild("Mesh")
    n0 = np.asarray(mesh.GetAttribute("normals").Get(), np.float64)
    normals = VertexNormals(F, len(V))
    for k, name in enumerate(["smile", "bend"]):
        shape = UsdSkel.BlendShape(mesh.GetChild(name))
        offsets = np.asarray(shape.GetNormalOffsetsAttr().Get(), np.float64)
        idx = shape.GetPointIndicesAttr().Get()
        idx = np.arange(len(V)) if idx is None else np.asarray(idx)
        assert len(idx) == len(offsets) == len(shape.GetOffsetsAttr().Get())
        got = n0.copy()
        got[idx] += offsets                                       # UsdSkel's rule, weight 1
        want = normals(V + B[k])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    assert UsdSkel.BlendShape(mesh.GetChild("smile")).GetPointIndicesAttr().HasAuthoredValue()   # still sparse


def test_a_fit_error_with_nan_is_refused_before_the_rig_export_writes(tmp_path):
    """The rig export checked the weights and meshes but not the fit error: a NaN was written into
    fit-error.csv as the text 'nan' (with a complete manifest), which a spreadsheet takes as text."""
    from dtviewer.core.atomic import OutputError
    from dtviewer.core.progress import run
    from dtviewer.core.rig_export import export_rig_sequence
    from dtviewer.core.subspace import TargetBasis

    V, F = cylinder(8, 6)
    rig = TargetBasis(V, np.stack([bend_twist(V, 0.3, 0.0) - V]), ["bend"])
    W = np.array([[0.5], [1.0]])
    frames = V[None] + W[:, :, None, None].sum(1) * rig.basis[0][None]
    with pytest.raises(OutputError, match="fit-error.csv: the fit error.*NaN"):
        run(export_rig_sequence(tmp_path / "out", F, rig, W, frames, ["a", "b"], "obj",
                                fit_error=(np.array([0.1, np.nan]), np.array([0.2, 0.3]))))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("fmt", ["usda", "usd", "glb"])
def test_a_frame_name_holding_nul_is_kept_whole_in_every_output(tmp_path, fmt):
    """An .npz's names may hold NUL ('a\\0b'); USD's C strings end at it and stored 'a', so two
    frames 'a\\0b' and 'a\\0c' both came out as 'a'. NUL becomes U+FFFD, as in the manifest."""
    from pxr import Usd

    V, F = cylinder(8, 6)
    write_obj(tmp_path / "ref.obj", V, F)
    names = ["a\x00b", "a\x00c", "new\nline", 'q"uote\\', "emoji \U0001F600"]
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.1 * k, 0.0) for k in range(1, 6)]),
             names=np.asarray(names))
    out = tmp_path / "out"
    assert main(["transfer", "--source", str(tmp_path / "ref.obj"), "--target", str(tmp_path / "ref.obj"),
                 "--poses", str(tmp_path / "poses.npz"), "-o", str(out), "--format", fmt, "-q"]) == 0
    want = [n.replace("\x00", REPLACEMENT) for n in names]
    assert [f["name"] for f in strict_json((out / "manifest.json").read_bytes())["frames"]] == want
    if fmt == "glb":
        assert strict_json(glb_json_bytes(out / "sequence.glb"))["meshes"][0]["extras"]["targetNames"] == want
    else:
        path = out / ("sequence.usda" if fmt == "usda" else "sequence.usdc")
        stage = Usd.Stage.Open(str(path))
        mesh = stage.GetDefaultPrim().GetChild("Mesh")
        assert list(mesh.GetAttribute("dtviewer:frameNames").Get()) == want


def test_read_glb_refuses_an_interleaved_buffer_view_instead_of_misreading_it(tmp_path):
    """read_glb read every accessor as tightly packed: a GLB from another tool with interleaved
    attributes (byteStride) gave wrong vertices without a word."""
    from dtviewer.core.export import ExportError, read_glb, write_glb_sequence

    V, F = cylinder(8, 6)
    path = write_glb_sequence(tmp_path / "s.glb", V, F, V[None], ["a"])
    data = bytearray(path.read_bytes())
    (n,) = struct.unpack("<I", data[12:16])
    doc = json.loads(data[20:20 + n])
    doc["bufferViews"][doc["accessors"][0]["bufferView"]]["byteStride"] = 24
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    body = bytes(data[:12]) + struct.pack("<I", len(text)) + b"JSON" + text + bytes(data[20 + n:])
    path.write_bytes(body[:8] + struct.pack("<I", len(body)) + body[12:])
    with pytest.raises(ExportError, match="interleaved"):
        read_glb(path)


# ---------------------------------------------------------------------------
# a USD export stopped at random points keeps the folder's promise and leaves nothing behind


@pytest.mark.skipif(not hasattr(__import__("signal"), "SIGKILL"), reason="POSIX signals")
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_usd_export_stopped_at_random_points_leaves_the_previous_export_or_the_new_one(tmp_path, seed):
    import shutil
    import signal
    import subprocess
    import sys
    import time

    from pxr import Usd, UsdGeom

    V, F = cylinder(40, 60)
    write_obj(tmp_path / "src.obj", V, F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.02 * k, 0.01 * k) for k in range(1, 61)]))
    system_tmp = tmp_path / "system-tmp"
    system_tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(system_tmp), "DTVIEWER_STATE_DIR": str(tmp_path / "state")}
    cmd = [sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "src.obj"), "--target",
           str(tmp_path / "src.obj"), "--poses", str(tmp_path / "poses.npz"), "--format", "usd", "--normals",
           "-q", "-o"]
    t0 = time.perf_counter()
    assert subprocess.run(cmd + [str(tmp_path / "ref")], env=env, capture_output=True).returncode == 0
    seconds = time.perf_counter() - t0
    out = tmp_path / "out"
    rng = np.random.default_rng(seed)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        shutil.rmtree(out, ignore_errors=True)
        proc = subprocess.Popen(cmd + [str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(float(rng.uniform(0.3, 1.0)) * seconds)
        proc.send_signal(sig)
        proc.communicate(timeout=120)
        if (out / "manifest.json").exists():          # the export is complete: every frame there
            stage = Usd.Stage.Open(str(out / "sequence.usdc"))
            points = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("Mesh")).GetPointsAttr()
            assert points.GetTimeSamples() == list(range(60))
        else:
            assert not (out / "sequence.usdc").exists()
        assert list(system_tmp.iterdir()) == []        # nothing in the system's temporary folder
        if sig == signal.SIGTERM and out.exists():
            assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    again = subprocess.run(cmd + [str(out), "--force"], env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr       # a rerun after kill -9 finishes and cleans up
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "sequence.usdc"]


def test_every_manifest_lists_exactly_the_files_of_its_folder_and_the_frames_in_order(quad_scene):
    """What a pipeline reads the manifest for: the frames 1..N in the poses' order, each with its
    file, and ``files`` naming every file of the export (the folder holds nothing else)."""
    single = {"npz": "sequence.npz", "glb": "sequence.glb", "usda": "sequence.usda"}
    for fmt, folder in quad_scene["out"].items():
        manifest = strict_json((folder / "manifest.json").read_bytes())
        assert manifest["format"] == "dtviewer-transfer" and manifest["output_format"] == fmt
        assert manifest["fps"] == 30.0 and manifest["frame_range"] == [0, len(quad_scene["frames"]) - 1]
        frames = manifest["frames"]
        assert [f["frame"] for f in frames] == list(range(1, len(frames) + 1))
        assert [f["index"] for f in frames] == list(range(len(frames)))
        assert [f["name"] for f in frames] == quad_scene["names"]
        outputs = [f["output"] for f in frames]
        if fmt in single:
            assert outputs == [single[fmt]] * len(frames)
        else:
            assert outputs == [f"bend_{k}.{fmt}" for k in range(1, 5)]
        assert sorted(manifest["files"]) == sorted(set(outputs))
        assert sorted(p.name for p in folder.iterdir()) == sorted(set(outputs) | {"manifest.json"})


@pytest.mark.parametrize("fmt", ["obj", "glb", "usd"])
def test_a_vertex_no_face_uses_does_not_hide_the_float32_rounding_of_the_mesh(tmp_path, fmt):
    """The precision warning measured the frames' bounding box over every vertex: a mesh 2 units
    across at x = 1e6 (rounded by 1 % of its size) with a stray vertex left at the origin was a
    'mesh' 1e6 across, and the export said nothing."""
    import warnings

    from dtviewer.core.errors import DtviewerWarning
    from dtviewer.core.export import export_sequence
    from dtviewer.core.progress import run

    V, F = cylinder(8, 6)
    far = np.vstack([V + [1e6, 0.0, 0.0], [[0.0, 0.0, 0.0]]])
    frames = np.stack([far, far + [0.5, 0.0, 0.0]])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_sequence(tmp_path, frames, F, ["a", "b"], fmt, reference=far))
    assert [w.category for w in caught if "stores float32" in str(w.message)] == [DtviewerWarning]


def test_faces_that_do_not_index_the_vertices_are_refused_before_writing(tmp_path):
    from dtviewer.core.export import ExportError, export_sequence
    from dtviewer.core.progress import run

    V, F = cylinder(8, 6)
    bad = F.copy()
    bad[3, 1] = len(V)
    with pytest.raises(ExportError, match="indexing the"):
        run(export_sequence(tmp_path / "out", V[None], bad, ["a"], "obj"))
    assert not (tmp_path / "out").exists()
