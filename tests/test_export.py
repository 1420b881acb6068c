"""Export formats: obj / ply / npz / glb round-trip exactly; the GLB passes the Khronos validator."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dtviewer.core.export import (FORMATS, ExportError, export_sequence, output_paths, read_glb,
                                  write_glb_blendshapes, write_glb_sequence)
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from meshes import bend_twist, cylinder

HERE = Path(__file__).resolve().parent
VALIDATOR_JS = HERE / "gltf_validate.js"
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
EPS32 = 2.0 ** -24  # float32 unit roundoff


@pytest.fixture
def seq(rng):
    """A cylinder reference and 5 bent/twisted frames with float64 noise (stresses float32 rounding)."""
    V, F = cylinder()
    frames = np.stack([bend_twist(V, b, t) for b, t in np.linspace([0.2, 0.1], [1.2, 1.5], 5)])
    frames += rng.normal(scale=1e-3, size=frames.shape)
    names = [f"pose-{i:02d}" for i in range(len(frames))]
    return V, F, frames, names


def glb_json(path) -> dict:
    data = Path(path).read_bytes()
    magic, version, length = struct.unpack("<4sII", data[:12])
    assert (magic, version, length) == (b"glTF", 2, len(data))
    n, kind = struct.unpack("<I4s", data[12:20])
    assert kind == b"JSON"
    return json.loads(data[20:20 + n])


def validate(paths) -> dict:
    """Khronos glTF validator reports, {path: report}; skip outside CI when node/validator is missing."""
    node = shutil.which("node")
    if node is None:
        msg = "node is not installed (needed for the Khronos glTF validator, npm package gltf-validator)"
        pytest.fail(msg) if IN_CI else pytest.skip(msg)
    proc = subprocess.run([node, str(VALIDATOR_JS), *map(str, paths)], capture_output=True, text=True,
                          timeout=300)
    if proc.returncode == 3:
        msg = f"gltf-validator npm package missing: {proc.stderr.strip()}"
        pytest.fail(msg) if IN_CI else pytest.skip(msg)
    assert proc.returncode in (0, 1), proc.stderr
    return {Path(k): v for k, v in json.loads(proc.stdout).items()}


def issues(report) -> list[tuple[str, str]]:
    return [(m["code"], m.get("pointer", "")) for m in report["issues"]["messages"]]


# ---------------------------------------------------------------------------
# obj / ply / npz


@pytest.mark.parametrize("fmt", ["obj", "ply"])
@pytest.mark.parametrize("normals", [False, True])
def test_per_frame_formats_round_trip_float32_exact(tmp_path, seq, fmt, normals):
    V, F, frames, names = seq
    paths = run(export_sequence(tmp_path, frames, F, names, fmt, normals=normals))
    assert paths == [tmp_path / f"{n}.{fmt}" for n in names]
    for X, p in zip(frames, paths):
        back = load_mesh(p)
        np.testing.assert_array_equal(back.vertices.astype(np.float32), X.astype(np.float32))
        np.testing.assert_array_equal(back.faces, F)
    if fmt == "obj" and normals:
        text = paths[0].read_text()
        assert text.count("\nvn ") == len(V) and f"f {F[0, 0] + 1}//{F[0, 0] + 1} " in text


def test_npz_round_trips_float64_exact_without_pickle(tmp_path, seq):
    V, F, frames, names = seq
    (path,) = run(export_sequence(tmp_path, frames, F, names, "npz"))
    with np.load(path, allow_pickle=False) as data:
        assert sorted(data.keys()) == ["faces", "names", "vertices"]
        np.testing.assert_array_equal(data["vertices"], frames)
        assert data["vertices"].dtype == np.float64
        np.testing.assert_array_equal(data["faces"], F)
        assert data["names"].tolist() == names


@pytest.mark.parametrize("fmt", FORMATS)
def test_existing_outputs_are_refused_before_writing_then_overwritten_with_force(tmp_path, seq, fmt):
    V, F, frames, names = seq
    paths = output_paths(tmp_path, names, fmt)
    paths[-1].write_bytes(b"keep")
    before = sorted(tmp_path.iterdir())
    with pytest.raises(ExportError, match="--force"):
        run(export_sequence(tmp_path, frames, F, names, fmt, reference=V))
    assert sorted(tmp_path.iterdir()) == before and paths[-1].read_bytes() == b"keep"
    run(export_sequence(tmp_path, frames, F, names, fmt, force=True, reference=V))
    assert paths[-1].read_bytes() != b"keep"
    assert not list(tmp_path.glob(".*.part"))


def test_cancelled_glb_export_leaves_no_file(tmp_path, seq):
    V, F, frames, names = seq
    gen = export_sequence(tmp_path, frames, F, names, "glb", reference=V)
    first = next(gen)
    assert (first.phase, first.done, first.total) == ("export", 1, len(frames) + 1)
    gen.close()
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# glb: transferred sequence


def test_glb_sequence_round_trip(tmp_path, seq):
    V, F, frames, names = seq
    (path,) = run(export_sequence(tmp_path, frames, F, names, "glb", reference=V, fps=30))
    assert path == tmp_path / "sequence.glb"
    g = read_glb(path)
    base32 = V.astype(np.float32)
    np.testing.assert_array_equal(g.base, base32)
    np.testing.assert_array_equal(g.faces, F)
    # the deltas are the float32 of (frame - stored base): base + delta equals the frame
    # up to the rounding of the delta alone
    np.testing.assert_array_equal(g.targets, (frames - base32.astype(np.float64)).astype(np.float32))
    err = np.abs(g.base.astype(np.float64) + g.targets.astype(np.float64) - frames)
    assert (err <= EPS32 * np.abs(frames - base32) + 1e-300).all()
    assert (g.frames() == g.base.astype(np.float64) + g.targets.astype(np.float64)).all()
    assert g.target_names == names and g.frame_names == names
    np.testing.assert_array_equal(g.weights, np.eye(len(frames), dtype=np.float32))
    np.testing.assert_array_equal(g.times, (np.arange(len(frames)) / 30.0).astype(np.float32))
    assert g.interpolation == "LINEAR" and g.normal_targets is None
    # trimesh (another reader) sees the base mesh with the same vertices and faces
    base = load_mesh(path)
    np.testing.assert_array_equal(base.vertices, base32.astype(np.float64))
    np.testing.assert_array_equal(base.faces, F)


def test_glb_structure_follows_the_spec(tmp_path, seq):
    V, F, frames, names = seq
    path = write_glb_sequence(tmp_path / "s.glb", V, F, frames, names, 24.0, normals=True)
    doc = glb_json(path)
    g = read_glb(path)
    acc, views = doc["accessors"], doc["bufferViews"]
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["scenes"][doc["scene"]]["nodes"] == [0] and doc["nodes"][0]["mesh"] == 0
    mesh = doc["meshes"][0]
    assert mesh["weights"] == [0.0] * len(frames) and mesh["extras"]["targetNames"] == names
    # POSITION: float32 with exact min/max on the base and on every morph target
    positions = [prim["attributes"]["POSITION"]] + [t["POSITION"] for t in prim["targets"]]
    for i, data in zip(positions, [g.base, *g.targets]):
        a = acc[i]
        assert (a["componentType"], a["type"], a["count"]) == (5126, "VEC3", len(V))
        assert a["min"] == data.min(0).tolist() and a["max"] == data.max(0).tolist()
    assert all(set(t) == {"POSITION", "NORMAL"} for t in prim["targets"])
    normal = np.linalg.norm(read_glb_attr(path, prim["attributes"]["NORMAL"]), axis=1)
    np.testing.assert_allclose(normal, 1.0, atol=1e-6)
    ind = acc[prim["indices"]]
    assert ind["componentType"] == 5123 and ind["count"] == F.size  # UNSIGNED_SHORT: n < 65535
    assert views[ind["bufferView"]]["target"] == 34963
    assert all(views[acc[i]["bufferView"]]["target"] == 34962 for i in positions)
    assert all(v["byteOffset"] % 4 == 0 for v in views)
    (anim,) = doc["animations"]
    (ch,) = anim["channels"]
    assert ch["target"] == {"node": 0, "path": "weights"}
    smp = anim["samplers"][ch["sampler"]]
    t_in, w_out = acc[smp["input"]], acc[smp["output"]]
    assert (t_in["count"], t_in["componentType"], t_in["min"], t_in["max"]) == (
        len(frames), 5126, [0.0], [float(np.float32((len(frames) - 1) / 24.0))])
    assert w_out["count"] == len(frames) ** 2 and smp["interpolation"] == "LINEAR"


def read_glb_attr(path, index):
    """One accessor's data through pygltflib directly (an independent reader for a dense accessor)."""
    import pygltflib

    gl = pygltflib.GLTF2.load_binary(str(path))
    a = gl.accessors[index]
    v = gl.bufferViews[a.bufferView]
    return np.frombuffer(gl.binary_blob(), "<f4", a.count * 3, v.byteOffset + a.byteOffset).reshape(-1, 3)


