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

from dtviewer.cli import main
from dtviewer.core.batch import looks_sha256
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
