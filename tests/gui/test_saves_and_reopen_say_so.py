"""What the window says when a save or a reopen goes wrong: a screenshot that cannot be written is
the one-line user error (never the internal-error dialog), a project whose mesh file changed says
in a dialog that its correspondence is out of date and was not loaded, and the timeline's cache
bar counts the poses while the correspondence is out of date."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def test_a_screenshot_that_cannot_be_written_is_a_one_line_user_error(window, dialogs, monkeypatch):
    from dtviewer.app import files

    window.open_demo("creature")
    monkeypatch.setattr(files, "ask", lambda *a, **k: "/proc/x.png")
    n = len(window.errors)
    window.act["screenshot"].trigger()            # File > Save screenshot..., the dialog answering /proc/x.png
    QtWidgets.QApplication.processEvents()
    assert [text for _, text in window.errors[n:]] == \
        ["/proc/x.png: the screenshot cannot be written there; choose a folder you can write to."]
    assert all(title != "Internal error" for title, _ in window.errors[n:])
    # a folder that cannot be made: the same kind of message
    monkeypatch.setattr(files, "ask", lambda *a, **k: "/proc/no/such/x.png")
    window.act["screenshot"].trigger()
    QtWidgets.QApplication.processEvents()
    assert window.errors[-1][1].startswith("/proc/no/such/x.png: cannot create its folder (")
    assert window.errors[-1][1].endswith("); choose a folder you can write to.")


def test_a_project_whose_mesh_changed_says_in_a_dialog_that_its_correspondence_was_not_loaded(
        window, qtbot, dialogs, demo, tmp_path):
    from dtviewer.core.meshio import load_mesh, write_obj

    scene = demo[0]
    st = demo_from_files(window, demo, tmp_path)
    assert st.status("correspondence") == "current"
    window.save_project(tmp_path / "p.dtvproj")
    moved = load_mesh(tmp_path / "tgt.obj").vertices.copy()
    moved[0, 0] += 0.05                            # the target file is edited after the save
    write_obj(tmp_path / "tgt.obj", moved, scene.target.faces)
    n = len(dialogs.warnings)
    window.open_project(tmp_path / "p.dtvproj")
    QtWidgets.QApplication.processEvents()
    assert st.status("correspondence") == "none" and len(st.markers) == len(scene.markers)
    assert dialogs.warnings[n:] == [("Out of date", f"the saved correspondence p.corr.npz is out of date and was "
                                     f"not loaded: the target mesh {tmp_path / 'tgt.obj'} changed since it was "
                                     "made; press Solve (Ctrl+R) to compute it again")]


def test_the_cache_bar_counts_the_poses_while_the_correspondence_is_out_of_date(window, qtbot, dialogs, demo):
    window.open_demo("creature")
    st, bar = window.state, window.timeline.cache_bar
    st.set_correspondence(demo[1])
    n = len(st.poses)
    qtbot.waitUntil(lambda: bar.value() == n, timeout=60000)
    assert bar.text() == f"cached {n}/{n}"
    timeline = window.timeline
    qtbot.mouseClick(timeline.play_button, QtCore.Qt.MouseButton.LeftButton)      # playing
    try:
        qtbot.waitUntil(lambda: st.view.pose_index >= 2, timeout=20000)
        st.delete_markers([st.markers[-1].id])     # out of date while playing: nothing is transferred
        qtbot.wait(300)
        assert st.status("correspondence") == "stale" and bar.text() == f"cached 0/{n}"
    finally:
        timeline.pause()
