"""``dtviewer check`` on the command line: exit codes, report, JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.check import DEFAULT_THRESHOLD_DEG, farthest_point_sample
from dtviewer.core.markers import Markers, save_markers
from dtviewer.core.meshio import write_obj

import facelike


def run(capsys, *argv):
    code = main(["check", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def self_cons(tmp_path, horse):
    idx = farthest_point_sample(horse.vertices, 107)
    path = tmp_path / "self.cons"
    save_markers(path, Markers(np.stack([idx, idx], axis=1)))
    return path


def test_horse_camel_exit_0_and_json(capsys, horse_camel_dir):
    d = horse_camel_dir
    code, out, _ = run(capsys, "--source", d / "horse-reference.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons", "--json")
    assert code == 0
    obj = json.loads(out)
    assert obj["comparable"] is True
    assert obj["threshold"] == DEFAULT_THRESHOLD_DEG and 0 < obj["score"] < obj["threshold"]
    assert obj["regions"] == [] and obj["best_source_pose"] is None


def test_horse_camel_readable_report(capsys, horse_camel_dir):
    d = horse_camel_dir
    code, out, _ = run(capsys, "--source", d / "horse-reference.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons")
    assert code == 0
    assert "horse-reference.obj vs camel-reference.obj: COMPARABLE" in out
    assert "threshold 35 deg" in out


def test_posed_target_exit_1_with_best_pose(capsys, horse_camel_dir, self_cons):
    d = horse_camel_dir
    args = ["--source", d / "horse-reference.obj", "--target", d / "horse-04.obj", "--markers", self_cons,
            "--poses", d / "horse-[0-9]*.obj"]
    code, out, _ = run(capsys, *args, "--json")
    assert code == 1
    obj = json.loads(out)
    assert obj["comparable"] is False and obj["score"] > obj["threshold"]
    assert obj["regions"] and all(r["angle_deg"] > obj["threshold"] for r in obj["regions"])
    for r in obj["regions"]:
        assert r["markers"] and r["source_vertices"] and r["target_vertices"] and r["name"]
    best = obj["best_source_pose"]
    assert best["index"] == 3 and best["name"] == "horse-04"
    assert best["file"].endswith("horse-04.obj") and best["score"] < 1e-4
    code, out, _ = run(capsys, *args)
    assert code == 1
    assert "NOT COMPARABLE" in out and "source pose frame 4 (horse-04) matches the target clearly better" in out
    assert "use that pose as the source reference instead" in out
    assert "region(s) in a different pose" in out


def test_jaw_threshold_option(capsys, tmp_path):
    V, F = facelike.head()
    write_obj(tmp_path / "closed.obj", V, F)
    write_obj(tmp_path / "open.obj", facelike.open_jaw(V, 20.0), F)
    idx = farthest_point_sample(V, 80)
    save_markers(tmp_path / "m.json", Markers(np.stack([idx, idx], axis=1)))
    base = ["--source", tmp_path / "closed.obj", "--target", tmp_path / "open.obj", "--markers", tmp_path / "m.json"]
    assert run(capsys, *base)[0] == 0
    code, out, _ = run(capsys, *base, "--threshold", "10", "--json")
    assert code == 1
    obj = json.loads(out)
    assert obj["threshold"] == 10.0 and len(obj["regions"]) == 1
    jaw = set(facelike.jaw_vertices(V).tolist())
    assert len(jaw & set(obj["regions"][0]["target_vertices"])) > 0.8 * len(jaw)


def test_correspondence_option(capsys, tmp_path, horse, camel, horse_camel_dir, horse_camel_markers):
    correspondence = pytest.importorskip("dtviewer.core.correspondence")
    corr = correspondence.correspond(horse, camel, horse_camel_markers)
    corr.save(tmp_path / "hc.npz")
    d = horse_camel_dir
    code, out, _ = run(capsys, "--source", d / "horse-reference.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons", "--correspondence", tmp_path / "hc.npz", "--json")
    assert code == 0
    obj = json.loads(out)
    assert obj["comparable"] is True and obj["details"]["dense"] is True


def test_bad_input_exit_2(capsys, tmp_path, horse_camel_dir):
    d = horse_camel_dir
    code, _, err = run(capsys, "--source", tmp_path / "missing.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons")
    assert code == 2 and "missing.obj" in err and "Traceback" not in err
    # markers made for other meshes (the small head has fewer vertices than marker ids)
    V, F = facelike.head()
    write_obj(tmp_path / "small.obj", V, F)
    code, _, err = run(capsys, "--source", tmp_path / "small.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons")
    assert code == 2 and "horse-camel.cons" in err
    code, _, err = run(capsys, "--source", d / "horse-reference.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons", "--threshold", "0")
    assert code == 2 and "--threshold" in err
    code, _, err = run(capsys, "--source", d / "horse-reference.obj", "--target", d / "camel-reference.obj",
                       "--markers", d / "horse-camel.cons", "--poses", d / "camel-reference.obj")
    assert code == 2 and "camel-reference.obj" in err


def test_face_demo_open_jaw_reference_with_poses(capsys, tmp_path):
    """The face demo's source with its jaw half open as the reference: the verdict with the demo's
    animation as poses is 'not comparable' and names a neutral frame; the neutral pair passes."""
    import facevariants as fv
    from dtviewer.demos import face

    sc = fv.scene()
    write_obj(tmp_path / "open.obj", fv.vertices("open jaw", 0.5), sc.source.faces)
    common = ["--target", sc.target_path, "--markers", sc.markers_path, "--poses", sc.poses_path]
    code, out, _ = run(capsys, "--source", sc.source_path, *common, "--json")
    assert code == 0
    obj = json.loads(out)
    assert obj["comparable"] is True and obj["preset"] == "face" and obj["reasons"] == []
    assert obj["stretch_threshold"] == 40.0 and obj["best_source_pose"]["clearly_better"] is False
    code, out, _ = run(capsys, "--source", tmp_path / "open.obj", *common, "--json")
    assert code == 1
    obj = json.loads(out)
    assert obj["comparable"] is False and obj["reasons"] == ["pose", "rest"]
    best = obj["best_source_pose"]
    with np.load(sc.source_path.parent / face.FILES["rig"]) as z:
        assert np.abs(z["weights"][best["index"]]).max() < 0.01        # a neutral frame
    assert best["clearly_better"] is True and best["file"].endswith("poses.npz")   # the poses are one .npz
    assert obj["regions"] and obj["regions"][0]["source_vertices"]
    code, out, _ = run(capsys, "--source", tmp_path / "open.obj", *common)
    assert code == 1 and "face preset: the source poses stretch the surface" in out
    assert f"source pose frame {best['index'] + 1} ({best['name']}) matches the target clearly better" in out
    assert "use that pose as the source reference instead" in out


def test_preset_and_stretch_threshold_options(capsys, horse_camel_dir):
    d = horse_camel_dir
    base = ["--source", d / "horse-reference.obj", "--target", d / "camel-reference.obj",
            "--markers", d / "horse-camel.cons", "--json"]
    code, out, _ = run(capsys, *base)
    obj = json.loads(out)
    assert code == 0 and obj["preset"] == "body" and obj["stretch_threshold"] is None
    # judged as faces, the horse and the camel differ (their proportions stretch every neighbourhood)
    code, out, _ = run(capsys, *base, "--preset", "face")
    obj = json.loads(out)
    assert code == 1 and obj["preset"] == "face" and "rotation" in obj["reasons"] and "stretch" in obj["reasons"]
    code, out, _ = run(capsys, *base, "--preset", "body", "--stretch-threshold", "100")
    obj = json.loads(out)
    assert code == 1 and obj["reasons"] == ["stretch"] and obj["stretch_threshold"] == 100.0
    code, out, _ = run(capsys, *base, "--preset", "face", "--threshold", "40", "--stretch-threshold", "inf")
    obj = json.loads(out)
    assert code == 0 and obj["threshold"] == 40.0 and obj["stretch_threshold"] is None
    code, _, err = run(capsys, *base, "--stretch-threshold", "-5")
    assert code == 2 and "--stretch-threshold" in err
    with pytest.raises(SystemExit) as exc:
        run(capsys, *base, "--preset", "hands")
    assert exc.value.code == 2 and "invalid choice: 'hands'" in capsys.readouterr().err


@pytest.mark.parametrize("expression", ["smile", "raised brows"])
def test_face_demo_smiling_reference_is_not_the_rest_pose(capsys, tmp_path, expression):
    """A smiling (or brow-raising) source reference at half weight: with the demo's animation as
    poses, `dtviewer check` says it is not the rest pose of its poses, names the region and offers
    a neutral frame; the rest-pose test switched off (inf), the target alone cannot tell."""
    import facevariants as fv
    from dtviewer.core.check import PRESETS
    from dtviewer.demos import face

    sc = fv.scene()
    write_obj(tmp_path / "ref.obj", fv.vertices(expression, 0.5), sc.source.faces)
    common = ["--source", tmp_path / "ref.obj", "--target", sc.target_path, "--markers", sc.markers_path,
              "--poses", sc.poses_path]
    code, out, _ = run(capsys, *common, "--json")
    obj = json.loads(out)
    assert code == 1 and obj["comparable"] is False and obj["reasons"] == ["rest"]
    rest = obj["rest_pose"]
    assert rest["at_rest"] is False and rest["severity"] > 1.5 and rest["regions"]
    assert rest["threshold_deg"] == PRESETS["face"].rest_threshold_deg
    c = rest["closest_pose"]
    with np.load(sc.source_path.parent / face.FILES["rig"]) as z:
        assert np.abs(z["weights"][c["index"]]).max() < 0.01              # a neutral frame
    assert c["at_rest"] is True and c["file"].endswith("poses.npz")
    code, out, _ = run(capsys, *common)
    assert code == 1 and f"NOT the rest pose of its {len(sc.poses)} poses" in out
    assert f"1. {rest['regions'][0]['name']}: rotated" in out
    assert f"-> source pose frame {c['index'] + 1} ({c['name']}) is at rest" in out
    code, out, _ = run(capsys, *common, "--json", "--rest-threshold", "inf", "--rest-stretch-threshold", "inf")
    obj = json.loads(out)
    assert code == 0 and obj["comparable"] is True and obj["rest_pose"] is None
    code, _, err = run(capsys, *common, "--rest-threshold", "0")
    assert code == 2 and "--rest-threshold" in err
    # the neutral reference with the same poses: at rest, said in the report
    code, out, _ = run(capsys, "--source", sc.source_path, *common[2:])
    assert code == 0 and f"the source reference is the rest pose of its {len(sc.poses)} poses" in out


def test_poses_without_rest_frames_say_where_the_rest_pose_is_not_judged(capsys, tmp_path):
    """The demo's animation without its three neutral frames (the lips move in every frame): the
    neutral reference passes and the report says where no pose shows a rest state."""
    import facevariants as fv
    from dtviewer.demos import face

    sc = fv.scene()
    keep = np.flatnonzero(np.abs(face.animation()).max(axis=1) >= 0.01)
    np.savez(tmp_path / "busy.npz", vertices=sc.poses.vertices[keep])
    common = ["--source", sc.source_path, "--target", sc.target_path, "--markers", sc.markers_path,
              "--poses", tmp_path / "busy.npz"]
    code, out, _ = run(capsys, *common, "--json")
    obj = json.loads(out)
    assert code == 0 and obj["comparable"] is True and obj["rest_pose"]["at_rest"] is True
    unjudged = obj["rest_pose"]["unjudged"]
    assert unjudged and obj["rest_pose"]["support_frames"] == 5
    code, out, _ = run(capsys, *common)
    assert code == 0 and (f"no pose shows a rest state at {'; '.join(unjudged)} (fewer than 5 frames at rest "
                          "there): the rest pose is not judged there") in out


def test_faces_wound_against_their_neighbours_are_a_finding(capsys, tmp_path):
    """The check measures vertices over the surface's edges, so a mixed winding does not change its
    verdict, but the report names the faces the correspondence would treat as turned."""
    import trimesh

    from dtviewer.core.correspondence import consistent_winding

    s = trimesh.creation.icosphere(3)
    V, F = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
    flip = np.flatnonzero(V[F].mean(axis=1)[:, 0] > 0.3)
    mixed = F.copy()
    mixed[flip] = mixed[flip][:, ::-1]
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "bad.obj", V * [1.3, 1, 1], mixed)
    idx = farthest_point_sample(V, 12)
    save_markers(tmp_path / "m.cons", Markers(np.stack([idx, idx], axis=1)))
    args = ["--source", tmp_path / "src.obj", "--target", tmp_path / "bad.obj", "--markers", tmp_path / "m.cons"]
    code, out, _ = run(capsys, *args, "--json")
    obj = json.loads(out)
    assert obj["winding"] == {"source": {"rewound": 0, "first_face": None},
                              "target": {"rewound": len(flip), "first_face": int(flip[0])}}
    assert np.array_equal(consistent_winding(V, mixed)[1], flip)
    write_obj(tmp_path / "good.obj", V * [1.3, 1, 1], F)
    good = json.loads(run(capsys, *args[:2], "--target", tmp_path / "good.obj", *args[4:], "--json")[1])
    assert good["winding"]["target"] == {"rewound": 0, "first_face": None}
    assert code == (0 if good["comparable"] else 1) and obj["comparable"] == good["comparable"]
    assert abs(obj["score"] - good["score"]) < 1e-9                       # the verdict does not depend on it
    code, out, _ = run(capsys, *args)
    assert (f"  note: bad.obj: {len(flip):,} faces are wound against their neighbours (first face {flip[0]}): "
            "the check is not affected") in out
    assert "src.obj: " not in out.split("\n", 1)[1]                         # the source is wound consistently
