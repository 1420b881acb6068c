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
200 %) becomes a tab instead (:meth:`FitsTheScreen.tab_when_too_tall`).  The side docks' layout
is chosen again when a resize of the window rests (:data:`RELAYOUT_MS`), unless the user arranged
them by hand (:meth:`FitsTheScreen.arrange_docks` brings it back); in one column their tabs show
shorter titles (:data:`SHORT_TITLES`) rather than cut ones, the full ones in the tooltips
(:class:`TabTips`), and :class:`FittedLabel` is a title that shortens to fit (the views');
:class:`NoticeBar` shows above the views what a dialog would say when there is none.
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
RELAYOUT_MS = 300               # the window's size rests this long before its layout is chosen again
MARGINS = 8                     # the central area's margins and separators beside the views
#: the window manager's decorations around the window (width, height) before the first show, when
#: Qt does not know them yet: the window fits the screen's available area with them
FRAME = (2, 30)
#: the side docks' tab titles in one column, shorter and shorter, taken as far as the column needs
#: to show each whole (the full title is the tab's tooltip and the View > Panels entry)
SHORT_TITLES = {"Correspondence": ("Corresp.", "Corr."), "Neutral pose": ("Neutral",)}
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


class _RefitLabel(QtWidgets.QLabel):
    """A label that fits its text again (``_fit``) when its width or font changes.  Its text starts
    at its contents' left edge (indent 0): a style sheet's padding gives a QLabel a frame width, and
    with one Qt indents the text by half an "x" (3-4 pixels) that the contents' width did not leave
    out, so a text that measured as fitting painted that much past the edge and lost its end (the
    view titles' closing parenthesis)."""

    def __init__(self, text: str = "", parent=None) -> None:
        super().__init__(text, parent)
        self.setIndent(0)

    def _fit(self) -> None:
        raise NotImplementedError

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        self._fit()

    def changeEvent(self, event) -> None:  # noqa: N802 - Qt API (a style sheet's font arrives late)
        super().changeEvent(event)
        if event.type() in (QtCore.QEvent.Type.FontChange, QtCore.QEvent.Type.StyleChange):
            self._fit()


class FittedLabel(_RefitLabel):
    """A one-line label that never widens its parent and shows the longest of its texts that fits
    (:meth:`set_texts`: the full one first, then shorter ones, each leaving out a less important
    part), the last with its end part elided in the middle when even it does not fit; the full text
    is the tooltip whenever a shorter one is shown."""

    def __init__(self, text: str = "", parent=None) -> None:
        super().__init__(text, parent)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Fixed)
        self.setMinimumWidth(10)
        self._texts: tuple[str, ...] = (text,)
        self._keep = ""

    def set_texts(self, *texts: str, keep: str = "") -> None:
        """Show the first of ``texts`` that fits; the last one's part after its prefix ``keep``
        is what gets elided."""
        self._texts, self._keep = tuple(texts) or ("",), keep
        self._fit()

    @property
    def full_text(self) -> str:
        return self._texts[0]

    def _fit(self) -> None:
        metrics, room = self.fontMetrics(), self.contentsRect().width()
        shown = next((t for t in self._texts if metrics.horizontalAdvance(t) <= room), None)
        if shown is None:
            last, keep = self._texts[-1], self._keep if self._texts[-1].startswith(self._keep) else ""
            rest = room - metrics.horizontalAdvance(keep)
            shown = keep + metrics.elidedText(last[len(keep):], Qt.TextElideMode.ElideMiddle, max(rest, 0))
        if shown != self.text():
            super().setText(shown)
        self.setToolTip("" if shown == self._texts[0] else self._texts[0])

    def setText(self, text: str) -> None:  # noqa: N802 - Qt API
        self.set_texts(text)


