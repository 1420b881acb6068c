"""glTF extensions that change what a file shows are applied or refused, never ignored:
``EXT_mesh_gpu_instancing`` (each instance a copy of the node's mesh, placed by its transform and then
the node's; the copies one after another in the instances' order, the node's children after them),
``KHR_mesh_quantization`` (integer positions, normalized or not, scaled back and placed by the
node's dequantizing transform, also when the file requires other extensions), compressed meshes
refused, any other required extension refused naming it, and extensions that change nothing read
(texture transforms, materials, lights) read as if absent."""

from __future__ import annotations

import json
import struct
import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, MeshWarning, load_mesh
from meshes import cylinder, grid
from test_export import issues, validate
from test_meshio_gltf import trs


class Doc:
    """A GLB under construction: arrays become accessors of one buffer."""

    def __init__(self):
        self.binary = b""
        self.doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
                    "buffers": [{"byteLength": 0}], "bufferViews": [], "accessors": []}

    def accessor(self, a, ctype, kind, normalized=False, target=None, minmax=False):
        a = np.ascontiguousarray(a)
        view = {"buffer": 0, "byteOffset": len(self.binary), "byteLength": a.nbytes}
        if target:
            view["target"] = target
        self.doc["bufferViews"].append(view)
        self.binary += a.tobytes() + b"\0" * ((-a.nbytes) % 4)
        acc = {"bufferView": len(self.doc["bufferViews"]) - 1, "componentType": ctype,
               "count": int(len(a) if a.ndim > 1 else a.size), "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax:
            num = float if a.dtype.kind == "f" else int
            acc["min"], acc["max"] = [num(x) for x in a.min(0)], [num(x) for x in a.max(0)]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def mesh(self, *prims, positions="float"):
        """A mesh of the primitives ``(V, F)``; positions float32, or ``"i16"`` normalized, or
        ``"i16-plain"`` (integers, not normalized), as KHR_mesh_quantization allows."""
        out = []
        for V, F in prims:
            idx = self.accessor(np.asarray(F, "<u4").reshape(-1), 5125, "SCALAR", target=34963)
            if positions == "float":
                pos = self.accessor(np.asarray(V, "<f4"), 5126, "VEC3", target=34962, minmax=True)
            else:
                q = np.zeros((len(V), 4), "<i2")     # 4 components a row: rows 4-byte aligned
                q[:, :3] = np.round(V * 32767) if positions == "i16" else V
                view_start = len(self.binary)
                pos = self.accessor(q, 5122, "VEC3", normalized=positions == "i16", target=34962)
                self.doc["bufferViews"][-1]["byteStride"] = 8
                acc = self.doc["accessors"][pos]
                acc["min"], acc["max"] = [int(x) for x in q[:, :3].min(0)], [int(x) for x in q[:, :3].max(0)]
                assert view_start % 4 == 0
            out.append({"attributes": {"POSITION": pos}, "indices": idx, "mode": 4})
        self.doc["meshes"].append({"primitives": out})
        return len(self.doc["meshes"]) - 1

    def write(self, path, roots, extensions_used=(), required=()):
        self.doc["scenes"][0]["nodes"] = list(roots)
        self.doc["buffers"][0]["byteLength"] = len(self.binary)
        if extensions_used or required:
            self.doc["extensionsUsed"] = sorted(set(extensions_used) | set(required))
        if required:
            self.doc["extensionsRequired"] = list(required)
        js = json.dumps(self.doc).encode()
        js += b" " * ((-len(js)) % 4)
        body = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(self.binary), b"BIN\0") + self.binary
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
        return path


def f32(V):
    return np.asarray(V, float).astype(np.float32).astype(float)


def quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return [*(np.sin(angle / 2) * axis), np.cos(angle / 2)]


