"""The start-up's recovery plan is worked out on a worker; when other meshes are loaded meanwhile it
is worked out again for them, for the autosave first read (the crashed session's).  Before, the
second round read the autosaves again and got this window's own, written by the work done in the
meantime: the window offered to restore its own one marker instead of the crashed session's three,
and No deleted its own autosave (the crash protection of that marker)."""

from __future__ import annotations

import shutil
import threading

import pytest

from test_recovery_changed import close, crashed_session, new_window, write_meshes
from test_recovery_worker import click_when_asked

pytestmark = pytest.mark.gui


@pytest.mark.parametrize("answer", ["No", "Yes"])
def test_worked_out_again_it_offers_the_crashed_session_s_autosave(qapp, qtbot, tmp_path, monkeypatch, answer):
    from dtviewer.app import session

    write_meshes(tmp_path)
    shutil.copy(tmp_path / "tgt.obj", tmp_path / "tgt2.obj")
    state_dir = tmp_path / "state"
    first, made = crashed_session(tmp_path, state_dir, qtbot)
    crashed = next(state_dir.glob("session-autosave*.json"))
    second = new_window(state_dir)
    second.show()
    second.load_source(tmp_path / "src.obj")
    second.load_target(tmp_path / "tgt.obj")
    gui = threading.current_thread()
    gate, held = threading.Event(), []
    fingerprint = session.mesh_fingerprint

    def held_fingerprint(mesh):          # the worker's hashing waits until the user has gone on
        if threading.current_thread() is not gui and not gate.is_set():
            held.append(mesh)
            assert gate.wait(20)
        return fingerprint(mesh)

    monkeypatch.setattr(session, "mesh_fingerprint", held_fingerprint)
    seen = []
    clicker = click_when_asked(answer, seen)
    try:
        assert second.offer_recovery(wait=False) is None
        qtbot.waitUntil(lambda: bool(held), timeout=10000)
        second.state.add_marker(1, 2, "mine")                       # the user goes on working: autosaved
        qtbot.waitUntil(lambda: second.autosave.path.exists(), timeout=5000)
        second.load_target(tmp_path / "tgt2.obj")                   # and loads another target
        gate.set()
        qtbot.waitUntil(lambda: bool(seen), timeout=20000)
        qapp.processEvents()
    finally:
        gate.set()
        clicker.stop()
    assert len(seen) == 1 and "3 markers" in seen[0], seen
    if answer == "No":
        assert not crashed.exists()                     # the crashed session's autosave is discarded ...
        assert second.autosave.path.exists()            # ... this session's own is kept
        assert [m.name for m in second.state.markers] == ["mine"]
    else:
        assert len(second.state.markers) == 3
    close(qapp, first, second)
