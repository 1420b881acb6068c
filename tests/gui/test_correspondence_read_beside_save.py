"""A correspondence file being loaded (read on the worker, the window live) and a save whose pose
check starts meanwhile (Save correspondence, Save project): the check superseded the read, and the
correspondence was not loaded, without a word.  Both are done: the save of the map shown at its
click, then the map read."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtCore

from test_check_record_save import _ask, _open

pytestmark = pytest.mark.gui


def test_a_save_chosen_while_a_correspondence_is_read_does_not_drop_it(window, demo, tmp_path, dialogs, qtbot,
                                                                       monkeypatch):
    from dtviewer.app import session
    from dtviewer.core.correspondence import load_correspondence

    st = _open(window, demo, tmp_path, qtbot, False)
    done = threading.Event()
    try:
        solved = st.correspondence
        kept = tmp_path / "kept.npz"
        _ask(monkeypatch, kept)
        window.act["save_corr"].trigger()                  # a correspondence file to load again
        st.set_correspondence(demo[1])                     # the map shown when Save is chosen
        assert st.correspondence is not solved
        real, started = session.read_correspondence, threading.Event()

        def held(*args):
            started.set()
            assert done.wait(60)
            return real(*args)

        monkeypatch.setattr(session, "read_correspondence", held)
        out = tmp_path / "saved.npz"

        def save_meanwhile():
            if started.is_set():
                timer.stop()
                _ask(monkeypatch, out)
                window.act["save_corr"].trigger()          # its pose check starts on the worker
                done.set()

        timer = QtCore.QTimer()
        timer.timeout.connect(save_meanwhile)
        timer.start(20)
        window.load_correspondence(kept)
        timer.stop()
        done.set()
        assert out.exists()
        np.testing.assert_array_equal(load_correspondence(out, st.source, st.target).pairs, demo[1].pairs)
        # the file read is the map now
        assert st.correspondence is not None and st.correspondence is not demo[1]
        np.testing.assert_array_equal(st.correspondence.pairs, load_correspondence(kept, st.source, st.target).pairs)
        assert str(st.correspondence_path) == str(kept)
    finally:
        done.set()
        st.clear()
