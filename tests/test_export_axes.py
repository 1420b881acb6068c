"""The target's up axis (``--up-axis``): a Z-up target (Blender, many scans and CAD) stands up in
glTF clients (glTF is +Y up: the GLB node turns -90 degrees about X) and in USD (the stage says
``upAxis = "Z"``), with the vertices written as they are; ``y`` (the default) writes the bytes of
before.  Each test here failed before the option existed."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder

HALF = math.sqrt(0.5)


def glb_doc(path) -> dict:
    data = Path(path).read_bytes()
    (n,) = struct.unpack("<I", data[12:16])
    return json.loads(data[20:20 + n])


def node_matrix(node: dict) -> np.ndarray:
    """The node's local matrix T * R * S (glTF 2.0, 5.25), 3x3 part and translation as (4, 4)."""
    x, y, z, w = node.get("rotation", [0.0, 0.0, 0.0, 1.0])
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    M = np.eye(4)
    M[:3, :3] = R @ np.diag(node.get("scale", [1.0, 1.0, 1.0]))
    M[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return M


def world(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    X = np.asarray(X, np.float64)
    return X @ M[:3, :3].T + M[:3, 3]


def z_to_y(X: np.ndarray) -> np.ndarray:
    """A Z-up point as a Y-up client must show it: (x, y, z) -> (x, z, -y)."""
    X = np.asarray(X, np.float64)
    return np.stack([X[..., 0], X[..., 2], -X[..., 1]], axis=-1)


@pytest.fixture(scope="module")
def zup(tmp_path_factory):
    """A tube standing along +Z (a Z-up target), 3 poses, a rig of two blendshapes, exported with
    and without --up-axis z in glb, usd, npz and rig mode."""
    root = tmp_path_factory.mktemp("zup")
    V, F = cylinder(8, 6)                       # its axis is y: stand it along z
    Vz = np.stack([V[:, 0], -V[:, 2], V[:, 1]], axis=1)    # z_to_y(Vz) is V
    write_obj(root / "ref.obj", Vz, F)
    poses = np.stack([np.stack([P[:, 0], -P[:, 2], P[:, 1]], axis=1)
                      for P in (bend_twist(V, 0.2 * k, 0.1 * k) for k in range(1, 4))])
    np.savez(root / "poses.npz", vertices=poses)
    rig = root / "shapes"
    rig.mkdir()
    for name, (b, t) in {"bend": (0.5, 0.0), "twist": (0.0, 0.5)}.items():
        P = bend_twist(V, b, t)
        write_obj(rig / f"{name}.obj", np.stack([P[:, 0], -P[:, 2], P[:, 1]], axis=1), F)
    base = ["transfer", "--source", str(root / "ref.obj"), "--target", str(root / "ref.obj"),
            "--poses", str(root / "poses.npz"), "-q", "--normals"]
    runs = {"glb": ["--format", "glb"], "glb-y": ["--format", "glb", "--up-axis", "y"],
            "glb-z": ["--format", "glb", "--up-axis", "z"],
            "glb-z-cm": ["--format", "glb", "--up-axis", "Z", "--meters-per-unit", "0.01"],
            "usd": ["--format", "usd"], "usd-y": ["--format", "usd", "--up-axis", "y"],
            "usd-z": ["--format", "usd", "--up-axis", "z"], "npz": ["--format", "npz"],
            "rig": ["--format", "usda", "--target-basis", str(rig)],
            "rig-z": ["--format", "usda", "--target-basis", str(rig), "--up-axis", "z"],
            "rig-glb-z": ["--format", "glb", "--target-basis", str(rig), "--up-axis", "z"]}
    for name, extra in runs.items():
        assert main(base + extra + ["-o", str(root / name)]) == 0, name
    with np.load(root / "npz" / "sequence.npz", allow_pickle=False) as z:
        frames = z["vertices"]
    return dict(root=root, target=Vz, faces=F, frames=frames)


def test_y_writes_the_bytes_of_the_default(zup):
    root = zup["root"]
    for a, b, f in (("glb", "glb-y", "sequence.glb"), ("usd", "usd-y", "sequence.usdc")):
        assert (root / a / f).read_bytes() == (root / b / f).read_bytes()
        assert json.loads((root / a / "manifest.json").read_text())["up_axis"] == "y"
    doc = glb_doc(root / "glb" / "sequence.glb")
    assert set(doc["nodes"][0]) == {"mesh", "name"}            # no rotation, no scale: as before


def test_a_z_up_glb_turns_its_node_and_comes_out_y_up_in_world_space(zup):
    from dtviewer.core.export import read_glb

    root, Vz = zup["root"], zup["target"]
    for name, scale in (("glb-z", 1.0), ("glb-z-cm", 0.01)):
        path = root / name / "sequence.glb"
        node = glb_doc(path)["nodes"][0]
        assert node["rotation"] == [-HALF, 0.0, 0.0, HALF]     # -90 degrees about X, exactly
        assert ("scale" not in node) if scale == 1.0 else node["scale"] == [scale] * 3
        assert "matrix" not in node and "translation" not in node
        M = node_matrix(node)
        g = read_glb(path)
        # the vertex data are as they are (the node carries the turn) ...
        np.testing.assert_array_equal(g.base, read_glb(root / "glb" / "sequence.glb").base)
        np.testing.assert_array_equal(g.targets, read_glb(root / "glb" / "sequence.glb").targets)
        # ... and in world space the target stands along +Y: the rotated float32 target, exactly
        # up to the rotation matrix's rounding, and the frames to float32's
        base_world = world(M, g.base)
        expected = scale * z_to_y(g.base)
        diag = np.linalg.norm(np.ptp(expected, axis=0))
        assert np.abs(base_world - expected).max() <= 1e-12 * diag
        assert np.abs(world(M, g.base) - scale * z_to_y(Vz)).max() <= 2 * np.finfo(np.float32).eps * np.abs(Vz).max()
        frames_world = world(M, g.frames())
        err = np.abs(frames_world - scale * z_to_y(zup["frames"])).max()
        assert err <= 4 * np.finfo(np.float32).eps * scale * np.abs(zup["frames"]).max()
        # the tube's height (its extent along z in the file) is its extent along y in the world
        lo, hi = base_world.min(axis=0), base_world.max(axis=0)
        np.testing.assert_allclose(hi[1] - lo[1], scale * np.ptp(g.base[:, 2].astype(np.float64)), rtol=0,
                                   atol=1e-12 * diag)
        manifest = json.loads((root / name / "manifest.json").read_text())
        assert manifest["up_axis"] == "z"


def test_a_z_up_glb_passes_the_khronos_validator(zup):
    from test_export import issues, validate

    root = zup["root"]
    paths = [root / "glb-z" / "sequence.glb", root / "glb-z-cm" / "sequence.glb",
             root / "rig-z" / "animation.glb", root / "rig-glb-z" / "sequence.glb"]
    for p, r in validate(paths).items():
        assert r["issues"]["numErrors"] == 0 and r["issues"]["numWarnings"] == 0, issues(r)


def test_a_z_up_usd_stage_says_z_and_keeps_the_points(zup):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    root = zup["root"]
    stages = {name: Usd.Stage.Open(str(root / name / f"sequence.{sfx}"))
              for name, sfx in (("usd", "usdc"), ("usd-z", "usdc"), ("rig", "usda"), ("rig-z", "usda"))}
    assert UsdGeom.GetStageUpAxis(stages["usd"]) == "Y" and UsdGeom.GetStageUpAxis(stages["rig"]) == "Y"
    assert UsdGeom.GetStageUpAxis(stages["usd-z"]) == "Z" and UsdGeom.GetStageUpAxis(stages["rig-z"]) == "Z"
    for y, z in (("usd", "usd-z"), ("rig", "rig-z")):
        a = UsdGeom.Mesh(stages[y].GetDefaultPrim().GetChild("Mesh")).GetPointsAttr()
        b = UsdGeom.Mesh(stages[z].GetDefaultPrim().GetChild("Mesh")).GetPointsAttr()
        assert a.GetTimeSamples() == b.GetTimeSamples() == [0.0, 1.0, 2.0]
        for t in [Usd.TimeCode.Default()] + [Usd.TimeCode(i) for i in range(3)]:
            np.testing.assert_array_equal(np.asarray(a.Get(t)), np.asarray(b.Get(t)))
        if y == "usd":
            for i in range(3):
                np.testing.assert_array_equal(np.asarray(b.Get(Usd.TimeCode(i))),
                                              zup["frames"][i].astype(np.float32))
    for name in ("rig-z", "rig-glb-z"):                         # rig mode: the rig GLB turns too
        glb = "animation.glb" if name == "rig-z" else "sequence.glb"
        assert glb_doc(root / name / glb)["nodes"][0]["rotation"] == [-HALF, 0.0, 0.0, HALF]
        assert json.loads((root / name / "manifest.json").read_text())["up_axis"] == "z"
    assert "rotation" not in glb_doc(root / "rig" / "animation.glb")["nodes"][0]


@pytest.mark.parametrize("axis", ["x", "", None, "-z"])
def test_a_bad_up_axis_is_refused_before_anything_is_written(tmp_path, axis):
    from dtviewer.core.export import ExportError, export_sequence, write_glb_sequence
    from dtviewer.core.progress import run

    V, F = cylinder(8, 6)
    with pytest.raises(ExportError, match="up axis"):
        write_glb_sequence(tmp_path / "s.glb", V, F, V[None], ["a"], up_axis=axis)
    for fmt in ("glb", "obj"):
        with pytest.raises(ExportError, match="up axis"):
            run(export_sequence(tmp_path / fmt, V[None], F, ["a"], fmt, up_axis=axis))
    pxr = pytest.importorskip("pxr")
    assert pxr
    from dtviewer.core.usd import UsdError, write_usd_sequence

    with pytest.raises(UsdError, match="up axis"):
        write_usd_sequence(tmp_path / "s.usda", F, V[None], ["a"], up_axis=axis)
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_refuses_another_axis(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["transfer", "--source", "a.obj", "--target", "b.obj", "--poses", "p.npz", "-o", str(tmp_path / "o"),
              "--up-axis", "x"])
    assert "--up-axis" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _job(root: Path, options: str) -> Path:
    V, F = cylinder(8, 6)
    write_obj(root / "tube.obj", np.stack([V[:, 0], -V[:, 2], V[:, 1]], axis=1), F)
    np.savez(root / "bend.npz", vertices=np.stack([np.stack([P[:, 0], -P[:, 2], P[:, 1]], axis=1)
                                                   for P in (bend_twist(V, 0.3, 0.1), bend_twist(V, 0.6, 0.2))]))
    job = root / "job.toml"
    job.write_text(f'version = 1\n\n[options]\n{options}\n\n[sources]\ntube = "tube.obj"\n\n'
                   '[[characters]]\nname = "tube"\ntarget = "tube.obj"\n\n'
                   '[[clips]]\nname = "bend"\nsource = "tube"\nposes = "bend.npz"\n')
    return job


def test_a_batch_job_passes_its_up_axis_to_the_glb_and_the_manifest(tmp_path):
    job = _job(tmp_path, 'format = "glb"\nup_axis = "z"')
    assert main(["batch", str(job), "-o", str(tmp_path / "out"), "--workers", "1", "-q"]) == 0
    (glb,) = (tmp_path / "out").rglob("sequence.glb")
    assert glb_doc(glb)["nodes"][0]["rotation"] == [-HALF, 0.0, 0.0, HALF]
    assert json.loads((glb.parent / "manifest.json").read_text())["up_axis"] == "z"


def test_a_batch_job_with_another_up_axis_is_refused(tmp_path, capsys):
    job = _job(tmp_path, 'format = "glb"\nup_axis = "x"')
    assert main(["batch", str(job), "-o", str(tmp_path / "out"), "--workers", "1", "-q"]) != 0
    assert "up_axis" in capsys.readouterr().err
    assert list(tmp_path.rglob("*.glb")) == []
