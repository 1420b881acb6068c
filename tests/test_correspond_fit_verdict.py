"""`dtviewer correspond` judges the map's fit as the viewer's correspondence panel does
(:func:`dtviewer.core.quality.verdict`): a `fit:` line, `fit_level` / `fit_verdict` in `--json`, and a
warning on stderr when the fit is `check` or `poor`.  Before, a map folded by wrong markers (the face
demo's markers written 1-based: 65 % of the triangles flipped) was a report of figures and exit 0."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.markers import Markers, load_markers, save_markers
from dtviewer.core.meshio import is_closed_outward, load_mesh
from dtviewer.core.quality import verdict

FACE = Path(__file__).resolve().parents[1] / "resources" / "demo" / "face"
PHRASE = "the correspondence's fit is"


def report_verdict(report, source, target):
    """The viewer's judgement (its panel: the whole target only when both are closed surfaces)."""
    whole = is_closed_outward(source.vertices, source.faces) and is_closed_outward(target.vertices, target.faces)
    return verdict(report, source.n_faces, None, whole_target=bool(whole))


@pytest.fixture(scope="module")
def meshes():
    return load_mesh(FACE / "source.obj"), load_mesh(FACE / "target.obj")


def _run(capsys, markers, out, *extra):
    code = main(["correspond", "--source", str(FACE / "source.obj"), "--target", str(FACE / "target.obj"),
                 "--markers", str(markers), "-o", str(out), "--no-check", "-q", *extra])
    got = capsys.readouterr()
    report = json.loads(str(np.load(out, allow_pickle=False)["report"]))
    return code, got.out, [line for line in got.err.splitlines() if PHRASE in line], report


def test_a_good_map_says_good_and_warns_nothing(tmp_path, capsys, meshes):
    code, out, warned, report = _run(capsys, FACE / "markers.json", tmp_path / "c.npz")
    level, text = report_verdict(report, *meshes)
    assert code == 0 and level == "good" and warned == []
    assert f"  {'fit:':<26} {text}" in out.splitlines()
    assert "71 % of the target is not reached by the source" in text    # the mask onto a head: said, not judged
    code, out, warned, _ = _run(capsys, FACE / "markers.json", tmp_path / "c.npz", "--json", "--force")
    assert json.loads(out)["fit_level"] == "good" and json.loads(out)["fit_verdict"] == text and warned == []


def test_a_poor_map_is_warned_of(tmp_path, capsys, meshes):
    source, target = meshes
    wrong = tmp_path / "one-based.json"
    save_markers(wrong, Markers(np.asarray(load_markers(FACE / "markers.json", source, target).pairs) + 1))
    out_file = tmp_path / "c.npz"
    code, out, warned, report = _run(capsys, wrong, out_file, "--json")
    level, text = report_verdict(report, source, target)
    assert code == 0 and level == "poor" and text.startswith("poor: ")
    assert report["flipped"] / source.n_faces > 0.10          # what makes it poor
    assert warned == [f"dtviewer: warning: {out_file}: {PHRASE} poor: {text.removeprefix('poor: ')}"]
    doc = json.loads(out)
    assert (doc["fit_level"], doc["fit_verdict"]) == (level, text)
