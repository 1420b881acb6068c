"""The batch's pose check: each computed map records it, each pair's report entry has its verdict,
and the summary line lists the pairs whose references are not comparable."""

from __future__ import annotations

import json

import pytest

from dtviewer.cli import main
from dtviewer.core.check import check_neutral
from dtviewer.core.correspondence import load_correspondence
from dtviewer.core.markers import load_markers, save_markers
from dtviewer.core.meshio import load_mesh, write_obj
from test_check_measure import bent, tube, tube_markers


@pytest.fixture
def job(tmp_path):
    straight = tube()
    write_obj(tmp_path / "tube.obj", straight.vertices, straight.faces)
    write_obj(tmp_path / "bent.obj", bent(straight, 60.0, 0.7).vertices, straight.faces)
    write_obj(tmp_path / "big.obj", 1.3 * straight.vertices + [0.5, -1.0, 2.0], straight.faces)
    for i, deg in enumerate((15.0, 25.0), start=1):
        write_obj(tmp_path / "walk" / f"walk-{i}.obj", bent(straight, deg, 0.3).vertices, straight.faces)
    save_markers(tmp_path / "m.cons", tube_markers())
    (tmp_path / "job.toml").write_text('''version = 1
[sources]
tube = "tube.obj"
[[characters]]
name = "bent"
target = "bent.obj"
markers = "m.cons"
[[characters]]
name = "big"
target = "big.obj"
markers = "m.cons"
[[characters]]
name = "same"
target = "tube.obj"
[[clips]]
name = "walk"
source = "tube"
poses = "walk/"
''')
    return tmp_path


def test_batch_reports_each_pair_s_verdict(job, capsys):
    out = job / "out"
    assert main(["batch", str(job / "job.toml"), "-o", str(out), "--workers", "1"]) == 0   # transferred all the same
    err = capsys.readouterr().err
    summary = [line for line in err.splitlines() if line.startswith("batch: 3 done")]
    assert len(summary) == 1 and summary[0].split("): ")[1].split(";")[0] == "bent/walk"
    warned = [line for line in err.splitlines() if "not in a pose comparable" in line]
    assert len(warned) == 1 and warned[0].startswith("batch: correspondence bent <- tube: warning: ")
    report = json.loads((out / "batch-report.json").read_text())
    assert report["not_comparable"] == ["bent/walk"]
    pairs = {r["character"]: r["pose_check"] for r in report["pairs"]}
    source = load_mesh(job / "tube.obj")
    for name, comparable in (("bent", False), ("big", True)):
        target = load_mesh(job / f"{name}.obj")
        markers = load_markers(job / "m.cons", source, target)
        expect = check_neutral(source, target, markers)
        assert expect.comparable is comparable
        assert pairs[name]["comparable"] is comparable
        assert pairs[name]["verdict"] == ("COMPARABLE" if comparable else "NOT COMPARABLE")
        assert abs(pairs[name]["score"] - expect.score) < 1e-9 and pairs[name]["threshold"] == expect.threshold
        rec = load_correspondence(out / name / "correspondences" / "tube.npz", source, target, markers).report["check"]
        assert rec["comparable"] is comparable and abs(rec["score"] - expect.score) < 1e-9
    assert pairs["same"]["comparable"] is None and "identity map" in pairs["same"]["why"]
    for name in ("bent", "big"):                            # each pair's manifest says it too
        manifest = json.loads((out / name / "walk" / "manifest.json").read_text())
        assert manifest["pose_check"] == {"from": "recorded", "comparable": pairs[name]["comparable"],
                                          "summary": pairs[name]["summary"]}
    corr = {r["character"]: r["pose_check"]["comparable"] for r in report["correspondences"]}
    assert corr == {"bent": False, "big": True}
    # a rerun skips the pairs and still reports their verdicts
    assert main(["batch", str(job / "job.toml"), "-o", str(out), "--workers", "1", "--json", "-q"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["skipped"] == 3 and info["not_comparable"] == ["bent/walk"]
    again = json.loads((out / "batch-report.json").read_text())
    assert {r["character"]: r["pose_check"] for r in again["pairs"]} == pairs


def test_a_reused_map_without_a_record_gets_one(job, capsys):
    out = job / "out"
    assert main(["batch", str(job / "job.toml"), "-o", str(out), "--workers", "1", "-q"]) == 0
    capsys.readouterr()
    f = out / "bent" / "correspondences" / "tube.npz"
    source, target = load_mesh(job / "tube.obj"), load_mesh(job / "bent.obj")
    corr = load_correspondence(f, source, target)
    del corr.report["check"]
    corr.save(f)                                       # as a version before the record made it
    assert main(["batch", str(job / "job.toml"), "-o", str(out), "--workers", "1", "--json", "-q"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["skipped"] == 3 and info["not_comparable"] == ["bent/walk"]   # the same map: pairs not redone
    assert load_correspondence(f, source, target).report["check"]["comparable"] is False
