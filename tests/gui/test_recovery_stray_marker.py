"""An autosave holding a marker on a vertex no face uses (made before such markers were refused, or
restored from a project that held one): Solve refuses that marker, labelled "markers", so the
restored session failed at Solve. The recovery now restores the rest of the work and leaves that
marker out, saying which one in its question and after the restore: what loses the least work (the
marker left out could never be used), whether it restores the whole session or only the markers
onto the meshes loaded now."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtWidgets

from test_project_stray_marker import write_meshes
from test_recovery_changed import close, new_window

pytestmark = pytest.mark.gui


def demo_pairs():
    from dtviewer.demos import load_demo

    return [tuple(p) for p in load_demo("creature").markers.pairs.tolist()]


def crashed_session(folder, state_dir, qtbot, stray):
    """A window that loads the files, places the demo's markers and one on the target's stray vertex
    (the second row) and a pin, is autosaved, then "crashes" (its autosave timer stopped, never shut
    down)."""
    win = new_window(state_dir)
    win.load_source(folder / "src.obj")
    win.load_target(folder / "tgt.obj")
    st = win.state
    good = demo_pairs()
    st.add_marker(*good[0], "a")
    st.add_marker(30, stray, "tail")
    for s, t in good[1:]:
        st.add_marker(s, t)
    st.pins.add(7)
    qtbot.waitUntil(lambda: win.autosave.path.exists(), timeout=5000)
    win._autosave_timer.stop()
    return win


def left_out(stray):
    return (f"marker 1 'tail' (on target vertex {stray}, which no face of the target mesh uses) is not on the "
            "surface, so Solve could not match it: it is left out, the other markers restored")


@pytest.mark.parametrize("scope", ["session", "markers"])
def test_the_recovery_restores_the_other_markers_and_says_which_it_left_out(qapp, qtbot, tmp_path, dialogs, scope):
    stray = write_meshes(tmp_path)
    state_dir = tmp_path / "state"
    first = crashed_session(tmp_path, state_dir, qtbot, stray)
    second = new_window(state_dir)
    try:
        if scope == "markers":                 # the very meshes loaded again: only the markers are offered
            second.load_source(tmp_path / "src.obj")
            second.load_target(tmp_path / "tgt.obj")
        dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
        assert second.offer_recovery(), (dialogs.warnings, second.errors)
        asked = dialogs.questions[-1]
        good = demo_pairs()
        n_good = len(good)
        assert asked.startswith("Unsaved work was autosaved at ") and f": {n_good + 1} markers and 1 pin" in asked
        assert "M" + left_out(stray)[1:] + ".\n\n" in asked
        if scope == "markers":
            assert f"Restore the {n_good} markers and 1 pin onto them?" in asked
        else:
            assert asked.split("\n\n")[-1].startswith("Restore that session (meshes, poses, markers, pins, view")
        st = second.state
        assert [(m.source, m.target, m.name) for m in st.markers] == \
            [(*good[0], "a")] + [(s, t, "") for s, t in good[1:]]
        assert st.pins.vertices() == [7] and st.target.n_vertices == stray + 1
        said = second.statusBar().currentMessage()
        assert said.startswith(f"recovered the {scope}: {n_good} markers and 1 pin") and left_out(stray) in said
        assert second.errors == [] and st.dirty
        # the markers restored are the ones Solve takes: it solves, with no error
        n = len(second.errors)
        second.act["solve"].trigger()
        qtbot.waitUntil(lambda: st.status("correspondence") == "current" or len(second.errors) > n, timeout=60000)
        assert second.errors[n:] == []
        assert st.status("correspondence") == "current"
        np.testing.assert_array_equal(st.to_markers().pairs, good)
    finally:
        close(qapp, first, second)
