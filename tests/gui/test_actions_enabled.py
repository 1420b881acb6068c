"""Actions are enabled only when they can work (actions.ENABLED_WHEN, from the document model):
an empty window offers no Undo, Delete, Solve, Play, Build rig, Export...; they are enabled as
soon as the model has what they act on, and disabled again when it goes."""

from __future__ import annotations

import pytest
from PySide6 import QtWidgets

from hosts import open_solved_demo, press

pytestmark = pytest.mark.gui

RULED = ("save_project", "save_project_as", "load_poses", "load_pose_folder", "load_rig", "build_rig", "export",
         "screenshot", "undo", "redo", "delete", "reset", "view_front", "view_side",
         "view_top", "frame_all", "prev_pose", "next_pose", "play", "frame_back",
         "frame_forward", "first_frame", "last_frame", "load_markers", "save_markers", "mirror",
         "repick_source", "repick_target", "solve", "load_corr", "save_corr")


def enabled(window):
    return {a: window.act[a].isEnabled() for a in RULED}


def test_actions_are_disabled_in_an_empty_window_and_enabled_when_they_can_work(window, demo, dialogs, qtbot):
    from dtviewer.app import actions

    assert sorted(a.id for a in actions.ACTIONS if a.enabled) == sorted(RULED)
    st = window.state
    st.clear()
    QtWidgets.QApplication.processEvents()
    assert enabled(window) == {a: False for a in RULED}
    assert not window.corr_panel.solve_button.isEnabled()          # the panel's Solve button too
    # the keys do nothing either: Ctrl+Z, Del, Space, Ctrl+R say nothing and open nothing
    window.statusBar().clearMessage()
    for key in ("Ctrl+Z", "Del", "Space", "Ctrl+R"):
        press(window, key)
    assert window.statusBar().currentMessage() == "" and dialogs.warnings == [] and window.errors == []
    assert not window.corr_panel.running

    open_solved_demo(window, demo, precompute=False)        # meshes, poses, markers, a correspondence
    on = enabled(window)
    assert window.corr_panel.solve_button.isEnabled()
    assert [a for a, e in on.items() if not e] == ["undo", "redo", "delete", "repick_source", "repick_target"]
    st.select(st.markers[0].id)
    assert all(enabled(window)[a] for a in ("delete", "repick_source", "repick_target"))
    press(window, "Del")                                    # one edit: Undo can work, Redo cannot
    assert window.act["undo"].isEnabled() and not window.act["redo"].isEnabled()
    assert not window.act["delete"].isEnabled()             # the selected marker is gone
    press(window, "Ctrl+Z")
    assert window.act["redo"].isEnabled()
    st.set_poses(None, [])
    off = [a for a, e in enabled(window).items() if not e]
    assert {"play", "prev_pose", "next_pose", "frame_back", "frame_forward", "first_frame", "last_frame",
            "export"} <= set(off) and window.act["save_corr"].isEnabled()
    st.clear()
    QtWidgets.QApplication.processEvents()
    assert enabled(window) == {a: False for a in RULED}
