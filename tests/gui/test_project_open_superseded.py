"""A project being opened (its files read on the worker, the window live) whose read another read
of that worker supersedes -- a save's pose check started meanwhile (Save correspondence) -- is not
opened: that was silent, the status line telling the save, so the user went on in the previous
session taking it for the project.  The status says the project was not opened."""

from __future__ import annotations

import threading

import pytest

from test_check_record_save import _ask, _open

pytestmark = pytest.mark.gui


def test_a_project_open_superseded_by_a_saves_check_says_it_was_not_opened(window, demo, tmp_path, dialogs, qtbot,
                                                                           monkeypatch):
    from PySide6 import QtCore

    from dtviewer.core import meshio

    st = _open(window, demo, tmp_path, qtbot, True)
    try:
        project = tmp_path / "shot.dtvproj"
        _ask(monkeypatch, project)
        window.act["save_project_as"].trigger()
        assert project.exists()
        st.set_transfer_settings(unmatched_weight=0.5)            # an unsaved change
        before = (st.source, st.target, st.project_path, st.transfer_settings)
        gate, waiting, real = threading.Event(), threading.Event(), meshio.load_mesh

        def held(*a, **k):
            if threading.current_thread() is not threading.main_thread():
                waiting.set()
                gate.wait(60)
            return real(*a, **k)

        monkeypatch.setattr(meshio, "load_mesh", held)
        out = tmp_path / "saved.npz"

        def save_meanwhile():
            if waiting.is_set():
                timer.stop()
                _ask(monkeypatch, out)
                window.act["save_corr"].trigger()         # its pose check supersedes the project's read
                gate.set()

        timer = QtCore.QTimer()
        timer.timeout.connect(save_meanwhile)
        timer.start(20)
        window.open_project(project)
        timer.stop()
        gate.set()
        assert out.exists(), (window.errors, dialogs.warnings, window.statusBar().currentMessage())
        assert (st.source, st.target, st.project_path, st.transfer_settings) == before          # not opened ...
        assert window.statusBar().currentMessage() == (                    # ... and said so
            "shot.dtvproj was not opened: a save's pose check started on the worker while its files were "
            "read; open it again")
    finally:
        st.clear()