def test_glb_default_base_is_frame_0_and_step_interpolation(tmp_path, seq):
    V, F, frames, names = seq
    path = write_glb_sequence(tmp_path / "s.glb", frames[0], F, frames, names, interpolation="step")
    g = read_glb(path)
    np.testing.assert_array_equal(g.base, frames[0].astype(np.float32))
    assert g.interpolation == "STEP"
    # frame 0's target holds only what float32 rounding of the base lost
    assert (np.abs(g.targets[0]) <= EPS32 * np.abs(frames[0])).all()
    (p2,) = run(export_sequence(tmp_path / "b", frames, F, names, "glb"))
    np.testing.assert_array_equal(read_glb(p2).base, frames[0].astype(np.float32))


@pytest.mark.parametrize("kwargs, match", [
    (dict(fps=0), "fps"), (dict(fps=float("nan")), "fps"), (dict(interpolation="CUBIC"), "interpolation"),
    (dict(reference=np.zeros((3, 3))), "frames must be"), (dict(names=["a"]), "names"),
])
def test_glb_bad_arguments_raise_before_writing(tmp_path, seq, kwargs, match):
    V, F, frames, names = seq
    kwargs = {"reference": V, **kwargs}
    names = kwargs.pop("names", names)
    with pytest.raises(ExportError, match=match):
        run(export_sequence(tmp_path / "out", frames, F, names, "glb", **kwargs))
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------
# glb: blendshapes (subspace transfer)


