"""``check --poses``: one vertex of one pose thrown far out (a stray coordinate at 1e6 or 1e20) does
not move the check.  Each pose was aligned onto its reference by a similarity fitted on all its
vertices, which that one vertex ruins: at 1e6 the 90th-percentile stretch read 298245261 % and the
verdict flipped to NOT COMPARABLE (face preset); at 1e20 the fit was undefined and the error blamed
the markers file ("collinear").  Now the fit leaves out the vertices a pose throws out of the
surface (check.plausible_points) and the statistics leave out their triangles."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.align import fit_similarity
from dtviewer.core.check import pose_spread
from dtviewer.core.meshio import load_mesh


@pytest.fixture(scope="module")
def horse_poses(horse_camel_dir):
    return np.stack([load_mesh(horse_camel_dir / f"horse-0{i}.obj").vertices for i in (1, 2)])


def _spiked(poses, value):
    P = poses.copy()
    P[1, 5, 0] = value
    return P


def _same(a, b) -> bool:
    return (a.scale == b.scale and np.array_equal(a.rotation, b.rotation)
            and np.array_equal(a.translation, b.translation))


def test_a_thrown_vertex_is_left_out_of_the_fit_and_a_clean_pose_keeps_the_plain_fit(horse, horse_poses):
    from dtviewer.core.check import fit_pose, plausible_points

    Q = horse.vertices
    P = horse_poses[1]
    assert plausible_points(P, Q).all()
    assert _same(fit_pose(P, Q), fit_similarity(P, Q))
    others = np.arange(len(P)) != 5
    want = fit_similarity(P[others], Q[others])
    for value in (1e6, 1e20, -3e38):
        S = _spiked(horse_poses, value)[1]
        assert np.flatnonzero(~plausible_points(S, Q)).tolist() == [5]
        assert _same(fit_pose(S, Q), want)


def test_the_pose_spread_does_not_move_for_one_vertex(horse, horse_poses):
    clean = pose_spread(horse, horse_poses)
    spiked = [pose_spread(horse, _spiked(horse_poses, v)) for v in (1e6, 1e20)]
    assert spiked[0] == spiked[1]                      # the same vertex left out, whatever its value
    # only the few triangles of that vertex, in that pose, are left out of the 90th percentiles
    assert abs(spiked[0][0] - clean[0]) <= 0.01 and abs(spiked[0][1] - clean[1]) <= 0.01
    assert 50 < clean[1] < 70 and 50 < clean[0] < 80   # (the horse's gallop: about 60 % and 64 deg)


def test_check_gives_the_same_verdict_and_figures_with_the_thrown_vertex(horse_camel_dir, horse_poses, tmp_path, capsys):
    d = horse_camel_dir
    reports = {}
    for name, P in (("clean", horse_poses), ("e6", _spiked(horse_poses, 1e6)), ("e20", _spiked(horse_poses, 1e20))):
        np.savez(tmp_path / f"{name}.npz", vertices=P)
        code = main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(d / "camel-reference.obj"),
                     "--markers", str(d / "horse-camel.cons"), "--poses", str(tmp_path / f"{name}.npz"), "--json"])
        out, err = capsys.readouterr()
        assert code == 0, err
        obj = json.loads(out)
        best = obj.pop("best_source_pose")
        # the closest pose is the second, the one with the thrown vertex
        assert best["name"] == f"{name}-0002" and best["file"].endswith(f"{name}.npz")
        reports[name] = obj
    assert reports["clean"]["comparable"] is True and reports["clean"]["preset"] == "body"
    assert reports["e6"] == reports["clean"]
    assert reports["e20"] == reports["clean"]
