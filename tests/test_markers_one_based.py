"""A 1-based marker file read as 0-based (every index one too high: read without complaint while no
index reaches the vertex count) is said as such, by `correspond` (and so by everything that solves a
correspondence) and by `check`, instead of only as a pose difference ("pose the target like the
source").  The paper's markers written 1-based leave 35 % of the camel markers' spread unexplained,
16 % with every index less one; the 0-based file with every index less one leaves 41 %."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import correspondence as corr
from dtviewer.core.markers import MarkerWarning, Markers, save_markers
from dtviewer.core.meshio import load_mesh

PHRASE = "markers look 1-based"


@pytest.fixture(scope="module")
def one_based(tmp_path_factory, horse_camel_markers):
    path = tmp_path_factory.mktemp("one-based") / "horse-camel-1.cons"
    save_markers(path, Markers(np.asarray(horse_camel_markers.pairs) + 1))
    return path


def test_the_papers_markers_are_not_said(horse, camel, horse_camel_markers, horse_camel_dir):
    P = np.asarray(horse_camel_markers.pairs)
    assert corr.one_based_text(horse.vertices, camel.vertices, P) is None
    for path in sorted(horse_camel_dir.glob("horse-*.obj")):      # every pose against the camel
        assert corr.one_based_text(load_mesh(path).vertices, camel.vertices, P) is None, path


def test_one_based_markers_are_said(horse, camel, horse_camel_markers):
    P = np.asarray(horse_camel_markers.pairs)
    text = corr.one_based_text(horse.vertices, camel.vertices, P + 1)
    assert text is not None and text.startswith(f"the {len(P)} {PHRASE}: with every index less one")
    assert "16% of the target markers' spread unexplained, against 35% as read" in text
    assert text.endswith("subtract 1 from every index in the file")
    # a marker on vertex 0 cannot be 1-based; fewer than ONE_BASED_MIN pairs are not judged
    assert corr.one_based_text(horse.vertices, camel.vertices, np.r_[P + 1, [[0, 5]]]) is None
    assert corr.one_based_text(horse.vertices, camel.vertices, (P + 1)[: corr.ONE_BASED_MIN - 1]) is None


def test_correspond_warns_before_the_solve(horse, camel, horse_camel_markers, one_based):
    from dtviewer.core.markers import load_markers

    for markers, said in ((horse_camel_markers, 0), (load_markers(one_based, horse, camel), 1)):
        work = corr.correspond_iter(horse, camel, markers)
        with warnings.catch_warnings(record=True) as got:
            warnings.simplefilter("always")
            next(work)                          # the alignment: the markers are judged there
            next(work)
        work.close()
        hits = [w for w in got if issubclass(w.category, MarkerWarning) and PHRASE in str(w.message)]
        assert len(hits) == said
        if said:      # of the marker file, whose indices are to be fixed (not of the target mesh)
            assert str(hits[0].message).startswith(f"{one_based}: the 107 {PHRASE}")
    # markers not read from a file (picked in the viewer): said of the target
    work = corr.correspond_iter(horse, camel, Markers(np.asarray(load_markers(one_based, horse, camel).pairs)))
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        next(work)
        next(work)
    work.close()
    hits = [str(w.message) for w in got if issubclass(w.category, MarkerWarning) and PHRASE in str(w.message)]
    assert len(hits) == 1 and hits[0].startswith(f"{camel.path}: the 107 {PHRASE}")


def test_correspond_and_transfer_name_the_marker_file(tmp_path, capsys):
    """The command lines' warning names the marker file to fix ("subtract 1 from every index in the
    file"); it named the target mesh, whose OBJ face indices are 1-based by right."""
    from dtviewer.core.markers import load_markers

    face = Path(__file__).resolve().parents[1] / "resources" / "demo" / "face"
    S, T = load_mesh(face / "source.obj"), load_mesh(face / "target.obj")
    wrong = tmp_path / "face-1.json"
    save_markers(wrong, Markers(np.asarray(load_markers(face / "markers.json", S, T).pairs) + 1))
    common = ["--source", str(face / "source.obj"), "--target", str(face / "target.obj"), "--markers", str(wrong),
              "--no-check", "-q"]
    np.savez(tmp_path / "poses.npz", vertices=S.vertices[None])
    for argv in (["correspond", *common, "-o", str(tmp_path / "c.npz")],
                 ["transfer", *common, "--poses", str(tmp_path / "poses.npz"), "-o", str(tmp_path / "out"),
                  "--format", "npz"]):
        assert main(argv) == 0
        lines = [line for line in capsys.readouterr().err.splitlines()
                 if PHRASE in line and "the correspondence's fit is" not in line]      # (the fit's advice says it too)
        assert len(lines) == 1 and lines[0].startswith(f"dtviewer: warning: {wrong}: the 22 {PHRASE}: ")
        assert lines[0].endswith("subtract 1 from every index in the file")