@pytest.fixture
def rig(rng):
    V, F = cylinder()
    B = np.zeros((4, len(V), 3))
    B[0, :20] = rng.normal(size=(20, 3))       # local: stored sparse
    B[1] = rng.normal(scale=0.1, size=V.shape)  # global: stored dense
    B[2, 7] = (0.0, 0.0, 1.0)                   # a single vertex
    # B[3] stays zero: an accessor without data (all zeros)
    W = rng.normal(size=(9, 4))
    return V, F, B, W, [f"f{i}" for i in range(9)], ["local", "global", "one", "zero"]


def test_glb_blendshapes_round_trip(tmp_path, rig):
    V, F, B, W, names, tnames = rig
    path = write_glb_blendshapes(tmp_path / "rig.glb", V, F, B, W, names, tnames, 30.0)
    g = read_glb(path)
    np.testing.assert_array_equal(g.base, V.astype(np.float32))
    np.testing.assert_array_equal(g.faces, F)
    np.testing.assert_array_equal(g.targets, B.astype(np.float32))
    np.testing.assert_array_equal(g.weights, W.astype(np.float32))
    np.testing.assert_array_equal(g.times, (np.arange(9) / 30.0).astype(np.float32))
    assert g.target_names == tnames and g.frame_names == names
    expected = V + np.einsum("fk,knc->fnc", W, B)
    np.testing.assert_allclose(g.frames(), expected, rtol=0, atol=1e-5 * np.abs(expected).max())
    doc = glb_json(path)
    targets = [doc["accessors"][t["POSITION"]] for t in doc["meshes"][0]["primitives"][0]["targets"]]
    assert [("sparse" in a, "bufferView" in a) for a in targets] == [
        (True, False), (False, True), (True, False), (False, False)]
    assert targets[0]["sparse"]["count"] == 20 and targets[2]["sparse"]["count"] == 1
    for a, d in zip(targets, g.targets):
        assert a["min"] == d.min(0).tolist() and a["max"] == d.max(0).tolist()
    dense = read_glb(write_glb_blendshapes(tmp_path / "dense.glb", V, F, B, W, names, tnames, sparse=False))
    np.testing.assert_array_equal(dense.targets, g.targets)
    assert (tmp_path / "dense.glb").stat().st_size > path.stat().st_size


@pytest.mark.parametrize("change, match", [
    (dict(B=np.zeros((4, 5, 3))), "basis"), (dict(W=np.zeros((9, 3))), "weights"),
    (dict(tnames=["a"]), "target names"), (dict(names=["a"]), "frame names"),
])
def test_glb_blendshapes_bad_shapes(tmp_path, rig, change, match):
    V, F, B, W, names, tnames = rig
    args = {"B": B, "W": W, "names": names, "tnames": tnames, **change}
    with pytest.raises(ExportError, match=match):
        write_glb_blendshapes(tmp_path / "x.glb", V, F, args["B"], args["W"], args["names"], args["tnames"])
    assert not (tmp_path / "x.glb").exists()


