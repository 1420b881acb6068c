"""A batch pair is redone when its target's materials change: a GLB (or USD) carries the colours of
the target's ``.mtl`` and the images it maps (a ``.gltf``'s images too), but the pair's key held the
mesh file's bytes only, so a rerun after the artist changed a colour or a texture skipped the pair and
kept the old materials (a fresh run into another folder gave other bytes)."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.batch import load_job, looks_sha256, pair_inputs, pair_key, plan
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder


def png(rgb: tuple[int, int, int]) -> bytes:
    """A 1x1 PNG of colour ``rgb``."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" + bytes(rgb))) + chunk(b"IEND", b""))


def library(root: Path, fmt: str = "glb") -> Path:
    root.mkdir(parents=True, exist_ok=True)
    V, F = cylinder(10, 6)
    write_obj(root / "tube.obj", V, F)
    write_obj(root / "plain.obj", V * np.array([1.2, 1.0, 1.2]), F)
    text = (root / "plain.obj").read_text()
    at = text.index("\nf ") + 1
    (root / "char.obj").write_text("mtllib char.mtl\n" + text[:at] + "usemtl skin\n" + text[at:])
    (root / "char.mtl").write_text("newmtl skin\nKd 0.8 0.2 0.2\nmap_Kd skin.png\n")
    (root / "skin.png").write_bytes(png((200, 50, 50)))
    (root / "poses").mkdir()
    for k in (1, 2):
        write_obj(root / "poses" / f"bend-{k}.obj", bend_twist(V, 0.3 * k, 0.2), F)
    job = root / "job.toml"
    job.write_text(f'version = 1\n[options]\nformat = "{fmt}"\n[sources]\ntube = "tube.obj"\n'
                   '[[characters]]\nname = "char"\ntarget = "char.obj"\n'
                   '[[clips]]\nname = "bend"\nsource = "tube"\nposes = "poses"\n')
    return job


def _run(job: Path, out: Path) -> list[str]:
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    return [r["status"] for r in json.loads((out / "batch-report.json").read_text())["pairs"]]


def test_a_changed_mtl_colour_or_texture_redoes_the_pair(tmp_path):
    job = library(tmp_path)
    out = tmp_path / "out"
    glb = out / "char" / "bend" / "sequence.glb"
    assert _run(job, out) == ["done"]
    before = glb.read_bytes()
    assert _run(job, out) == ["skipped"]
    (tmp_path / "char.mtl").write_text("newmtl skin\nKd 0.1 0.9 0.3\nmap_Kd skin.png\n")
    assert _run(job, out) == ["done"]                            # was "skipped", the old colour kept
    assert _run(job, tmp_path / "fresh") == ["done"]
    assert glb.read_bytes() == (tmp_path / "fresh" / "char" / "bend" / "sequence.glb").read_bytes() != before
    (tmp_path / "skin.png").write_bytes(png((10, 250, 10)))
    assert _run(job, out) == ["done"]
    assert _run(job, out) == ["skipped"]
    manifest = json.loads((out / "char" / "bend" / "manifest.json").read_text())
    assert manifest["batch"]["inputs"]["target_looks"]["sha256"] == looks_sha256(tmp_path / "char.obj")


def test_what_the_materials_hash_covers(tmp_path):
    job = library(tmp_path)
    assert job.is_file()
    assert looks_sha256(tmp_path / "plain.obj") is None           # no mtllib: the pair's key as before
    first = looks_sha256(tmp_path / "char.obj")
    (tmp_path / "char.mtl").rename(tmp_path / "gone.mtl")
    missing = looks_sha256(tmp_path / "char.obj")
    (tmp_path / "gone.mtl").rename(tmp_path / "char.mtl")
    assert first is not None and missing is not None and missing != first
    assert looks_sha256(tmp_path / "char.obj") == first
    gltf = tmp_path / "char.gltf"
    gltf.write_text(json.dumps({"asset": {"version": "2.0"}, "images": [{"uri": "skin%20a.png"},
                                                                        {"uri": "data:image/png;base64,AAAA"}]}))
    assert looks_sha256(gltf) is not None
    (tmp_path / "skin a.png").write_bytes(png((1, 2, 3)))
    with_image = looks_sha256(gltf)
    (tmp_path / "skin a.png").write_bytes(png((1, 2, 4)))
    assert with_image != looks_sha256(gltf) != first
    gltf.write_text(json.dumps({"asset": {"version": "2.0"}, "images": [{"uri": "data:image/png;base64,AAAA"}]}))
    assert looks_sha256(gltf) is None


