"""A correspondence saved from the viewer (Save correspondence, a project's own file) carries the pose check record ``dtviewer correspond``
writes (core/check_record.py) when the Neutral pose panel's check of exactly these meshes and
markers is the markers-only check of the default parameters (the one the panel runs before a
solve and keeps), so that ``dtviewer transfer`` on it trusts it and warns as the verdict says; after
a marker edit the panel has not checked, the save checks the saved markers itself (never a record of
other markers)."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from test_export_check_verdicts import bent

pytestmark = pytest.mark.gui

WARNING = "not in a pose comparable to the source"


def _load(window, demo, tmp_path, bend: bool, qtbot):
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(tmp_path / "tgt.obj", bent(scene.target) if bend else scene.target.vertices, scene.target.faces)
    (tmp_path / "poses").mkdir()
    for k in range(2):
        write_obj(tmp_path / "poses" / f"walk-{k:02d}.obj", scene.poses.vertices[k], scene.source.faces)
    st = window.state
    st.clear()
    window.load_source(tmp_path / "src.obj")
    window.load_target(tmp_path / "tgt.obj")
    st.set_markers(scene.markers)
    qtbot.waitUntil(lambda: st.result("check") is not None, timeout=60000)     # markers only: no map yet
    return st


def _save(window, monkeypatch, path):
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    assert window.open_dialog("save_correspondence")
    QtWidgets.QApplication.processEvents()


@pytest.mark.parametrize("bend", [True, False], ids=["not-comparable", "comparable"])
def test_a_saved_correspondence_records_the_viewers_markers_only_check(window, demo, tmp_path, dialogs, qtbot,
                                                                       monkeypatch, capsys, bend):
    from dtviewer.cli import main
    from dtviewer.core import check_record
    from dtviewer.core.correspondence import correspond, load_correspondence

    st = _load(window, demo, tmp_path, bend, qtbot)
    markers_only = st.result("check")
    try:
        corr = correspond(st.source, st.target, st.to_markers())
        st.set_correspondence(corr)
        # the panel checks again with the map (dense points): that is not the check a record stands for
        qtbot.waitUntil(lambda: st.result("check") is not None and st.result("check") is not markers_only,
                        timeout=60000)
        assert st.result("check").value.details["dense"]
        # a project's own correspondence file carries it too
        from dtviewer.app.project import correspondence_path_for

        window.save_project(tmp_path / "shot.dtvproj")
        own = load_correspondence(correspondence_path_for(tmp_path / "shot.dtvproj"), st.source, st.target)
        in_project, _ = check_record.trusted_record(own.report, check_record.hashes_of(st.source, st.target,
                                                                                       st.to_markers()))
        out = tmp_path / "saved.npz"
        _save(window, monkeypatch, out)
        assert "check" not in st.correspondence.report           # the model's correspondence is unchanged
        saved = load_correspondence(out, st.source, st.target)
        hashes = check_record.hashes_of(st.source, st.target, st.to_markers())
        rec, why = check_record.trusted_record(saved.report, hashes)
        assert why == "" and rec is not None
        # the record is the one dtviewer correspond makes for these inputs, but its run time
        expected = check_record.make_record(st.source, st.target, st.to_markers())
        assert {k: v for k, v in rec.items() if k != "seconds"} == \
            {k: v for k, v in expected.items() if k != "seconds"}
        assert rec["comparable"] is (not bend) and rec["ran"] is True
        assert {k: v for k, v in in_project.items() if k != "seconds"} == \
            {k: v for k, v in expected.items() if k != "seconds"}
        assert check_record.verdict_word(rec) == ("NOT COMPARABLE" if bend else "COMPARABLE")

        # the command line trusts it: warns from it when not comparable, else says nothing of the check
        capsys.readouterr()
        args = ["transfer", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "tgt.obj"),
                "--poses", str(tmp_path / "poses"), "--correspondence", str(out), "-o", str(tmp_path / "out"), "-q"]
        assert main(args) == 0
        err = capsys.readouterr().err
        said = [line for line in err.splitlines() if WARNING in line]
        assert len(said) == (1 if bend else 0)
        if bend:
            assert f"({check_record.differs_text(rec)}, recorded in {out})" in said[0]
        assert "records no pose check" not in err and "records a pose check" not in err

        # a marker edit, solved again but not checked again by the panel: the save checks the markers
        # saved (on the window's worker) and records that check, never the panel's of the old markers
        m = st.markers[0]
        st.move_marker(m.id, "target", int(st.target.faces[0][0]) if m.target != st.target.faces[0][0]
                       else int(st.target.faces[0][1]))
        st.set_correspondence(correspond(st.source, st.target, st.to_markers()))
        assert st.correspondence is not None
        again = tmp_path / "edited.npz"
        _save(window, monkeypatch, again)
        edited = load_correspondence(again, st.source, st.target)
        rec, why = check_record.trusted_record(edited.report, check_record.hashes_of(
            st.source, st.target, st.to_markers()))
        assert why == "" and rec["markers_hash"] != expected["markers_hash"]
        assert {k: v for k, v in rec.items() if k != "seconds"} == \
            {k: v for k, v in check_record.make_record(st.source, st.target, st.to_markers()).items()
             if k != "seconds"}
        capsys.readouterr()
        assert main(args[:-5] + ["--correspondence", str(again), "-o", str(tmp_path / "out2")]) == 0
        err = capsys.readouterr().err
        assert "records no pose check" not in err and len([s for s in err.splitlines() if WARNING in s]) == \
            (0 if rec["comparable"] else 1)
    finally:
        st.clear()
