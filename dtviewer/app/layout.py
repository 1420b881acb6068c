"""The window's layout: its docks, and a size that fits the screen.

:data:`DOCKS` lists the docks (title, area, tab group: docks of one group share a tab bar, so the
window's minimum size stays that of one dock per side); :func:`scrolled` puts a panel in a scroll
area, so a short screen scrolls it instead of overlapping it.  :class:`FitsTheScreen`, mixed into
:class:`~dtviewer.app.main_window.MainWindow`, opens the window at most the available screen (and
never larger than asked) and tabs the docks on the first show.

The two 3-D views come first: each keeps at least :data:`VIEW_MIN` (the docks give way), and a
window too narrow for both side columns of docks at their widths beside views of
:data:`VIEW_ROOMY` (a small or HiDPI screen: 1366x768 at 150 % is 911x512 logical pixels) puts
all the side docks in one column of tabs on the right, as wide as the views leave; a dock shown
later that would make the window taller than the screen (the Rig dock under the timeline, at
200 %) becomes a tab instead (:meth:`FitsTheScreen.tab_when_too_tall`).
"""

from __future__ import annotations

from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt

DEFAULT_SIZE = (1400, 820)
DOCKS = (("Markers", "left", 0), ("Pins", "left", 0), ("Correspondence", "right", 1),
         ("Neutral pose", "right", 1), ("Timeline", "bottom", 2), ("Rig", "bottom", 3))
VIEW_MIN = (200, 140)           # each 3-D view's least size (logical pixels)
VIEW_ROOMY = 300                # the views' width under which the side docks go into one column
DOCK_WIDTHS = (300, 330)        # the left and the right dock column on a roomy window
DOCK_MIN = 240                  # the one column's width when the views leave that much
MARGINS = 8                     # the central area's margins and separators beside the views
#: the window manager's decorations around the window (width, height) before the first show, when
#: Qt does not know them yet: the window fits the screen's available area with them
FRAME = (2, 30)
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


class NoticeBar(QtWidgets.QLabel):
    """Above the views: the notes the user must act on (a file not loaded, a result out of date)
    where no dialog can show them (``--screenshot``, not interactive), wrapped, as the status bar
    cuts a long line at the window's width; each is printed whole on stderr too, as the errors
    are.  Hidden until there is one; :meth:`clear_notes` (another session) takes them away."""

    def __init__(self) -> None:
        super().__init__("")
        self.setObjectName("notice")
        self.setWordWrap(True)
        self.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.setStyleSheet("QLabel#notice { background: #fff3cd; color: #664d03; padding: 4px; }")
        self.setVisible(False)
        self.notes: list[str] = []

    def add(self, title: str, texts) -> None:
        import sys

        for text in texts:
            print(f"dtviewer: {title}: {text}", file=sys.stderr)
            self.notes.append(f"{title}: {text}")
        self.setText("\n".join(self.notes))
        self.setVisible(bool(self.notes))

    def clear_notes(self) -> None:
        self.notes = []
        self.clear()
        self.setVisible(False)


def central_area(notice: QtWidgets.QWidget, views: QtWidgets.QWidget) -> QtWidgets.QWidget:
    """The window's central widget: ``notice`` (hidden: no room taken) above ``views``."""
    central = QtWidgets.QWidget()
    column = QtWidgets.QVBoxLayout(central)
    column.setContentsMargins(0, 0, 0, 0)
    column.setSpacing(0)
    column.addWidget(notice)
    column.addWidget(views, 1)
    return central


