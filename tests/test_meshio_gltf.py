"""glTF/GLB scenes read as one mesh: several meshes joined in the file's node order with their node
transforms (and the user told), quantized positions scaled back, a per-frame export as poses."""

from __future__ import annotations

import json
import struct
import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import MeshWarning, load_mesh, load_poses
from meshes import cylinder, grid, rotation
from test_export import issues, validate


def _pad(b: bytes, fill: bytes = b"\0") -> bytes:
    return b + fill * ((-len(b)) % 4)


def make_glb(path, parts, nodes, roots, *, positions="float", extensions=()):
    """A GLB of ``parts`` [(V, F)] (mesh i = part i) placed by ``nodes`` (glTF node dicts)."""
    binary, views, accessors, meshes = b"", [], [], []
    for V, F in parts:
        V = np.asarray(V)
        idx = np.asarray(F, "<u4").tobytes()
        views.append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(idx),
                      "target": 34963})
        accessors.append({"bufferView": len(views) - 1, "componentType": 5125, "count": int(np.size(F)),
                          "type": "SCALAR"})
        binary = _pad(binary + idx)
        if positions == "float":
            raw, ctype, norm = V.astype("<f4"), 5126, False
        else:                                           # normalized integers, 4 components per row
            ctype, scale, dt = {"i16": (5122, 32767, "<i2"), "u16": (5123, 65535, "<u2"),
                                "i8": (5120, 127, "i1")}[positions]
            raw = np.zeros((len(V), 4), dt)
            raw[:, :3] = np.round(V * scale)
            norm = True
        q = raw[:, :3]
        views.append({"buffer": 0, "byteOffset": len(binary), "byteLength": raw.nbytes,
                      "byteStride": raw.strides[0], "target": 34962})
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": len(V), "type": "VEC3",
               "min": q.min(0).tolist(), "max": q.max(0).tolist()}
        if norm:
            acc["normalized"] = True
            acc["min"], acc["max"] = [int(x) for x in q.min(0)], [int(x) for x in q.max(0)]
        else:
            acc["min"], acc["max"] = [float(x) for x in q.min(0)], [float(x) for x in q.max(0)]
        accessors.append(acc)
        binary = _pad(binary + raw.tobytes())
        meshes.append({"primitives": [{"attributes": {"POSITION": len(accessors) - 1},
                                       "indices": len(accessors) - 2, "mode": 4}]})
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": roots}], "nodes": nodes,
           "meshes": meshes, "buffers": [{"byteLength": len(binary)}], "bufferViews": views,
           "accessors": accessors}
    if extensions:
        doc["extensionsUsed"] = doc["extensionsRequired"] = list(extensions)
    js = _pad(json.dumps(doc).encode(), b" ")
    body = struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(binary), b"BIN\0") + binary
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return path


