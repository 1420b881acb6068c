"""``dtviewer check --poses FOLDER`` where the folder holds the target's own file too (the paper's
horse-camel folder holds camel-reference.obj beside the horse's poses): the target's file is no
pose and is left out, as ``dtviewer transfer --poses`` leaves it out (one rule,
:func:`dtviewer.core.meshio.load_poses` with the target)."""

from __future__ import annotations

import json

import numpy as np

from dtviewer.cli import main
from dtviewer.core.check import farthest_point_sample
from dtviewer.core.markers import Markers, save_markers


def test_pose_folder_holding_the_target_reference(capsys, horse_camel_dir):
    d = horse_camel_dir
    code = main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(d / "camel-reference.obj"),
                 "--markers", str(d / "horse-camel.cons"), "--poses", str(d), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    obj = json.loads(out)
    # the ten horse poses are the frames: neither reference is one
    best = obj["best_source_pose"]
    assert best is not None and best["file"] is not None
    assert best["file"].startswith(str(d / "horse-")) and best["file"] != str(d / "horse-reference.obj")
    assert f"camel-reference.obj: the target reference, matched by {d}; it is not a pose" in err
    assert f"horse-reference.obj: the source reference, matched by {d}; it is not a pose" in err
    assert obj["best_source_pose"]["index"] < 10       # ten frames: horse-01 .. horse-10


def test_target_of_the_source_topology_stays_a_pose(capsys, tmp_path, horse_camel_dir, horse):
    """A target that is one of the source's own poses (same topology) is kept among the poses a
    glob matches: the check names it as the closest pose (score 0 up to round-off)."""
    d = horse_camel_dir
    idx = farthest_point_sample(horse.vertices, 107)
    save_markers(tmp_path / "self.cons", Markers(np.stack([idx, idx], axis=1)))
    code = main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(d / "horse-04.obj"),
                 "--markers", str(tmp_path / "self.cons"), "--poses", str(d / "horse-[0-9]*.obj"), "--json"])
    out, err = capsys.readouterr()
    assert code in (0, 1), err
    best = json.loads(out)["best_source_pose"]
    assert best["file"] == str(d / "horse-04.obj") and best["index"] == 3 and best["score"] < 1e-4
    assert "horse-04.obj: the target reference" not in err