# ---------------------------------------------------------------------------
# Khronos validator


def test_glb_files_pass_the_khronos_validator_with_0_errors(tmp_path, seq, rig):
    V, F, frames, names = seq
    files = [
        write_glb_sequence(tmp_path / "seq.glb", V, F, frames, names),
        write_glb_sequence(tmp_path / "seq-normals-step.glb", V, F, frames, names, 12.5, normals=True,
                           interpolation="STEP"),
        write_glb_sequence(tmp_path / "one-frame.glb", V, F, frames[:1], names[:1]),
        write_glb_blendshapes(tmp_path / "rig.glb", *rig, normals=True),
    ]
    # a control: the validator does read the data (a wrong POSITION min is an error)
    bad = tmp_path / "bad.glb"
    data = bytearray(files[0].read_bytes())
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    broken = doc["meshes"][0]["primitives"][0]["targets"][1]["POSITION"]
    doc["accessors"][broken]["min"][0] -= 1.0
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    body = bytes(data[:12]) + struct.pack("<I", len(text)) + b"JSON" + text + bytes(data[20 + n:])
    bad.write_bytes(body[:8] + struct.pack("<I", len(body)) + body[12:])
    reports = validate(files + [bad])
    for f in files:
        r = reports[f]
        assert r["issues"]["numErrors"] == 0, issues(r)
        assert r["issues"]["numWarnings"] == 0, issues(r)
        assert r["info"]["hasMorphTargets"] and r["info"]["animationCount"] == 1
    assert ("ACCESSOR_MIN_MISMATCH", f"/accessors/{broken}/min/0") in issues(reports[bad])


def test_large_mesh_uses_unsigned_int_indices(tmp_path):
    from meshes import grid

    V, F = grid(260, 260)  # 68,121 vertices: past UNSIGNED_SHORT
    B = np.zeros((2, len(V), 3))
    B[0, -1] = (0.0, 0.0, 0.5)  # one vertex beyond index 65535: sparse with UNSIGNED_INT indices
    B[1, :, 2] = np.sin(V[:, 0])
    path = write_glb_blendshapes(tmp_path / "big.glb", V, F, B, np.eye(2), ["a", "b"], ["tip", "wave"])
    doc = glb_json(path)
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["indices"]]["componentType"] == 5125
    assert doc["accessors"][prim["targets"][0]["POSITION"]]["sparse"]["indices"]["componentType"] == 5125
    g = read_glb(path)
    np.testing.assert_array_equal(g.faces, F)
    np.testing.assert_array_equal(g.targets, B.astype(np.float32))
    r = validate([path])[path]
    assert r["issues"]["numErrors"] == 0, issues(r)


def test_camel_24_frame_glb_size_and_validity(tmp_path, camel):
    """24 frames on the camel (21,887 vertices): dense float32 deltas dominate the size."""
    rng = np.random.default_rng(7)
    phase = rng.uniform(0, 2 * np.pi, size=(24, 1, 3))
    frames = camel.vertices[None] + 0.02 * np.sin(3 * camel.vertices[None] + phase)
    names = [f"camel-{i:02d}" for i in range(24)]
    (path,) = run(export_sequence(tmp_path, frames, camel.faces, names, "glb", reference=camel.vertices))
    n, m = camel.n_vertices, camel.n_faces
    payload = 12 * n * (24 + 1) + 2 * 3 * m + 4 * 24 + 4 * 24 * 24  # deltas, base, indices, animation
    size = path.stat().st_size
    print(f"\ncamel 24-frame GLB: {size} bytes ({size / 2**20:.2f} MiB), binary payload {payload}")
    assert payload <= size <= payload + 16384  # JSON and padding stay small
    g = read_glb(path)
    np.testing.assert_array_equal(g.faces, camel.faces)
    err = np.abs(g.frames() - frames)
    assert (err <= EPS32 * np.abs(frames - camel.vertices.astype(np.float32)) + 1e-300).all()
    r = validate([path])[path]
    assert r["issues"]["numErrors"] == 0, issues(r)


# ---------------------------------------------------------------------------
# CLI


