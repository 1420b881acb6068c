"""Batch pairs whose inputs have the same bytes under other names: each is written as
``dtviewer transfer`` writes it.  Two characters whose targets are copies (``a/hero.obj`` and
``b/stunt.obj``, each with its own ``.mtl``) shared the worker's cached target, so the second got
the first's name (GLB node, USD prim) and ``mtllib`` (the hero's materials); and renaming a clip's
pose files (same bytes) skipped the pair, leaving the outputs under the old names."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder

MTL = "newmtl skin\nKd {}\n"


def glb_node_name(path: Path) -> str:
    data = path.read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + n])["nodes"][0]["name"]


def twins(root: Path) -> Path:
    V, F = cylinder(10, 6)
    write_obj(root / "tube.obj", V, F)
    for folder, name, kd in (("a", "hero", "1 0 0"), ("b", "stunt", "0 0 1")):
        (root / folder).mkdir()
        text = (root / "tube.obj").read_text()
        (root / folder / f"{name}.obj").write_text("mtllib skin.mtl\nusemtl skin\n" + text)
        (root / folder / "skin.mtl").write_text(MTL.format(kd))
    assert (root / "a" / "hero.obj").read_bytes() == (root / "b" / "stunt.obj").read_bytes()
    (root / "poses").mkdir()
    for k in (1, 2):
        write_obj(root / "poses" / f"walk_{k}.obj", bend_twist(V, 0.3 * k, 0.2), F)
    job = root / "job.toml"
    job.write_text('version = 1\n[options]\nformat = "obj"\n[sources]\ntube = "tube.obj"\n'
                   '[[characters]]\nname = "hero"\ntarget = "a/hero.obj"\n'
                   '[[characters]]\nname = "stunt"\ntarget = "b/stunt.obj"\n'
                   '[[clips]]\nname = "walk"\nsource = "tube"\nposes = "poses"\n'
                   '[[clips]]\nname = "walkglb"\nsource = "tube"\nposes = "poses"\nformat = "glb"\n')
    return job


def test_characters_with_the_same_target_bytes_keep_their_own_names_and_materials(tmp_path):
    job = twins(tmp_path)
    out = tmp_path / "out"
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    for name, folder in (("hero", "a"), ("stunt", "b")):
        pair = out / name / "walk"
        lines = (pair / "walk_1.obj").read_text().splitlines()
        assert [x for x in lines if x.startswith("mtllib")] == [
            f"mtllib {os.path.relpath(tmp_path / folder / 'skin.mtl', pair)}"]
        assert glb_node_name(out / name / "walkglb" / "sequence.glb") == name
        manifest = json.loads((pair / "manifest.json").read_text())
        assert manifest["target"] == str(tmp_path / folder / f"{name}.obj")
        # what dtviewer transfer writes for the same character, frame for frame
        alone = tmp_path / f"alone-{name}"
        assert main(["transfer", "--source", str(tmp_path / "tube.obj"), "--target",
                     str(tmp_path / folder / f"{name}.obj"), "--poses", str(tmp_path / "poses"), "-o", str(alone),
                     "-q"]) == 0
        for k in (1, 2):
            mine = [x for x in (pair / f"walk_{k}.obj").read_text().splitlines() if not x.startswith("mtllib")]
            theirs = [x for x in (alone / f"walk_{k}.obj").read_text().splitlines() if not x.startswith("mtllib")]
            assert mine == theirs and len(mine) > 100


def test_renamed_pose_files_redo_the_pair_under_the_new_names(tmp_path):
    job = twins(tmp_path)
    out = tmp_path / "out"
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    for k in (1, 2):
        os.rename(tmp_path / "poses" / f"walk_{k}.obj", tmp_path / "poses" / f"gallop_{k}.obj")
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    report = json.loads((out / "batch-report.json").read_text())
    assert [r["status"] for r in report["pairs"]] == ["done"] * 4
    pair = out / "hero" / "walk"
    assert sorted(p.name for p in pair.iterdir()) == ["gallop_1.obj", "gallop_2.obj", "manifest.json"]
    manifest = json.loads((pair / "manifest.json").read_text())
    assert [f["name"] for f in manifest["frames"]] == ["gallop_1", "gallop_2"]
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    report = json.loads((out / "batch-report.json").read_text())
    assert [r["status"] for r in report["pairs"]] == ["skipped"] * 4
