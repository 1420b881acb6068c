"""STL has no vertex list: each triangle stores its own corners. Read, corners at one position are
one vertex (so the surface is connected); an STL pose of a reference in another format is refused
with a message saying what to do."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

from dtviewer.core.meshio import MeshError, MeshWarning, load_mesh, load_poses, write_obj
from meshes import bend_twist, cylinder


def write_stl(path, V, F, ascii=False):
    m = trimesh.Trimesh(V, F, process=False)
    data = trimesh.exchange.stl.export_stl_ascii(m) if ascii else trimesh.exchange.stl.export_stl(m)
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


@pytest.mark.parametrize("ascii", [False, True])
def test_stl_corners_are_shared_vertices(tmp_path, ascii):
    V, F = cylinder(12, 8)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = load_mesh(write_stl(tmp_path / "c.stl", V, F, ascii))
    assert m.n_vertices == len(V) and m.n_faces == len(F)
    # every triangle keeps its corners (float32, as STL stores them), now indexed
    # (binary: float32 exactly; ascii: as many digits as trimesh prints)
    np.testing.assert_allclose(m.vertices[m.faces], V.astype(np.float32).astype(float)[F], rtol=0,
                               atol=1e-6 if ascii else 0)
    # numbered in first-appearance order: the first triangle's corners are 0, 1, 2
    np.testing.assert_array_equal(m.faces[0], [0, 1, 2])
    # connected as the original: the same number of distinct edges
    edges = lambda F: len(np.unique(np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0))
    assert edges(m.faces) == edges(F)
    assert any(issubclass(w.category, MeshWarning) and "joined into" in str(w.message) for w in caught)


def test_stl_poses_of_an_stl_reference_keep_its_order(tmp_path):
    V, F = cylinder(12, 8)
    ref = load_mesh(write_stl(tmp_path / "ref.stl", V, F))
    P = bend_twist(V, 0.7, 0.3)
    seq = load_poses([write_stl(tmp_path / "p.stl", P, F)], ref)
    np.testing.assert_array_equal(seq.vertices[0][ref.faces], P.astype(np.float32).astype(float)[F])


def test_an_stl_pose_of_an_obj_reference_takes_its_vertices_through_the_reference_faces(tmp_path):
    """STL keeps each triangle's corners in the triangles' order, so a pose exported as STL from the
    reference mesh is that pose, whatever format the reference is in (it was refused)."""
    V, F = cylinder(12, 8)
    write_obj(tmp_path / "ref.obj", V, F)
    ref = load_mesh(tmp_path / "ref.obj")
    P = bend_twist(V, 0.5, 0.2)
    seq = load_poses([write_stl(tmp_path / "p.stl", P, F)], ref)
    np.testing.assert_array_equal(seq.vertices[0], P.astype(np.float32).astype(float))


def test_an_stl_pose_whose_vertices_touch_keeps_the_reference_vertices(tmp_path):
    """Two vertices at one position in a pose (lips closed) stay two vertices: joining the pose's
    corners by position gave one vertex fewer than the reference and the pose was refused."""
    V, F = cylinder(12, 8)
    ref = load_mesh(write_stl(tmp_path / "ref.stl", V, F))
    P = V.copy()
    P[5] = P[40]                                   # vertex 5 moved onto vertex 40
    seq = load_poses([write_stl(tmp_path / "touch.stl", P, F)], ref)
    assert seq.vertices.shape == (1, len(V), 3)
    np.testing.assert_array_equal(seq.vertices[0][ref.faces], P.astype(np.float32).astype(float)[F])


def test_an_stl_pose_with_its_triangles_in_another_order_is_refused(tmp_path):
    V, F = cylinder(12, 8)
    ref = load_mesh(write_stl(tmp_path / "ref.stl", V, F))
    shuffled = F[np.random.default_rng(0).permutation(len(F))]
    with pytest.raises(MeshError, match="not the reference's in its order"):
        load_poses([write_stl(tmp_path / "p.stl", bend_twist(V, 0.5, 0.2), shuffled)], ref)
    with pytest.raises(MeshError, match="triangles but the reference"):
        load_poses([write_stl(tmp_path / "q.stl", V, F[:-1])], ref)


@pytest.mark.parametrize("name", ["facet normal vertex", "endloop outer", "na\u00efve \u2603 #1"],
                         ids=["keywords", "more-keywords", "unicode"])
def test_an_ascii_stl_whose_solid_name_holds_odd_words_reads_quietly(tmp_path, name):
    """The solid's name may hold anything, STL keywords too: the triangles are read as written and
    nothing is printed (trimesh logged a traceback to stderr for a name holding 'facet')."""
    import subprocess
    import sys

    V, F = cylinder(6, 2)
    V = np.asarray(V, np.float32).astype(np.float64)
    lines = [f"solid {name}"]
    for a, b, c in np.asarray(F).tolist():
        lines += ["facet normal 0 0 0", "outer loop", *("vertex %r %r %r" % tuple(V[i].tolist())
                                                      for i in (a, b, c)), "endloop", "endfacet"]
    path = tmp_path / "odd.stl"
    path.write_bytes(("\n".join(lines + [f"endsolid {name}"]) + "\n").encode())
    done = subprocess.run([sys.executable, "-W", "ignore", "-c", "import sys; from dtviewer.core.meshio import "
                           "load_mesh; m = load_mesh(sys.argv[1]); print(m.n_vertices, m.n_faces)", str(path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stderr == ""
    assert done.stdout.split() == [str(len(V)), str(len(F))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        m = load_mesh(path)
    # corners joined by position, numbered in the order they first appear in the triangles
    first = list(dict.fromkeys(np.asarray(F).ravel().tolist()))
    np.testing.assert_array_equal(m.vertices, V[first])
    renumber = {v: k for k, v in enumerate(first)}
    assert m.faces.tolist() == [[renumber[v] for v in f] for f in np.asarray(F).tolist()]


STL_WHY_AND_FIX = (
    "an STL stores each triangle's corners without vertex numbers, so a pose's vertices are known only through "
    "the reference's triangles, in their order, with their corners in their order; matching the corners to the "
    "reference's vertices any other way (by the mesh's shape) can pick the wrong vertex (a quad split on its other "
    "diagonal holds the triangles of the quad turned by one corner and split as the reference, their corners "
    "turned; a symmetric mesh matches itself turned), so it is not guessed. Export the poses as OBJ, PLY or glTF, which keep the vertex "
    "numbers (their polygons may be split another way), or as STL from the reference mesh triangulated as "
    "dtviewer reads it (triangulate the reference, save it as the reference, and export its poses without "
    "reordering the triangles).")


def test_an_stl_pose_of_quads_split_another_way_says_why_and_what_to_do(tmp_path):
    """A reference of quads (read as a b c, c d a) and a pose exported as STL with each quad split on
    its other diagonal (a b d, b c d): the STL's corners cannot be told apart from the reference's
    order, so the pose is refused, saying that it is most likely the reference's mesh split another
    way, why that is not matched, and what to export instead."""
    nx, ny = 4, 3
    V = np.array([[i, j, 0.1 * i * j] for i in range(nx) for j in range(ny)], float)
    quads = [(i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1)
             for i in range(nx - 1) for j in range(ny - 1)]
    (tmp_path / "ref.obj").write_text("".join("v %r %r %r\n" % tuple(v) for v in V.tolist())
                                      + "".join("f %d %d %d %d\n" % tuple(k + 1 for k in q) for q in quads))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = load_mesh(tmp_path / "ref.obj")
    np.testing.assert_array_equal(ref.faces[:2], [[quads[0][0], quads[0][1], quads[0][2]],
                                                  [quads[0][2], quads[0][3], quads[0][0]]])
    other = np.array([t for a, b, c, d in quads for t in ((a, b, d), (b, c, d))])
    path = write_stl(tmp_path / "p.stl", V * 1.25, other)
    with pytest.raises(MeshError) as info:
        load_poses([path], ref)
    text = str(info.value)
    assert text.startswith(f"{path}: triangle 1 puts vertex 4 of the reference at ")
    assert (": the triangles are not the reference's in its order (its corners join into 12 vertices at distinct "
            "positions, as many as the reference uses: most likely the reference's mesh with its polygons split "
            "into triangles another way, or its triangles or their corners in another order); ") in text
    assert text.endswith(STL_WHY_AND_FIX)
    # another count of triangles: the same why and fix
    with pytest.raises(MeshError) as info:
        load_poses([write_stl(tmp_path / "q.stl", V, other[:-1])], ref)
    assert str(info.value) == (f"{tmp_path / 'q.stl'}: has {len(other) - 1} triangles but the reference "
                               f"{tmp_path / 'ref.obj'} has {len(other)}; " + STL_WHY_AND_FIX)
