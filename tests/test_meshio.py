"""Mesh, pose and marker loading: vertex order, validation messages, formats."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from dtviewer.core.markers import MarkerError, Markers, load_markers, save_markers
from dtviewer.core.meshio import (MeshError, MeshWarning, load_mesh, load_poses, validate_mesh,
                                  write_obj, write_ply)
from meshes import cylinder, grid


def write_raw_obj(path, V, F, extra=""):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(V).tolist()]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in F]
    path.write_text("\n".join(lines) + "\n" + extra)


def test_vertex_order_survives_loading(tmp_path, rng):
    V, F = cylinder()
    perm = rng.permutation(len(V))
    inv = np.argsort(perm)
    Vs, Fs = V[perm], inv[F]
    p = tmp_path / "shuffled.obj"
    write_raw_obj(p, Vs, Fs)
    m = load_mesh(p)
    np.testing.assert_array_equal(m.vertices, Vs)
    np.testing.assert_array_equal(m.faces, Fs)
    # and writing it again keeps the order (float32-exact text)
    write_obj(tmp_path / "again.obj", m.vertices, m.faces)
    m2 = load_mesh(tmp_path / "again.obj")
    np.testing.assert_array_equal(m2.faces, Fs)
    np.testing.assert_array_equal(m2.vertices.astype(np.float32), Vs.astype(np.float32))


def test_real_obj_keeps_every_vertex(horse, camel, horse_camel_dir):
    for mesh, name in ((horse, "horse-reference.obj"), (camel, "camel-reference.obj")):
        text = (horse_camel_dir / name).read_text().splitlines()
        V = np.array([[float(x) for x in ln.split()[1:4]] for ln in text if ln.startswith("v ")])
        np.testing.assert_array_equal(mesh.vertices, V)
    assert horse.vertices.shape == (8431, 3) and horse.faces.shape == (16843, 3)
    assert camel.vertices.shape == (21887, 3) and camel.faces.shape == (43814, 3)


@pytest.mark.parametrize("suffix", [".ply", ".off", ".stl", ".glb"])
def test_other_formats_round_trip(tmp_path, suffix):
    import trimesh

    V, F = cylinder(8, 4)
    p = tmp_path / f"m{suffix}"
    if suffix == ".ply":
        write_ply(p, V, F)
    else:
        trimesh.Trimesh(V, F, process=False).export(p)
    m = load_mesh(p)
    if suffix == ".stl":  # STL stores triangle soup: 3 vertices per face
        np.testing.assert_allclose(m.vertices[m.faces], V[F].astype(np.float32), atol=1e-6)
    else:
        np.testing.assert_allclose(m.vertices, V, atol=1e-6)
        np.testing.assert_array_equal(m.faces, F)


def test_quads_are_triangulated_with_a_warning(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 2 5 3\n")
    with pytest.warns(MeshWarning, match="more than three corners were triangulated"):
        m = load_mesh(p)
    assert m.faces.shape == (3, 3)
    assert m.n_vertices == 5


@pytest.mark.parametrize("suffix", [".ply", ".off"])
def test_polygons_in_ply_and_off_are_triangulated_with_a_warning(tmp_path, suffix):
    verts = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n"
    faces = "4 0 1 2 3\n3 1 4 2\n"
    if suffix == ".ply":
        head = ("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n")
    else:
        head = "OFF\n5 2 0\n"
    p = tmp_path / f"quad{suffix}"
    p.write_text(head + verts + faces)
    with pytest.warns(MeshWarning, match=r"triangulated \(2 faces in the file became 3 triangles\)"):
        m = load_mesh(p)
    assert m.faces.shape == (3, 3) and m.n_vertices == 5


@pytest.mark.parametrize("suffix", [".ply", ".stl"])
def test_reader_notes_are_warned_once_each_at_the_caller(tmp_path, suffix):
    """What a reader changed (polygons triangulated, STL corners joined) is each a note and one
    MeshWarning naming the file, raised where load_mesh was called (here), before validation's."""
    import trimesh

    p = tmp_path / f"notes{suffix}"
    if suffix == ".ply":
        p.write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                     "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
                     "0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n4 0 1 2 3\n3 1 4 2\n")
    else:
        V, F = grid(3, 3)
        trimesh.Trimesh(V, F, process=False).export(p)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = load_mesh(p)
    mine = [w for w in caught if issubclass(w.category, MeshWarning)]
    assert [str(w.message) for w in mine] == [f"{p}: {n}" for n in m.notes] and len(m.notes) >= 1
    assert ("triangulated" if suffix == ".ply" else "were joined") in m.notes[0]
    assert all(w.filename == __file__ for w in mine)


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        load_mesh(tmp_path / "nope.obj")
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(MeshError, match="unknown mesh format"):
        load_mesh(tmp_path / "x.xyz")


