"""`dtviewer check --poses`: the line about the closest source pose says what the figures say, and
`--json` gives each pose named both ways (`index`, the array's, from 0; `frame`, the report's and the
manifests', from 1).  Before, with every horse pose farther from the camel than the reference, the
report said "closest source pose to the target's pose: frame 4 (horse-04) (severity 1.99 against
0.86 for the reference, still not comparable)" under a COMPARABLE verdict."""

from __future__ import annotations

import json
from pathlib import Path

from dtviewer.cli import main
from dtviewer.core.meshio import frame_label

FACE = Path(__file__).resolve().parents[1] / "resources" / "demo" / "face"


def _both(capsys, argv):
    main(argv)
    text = capsys.readouterr().out
    main([*argv, "--json"])
    return text, json.loads(capsys.readouterr().out)


def test_no_pose_closer_than_the_reference(horse_camel_dir, capsys):
    d = horse_camel_dir
    poses = sorted(str(p) for p in d.glob("horse-[0-9]*.obj"))
    text, doc = _both(capsys, ["check", "--source", str(d / "horse-reference.obj"), "--target",
                               str(d / "camel-reference.obj"), "--markers", str(d / "horse-camel.cons"),
                               "--poses", *poses])
    b = doc["best_source_pose"]
    assert doc["comparable"] and b["severity"] >= doc["severity"]          # every pose is farther
    assert b["frame"] == b["index"] + 1 and Path(b["file"]) == Path(poses[b["index"]])
    label = frame_label(b["index"], b["name"])
    assert label == f"frame {b['frame']} ({b['name']})"
    line = (f"  the source reference is closer to the target's pose than any of its {len(poses)} poses "
            f"(severity {doc['severity']:.2f}; the closest pose, {label}, {b['severity']:.2f})")
    assert line in text.splitlines()
    assert "closest source pose to the target's pose" not in text and "still not comparable" not in text


def test_a_closer_pose_that_is_not_clearly_better(capsys):
    text, doc = _both(capsys, ["check", "--source", str(FACE / "source.obj"), "--target", str(FACE / "target.obj"),
                               "--markers", str(FACE / "markers.json"), "--poses", str(FACE / "poses.npz")])
    b = doc["best_source_pose"]
    assert b["severity"] < doc["severity"] and not b["clearly_better"] and b["comparable"]
    assert b["frame"] == b["index"] + 1
    rest = doc["rest_pose"]["closest_pose"]
    assert rest["frame"] == rest["index"] + 1
    line = (f"  closest source pose to the target's pose: {frame_label(b['index'], b['name'])} "
            f"(severity {b['severity']:.2f} against {doc['severity']:.2f} for the reference, not clearly better)")
    assert line in text.splitlines()
