"""A marker on a vertex no face uses is refused, wherever markers enter: such a vertex is not on the
surface (dtviewer never measures it), so the fit held the source vertex at the stray point and bent
the whole map (horse -> camel with one marker on a stray camel vertex: the transferred camel off by
3.77 % of its diagonal), with exit 0.  Now: the one user-facing error naming the markers file, the
marker (0-based, as the marker panel numbers them, with its name) and the fix; exit 2 on the command
line; the batch's correspondence fails with the same message."""

from __future__ import annotations

import json

import numpy as np
import pytest

import batchdata
from dtviewer.cli import main
from dtviewer.core.correspondence import correspond
from dtviewer.core.markers import MarkerError, Markers, load_markers, save_markers
from dtviewer.core.meshio import Mesh, load_mesh, write_obj
from meshes import bend_twist, cylinder


def _tubes():
    V, F = cylinder(n_around=16, n_along=16, radius=0.3, length=2.0)
    W = bend_twist(V * np.array([1.0, 1.3, 0.8]), bend=0.8, twist=0.0) * 10.0 + 3.0
    return V, F, W


IDX = np.array([0, 7, 40, 90, 150, 200, 255])


def _with_stray(V, where):
    """``V`` with one vertex no face uses appended at ``where``; its index."""
    return np.vstack([V, [where]]), len(V)


@pytest.mark.parametrize("side", ["source", "target"])
def test_validate_against_the_meshes_refuses_a_marker_on_an_unused_vertex(side):
    V, F, W = _tubes()
    src, tgt = Mesh(V, F), Mesh(W, F)
    if side == "source":
        Vs, stray = _with_stray(V, [5.0, 5.0, 5.0])
        src = Mesh(Vs, F)
    else:
        Ws, stray = _with_stray(W, [9.0, 9.0, 9.0])
        tgt = Mesh(Ws, F)
    pairs = np.stack([IDX, IDX], 1)
    pairs[2, 0 if side == "source" else 1] = stray
    markers = Markers(pairs, ["", "", "tail", "", "", "", ""])
    with pytest.raises(MarkerError) as err:
        markers.validate(src, tgt, "m.json")
    assert str(err.value) == (f"m.json: marker 2 'tail' is on {side} vertex {stray}, which no face of the {side} "
                              f"mesh uses: it is not on the surface, so it cannot be matched (the fit would be "
                              "pulled to it); move the marker to a vertex of the surface, or delete it.")
    markers.validate(src.n_vertices, tgt.n_vertices, "m.json")      # vertex counts only: in range, accepted
    with pytest.raises(MarkerError, match="marker 2 'tail'"):       # the core's entry refuses it too
        correspond(src, tgt, markers)


def test_an_unused_vertex_at_the_exact_position_of_a_used_one_is_accepted():
    """Such a copy is joined with the used vertex for the solves (it moves with the surface)."""
    V, F, W = _tubes()
    Wc, copy = _with_stray(W, W[40])
    pairs = np.stack([IDX, IDX], 1)
    pairs[2, 1] = copy
    Markers(pairs).validate(Mesh(V, F), Mesh(Wc, F), "m.cons")
    pairs[2, 1] = 40
    Markers(pairs).validate(Mesh(V, F), Mesh(Wc, F), "m.cons")


@pytest.fixture
def files(tmp_path):
    V, F, W = _tubes()
    Wi, stray = _with_stray(W, [7.25, -4.5, 11.0])
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", Wi, F)
    pairs = np.stack([IDX, IDX], 1)
    pairs[0, 1] = stray
    save_markers(tmp_path / "m.cons", Markers(pairs))
    np.savez(tmp_path / "poses.npz", vertices=bend_twist(V, bend=0.3, twist=0.2)[None])
    return tmp_path, stray


EXPECTED = ("{path}: marker 0 is on target vertex {stray}, which no face of the target mesh uses: it is not "
            "on the surface, so it cannot be matched (the fit would be pulled to it); move the marker to a "
            "vertex of the surface, or delete it.")


def test_correspond_and_transfer_exit_2_naming_the_markers_file_and_the_marker(files, capsys):
    d, stray = files
    base = ["--source", str(d / "src.obj"), "--target", str(d / "tgt.obj"), "--markers", str(d / "m.cons")]
    assert main(["correspond", *base, "-o", str(d / "corr.npz"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "dtviewer: error: " + EXPECTED.format(path=d / "m.cons", stray=stray)
    assert not (d / "corr.npz").exists()
    assert main(["transfer", *base, "--poses", str(d / "poses.npz"), "-o", str(d / "out"), "-q"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == err[-1]
    assert main(["check", *base, "--json"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == err[-1]
    src, tgt = load_mesh(d / "src.obj"), load_mesh(d / "tgt.obj")
    with pytest.raises(MarkerError) as exc:                          # what the viewer's File > Load markers reads
        load_markers(d / "m.cons", src, tgt)
    assert str(exc.value) == EXPECTED.format(path=d / "m.cons", stray=stray)


def test_the_batch_fails_that_correspondence_with_the_same_message(tmp_path, capsys):
    lib = batchdata.write_library(tmp_path / "lib")
    fat = load_mesh(lib["targets"]["fat"])
    V, stray = _with_stray(fat.vertices, [4.0, 4.0, 4.0])
    write_obj(lib["targets"]["fat"], V, fat.faces)
    items = json.loads(lib["markers"].read_text())
    items["markers"][0]["target"] = stray
    lib["markers"].write_text(json.dumps(items))
    out = tmp_path / "out"
    assert main(["batch", str(lib["job"]), "-o", str(out), "-q", "--workers", "1"]) == 1
    report = json.loads((out / "batch-report.json").read_text())
    (corr,) = report["correspondences"]
    assert corr["status"] == "failed"
    assert corr["error"] == EXPECTED.format(path=lib["markers"], stray=stray)