class ClauseLabel(_RefitLabel):
    """A one-line status label that never widens its parent (the timeline's line): a text too long for
    its width is cut after the last of its clauses ("; "-separated) that fits, with an ellipsis, or
    elided at its end when not even the first one fits -- never clipped mid-letter at the edge, as it
    was at 150-200 % scaling.  Whenever it is cut the tooltip holds the full text (then the extra
    ``tip``); :meth:`text` is always the full text, :attr:`shown` what is painted."""

    def __init__(self, text: str = "", parent=None) -> None:
        super().__init__(text, parent)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Preferred)
        self.setMinimumWidth(10)
        self._full, self._tip = text, ""

    def set_line(self, text: str, tip: str = "") -> None:
        self._full, self._tip = text, tip
        self._fit()

    def setText(self, text: str) -> None:  # noqa: N802 - Qt API
        self.set_line(text)

    def text(self) -> str:  # noqa: D401 - Qt API
        return self._full

    @property
    def shown(self) -> str:
        """The text painted (the full text, or the part of it that fits)."""
        return super().text()

    def _fit(self) -> None:
        full, metrics, room = self._full, self.fontMetrics(), self.contentsRect().width()
        shown = full
        if metrics.horizontalAdvance(full) > room:
            parts = full.split("; ")
            heads = ["; ".join(parts[:k]) + "; …" for k in range(len(parts) - 1, 0, -1)]
            shown = next((h for h in heads if metrics.horizontalAdvance(h) <= room), None) or \
                metrics.elidedText(full, Qt.TextElideMode.ElideRight, max(room, 0))
        if shown != super().text():
            super().setText(shown)
        cut = shown != full
        self.setToolTip((f"{full}\n{self._tip}" if self._tip else full) if cut else self._tip)


class TabTips(QtCore.QObject):
    """The dock tabs' tooltips: a tab showing a short title (:data:`SHORT_TITLES`) gets the dock's
    full title (Qt gives each tab its text as its tooltip)."""

    def __init__(self, full: dict[str, str], parent=None) -> None:
        super().__init__(parent)
        self.full = full                  # a dock's title now -> its full title

    def eventFilter(self, bar, event) -> bool:  # noqa: N802 - Qt API
        if event.type() == QtCore.QEvent.Type.ToolTip and isinstance(bar, QtWidgets.QTabBar):
            i = bar.tabAt(event.pos())
            text = bar.tabText(i).replace("&", "") if i >= 0 else ""
            if text in self.full:
                QtWidgets.QToolTip.showText(event.globalPos(), self.full[text], bar)
                return True
        return False


def tab_widths(titles) -> list[int]:
    """The width of a dock tab showing each of ``titles`` whole (the style's tab size hints)."""
    bar = QtWidgets.QTabBar()
    try:
        return [bar.tabSizeHint(bar.addTab(t)).width() for t in titles]
    finally:
        bar.deleteLater()