def _tree(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name != "batch-report.json"}


def test_a_moved_library_redoes_the_obj_pairs_whose_mtllib_would_name_no_file(tmp_path):
    # the library moved, the output folder kept: the OBJ frames name the .mtl by its path from the
    # pair's folder, which changed (the rerun skipped the pair, its mtllib lines naming no file)
    job = library(tmp_path / "lib", fmt="obj")
    out = tmp_path / "out"
    assert _run(job, out) == ["done"]
    (tmp_path / "moved").mkdir()
    (tmp_path / "lib").rename(tmp_path / "moved" / "lib")
    job = tmp_path / "moved" / "lib" / "job.toml"
    assert _run(job, out) == ["done"]
    frame = (out / "char" / "bend" / "bend-1.obj").read_text()
    assert [ln for ln in frame.splitlines() if ln.startswith("mtllib")] == ["mtllib ../../../moved/lib/char.mtl"]
    assert (out / "char" / "bend" / "../../../moved/lib/char.mtl").is_file()
    assert _run(job, tmp_path / "fresh") == ["done"]
    assert _tree(out) == _tree(tmp_path / "fresh")
    assert _run(job, out) == ["skipped"]


def test_a_target_renamed_with_the_same_bytes_redoes_the_pair(tmp_path):
    # the GLB's node is named after the target's file: a rerun after the character's file was renamed
    # (same bytes) skipped the pair and kept the old name
    job = library(tmp_path)
    out = tmp_path / "out"
    assert _run(job, out) == ["done"]
    before = (out / "char" / "bend" / "sequence.glb").read_bytes()
    (tmp_path / "char.obj").rename(tmp_path / "hero.obj")
    job.write_text(job.read_text().replace('target = "char.obj"', 'target = "hero.obj"'))
    assert _run(job, out) == ["done"]
    assert _run(job, tmp_path / "fresh") == ["done"]
    after = (out / "char" / "bend" / "sequence.glb").read_bytes()
    assert after == (tmp_path / "fresh" / "char" / "bend" / "sequence.glb").read_bytes() != before
    assert b'"hero"' in after and b'"char"' not in after


def _change_looks(root: Path) -> None:
    (root / "char.mtl").write_text("newmtl skin\nKd 0.1 0.9 0.3\nmap_Kd skin.png\n")
    (root / "skin.png").write_bytes(png((10, 250, 10)))


@pytest.mark.parametrize("fmt", ["npz", "ply", "obj"])
def test_a_format_that_carries_no_looks_keeps_its_pair_after_a_material_change(tmp_path, fmt):
    # the key held the .mtl and its images whatever the format: an NPZ, PLY or OBJ pair (whose outputs
    # hold nothing of them: an OBJ's frames name the .mtl by its path) was redone for the same bytes
    job = library(tmp_path, fmt=fmt)
    out = tmp_path / "out"
    assert _run(job, out) == ["done"]
    _change_looks(tmp_path)
    assert _run(job, out) == ["skipped"]                          # was "done"
    assert _run(job, tmp_path / "fresh") == ["done"]
    assert _tree(out) == _tree(tmp_path / "fresh")                # the same outputs: nothing to redo
    inputs = json.loads((out / "char" / "bend" / "manifest.json").read_text())["batch"]["inputs"]
    assert set(inputs) == {"target", "source"} | ({"target_mtllibs"} if fmt == "obj" else set())


