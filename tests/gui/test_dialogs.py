"""File dialogs start in the project's folder and propose names made from the meshes; the export goes
next to the project; progress in words; no display gives one clear line instead of a Qt abort."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from PySide6 import QtWidgets

from dtviewer.core.meshio import load_mesh, write_obj
from dtviewer.core.progress import Progress
from meshes import grid

pytestmark = pytest.mark.gui


@pytest.fixture
def asked(monkeypatch):
    """Record the (dialog, start path) of every file dialog instead of showing it (all cancelled)."""
    calls: list[tuple[str, str]] = []
    D = QtWidgets.QFileDialog

    def record(kind):
        def dialog(parent, title, start="", *a, **k):
            calls.append((kind, str(start)))
            return "" if kind == "folder" else ([], "") if kind == "open_many" else ("", "")
        return staticmethod(dialog)

    monkeypatch.setattr(D, "getSaveFileName", record("save"))
    monkeypatch.setattr(D, "getOpenFileName", record("open"))
    monkeypatch.setattr(D, "getOpenFileNames", record("open_many"))
    monkeypatch.setattr(D, "getExistingDirectory", record("folder"))
    return calls


def _load_meshes(window, folder: Path):
    folder.mkdir(parents=True, exist_ok=True)
    V, F = grid(4, 3)
    write_obj(folder / "pony.obj", V, F)
    write_obj(folder / "camel.obj", V * 2.0, F)
    st = window.state
    st.clear()
    st.set_mesh("source", load_mesh(folder / "pony.obj"))
    st.set_mesh("target", load_mesh(folder / "camel.obj"))
    QtWidgets.QApplication.processEvents()


def test_dialogs_start_in_the_project_folder_and_propose_names_from_the_meshes(window, tmp_path, asked,
                                                                            monkeypatch):
    data, work = tmp_path / "data", tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setattr(window.recent, "list", lambda: [])
    _load_meshes(window, data)
    st = window.state
    # no project yet: an open dialog starts beside the meshes, a save in the working folder (the
    # meshes' folder is often shared and read-only), with a name made from the meshes
    window.open_dialog("markers")
    window.open_dialog("save_project")
    window.open_dialog("save_markers")
    window.open_dialog("save_correspondence")
    window.open_dialog("screenshot")
    assert asked == [("open", str(data.resolve())),
                     ("save", str(work / "pony-camel.dtvproj")),
                     ("save", str(work / "pony-camel-markers.json")),
                     ("save", str(work / "pony-camel-correspondence.npz")),
                     ("save", str(work / "pony-camel.png"))]
    assert window.export_dialog().folder.text() == str(work / "camel-transfer")
    # with a project: every dialog starts in its folder; Save as proposes the project's own name
    proj = tmp_path / "shots" / "walk.dtvproj"
    proj.parent.mkdir()
    st.project_path = proj
    try:
        asked.clear()
        window.open_dialog("markers")
        window.open_dialog("save_project")
        window.open_dialog("save_markers")
        assert asked == [("open", str(proj.parent.resolve())),
                         ("save", str(proj.parent.resolve() / "walk.dtvproj")),
                         ("save", str(proj.parent.resolve() / "pony-camel-markers.json"))]
        assert window.export_dialog().folder.text() == str(proj.parent.resolve() / "camel-transfer")
    finally:
        st.project_path = None
        st.clear()


def test_export_progress_is_said_in_words():
    from dtviewer.app.export_dialog import export_words

    assert export_words(Progress("export", 3, 10, "camel-03.obj")) == "writing camel-03.obj (3 of 10)"
    assert export_words(Progress("export", 1, 1, "manifest.json")) == "writing manifest.json"
    assert export_words(Progress("pose", 2, 8, "")) == "solving the rig's weights: frame 2 of 8"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11 display check (Linux)")
@pytest.mark.parametrize("display", [None, ":97"])
def test_no_display_says_so_in_one_line(tmp_path, display):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    if display:
        env["DISPLAY"] = display                  # no X server listens there
    proc = subprocess.run([sys.executable, "-m", "dtviewer", "gui", "--no-demo"], capture_output=True,
                          text=True, timeout=120, env={**env, "DTVIEWER_STATE_DIR": str(tmp_path)})
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].count("no display") == 1, proc.stderr
    assert "xvfb-run" in lines[0] and "--screenshot" in lines[0] and "xcb" not in lines[0]


def test_a_screenshot_needs_no_display(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    out = tmp_path / "shot.png"
    proc = subprocess.run([sys.executable, "-m", "dtviewer", "gui", "--screenshot", str(out), "--size",
                           "900x600"], capture_output=True, text=True, timeout=300,
                          env={**env, "DTVIEWER_STATE_DIR": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr
    from PySide6 import QtGui

    image = QtGui.QImage(str(out))
    assert (image.width(), image.height()) == (900, 600)
def test_correspondence_progress_is_said_in_words():
    from dtviewer.app.correspondence_panel import progress_words

    step = Progress("closest", 7, 12, "closest step 2 (4/10): w_C 10 (2/7): 86.2% valid", {"step": 2})
    assert progress_words(step, 7) == "fitting the source to the target: step 2 of 7"
    assert progress_words(Progress("align", 0, 1, "rigid")) == "aligning the target to the source with the markers"
    assert progress_words(Progress("markers", 1, 3, "factorizing")) == "preparing: setting up the fit"
    assert progress_words(Progress("map", 11, 12, "pairing triangles")) == "pairing the triangles"
    assert progress_words(Progress("map", 11, 12, "quality report: distances to the target")) == "measuring the fit"
    assert progress_words(Progress("map", 12, 12, "8821 triangle pairs")) == "done"




def test_the_f1_guide_has_no_hard_line_breaks_and_covers_the_timeline_and_export(window, qtbot):
    from dtviewer.app import actions

    text = actions.guide_text()
    paragraphs, keys = text.split("\n\nKeys:\n")
    topics = [p.split(":", 1)[0] for p in paragraphs.split("\n\n")]
    assert topics == ["Markers", "Cameras", "Correspondence", "Timeline", "Export", "Pins"]
    assert all("\n" not in p for p in paragraphs.split("\n\n"))         # the dialog wraps them
    assert "Space plays and pauses" in paragraphs and "Ctrl+E" in paragraphs
    assert all(f"{k}:  {w}" in keys for k, w in actions.key_rows())
    dialog = window.show_guide()
    qtbot.waitExposed(dialog)
    assert not dialog.isModal()
    shown = dialog.findChild(QtWidgets.QTextBrowser).toPlainText()
    for title, body in actions.GUIDE:
        assert body in shown.replace("\n", " ") or body.split(". ")[0] in shown
    screen = dialog.screen().availableGeometry()
    assert dialog.width() <= screen.width() and dialog.height() <= screen.height()
    dialog.close()
