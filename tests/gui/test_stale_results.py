"""Which correspondence the window uses when the current one is not the newest: an undo that makes
an older correspondence current again, a correspondence file loaded while a solve runs.  The panel's
report, the colour field and the saved project all follow the current one."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

from dtviewer.app import colors
from dtviewer.app.correspondence_panel import REPORT_ROWS

pytestmark = pytest.mark.gui
Ctrl = QtCore.Qt.KeyboardModifier.ControlModifier


def report_texts(corr) -> dict:
    """The panel's Quality rows as they read for ``corr`` (from its report, not from the panel)."""
    out = {}
    for key, _, fmt in REPORT_ROWS:
        value = corr.report.get(key)
        out[key] = fmt.format(value) if value is not None else "-"
    if "coarse" in corr.report and corr.report.get("seconds") is not None:
        out["seconds"] = f"{corr.report['seconds']:.1f} s, decimated copy"
    return out


def shown_texts(panel) -> dict:
    return {key: panel.report_labels[key].text() for key, _, _ in REPORT_ROWS}


def field_colors(st, corr) -> np.ndarray:
    """The target's face colours of the colour field carried by ``corr``."""
    f = colors.smooth_field(st.source.vertices)
    return (colors.transfer_face_colors(colors.face_colors(f, st.source.faces), corr.pairs, st.target.n_faces)
            * 255).astype(np.uint8)


def click_solve(window, qtbot, solved):
    panel = window.corr_panel
    n = len(solved)
    qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not panel.running and len(solved) == n + 1, timeout=120000)
    QtWidgets.QApplication.processEvents()
    return solved[-1]


def test_an_undo_that_makes_the_older_correspondence_current_shows_colours_and_saves_it(window, qtbot, tmp_path,
                                                                                        dialogs):
    from dtviewer.core.correspondence import load_correspondence

    window.open_demo("creature")
    window.activateWindow()                         # Ctrl+Z goes to the active window
    QTest.qWaitForWindowActive(window)
    st, panel = window.state, window.corr_panel
    solved = []
    panel.solved.connect(solved.append)
    panel.schedule.setText("1, 10, 100")
    panel.schedule.editingFinished.emit()
    try:
        c1 = click_solve(window, qtbot, solved)
        assert st.correspondence is c1
        st.move_marker(st.markers[0].id, "target", 2000)       # a bad marker: another map
        c2 = click_solve(window, qtbot, solved)
        assert st.correspondence is c2 and len(c1.pairs) != len(c2.pairs)
        assert report_texts(c1) != report_texts(c2)
        qtbot.mouseClick(panel.mode_buttons["field"], QtCore.Qt.MouseButton.LeftButton)
        QtWidgets.QApplication.processEvents()
        np.testing.assert_array_equal(np.asarray(window.right.poly.cell_data["rgb"]), field_colors(st, c2))

        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl)       # the marker goes back: c1 is current
        QtWidgets.QApplication.processEvents()
        assert st.correspondence is c1 and st.status("correspondence") == "current"
        # the panel reports c1, the colour field is c1's
        assert shown_texts(panel) == report_texts(c1)
        assert panel.phase.text() == f"{len(c1.pairs)} triangle pairs"
        np.testing.assert_array_equal(np.asarray(window.right.poly.cell_data["rgb"]), field_colors(st, c1))

        # Save project writes c1, and the project reopens with it current
        proj = tmp_path / "u.dtvproj"
        window.save_project(proj)
        saved = load_correspondence(tmp_path / "u.corr.npz", st.source, st.target)
        np.testing.assert_array_equal(saved.pairs, c1.pairs)
        # redo: c2 is current again; saving again writes c2 (the file no longer holds it)
        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl | QtCore.Qt.KeyboardModifier.ShiftModifier)
        QtWidgets.QApplication.processEvents()
        assert st.correspondence is c2 and shown_texts(panel) == report_texts(c2)
        np.testing.assert_array_equal(np.asarray(window.right.poly.cell_data["rgb"]), field_colors(st, c2))
        window.save_project(proj)
        saved = load_correspondence(tmp_path / "u.corr.npz", st.source, st.target)
        np.testing.assert_array_equal(saved.pairs, c2.pairs)
        QTest.keyClick(window, QtCore.Qt.Key.Key_Z, Ctrl)
        QtWidgets.QApplication.processEvents()
        window.save_project(proj)
        n_warnings = len(dialogs.warnings)
        window.open_project(proj)
        QtWidgets.QApplication.processEvents()
        assert st.status("correspondence") == "current" and dialogs.warnings[n_warnings:] == []
        np.testing.assert_array_equal(st.correspondence.pairs, c1.pairs)
        assert shown_texts(panel) == report_texts(c1)
    finally:
        panel.solved.disconnect(solved.append)
        window.set_color_mode("plain")
        panel.schedule.setText("1, 10, 100, 1000, 5000, 5000, 5000")
        panel.schedule.editingFinished.emit()


def test_a_correspondence_loaded_while_a_solve_runs_stays_current_and_shown(window, qtbot, tmp_path, demo,
                                                                           dialogs):
    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    corr_file = tmp_path / "creature.corr.npz"
    demo[1].save(corr_file)                     # the default solve settings
    solved = []
    panel.solved.connect(solved.append)
    panel.schedule.setText("1, 10")
    panel.schedule.editingFinished.emit()
    try:
        qtbot.mouseClick(panel.solve_button, QtCore.Qt.MouseButton.LeftButton)
        assert panel.running
        window.load_correspondence(corr_file)   # its settings become the model's: the solve is out of date
        loaded = st.correspondence
        assert loaded is not None and np.array_equal(loaded.pairs, demo[1].pairs)
        qtbot.waitUntil(lambda: not panel.running and len(solved) == 1, timeout=120000)
        QtWidgets.QApplication.processEvents()
        assert report_texts(solved[0]) != report_texts(loaded)
        # the loaded one is current, shown and said to be; the solve's result is kept out of date
        assert st.correspondence is loaded and st.correspondence_path == corr_file
        assert shown_texts(panel) == report_texts(loaded)
        message = window.statusBar().currentMessage()
        assert message.startswith("the finished solve is out of date (the solve settings changed while it ran)")
        assert "correspondence solved" not in message
    finally:
        panel.solved.disconnect(solved.append)
        panel.schedule.setText("1, 10, 100, 1000, 5000, 5000, 5000")
        panel.schedule.editingFinished.emit()