def trs(t=(0, 0, 0), axis=(0, 0, 1), angle=0.0, s=(1, 1, 1)):
    """(glTF node fields, 4x4 matrix) of translation @ rotation @ scale."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    quat = [*(np.sin(angle / 2) * axis), np.cos(angle / 2)]
    M = np.eye(4)
    M[:3, :3] = rotation(axis, angle) @ np.diag(s)
    M[:3, 3] = t
    return {"translation": list(map(float, t)), "rotation": list(map(float, quat)),
            "scale": list(map(float, s))}, M


def apply(M, V):
    return np.asarray(V, float).astype(np.float32).astype(float) @ M[:3, :3].T + M[:3, 3]


def test_scene_meshes_joined_in_node_order_with_transforms(tmp_path):
    (Va, Fa), (Vb, Fb), (Vc, Fc) = cylinder(8, 4), grid(3, 2), cylinder(6, 3, radius=0.1)
    na, Ma = trs(t=(5.0, 0, 0), axis=(0, 0, 1), angle=0.5)
    nb, Mb = trs(t=(0, 2.0, -1), axis=(1, 1, 0), angle=1.1, s=(2, 2, 2))
    nc, Mc = trs(t=(0.5, 0, 0), axis=(0, 1, 0), angle=-0.7, s=(1, 0.5, 1))
    nodes = [{"name": "body", "mesh": 0, **na, "children": [2]},      # node 2 is a child of node 0
             {"name": "hat", "mesh": 1, **nb},
             {"name": "tail", "mesh": 2, **nc}]
    p = make_glb(tmp_path / "scene.glb", [(Va, Fa), (Vb, Fb), (Vc, Fc)], nodes, [0, 1])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = load_mesh(p)
    # depth first in the file's order: body, its child tail, then hat
    want = np.concatenate([apply(Ma, Va), apply(Ma @ Mc, Vc), apply(Mb, Vb)])
    np.testing.assert_allclose(m.vertices, want, rtol=0, atol=1e-9)
    na_, nc_ = len(Va), len(Vc)
    np.testing.assert_array_equal(m.faces, np.concatenate([Fa, Fc + na_, Fb + na_ + nc_]))
    joined = [str(w.message) for w in caught if issubclass(w.category, MeshWarning) and "joined" in str(w.message)]
    assert len(joined) == 1 and "3 meshes" in joined[0] and "body, tail, hat" in joined[0]
    assert any("joined" in n for n in m.notes)


def test_single_mesh_scene_is_not_reported_as_joined(tmp_path):
    V, F = cylinder(8, 4)
    node, M = trs(t=(1e3, 0, 0))
    p = make_glb(tmp_path / "one.glb", [(V, F)], [{"mesh": 0, **node}], [0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = load_mesh(p)
    np.testing.assert_allclose(m.vertices, apply(M, V), rtol=0, atol=1e-9)
    assert not [w for w in caught if "joined" in str(w.message)]


@pytest.mark.parametrize("kind,scale", [("i16", 32767), ("u16", 65535), ("i8", 127)])
def test_quantized_positions_are_scaled_back(tmp_path, kind, scale):
    V, F = cylinder(8, 4, radius=0.3, length=0.9)
    V = V - V.min(0) if kind == "u16" else V          # unsigned: [0, 1]
    node, M = trs(t=(0.25, -2.0, 1.0), s=(4.0, 4.0, 4.0))   # the node scale undoes the quantization
    p = make_glb(tmp_path / f"{kind}.glb", [(V, F)], [{"mesh": 0, **node}], [0], positions=kind,
                 extensions=["KHR_mesh_quantization"])
    report = validate([p])[p]
    assert report["issues"]["numErrors"] == 0, issues(report)
    q = np.round(V * scale) / scale
    np.testing.assert_allclose(load_mesh(p).vertices, q @ M[:3, :3].T + M[:3, 3], rtol=0, atol=1e-12)


def test_per_frame_scene_export_is_a_pose_sequence(tmp_path):
    """Each frame exported as its own multi-mesh GLB keeps the reference's vertex order."""
    (Va, Fa), (Vb, Fb) = cylinder(8, 4), grid(3, 2)
    nodes = lambda t: [{"name": "a", "mesh": 0, **trs(t=(t, 0, 0))[0]}, {"name": "b", "mesh": 1}]
    ref = load_mesh(make_glb(tmp_path / "ref.glb", [(Va, Fa), (Vb, Fb)], nodes(0.0), [0, 1]))
    shift = np.array([0.0, 0.0, 0.5])
    make_glb(tmp_path / "f1.glb", [(Va + shift, Fa), (Vb, Fb)], nodes(1.0), [0, 1])
    seq = load_poses([tmp_path / "f1.glb"], ref)
    want = ref.vertices.copy()
    want[:len(Va)] = (Va + shift).astype(np.float32) + [1.0, 0, 0]
    np.testing.assert_allclose(seq.vertices[0], want, rtol=0, atol=1e-9)


