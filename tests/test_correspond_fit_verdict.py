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
from dtviewer.core.quality import fit_details, verdict

FACE = Path(__file__).resolve().parents[1] / "resources" / "demo" / "face"
PHRASE = "the correspondence's fit is"


def report_verdict(report, source, target, corr_file=None, markers=None):
    """The viewer's judgement (its panel: the whole target only when both are closed surfaces; a fit
    that is not good names its worst regions, from the file's deformed source and pairs)."""
    whole = is_closed_outward(source.vertices, source.faces) and is_closed_outward(target.vertices, target.faces)
    level, text = verdict(report, source.n_faces, None, whole_target=bool(whole))
    if level == "good" or corr_file is None:
        return level, text
    data = np.load(corr_file, allow_pickle=False)
    regions = fit_details(source, target, data["deformed"], data["pairs"], markers).regions
    return verdict(report, source.n_faces, regions, whole_target=bool(whole))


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
    level, text = report_verdict(report, source, target, out_file, load_markers(wrong, source, target))
    assert code == 0 and level == "poor" and text.startswith("poor: ")
    # more markers cannot mend a file written 1-based: the advice is to fix it
    assert " -- the markers look 1-based: subtract 1 from every index in the marker file first, then solve " \
           "again" in text and "add markers" not in text
    assert report["markers_one_based"].startswith("the 22 markers look 1-based: ")
    assert report["flipped"] / source.n_faces > 0.10          # what makes it poor
    assert warned == [f"dtviewer: warning: {out_file}: {PHRASE} poor: {text.removeprefix('poor: ')}"]
    doc = json.loads(out)
    assert (doc["fit_level"], doc["fit_verdict"]) == (level, text)


def test_the_advice_names_where_the_fit_is_worst(tmp_path, capsys):
    """Markers of the creature demo with the left front and hind legs' hoof and knee exchanged on
    the target (a picking mistake): the fit is to be checked, and the advice names the markers
    nearest the folded regions, as the viewer's panel does (the command line lists no such regions
    of its own: it said "add markers near the regions listed")."""
    creature = FACE.parent / "creature"
    source, target = load_mesh(creature / "pony.obj"), load_mesh(creature / "camel.obj")
    markers = load_markers(creature / "pony-camel-markers.json", source, target)
    pairs, names = np.asarray(markers.pairs).copy(), list(markers.names)
    for a, b in (("hoof front L", "hoof hind L"), ("knee front L", "knee hind L")):
        i, j = names.index(a), names.index(b)
        pairs[[i, j], 1] = pairs[[j, i], 1]
    crossed = tmp_path / "crossed.json"
    save_markers(crossed, Markers(pairs, names))
    out = tmp_path / "c.npz"
    code = main(["correspond", "--source", str(creature / "pony.obj"), "--target", str(creature / "camel.obj"),
                 "--markers", str(crossed), "-o", str(out), "--no-check", "-q", "--json"])
    got = capsys.readouterr()
    doc = json.loads(got.out)
    level, text = report_verdict(doc, source, target, out, load_markers(crossed, source, target))
    assert code == 0 and (doc["fit_level"], doc["fit_verdict"]) == (level, text) and level != "good"
    assert doc["markers_one_based"] is None and doc["markers_unrelated"] is None
    advice = text.split(" -- ", 1)[1]
    assert advice.startswith("add markers near knee ") and advice.endswith(", then solve again")
    what = "poor" if level == "poor" else "to be checked"
    assert [ln for ln in got.err.splitlines() if PHRASE in ln] == [
        f"dtviewer: warning: {out}: {PHRASE} {what}: {text.removeprefix(level + ': ')}"]
    # `transfer --correspondence` judges the file from its report (finding the regions costs about a
    # quality report each run): the same figures, and where the regions are named
    np.savez(tmp_path / "poses.npz", vertices=source.vertices[None])
    assert main(["transfer", "--source", str(creature / "pony.obj"), "--target", str(creature / "camel.obj"),
                 "--correspondence", str(out), "--poses", str(tmp_path / "poses.npz"), "-o", str(tmp_path / "out"),
                 "--format", "npz", "--no-check", "-q"]) == 0
    whole = is_closed_outward(source.vertices, source.faces) and is_closed_outward(target.vertices, target.faces)
    _, unlisted = verdict(doc, source.n_faces, None, whole_target=bool(whole), listed=False)
    assert unlisted.split(" -- ", 1)[0] == text.split(" -- ", 1)[0]
    assert unlisted.split(" -- ", 1)[1] == ("add markers where the fit is worst (`dtviewer correspond` names those "
                                            "regions, the viewer's correspondence panel shows them), then solve again")
    assert [ln for ln in capsys.readouterr().err.splitlines() if PHRASE in ln] == [
        f"dtviewer: warning: {out}: {PHRASE} {what}: {unlisted.removeprefix(level + ': ')}"]
