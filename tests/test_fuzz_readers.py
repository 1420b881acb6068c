"""Property-based fuzzing of every reader of a user's file (hypothesis).

Each reader is fed mutated copies of a valid file (bit flips, inserted, deleted, duplicated and
truncated bytes, numbers replaced by extreme ones), random bytes, and for the JSON and ``.npz``
formats random structures.  The only allowed outcomes are a valid result (checked: shapes, dtypes,
finiteness, index ranges) or the user-facing error class :class:`DtviewerError`; a crash with any
other exception, a hang or a result that breaks the invariants fails.  Each reader's run is bounded
to a few seconds (``max_examples``).
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from dtviewer.core.atomic import FLOAT32_MAX
from dtviewer.core.errors import DtviewerError
from dtviewer.core.markers import MAX_INDEX, Markers, read_cons, read_json, write_cons, write_json
from dtviewer.core.meshio import Mesh, load_mesh, load_npz_poses, write_obj, write_ply
from dtviewer.core.names import safe_name
from meshes import bend_twist, cylinder

#: examples per reader (a few seconds each); DTVIEWER_FUZZ_EXAMPLES=5000 fuzzes deeper
FUZZ = settings(max_examples=int(os.environ.get("DTVIEWER_FUZZ_EXAMPLES", "100")), deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])

#: numbers a hostile file would put where a count, index or coordinate goes
NASTY = [b"0", b"-1", b"1", b"3", b"-0", b"1e999", b"-1e999", b"1e39", b"nan", b"inf", b"1.5",
         b"99999999999999999999", b"4294967295", b"2147483648", b"-2147483649", b"1" + b"0" * 400, b""]
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", re.I)

V0, F0 = cylinder(6, 3)
WORK = Path(tempfile.mkdtemp(prefix="dtviewer-fuzz-"))


@st.composite
def mutated(draw, seed: bytes, max_ops: int = 4) -> bytes:
    """``seed`` with 1..max_ops random edits."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(["flip", "set", "insert", "delete", "dup", "truncate", "number", "number"]))
        n = len(data)
        if op == "flip" and n:
            i = draw(st.integers(0, n - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set" and n:
            data[draw(st.integers(0, n - 1))] = draw(st.integers(0, 255))
        elif op == "insert":
            i = draw(st.integers(0, n))
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete" and n:
            i = draw(st.integers(0, n - 1))
            del data[i:draw(st.integers(i + 1, min(n, i + 64)))]
        elif op == "dup" and n:
            i = draw(st.integers(0, n - 1))
            chunk = data[i:draw(st.integers(i + 1, min(n, i + 256)))]
            j = draw(st.integers(0, n))
            data[j:j] = chunk
        elif op == "truncate":
            del data[draw(st.integers(0, n)):]
        elif op == "number":
            spans = [m.span() for m in _NUMBER.finditer(bytes(data[:20000]))]
            if spans:
                a, b = spans[draw(st.integers(0, len(spans) - 1))]
                data[a:b] = draw(st.sampled_from(NASTY))
    return bytes(data)


def inputs(seed: bytes) -> st.SearchStrategy[bytes]:
    return st.one_of(mutated(seed), mutated(seed, 12), st.binary(max_size=600), st.just(b""))


def write(name: str, data: bytes) -> Path:
    p = WORK / name
    p.write_bytes(data)
    return p


def attempt(fn, *args):
    """``fn(*args)``: its result, or None when it raised the user-facing error (anything else fails)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return fn(*args)
        except DtviewerError as exc:
            assert str(exc).strip(), "an error needs a message"
            return None


def assert_valid_mesh(m: Mesh) -> None:
    V, F = m.vertices, m.faces
    assert V.dtype == np.float64 and V.ndim == 2 and V.shape[1] == 3 and len(V) > 0
    assert np.isfinite(V).all() and np.abs(V).max() <= FLOAT32_MAX
    assert F.dtype == np.int64 and F.ndim == 2 and F.shape[1] == 3 and len(F) > 0
    assert F.min() >= 0 and F.max() < len(V)


# ---------------------------------------------------------------------------
# meshes: OBJ, PLY, OFF, STL, GLB


def _seeds() -> dict[str, list[bytes]]:
    import trimesh

    V, F = V0, F0
    out: dict[str, list[bytes]] = {}
    write_obj(WORK / "seed.obj", V, F)
    quads = "".join(f"v {x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in V) + "vn 0 0 1\nvt 0.5 0.5\n"
    quads += "".join(f"f {a + 1}/1/1 {b + 1}/1/1 {c + 1}/1/1 {c + 1}/1/1\n" for a, b, c in F[:6])
    quads += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F[6:])
    out["obj"] = [(WORK / "seed.obj").read_bytes(), quads.encode()]
    write_ply(WORK / "seed.ply", V, F)
    ascii_ply = ("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
                 "property float z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n"
                 % (len(V), len(F)) + "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in V)
                 + "".join(f"3 {a} {b} {c}\n" for a, b, c in F))
    # polygons (a quad, a pentagon: a triangle with its last corner repeated) mixed with triangles,
    # which the PLY and OFF readers triangulate themselves
    polygons = [[a, b, c, c] for a, b, c in F[:6]] + [[a, b, c, c, c] for a, b, c in F[6:9]] + F[9:].tolist()
    ply_head = ("ply\nformat %s 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
                "property float z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n")
    poly_plies = [(ply_head % ("ascii", len(V), len(polygons))
                   + "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in V)
                   + "".join(f"{len(q)} " + " ".join(map(str, q)) + "\n" for q in polygons)).encode()]
    for fmt, e in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
        poly_plies.append((ply_head % (fmt, len(V), len(polygons))).encode()
                          + b"".join(struct.pack(e + "3f", *v) for v in V.tolist())
                          + b"".join(struct.pack(f"{e}B{len(q)}i", len(q), *q) for q in polygons))
    out["ply"] = [(WORK / "seed.ply").read_bytes(), ascii_ply.encode(), *poly_plies]
    off = f"OFF\n{len(V)} {len(F)} 0\n" + "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in V) + \
        "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    poly_off = f"OFF\n{len(V)} {len(polygons)} 0\n" + "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in V) + \
        "".join(f"{len(q)} " + " ".join(map(str, q)) + "\n" for q in polygons)
    out["off"] = [off.encode(), poly_off.encode()]
    tm = trimesh.Trimesh(V, F, process=False)
    out["stl"] = [trimesh.exchange.stl.export_stl(tm), trimesh.exchange.stl.export_stl_ascii(tm).encode()]
    from dtviewer.core.export import write_glb_sequence

    write_glb_sequence(WORK / "seed.glb", V, F, np.stack([V, bend_twist(V, 0.3, 0.1)]), ["a", "b"])
    out["glb"] = [(WORK / "seed.glb").read_bytes(), tm.export(file_type="glb")]
    return out


SEEDS = _seeds()


@pytest.mark.parametrize("fmt", ["obj", "ply", "off", "stl", "glb"])
def test_fuzz_mesh_readers(fmt):
    seeds = SEEDS[fmt]
    # the seeds themselves are valid and read back as the cylinder
    for s in seeds:
        m = load_mesh(write(f"ok.{fmt}", s))
        assert_valid_mesh(m)
        assert m.n_vertices == len(V0) or fmt == "stl"

    @FUZZ
    @given(st.one_of(*(inputs(s) for s in seeds)))
    def run(data):
        m = attempt(load_mesh, write(f"fuzz.{fmt}", data))
        if m is not None:
            assert_valid_mesh(m)

    run()


# ---------------------------------------------------------------------------
# .npz files: poses, correspondence, rig


def npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


_DTYPES = st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.uint64, np.complex128, np.bool_,
                           np.dtype("U6"), np.dtype("S3"), np.float16])


def any_array(shapes=None) -> st.SearchStrategy[np.ndarray]:
    shape = shapes if shapes is not None else hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=5)
    return hnp.arrays(_DTYPES, shape)


def npz_structures(keys: list[str], good: dict) -> st.SearchStrategy[bytes]:
    """npz archives holding some of ``keys``: random arrays, or the ``good`` array with its values,
    dtype or shape changed."""
    def variant(key):
        g = np.asarray(good[key])
        return st.one_of(any_array(), hnp.arrays(_DTYPES, st.just(g.shape)),
                         hnp.arrays(g.dtype, st.just(g.shape)) if g.dtype.kind in "fiu" else st.just(g),
                         st.just(g))

    return st.fixed_dictionaries({}, optional={k: variant(k) for k in keys}).map(npz_bytes)


def test_fuzz_poses_npz():
    n = len(V0)
    good = {"vertices": np.stack([V0, bend_twist(V0, 0.4, 0.2)]), "names": np.array(["a", "b"])}
    seed = npz_bytes(good)
    assert len(load_npz_poses(write("ok.npz", seed), n)) == 2

    @FUZZ
    @given(st.one_of(inputs(seed), npz_structures(["vertices", "poses", "names", "other"],
                                                  {**good, "poses": good["vertices"], "other": good["names"]})))
    def run(data):
        seq = attempt(load_npz_poses, write("fuzz.npz", data), n)
        if seq is not None:
            V = seq.vertices
            assert V.dtype == np.float64 and V.ndim == 3 and V.shape[1:] == (n, 3) and len(V) >= 1
            assert np.isfinite(V).all() and np.abs(V).max() <= FLOAT32_MAX
            assert len(seq.names) == len(V) and all(isinstance(s, str) and safe_name(s) for s in seq.names)

    run()


@pytest.fixture(scope="module")
def corr_seed():
    from dtviewer.core.correspondence import correspond

    idx = np.array([0, 5, 9, 14, 20, len(V0) - 1])
    corr = correspond(Mesh(V0, F0), Mesh(V0, F0), Markers(np.stack([idx, idx], 1)))
    corr.save(WORK / "corr.npz")
    return (WORK / "corr.npz").read_bytes()


def test_fuzz_correspondence_npz(corr_seed):
    from dtviewer.core.correspondence import load_correspondence

    mesh = Mesh(V0, F0)
    assert load_correspondence(write("ok-corr.npz", corr_seed), mesh, mesh) is not None
    with np.load(io.BytesIO(corr_seed), allow_pickle=False) as z:
        good = {k: z[k] for k in z.files}
    good["params"] = np.array(json.dumps(json.loads(str(good["params"]))))

    @FUZZ
    @given(st.one_of(inputs(corr_seed), npz_structures(list(good), good),
                     st.builds(lambda k, v: npz_bytes({**good, k: v}), st.sampled_from(list(good)),
                               any_array() | st.text(max_size=40).map(np.array))))
    def run(data):
        corr = attempt(load_correspondence, write("fuzz-corr.npz", data), mesh, mesh)
        if corr is not None:
            P = corr.pairs
            assert P.dtype == np.int64 and P.ndim == 2 and P.shape[1] == 2
            assert len(P) == 0 or (P.min() >= 0 and P.max() < len(F0))
            assert corr.deformed.shape == V0.shape and np.isfinite(corr.deformed).all()
            assert isinstance(corr.params, dict) and isinstance(corr.report, dict)

    run()


def test_fuzz_rig_npz():
    from dtviewer.core.subspace import load_target_basis

    target = Mesh(V0, F0)
    good = {"neutral": V0, "basis": np.stack([bend_twist(V0, 0.3, 0) - V0, V0 * 0.1]),
            "names": np.array(["bend", "grow"])}
    seed = npz_bytes(good)
    assert load_target_basis(write("ok-rig.npz", seed), target).K == 2

    @FUZZ
    @given(st.one_of(inputs(seed), npz_structures(list(good), good)))
    def run(data):
        rig = attempt(load_target_basis, write("fuzz-rig.npz", data), target)
        if rig is not None:
            assert rig.neutral.shape == V0.shape and np.isfinite(rig.neutral).all()
            B = rig.basis
            assert B.ndim == 3 and B.shape[1:] == V0.shape and len(B) >= 1 and np.isfinite(B).all()
            assert len(rig.names) == len(B) and len(set(rig.names)) == len(B)

    run()


# ---------------------------------------------------------------------------
# markers: .cons and JSON


def assert_valid_markers(m: Markers) -> None:
    P = m.pairs
    assert P.dtype == np.int64 and P.ndim == 2 and P.shape[1] == 2
    assert len(P) == 0 or (P.min() >= 0 and P.max() < MAX_INDEX)
    assert len(m.names) == len(P) and all(isinstance(s, str) for s in m.names)


def test_fuzz_cons():
    write_cons(WORK / "ok.cons", Markers(np.array([[0, 3], [10, 12], [25, 7]])))
    seed = (WORK / "ok.cons").read_bytes()
    assert len(read_cons(write("ok.cons", seed))) == 3

    @FUZZ
    @given(st.one_of(inputs(seed), st.text(max_size=200).map(str.encode)))
    def run(data):
        m = attempt(read_cons, write("fuzz.cons", data))
        if m is not None:
            assert_valid_markers(m)

    run()


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20)
INDEX_LIKE = st.one_of(st.integers(), st.integers(0, 40), st.floats(), st.booleans(), st.text(max_size=4),
                       st.none(), st.lists(st.integers(), max_size=2))


def json_bytes(obj) -> bytes:
    return json.dumps(obj, allow_nan=True).encode()


def test_fuzz_markers_json():
    write_json(WORK / "ok.json", Markers(np.array([[0, 3], [10, 12]]), ["nose", ""]))
    seed = (WORK / "ok.json").read_bytes()
    assert len(read_json(write("ok.json", seed))) == 2
    near = st.lists(st.fixed_dictionaries({"source": INDEX_LIKE, "target": INDEX_LIKE},
                                          optional={"name": JSON_VALUES}), max_size=5)

    @FUZZ
    @given(st.one_of(inputs(seed), JSON_VALUES.map(json_bytes),
                     near.map(lambda items: json_bytes({"format": "dtviewer-markers", "version": 1,
                                                        "markers": items})),
                     st.integers(1, 5000).map(lambda d: b"[" * d + b"]" * d)))
    def run(data):
        m = attempt(read_json, write("fuzz.json", data))
        if m is not None:
            assert_valid_markers(m)

    run()


# ---------------------------------------------------------------------------
# the project file (.dtvproj)


def test_fuzz_project():
    from dtviewer.app.project import Project, read_project, write_project
    from dtviewer.app.state import Marker

    write_project(WORK / "ok.dtvproj", Project(source=WORK / "s.obj", target=WORK / "t.obj",
                                               poses=[str(WORK / "poses")],
                                               markers=[Marker(0, 1, 2, "nose"), Marker(1, 5, 6, "")],
                                               correspondence=WORK / "c.npz", view={"color_mode": "field"},
                                               pins=[{"vertex": 3, "mode": "follow"}], source_pose=0))
    seed = (WORK / "ok.dtvproj").read_bytes()
    ok = read_project(write("ok.dtvproj", seed))
    assert len(ok.markers) == 2 and ok.source_pose == 0
    base = json.loads(seed)
    near = st.fixed_dictionaries({}, optional={k: JSON_VALUES for k in list(base) + ["marker_names", "pose_files"]}) \
        .map(lambda d: {**base, **d})
    old = st.fixed_dictionaries({"markers": st.lists(st.lists(INDEX_LIKE, max_size=3), max_size=3)},
                                optional={"marker_names": JSON_VALUES, "version": st.integers(-1, 6)})

    @FUZZ
    @given(st.one_of(inputs(seed), JSON_VALUES.map(json_bytes), near.map(json_bytes),
                     old.map(lambda d: json_bytes({"format": "dtviewer-project", "version": 1, **d})),
                     st.integers(1, 5000).map(lambda d: b'{"view": ' + b"[" * d + b"]" * d + b"}")))
    def run(data):
        project = attempt(read_project, write("fuzz.dtvproj", data))
        if project is not None:
            assert isinstance(project, Project)
            for m in project.markers:
                assert all(isinstance(v, int) and 0 <= v < MAX_INDEX for v in (m.id, m.source, m.target))
            assert all(p is None or isinstance(p, Path) for p in (project.source, project.target,
                                                                  project.correspondence))
            assert isinstance(project.view, dict) and all(isinstance(p, str) for p in project.poses)
            assert all(isinstance(p, dict) and isinstance(p["vertex"], int) for p in project.pins)

    run()