def test_check_says_it(one_based, horse_camel_dir, capsys):
    src, tgt = horse_camel_dir / "horse-reference.obj", horse_camel_dir / "camel-reference.obj"
    for cons, said in ((horse_camel_dir / "horse-camel.cons", 0), (one_based, 1)):
        main(["check", "--source", str(src), "--target", str(tgt), "--markers", str(cons)])
        got = capsys.readouterr()
        lines = [line for line in got.err.splitlines() if PHRASE in line]
        assert len(lines) == said
        if said:
            assert lines[0].startswith(f"dtviewer: warning: {cons}: the 107 {PHRASE}")
            # the advice is to fix the file, not to re-pose a correct target (143.5 deg "not comparable")
            assert "NOT COMPARABLE" in got.out and "Pose the meshes alike" not in got.out
            assert got.out.splitlines()[-1] == (f"  Fix the marker file {cons} first (see the warning above): with "
                                                "its markers on other vertices than picked, this verdict is about "
                                                "the markers, not the poses.")
        main(["check", "--source", str(src), "--target", str(tgt), "--markers", str(cons), "--json"])
        got = capsys.readouterr()
        doc = json.loads(got.out)
        warned = [line for line in got.err.splitlines() if PHRASE in line]
        assert doc["markers_warning"] == (warned[0].removeprefix(f"dtviewer: warning: {cons}: ") if said else None)


@pytest.mark.parametrize("demo", ["face", "creature"])
def test_the_demos_markers(demo):
    from dtviewer.core.markers import load_markers

    root = Path(__file__).resolve().parents[1] / "resources" / "demo" / demo
    names = {"face": ("source.obj", "target.obj", "markers.json"),
             "creature": ("pony.obj", "camel.obj", "pony-camel-markers.json")}[demo]
    S, T = load_mesh(root / names[0]), load_mesh(root / names[1])
    P = np.asarray(load_markers(root / names[2], S, T).pairs)
    assert corr.one_based_text(S.vertices, T.vertices, P) is None
    assert corr.one_based_text(S.vertices, T.vertices, P + 1) is not None


def test_the_pose_warning_under_such_markers_says_to_fix_them(tmp_path, capsys):
    """The pose check finds the references not comparable under markers that look 1-based (the face
    demo's: 48 deg); its line said "pose the target like the source", a correct target.  It now says
    the difference is the markers' and to fix the file, from `correspond` and from `transfer`
    reading the map."""
    from dtviewer.core.check_record import differs_text
    from dtviewer.core.markers import load_markers

    face = Path(__file__).resolve().parents[1] / "resources" / "demo" / "face"
    S, T = load_mesh(face / "source.obj"), load_mesh(face / "target.obj")
    wrong = tmp_path / "face-1.json"
    save_markers(wrong, Markers(np.asarray(load_markers(face / "markers.json", S, T).pairs) + 1))
    src, tgt, out = face / "source.obj", face / "target.obj", tmp_path / "c.npz"
    assert main(["correspond", "--source", str(src), "--target", str(tgt), "--markers", str(wrong), "-o", str(out),
                 "-q"]) == 0
    record = json.loads(str(np.load(out, allow_pickle=False)["report"]))["check"]
    assert record["comparable"] is False
    start = f"dtviewer: warning: {tgt}: the pose check finds it not in a pose comparable to the source {src}'s"
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith(start)]
    assert lines == [f"{start} ({differs_text(record)}), but the markers of {wrong} look 1-based (see above): that "
                     "difference is theirs, not the poses'; fix the marker file first, then solve again; `dtviewer "
                     "transfer` warns the same from this file (--no-check skips it)"]
    np.savez(tmp_path / "poses.npz", vertices=S.vertices[None])
    assert main(["transfer", "--source", str(src), "--target", str(tgt), "--correspondence", str(out), "--poses",
                 str(tmp_path / "poses.npz"), "-o", str(tmp_path / "o"), "--format", "npz", "-q"]) == 0
    err = capsys.readouterr().err
    assert "pose the target like the source" not in err
    lines = [line for line in err.splitlines() if line.startswith(start)]
    assert len(lines) == 1 and lines[0].startswith(f"{start} ({differs_text(record)}, recorded in {out}), but the "
                                                   "markers look 1-based (see above): that difference is theirs")
    # a batch's map of those markers: its warning line says the same
    from dtviewer.core.batch import CorrespondenceTask, run_correspondence

    task = CorrespondenceTask("head", "face", str(src), str(tgt), str(wrong), str(tmp_path / "b.npz"))
    got = run_correspondence(task)
    assert got["status"] == "computed" and got["warning"] == (
        f"{tgt}: the pose check finds it not in a pose comparable to the source {src}'s ({differs_text(record)}), "
        f"but the markers of {wrong} look 1-based (see above): that difference is theirs, not the poses'; fix the "
        "marker file first, then solve again; its pairs are transferred all the same")
