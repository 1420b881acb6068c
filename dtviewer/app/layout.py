"""The window's layout: its docks, and a size that fits the screen.

:data:`DOCKS` lists the docks (title, area, tab group: docks of one group share a tab bar, so the
window's minimum size stays that of one dock per side); :func:`scrolled` puts a panel in a scroll
area, so a short screen scrolls it instead of overlapping it.  :class:`FitsTheScreen`, mixed into
:class:`~dtviewer.app.main_window.MainWindow`, opens the window at most the available screen (and
never larger than asked) and tabs the docks on the first show.
"""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

DEFAULT_SIZE = (1400, 820)
DOCKS = (("Markers", "left", 0), ("Pins", "left", 0), ("Correspondence", "right", 1),
         ("Neutral pose", "right", 1), ("Timeline", "bottom", 2), ("Rig", "bottom", 3))
AREAS = {"left": Qt.DockWidgetArea.LeftDockWidgetArea, "right": Qt.DockWidgetArea.RightDockWidgetArea,
         "bottom": Qt.DockWidgetArea.BottomDockWidgetArea}


def scrolled(widget: QtWidgets.QWidget) -> QtWidgets.QScrollArea:
    """A dock's panel in a scroll area: a short screen scrolls it instead of overlapping it."""
    area = QtWidgets.QScrollArea()
    area.setWidget(widget)
    area.setWidgetResizable(True)
    area.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
    area.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
    return area


class FitsTheScreen:
    """Window sizing (needs ``self.docks``, the docks by title, and ``_tabified``/``_asked_size``)."""

    _tabified = False           # see showEvent
    _asked_size = None

    def _fit_to_screen(self, width: int, height: int) -> None:
        """Resize to ``width x height`` but never beyond the available screen (the frame included)."""
        screen = self.screen() or QtGui.QGuiApplication.primaryScreen()
        # (Qt's offscreen platform, a screenshot without a display, has a small made-up screen)
        if screen is not None and QtGui.QGuiApplication.platformName() != "offscreen":
            avail = screen.availableGeometry()
            frame_w, frame_h = 2, 30       # window-manager decorations before the first show
            width = min(width, avail.width() - frame_w)
            height = min(height, avail.height() - frame_h)
        self.resize(width, height)

    def fit_size(self, width: int, height: int) -> None:
        """The size asked for, at most the available screen (``--size``, tests)."""
        self._fit_to_screen(width, height)
        self._asked_size = self.size() if self._asked_size is not None else None

    def _tabify_docks(self) -> None:
        """Tabs beside the existing docks: stacking them would raise the window's minimum height."""
        self._tabified = True
        groups: dict[int, list[str]] = {}
        for title, _, group in DOCKS:
            groups.setdefault(group, []).append(title)
        for titles in groups.values():
            for other in titles[1:]:
                self.tabifyDockWidget(self.docks[titles[0]], self.docks[other])
            self.docks[titles[0]].raise_()
        self.resizeDocks([self.docks["Markers"], self.docks["Correspondence"]], [300, 330],
                         Qt.Orientation.Horizontal)

    def event(self, event) -> bool:
        if event.type() == QtCore.QEvent.Type.Polish and self._asked_size is None:
            self._asked_size = self.size()      # before show() grows it to fit the untabbed docks
        return super().event(event)

    def showEvent(self, event) -> None:  # noqa: N802 - Qt API
        # Tabified on the first show, not in __init__: a second tab group made while the window is
        # hidden gets a stray copy of its tab bar from Qt, which shows once the window is resized.
        # show() has grown the window to fit the docks stacked: back to the size asked for.
        if not self._tabified:
            self._tabify_docks()
            if self._asked_size is not None:
                self._fit_to_screen(self._asked_size.width(), self._asked_size.height())
        super().showEvent(event)
