"""Crash recovery brings back the solve settings (w smooth, w identity, the w closest steps, the map
threshold, the decimation switch) as a project file does: they were not in the autosave, so after a
crash and Restore w smooth was back to 1.0 and nothing said so.  An autosave written without them
(an earlier version's) is restored as before and says they were not restored."""

from __future__ import annotations

import dataclasses
import json

import pytest
from PySide6 import QtWidgets

from test_recovery_changed import close, new_window, write_meshes

pytestmark = pytest.mark.gui

NOT_SAVED = ("the solve settings (w smooth, w identity, w closest steps, map threshold) were not in the autosave "
             "(an earlier version's), so they were not restored: the ones shown are this session's; set them "
             "again if you had changed them")


def crashed(folder, state_dir, qtbot):
    """A window with changed solve and transfer settings and markers, autosaved, then "crashed"."""
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=state_dir)
    win.ask_on_close = False
    win.load_source(folder / "src.obj")
    win.load_target(folder / "tgt.obj")
    st = win.state
    params = dataclasses.replace(st.correspondence_params, w_smooth=2.0, w_identity=5e-5, map_threshold=0.05,
                                 w_closest=(1.0, 10.0, 123.456789), coarse_above=0)
    st.set_correspondence_params(params)
    st.set_transfer_settings(unmatched_weight=1.0)
    st.add_marker(10, 20, "a")
    st.add_marker(30, 40)
    st.add_marker(50, 60, "c")
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    win._autosave_timer.stop()
    return win, st.correspondence_params


def restored_with(folder, qtbot, edit):
    """``(first, second)``: the crashed window, its autosave's record changed by ``edit(record)``, and
    a new window on the same state folder (its recovery not offered yet)."""
    from dtviewer.core.atomic import atomic_write_json

    write_meshes(folder)
    state_dir = folder / "state"
    first, _ = crashed(folder, state_dir, qtbot)
    record = json.loads(first.autosave.path.read_text())
    edit(record)
    atomic_write_json(first.autosave.path, record)
    return first, new_window(state_dir)


def test_the_solve_settings_come_back_exactly(qapp, qtbot, tmp_path, dialogs):
    from dtviewer.core.correspondence import CorrespondenceParams

    write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first, params = crashed(tmp_path, state_dir, qtbot)
    record = json.loads(first.autosave.path.read_text())
    assert record["solve"] == params.to_dict() and record["transfer"]["unmatched_weight"] == 1.0
    second = new_window(state_dir)
    try:
        assert second.state.correspondence_params == CorrespondenceParams()      # the defaults before
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        st = second.state
        assert st.correspondence_params == params and st.transfer_settings.unmatched_weight == 1.0
        panel = second.corr_panel                    # the panel shows them (and Solve uses them as they are)
        assert panel.w_smooth.value() == 2.0 and panel.map_threshold.value() == 0.05
        assert panel.schedule.text() == "1, 10, 123.456789" and not panel.decimate_big.isChecked()
        assert panel.params() == params
        assert not [w for w in dialogs.warnings if "solve settings" in w[1]]
        # the question named them, each as the panel shows it, and the transfer settings
        asked = dialogs.questions[-1].split("\n\n")
        assert asked[-2] == ("It restores its solve settings: w smooth 2, w identity 5e-05, w closest steps 1, 10, "
                             "123.456789, map threshold 0.05, 'Big sources: fit a decimated copy first' off; its "
                             "transfer settings: unmatched w 1, Keep cuts open off.")
        assert asked[-1].startswith("Restore that session (meshes, poses, markers, pins, view settings)?")
        st.undo()                                    # undoable: this session's settings again, the rest kept
        assert st.correspondence_params == CorrespondenceParams() and len(st.markers) == 3
        assert panel.w_smooth.value() == 1.0
    finally:
        close(qapp, first, second)


def test_an_autosave_without_them_is_restored_as_before_saying_so(qapp, qtbot, tmp_path, dialogs):
    from dtviewer.core.correspondence import CorrespondenceParams

    first, second = restored_with(tmp_path, qtbot, lambda record: record.pop("solve"))  # as an earlier version wrote it
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        st = second.state
        assert [(m.source, m.target) for m in st.markers] == [(10, 20), (30, 40), (50, 60)]
        assert st.transfer_settings.unmatched_weight == 1.0
        assert st.correspondence_params == CorrespondenceParams()                  # this session's, as before
        assert ("Solve settings not restored", NOT_SAVED) in dialogs.warnings
        assert dialogs.questions[-1].split("\n\n")[-2] == (          # the question said so before
            "The autosave has no solve settings (an earlier version's): the ones shown now stay; its transfer "
            "settings: unmatched w 1, Keep cuts open off.")
        assert NOT_SAVED in second.statusBar().currentMessage()
    finally:
        close(qapp, first, second)


def test_unreadable_solve_settings_are_said_and_the_rest_restored(qapp, qtbot, tmp_path, dialogs):
    from dtviewer.core.correspondence import CorrespondenceParams

    first, second = restored_with(tmp_path, qtbot, lambda record: record.update(solve="w smooth 2"))
    try:
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        st = second.state
        assert len(st.markers) == 3 and st.correspondence_params == CorrespondenceParams()
        said = [text for title, text in dialogs.warnings if title == "Solve settings not restored"]
        assert said == ["the solve settings were not restored (autosave: 'solve' must be an object of the "
                        "correspondence's solve settings.); the ones shown are this session's"]
        assert dialogs.questions[-1].split("\n\n")[-2] == (
            "Its solve settings cannot be read (autosave: 'solve' must be an object of the correspondence's solve "
            "settings.): the ones shown now stay; its transfer settings: unmatched w 1, Keep cuts open off.")
    finally:
        close(qapp, first, second)