def test_poses_do_not_repeat_the_references_join_warning(tmp_path):
    (Va, Fa), (Vb, Fb) = cylinder(8, 4), grid(3, 2)
    nodes = [{"name": "a", "mesh": 0}, {"name": "b", "mesh": 1}]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ref = load_mesh(make_glb(tmp_path / "ref.glb", [(Va, Fa), (Vb, Fb)], nodes, [0, 1]))
        paths = [make_glb(tmp_path / f"f{i}.glb", [(Va + i, Fa), (Vb, Fb)], nodes, [0, 1]) for i in range(3)]
        seq = load_poses(paths, ref)
    joined = [str(w.message) for w in caught if "joined" in str(w.message)]
    assert len(joined) == 1 and joined[0].startswith(str(tmp_path / "ref.glb"))
    assert seq.vertices.shape == (3, len(Va) + len(Vb), 3)
    # a pose joined differently from its reference is still reported
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        odd = make_glb(tmp_path / "odd.glb", [(Va, Fa), (Vb, Fb)], [{"name": "x", "mesh": 0}, {"name": "b", "mesh": 1}],
                       [0, 1])
        load_poses([odd], ref)
    assert [w for w in caught if "joined" in str(w.message) and "odd.glb" in str(w.message)]


def test_what_is_not_read_is_said(tmp_path):
    """Morph targets (an exported animation), skins and node animations are not read: the user is told
    that the base shape / bind pose / static placement is what was read."""
    from dtviewer.core import export
    from dtviewer.core.progress import run

    V, F = cylinder(8, 4)
    frames = np.stack([V, V + [0.0, 0.1, 0.0]])
    run(export.export_sequence(tmp_path / "anim", frames, F, ["a", "b"], "glb"))
    with pytest.warns(MeshWarning, match=r"2 morph target\(s\).*export one file per\s+frame"):
        m = load_mesh(tmp_path / "anim" / "sequence.glb")
    np.testing.assert_allclose(m.vertices, V.astype(np.float32), rtol=0, atol=0)
    p = make_glb(tmp_path / "skinned.glb", [(V, F)], [{"name": "body", "mesh": 0, "skin": 0}], [0])
    with pytest.warns(MeshWarning, match="body is skinned: the mesh is read in its bind pose"):
        load_mesh(p)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_mesh(make_glb(tmp_path / "plain.glb", [(V, F)], [{"name": "body", "mesh": 0}], [0]))
    assert not [w for w in caught if issubclass(w.category, MeshWarning)]


@pytest.mark.parametrize("ext", ["KHR_draco_mesh_compression", "EXT_meshopt_compression"])
def test_compressed_meshes_are_refused_not_read_as_zeros(tmp_path, ext):
    from dtviewer.core.meshio import MeshError

    V, F = cylinder(8, 4)
    p = make_glb(tmp_path / "c.glb", [(V, F)], [{"mesh": 0}], [0], extensions=[ext])
    data = p.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    for acc in doc["accessors"]:                    # as a compressed file has it: no data of its own
        acc.pop("bufferView")
    doc["meshes"][0]["primitives"][0]["extensions"] = {ext: {"bufferView": 0, "attributes": {"POSITION": 0}}}
    js = _pad(json.dumps(doc).encode(), b" ")
    body = struct.pack("<I4s", len(js), b"JSON") + js + data[20 + n:]
    p.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    with pytest.raises(MeshError, match=f"compressed \\({ext}\\).*export the glTF without mesh compression"):
        load_mesh(p)


