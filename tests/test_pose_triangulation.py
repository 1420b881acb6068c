"""A pose is read for its positions only: one exported with the reference's polygons split into
triangles another way (a quad ``a b c d`` as ``a b d, b c d`` where the reference's reader made
``a b c, c d a``; the triangles in another order or starting at another corner) is the reference's
mesh, and was refused with "its faces differ ... export with the reference's topology", which it
has.  Renumbered vertices, other faces and flipped windings are still refused."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, load_mesh, load_poses, same_polygons, write_obj, write_ply

from meshes import bend_twist


def quad_tube(nu=8, nv=5):
    """A tube of quads (``nv`` rings of ``nu`` vertices), closed by two ``nu``-gons."""
    t = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    V = np.array([[x, np.cos(a), np.sin(a)] for x in np.linspace(0, 2, nv) for a in t])
    quads = [[j * nu + i, j * nu + (i + 1) % nu, (j + 1) * nu + (i + 1) % nu, (j + 1) * nu + i]
             for j in range(nv - 1) for i in range(nu)]
    caps = [list(range(nu))[::-1], [(nv - 1) * nu + i for i in range(nu)]]
    return V, quads + caps


def write_polygons(path, V, polygons):
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V] + ["f " + " ".join(str(i + 1) for i in p) for p in polygons]
    path.write_text("\n".join(lines) + "\n")


def split_otherwise(polygons):
    """Each polygon fanned from its second corner (the reader fans from the first), the
    triangles in reverse order, each starting at its last corner."""
    out = []
    for p in polygons:
        q = p[1:] + p[:1]
        out += [[q[0], q[k], q[k + 1]] for k in range(1, len(q) - 1)]
    out = [tri[2:] + tri[:2] for tri in out[::-1]]
    return np.array(out, np.int64)


@pytest.fixture
def tube(tmp_path):
    V, polygons = quad_tube()
    write_polygons(tmp_path / "ref.obj", V, polygons)
    return V, polygons, load_mesh(tmp_path / "ref.obj")


def test_a_pose_of_the_reference_s_polygons_split_otherwise_is_read(tmp_path, tube):
    V, polygons, reference = tube
    P = bend_twist(V, 0.7, 0.4)
    other = split_otherwise(polygons)
    assert not np.array_equal(np.sort(np.sort(other, 1), 0), np.sort(np.sort(reference.faces, 1), 0))
    assert same_polygons(other, reference.faces, len(V))
    write_obj(tmp_path / "poses" / "a-1.obj", P, other)                           # triangles, OBJ
    write_ply(tmp_path / "poses" / "a-2.ply", P + 1.0, other)                     # triangles, PLY
    write_polygons(tmp_path / "poses" / "a-3.obj", P + 2.0, polygons)             # the polygons
    seq = load_poses(tmp_path / "poses", reference)
    assert seq.names == ["a-1", "a-2", "a-3"]
    for k, f in enumerate(["a-1.obj", "a-2.ply", "a-3.obj"]):
        np.testing.assert_array_equal(seq.vertices[k], load_mesh(tmp_path / "poses" / f, validate=False).vertices)
    np.testing.assert_allclose(seq.vertices[0], P, rtol=1e-9, atol=1e-9 * np.ptp(P))


def test_renumbered_vertices_other_faces_and_windings_are_refused(tmp_path, tube):
    V, polygons, reference = tube
    F, n = reference.faces, len(V)
    perm = np.arange(n)
    perm[[3, 17]] = perm[[17, 3]]                                  # two vertices swapped, faces renumbered
    flipped = F.copy()
    flipped[5] = flipped[5, ::-1]
    moved = F.copy()
    moved[0] = [F[0, 0], F[0, 1], F[40, 2]]                           # a corner on another polygon's vertex
    shuffled = np.random.default_rng(1).permutation(n)
    for faces in (perm[F], flipped, F[:, ::-1], moved, np.argsort(shuffled)[F], np.concatenate([F[1:], F[:1]])[:-1]):
        assert not same_polygons(faces, F, n)
    assert same_polygons(np.concatenate([F[1:], F[:1]]), F, n)        # the triangles in another order
    assert same_polygons(F[:, [1, 2, 0]], F, n)                       # each starting at its next corner
    write_obj(tmp_path / "bad" / "swapped.obj", V[perm], perm[F])
    with pytest.raises(MeshError, match=r"swapped\.obj: its faces differ from the reference's \(face \d+ is "
                                        r".*\); export poses with the reference's topology and vertex order\."):
        load_poses(tmp_path / "bad", reference)


def test_two_triangles_of_a_triangle_reference_split_otherwise(tmp_path):
    # a triangle reference: an edge between two triangles drawn the other way is their quad split otherwise
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    F = np.array([[0, 1, 2], [2, 3, 0], [1, 4, 5], [5, 2, 1]])
    G = np.array([[0, 1, 3], [1, 2, 3], [1, 4, 5], [5, 2, 1]])
    assert same_polygons(G, F, 6)
    # the second quad split the other way too; a triangle of corners of two polygons is none of them
    H = np.array([[0, 1, 2], [2, 3, 0], [1, 4, 2], [4, 5, 2]])
    assert same_polygons(H, F, 6)
    assert not same_polygons(np.array([[0, 1, 2], [2, 3, 0], [0, 4, 5], [5, 2, 1]]), F, 6)


def test_transfer_of_the_pose_split_otherwise_is_the_same(tmp_path, tube):
    V, polygons, reference = tube
    P = bend_twist(V, 0.7, 0.4)
    F = reference.faces
    write_obj(tmp_path / "same" / "walk.obj", P, F)
    write_obj(tmp_path / "other" / "walk.obj", P, split_otherwise(polygons))
    runs = {}
    for name in ("same", "other"):
        out = subprocess.run([sys.executable, "-m", "dtviewer", "transfer", "--source", str(tmp_path / "ref.obj"),
                              "--target", str(tmp_path / "ref.obj"), "--poses", str(tmp_path / name / "walk.obj"),
                              "-o", str(tmp_path / f"out-{name}"), "--format", "npz", "-q"],
                             capture_output=True, text=True, env={**os.environ, "PYTHONWARNINGS": "default"})
        assert out.returncode == 0, out.stderr
        with np.load(tmp_path / f"out-{name}" / "sequence.npz", allow_pickle=False) as z:
            runs[name] = z["vertices"]
    np.testing.assert_array_equal(runs["other"], runs["same"])
