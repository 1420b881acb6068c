"""Saving a project with an out-of-date correspondence says why it is out of date, in the "Out of
date" dialog and the status line, with the words the Correspondence panel uses: a changed solve
setting was reported as "the markers changed"."""

from __future__ import annotations

from dataclasses import replace

import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def save_as(window, path, monkeypatch):
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()


@pytest.mark.parametrize("change", ["solve settings", "markers", "both"])
def test_the_save_says_what_made_the_correspondence_out_of_date(window, demo, dialogs, tmp_path, monkeypatch,
                                                                change):
    window.open_demo("creature")
    window.interactive = True
    st = window.state
    st.set_correspondence(demo[1])
    assert st.status("correspondence") == "current"
    if change in ("solve settings", "both"):
        st.set_correspondence_params(replace(st.correspondence_params, w_smooth=2.0))
    if change in ("markers", "both"):
        st.delete_markers([st.markers[-1].id])
    QtWidgets.QApplication.processEvents()
    reason = {"solve settings": "the solve settings changed", "markers": "the markers changed",
              "both": "the markers and the solve settings changed"}[change]
    assert st.stale_reason() == reason
    assert window.corr_panel.phase.text() == f"out of date ({reason}) -- Solve again"     # the panel's words
    n = len(dialogs.warnings)
    save_as(window, tmp_path / "p.dtvproj", monkeypatch)
    note = f"the correspondence is out of date ({reason}); it is saved as such: press Solve to recompute it"
    assert dialogs.warnings[n:] == [("Out of date", note)]
    assert window.statusBar().currentMessage() == f"project saved to {tmp_path / 'p.dtvproj'}  ({note})"
