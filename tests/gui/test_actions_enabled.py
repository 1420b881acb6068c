"""Actions are enabled only when they can work (actions.ENABLED_WHEN, from the document model):
an empty window offers no Undo, Delete, Solve, Play, Build rig, Export...; they are enabled as
soon as the model has what they act on, and disabled again when it goes."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets

from hosts import open_solved_demo, press

pytestmark = pytest.mark.gui

RULED = ("save_project", "save_project_as", "load_poses", "load_pose_folder", "load_rig", "build_rig", "export",
         "screenshot", "undo", "redo", "delete", "reset", "view_front", "view_side",
         "view_top", "frame_all", "prev_pose", "next_pose", "play", "frame_back",
         "frame_forward", "first_frame", "last_frame", "load_markers", "save_markers", "mirror",
         "repick_source", "repick_target", "solve", "load_corr", "save_corr", "rename", "center",
         "frame_selected", "cancel_solve")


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
    assert [a for a, e in on.items() if not e] == ["undo", "redo", "delete", "repick_source", "repick_target",
                                                   "rename", "center", "frame_selected", "cancel_solve"]
    st.select(st.markers[0].id)
    assert all(enabled(window)[a] for a in ("delete", "repick_source", "repick_target", "rename", "center",
                                            "frame_selected"))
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


def test_actions_on_the_selected_marker_are_disabled_and_their_keys_do_nothing_without_one(window, demo, dialogs,
                                                                                          qtbot):
    """F2, F and Shift+F with no marker selected: disabled, and the keys move no camera and open no
    editor; with one selected they act.  The Markers dock's Mirror is disabled without markers."""
    open_solved_demo(window, demo, precompute=False)
    st = window.state
    st.select(None)
    QtWidgets.QApplication.processEvents()
    cams = window.scene.cameras()
    window.statusBar().clearMessage()
    for key in ("F2", "F", "Shift+F"):
        press(window, key)
    assert not any(window.act[a].isEnabled() for a in ("rename", "center", "frame_selected"))
    assert window.scene.cameras() == cams and window.statusBar().currentMessage() == ""
    assert window.errors == [] and window.markers_panel.table.state() != QtWidgets.QAbstractItemView.State.EditingState
    st.select(st.markers[3].id)
    QtWidgets.QApplication.processEvents()
    press(window, "F")                                  # enabled: the cameras centre on it
    assert window.scene.cameras() != cams
    press(window, "F2")                                 # the name editor opens
    assert window.markers_panel.table.state() == QtWidgets.QAbstractItemView.State.EditingState
    from PySide6.QtTest import QTest

    QTest.keyClick(QtWidgets.QApplication.focusWidget(), QtCore.Qt.Key.Key_Escape)    # the edit abandoned
    qtbot.waitUntil(lambda: window.markers_panel.table.state() != QtWidgets.QAbstractItemView.State.EditingState)

    panel = window.markers_panel
    assert panel.mirror_button.isEnabled()
    st.set_markers([])
    QtWidgets.QApplication.processEvents()
    assert not panel.mirror_button.isEnabled() and not window.act["mirror"].isEnabled()
    qtbot.mouseClick(panel.mirror_button, QtCore.Qt.MouseButton.LeftButton)
    press(window, "Ctrl+Shift+M")
    assert st.markers == [] and window.errors == [] and dialogs.warnings == []
    st.undo()                                          # the markers back: Mirror works again
    QtWidgets.QApplication.processEvents()
    assert panel.mirror_button.isEnabled() and window.act["mirror"].isEnabled()
    st.clear()


def test_build_rig_needs_a_correspondence_between_meshes_of_other_topologies(window, demo, dialogs):
    from dtviewer.core.meshio import Mesh

    open_solved_demo(window, demo, precompute=False)
    st = window.state
    assert window.act["build_rig"].isEnabled()
    st.set_correspondence(None)
    QtWidgets.QApplication.processEvents()
    assert not window.act["build_rig"].isEnabled()      # the creature's meshes: other faces
    same = Mesh(st.source.vertices * 2.0, st.source.faces, name="twin")
    st.set_mesh("target", same)                         # one topology: built through the identity
    QtWidgets.QApplication.processEvents()
    assert window.act["build_rig"].isEnabled()
    st.clear()


def test_cancel_solve_is_enabled_only_while_a_solve_runs(window, demo, dialogs, qtbot):
    open_solved_demo(window, demo, precompute=False)
    st = window.state
    assert not window.act["cancel_solve"].isEnabled()
    press(window, "Ctrl+.")                             # nothing to cancel: nothing said
    assert window.errors == []
    st.set_correspondence(None)
    press(window, "Ctrl+R")
    qtbot.waitUntil(lambda: window.corr_panel.running, timeout=10000)
    assert window.act["cancel_solve"].isEnabled()
    press(window, "Ctrl+.")
    qtbot.waitUntil(lambda: not window.corr_panel.running, timeout=30000)
    assert not window.act["cancel_solve"].isEnabled() and st.correspondence is None
    st.clear()