class FitsTheScreen:
    """Window sizing (needs ``self.docks``, the docks by title, and ``_tabified``/``_asked_size``)."""

    _tabified = False           # see showEvent
    _asked_size = None

    def _fit_to_screen(self, width: int, height: int) -> None:
        """Resize to ``width x height`` but never beyond the available screen (the frame included)."""
        self.resize(*self._fitted(width, height))

    def _fitted(self, width: int, height: int) -> tuple[int, int]:
        """``width x height``, at most the available screen (the frame included)."""
        screen = self.screen() or QtGui.QGuiApplication.primaryScreen()
        # (Qt's offscreen platform, a screenshot without a display, has a small made-up screen)
        if screen is not None and QtGui.QGuiApplication.platformName() != "offscreen":
            avail = screen.availableGeometry()
            width = min(width, avail.width() - FRAME[0])
            height = min(height, avail.height() - FRAME[1])
        return width, height

    def fit_size(self, width: int, height: int) -> None:
        """The size asked for, at most the available screen (``--size``, tests)."""
        self._fit_to_screen(width, height)
        self._asked_size = self.size() if self._asked_size is not None else None

    def _tabify_docks(self, width: int) -> None:
        """Tabs beside the existing docks: stacking them would raise the window's minimum height.
        For a window ``width`` wide too narrow for two side columns beside roomy views, one column
        (the left docks' tabs first, with the right ones) as wide as the views leave."""
        self._tabified = True
        for view in (self.left, self.right):
            view.widget.setMinimumSize(*VIEW_MIN)
        spare = width - 2 * VIEW_ROOMY - self.splitter.handleWidth() - MARGINS
        one_column = spare < sum(DOCK_WIDTHS)
        groups: dict[object, list[str]] = {}
        for title, area, group in DOCKS:
            if one_column and area in ("left", "right"):
                group = "side"               # one tab bar: the left docks' tabs first
                if area == "left":
                    self.addDockWidget(AREAS["right"], self.docks[title])
            groups.setdefault(group, []).append(title)
        for titles in groups.values():
            for other in titles[1:]:
                self.tabifyDockWidget(self.docks[titles[0]], self.docks[other])
            self.docks[titles[0]].raise_()
        if one_column:
            least = width - 2 * VIEW_MIN[0] - self.splitter.handleWidth() - MARGINS
            column = max(min(DOCK_MIN, least), min(spare, DOCK_WIDTHS[1]))
            self.resizeDocks([self.docks["Markers"]], [column], Qt.Orientation.Horizontal)
        else:
            self.resizeDocks([self.docks["Markers"], self.docks["Correspondence"]], list(DOCK_WIDTHS),
                             Qt.Orientation.Horizontal)

    def tab_when_too_tall(self, dock: QtWidgets.QDockWidget, beside: QtWidgets.QDockWidget) -> bool:
        """``dock`` was just shown: when stacking it makes the window's least height more than the
        screen holds (the views keep :data:`VIEW_MIN`), it becomes a tab beside ``beside`` instead.
        True when tabbed."""
        if self.minimumSizeHint().height() <= self._fitted(self.width(), 1 << 20)[1]:
            return False
        height = self.height()
        self.tabifyDockWidget(beside, dock)
        dock.raise_()
        self._fit_to_screen(self.width(), height)     # back within the screen (showing it grew the window)
        self.resizeDocks([beside], [1], Qt.Orientation.Vertical)     # the tabs' least height: the rest to the views
        return True

    def event(self, event) -> bool:
        if event.type() == QtCore.QEvent.Type.Polish and self._asked_size is None:
            self._asked_size = self.size()      # before show() grows it to fit the untabbed docks
        return super().event(event)

    def showEvent(self, event) -> None:  # noqa: N802 - Qt API
        # Tabified on the first show, not in __init__: a second tab group made while the window is
        # hidden gets a stray copy of its tab bar from Qt, which shows once the window is resized.
        # show() has grown the window to fit the docks stacked: back to the size asked for.
        if not self._tabified:
            asked = self._asked_size if self._asked_size is not None else self.size()
            self._tabify_docks(self._fitted(asked.width(), asked.height())[0])
            if self._asked_size is not None:
                self._fit_to_screen(self._asked_size.width(), self._asked_size.height())
        super().showEvent(event)
