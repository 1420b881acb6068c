"""A clip whose pose folder holds the pair's own source file (``data/bend/tube.obj`` beside the bend
poses).  The source is no frame (load_poses leaves it out, as ``dtviewer transfer --poses`` does),
and it never was: a pair finished before the key's poses left it out (its key then held every file
the folder matched, the source's too) is the same pair, same bytes, and a rerun skips it instead of
redoing it once under a new key.  A pair finished when the folder also held the character's target,
which was then one more frame, is redone.  The batch's rule for which pose specs were matched rather
than named is meshio's (pose_spec_expands); and a pair reads its computed map once."""

from __future__ import annotations

import json
import shutil

from dtviewer.cli import main
from dtviewer.core import batch, reading

import batchdata


def _library(tmp_path, target_too=False):
    lib = batchdata.write_library(tmp_path / "lib", frames=(3, 2, 2))
    data = lib["data"]
    shutil.move(data / "tube.obj", data / "bend" / "tube.obj")
    text = lib["job"].read_text().replace('tube = "data/tube.obj"', 'tube = "data/bend/tube.obj"')
    if target_too:
        shutil.move(data / "stretched.obj", data / "bend" / "stretched.obj")
        text = text.replace('target = "data/stretched.obj"', 'target = "data/bend/stretched.obj"')
    lib["job"].write_text(text)
    return lib


def _run(job, out) -> dict:
    assert main(["batch", str(job), "-o", str(out), "--workers", "1", "-q"]) == 0
    report = json.loads((out / "batch-report.json").read_text())
    return {(r["character"], r["clip"]): r["status"] for r in report["pairs"]}


def _as_before(job, out, character):
    """Rewrite the bend pair's manifest as the version before left it: its key's poses every file
    the folder matched (the source's and the target's files too, in the folder's order)."""
    task = next(t for t in batch.plan(batch.load_job(job), out)[1] if (t.character, t.clip) == (character, "bend"))
    hashes, _ = batch.pair_inputs(task)
    from dtviewer.core.meshio import expand_pose_paths

    matched = [(str(p), batch.file_sha256(p)) for p in expand_pose_paths(task.poses)]
    manifest_path = out / character / "bend" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["batch"]["key"] = batch.pair_key(hashes, matched, task.options)
    manifest["batch"]["poses"] = [{"path": p, "sha256": h} for p, h in matched]
    manifest_path.write_text(json.dumps(manifest))
    return task


def test_a_pair_finished_before_the_source_left_the_key_is_skipped(tmp_path):
    lib = _library(tmp_path)
    data, job, out = lib["data"], lib["job"], tmp_path / "out"
    first = _run(job, out)
    assert set(first.values()) == {"done"}
    pair = out / "stretched" / "bend"
    manifest = json.loads((pair / "manifest.json").read_text())
    used = [data / "bend" / f"bend-{k}.obj" for k in (1, 2, 3)]
    assert [f["output"] for f in manifest["frames"]] == [p.name for p in used]
    frames = {p.name: p.read_bytes() for p in pair.iterdir() if p.suffix == ".obj"}
    task = _as_before(job, out, "stretched")
    _as_before(job, out, "fat")
    hashes, poses = batch.pair_inputs(task)
    assert poses == [(str(p), batch.file_sha256(p)) for p in used]          # the key's poses: those used
    assert batch.pair_key(hashes, poses, task.options) != json.loads((pair / "manifest.json").read_text())["batch"]["key"]
    assert _run(job, out) == {k: "skipped" for k in first}
    assert {p.name: p.read_bytes() for p in pair.iterdir() if p.suffix == ".obj"} == frames


def test_a_pair_finished_when_the_target_was_a_frame_is_redone(tmp_path):
    lib = _library(tmp_path, target_too=True)
    job, out = lib["job"], tmp_path / "out"
    first = _run(job, out)
    assert set(first.values()) == {"done"}
    _as_before(job, out, "stretched")         # the version before: the target's file in the key's poses
    second = _run(job, out)
    assert second[("stretched", "bend")] == "done"
    assert {v for k, v in second.items() if k != ("stretched", "bend")} == {"skipped"}
    assert _run(job, out) == {k: "skipped" for k in first}


def test_a_named_file_whose_name_looks_like_a_pattern_is_named_not_matched(tmp_path):
    """``data/bend/tube[1].obj`` named on its own is that file (expand_pose_paths reads it as a file):
    when it is the source, it is kept as a frame, as a named source file is, not left out as if a
    pattern had matched it; the batch's key lists it like the frames."""
    from dtviewer.core.meshio import load_mesh, load_poses, pose_spec_expands

    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    data = lib["data"]
    named = data / "tube[1].obj"
    shutil.copy(data / "tube.obj", named)
    assert not pose_spec_expands(named) and pose_spec_expands(data / "bend") and pose_spec_expands(data / "b*")
    assert not pose_spec_expands(data / "nothing.obj")
    src = load_mesh(named)
    seq = load_poses([named, data / "bend" / "bend-1.obj"], src)
    assert seq.names == ["tube[1]", "bend-1"]
    task = batch.PairTask(character="c", clip="k", source=str(named), target=str(data / "stretched.obj"),
                          poses=[str(named), str(data / "bend")], outdir=str(tmp_path / "o"), options={})
    assert batch.pose_files(task) == [named, data / "bend" / "bend-1.obj", data / "bend" / "bend-2.obj"]


def test_a_pair_reads_its_computed_map_once(tmp_path, monkeypatch):
    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    out = tmp_path / "out"
    assert main(["batch", str(lib["job"]), "-o", str(out), "--workers", "1", "-q"]) == 0
    saved = out / "fat" / "correspondences" / "tube.npz"
    task = next(t for t in batch.plan(batch.load_job(lib["job"]), out)[1] if (t.character, t.clip) == ("fat", "bend"))
    assert task.correspondence == str(saved) and task.computed_from is not None
    reads = []
    load_npz = reading.load_npz
    monkeypatch.setattr(reading, "load_npz", lambda path, *a, **k: (reads.append(str(path)), load_npz(path, *a, **k))[1])
    batch._SOLVERS.clear()
    record = batch.run_pair(task, force=True)
    assert record["status"] == "done" and record["factorized"], record
    assert reads.count(str(saved)) == 1
    reads.clear()
    record = batch.run_pair(task, force=False)                      # the skip reads it once too
    assert record["status"] == "skipped" and reads.count(str(saved)) == 1
