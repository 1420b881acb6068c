"""The pose check before a transfer, on the command line.

``dtviewer correspond`` records the markers-only check's verdict in the correspondence file;
``dtviewer transfer --correspondence`` warns from that record (without checking again), ``transfer
--markers`` checks the map it computes; ``--no-check`` skips it, ``--strict`` makes a not comparable
verdict exit 1 with nothing written.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import check_record
from dtviewer.core.check import check_neutral
from dtviewer.core.correspondence import load_correspondence, markers_hash, mesh_hash
from dtviewer.core.markers import load_markers, save_markers
from dtviewer.core.meshio import Mesh, load_mesh, write_obj
from test_check_measure import bent, tube, tube_markers

WARNING = "not in a pose comparable to the source"


def warnings_of(err: str) -> list[str]:
    """The pose check's warning (or --strict error) lines on stderr."""
    return [line for line in err.splitlines() if WARNING in line]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A tube, the tube bent by 60 degrees at 70 % of its length (not comparable, body preset 35 deg),
    the tube scaled and moved (comparable), markers along it, one source pose."""
    d = tmp_path_factory.mktemp("scene")
    straight = tube()
    write_obj(d / "tube.obj", straight.vertices, straight.faces)
    write_obj(d / "bent.obj", bent(straight, 60.0, 0.7).vertices, straight.faces)
    write_obj(d / "big.obj", 1.3 * straight.vertices + [0.5, -1.0, 2.0], straight.faces)
    write_obj(d / "poses" / "pose-1.obj", bent(straight, 20.0, 0.3).vertices, straight.faces)
    save_markers(d / "m.cons", tube_markers())
    for name, target in (("bent", "bent.obj"), ("big", "big.obj")):
        assert main(["correspond", "--source", str(d / "tube.obj"), "--target", str(d / target), "--markers",
                     str(d / "m.cons"), "-o", str(d / f"{name}.npz"), "-q"]) == 0
    assert main(["correspond", "--source", str(d / "tube.obj"), "--target", str(d / "bent.obj"), "--markers",
                 str(d / "m.cons"), "-o", str(d / "bent-unchecked.npz"), "-q", "--no-check"]) == 0
    return d


def meshes(d, target="bent.obj"):
    source, tgt = load_mesh(d / "tube.obj"), load_mesh(d / target)
    return source, tgt, load_markers(d / "m.cons", source, tgt)


def transfer(d, out, *extra, target="bent.obj"):
    return ["transfer", "--source", str(d / "tube.obj"), "--target", str(d / target), "--poses",
            str(d / "poses"), "-o", str(out), "-q", *map(str, extra)]


def test_correspond_records_the_check_and_warns(scene, capsys):
    d = scene
    assert main(["correspond", "--source", str(d / "tube.obj"), "--target", str(d / "bent.obj"), "--markers",
                 str(d / "m.cons"), "-o", str(d / "again.npz"), "-q"]) == 0
    out, err = capsys.readouterr()
    lines = warnings_of(err)
    assert len(lines) == 1 and lines[0].startswith("dtviewer: warning: ")
    assert "dtviewer check --source" in lines[0] and "--no-check" in lines[0]
    assert "pose check:                NOT COMPARABLE: local rotation" in out
    source, target, markers = meshes(d)
    rec = load_correspondence(d / "again.npz", source, target, markers).report["check"]
    expect = check_neutral(source, target, markers)           # the markers-only check, defaults
    assert rec["ran"] is True and rec["comparable"] is False and not expect.comparable
    assert rec["reasons"] == expect.reasons == ["rotation"]
    assert abs(rec["score"] - expect.score) < 1e-9 and rec["threshold"] == expect.threshold == 35.0
    assert abs(rec["severity"] - expect.severity) < 1e-9
    assert rec["preset"] == "body" and rec["mode"] == "markers only" and rec["markers"] == len(markers)
    assert [r["name"] for r in rec["regions"]] == [r["name"] for r in expect.regions][:8]
    assert rec["params"] == check_record.default_params() and rec["params"]["preset"] == "auto"
    assert rec["settings"]["threshold_deg"] == 35.0 and rec["seconds"] > 0
    assert rec["source_hash"] == mesh_hash(source.vertices, source.faces)
    assert rec["target_hash"] == mesh_hash(target.vertices, target.faces)
    assert rec["markers_hash"] == markers_hash(markers)
    assert rec["version"] == check_record.RECORD_VERSION


def test_comparable_pair_records_comparable_and_transfers_silently(scene, capsys, tmp_path, monkeypatch):
    d = scene
    source, target, markers = meshes(d, "big.obj")
    rec = load_correspondence(d / "big.npz", source, target, markers).report["check"]
    expect = check_neutral(source, target, markers)
    assert rec["comparable"] is True and expect.comparable and rec["reasons"] == []
    assert abs(rec["score"] - expect.score) < 1e-9
    monkeypatch.setattr(check_record, "record_iter", _no_check)
    assert main(transfer(d, tmp_path / "out", "--correspondence", d / "big.npz", "--json",
                         target="big.obj")) == 0
    out, err = capsys.readouterr()
    assert warnings_of(err) == [] and "pose check" not in err
    pc = json.loads(out)["pose_check"]
    assert pc["from"] == "recorded" and pc["comparable"] is True and pc["record"] == rec


def _no_check(*args, **kwargs):
    raise AssertionError("the check ran although the file records it")


def test_transfer_warns_from_the_record_without_checking_again(scene, capsys, tmp_path, monkeypatch):
    d = scene
    monkeypatch.setattr(check_record, "record_iter", _no_check)
    assert main(transfer(d, tmp_path / "out", "--correspondence", d / "bent.npz", "--json")) == 0
    out, err = capsys.readouterr()
    lines = warnings_of(err)
    assert len(lines) == 1 and lines[0].startswith("dtviewer: warning: ")
    assert f"recorded in {d / 'bent.npz'}" in lines[0] and "local rotation" in lines[0]
    assert "--no-check skips this check" in lines[0]
    info = json.loads(out)
    assert info["pose_check"]["from"] == "recorded" and info["pose_check"]["comparable"] is False
    assert (tmp_path / "out" / "manifest.json").is_file() and len(info["outputs"]) == 1   # transferred anyway
    source, target, markers = meshes(d)
    rec = load_correspondence(d / "bent.npz", source, target, markers).report["check"]
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["pose_check"] == {"from": "recorded", "comparable": False, "summary": rec["summary"]}
    assert rec["summary"] == info["pose_check"]["summary"] and rec["summary"].startswith("not comparable: local rotation")


def test_strict_exits_1_and_writes_nothing(scene, capsys, tmp_path):
    d = scene
    out = tmp_path / "made" / "out"
    assert main(transfer(d, out, "--correspondence", d / "bent.npz", "--strict")) == 1
    err = capsys.readouterr().err
    lines = warnings_of(err)
    assert len(lines) == 1 and lines[0].startswith("dtviewer: error: ") and "nothing was written (--strict)" in lines[0]
    assert not (tmp_path / "made").exists()
    # a comparable pair goes through with --strict
    assert main(transfer(d, tmp_path / "ok", "--correspondence", d / "big.npz", "--strict", target="big.obj")) == 0
    assert (tmp_path / "ok" / "manifest.json").is_file()
    # the identity map has no markers to check with: --strict refuses it (exit 2)
    assert main(transfer(d, tmp_path / "id", "--strict", target="big.obj")) == 2
    assert "--strict needs a pose check" in capsys.readouterr().err
    assert not (tmp_path / "id").exists()


def test_no_check_skips_it(scene, capsys, tmp_path, monkeypatch):
    d = scene
    monkeypatch.setattr(check_record, "record_iter", _no_check)
    assert main(transfer(d, tmp_path / "a", "--correspondence", d / "bent.npz", "--no-check",
                         "--json")) == 0
    out, err = capsys.readouterr()
    assert warnings_of(err) == [] and json.loads(out)["pose_check"]["from"] == "skipped"
    assert main(transfer(d, tmp_path / "b", "--markers", d / "m.cons", "--no-check", "--json")) == 0
    out, err = capsys.readouterr()
    assert warnings_of(err) == [] and json.loads(out)["pose_check"]["from"] == "skipped"
    source, target, markers = meshes(d)
    assert "check" not in load_correspondence(tmp_path / "b" / "correspondence.npz", source, target).report
    assert "check" not in load_correspondence(d / "bent-unchecked.npz", source, target).report


def test_transfer_markers_checks_the_map_it_computes(scene, capsys, tmp_path):
    d = scene
    assert main(transfer(d, tmp_path / "out", "--markers", d / "m.cons", "--json")) == 0
    out, err = capsys.readouterr()
    lines = warnings_of(err)
    assert len(lines) == 1 and f"--markers {d / 'm.cons'}" in lines[0] and "recorded in" not in lines[0]
    pc = json.loads(out)["pose_check"]
    assert pc["from"] == "computed" and pc["comparable"] is False
    source, target, markers = meshes(d)
    saved = load_correspondence(tmp_path / "out" / "correspondence.npz", source, target, markers).report["check"]
    assert saved == pc["record"]
    assert main(transfer(d, tmp_path / "strict", "--markers", d / "m.cons", "--strict")) == 1
    assert not (tmp_path / "strict").exists()


def test_file_without_a_record(scene, capsys, tmp_path):
    """Without --markers the check cannot run (the file holds the markers' hash, not the markers): a
    note says so, and --strict refuses (exit 2); with --markers it runs (as cheap as it is)."""
    d = scene
    f = d / "bent-unchecked.npz"
    argv = [a for a in transfer(d, tmp_path / "a", "--correspondence", f) if a != "-q"]   # a note: not with -q
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert warnings_of(err) == []
    assert f"dtviewer: note: {f}: records no pose check" in err and "pass --markers" in err
    assert main(transfer(d, tmp_path / "b", "--correspondence", f, "--strict")) == 2
    assert "records no pose check" in capsys.readouterr().err and not (tmp_path / "b").exists()
    assert main(transfer(d, tmp_path / "c", "--correspondence", f, "--markers", d / "m.cons", "--json")) == 0
    out, err = capsys.readouterr()
    assert len(warnings_of(err)) == 1 and json.loads(out)["pose_check"]["from"] == "ran"


@pytest.mark.parametrize("forge", ["target_hash", "markers_hash", "version", "params"])
def test_a_record_that_does_not_match_the_inputs_is_not_trusted(scene, capsys, tmp_path, forge):
    """The bent pair's file given the comparable pair's verdict (as copied from another file, or
    made by another version of the check, or with other parameters): not trusted, so the check runs
    (with --markers) and warns, or (without) a note says there is none to go by."""
    d = scene
    source, target, markers = meshes(d)
    corr = load_correspondence(d / "bent.npz", source, target, markers)
    big = load_correspondence(d / "big.npz", *meshes(d, "big.obj"))
    rec = dict(big.report["check"], source_hash=corr.source_hash, target_hash=corr.target_hash,
               markers_hash=corr.markers_hash)
    rec[forge] = {"target_hash": big.target_hash, "markers_hash": "0" * 64, "version": 99,
                  "params": {**rec["params"], "threshold_deg": 90.0}}[forge]
    corr.report["check"] = rec
    corr.save(tmp_path / "forged.npz")
    assert main(transfer(d, tmp_path / "a", "--correspondence", tmp_path / "forged.npz", "--markers",
                         d / "m.cons", "--json")) == 0
    out, err = capsys.readouterr()
    assert len(warnings_of(err)) == 1 and json.loads(out)["pose_check"]["from"] == "ran"
    assert main([a for a in transfer(d, tmp_path / "b", "--correspondence", tmp_path / "forged.npz") if a != "-q"]) == 0
    err = capsys.readouterr().err
    assert warnings_of(err) == [] and f"dtviewer: note: {tmp_path / 'forged.npz'}: records" in err
    assert rec_untrusted_words(forge) in err


def rec_untrusted_words(forge: str) -> str:
    return {"target_hash": "other meshes or markers", "markers_hash": "other meshes or markers",
            "version": "another dtviewer version", "params": "other parameters"}[forge]


def test_fewer_than_four_markers_records_that_the_check_did_not_run(scene, tmp_path, capsys):
    d = scene
    save_markers(tmp_path / "three.cons", _three())
    assert main(["correspond", "--source", str(d / "tube.obj"), "--target", str(d / "bent.obj"), "--markers",
                 str(tmp_path / "three.cons"), "-o", str(tmp_path / "c.npz"), "-q"]) == 0
    out = capsys.readouterr().out
    assert "pose check:                not run: the check needs at least 4 marker pairs" in out
    source, target, _ = meshes(d)
    rec = load_correspondence(tmp_path / "c.npz", source, target).report["check"]
    assert rec["ran"] is False and rec["comparable"] is None and "at least 4" in rec["why"]


def _three():
    from dtviewer.core.markers import Markers

    return Markers(tube_markers().pairs[[0, 21, 42]])


# ---------------------------------------------------------------------------
# real data: the paper's camel with its front leg bent at the knee (read in place)


def bent_leg(mesh: Mesh, degrees: float, knee: float = 0.25, width: float = 0.06) -> Mesh:
    """The camel with its +x front leg (the column below the body at z = 0.128) turned by ``degrees``
    about the x axis below the knee (height ``knee``, blended over ``width``)."""
    V, zc = mesh.vertices, 0.128
    leg = (V[:, 0] > 0.02) & (np.abs(V[:, 2] - zc) < 0.15) & (V[:, 1] < 0.45)
    a = np.radians(degrees) * np.clip((knee + width / 2 - V[:, 1]) / width, 0.0, 1.0) * leg
    out, y, z = V.copy(), V[:, 1] - knee, V[:, 2] - zc
    out[:, 1] = np.cos(a) * y - np.sin(a) * z + knee
    out[:, 2] = np.sin(a) * y + np.cos(a) * z + zc
    return Mesh(out, mesh.faces)


def test_camel_with_a_bent_leg(horse_camel_dir, horse, camel, horse_camel_markers, tmp_path, capsys):
    d = horse_camel_dir
    write_obj(tmp_path / "camel-bent.obj", bent_leg(camel, 60.0).vertices, camel.faces)
    target = load_mesh(tmp_path / "camel-bent.obj")
    expect = check_neutral(horse, target, horse_camel_markers)
    assert not expect.comparable and expect.reasons == ["rotation"] and expect.score > 35.0
    assert main(["correspond", "--source", str(d / "horse-reference.obj"), "--target", str(tmp_path / "camel-bent.obj"),
                 "--markers", str(d / "horse-camel.cons"), "-o", str(tmp_path / "c.npz"), "-q"]) == 0
    assert len(warnings_of(capsys.readouterr().err)) == 1
    rec = load_correspondence(tmp_path / "c.npz", horse, target, horse_camel_markers).report["check"]
    assert rec["comparable"] is False and abs(rec["score"] - expect.score) < 1e-9
    assert rec["regions"][0]["name"] == expect.regions[0]["name"]
    argv = ["transfer", "--source", str(d / "horse-reference.obj"), "--target", str(tmp_path / "camel-bent.obj"),
            "--poses", str(d / "horse-01.obj"), "--correspondence", str(tmp_path / "c.npz"), "-q"]
    assert main([*argv, "-o", str(tmp_path / "out")]) == 0
    lines = warnings_of(capsys.readouterr().err)
    assert len(lines) == 1 and f"at {expect.regions[0]['name']}" in lines[0]
    assert main([*argv, "-o", str(tmp_path / "strict"), "--strict"]) == 1
    assert not (tmp_path / "strict").exists()


def test_paper_pair_records_comparable_and_transfers_without_a_warning(horse_camel_dir, horse, camel,
                                                                       horse_camel_markers, tmp_path, capsys):
    d = horse_camel_dir
    assert main(["correspond", "--source", str(d / "horse-reference.obj"), "--target", str(d / "camel-reference.obj"),
                 "--markers", str(d / "horse-camel.cons"), "-o", str(tmp_path / "c.npz"), "-q", "--json"]) == 0
    out, err = capsys.readouterr()
    assert warnings_of(err) == []
    expect = check_neutral(horse, camel, horse_camel_markers)
    rec = json.loads(out)["check"]
    assert rec == load_correspondence(tmp_path / "c.npz", horse, camel, horse_camel_markers).report["check"]
    assert rec["comparable"] is True and expect.comparable and abs(rec["score"] - expect.score) < 1e-9
    assert main(["transfer", "--source", str(d / "horse-reference.obj"), "--target", str(d / "camel-reference.obj"),
                 "--poses", str(d / "horse-01.obj"), "--correspondence", str(tmp_path / "c.npz"), "-o",
                 str(tmp_path / "out"), "--strict"]) == 0
    err = capsys.readouterr().err
    assert warnings_of(err) == [] and "pose check" not in err


def test_driving_a_rig_is_checked_the_same(scene, capsys, tmp_path):
    """--target-basis (a blendshape rig on the target) goes through the same check before its solve."""
    d = scene
    target = load_mesh(d / "bent.obj")
    rng = np.random.default_rng(7)
    basis = 0.02 * rng.standard_normal((2, target.n_vertices, 3))
    np.savez(tmp_path / "rig.npz", neutral=target.vertices, basis=basis, names=np.array(["a", "b"]))
    argv = [*transfer(d, tmp_path / "out", "--correspondence", d / "bent.npz", "--target-basis", tmp_path / "rig.npz")]
    assert main([*argv, "--json"]) == 0
    out, err = capsys.readouterr()
    assert len(warnings_of(err)) == 1
    info = json.loads(out)
    assert info["pose_check"]["from"] == "recorded" and info["pose_check"]["comparable"] is False
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["pose_check"] == {k: info["pose_check"][k] for k in ("from", "comparable", "summary")}
    strict = [a if a != str(tmp_path / "out") else str(tmp_path / "strict") for a in argv]
    assert main([*strict, "--strict"]) == 1 and not (tmp_path / "strict").exists()


def test_a_mirrored_target_is_said_once_by_the_orientation_s_line(scene, capsys, tmp_path):
    d = scene
    straight = tube()
    V = straight.vertices * [-1.0, 1.0, 1.0]
    write_obj(tmp_path / "mirrored.obj", V, straight.faces[:, ::-1])
    assert main(["correspond", "--source", str(d / "tube.obj"), "--target", str(tmp_path / "mirrored.obj"),
                 "--markers", str(d / "m.cons"), "-o", str(tmp_path / "c.npz"), "-q"]) == 0
    err = capsys.readouterr().err
    source, target, markers = meshes(d)
    target = load_mesh(tmp_path / "mirrored.obj")
    rec = load_correspondence(tmp_path / "c.npz", source, target).report["check"]
    assert rec["comparable"] is False and rec["reasons"][0] == "mirrored"
    assert warnings_of(err) == [] and err.count("the target is mirrored relative to the source") == 1
    argv = ["transfer", "--source", str(d / "tube.obj"), "--target", str(tmp_path / "mirrored.obj"), "--poses",
            str(d / "poses"), "--correspondence", str(tmp_path / "c.npz"), "-q"]
    assert main([*argv, "-o", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert warnings_of(err) == [] and err.count("the target is mirrored relative to the source") == 1
    assert main([*argv, "-o", str(tmp_path / "strict"), "--strict"]) == 1
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if x.startswith("dtviewer: error: ")]
    assert len(line) == 1 and "the target is mirrored relative to the source" in line[0]
    assert line[0].endswith(f"(the pose check recorded in {tmp_path / 'c.npz'}); nothing was written (--strict)")
    assert not (tmp_path / "strict").exists()


def test_strict_with_no_check_is_refused_before_any_work(scene, capsys, tmp_path, monkeypatch):
    """--no-check would silently win over --strict: a pipeline asking for --strict gets no protection."""
    d = scene
    monkeypatch.setattr(check_record, "record_iter", _no_check)
    for extra in (("--correspondence", d / "bent.npz"), ("--markers", d / "m.cons"), ()):
        out = tmp_path / "made" / "out"
        assert main(transfer(d, out, *extra, "--strict", "--no-check")) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == ["dtviewer: error: --strict --no-check: --strict refuses a transfer the pose check finds not "
                       "comparable, and --no-check skips that check; leave out one of them"]
        assert not (tmp_path / "made").exists()


def _with_record(d, name, **changes):
    """The bent pair's correspondence file with its record's fields replaced (a hand-edited file)."""
    with np.load(d / "bent.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    report = json.loads(str(arrays["report"]))
    report["check"] = {**report["check"], **changes}
    arrays["report"] = np.array(json.dumps(report))
    np.savez(d / name, **arrays)
    return d / name


@pytest.mark.parametrize("changes", [{"regions": 5}, {"regions": [1, "x", None]}, {"regions": [{"angle_deg": 3}]},
                                     {"summary": 7}, {"reasons": "rotation"}, {"reasons": [1]},
                                     {"comparable": "no"}, {"region_count": "many"}],
                         ids=lambda c: ",".join(f"{k}={v!r}" for k, v in c.items()))
def test_a_damaged_record_is_not_trusted(scene, capsys, tmp_path, changes):
    """A record whose fields are not of the types dtviewer writes crashed the warning (exit 70); it
    is as if there were none: without --markers a note says so, with them the check runs."""
    d = scene
    path = _with_record(d, "damaged.npz", **{"comparable": False, **changes})
    assert main(transfer(d, tmp_path / "a", "--correspondence", path, "--json")) == 0
    out, err = capsys.readouterr()
    pc = json.loads(out)["pose_check"]
    assert pc["from"] == "none" and warnings_of(err) == []
    assert main(transfer(d, tmp_path / "b", "--correspondence", path, "--markers", d / "m.cons", "--json")) == 0
    out, err = capsys.readouterr()
    pc = json.loads(out)["pose_check"]
    assert pc["from"] == "ran" and pc["comparable"] is False and len(warnings_of(err)) == 1
    assert main(transfer(d, tmp_path / "c", "--correspondence", path, "--strict")) == 2
    assert (f"dtviewer: error: {path}: records a pose check that is damaged (not as dtviewer writes it), and "
            "without --markers the pose check cannot run") in capsys.readouterr().err


def test_a_well_formed_edited_record_is_still_trusted(scene, capsys, tmp_path, monkeypatch):
    """The check of the fields refuses only wrong types: the file's own record passes it."""
    d = scene
    monkeypatch.setattr(check_record, "record_iter", _no_check)
    path = _with_record(d, "same.npz")
    assert main(transfer(d, tmp_path / "a", "--correspondence", path, "--json")) == 0
    assert json.loads(capsys.readouterr().out)["pose_check"]["from"] == "recorded"
