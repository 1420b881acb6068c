"""``dtviewer batch`` leaves the character's target file out of a clip's poses when the clip's folder
or glob matches it, as ``dtviewer transfer --poses FOLDER`` leaves out its --target file: a target of
the source's topology was transferred as one more frame, one of another topology failed the pair.
The pair's frames, its manifest's poses and its key list exactly the poses used, with the
transfer's warning as a ``batch: <character>/<clip>: warning:`` line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from dtviewer.cli import main
from dtviewer.core import batch

import batchdata


def left_out(name, spec):
    return (f"{name}: the target reference, matched by {spec}; it is not a pose, so it was left out of the "
            "frames (name the file on its own to keep it)")


def test_a_clip_s_folder_or_glob_leaves_out_the_character_s_target(tmp_path, capsys):
    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    data = lib["data"]
    # stretched (the source's topology) lives in the bend clip's folder, fat in the wave clip's glob
    shutil.move(data / "stretched.obj", data / "bend" / "stretched.obj")
    shutil.move(data / "fat.obj", data / "wave-fat.obj")
    job = lib["job"]
    text = (job.read_text().replace('target = "data/stretched.obj"', 'target = "data/bend/stretched.obj"')
            .replace('target = "data/fat.obj"', 'target = "data/wave-fat.obj"')
            .replace('poses = "data/bend"', 'poses = "data/bend"\ncharacters = ["stretched"]')
            .replace('poses = ["data/wave-*.obj"]', 'poses = ["data/wave-*.obj"]\ncharacters = ["fat"]'))
    job.write_text(text)
    out = tmp_path / "out"
    assert main(["batch", str(job), "-o", str(out), "--workers", "1", "-q"]) == 0
    err = capsys.readouterr().err
    report = json.loads((out / "batch-report.json").read_text())
    assert {(r["character"], r["clip"]): r["status"] for r in report["pairs"]} == {
        ("stretched", "bend"): "done", ("stretched", "twist"): "done",
        ("fat", "twist"): "done", ("fat", "wave"): "done"}
    cases = {("stretched", "bend"): (data / "bend", data / "bend" / "stretched.obj",
                                     [data / "bend" / f"bend-{k}.obj" for k in (1, 2, 3)]),
             ("fat", "wave"): (data / "wave-*.obj", data / "wave-fat.obj",
                               [data / f"wave-{k}.obj" for k in (1, 2)])}
    tasks = {(t.character, t.clip): t for t in batch.plan(batch.load_job(job), out)[1]}
    for (character, clip), (spec, target, used) in cases.items():
        assert f"batch: {character}/{clip}: warning: {left_out(target.name, spec)}" in err
        pair = out / character / clip
        manifest = json.loads((pair / "manifest.json").read_text())
        assert [f["output"] for f in manifest["frames"]] == [p.name for p in used]
        # the manifest's poses and the key: exactly the poses used, the target's file left out
        listed = [(p, batch.file_sha256(p)) for p in map(str, used)]
        assert [(p["path"], p["sha256"]) for p in manifest["batch"]["poses"]] == listed
        hashes, poses = batch.pair_inputs(tasks[character, clip])
        assert poses == listed
        assert manifest["batch"]["key"] == batch.pair_key(hashes, listed, tasks[character, clip].options)
        # the same files `dtviewer transfer --poses SPEC` writes for this pair, byte for byte
        ref = tmp_path / "ref" / character / clip
        args = ["transfer", "--source", str(lib["source"]), "--target", str(target), "--poses", str(spec),
                "-o", str(ref), "-q", "--normals", "--fps", str(manifest["fps"])]
        if character == "fat":
            args += ["--correspondence", str(out / "fat" / "correspondences" / "tube.npz")]
        assert main(args) == 0
        assert left_out(target.name, spec) in capsys.readouterr().err
        ref_manifest = json.loads((ref / "manifest.json").read_text())
        assert [f["output"] for f in ref_manifest["frames"]] == [p.name for p in used]
        for f in ref_manifest["frames"]:
            assert (pair / f["output"]).read_bytes() == (ref / f["output"]).read_bytes()
    # a rerun skips the finished pairs: the key the pair recorded is the one it is checked with
    assert main(["batch", str(job), "-o", str(out), "--workers", "1", "-q"]) == 0
    report = json.loads((out / "batch-report.json").read_text())
    assert {r["status"] for r in report["pairs"]} == {"skipped"}
    assert Path(out / "stretched" / "bend" / "stretched.obj").exists() is False