def test_empty_mesh(tmp_path):
    p = tmp_path / "empty.obj"
    p.write_text("# nothing\n")
    with pytest.raises(MeshError, match=r"empty\.obj.*no (triangle mesh|vertices)"):
        load_mesh(p)
    p2 = tmp_path / "points.obj"
    p2.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(MeshError, match=r"points\.obj.*(no faces|PointCloud, not a triangle mesh)"):
        load_mesh(p2)


def test_non_finite_coordinates(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"nan\.obj.*non-finite.*vertex 1"):
        load_mesh(p)


def test_face_index_out_of_range():
    V, F = grid(2, 2)
    F = F.copy()
    F[3, 1] = 99
    with pytest.raises(MeshError, match=r"bad\.obj: face 3 uses vertex index .*99.*only 9 vertices"):
        validate_mesh(V, F, "bad.obj")


def test_zero_area_and_unreferenced_are_reported_not_fatal():
    V, F = grid(2, 2)
    V = np.vstack([V, [[5, 5, 5]], V[:1]])           # vertex 9 unused, vertex 10 duplicates 0
    F = np.vstack([F, [[0, 10, 1]]])                   # zero-area sliver (0 and 10 coincide)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        notes = validate_mesh(V, F, "x.obj")
    text = " ".join(notes)
    assert "1 zero-area triangles" in text and "1 vertices are not used" in text
    assert any(issubclass(w.category, MeshWarning) for w in caught)
    with pytest.raises(MeshError, match="not used by any face"):
        validate_mesh(V, F, "x.obj", allow_unreferenced=False)


def test_pose_folder_natural_order_and_mismatch(tmp_path):
    V, F = cylinder(8, 4)
    ref = tmp_path / "ref.obj"
    write_obj(ref, V, F)
    folder = tmp_path / "poses"
    for i in (10, 2, 1):
        write_obj(folder / f"pose-{i}.obj", V + i, F)
    reference = load_mesh(ref)
    seq = load_poses(folder, reference)
    assert seq.names == ["pose-1", "pose-2", "pose-10"]
    np.testing.assert_allclose(seq.vertices[:, 0, 0], V[0, 0] + np.array([1, 2, 10]), atol=1e-6)
    # a glob, and explicit files keep the given order
    assert load_poses([str(folder / "pose-*.obj")], reference).names == ["pose-1", "pose-2", "pose-10"]
    assert load_poses([folder / "pose-10.obj", folder / "pose-1.obj"], reference).names == ["pose-10", "pose-1"]
    # wrong vertex count
    write_obj(tmp_path / "bad" / "short.obj", V[:-1], F[F.max(1) < len(V) - 1])
    with pytest.raises(MeshError, match=r"short\.obj: has \d+ vertices but the reference .*ref\.obj has"):
        load_poses(tmp_path / "bad", reference)
    # same count, different faces
    write_obj(tmp_path / "bad2" / "flip.obj", V, F[:, ::-1])
    with pytest.raises(MeshError, match=r"flip\.obj: its faces differ from the reference's \(face 0"):
        load_poses(tmp_path / "bad2", reference)
    with pytest.raises(MeshError, match="matches no file"):
        load_poses([str(tmp_path / "nothing-*.obj")], reference)


def test_npz_poses(tmp_path):
    V, F = cylinder(8, 4)
    ref_mesh = load_mesh_from_arrays(tmp_path, V, F)
    frames = np.stack([V, V * 2, V + 1])
    np.savez(tmp_path / "seq.npz", vertices=frames, names=np.array(["a", "b", "c"]))
    seq = load_poses(tmp_path / "seq.npz", ref_mesh)
    np.testing.assert_array_equal(seq.vertices, frames)
    assert seq.names == ["a", "b", "c"]
    np.savez(tmp_path / "wrong.npz", vertices=frames[:, :-1])
    with pytest.raises(MeshError, match=r"wrong\.npz: poses have \d+ vertices but the reference has"):
        load_poses(tmp_path / "wrong.npz", ref_mesh)
    obj = np.empty(2, dtype=object)
    obj[0], obj[1] = frames, "x"
    np.save(tmp_path / "pickled.npy", obj, allow_pickle=True)
    (tmp_path / "pickled.npz").write_bytes((tmp_path / "pickled.npy").read_bytes())
    with pytest.raises(MeshError, match="pickled.npz"):
        load_poses(tmp_path / "pickled.npz", ref_mesh)


def load_mesh_from_arrays(tmp_path, V, F):
    write_obj(tmp_path / "ref.obj", V, F)
    return load_mesh(tmp_path / "ref.obj")


# ---------------------------------------------------------------------------
# markers


def test_cons_reads_the_shared_markers(horse_camel_dir, horse_camel_markers):
    m = horse_camel_markers
    assert len(m) == 107
    assert m.pairs[0].tolist() == [750, 3386] and m.pairs[1].tolist() == [524, 3737]


