"""A batch resumed after its clip library was moved skips the finished pairs (the bytes they were
made from are the same) and makes their manifests say where the inputs are now: they kept the old
absolute paths (source, target, poses, a given map, the job file), naming files that were gone."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from dtviewer.cli import main

import batchdata
from test_batch import PAIRS, tree


def _run(job: Path, out: Path) -> dict:
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    return {(r["character"], r["clip"]): r["status"]
            for r in json.loads((out / "batch-report.json").read_text())["pairs"]}


def _files(out: Path) -> dict[str, tuple[bytes, int]]:
    """Every output but the manifests and the report: bytes and modification time."""
    return {p.relative_to(out).as_posix(): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(out.rglob("*"))
            if p.is_file() and p.name not in ("manifest.json", "batch-report.json")}


def _manifests(out: Path) -> dict[str, str]:
    return {p.relative_to(out).as_posix(): p.read_text() for p in sorted(out.glob("*/*/manifest.json"))}


def test_a_moved_library_s_skipped_pairs_record_where_their_inputs_are_now(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    out = tmp_path / "out"
    assert _run(lib["job"], out) == {p: "done" for p in PAIRS}
    # a character with a given map (an absolute path in its manifests)
    shutil.copyfile(out / "fat" / "correspondences" / "tube.npz", lib["data"] / "given.npz")
    job = lib["job"]
    job.write_text(job.read_text().replace("[[clips]]", '[[characters]]\nname = "given"\ntarget = "data/fat.obj"\n'
                                                        'correspondence = { tube = "data/given.npz" }\n\n[[clips]]', 1))
    pairs = PAIRS + [("given", k) for k in ("bend", "twist", "wave")]
    assert _run(job, out) == {p: "done" if p[0] == "given" else "skipped" for p in pairs}
    outputs, before = _files(out), _manifests(out)
    old = str(tmp_path / "lib")
    assert len(before) == 9 and all(old in text for text in before.values())

    (tmp_path / "moved").mkdir()
    (tmp_path / "lib").rename(tmp_path / "moved" / "lib")
    job = tmp_path / "moved" / "lib" / "job.toml"
    assert _run(job, out) == {p: "skipped" for p in pairs}          # not solved again
    assert _files(out) == outputs                                    # the outputs untouched
    after = _manifests(out)
    assert not any(old in text for text in after.values())           # they named the old paths
    manifest = json.loads(after["given/twist/manifest.json"])
    new = tmp_path / "moved" / "lib" / "data"
    assert manifest["correspondence"] == str(new / "given.npz")
    assert manifest["batch"]["job"] == str(job)
    assert [f["source_pose"] for f in manifest["frames"]] == [str(new / "twist.npz")] * 2
    assert {k: v["path"] for k, v in manifest["batch"]["inputs"].items()} == {
        "target": str(new / "fat.obj"), "source": str(new / "tube.obj"), "correspondence": str(new / "given.npz")}
    # what a run from the moved library into a new folder writes, byte for byte
    assert _run(job, tmp_path / "fresh") == {p: "done" for p in pairs}
    assert tree(out) == tree(tmp_path / "fresh")
    # true already: left as it is
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/*/manifest.json")}
    assert _run(job, out) == {p: "skipped" for p in pairs}
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*/manifest.json")} == stamps
    assert _manifests(out) == after