def load(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = load_mesh(path)
    return m, [str(w.message) for w in caught if issubclass(w.category, MeshWarning)]


#: three instances: translated, rotated and scaled, the last one mirrored (a negative scale)
T3 = np.array([[0.0, 0, 0], [3.0, 0, 0], [0, 2.5, -1.0]], np.float32)
R3 = np.array([quat((0, 0, 1), 0.0), quat((0, 0, 1), 0.7), quat((1, 1, 0), -1.2)], np.float32)
S3 = np.array([[1.0, 1, 1], [0.5, 2.0, 1.0], [-1.0, 1.5, 1.5]], np.float32)


def _instanced(tmp_path, *, required, rotation="float", children=False, prims=1):
    (Va, Fa), (Vb, Fb), (Vc, Fc) = cylinder(8, 4), grid(3, 2), cylinder(5, 2, radius=0.2)
    d = Doc()
    mesh = d.mesh(*[(Va, Fa), (Vb, Fb)][:prims])
    other = d.mesh((Vc, Fc))
    attrs = {"TRANSLATION": d.accessor(T3, 5126, "VEC3")}
    if rotation == "float":
        attrs["ROTATION"] = d.accessor(R3, 5126, "VEC4")
        R = R3.astype(float)
    else:                                          # quantized rotations (normalized shorts)
        Rq = np.round(R3.astype(float) * 32767).astype("<i2")
        attrs["ROTATION"] = d.accessor(Rq, 5122, "VEC4", normalized=True)
        R = Rq / 32767.0
    attrs["SCALE"] = d.accessor(S3, 5126, "VEC3")
    node, M = trs(t=(1.0, -2.0, 0.5), axis=(0, 1, 0), angle=0.4, s=(2, 2, 2))
    nodes = [{"name": "grove", "mesh": mesh, **node, "extensions": {"EXT_mesh_gpu_instancing": {"attributes": attrs}}},
             {"name": "rock", "mesh": other}]
    if children:
        nodes[0]["children"] = [2]
        nodes.append({"name": "nest", "mesh": other, "translation": [0.0, 0.0, 4.0]})
    d.doc["nodes"] = nodes
    p = d.write(tmp_path / "inst.glb", [0, 1], extensions_used=["EXT_mesh_gpu_instancing"],
                required=["EXT_mesh_gpu_instancing"] if required else ())
    copies = []
    for t, q, s in zip(T3.astype(float), R, S3.astype(float)):
        copies.append(M @ trs(t=t)[1] @ _rotation4(q) @ np.diag([*s, 1.0]))     # T R S, then the node's
    parts = [(Va, Fa), (Vb, Fb)][:prims]
    return p, M, copies, parts, (Vc, Fc)


def _rotation4(q):
    """4x4 of a quaternion x y z w, as glTF defines it (not normalized: as stored)."""
    x, y, z, w = q
    R = np.eye(4)
    R[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    return R


def _want(copies, parts, tail):
    """Vertices and faces: each copy's primitives in order, then ``tail`` [(matrix, (V, F))]."""
    vs, fs, off = [], [], 0
    for C in copies:
        for V, F in parts:
            vs.append(f32(V) @ C[:3, :3].T + C[:3, 3])
            F = np.asarray(F)
            fs.append((F[:, [0, 2, 1]] if np.linalg.det(C[:3, :3]) < 0 else F) + off)
            off += len(V)
    for C, (V, F) in tail:
        vs.append(f32(V) @ C[:3, :3].T + C[:3, 3])
        fs.append(np.asarray(F) + off)
        off += len(V)
    return np.concatenate(vs), np.concatenate(fs)


@pytest.mark.parametrize("required", [True, False], ids=["required", "optional"])
@pytest.mark.parametrize("rotation", ["float", "i16"])
def test_instances_are_copies_in_the_instances_order(tmp_path, required, rotation):
    p, M, copies, parts, rock = _instanced(tmp_path, required=required, rotation=rotation)
    report = validate([p])[p]
    assert report["issues"]["numErrors"] == 0, issues(report)
    m, said = load(p)
    V, F = _want(copies, parts, [(np.eye(4), rock)])
    np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(m.faces, F)
    assert np.linalg.det(copies[2][:3, :3]) < 0            # the mirrored copy's corners were reversed
    inst = [s for s in said if "EXT_mesh_gpu_instancing" in s]
    assert inst == [f"{p}: its node 'grove' (3 instances) is instanced (EXT_mesh_gpu_instancing): each instance "
                    "was read as a copy of the mesh placed by the instance's transform and then the node's, the "
                    "copies one after another in the instances' order"]
    joined = [s for s in said if "joined" in s]
    assert len(joined) == 1 and ("grove (instance 1 of 3), grove (instance 2 of 3), grove (instance 3 of 3), "
                                 "rock") in joined[0]


def test_an_instanced_node_s_primitives_go_copy_by_copy_and_its_children_after(tmp_path):
    p, M, copies, parts, rock = _instanced(tmp_path, required=True, children=True, prims=2)
    m, _ = load(p)
    nest = M @ trs(t=(0, 0, 4.0))[1]                      # a child: placed by the node, not instanced
    V, F = _want(copies, parts, [(nest, rock), (np.eye(4), rock)])
    np.testing.assert_allclose(m.vertices, V, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(m.faces, F)


def test_instances_of_a_mesh_this_reader_leaves_are_refused(tmp_path):
    p, *_ = _instanced(tmp_path, required=True)
    data = p.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    doc["meshes"][1]["primitives"][0]["mode"] = 5          # triangle strips: left to trimesh, one copy
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<I4s", len(js), b"JSON") + js + data[20 + n:]
    p.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    with pytest.raises(MeshError, match=r"inst\.glb: node 'grove' is instanced \(EXT_mesh_gpu_instancing\).*"
                                        r"export with the instances realized"):
        load_mesh(p)


def _one(tmp_path, name, *, positions="float", node=None, required=(), used=()):
    V, F = cylinder(8, 4, radius=0.3, length=0.9)
    d = Doc()
    d.mesh((V, F), positions=positions)
    d.doc["nodes"] = [{"mesh": 0, **(node or {})}]
    return d.write(tmp_path / name, [0], extensions_used=used, required=required), V, F


@pytest.mark.parametrize("ext", ["KHR_texture_transform", "KHR_materials_emissive_strength", "KHR_lights_punctual"])
def test_required_extensions_that_change_nothing_read_are_read(tmp_path, ext):
    plain, V, F = _one(tmp_path, "plain.glb")
    p, _, _ = _one(tmp_path, "ext.glb", required=[ext])
    a, b = load_mesh(plain), load_mesh(p)
    np.testing.assert_array_equal(a.vertices, f32(V))
    np.testing.assert_array_equal(b.vertices, a.vertices)
    np.testing.assert_array_equal(b.faces, F)


@pytest.mark.parametrize("ext", ["KHR_node_visibility", "EXT_made_up"])
def test_other_required_extensions_are_refused_naming_them(tmp_path, ext):
    p, _, _ = _one(tmp_path, "x.glb", required=[ext, "KHR_texture_transform"])
    with pytest.raises(MeshError) as info:
        load_mesh(p)
    assert str(info.value) == (f"{p}: requires the glTF extension {ext}, which dtviewer does not read (it may change "
                               "the meshes' shape or placement, so reading without it could be silently wrong); "
                               "export the glTF without it.")


@pytest.mark.parametrize("positions,scale", [("i16", 4.0), ("i16-plain", 4.0 / 32767)])
@pytest.mark.parametrize("also", [(), ("KHR_texture_transform",)], ids=["alone", "with-texture-transform"])
def test_quantized_positions_with_a_dequantizing_node_read_correctly(tmp_path, positions, scale, also):
    V, F = cylinder(8, 4, radius=0.3, length=0.9)
    q = np.round(V * 32767)                                  # the stored integers, either way
    node, M = trs(t=(0.25, -2.0, 1.0), s=(scale, scale, scale))
    d = Doc()
    d.mesh((V if positions == "i16" else q, F), positions=positions)    # plain: the integers as they are
    d.doc["nodes"] = [{"mesh": 0, **node}]
    p = d.write(tmp_path / "q.glb", [0], required=["KHR_mesh_quantization", *also])
    report = validate([p])[p]
    assert report["issues"]["numErrors"] == 0, issues(report)
    stored = q / 32767 if positions == "i16" else q
    np.testing.assert_allclose(load_mesh(p).vertices, stored @ M[:3, :3].T + M[:3, 3], rtol=0, atol=1e-12)


@pytest.mark.parametrize("ext", ["KHR_meshopt_compression", "EXT_meshopt_compression", "KHR_draco_mesh_compression"])
@pytest.mark.parametrize("required", [True, False], ids=["required", "used"])
def test_compressed_meshes_are_refused_naming_the_compression(tmp_path, ext, required):
    p, _, _ = _one(tmp_path, "c.glb", used=[ext], required=[ext] if required else ())
    with pytest.raises(MeshError) as info:
        load_mesh(p)
    assert str(info.value) == (f"{p}: its meshes are compressed ({ext}), which dtviewer does not decode; export the "
                               "glTF without mesh compression.")


@pytest.mark.parametrize("damage", ["counts", "no-accessor", "no-attributes"])
def test_damaged_instances_are_refused_not_read_as_one_copy(tmp_path, damage):
    p, *_ = _instanced(tmp_path, required=False)
    data = p.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    ext = doc["nodes"][0]["extensions"]["EXT_mesh_gpu_instancing"]
    if damage == "counts":
        doc["accessors"][ext["attributes"]["SCALE"]]["count"] = 2
    elif damage == "no-accessor":
        ext["attributes"]["ROTATION"] = 99
    else:
        del ext["attributes"]
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<I4s", len(js), b"JSON") + js + data[20 + n:]
    p.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    what = "of different counts [2, 3]" if damage == "counts" else "that are not accessors of instances"
    with pytest.raises(MeshError) as info:
        load_mesh(p)
    assert str(info.value) == (f"{p}: node 'grove' has instance attributes (EXT_mesh_gpu_instancing) {what}; the "
                               "file is damaged.")
