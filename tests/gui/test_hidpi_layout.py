"""The 3-D views keep a usable size on small and HiDPI screens.  A 1366x768 screen at 150 % is
911x512 logical pixels, at 200 % 683x384: the side docks kept their widths (300 and 330) and the
views shrank to 132x319 and 64x191.  Now each view keeps at least VIEW_MIN, and a window too
narrow for both side columns puts the side docks in one column of tabs; a roomy window (1366x768
and 1920x1080 at 100 %) keeps its two columns."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui

ROOT = Path(__file__).resolve().parents[2]

PROBE = r"""
import json, sys
from PySide6 import QtWidgets
from dtviewer.app.main_window import MainWindow
app = QtWidgets.QApplication([])
win = MainWindow(state_dir=sys.argv[1])
win.ask_on_close = False
win.show()
app.processEvents()
win.open_demo(sys.argv[3])
for _ in range(5):
    app.processEvents()
avail = win.screen().availableGeometry()
bars = [b for b in win.findChildren(QtWidgets.QTabBar) if b.isVisible()]


def hover(bar, i):              # what a hover over tab i shows: its tooltip event's text
    from PySide6 import QtCore, QtGui
    pos = bar.tabRect(i).center()
    QtWidgets.QToolTip.hideText()
    app.sendEvent(bar, QtGui.QHelpEvent(QtCore.QEvent.Type.ToolTip, pos, bar.mapToGlobal(pos)))
    return QtWidgets.QToolTip.text()


out = {"fits": avail.contains(win.frameGeometry()), "avail": [avail.width(), avail.height()],
       "views": [[v.widget.width(), v.widget.height()] for v in (win.left, win.right)],
       "groups": sorted([hover(b, i) for i in range(b.count())] for b in bars),
       "tabs": sorted([b.tabText(i).replace("&", ""), b.tabRect(i).width() >= b.tabSizeHint(i).width(), hover(b, i)]
                      for b in bars for i in range(b.count())),
       "titles": [[v.title.text(), v.title.fontMetrics().horizontalAdvance(v.title.text())
                   <= v.title.contentsRect().width(), v.title.toolTip()] for v in (win.left, win.right)],
       "panels": [a.text().replace("&", "") for a in win.panels_menu.actions() if not a.isSeparator()],
       "areas": {t: int(win.dockWidgetArea(d).value) for t, d in win.docks.items() if d.isVisible()}}
win.grab().save(sys.argv[2])
win.shutdown()
print("RESULT " + json.dumps(out))
"""

def probe(tmp_path, screen, scale, demo):
    """The window on an Xvfb screen ``screen`` at ``QT_SCALE_FACTOR=scale`` with ``demo`` open."""
    shot = tmp_path / f"window-{screen}-{scale}-{demo}.png"
    proc = subprocess.run(["xvfb-run", "-a", "-s", f"-screen 0 {screen}x24", sys.executable, "-c", PROBE,
                           str(tmp_path), str(shot), demo], capture_output=True, text=True, timeout=240,
                          env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path), "QT_SCALE_FACTOR": scale}, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.split("RESULT ", 1)[1])


SIDE_BY_SIDE = [["Correspondence", "Neutral pose"], ["Markers", "Pins"]]      # by their tabs' tooltips
ONE_COLUMN = [["Markers", "Pins", "Correspondence", "Neutral pose"]]


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
@pytest.mark.parametrize("screen, scale, groups", [("1366x768", "1", SIDE_BY_SIDE), ("1366x768", "1.5", ONE_COLUMN),
                                                   ("1366x768", "2", ONE_COLUMN), ("1920x1080", "1", SIDE_BY_SIDE)])
def test_the_views_keep_a_usable_size_at_every_scale(tmp_path, screen, scale, groups):
    from dtviewer.app.layout import VIEW_MIN, VIEW_ROOMY

    out = probe(tmp_path, screen, scale, "creature")
    w, h = (int(x) for x in screen.split("x"))
    assert out["avail"] == [round(w / float(scale)), round(h / float(scale))], out      # logical pixels
    assert out["fits"], out
    assert out["groups"] == groups, out
    for width, height in out["views"]:
        assert width >= VIEW_MIN[0] and height >= VIEW_MIN[1], out
    if groups == ONE_COLUMN:
        assert set(out["areas"].values()) == {2, 8}, out         # right and bottom: no left column
        if scale == "1.5":                  # the one column leaves the views roomy
            assert min(v[0] for v in out["views"]) >= VIEW_ROOMY, out
    else:                                   # as before: a 1366x768 screen's views are 359 wide
        assert min(v[0] for v in out["views"]) >= 359, out


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
@pytest.mark.parametrize("scale, bottom", [("1", None), ("1.5", None), ("2", ["Timeline", "Rig"])])
def test_rig_mode_keeps_the_views_and_the_window_within_the_screen(tmp_path, scale, bottom):
    """The face demo opens in rig mode: its Rig dock goes under the timeline, or, when the window
    could not hold both above the views' least height (200 % scaling), becomes a tab beside it."""
    from dtviewer.app.layout import VIEW_MIN

    out = probe(tmp_path, "1366x768", scale, "face")
    assert out["fits"], out
    for width, height in out["views"]:
        assert width >= VIEW_MIN[0] and height >= VIEW_MIN[1], out
    assert (["Timeline", "Rig"] in out["groups"]) == (bottom is not None), out