def side_titles(titles, width: int, most: int) -> tuple[list[str], int]:
    """The side docks' tab titles in one tab bar ``width`` wide, and the width it needs: the full
    ``titles`` when they fit, else the first level of :data:`SHORT_TITLES` that fits in ``width``,
    or else in ``most`` (the column then widened to it), else the shortest."""
    levels = 1 + max(len(v) for v in SHORT_TITLES.values())
    options = [[t if k == 0 or t not in SHORT_TITLES else SHORT_TITLES[t][min(k, len(SHORT_TITLES[t])) - 1]
                for t in titles] for k in range(levels)]
    needs = [sum(tab_widths(o)) + 4 for o in options]
    for limit in (width, most):
        for option, need in zip(options, needs):
            if need <= limit:
                return option, need
    return options[-1], needs[-1]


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
    _one_column = None          # the layout made last: the side docks in one column of tabs, or two
    _arranged = None            # the side docks' arrangement it left; None once the user made their own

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

    def _spare(self, width: int) -> int:
        return width - 2 * VIEW_ROOMY - self.splitter.handleWidth() - MARGINS

    def _tabify_docks(self, width: int, side_only: bool = False) -> None:
        """Tabs beside the existing docks: stacking them would raise the window's minimum height.
        For a window ``width`` wide too narrow for two side columns beside roomy views, one column
        (the left docks' tabs first, with the right ones) as wide as the views leave; else the left
        and the right column.  ``side_only``: the side docks only (a new layout for a new width)."""
        self._tabified = True
        for view in (self.left, self.right):
            view.widget.setMinimumSize(*VIEW_MIN)
        spare = self._spare(width)
        one_column = spare < sum(DOCK_WIDTHS)
        groups: dict[object, list[str]] = {}
        for title, area, group in DOCKS:
            if side_only and area not in ("left", "right"):
                continue
            dock = self.docks[title]
            if area in ("left", "right"):
                if one_column:
                    group = "side"           # one tab bar: the left docks' tabs first
                where = AREAS["right" if one_column else area]
                if dock.isFloating():
                    dock.setFloating(False)
                if self.dockWidgetArea(dock) != where:
                    self.addDockWidget(where, dock)
            groups.setdefault(group, []).append(title)
        for titles in groups.values():
            for other in titles[1:]:
                self.tabifyDockWidget(self.docks[titles[0]], self.docks[other])
            self.docks[titles[0]].raise_()
        if one_column:
            least = width - 2 * VIEW_MIN[0] - self.splitter.handleWidth() - MARGINS
            column = max(min(DOCK_MIN, least), min(spare, DOCK_WIDTHS[1]))
            # tab titles shown whole: shorter ones, the column a little wider (within the views' least)
            side = [t for t, area, _ in DOCKS if area in ("left", "right")]
            shown, need = side_titles(side, column, least)
            self._title_docks(dict(zip(side, shown)))
            column = max(column, min(need, least))
            self.resizeDocks([self.docks["Markers"]], [column], Qt.Orientation.Horizontal)
        else:
            self._title_docks({})
            self.resizeDocks([self.docks["Markers"], self.docks["Correspondence"]], list(DOCK_WIDTHS),
                             Qt.Orientation.Horizontal)
        self._one_column = one_column
        self._arranged = self._side_arrangement()

    def _side_arrangement(self) -> tuple:
        """Where the side docks are: each one's area, whether it floats, the docks tabbed with it."""
        return tuple((t, self.dockWidgetArea(self.docks[t]), self.docks[t].isFloating(),
                      tuple(sorted(d.objectName() for d in self.tabifiedDockWidgets(self.docks[t]))))
                     for t, area, _ in DOCKS if area in ("left", "right"))

    def arrange_docks(self) -> None:
        """View > Panels > Arrange panels for the window: the layout the window's width calls for,
        which follows the width from now on (again after the user's own arrangement)."""
        self._retabify(self.width())

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        if self._tabified and event.size().width() != event.oldSize().width():
            timer = getattr(self, "_relayout_timer", None)
            if timer is None:
                timer = self._relayout_timer = QtCore.QTimer(self)
                timer.setSingleShot(True)
                timer.timeout.connect(self._relayout)
            timer.start(RELAYOUT_MS)          # once the size rests: not at every step of a drag

    def _relayout(self) -> None:
        """The window's width rested: the side docks in one column or two, as it calls for (and as
        the window opens at that width), unless the user arranged them: moved, floated or tabbed a
        dock by hand, which is kept as it is (View > Panels > Arrange panels for the window brings
        the automatic layout back)."""
        if self._arranged is None or self._side_arrangement() != self._arranged:
            self._arranged = None
            return
        if (self._spare(self.width()) < sum(DOCK_WIDTHS)) != self._one_column:
            self._retabify(self.width())

    def _retabify(self, width: int) -> None:
        """:meth:`_tabify_docks` for the side docks of a shown window, without the docks' animation."""
        options = self.dockOptions()
        self.setDockOptions(options & ~QtWidgets.QMainWindow.DockOption.AnimatedDocks)
        try:
            # taken out and put back as the window first has them (Qt does not move a dock already
            # in a tab group into another one), then tabbed as on the first show
            side = [(self.docks[t], area) for t, area, _ in DOCKS if area in ("left", "right")]
            shown = {dock: not dock.isHidden() for dock, _ in side}
            for dock, _ in side:
                self.removeDockWidget(dock)
            for dock, area in side:
                dock.setFloating(False)
                self.addDockWidget(AREAS[area], dock)
                dock.setVisible(shown[dock])
            self._tabify_docks(width, side_only=True)
        finally:
            self.setDockOptions(options)

    def _title_docks(self, shown: dict[str, str]) -> None:
        """Give the docks the titles ``shown`` (by full title; the others their full title): their
        tabs show them, the tooltips and View > Panels keep the full titles."""
        tips = getattr(self, "_tab_tips", None)
        if tips is None:
            tips = self._tab_tips = TabTips({}, self)
        tips.full = {}
        for title, dock in self.docks.items():
            text = shown.get(title, title)
            if dock.windowTitle() != text:
                dock.setWindowTitle(text)
                dock.toggleViewAction().setText(title)      # the menu's entry: the full title
            tips.full[text] = title
        QtCore.QTimer.singleShot(0, self._watch_tab_bars)   # Qt makes the tab bars at its next layout
        self._watch_tab_bars()

    def _watch_tab_bars(self) -> None:
        full = self._tab_tips.full
        for bar in self.findChildren(QtWidgets.QTabBar):
            bar.installEventFilter(self._tab_tips)      # (Qt sets a tab's tooltip to its text again)
            for i in range(bar.count()):
                bar.setTabToolTip(i, full.get(bar.tabText(i).replace("&", ""), bar.tabText(i)))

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
        elif event.type() == QtCore.QEvent.Type.ChildPolished and isinstance(event.child(), QtWidgets.QTabBar) \
                and getattr(self, "_tab_tips", None) is not None:
            event.child().installEventFilter(self._tab_tips)     # a tab bar Qt made for docks tabbed later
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
