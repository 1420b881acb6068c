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

from meshes import bend_twist, cylinder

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
