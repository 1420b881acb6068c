"""OBJ objects (``o``), smoothing groups (``s``) and line and point elements (``l``, ``p``) of a
target file, carried to OBJ outputs as the target has them and warned about, one line per kind, by
the formats that do not hold them (before, they were dropped without a word: a Blender file of two
objects came back into Blender as one)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.export import export_sequence
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run

#: two cubes as Blender's OBJ exporter writes them: each ``o`` before its v / vt / vn lines, ``s``
#: and ``usemtl`` before its faces, the second cube's faces by relative indices, a loose edge
#: (``l``) in the first, a point (``p``) in the second
CUBE = [(1, 1, -1), (1, -1, -1), (1, 1, 1), (1, -1, 1), (-1, 1, -1), (-1, -1, -1), (-1, 1, 1), (-1, -1, 1)]
QUADS = [(1, 5, 7, 3), (4, 3, 7, 8), (8, 7, 5, 6), (6, 2, 4, 8), (2, 1, 3, 4), (6, 5, 1, 2)]


def blender_text(second_name: str = "CubeB") -> bytes:
    lines = ["# Blender 4.2.0", "mtllib cubes.mtl", "o CubeA"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in CUBE]
    lines += [f"vt {u / 8:.6f} {u % 3 / 4:.6f}" for u in range(8)]
    lines += ["s 0", "usemtl Material"]
    lines += ["f " + " ".join(f"{a}/{a}" for a in q) for q in QUADS[:3]]
    lines += ["usemtl Red"]
    lines += ["f " + " ".join(f"{a}/{a}" for a in q) for q in QUADS[3:]]
    lines += ["l 1 8", f"o {second_name}"]
    lines += [f"v {x + 4:.6f} {y:.6f} {z:.6f}" for x, y, z in CUBE]
    lines += ["s 1", "usemtl Red"]
    lines += ["f " + " ".join(f"{a - 9}/{a}" for a in q) for q in QUADS[:4]]
    lines += ["s off"]
    lines += ["f " + " ".join(f"{a - 9}/{a}" for a in q) for q in QUADS[4:]]
    lines += ["p -1 -2"]
    return ("\n".join(lines) + "\n").encode()


def structure(data: bytes):
    """An independent reading of an OBJ's structure: ``(objects, elements)``; ``objects`` one
    ``(name, [(triangle, group, smoothing, material), ...])`` per ``o`` line (``None`` first for
    faces before any), triangles fanned from each polygon's first corner with absolute 1-based
    vertex indices (relative ones resolved), the quad ``a b c d`` as ``a b c``, ``c d a``;
    ``elements`` each ``(object name, keyword, absolute vertices)``."""
    objects, elements = [[None, []]], []
    n_v, group, smooth, material = 0, None, None, None
    for line in data.decode().splitlines():
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        key, rest = words[0], line.split(None, 1)[1].strip() if len(words) > 1 else ""
        if key == "v":
            n_v += 1
        elif key == "o":
            objects.append([rest, []])
        elif key == "g":
            group = rest
        elif key == "s":
            smooth = rest
        elif key == "usemtl":
            material = rest
        elif key in ("f", "l", "p"):
            idx = [int(w.split("/")[0]) for w in words[1:]]
            idx = [i if i > 0 else n_v + 1 + i for i in idx]
            if key != "f":
                elements.append((objects[-1][0], key, idx))
            elif len(idx) == 4:
                a, b, c, d = idx
                objects[-1][1] += [((a, b, c), group, smooth, material), ((c, d, a), group, smooth, material)]
            else:
                objects[-1][1] += [(tuple(idx[:1] + idx[k:k + 2]), group, smooth, material)
                                   for k in range(1, len(idx) - 1)]
    if not objects[0][1]:
        objects.pop(0)
    return [tuple(o) for o in objects], elements


def write_target(tmp_path, text: bytes):
    path = tmp_path / "cubes.obj"
    path.write_bytes(text)
    (tmp_path / "cubes.mtl").write_text("newmtl Material\nKd 0.8 0.8 0.8\nnewmtl Red\nKd 1 0 0\n")
    return path


def export_obj(tmp_path, path, out="out"):
    mesh = load_mesh(path, validate=False)
    X = mesh.vertices + 0.25
    run(export_sequence(tmp_path / out, X[None], mesh.faces, ["p1"], "obj", surface=mesh.surface))
    return (tmp_path / out / "p1.obj").read_bytes()


def test_a_blender_file_of_two_objects_comes_out_with_its_objects_faces_and_elements(tmp_path):
    """The output's o lines and the triangles (with their group, smoothing group and material)
    under each are the target's, in order, and its l / p elements are in their objects with the
    same vertices (relative indices resolved: the output's vertices are the target's, in order)."""
    text = blender_text()
    path = write_target(tmp_path, text)
    got = export_obj(tmp_path, path)
    want_objects, want_elements = structure(text)
    got_objects, got_elements = structure(got)
    assert [name for name, _ in got_objects] == ["CubeA", "CubeB"]
    assert got_objects == want_objects
    assert got_elements == want_elements == [("CubeA", "l", [1, 8]), ("CubeB", "p", [16, 15])]
    assert len(want_objects[0][1]) == len(want_objects[1][1]) == 12


def test_the_output_read_back_is_the_same_target_and_exports_the_same_bytes(tmp_path):
    """An output used as a target again holds the same objects, smoothing groups, materials and
    elements, per triangle; its own export's lines after the vertices are the first export's (the output's
    absolute indices read by the bulk reader, the input's relative ones line by line)."""
    path = write_target(tmp_path, blender_text())
    first = export_obj(tmp_path, path, "a")
    a, b = load_mesh(path, validate=False).surface, load_mesh(tmp_path / "a" / "p1.obj", validate=False).surface
    assert (b.objects, b.smoothing, b.materials) == (a.objects, a.smoothing, a.materials)
    for k in ("face_objects", "face_smoothing", "face_materials"):
        assert np.array_equal(getattr(b, k), getattr(a, k)), k
    assert [(kind, v.tolist(), at, o) for kind, v, at, o in b.elements] == \
        [(kind, v.tolist(), at, o) for kind, v, at, o in a.elements] == [("l", [0, 7], 12, 0), ("p", [15, 14], 24, 1)]
    second = export_obj(tmp_path / "a", tmp_path / "a" / "p1.obj", "b")

    def after_vertices(data: bytes) -> list[bytes]:        # the vertices moved by 0.25 once more
        return [line for line in data.split(b"\n") if not line.startswith((b"v ", b"mtllib "))]

    # the one .mtl, named from one folder further down
    assert b"\nmtllib ../../cubes.mtl\n" in second and b"\nmtllib ../cubes.mtl\n" in first
    assert after_vertices(second) == after_vertices(first)


def test_the_bulk_reader_and_the_line_reader_read_the_same_objects_and_smoothing_groups(tmp_path):
    """A plain file of objects (no relative index, no l / p line) is read in bulk; what it gives is
    what the line-by-line reader gives."""
    from dtviewer.core import surface as attributes

    text = (b"o A\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\ns 1\nf 1 2 3\no B\ns off\nf 2 4 3\no A\nf 1 3 4\n")
    path = tmp_path / "m.obj"
    path.write_bytes(text)
    bulk = []
    real = attributes._obj_bulk
    attributes._obj_bulk = lambda info: bulk.append(1) or real(info)
    try:
        s = load_mesh(path, validate=False).surface
    finally:
        attributes._obj_bulk = real
    assert bulk and real.__name__ == "_obj_bulk"
    slow = attributes._obj_lines(text)[10]
    assert (s.objects, s.smoothing) == (slow["objects"], slow["smoothing"]) == (["A", "B", "A"], ["1", "off"])
    assert s.face_objects.tolist() == slow["poly_object"] == [0, 1, 2]
    assert s.face_smoothing.tolist() == slow["poly_smooth"] == [0, 1, 1]
    out = export_obj(tmp_path, path)
    # an object whose name repeats is still its own object: OBJ importers start one at each o line
    assert [line for line in out.decode().splitlines() if line[:2] in ("o ", "s ")] == \
        ["o A", "s 1", "o B", "s off", "o A", "s off"]


def test_names_from_the_file_are_made_one_line_and_never_say_where_outputs_go(tmp_path):
    """An object named like a path, or holding a tab (the line reader keeps it), is a name in the
    output's o line only: the output folder holds the frame and its manifest."""
    text = blender_text("../../escape\tx")
    path = write_target(tmp_path, text)
    got = export_obj(tmp_path, path)
    assert [line for line in got.decode().splitlines() if line.startswith("o ")] == ["o CubeA", "o ../../escape_x"]
    assert sorted(os.listdir(tmp_path / "out")) == ["p1.obj"]
    assert sorted(os.listdir(tmp_path)) == ["cubes.mtl", "cubes.obj", "out"]


def cli_warnings(tmp_path, path, fmt, capsys, moved=(b"v 5.000000", b"v 5.500000"), about="OBJ "):
    """``dtviewer transfer`` of a pose of the target onto itself as ``fmt`` (the pose: the target
    with the line ``moved[0]`` replaced by ``moved[1]``): its warning lines holding ``about`` (those
    about OBJ's structure)."""
    poses = tmp_path / "poses"
    poses.mkdir(exist_ok=True)
    (poses / "p1.obj").write_bytes(path.read_bytes().replace(*moved))
    out = tmp_path / f"out-{fmt}"
    capsys.readouterr()
    assert main(["transfer", "--source", str(path), "--target", str(path), "--poses", str(poses), "-o",
                 str(out), "--format", fmt, "-q"]) == 0
    prefix = "dtviewer: warning: "
    return [line[len(prefix):] for line in capsys.readouterr().err.splitlines()
            if line.startswith(prefix) and about in line]


@pytest.mark.parametrize("fmt, where, objects", [
    ("glb", "a GLB", None),           # a node and mesh per object: tests/test_gltf_objects.py
    ("ply", "a PLY file", "a PLY file holds one mesh"),
    ("usda", "USD", None),            # a Mesh prim per object: tests/test_usd_objects.py
    ("npz", "an npz", None),
    ("obj", None, None),
])
def test_each_format_that_does_not_hold_them_says_so_in_one_line_per_kind(tmp_path, capsys, fmt, where, objects):
    if fmt == "usda":
        pytest.importorskip("pxr")
    path = write_target(tmp_path, blender_text())
    got = cli_warnings(tmp_path, path, fmt, capsys)
    want = []
    if objects:
        want.append(f"{path}: OBJ objects (o) are not exported ({objects}; export obj, glb, usd or npz to keep them)")
    if where and fmt != "npz":
        want.append(f"{path}: OBJ smoothing groups (s) are not exported ({where} has no smoothing groups "
                    "(--normals writes smooth normals); export obj or npz to keep them)")
    if where:
        want.append(f"{path}: OBJ line and point elements (l, p) are not exported (only the target's "
                    f"triangles are written to {where}; export obj to keep them)")
    assert got == want


def test_npz_holds_the_objects_and_smoothing_groups(tmp_path, capsys):
    path = write_target(tmp_path, blender_text())
    cli_warnings(tmp_path, path, "npz", capsys)
    with np.load(tmp_path / "out-npz" / "sequence.npz", allow_pickle=False) as z:
        assert z["objects"].tolist() == ["CubeA", "CubeB"]
        assert z["face_objects"].tolist() == [0] * 12 + [1] * 12
        assert z["smoothing_groups"].tolist() == ["0", "1", "off"]
        assert z["face_smoothing"].tolist() == [0] * 12 + [1] * 8 + [2] * 4


def test_an_element_of_a_vertex_the_file_does_not_have_is_said_not_exported(tmp_path, capsys):
    text = blender_text().replace(b"l 1 8", b"l 1 80")
    path = write_target(tmp_path, text)
    lines = cli_warnings(tmp_path, path, "obj", capsys)
    no = text.split(b"\n").index(b"l 1 80") + 1
    assert lines == [f"{path}: OBJ line and point elements (l, p) are not exported (line {no} is not "
                     "'l v1 v2 ...' or 'p v1 ...' of the file's 16 vertices; fix the line)"]
    out = (tmp_path / "out-obj" / "p1.obj").read_text()
    assert [line for line in out.splitlines() if line[:2] in ("o ", "l ", "p ")] == ["o CubeA", "o CubeB"]


def test_texture_coordinates_of_a_line_element_are_said_not_exported(tmp_path, capsys):
    text = blender_text().replace(b"l 1 8", b"l 1/1 8/8")
    path = write_target(tmp_path, text)
    lines = cli_warnings(tmp_path, path, "obj", capsys)
    no = text.split(b"\n").index(b"l 1/1 8/8") + 1
    assert lines == [f"{path}: texture coordinates of OBJ line elements (l v/vt) are not exported (line {no} "
                     "gives some; the OBJ files write each element's vertices (l v1 v2 ...))"]
    out = (tmp_path / "out-obj" / "p1.obj").read_text()
    assert [line for line in out.splitlines() if line[:2] in ("o ", "l ", "p ")] == \
        ["o CubeA", "l 1 8", "o CubeB", "p 16 15"]


def test_a_maya_file_of_groups_and_smoothing_groups_keeps_them_per_face(tmp_path):
    """Maya writes no o lines: g groups, s and usemtl before the faces (``g default`` before the
    vertices). Every triangle keeps its group, smoothing group and material, in order."""
    lines = ["mtllib cubes.mtl", "g default"] + [f"v {x} {y} {z}" for x, y, z in CUBE]
    lines += ["s off", "g pCube1", "usemtl Material"] + ["f " + " ".join(map(str, q)) for q in QUADS[:2]]
    lines += ["s 1"] + ["f " + " ".join(map(str, q)) for q in QUADS[2:4]]
    lines += ["g pCube2", "usemtl Red"] + ["f " + " ".join(map(str, q)) for q in QUADS[4:]]
    text = ("\n".join(lines) + "\n").encode()
    path = write_target(tmp_path, text)
    got = export_obj(tmp_path, path)
    (want,), _ = structure(text)
    (back,), _ = structure(got)
    assert back == want and [f[1:] for f in want[1][::4]] == \
        [("pCube1", "off", "Material"), ("pCube1", "1", "Material"), ("pCube2", "1", "Red")]