def test_cli_transfer_writes_glb_with_fps(tmp_path, seq):
    from dtviewer.cli import main
    from dtviewer.core.meshio import write_obj

    V, F, frames, names = seq
    write_obj(tmp_path / "ref.obj", V, F)
    poses = tmp_path / "poses"
    for X, name in zip(frames[:3], names):
        write_obj(poses / f"{name}.obj", X, F)
    out = tmp_path / "out"
    args = ["transfer", "--source", str(tmp_path / "ref.obj"), "--target", str(tmp_path / "ref.obj"),
            "--poses", str(poses), "-o", str(out), "-q"]
    assert main(args + ["--format", "npz"]) == 0
    assert main(args + ["--format", "glb", "--fps", "12", "--force"]) == 0
    g = read_glb(out / "sequence.glb")
    with np.load(out / "sequence.npz", allow_pickle=False) as data:
        result = data["vertices"]
    ref = load_mesh(tmp_path / "ref.obj").vertices
    np.testing.assert_array_equal(g.base, ref.astype(np.float32))
    np.testing.assert_array_equal(g.targets, (result - ref.astype(np.float32)).astype(np.float32))
    np.testing.assert_array_equal(g.times, (np.arange(3) / 12.0).astype(np.float32))
    assert g.target_names == names[:3]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["output_format"] == "glb"
    assert main(args + ["--format", "glb", "--fps", "0", "--force"]) == 2


# -- frames written on worker threads while the next ones are solved ---------------------------

def _solved_scene():
    from dtviewer.core.meshio import Mesh
    from dtviewer.core.transfer import Transfer

    V, F = cylinder(12, 9)
    source, target = Mesh(V, F, name="src"), Mesh(V * [1.0, 1.3, 0.8], F, name="tgt")
    poses = np.stack([bend_twist(V, 0.1 * k, 0.05 * k) for k in range(1, 8)])
    T = Transfer(target, None, source=source)
    T.BATCH = 3                             # several batches: frames are written while others are solved
    return source, target, poses, T


@pytest.mark.parametrize("fmt, normals", [("obj", False), ("obj", True), ("ply", True)])
def test_the_transfer_export_writes_the_bytes_export_sequence_writes(tmp_path, fmt, normals):
    from dtviewer.core.transfer_export import export_transfer_iter

    _, target, poses, T = _solved_scene()
    names = [f"run-{k}" for k in range(1, len(poses) + 1)]
    frames = run(T.sequence(poses))
    run(export_sequence(tmp_path / "one", frames, target.faces, names, fmt, normals=normals))
    items = []
    done = run(export_transfer_iter(tmp_path / "two", target, poses, names, transfer=T, fmt=fmt, normals=normals),
               items.append)
    assert [p.name for p in done.outputs] == [f"{n}.{fmt}" for n in names]
    for n in names:
        assert (tmp_path / "two" / f"{n}.{fmt}").read_bytes() == (tmp_path / "one" / f"{n}.{fmt}").read_bytes(), n
    # the progress is unchanged: every pose solved, then every file in frame order
    assert [(p.phase, p.done) for p in items] == [("transfer", k) for k in range(1, 8)] + \
        [("export", k) for k in range(1, 8)]
    assert [p.message for p in items if p.phase == "export"] == [f"{n}.{fmt}" for n in names]


@pytest.mark.parametrize("bad", [np.nan, 1e39])
def test_a_bad_frame_stops_the_writer_with_check_frames_error_and_nothing_in_place(tmp_path, seq, bad):
    from dtviewer.core.atomic import StagedOutput
    from dtviewer.core.export import FrameWriter, check_frames

    _, F, V, names = seq
    V = V.copy()
    V[2, 5, 1] = bad
    with pytest.raises(ExportError) as want:
        check_frames(V, names, "obj")
    written = []
    with pytest.raises(ExportError) as got:
        with StagedOutput(tmp_path / "out", [f"{n}.obj" for n in names]) as out:
            writer = FrameWriter(out, names, F, "obj", V.shape[1])
            writer._frame.write = lambda path, X: written.append(path.name)    # noqa: SLF001
            try:
                for i, X in enumerate(V):
                    writer.submit(i, X)
                run(writer.finish(V))
            finally:
                writer.close()
    assert str(got.value) == str(want.value)
    assert set(written) <= {f"{n}.obj" for n in names[:2]}   # nothing from the bad frame on
    assert not (tmp_path / "out").exists()


def test_closing_the_transfer_export_while_frames_are_written_leaves_nothing(tmp_path):
    from dtviewer.core.transfer_export import export_transfer_iter

    _, target, poses, T = _solved_scene()
    work = export_transfer_iter(tmp_path / "out", target, poses, [f"f{k}" for k in range(len(poses))],
                                transfer=T, normals=True)
    for p in work:
        if p.phase == "transfer" and p.done == 4:     # the first batch's files are being written
            work.close()
            break
    assert not (tmp_path / "out").exists()