@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run")
@pytest.mark.parametrize("scale", ["1", "1.5", "2"])
def test_the_tabs_and_the_view_titles_are_read_whole_at_every_scale(tmp_path, scale):
    """1366x768 at 150 % and 200 %: the one column's tabs were cut to "Ma...", "P...", "Correspond..."
    and the view titles lost their ends ("... 4544 triangl").  Now the tabs show shorter titles, each
    whole (the column a little wider at 200 %), with the full title in the tooltip and in View >
    Panels; a view title leaves out the vertex count, then the triangle count, before it would be
    cut, with the full title in its tooltip.  At 100 % all is as before."""
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    out = probe(tmp_path, "1366x768", scale, "creature")
    assert all(whole for _, whole, _ in out["tabs"]), out["tabs"]
    shown = {tip: text for text, _, tip in out["tabs"]}
    full = {"Markers", "Pins", "Correspondence", "Neutral pose"}
    assert set(shown) == full, out["tabs"]
    if scale == "1":
        assert all(shown[t] == t for t in full)
    else:
        assert shown == {"Markers": "Markers", "Pins": "Pins", "Correspondence": "Corresp.", "Neutral pose": "Neutral"}
    assert out["panels"] == ["Markers", "Pins", "Correspondence", "Neutral pose", "Timeline", "Rig",
                             "Arrange panels for the window"]
    for (text, fits, tip), side, mesh in zip(out["titles"], ("Source", "Target"), (scene.source, scene.target)):
        name = f"{side}: {mesh.name}"
        titles = [f"{name}  ({mesh.n_vertices} vertices, {mesh.n_faces} triangles)", f"{name}  ({mesh.n_faces} triangles)",
                  name]
        assert fits and text in titles, out["titles"]
        assert tip == ("" if text == titles[0] else titles[0])
        if scale == "1":
            assert text == titles[0]


def test_the_docks_give_way_when_the_window_is_made_narrow(window, qapp):
    from dtviewer.app.layout import VIEW_MIN

    size = window.size()
    try:
        window.resize(700, 420)
        for _ in range(5):
            qapp.processEvents()
        assert window.width() <= 700 or window.width() == window.minimumSizeHint().width()
        for view in (window.left, window.right):
            assert view.widget.width() >= VIEW_MIN[0] and view.widget.height() >= VIEW_MIN[1], view.widget.size()
    finally:
        window.resize(size)
        QtWidgets.QApplication.processEvents()


def test_the_size_check_and_the_window_count_one_frame_allowance(window, monkeypatch):
    """``--size`` is refused above what the window fits itself to: both take the window manager's
    frame from layout.FRAME (the command had its own copy of it)."""
    from dtviewer.app import layout
    from dtviewer.commands import gui
    from dtviewer.commands._common import InputError

    monkeypatch.setattr(layout, "FRAME", (10, 50))
    avail = window.screen().availableGeometry()
    most = window._fitted(1 << 20, 1 << 20)
    assert most == (avail.width() - 10, avail.height() - 50)
    gui.check_screen_size("most", most, (avail.width(), avail.height()))
    for size in ((most[0] + 1, most[1]), (most[0], most[1] + 1)):
        with pytest.raises(InputError):
            gui.check_screen_size("more", size, (avail.width(), avail.height()))


def test_a_title_too_long_for_every_text_elides_the_name_in_the_middle(qapp):
    """The last resort of a view's title: its prefix kept, the mesh name elided in the middle (names
    such as horse-reference-01 differ at their ends), the whole title in the tooltip."""
    from dtviewer.app.layout import FittedLabel
    from hosts import hosted

    name = "Source: horse-reference-with-a-very-long-name-01"
    full = f"{name}  (8431 vertices, 16843 triangles)"
    label = FittedLabel()
    with hosted(qapp, [], (160, 60)) as host:
        host.layout().addWidget(label)
        qapp.processEvents()
        label.set_texts(full, f"{name}  (16843 triangles)", name, keep="Source: ")
        room = label.contentsRect().width()
        text = label.text()
        assert text.startswith("Source: horse") and text.endswith("-01") and "\u2026" in text, text
        assert label.fontMetrics().horizontalAdvance(text) <= room and label.toolTip() == full
        host.resize(900, 60)                    # room for all of it: the full title, no tooltip
        for _ in range(3):
            qapp.processEvents()
        assert label.text() == full and label.toolTip() == ""