def test_an_obj_pair_is_redone_when_its_material_library_is_gone_or_back(tmp_path, capsys):
    # the OBJ frames name the libraries found: one gone (or found again) changes them
    job = library(tmp_path, fmt="obj")
    out = tmp_path / "out"
    frame = out / "char" / "bend" / "bend-1.obj"
    assert _run(job, out) == ["done"]
    assert "mtllib char.mtl" in frame.read_text().replace("../../../", "")
    (tmp_path / "char.mtl").rename(tmp_path / "gone.mtl")
    capsys.readouterr()
    assert _run(job, out) == ["done"]
    assert "'char.mtl' named by its mtllib are not found beside it" in capsys.readouterr().err
    assert "mtllib" not in frame.read_text()
    (tmp_path / "gone.mtl").rename(tmp_path / "char.mtl")
    assert _run(job, out) == ["done"]
    assert _run(job, tmp_path / "fresh") == ["done"]
    assert _tree(out) == _tree(tmp_path / "fresh")


@pytest.mark.parametrize("fmt", ["glb", "usda"])
def test_a_format_that_carries_looks_redoes_its_pair_after_a_material_change(tmp_path, fmt):
    job = library(tmp_path, fmt=fmt)
    out = tmp_path / "out"
    assert _run(job, out) == ["done"]
    before = _tree(out)
    _change_looks(tmp_path)
    assert _run(job, out) == ["done"]
    assert _run(job, tmp_path / "fresh") == ["done"]
    assert _tree(out) == _tree(tmp_path / "fresh") != before
    assert _run(job, out) == ["skipped"]


def test_a_pair_made_when_every_format_keyed_the_looks_is_kept_while_they_are_the_same(tmp_path):
    # an NPZ pair finished by the version before: its key held the materials' bytes (target_looks)
    job = library(tmp_path, fmt="npz")
    out = tmp_path / "out"
    assert _run(job, out) == ["done"]
    task = plan(load_job(job), out)[1][0]
    hashes, poses = pair_inputs(task)
    path = out / "char" / "bend" / "manifest.json"
    manifest = json.loads(path.read_text())
    looks = looks_sha256(tmp_path / "char.obj")
    manifest["batch"]["key"] = pair_key({**hashes, "target_looks": looks}, poses, task.options)
    manifest["batch"]["inputs"]["target_looks"] = {"path": str(tmp_path / "char.obj"), "sha256": looks}
    path.write_text(json.dumps(manifest, indent=1) + "\n")
    made = _tree(out)
    assert _run(job, out) == ["skipped"]                          # not redone after the upgrade
    assert _tree(out) == made
    _change_looks(tmp_path)
    assert _run(job, out) == ["done"]                             # made with other materials: once
    assert _run(job, out) == ["skipped"]


def _with_uv(obj: Path) -> None:
    """Give ``obj`` a texture coordinate per vertex (``f v/vt``), so that its texture is exported."""
    lines = obj.read_text().splitlines()
    n = sum(line.startswith("v ") for line in lines)
    out = [("f " + " ".join(f"{i}/{i}" for i in line.split()[1:])) if line.startswith("f ") else line for line in lines]
    at = next(i for i, line in enumerate(out) if line.startswith("usemtl"))
    uv = [f"vt {k % 10 / 10:.1f} {k // 10 / 10:.1f}" for k in range(n)]
    obj.write_text("\n".join(out[:at] + uv + out[at:]) + "\n")


@pytest.mark.parametrize("fmt", ["usda", "glb"])
def test_a_moved_library_redoes_the_usd_pairs_whose_textures_would_name_no_file(tmp_path, fmt):
    # a USD layer references the texture's image by its path from the pair's folder: the library moved, the
    # output folder kept, the pair was skipped, its texture naming ../../../lib/skin.png, gone; a GLB holds
    # the image's bytes (skipped, rightly)
    job = library(tmp_path / "lib", fmt=fmt)
    _with_uv(tmp_path / "lib" / "char.obj")
    out = tmp_path / "out"
    assert _run(job, out) == ["done"]
    (tmp_path / "moved").mkdir()
    (tmp_path / "lib").rename(tmp_path / "moved" / "lib")
    job = tmp_path / "moved" / "lib" / "job.toml"
    assert _run(job, out) == (["done"] if fmt == "usda" else ["skipped"])
    assert _run(job, tmp_path / "fresh") == ["done"]
    assert _tree(out) == _tree(tmp_path / "fresh")
    if fmt == "usda":
        layer = (out / "char" / "bend" / "sequence.usda").read_text()
        assert "@../../../moved/lib/skin.png@" in layer and "@../../../lib/skin.png@" not in layer
    assert _run(job, out) == ["skipped"]