def test_marker_formats_round_trip(tmp_path):
    m = Markers(np.array([[1, 5], [2, 7], [9, 0]]), ["nose", "", "tail"])
    save_markers(tmp_path / "m.cons", m)
    back = load_markers(tmp_path / "m.cons", 10, 10)
    np.testing.assert_array_equal(back.pairs, m.pairs)
    assert (tmp_path / "m.cons").read_text().splitlines()[0] == "3"
    save_markers(tmp_path / "m.json", m)
    back = load_markers(tmp_path / "m.json", 10, 10)
    np.testing.assert_array_equal(back.pairs, m.pairs)
    assert back.names == ["nose", "", "tail"]
    data = json.loads((tmp_path / "m.json").read_text())
    assert data["format"] == "dtviewer-markers" and data["markers"][0] == {"source": 1, "target": 5, "name": "nose"}


def test_bad_markers(tmp_path):
    p = tmp_path / "m.cons"
    p.write_text("2\n1, 5\n2, 70\n")
    with pytest.raises(MarkerError, match=r"m\.cons: marker 1 uses target vertex 70, but the target mesh has 10"):
        load_markers(p, 10, 10)
    p.write_text("2\n1, 5\n1, 6\n")
    with pytest.raises(MarkerError, match=r"source vertex 1 is used by markers \[0, 1\]"):
        load_markers(p, 10, 10)
    p.write_text("3\n1, 5\n2, 6\n")
    with pytest.raises(MarkerError, match="says 3 pairs but 2 follow"):
        load_markers(p, 10, 10)
    p.write_text("2\n1 5\nx, 6\n")
    with pytest.raises(MarkerError, match="line 3"):
        load_markers(p, 10, 10)
    j = tmp_path / "m.json"
    j.write_text('{"markers": [{"source": 1}]}')
    with pytest.raises(MarkerError, match=r"m\.json: marker 0 needs integer"):
        load_markers(j, 10, 10)


def test_atomic_writes_leave_nothing_on_failure_and_use_the_umask(tmp_path):
    import os

    from dtviewer.core.atomic import atomic_write

    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as fh:
            fh.write("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    from dtviewer.core import atomic

    with atomic_write(tmp_path / "new.txt") as fh:
        fh.write("x")
    assert (tmp_path / "new.txt").stat().st_mode & 0o777 == 0o666 & ~atomic._UMASK
    assert atomic._UMASK == os.umask(atomic._UMASK)


def test_closed_outward_surfaces_may_cull_back_faces(horse, camel):
    import trimesh

    from dtviewer.core.meshio import is_closed_outward

    s = trimesh.creation.icosphere(subdivisions=3)          # 1280 faces, 1920 edges
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    assert is_closed_outward(V, F)
    assert not is_closed_outward(V, F[:, ::-1])              # facing inward: back faces are the visible ones
    assert not is_closed_outward(V + [5.0, -3.0, 2.0], F[:, ::-1])    # (wherever it sits)
    assert is_closed_outward(V + [5.0, -3.0, 2.0], F)
    assert is_closed_outward(V, F[1:])                      # one missing face: 3 of 1920 edges open
    assert not is_closed_outward(V, F[1:], max_open_fraction=0.0)
    half = F[V[F].mean(axis=1)[:, 2] > 0]                   # a hemisphere is open
    assert not is_closed_outward(V, half)
    flipped = F.copy()
    flipped[::2] = flipped[::2, ::-1]                       # inconsistent orientation
    assert not is_closed_outward(V, flipped)
    gV, gF = grid(6, 4)
    assert not is_closed_outward(gV, gF)
    assert not is_closed_outward(V, np.zeros((0, 3), np.int64))
    # the paper's meshes have a few defects (the horse 19 boundary edges, the camel 31 bad edges)
    # but are closed enough: tiny holes
    assert is_closed_outward(horse.vertices, horse.faces)
    assert is_closed_outward(camel.vertices, camel.faces)
    assert not is_closed_outward(horse.vertices, horse.faces, max_open_fraction=0.0)


def test_vertex_normals_are_the_area_weighted_face_normals(rng):
    from dtviewer.core.meshio import VertexNormals, vertex_normals

    V, F = cylinder(10, 6)
    V = V + 0.01 * rng.standard_normal(V.shape)
    V = np.vstack([V, [[9.0, 9.0, 9.0]]])                 # an isolated vertex
    want = np.zeros_like(V)
    for f in F:                                           # the definition, one face at a time
        a, b, c = V[f]
        want[f] += np.cross(b - a, c - a)
    want[:-1] /= np.linalg.norm(want[:-1], axis=1, keepdims=True)
    normals = VertexNormals(F, len(V))
    np.testing.assert_allclose(normals(V), want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(normals(V)[-1], 0.0)
    np.testing.assert_allclose(vertex_normals(V, F), want, rtol=0, atol=1e-12)
    moved = V * [1.0, 2.0, 0.5]                           # the same topology, another pose
    np.testing.assert_allclose(normals(moved), vertex_normals(moved, F), rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="this topology has"):
        normals(V[:-1])
