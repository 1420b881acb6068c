"""OBJ text that editors and exporters write and the format allows: a UTF-8 byte order mark,
CRLF line ends, comments at the end of a line, indented lines."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh, load_poses
from meshes import cylinder, grid


def obj_text(V, F, *, corners="{}"):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(V).tolist()]
    lines += ["f " + " ".join(corners.format(i + 1) for i in f) for f in F]
    return "\n".join(lines) + "\n"


VARIANTS = {
    "bom": lambda t: "\ufeff" + t,
    "bom-crlf": lambda t: ("\ufeff" + t).replace("\n", "\r\n"),
    "bom-comment-first": lambda t: "\ufeff# exported\n" + t,
    "end-of-line comments": lambda t: t.replace("\n", " # note\n"),
    "end-of-line comments crlf": lambda t: t.replace("\n", "  #note\r\n"),
    "indented": lambda t: "  " + t.replace("\n", "\n\t "),
    "indented with uv corners": lambda t: "vt 0 0\n" + t.replace("\nf ", "\n  f "),
}


@pytest.mark.parametrize("kind", list(VARIANTS))
@pytest.mark.parametrize("shape", ["tri", "quad"])
def test_obj_text_variants_read_exactly(tmp_path, kind, shape):
    V, F = cylinder()
    corners = "{}/1" if "uv" in kind else "{}"
    if shape == "quad":                       # the same surface as quads: the trimesh path
        Vq, _ = grid(3, 2)
        Q = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [4, 5, 9, 8], [5, 6, 10, 9], [6, 7, 11, 10]])
        plain = tmp_path / "plain.obj"
        plain.write_text(obj_text(Vq, Q, corners=corners), newline="")
        ref = load_mesh(plain)
        V, F, text = Vq, ref.faces, obj_text(Vq, Q, corners=corners)
    else:
        text = obj_text(V, F, corners=corners)
    p = tmp_path / "variant.obj"
    p.write_bytes(VARIANTS[kind](text).encode("utf-8"))
    m = load_mesh(p)
    assert m.vertices.shape == np.asarray(V).shape
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.faces, F)


def test_obj_pose_with_bom_and_comments_matches_reference(tmp_path):
    V, F = cylinder()
    ref = tmp_path / "ref.obj"
    ref.write_text(obj_text(V, F))
    moved = V + np.array([0.25, -1.0, 3.0])
    pose = tmp_path / "pose.obj"
    pose.write_bytes(("\ufeff" + obj_text(moved, F).replace("\n", " # frame 1\r\n")).encode())
    seq = load_poses([pose], load_mesh(ref))
    np.testing.assert_array_equal(seq.vertices[0], moved)


@pytest.mark.parametrize("uv", [False, True])
def test_objects_and_materials_keep_vertex_and_face_order(tmp_path, uv):
    """Two objects, each with its vertices, quads and two materials (what Blender writes): one mesh,
    vertices and triangles in file order."""
    rng = np.random.default_rng(3)
    V = rng.normal(size=(12, 3))
    c = "/1" if uv else ""
    v = lambda rows: "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in rows.tolist())
    text = ("mtllib scene.mtl\n" + ("vt 0 0\n" if uv else "") + "o Zed\n" + v(V[:6]) + "usemtl red\n"
            f"f 1{c} 2{c} 3{c} 4{c}\nusemtl blue\nf 4{c} 5{c} 6{c}\no Alpha\n" + v(V[6:]) +
            f"usemtl blue\nf 7{c} 8{c} 9{c} 10{c}\nf 10{c} 11{c} 12{c}\ng other\nusemtl red\nf 1{c} 7{c} 12{c}\n")
    p = tmp_path / "scene.obj"
    p.write_text(text)
    m = load_mesh(p)
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [2, 3, 0], [3, 4, 5], [6, 7, 8], [8, 9, 6], [9, 10, 11],
                                            [0, 6, 11]])


def test_off_comments_after_records(tmp_path):
    V, F = cylinder()
    text = (f"OFF\n{len(V)} {len(F)} 0\n" + "".join(f"{x!r} {y!r} {z!r} # c\n" for x, y, z in V.tolist())
            + "".join(f"3 {a} {b} {c}\n" for a, b, c in F.tolist()))
    p = tmp_path / "c.off"
    p.write_text(text)
    m = load_mesh(p)
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.faces, F)


@pytest.mark.parametrize("corner", ["{}", "{}/{}", "{}//{}", "{}/{}/{}"])
def test_relative_indices_count_back_from_the_face_line(tmp_path, corner):
    """-1 is the last vertex defined before the face (OBJ), also when objects alternate vertices and faces."""
    rng = np.random.default_rng(5)
    V = rng.normal(size=(8, 3))
    v = lambda rows: "".join(f"v {x!r} {y!r} {z!r}\nvt 0 0\nvn 0 0 1\n" for x, y, z in rows.tolist())
    f = lambda *ks: "f " + " ".join(corner.format(*([k] * corner.count("{}"))) for k in ks) + "\n"
    text = ("o A\n" + v(V[:4]) + f(-4, -3, -2) + f(-2, -1, -4) + "o B\n" + v(V[4:]) + f(-4, -3, -2)
            + f(-2, -1, -4) + f(1, 5, 8))
    p = tmp_path / "rel.obj"
    p.write_text(text)
    m = load_mesh(p)
    np.testing.assert_array_equal(m.vertices, V)
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [2, 3, 0], [4, 5, 6], [6, 7, 4], [0, 4, 7]])
