"""`dtviewer correspond` and `dtviewer transfer --markers`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.correspondence import load_correspondence
from dtviewer.core.markers import Markers, save_markers
from dtviewer.core.meshio import load_mesh, write_obj
from meshes import bend_twist, cylinder

JSON_KEYS = {"seconds", "pairs", "source_coverage", "target_coverage", "mean_distance_pct",
             "max_distance_pct", "flipped"}


@pytest.fixture
def files(tmp_path):
    V, F = cylinder(n_around=16, n_along=16, radius=0.3, length=2.0)
    W = bend_twist(V * np.array([1.0, 1.3, 0.8]), bend=0.8, twist=0.0) * 10.0 + 3.0   # other frame too
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", W, F)
    idx = np.array([0, 7, 40, 90, 150, 200, 255, len(V) - 1, len(V) - 2])
    save_markers(tmp_path / "m.cons", Markers(np.stack([idx, idx], 1)))
    poses = np.stack([bend_twist(V, bend=b, twist=0.3) for b in (0.2, 0.5)])
    np.savez(tmp_path / "poses.npz", vertices=poses)
    return tmp_path


def _args(d, *extra):
    return ["correspond", "--source", str(d / "src.obj"), "--target", str(d / "tgt.obj"),
            "--markers", str(d / "m.cons"), "-o", str(d / "corr.npz"), *extra]


def test_correspond_json_and_file(files, capsys):
    assert main(_args(files, "--json", "-q")) == 0
    out = json.loads(capsys.readouterr().out)
    assert JSON_KEYS <= set(out)
    src, tgt = load_mesh(files / "src.obj"), load_mesh(files / "tgt.obj")
    corr = load_correspondence(files / "corr.npz", src, tgt)
    assert out["pairs"] == len(corr.pairs)
    assert out["source_coverage"] == corr.report["source_coverage"] == 1.0
    assert out["target_coverage"] == 1.0
    assert out["mean_distance_pct"] < 0.05
    assert out["seconds"] > 0


def test_correspond_text_report_and_progress(files, capsys):
    assert main(_args(files)) == 0
    cap = capsys.readouterr()
    assert "source coverage" in cap.out and "flipped triangles" in cap.out
    assert "correspond [" in cap.err                          # progress bar on stderr
    # refuses to overwrite without --force
    assert main(_args(files)) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(_args(files, "--force", "-q")) == 0


def test_correspond_parameters_are_recorded(files):
    assert main(_args(files, "-q", "--w-closest", "1,50", "--iterations", "2", "--map-threshold", "0.03")) == 0
    corr = load_correspondence(files / "corr.npz", load_mesh(files / "src.obj"), load_mesh(files / "tgt.obj"))
    assert corr.params["w_closest"] == [1.0, 50.0]
    assert corr.params["iterations"] == 2 and corr.params["map_threshold"] == 0.03


@pytest.mark.parametrize("pairs, fragment", [
    ([[0, 0], [7, 7]], "at least 3"),
    ([[0, 0], [7, 7], [100000, 3]], "has"),
    ([[0, 0], [7, 7], [7, 9]], "used by markers"),
])
def test_bad_markers_exit_2(files, capsys, pairs, fragment):
    save_markers(files / "bad.cons", Markers(np.asarray(pairs)))
    args = _args(files, "-q")
    args[args.index("--markers") + 1] = str(files / "bad.cons")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("dtviewer: error: ") and str(files / "bad.cons") in err and fragment in err
    assert "Traceback" not in err
    assert not (files / "corr.npz").exists()


def test_correspondence_for_other_meshes_is_refused(files, capsys):
    assert main(_args(files, "-q")) == 0
    code = main(["transfer", "--source", str(files / "tgt.obj"), "--target", str(files / "src.obj"),
                 "--poses", str(files / "poses.npz"), "-o", str(files / "out"),
                 "--correspondence", str(files / "corr.npz"), "-q"])
    assert code == 2
    assert "another" in capsys.readouterr().err


def test_transfer_with_markers_computes_and_saves_the_map(files, capsys):
    out = files / "out"
    code = main(["transfer", "--source", str(files / "src.obj"), "--target", str(files / "tgt.obj"),
                 "--poses", str(files / "poses.npz"), "-o", str(out), "--markers", str(files / "m.cons"),
                 "--json", "-q"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    src, tgt = load_mesh(files / "src.obj"), load_mesh(files / "tgt.obj")
    corr = load_correspondence(out / "correspondence.npz", src, tgt)
    assert summary["pairs"] == len(corr.pairs)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["correspondence"] == str(out / "correspondence.npz")
    # the same map given explicitly gives the same poses
    code = main(["transfer", "--source", str(files / "src.obj"), "--target", str(files / "tgt.obj"),
                 "--poses", str(files / "poses.npz"), "-o", str(files / "out2"),
                 "--correspondence", str(out / "correspondence.npz"), "-q"])
    assert code == 0
    for name in ("frame-0001", "frame-0002"):
        a = load_mesh(next(out.glob(f"*{name[-4:]}*.obj"))).vertices
        b = load_mesh(next((files / "out2").glob(f"*{name[-4:]}*.obj"))).vertices
        np.testing.assert_allclose(a, b, atol=1e-7)