def _sparse_gltf(path, V, F, substitutions, *, base=True, index_type=5125, indices=None):
    """A .gltf of one mesh whose POSITION accessor holds ``V`` (``base``; else no buffer view:
    zeros) with the sparse ``substitutions`` {vertex: position} on top (at ``indices`` if given)."""
    import base64

    at = np.asarray(sorted(substitutions) if indices is None else indices,
                    {5121: "<u1", 5123: "<u2", 5125: "<u4"}[index_type])
    values = np.asarray([substitutions[int(k)] for k in at], "<f4")
    chunks = [np.asarray(F, "<u4").tobytes(), np.asarray(V, "<f4").tobytes() if base else b"",
              at.tobytes(), values.tobytes()]
    views, blob = [], b""
    for c in chunks:
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(c)})
        blob = _pad(blob + c)
    seen = np.asarray(V if base else np.zeros_like(V), np.float64).copy()
    inside = at.astype(int) < len(V)                 # (the damaged files' indices may reach past)
    seen[at.astype(int)[inside]] = values[inside]
    position = {"componentType": 5126, "count": len(V), "type": "VEC3", "min": seen.min(0).tolist(),
                "max": seen.max(0).tolist(),
                "sparse": {"count": len(at), "indices": {"bufferView": 2, "componentType": index_type},
                           "values": {"bufferView": 3}}}
    if base:
        position["bufferView"] = 1
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4}]}],
           "buffers": [{"byteLength": len(blob),
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
           "bufferViews": views,
           "accessors": [{"bufferView": 0, "componentType": 5125, "count": int(np.size(F)), "type": "SCALAR"},
                         position]}
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("base", [True, False], ids=["on-a-buffer-view", "on-zeros"])
@pytest.mark.parametrize("index_type", [5121, 5123, 5125], ids=["u8", "u16", "u32"])
def test_sparse_positions_are_applied(tmp_path, base, index_type):
    # trimesh reads a sparse accessor's base values only: vertex 1 stayed where the base puts it
    V, F = grid(3, 3)
    V = np.asarray(V, np.float32)
    moves = {1: [5.0, 5.0, 5.0], 4: [-1.5, 0.25, 2.0], len(V) - 1: [0.5, 0.5, -3.0]}
    m = load_mesh(_sparse_gltf(tmp_path / "m.gltf", V, F, moves, base=base, index_type=index_type))
    want = (V if base else np.zeros_like(V)).astype(np.float64)
    for k, p in moves.items():
        want[k] = np.float32(p)
    assert np.array_equal(m.vertices, want)
    assert m.faces.tolist() == np.asarray(F).tolist()


def test_sparse_indices_out_of_order_or_range_are_refused(tmp_path):
    from dtviewer.core.meshio import MeshError

    V, F = grid(3, 3)
    for indices in ([4, 1], [1, 1], [1, len(V)]):
        path = _sparse_gltf(tmp_path / "m.gltf", V, F, {k: [1.0, 2.0, 3.0] for k in indices}, indices=indices)
        with pytest.raises(MeshError, match=r"m\.gltf: accessor 1 has sparse indices that are not increasing "
                                            r"indices of its values; the file is truncated or damaged\."):
            load_mesh(path)


@pytest.mark.parametrize("scales, mirrored", [
    ([(-1, 1, 1)], True),                   # a mirror: glTF's front faces are clockwise there
    ([(1, 1, -2)], True),
    ([(-1, 1, 1), (1, -1, 1)], False),      # a mirrored parent of a mirrored child: no mirror
    ([(2, 3, 1)], False),
], ids=["mirror-x", "mirror-z-scaled", "mirror-of-mirror", "plain-scale"])
def test_a_mirroring_node_s_triangles_face_the_way_glTF_says(tmp_path, scales, mirrored):
    V, F = grid(3, 2)
    V = V + np.array([0.0, 0.0, 1.0]) * (V[:, :1] ** 2)        # not flat: normals differ per face
    nodes = [{**trs(s=s)[0], **({"children": [k + 1]} if k + 1 < len(scales) else {"mesh": 0})}
             for k, s in enumerate(scales)]
    m = load_mesh(make_glb(tmp_path / "m.glb", [(V, F)], nodes, [0]))
    M = np.eye(3)
    for s in scales:
        M = M @ np.diag(np.asarray(s, float))
    world = np.asarray(V, np.float32).astype(np.float64) @ M.T
    np.testing.assert_allclose(m.vertices, world, rtol=0, atol=1e-12)
    want = np.asarray(F)[:, [0, 2, 1]] if mirrored else np.asarray(F)
    assert m.faces.tolist() == want.tolist()

    # the front of each read triangle (counter-clockwise) is the mesh's front carried by the node:
    # the normal transforms by det(M) M^-T of the local winding's normal
    def normals(P, T):
        return np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])

    local = normals(np.asarray(V, np.float32).astype(np.float64), np.asarray(F))
    carried = local @ np.linalg.inv(M)                         # M^-T applied to each row
    read = normals(m.vertices, m.faces)
    assert (np.einsum("ij,ij->i", read, carried) > 0).all()
