"""``dtviewer batch``: no output lands on another or on an input, refused when planning, before any
work: a clip named like the folder of its character's computed maps, a character named like the
report, inputs inside a pair's folder, an output folder that takes no files."""

from __future__ import annotations

import errno
import hashlib
import shutil
from pathlib import Path

import numpy as np

from dtviewer.cli import main

import batchdata


def _batch(job, out, *extra) -> int:
    return main(["batch", str(job), "-o", str(out), "-q", "--workers", "1", *extra])


def _job(root: Path, character: str, clips: list[tuple[str, str]]) -> Path:
    """A job of the library's tube onto one character (``character``: its table's lines), one clip per
    (name, poses)."""
    lines = ["version = 1", "[sources]", 'tube = "data/tube.obj"', "[[characters]]", character]
    for name, poses in clips:
        lines += ["[[clips]]", f'name = "{name}"', 'source = "tube"', f'poses = "{poses}"']
    job = root / "job.toml"
    job.write_text("\n".join(lines) + "\n")
    return job


FAT = 'name = "fat"\ntarget = "data/fat.obj"\nmarkers = { tube = "data/tube-fat.json" }'
STRETCHED = 'name = "stretched"\ntarget = "data/stretched.obj"'


def digests(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_clip_named_correspondences_of_a_character_computing_maps_is_refused(tmp_path, capsys):
    batchdata.write_library(tmp_path)
    job = _job(tmp_path, FAT, [("Correspondences", "data/wave-1.obj")])
    out = tmp_path / "out"
    assert _batch(job, out) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"dtviewer: error: {job}: clip 'Correspondences': OUTDIR/fat/correspondences/ holds the maps computed "
        "from the markers of character 'fat', not a clip's outputs; give the clip another name (name = \"...\")"]
    assert not out.exists()       # refused before anything was made


def test_the_name_stays_free_where_no_map_is_computed(tmp_path):
    # a finished job with a clip named "correspondences" on a character without markers keeps working
    batchdata.write_library(tmp_path)
    job = _job(tmp_path, STRETCHED, [("correspondences", "data/wave-1.obj")])
    out = tmp_path / "out"
    assert _batch(job, out) == 0
    assert (out / "stretched" / "correspondences" / "wave-1.obj").is_file()
    assert _batch(job, out) == 0   # the rerun skips it


def test_a_character_named_like_the_report_is_refused_before_any_pair_runs(tmp_path, capsys):
    batchdata.write_library(tmp_path)
    job = _job(tmp_path, 'name = "batch-report.json"\ntarget = "data/stretched.obj"',
               [("wave", "data/wave-*.obj")])
    out = tmp_path / "out"
    assert _batch(job, out) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"dtviewer: error: {job}: character 'batch-report.json': OUTDIR/batch-report.json is the batch's report, "
        "not a character's folder; give the character another name"]
    assert not out.exists()


def test_inputs_inside_a_pair_s_folder_are_refused_and_kept(tmp_path, capsys):
    batchdata.write_library(tmp_path)
    out = tmp_path / "out"
    # the poses of clip "wave" live in the folder of the pair stretched/bend
    pair = out / "stretched" / "bend"
    pair.mkdir(parents=True)
    for p in (tmp_path / "data").glob("wave-*.obj"):
        shutil.copy(p, pair / p.name)
    job = _job(tmp_path, STRETCHED, [("bend", "data/bend"), ("wave", str(pair / "wave-*.obj"))])
    before = digests(out)
    assert _batch(job, out, "--force") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dtviewer: error: {pair / 'wave-1.obj'}: the poses of clip 'wave' is inside {pair}, the output "
                   "folder of pair stretched/bend, which the batch writes over; move it out, or choose another "
                   "output folder (-o)."]
    assert digests(out) == before


def test_an_input_that_a_computed_map_would_replace_is_refused(tmp_path, capsys):
    lib = batchdata.write_library(tmp_path)
    out = tmp_path / "out"
    corr = out / "fat" / "correspondences"
    corr.mkdir(parents=True)
    shutil.copy(lib["markers"], corr / "tube.npz")      # an input where the map of (tube, fat) goes
    text = FAT.replace('"data/tube-fat.json"', f'"{corr / "tube.npz"}"')
    job = _job(tmp_path, text, [("wave", "data/wave-*.obj")])
    assert _batch(job, out) == 2
    assert f"{corr / 'tube.npz'}: is an input of this run (the markers of character 'fat')" in capsys.readouterr().err
    assert (corr / "tube.npz").read_bytes() == lib["markers"].read_bytes()


def test_an_output_folder_that_takes_no_files_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    import tempfile

    batchdata.write_library(tmp_path)
    job = _job(tmp_path, STRETCHED, [("wave", "data/wave-*.obj")])
    out = tmp_path / "out"
    out.mkdir()

    def read_only(*args, dir=None, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(Path(dir) / ".dtviewer-probe-x"))

    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    assert _batch(job, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dtviewer: error: {out}: the file system is read-only; choose another output folder"]
    assert list(out.iterdir()) == []          # no pair ran, no report


def test_a_run_plans_and_checks_its_output_folder_once(tmp_path, monkeypatch):
    from dtviewer.core import batch

    batchdata.write_library(tmp_path)
    job = _job(tmp_path, FAT, [("wave", "data/wave-*.obj")])
    out = tmp_path / "out"
    calls = {"plan": [], "check_output_folder": []}
    for name in calls:
        real = getattr(batch, name)
        monkeypatch.setattr(batch, name, lambda *a, _real=real, _name=name: calls[_name].append(a) or _real(*a))
    assert _batch(job, out) == 0
    assert [len(c) for c in calls.values()] == [1, 1]
    assert calls["plan"][0][1] == out and calls["check_output_folder"][0][0] == out
    report = (out / "batch-report.json").read_text()
    assert '"status": "done"' in report and '"status": "computed"' in report
    assert _batch(job, out) == 0                              # the rerun: once more each, skipping the pair
    assert [len(c) for c in calls.values()] == [2, 2]
    assert '"status": "skipped"' in (out / "batch-report.json").read_text()
