"""The side docks' layout (two columns, or one column of tabs on a window too narrow for two) follows
the window's width: chosen again once a resize rests (RELAYOUT_MS), as the window would open at
that width.  Before, it was chosen when the window first opened only: widened later, the window kept
its one column; narrowed, its two columns squeezed the views.  A dock the user moved, floated or
tabbed by hand makes the arrangement theirs, which a resize keeps; View > Panels > Arrange panels
for the window brings the automatic layout back."""

from __future__ import annotations

import pytest
from PySide6 import QtCore, QtWidgets
from PySide6.QtTest import QTest

pytestmark = pytest.mark.gui

LEFT_AREA, RIGHT_AREA = QtCore.Qt.DockWidgetArea.LeftDockWidgetArea, QtCore.Qt.DockWidgetArea.RightDockWidgetArea
SIDE = ("Markers", "Pins", "Correspondence", "Neutral pose")


def groups(win):
    """The visible dock tab bars, each as its docks' full titles (a tab shows its dock's title)."""
    full = {d.windowTitle(): t for t, d in win.docks.items()}
    bars = [b for b in win.findChildren(QtWidgets.QTabBar) if b.isVisible()]
    return sorted([full.get(b.tabText(i).replace("&", ""), "?") for i in range(b.count())] for b in bars)


def areas(win):
    return {t: win.dockWidgetArea(win.docks[t]) for t in SIDE}


def resized(qtbot, win, width, expect, height=700):
    """Resize ``win``; once its layout was chosen for the new size (the timer has fired), wait
    until its tab bars are ``expect`` (Qt lays the docks out at its next pass)."""
    win.resize(width, height)
    QtWidgets.QApplication.processEvents()
    timer = getattr(win, "_relayout_timer", None)       # the layout is chosen once it fires
    if timer is not None:
        qtbot.waitUntil(lambda: not timer.isActive(), timeout=10000)

    def laid_out():
        assert groups(win) == expect

    qtbot.waitUntil(laid_out, timeout=5000)


@pytest.fixture
def win(qapp, tmp_path):
    from dtviewer.app.main_window import MainWindow

    w = MainWindow(state_dir=tmp_path)
    w.ask_on_close = False
    w.resize(1400, 800)
    w.show()
    qapp.processEvents()
    yield w
    w.shutdown()
    w.close()
    w.deleteLater()
    qapp.processEvents()


def test_the_layout_follows_the_width_unless_the_user_arranged_the_docks(win, qtbot):
    from dtviewer.app.layout import VIEW_MIN

    two = [["Correspondence", "Neutral pose"], ["Markers", "Pins"]]
    one = [list(SIDE)]
    assert groups(win) == two and areas(win)["Markers"] == LEFT_AREA
    # narrowed (under two columns beside views 300 wide): one column of tabs, short titles
    resized(qtbot, win, 1000, one)
    assert set(areas(win).values()) == {RIGHT_AREA}
    assert win.docks["Correspondence"].windowTitle() == "Corresp."
    for view in (win.left, win.right):
        assert view.widget.width() >= VIEW_MIN[0]
    # widened again: the two columns come back, the full titles too
    resized(qtbot, win, 1400, two)
    assert areas(win)["Markers"] == LEFT_AREA and areas(win)["Correspondence"] == RIGHT_AREA
    assert [win.docks[t].windowTitle() for t in SIDE] == list(SIDE)
    assert win.docks["Markers"].width() >= 280 and win.docks["Correspondence"].width() >= 310

    # the user floats the Pins dock (a real double-click on its title bar): their arrangement
    pins = win.docks["Pins"]
    pins.raise_()
    QtWidgets.QApplication.processEvents()
    QTest.mouseDClick(pins, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(30, 8))
    qtbot.waitUntil(pins.isFloating, timeout=5000)
    kept = [["Correspondence", "Neutral pose"], ["Markers"]]     # Pins floats (its tab waits beside Markers)
    resized(qtbot, win, 1000, kept)
    assert pins.isFloating() and areas(win)["Markers"] == LEFT_AREA      # kept as the user made it
    resized(qtbot, win, 1050, kept)
    assert pins.isFloating() and areas(win)["Markers"] == LEFT_AREA
    # View > Panels > Arrange panels for the window: the automatic layout for this width, followed again
    arrange = next(a for a in win.panels_menu.actions() if a.text() == "&Arrange panels for the window")
    arrange.trigger()
    qtbot.waitUntil(lambda: groups(win) == one, timeout=5000)
    assert not pins.isFloating()
    resized(qtbot, win, 1400, two)
    assert areas(win)["Markers"] == LEFT_AREA
