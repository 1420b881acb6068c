"""Frame numbering is the same everywhere (frame 1 is the first pose) and the source reference is
never silently a frame."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import MeshError, frame_label, load_mesh, load_npz_poses, load_poses, write_obj
from meshes import bend_twist, cylinder


@pytest.fixture
def folder(tmp_path):
    V, F = cylinder()
    write_obj(tmp_path / "walk-reference.obj", V, F)
    for i in (1, 2, 3):
        write_obj(tmp_path / f"walk-{i:02d}.obj", bend_twist(V, 0.2 * i, 0.1 * i), F)
    return tmp_path


def test_a_glob_that_matches_the_reference_leaves_it_out_with_a_warning(folder):
    ref = load_mesh(folder / "walk-reference.obj")
    with pytest.warns(UserWarning, match="walk-reference.obj: the source reference, matched by") as caught:
        poses = load_poses([str(folder / "walk-*.obj")], ref)
    assert poses.names == ["walk-01", "walk-02", "walk-03"]
    assert len([w for w in caught if "source reference" in str(w.message)]) == 1
    # a folder holding the reference: the same
    with pytest.warns(UserWarning, match="not a pose"):
        assert load_poses([str(folder)], ref).names == ["walk-01", "walk-02", "walk-03"]


def test_the_reference_named_on_its_own_is_kept_and_said(folder):
    ref = load_mesh(folder / "walk-reference.obj")
    with pytest.warns(UserWarning, match="is the source reference itself"):
        poses = load_poses([str(folder / "walk-reference.obj"), str(folder / "walk-01.obj")], ref)
    assert poses.names == ["walk-reference", "walk-01"]
    np.testing.assert_array_equal(poses.vertices[0], ref.vertices)


def test_other_poses_load_without_a_warning(folder):
    ref = load_mesh(folder / "walk-reference.obj")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_poses([str(folder / "walk-0*.obj")], ref).names == ["walk-01", "walk-02", "walk-03"]


def test_a_glob_of_only_the_reference_is_an_error(folder):
    ref = load_mesh(folder / "walk-reference.obj")
    with pytest.warns(UserWarning), pytest.raises(MeshError, match="matches only the source reference"):
        load_poses([str(folder / "walk-ref*.obj")], ref)


def test_unnamed_npz_frames_are_numbered_from_1(tmp_path):
    V, F = cylinder()
    np.savez(tmp_path / "clip.npz", vertices=np.stack([V, V + 1, V + 2]))
    poses = load_npz_poses(tmp_path / "clip.npz", len(V))
    assert poses.names == ["clip-0001", "clip-0002", "clip-0003"]
    assert poses.label(0) == "frame 1 of 3 (clip-0001)"
    assert frame_label(9) == "frame 10" and frame_label(0, "a", 2) == "frame 1 of 2 (a)"


def test_manifest_frames_carry_the_frame_number(folder, tmp_path, capsys):
    from dtviewer.cli import main

    out = tmp_path / "out"
    code = main(["transfer", "--source", str(folder / "walk-reference.obj"), "--target",
                 str(folder / "walk-reference.obj"), "--poses", str(folder / "walk-*.obj"), "-o", str(out), "-q"])
    assert code == 0
    err = capsys.readouterr().err
    assert "dtviewer: warning: walk-reference.obj: the source reference, matched by" in err
    frames = json.loads((out / "manifest.json").read_text())["frames"]
    assert [(f["frame"], f["index"], f["name"], f["output"]) for f in frames] == [
        (1, 0, "walk-01", "walk-01.obj"), (2, 1, "walk-02", "walk-02.obj"), (3, 2, "walk-03", "walk-03.obj")]


def test_check_names_the_best_pose_by_its_frame_number(folder):
    from types import SimpleNamespace

    from dtviewer.commands.check import format_report
    from dtviewer.core.check import CheckResult

    args = SimpleNamespace(source=folder / "walk-reference.obj", target=folder / "walk-01.obj")
    for clearly in (True, False):
        best = {"index": 1, "name": "walk-02", "score": 3.0, "stretch_pct": 2.0, "severity": 0.1,
                "comparable": True, "clearly_better": clearly, "improvement_ratio": 8.0, "improvement_margin": 0.9}
        result = CheckResult(comparable=False, score=40.0, threshold=35.0, regions=[], best_source_pose=best,
                             details={"dense": False, "markers": 6}, reasons=["rotation"], severity=1.14,
                             preset="body", preset_reason="bodies")
        text = format_report(result, args)
        assert "frame 2 (walk-02)" in text and "#1" not in text, text
        assert ("matches the target clearly better" in text) == clearly


def test_check_regions_are_named_after_their_named_markers():
    from dtviewer.core.check import check_neutral
    from dtviewer.core.markers import Markers
    from dtviewer.core.meshio import Mesh
    from dtviewer.core.regions import named_after_markers

    assert named_after_markers(["left knee", "", "left hoof", "left knee"], "+x") == "left knee, left hoof"
    assert named_after_markers(["", ""], "+x -y") == "+x -y"
    assert named_after_markers(list("abcde"), "m") == "a, b, c and 2 more"
    V, F = cylinder(n_around=16, n_along=24)
    bent = bend_twist(V, bend=2.2, twist=0.0)
    ring = 16
    rows = [0, 5 * ring, 10 * ring, 15 * ring, 20 * ring, 24 * ring + 8, 3 * ring + 4, 12 * ring + 12,
            18 * ring + 2, 22 * ring + 6]
    names = [f"m{i}" for i in range(len(rows))]
    pairs = np.array([[r, r] for r in rows])
    res = check_neutral(Mesh(V, F), Mesh(bent, F), Markers(pairs, names), threshold_deg=20.0)   # measured 25.7 deg
    assert res.regions, "the bent tube must differ"
    for r in res.regions:
        assert r["name"] == named_after_markers(r["marker_names"], r["place"])
        assert r["name"].startswith(r["marker_names"][0]) and "+" not in r["name"]
    unnamed = check_neutral(Mesh(V, F), Mesh(bent, F), Markers(pairs), threshold_deg=20.0)
    assert [r["name"] for r in unnamed.regions] == [r["place"] for r in unnamed.regions]
