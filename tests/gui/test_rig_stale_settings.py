"""Rig mode: a rig built in the viewer is made with the transfer settings (the unmatched weight,
'Keep cuts open'), and every one of them is part of what the build is for.  Changed after the
build, the Rig dock says the rig is out of date and offers to build it again; changed during the
build, the build is stopped and its rig never used; the project keeps the settings the rig was
built with, so a reopened project says the same."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from PySide6 import QtCore
from PySide6.QtTest import QTest

from dtviewer.core.meshio import bbox_diagonal
from test_rig_mode import _open, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton


def _type_unmatched_weight(qtbot, window, value: str) -> None:
    """Type ``value`` into the timeline's "unmatched w" box and press Enter (a real edit)."""
    box = window.timeline.unmatched
    edit = box.lineEdit()
    edit.selectAll()
    QTest.keyClicks(edit, value)
    QTest.keyClick(edit, QtCore.Qt.Key.Key_Return)
    qtbot.wait(50)


def _core_rig(face, weight):  # noqa: F811
    from dtviewer.core.subspace import build_target_rig, load_target_basis

    scene = face["scene"]
    srig = load_target_basis(face["source_rig"], scene.source, role="source")
    return build_target_rig(scene.source, srig, scene.target, face["corr"].pairs, unmatched_weight=weight)


def test_a_changed_unmatched_weight_makes_the_built_rig_out_of_date(window, qtbot, face, dialogs,  # noqa: F811
                                                                    tmp_path):
    from dtviewer.app.project import read_project, restore_state, save_state
    from dtviewer.app.state import AppState

    _open(window, face)
    st, panel = window.state, window.rig_panel
    source_rig = str(face["source_rig"])
    window.build_rig(source_rig)
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    built = st.rig
    diag = bbox_diagonal(face["scene"].target.vertices)
    np.testing.assert_allclose(built.basis, face["rig"].basis, rtol=0, atol=1e-9 * diag)
    assert st.transfer_settings.unmatched_weight == 0.1 and st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()

    _type_unmatched_weight(qtbot, window, "1")
    assert st.transfer_settings.unmatched_weight == 1.0 and st.rig is built
    assert st.rig_build_stale() == "built with unmatched w 0.1 (now 1)"
    assert panel.info.text().endswith("; out of date (built with unmatched w 0.1 (now 1)): Build again to bring it up to date")
    assert not panel.again_button.isHidden()

    # saved while out of date: the project says what the rig was built with, and reopens out of date
    stale_path = tmp_path / "stale.dtvproj"
    save_state(stale_path, st)
    entry = json.loads(stale_path.read_text())["rig"]
    assert "unmatched_weight" not in entry and json.loads(stale_path.read_text())["transfer"]["unmatched_weight"] == 1.0
    back = AppState()
    restore_state(read_project(stale_path), back, stale_path)
    assert back.rig_build_stale() == "built with unmatched w 0.1 (now 1)"

    # Build again (a real click) builds with the current weight: the core's rig for w = 1
    QTest.mouseClick(panel.again_button, LEFT)
    qtbot.waitUntil(lambda: st.rig is not built and not panel.building, timeout=60000)
    expected = _core_rig(face, 1.0)
    np.testing.assert_allclose(st.rig.basis, expected.basis, rtol=0, atol=1e-9 * diag)
    assert np.abs(st.rig.basis - built.basis).max() > 1e-3 * diag       # the weight matters on this face
    assert st.rig_origin == {"built_from": source_rig, "unmatched_weight": 1.0,
                             "correspondence_fingerprint": list(face["corr_fingerprint"])}
    assert st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()

    # the project keeps the build's weight: reopened, the rig is current, not "out of date"
    path = tmp_path / "current.dtvproj"
    save_state(path, st)
    assert json.loads(path.read_text())["rig"]["unmatched_weight"] == 1.0
    back = AppState()
    restore_state(read_project(path), back, path)
    assert back.rig_origin["unmatched_weight"] == 1.0 and back.rig_build_stale() == ""
    np.testing.assert_array_equal(back.rig.basis, st.rig.basis)

    # undo the build: the first rig is back, out of date again for w = 1
    window.act["undo"].trigger()
    assert st.rig is built and st.rig_build_stale() == "built with unmatched w 0.1 (now 1)"
    assert "out of date" in panel.info.text()
    window.act["undo"].trigger()                   # and the weight: current again
    assert st.transfer_settings.unmatched_weight == 0.1 and st.rig_build_stale() == ""
    assert "out of date" not in panel.info.text() and panel.again_button.isHidden()


def test_a_weight_changed_during_the_build_stops_it(window, qtbot, face, dialogs, monkeypatch):  # noqa: F811
    from dtviewer.core import subspace

    _open(window, face)
    st, panel = window.state, window.rig_panel
    gate = threading.Event()
    build = subspace.build_target_rig_iter

    def held(*args, **kwargs):
        gate.wait(30)
        return (yield from build(*args, **kwargs))

    monkeypatch.setattr(subspace, "build_target_rig_iter", held)
    try:
        window.build_rig(face["source_rig"])
        assert panel.building
        _type_unmatched_weight(qtbot, window, "1")
        assert st.transfer_settings.unmatched_weight == 1.0
    finally:
        gate.set()
    qtbot.waitUntil(lambda: not panel.building, timeout=60000)
    qtbot.wait(300)                       # the stopped build's worker ends; its rig is never taken
    assert st.rig is None
    assert panel.info.text() == ("building the rig was stopped: the transfer settings changed during the build; "
                                 "build it again")
    # and a rig built for the old settings is refused by the model itself
    started = st.rig_build_inputs()
    st.set_transfer_settings(unmatched_weight=0.5)
    from dtviewer.app.state import StateError

    with pytest.raises(StateError, match="the transfer settings changed while it was built"):
        st.set_rig(face["rig"], {"built_from": str(face["source_rig"])}, built_for=started)
    assert st.rig is None


def test_the_demo_s_rig_build_stopped_by_a_new_weight_is_built_again_with_it(window, qtbot, face,  # noqa: F811
                                                                            dialogs, monkeypatch):
    from test_rig_demo_again import hold_first_build

    gate, calls = hold_first_build(monkeypatch)
    panel, st = window.rig_panel, window.state
    try:
        window.open_demo("face")
        st.set_correspondence(face["corr"])               # solved: the demo's rig build starts
        qtbot.waitUntil(lambda: panel.builder.busy and calls == [1], timeout=10000)
        _type_unmatched_weight(qtbot, window, "1")       # while it builds: stopped, started again with w = 1
        assert st.transfer_settings.unmatched_weight == 1.0
        qtbot.waitUntil(lambda: len(calls) == 2, timeout=10000)
    finally:
        gate.set()
    qtbot.waitUntil(lambda: st.rig is not None and not panel.building, timeout=60000)
    assert st.rig_origin["unmatched_weight"] == 1.0 and st.rig_build_stale() == "" and len(calls) == 2
    assert panel.demo_rig is None and dialogs.warnings == []
    diag = bbox_diagonal(face["scene"].target.vertices)
    np.testing.assert_allclose(st.rig.basis, _core_rig(face, 1.0).basis, rtol=0, atol=1e-9 * diag)
