"""The pose check a save runs first (Save project, Save correspondence) runs on the viewer's worker
with the window live: a project opened meanwhile replaced the session, and the save then went on
and wrote the project just opened into the file chosen for the one that was shown at the click
(another project's file replaced by a copy of the one opened, without a word).  Another session
opened while the check runs cancels the save: nothing written."""

from __future__ import annotations

import pytest

from test_check_record_save import _ask, _gate, _meanwhile, _open

pytestmark = pytest.mark.gui


def test_a_project_opened_while_the_save_check_runs_cancels_the_save(window, demo, tmp_path, dialogs, qtbot,
                                                                     monkeypatch):
    from dtviewer.app.project import correspondence_path_for

    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        other = tmp_path / "other.dtvproj"
        _ask(monkeypatch, other)
        window.act["save_project_as"].trigger()            # the project opened during the next save
        assert other.exists() and not st.dirty
        saved = other.read_bytes()
        st.rename_marker(st.markers[0].id, "renamed")        # the session shown: unsaved, as shot.dtvproj
        (tmp_path / "shot").mkdir()
        shot = tmp_path / "shot" / "shot.dtvproj"
        entered, gate = _gate(monkeypatch)

        def open_other():
            window.open_project(other)
            gate.set()

        _ask(monkeypatch, shot)
        timer = _meanwhile(qtbot, entered, open_other)
        assert window.save_project_dialog() is False
        timer.stop()
        assert entered.is_set()
        assert st.project_path == other and [m.name for m in st.markers][0] != "renamed"   # the project opened
        assert not shot.exists() and not correspondence_path_for(shot).exists()          # nothing written
        assert list((tmp_path / "shot").iterdir()) == []
        assert other.read_bytes() == saved
        assert window.statusBar().currentMessage() == ("saving the project was cancelled: nothing was written "
                                                       "(shot.dtvproj and its files are as they were)")
    finally:
        gate.set()
        st.clear()
