"""`dtviewer transfer` and `dtviewer batch` warn of the map's fit as `dtviewer correspond` does.

The fit's verdict (:func:`dtviewer.core.quality.verdict`: ``good``, ``check`` or ``poor``) was said by
`correspond` only: a map folded by wrong markers (the face demo's markers written 1-based: 65 % of
the triangles flipped) went through `transfer --markers`, `transfer --correspondence` and a batch's
computed map with exit 0 and no word about it.  Now each says the same one warning line, naming the
correspondence file (the one `transfer --markers` writes with the outputs, the one read, the batch's)."""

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


def expected_verdict(corr_file, source, target, markers_file):
    """The viewer's judgement of the file's map (its panel: the whole target only when both are
    closed surfaces; a fit that is not good names its worst regions)."""
    report = _report(corr_file)
    whole = is_closed_outward(source.vertices, source.faces) and is_closed_outward(target.vertices, target.faces)
    level, text = verdict(report, source.n_faces, None, whole_target=bool(whole))
    if level == "good":
        return level, text
    data = np.load(corr_file, allow_pickle=False)
    regions = fit_details(source, target, data["deformed"], data["pairs"],
                          load_markers(markers_file, source, target)).regions
    return verdict(report, source.n_faces, regions, whole_target=bool(whole))


def line(where, level, text):
    what = "poor" if level == "poor" else "to be checked"
    return f"dtviewer: warning: {where}: {PHRASE} {what}: {text.removeprefix(level + ': ')}"


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The face demo's meshes, two of its poses, its markers and the same markers written 1-based."""
    d = tmp_path_factory.mktemp("fit")
    source, target = load_mesh(FACE / "source.obj"), load_mesh(FACE / "target.obj")
    markers = load_markers(FACE / "markers.json", source, target)
    save_markers(d / "one-based.json", Markers(np.asarray(markers.pairs) + 1))
    poses = np.load(FACE / "poses.npz", allow_pickle=False)["vertices"][:2]
    np.savez(d / "poses.npz", vertices=poses)
    return d, source, target


def _transfer(capfd, d, out, *extra, target=FACE / "target.obj"):
    capfd.readouterr()
    code = main(["transfer", "--source", str(FACE / "source.obj"), "--target", str(target),
                 "--poses", str(d / "poses.npz"), "-o", str(out), "--format", "npz", "--no-check", "-q",
                 "--json", *map(str, extra)])
    got = capfd.readouterr()
    assert code == 0, got.err
    return json.loads(got.out), [ln for ln in got.err.splitlines() if PHRASE in ln]


def _report(path):
    return json.loads(str(np.load(path, allow_pickle=False)["report"]))


def test_transfer_markers_and_correspondence_warn_of_a_poor_fit(case, capfd, tmp_path):
    d, source, target = case
    out = tmp_path / "from-markers"
    doc, warned = _transfer(capfd, d, out, "--markers", d / "one-based.json")
    saved = out / "correspondence.npz"
    level, text = expected_verdict(saved, source, target, d / "one-based.json")
    assert level == "poor" and _report(saved)["flipped"] / source.n_faces > 0.10
    assert " -- the markers look 1-based: subtract 1 from every index in the marker file first" in text
    assert warned == [line(saved, level, text)]
    assert doc["fit"] == {"level": level, "verdict": text}
    # the file read back by --correspondence (with its markers): judged from the report it holds,
    # the same words
    doc, warned = _transfer(capfd, d, tmp_path / "from-file", "--correspondence", saved,
                            "--markers", d / "one-based.json")
    assert warned == [line(saved, level, text)]
    assert doc["fit"] == {"level": level, "verdict": text}


def test_a_good_map_is_not_warned_of(case, capfd, tmp_path):
    d, source, target = case
    out = tmp_path / "good"
    doc, warned = _transfer(capfd, d, out, "--markers", FACE / "markers.json")
    level, text = expected_verdict(out / "correspondence.npz", source, target, FACE / "markers.json")
    assert (level, warned) == ("good", [])
    assert doc["fit"] == {"level": "good", "verdict": text}
    doc, warned = _transfer(capfd, d, tmp_path / "identity", target=FACE / "source.obj")   # no map: nothing to judge
    assert (doc["fit"], warned) == (None, [])


@pytest.mark.parametrize("damage", [{"flipped": "many"}, {"p95_distance_pct": None}, {"source_coverage": True},
                                    {"target_coverage": "DELETE"}])
def test_a_correspondence_file_whose_report_lacks_the_figures_is_not_judged(case, capfd, tmp_path, damage):
    d, _, _ = case
    main(["correspond", "--source", str(FACE / "source.obj"), "--target", str(FACE / "target.obj"),
          "--markers", str(d / "one-based.json"), "-o", str(tmp_path / "c.npz"), "--no-check", "-q"])
    data = dict(np.load(tmp_path / "c.npz", allow_pickle=False))
    report = {key: value for key, value in {**json.loads(str(data["report"])), **damage}.items()
              if value != "DELETE"}
    data["report"] = np.array(json.dumps(report))
    np.savez(tmp_path / "edited.npz", **data)
    doc, warned = _transfer(capfd, d, tmp_path / "out", "--correspondence", tmp_path / "edited.npz")
    assert (doc["fit"], warned) == (None, [])


def test_a_batch_map_of_wrong_markers_is_warned_of(case, tmp_path):
    from dtviewer.core.batch import CorrespondenceTask, run_correspondence

    d, source, target = case
    out = tmp_path / "camel" / "correspondences" / "face.npz"
    out.parent.mkdir(parents=True)
    task = CorrespondenceTask("head", "face", str(FACE / "source.obj"), str(FACE / "target.obj"),
                              str(d / "one-based.json"), str(out))
    for status in ("computed", "reused"):
        record = run_correspondence(task)
        assert record["status"] == status, record
        level, text = expected_verdict(out, source, target, d / "one-based.json")
        assert level == "poor"
        fit = [w for w in record["warnings"] if PHRASE in w]
        assert fit == [line(out, level, text).removeprefix("dtviewer: warning: ")]
    good = CorrespondenceTask("head", "face", str(FACE / "source.obj"), str(FACE / "target.obj"),
                              str(FACE / "markers.json"), str(tmp_path / "good.npz"))
    record = run_correspondence(good)
    assert record["status"] == "computed" and not [w for w in record.get("warnings", []) if PHRASE in w]
