"""Weight curves of a blendshape rig over the frames, and the rig fit error beside them.

:class:`WeightCurves` is a plain widget (made to sit in a dock): on the left a
table of the blendshapes (colour, name, weight at the current frame) with a
filter box; on the right two plots sharing the frame axis, drawn with
pyqtgraph:

- every blendshape's weight over the frames (frames not solved yet are gaps),
  the bounds ``[0, 1]`` as dashed lines when the solve is bounded;
- the rig fit error per frame (mean and max distance of the rig's result
  from the free transfer, % of the target's bounding-box diagonal:
  :func:`dtviewer.core.subspace.rig_fit_error`).

A vertical cursor marks the current frame on both plots (:meth:`set_frame`,
a slot).  Clicking a curve or a name highlights that blendshape (the others
fade) and emits :attr:`highlighted`; clicking the plot background, or
dragging the cursor, asks for that frame (:attr:`frame_requested`).  Values
can arrive all at once (:meth:`set_weights`, :meth:`set_fit_error`) or frame
by frame as a background pass solves them (:meth:`set_frame_values`); the
curves are then redrawn at most every :attr:`REDRAW_MS` milliseconds.  While
the cursor moves fast (playback, scrubbing), the table's numbers and the
label follow at most every :attr:`VALUES_MS` milliseconds (the cursor itself
moves at once): repainting the table costs about as much as the plots.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

os.environ.setdefault("PYQTGRAPH_QT_LIB", "PySide6")
import pyqtgraph as pg  # noqa: E402

# pyqtgraph's exit clean-up deletes every graphics item it can find at interpreter exit, after Qt has
# destroyed the windows that held them: with PySide6 that can crash the exit
pg.setConfigOption("exitCleanup", False)

__all__ = ["WeightCurves", "curve_color"]

#: the frame axis counts frames from 1, as the timeline, the CLI and the export names do
FIRST = 1


def curve_color(k: int, K: int) -> QtGui.QColor:
    """The colour of blendshape ``k`` of ``K``: hues spread evenly, alternating lightness so that
    neighbours differ even when K is large."""
    hue = (k * 0.6180339887498949) % 1.0 if K > 12 else k / max(K, 1)
    light = 0.42 if k % 2 == 0 else 0.55
    return QtGui.QColor.fromHslF(hue, 0.75, light)




def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop)]`` of the runs of True in ``ok`` that hold at least two samples."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], ok, [False]]).astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from point ``p (2,)`` to the segments ``a (s, 2)`` - ``b (s, 2)``."""
    d = b - a
    L = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(L > 0, L, 1.0), 0.0, 1.0)
    q = a + t[:, None] * d
    return np.linalg.norm(p - q, axis=1)


class _CurveSet(pg.GraphicsObject):
    """Every blendshape's curve over the frames, as one item.

    One item instead of one per curve: a cursor move repaints a strip a few pixels wide, and with 76
    curve items Qt would set up and pyqtgraph stroke 76 full paths for it.  Here a repaint draws, in
    one call, the few segments of each curve that cross the exposed strip, the highlighted curve
    last; gaps are left where values are not finite (frames not solved yet).  A click picks the
    curve nearest to the mouse (within :attr:`PICK_PX` pixels) and calls ``on_pick(k)``; a click
    away from every curve is left to the view box (which seeks)."""

    PICK_PX = 6.0

    def __init__(self, on_pick) -> None:
        super().__init__()
        self.setFlag(self.GraphicsItemFlag.ItemUsesExtendedStyleOption, True)
        self._on_pick = on_pick
        self.x = np.zeros(0)
        self.Y = np.zeros((0, 0))          # (K, frames)
        self.pens: list[QtGui.QPen] = []
        self.visible = np.zeros(0, bool)
        self.highlight = -1
        self._rect = QtCore.QRectF()

    def set_data(self, Y: np.ndarray) -> None:
        self.prepareGeometryChange()
        self.Y = np.array(Y, np.float64)
        self.x = np.arange(self.Y.shape[1], dtype=np.float64) + FIRST
        finite = self.Y[np.isfinite(self.Y)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        self._rect = QtCore.QRectF(float(FIRST), lo, max(len(self.x) - 1, 0), hi - lo)
        if len(self.visible) != len(self.Y):
            self.visible = np.ones(len(self.Y), bool)
        self.update()

    def order(self) -> list[int]:
        """The curves in drawing order (hidden ones left out; the highlighted one last)."""
        ks = [k for k in range(len(self.Y)) if self.visible[k] and k != self.highlight]
        if 0 <= self.highlight < len(self.Y) and self.visible[self.highlight]:
            ks.append(self.highlight)
        return ks

    def boundingRect(self) -> QtCore.QRectF:  # noqa: N802 (Qt naming)
        # the pens are cosmetic: widen the data rectangle by a few pixels
        px = self.pixelVectors()
        if px[0] is None:
            return QtCore.QRectF(self._rect)
        w = 4 * max(abs(px[0].x()), abs(px[1].x()))
        h = 4 * max(abs(px[0].y()), abs(px[1].y()))
        return self._rect.adjusted(-w, -h, w, h)

    def viewTransformChanged(self) -> None:  # noqa: N802 (pyqtgraph naming)
        self.prepareGeometryChange()

    def paint(self, p, opt, widget) -> None:
        x, Y = self.x, self.Y
        if len(x) < 2 or not len(Y):
            return
        r = opt.exposedRect
        a = max(int(np.searchsorted(x, r.left(), "left")) - 1, 0)
        b = min(int(np.searchsorted(x, r.right(), "right")) + 1, len(x))
        if b - a < 2:
            return
        xs = x[a:b]
        block = Y[:, a:b]
        all_finite = np.isfinite(block).all(axis=1)
        poly = pg.functions.create_qpolygonf(b - a)
        arr = pg.functions.ndarray_from_qpolygonf(poly)
        arr[:, 0] = xs
        for k in self.order():
            p.setPen(self.pens[k])
            if all_finite[k]:
                arr[:, 1] = block[k]
                p.drawPolyline(poly)
                continue
            for i, j in _runs(np.isfinite(block[k])):
                run = pg.functions.create_qpolygonf(j - i)
                ra = pg.functions.ndarray_from_qpolygonf(run)
                ra[:, 0] = xs[i:j]
                ra[:, 1] = block[k, i:j]
                p.drawPolyline(run)

    def pick(self, pos: QtCore.QPointF) -> int:
        """The visible curve nearest to ``pos`` (data coordinates) within :attr:`PICK_PX`, or -1."""
        x, Y = self.x, self.Y
        vb = self.getViewBox()
        if len(x) < 2 or vb is None:
            return -1
        sx, sy = vb.viewPixelSize()          # data units per pixel
        i = int(np.clip(np.searchsorted(x, pos.x()) - 1, 0, len(x) - 2))
        lo, hi = max(i - 1, 0), min(i + 3, len(x))   # the segment under the mouse and its neighbours
        pts = np.stack([np.broadcast_to(x[lo:hi], Y[:, lo:hi].shape), Y[:, lo:hi]], axis=2)
        pts = pts / np.array([sx, sy])                # in pixels
        P = np.array([pos.x() / sx, pos.y() / sy])
        best, best_k = self.PICK_PX, -1
        for k in self.order()[::-1]:                   # on top first: the highlighted curve wins ties
            a, b = pts[k, :-1], pts[k, 1:]
            ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
            if not ok.any():
                continue
            d = float(_segment_distance(P, a[ok], b[ok]).min())
            if d < best:
                best, best_k = d, k
        return best_k

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 (pyqtgraph naming)
        if ev.button() != QtCore.Qt.MouseButton.LeftButton:
            ev.ignore()
            return
        k = self.pick(ev.pos())
        if k < 0:
            ev.ignore()
            return
        ev.accept()
        self._on_pick(k)


class _WeightModel(QtCore.QAbstractTableModel):
    """Blendshape names (with their colour) and the weights at the current frame.  A frame change
    is one ``dataChanged`` of the weight column, not one item update per blendshape."""

    HEADER = ("blendshape", "weight")

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.names: list[str] = []
        self.icons: list[QtGui.QIcon] = []
        self.values = np.zeros(0)

    def reset(self, names: list[str], colours: list[QtGui.QColor]) -> None:
        self.beginResetModel()
        self.names = list(names)
        self.icons = []
        for c in colours:
            pix = QtGui.QPixmap(12, 12)
            pix.fill(c)
            self.icons.append(QtGui.QIcon(pix))
        self.values = np.full(len(names), np.nan)
        self.endResetModel()

    def set_values(self, values) -> None:
        v = np.full(len(self.names), np.nan) if values is None else np.asarray(values, np.float64)
        if np.array_equal(v, self.values, equal_nan=True):
            return
        self.values = v.copy()
        if self.names:
            self.dataChanged.emit(self.index(0, 1), self.index(len(self.names) - 1, 1),
                                  [QtCore.Qt.ItemDataRole.DisplayRole])

    def rowCount(self, parent=QtCore.QModelIndex()) -> int:  # noqa: N802 (Qt naming)
        return 0 if parent.isValid() else len(self.names)

    def columnCount(self, parent=QtCore.QModelIndex()) -> int:  # noqa: N802 (Qt naming)
        return 0 if parent.isValid() else 2

    def data(self, index, role=QtCore.Qt.ItemDataRole.DisplayRole):
        k, col = index.row(), index.column()
        if not index.isValid() or not 0 <= k < len(self.names):
            return None
        R = QtCore.Qt.ItemDataRole
        if col == 0:
            if role in (R.DisplayRole, R.ToolTipRole):
                return self.names[k]
            if role == R.DecorationRole:
                return self.icons[k]
        elif role == R.DisplayRole:
            v = self.values[k]
            return f"{v:.3f}" if np.isfinite(v) else ""
        elif role == R.TextAlignmentRole:
            return int(QtCore.Qt.AlignmentFlag.AlignRight | QtCore.Qt.AlignmentFlag.AlignVCenter)
        return None

    def headerData(self, section, orientation, role=QtCore.Qt.ItemDataRole.DisplayRole):  # noqa: N802
        if role == QtCore.Qt.ItemDataRole.DisplayRole and orientation == QtCore.Qt.Orientation.Horizontal:
            return self.HEADER[section]
        return None


class _Plot:
    """A view box with a left and a bottom axis in row ``row`` of a graphics layout.

    Not pyqtgraph's PlotItem: its context menu and option widgets are parentless Qt objects that
    PySide6 6.12 destroys in the wrong order at interpreter exit (a crash on exit), and nothing of
    them is used here."""

    def __init__(self, layout: pg.GraphicsLayout, row: int, vb: pg.ViewBox, ylabel: str, fg) -> None:
        self.vb = vb
        self.left = pg.AxisItem("left")
        self.bottom = pg.AxisItem("bottom")
        for ax in (self.left, self.bottom):
            ax.linkToView(vb)
            ax.setPen(fg)
            ax.setTextPen(fg)
        self.left.setLabel(ylabel)
        self.left.enableAutoSIPrefix(False)      # "% of diagonal", not "(x0.001)"
        self.left.setWidth(64)
        layout.addItem(self.left, row=row, col=0)
        layout.addItem(vb, row=row, col=1)
        layout.addItem(self.bottom, row=row + 1, col=1)
        vb.setMenuEnabled(False)
        vb.setMouseEnabled(x=True, y=False)
        vb.disableAutoRange()     # ranges are set from the data (see WeightCurves._apply_y_range)

    def addItem(self, item, ignoreBounds: bool = False) -> None:  # noqa: N802, N803 (pyqtgraph naming)
        self.vb.addItem(item, ignoreBounds=ignoreBounds)

    def removeItem(self, item) -> None:  # noqa: N802
        self.vb.removeItem(item)

    def setXRange(self, *a, **k) -> None:  # noqa: N802
        self.vb.setXRange(*a, **k)

    def setYRange(self, *a, **k) -> None:  # noqa: N802
        self.vb.setYRange(*a, **k)


class _SeekViewBox(pg.ViewBox):
    """A view box whose left click on the background asks for the frame under the mouse."""

    def __init__(self, seek, **kwargs) -> None:
        super().__init__(**kwargs)
        self._seek = seek

    def mouseClickEvent(self, ev) -> None:  # noqa: N802 (Qt naming)
        if ev.button() == QtCore.Qt.MouseButton.LeftButton:
            ev.accept()
            self._seek(self.mapSceneToView(ev.scenePos()).x())
            return
        super().mouseClickEvent(ev)


class WeightCurves(QtWidgets.QWidget):
    """Blendshape weights over the frames, a frame cursor and the rig fit error.

    Signals
    -------
    highlighted(int) : the highlighted blendshape's index, -1 when none
    frame_requested(int) : the user clicked or dragged to this frame

    Slots
    -----
    set_frame(int) : move the cursor (-1 hides it, e.g. for the reference)
    highlight(int) : highlight blendshape k (-1: none)
    """

    highlighted = QtCore.Signal(int)
    frame_requested = QtCore.Signal(int)

    REDRAW_MS = 200          # a full redraw of 76 curves x 400 frames costs ~15 ms: a few per second
    VALUES_MS = 100
    LINE_WIDTH = 1.0          # wider cosmetic pens go through Qt's stroker: several times slower
    HIGHLIGHT_WIDTH = 3.0
    FADE_ALPHA = 60

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("weight_curves")
        self._names: list[str] = []
        self._frame_names: list[str] = []
        self._weights = np.zeros((0, 0))
        self._fit = np.zeros((0, 2))
        self._frame = -1
        self._highlight = -1
        self._bounds: tuple[float, float] | None = None
        self._colors: list[QtGui.QColor] = []
        self._pending = False

        pal = self.palette()
        fg = pal.color(QtGui.QPalette.ColorRole.Text)
        bg = pal.color(QtGui.QPalette.ColorRole.Base)

        # -- left: filter and table -------------------------------------
        self.filter = QtWidgets.QLineEdit()
        self.filter.setPlaceholderText("Filter blendshapes")
        self.filter.setClearButtonEnabled(True)
        self.filter.textChanged.connect(self._apply_filter)
        self.model = _WeightModel(self)
        self.table = QtWidgets.QTableView()
        self.table.setObjectName("weight_table")
        self.table.setModel(self.model)
        self.table.verticalHeader().setVisible(False)
        self.table.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 6)
        self.table.horizontalHeader().setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.Stretch)
        # a fixed width: with ResizeToContents every value update re-measures the column
        self.table.horizontalHeader().setSectionResizeMode(1, QtWidgets.QHeaderView.ResizeMode.Fixed)
        self.table.horizontalHeader().resizeSection(1, self.fontMetrics().horizontalAdvance("-0.0000") + 12)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.clicked.connect(lambda index: self.highlight(index.row()))
        self.frame_label = QtWidgets.QLabel("no rig")
        self.frame_label.setObjectName("weight_frame_label")
        self.frame_label.setWordWrap(True)
        left = QtWidgets.QWidget()
        lay = QtWidgets.QVBoxLayout(left)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.frame_label)
        lay.addWidget(self.filter)
        lay.addWidget(self.table, 1)

        # -- right: the two plots ---------------------------------------
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground(bg)
        self.weights_plot = _Plot(self.graphics.ci, 0, _SeekViewBox(self._seek), "weight", fg)
        self.fit_title = self.graphics.ci.addLabel("rig fit error (distance from the free transfer): "
                                                   "mean, max dashed", row=2, col=1, size="8pt", color=fg)
        self.fit_plot = _Plot(self.graphics.ci, 3, _SeekViewBox(self._seek), "% of diagonal", fg)
        self.graphics.ci.layout.setRowStretchFactor(0, 3)
        self.graphics.ci.layout.setRowStretchFactor(3, 1)
        self.fit_plot.vb.setXLink(self.weights_plot.vb)
        self.fit_plot.bottom.setLabel("frame")
        dash = QtCore.Qt.PenStyle.DashLine

        self.curve_set = _CurveSet(self._on_curve_clicked)
        self.weights_plot.addItem(self.curve_set, ignoreBounds=True)
        self.bound_lines = [pg.InfiniteLine(pos=v, angle=0, movable=False,
                                            pen=pg.mkPen(fg, width=1, style=dash)) for v in (0.0, 1.0)]
        for line in self.bound_lines:
            line.setZValue(-10)
            line.setVisible(False)
            self.weights_plot.addItem(line, ignoreBounds=True)

        cursor_pen = pg.mkPen(QtGui.QColor(220, 60, 40), width=2)
        self.cursor = pg.InfiniteLine(pos=0, angle=90, movable=True, pen=cursor_pen,
                                      hoverPen=pg.mkPen(QtGui.QColor(255, 120, 60), width=3))
        self.cursor.setZValue(100)
        self.cursor.setVisible(False)
        self.cursor.sigDragged.connect(self._on_cursor_dragged)
        # when the drag ends, the cursor snaps to the frame shown (whoever answered frame_requested)
        self.cursor.sigPositionChangeFinished.connect(lambda _line: self.set_frame(self._frame))
        self.weights_plot.addItem(self.cursor, ignoreBounds=True)
        self.fit_cursor = pg.InfiniteLine(pos=0, angle=90, movable=False, pen=cursor_pen)
        self.fit_cursor.setZValue(100)
        self.fit_cursor.setVisible(False)
        self.fit_plot.addItem(self.fit_cursor, ignoreBounds=True)

        fit_colour = QtGui.QColor(200, 40, 40)
        self.fit_mean_curve = pg.PlotCurveItem(pen=pg.mkPen(fit_colour, width=2), connect="finite")
        light = QtGui.QColor(fit_colour)
        light.setAlpha(160)
        self.fit_max_curve = pg.PlotCurveItem(pen=pg.mkPen(light, width=1, style=dash), connect="finite")
        for c in (self.fit_mean_curve, self.fit_max_curve):
            self.fit_plot.addItem(c)

        split = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        split.addWidget(left)
        split.addWidget(self.graphics)
        split.setStretchFactor(0, 0)
        split.setStretchFactor(1, 1)
        split.setSizes([220, 700])
        outer = QtWidgets.QVBoxLayout(self)
        outer.setContentsMargins(2, 2, 2, 2)
        outer.addWidget(split)

        self._timer = QtCore.QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(self.REDRAW_MS)
        self._timer.timeout.connect(self._redraw)
        self._values_timer = QtCore.QTimer(self)
        self._values_timer.setSingleShot(True)
        self._values_timer.setInterval(self.VALUES_MS)
        self._values_timer.timeout.connect(self._values_due)
        self._values_stale = False

    # ------------------------------------------------------------------
    # data

    @property
    def names(self) -> list[str]:
        return list(self._names)

    @property
    def n_frames(self) -> int:
        return len(self._weights)

    @property
    def current_frame(self) -> int:
        return self._frame

    @property
    def highlighted_index(self) -> int:
        return self._highlight

    @property
    def bounds(self) -> tuple[float, float] | None:
        return self._bounds

    def weights(self) -> np.ndarray:
        """The weights shown ``(frames, K)`` (NaN where a frame is not solved yet)."""
        return self._weights.copy()

    def fit_error(self) -> np.ndarray:
        """The fit error shown ``(frames, 2)``: mean and max % per frame (NaN where unknown)."""
        return self._fit.copy()

    def set_rig(self, names: Sequence[str], n_frames: int, frame_names: Sequence[str] | None = None) -> None:
        """Start over for a rig with these blendshape names and ``n_frames`` frames (nothing solved)."""
        self._names = [str(s) for s in names]
        K = len(self._names)
        n_frames = max(int(n_frames), 0)
        self._frame_names = [str(s) for s in frame_names] if frame_names is not None else []
        if self._frame_names and len(self._frame_names) != n_frames:
            raise ValueError(f"{len(self._frame_names)} frame names for {n_frames} frames")
        self._weights = np.full((n_frames, K), np.nan)
        self._fit = np.full((n_frames, 2), np.nan)
        self._highlight = -1
        self._colors = [curve_color(k, K) for k in range(K)]
        self.curve_set.visible = np.ones(K, bool)
        self.curve_set.highlight = -1
        self.model.reset(self._names, self._colors)
        self._apply_filter(self.filter.text())
        self._apply_pens()
        span = max(n_frames - 1, 1)
        first, last = FIRST, FIRST + span
        # zoom in x, never lose the frames
        self.weights_plot.vb.setLimits(xMin=first - 0.05 * span, xMax=last + 0.05 * span)
        self.weights_plot.setXRange(first, last, padding=0.02)
        self._apply_bounds()
        self._redraw()
        self.set_frame(self._frame if 0 <= self._frame < n_frames else -1)

    def clear(self) -> None:
        """No rig: empty plots and table."""
        self.set_rig([], 0)
        self.frame_label.setText("no rig")

    def set_weights(self, weights: np.ndarray) -> None:
        """All frames' weights ``(frames, K)`` at once (NaN rows: not solved)."""
        W = np.asarray(weights, np.float64)
        if W.shape != self._weights.shape:
            raise ValueError(f"weights have shape {W.shape}, the rig shown has {self._weights.shape}")
        self._weights = W.copy()
        self._redraw()

    def set_fit_error(self, mean_pct: np.ndarray, max_pct: np.ndarray) -> None:
        """All frames' fit error (mean and max %, each ``(frames,)``; NaN: unknown)."""
        F = np.stack([np.asarray(mean_pct, np.float64), np.asarray(max_pct, np.float64)], axis=1)
        if F.shape != self._fit.shape:
            raise ValueError(f"fit error for {len(F)} frames, the rig shown has {len(self._fit)}")
        self._fit = F
        self._redraw()

    @QtCore.Slot(int, object, float, float)
    def set_frame_values(self, frame: int, weights, mean_pct: float = float("nan"),
                         max_pct: float = float("nan")) -> None:
        """One frame solved: its weights ``(K,)`` and fit error; redrawn within :attr:`REDRAW_MS`."""
        if not 0 <= frame < self.n_frames:
            return
        self._weights[frame] = np.asarray(weights, np.float64)
        self._fit[frame] = (mean_pct, max_pct)
        if frame == self._frame:
            self._update_values()
        if not self._timer.isActive():
            self._timer.start()

    def invalidate(self) -> None:
        """Every frame out of date (the rig or the solve's settings changed): gaps until re-solved."""
        self._weights[:] = np.nan
        self._fit[:] = np.nan
        self._redraw()

    def shutdown(self) -> None:
        """Stop the timers and empty the plots' scene (before the window is destroyed: pyqtgraph
        items torn down with their scene during the window's destruction can crash PySide6)."""
        self._timer.stop()
        self._values_timer.stop()
        self.graphics.clear()
        self.graphics.scene().clear()

    def flush(self) -> None:
        """Redraw now what :meth:`set_frame_values` queued, and the current frame's numbers."""
        if self._timer.isActive():
            self._timer.stop()
        self._values_stale = False
        self._redraw()

    # ------------------------------------------------------------------
    # cursor, highlight, bounds

    @QtCore.Slot(int)
    def set_frame(self, frame: int) -> None:
        """Move the cursor to ``frame`` (-1, or out of range: no cursor)."""
        frame = int(frame)
        self._frame = frame if 0 <= frame < self.n_frames else -1
        on = self._frame >= 0
        for line in (self.cursor, self.fit_cursor):
            line.setVisible(on)
            if on:
                line.blockSignals(True)
                line.setValue(self._frame + FIRST)
                line.blockSignals(False)
        # the numbers at once, unless they changed less than VALUES_MS ago: then when that is over
        if self._values_timer.isActive():
            self._values_stale = True
        else:
            self._update_values()
            self._values_timer.start()

    @QtCore.Slot(int)
    def highlight(self, k: int) -> None:
        """Highlight blendshape ``k`` (-1: none); emits :attr:`highlighted` when it changes."""
        k = int(k) if 0 <= int(k) < len(self._names) else -1
        changed = k != self._highlight
        self._highlight = k
        self._apply_pens()
        self.table.blockSignals(True)
        if k >= 0:
            self.table.selectRow(k)
            self.table.scrollTo(self.model.index(k, 0))
        else:
            self.table.clearSelection()
        self.table.blockSignals(False)
        if changed:
            self.highlighted.emit(k)

    def set_bounds(self, bounds: tuple[float, float] | None) -> None:
        """Draw ``bounds`` (e.g. ``(0, 1)``, the bounded solve's) and fix the weight axis to them;
        None: no bound lines, the axis follows the data."""
        self._bounds = None if bounds is None else (float(bounds[0]), float(bounds[1]))
        self._apply_bounds()

    def curve_data(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The (x, y) drawn for blendshape ``k``."""
        return self.curve_set.x.copy(), self.curve_set.Y[k].copy()

    def curve_pen(self, k: int) -> QtGui.QPen:
        """The pen blendshape ``k``'s curve is drawn with."""
        return self.curve_set.pens[k]

    def curve_visible(self, k: int) -> bool:
        return bool(self.curve_set.visible[k])

    def drawing_order(self) -> list[int]:
        """The blendshapes in the order their curves are drawn (hidden ones left out, the
        highlighted one last, on top)."""
        return self.curve_set.order()

    def data_to_widget(self, plot: pg.PlotItem, x: float, y: float) -> QtCore.QPoint:
        """Where the data point ``(x, y)`` of ``plot`` is, in the coordinates of :attr:`graphics`'s
        viewport (for clicks)."""
        scene = plot.vb.mapViewToScene(QtCore.QPointF(x, y))
        return self.graphics.mapFromScene(scene)

    # ------------------------------------------------------------------
    # internals

    def _apply_bounds(self) -> None:
        on = self._bounds is not None
        for line, v in zip(self.bound_lines, self._bounds or (0.0, 1.0)):
            line.setValue(v)
            line.setVisible(on)
        self._apply_y_range()

    def _apply_y_range(self) -> None:
        """The weight axis: the bounds when bounded, else [0, 1] widened to the data.  Set here, not
        by pyqtgraph's auto-range, which re-runs (and repaints the whole plot) whenever the cursor
        moves."""
        if self._bounds is not None:
            lo, hi = self._bounds
        else:
            finite = self._weights[np.isfinite(self._weights)]
            lo = min(0.0, float(finite.min())) if finite.size else 0.0
            hi = max(1.0, float(finite.max())) if finite.size else 1.0
        pad = 0.05 * max(hi - lo, 1e-9)
        if self.weights_plot.vb.viewRange()[1] != [lo - pad, hi + pad]:
            self.weights_plot.setYRange(lo - pad, hi + pad, padding=0)

    def _apply_pens(self) -> None:
        h = self._highlight
        pens = []
        for k, colour in enumerate(self._colors):
            c = QtGui.QColor(colour)
            width = self.LINE_WIDTH
            if h >= 0 and k != h:
                c.setAlpha(self.FADE_ALPHA)
            elif k == h:
                width = self.HIGHLIGHT_WIDTH
            pens.append(pg.mkPen(c, width=width))
        self.curve_set.pens = pens
        self.curve_set.highlight = h
        self.curve_set.update()

    def _apply_filter(self, text: str) -> None:
        text = text.strip().lower()
        for k, name in enumerate(self._names):
            hide = bool(text) and text not in name.lower()
            self.table.setRowHidden(k, hide)
            self.curve_set.visible[k] = not hide
        self.curve_set.update()

    def _redraw(self) -> None:
        # copies: pyqtgraph keeps the arrays it is given, and the frame-by-frame updates write into ours
        x = np.arange(self.n_frames, dtype=np.float64) + FIRST
        self.curve_set.set_data(self._weights.T)
        self.fit_mean_curve.setData(x, np.array(self._fit[:, 0]), connect="finite")
        self.fit_max_curve.setData(x, np.array(self._fit[:, 1]), connect="finite")
        finite = self._fit[np.isfinite(self._fit)]
        top = float(finite.max()) if finite.size else 0.0
        self.fit_plot.setYRange(0.0, top * 1.1 if top > 0 else 1.0, padding=0)
        self._apply_y_range()
        self._update_values()

    def _values_due(self) -> None:
        if self._values_stale:
            self._values_stale = False
            self._update_values()
            self._values_timer.start()

    def _update_values(self) -> None:
        f = self._frame
        if not self._names:
            self.frame_label.setText("no rig")
            return
        self.model.set_values(self._weights[f] if f >= 0 else None)
        if f < 0:
            solved = int(np.isfinite(self._fit[:, 0]).sum()) if self.n_frames else 0
            self.frame_label.setText(f"{len(self._names)} blendshapes, {solved}/{self.n_frames} frames solved")
            return
        name = f": {self._frame_names[f]}" if self._frame_names else ""
        mean, worst = self._fit[f]
        fit = (f"fit error mean {mean:.3g} %, max {worst:.3g} %" if np.isfinite(mean)
               else "fit error not computed")
        self.frame_label.setText(f"frame {f + 1} of {self.n_frames}{name}\n{fit}")

    def _seek(self, x: float) -> None:
        if self.n_frames:
            self.frame_requested.emit(int(np.clip(round(x) - FIRST, 0, self.n_frames - 1)))

    def _on_cursor_dragged(self, line: pg.InfiniteLine) -> None:
        if not self.n_frames:
            return
        frame = int(np.clip(round(line.value()) - FIRST, 0, self.n_frames - 1))
        if frame != self._frame:
            self.frame_requested.emit(frame)

    def _on_curve_clicked(self, k: int) -> None:
        self.highlight(-1 if k == self._highlight else k)

    def cell_text(self, k: int, column: int) -> str:
        """What the table shows for blendshape ``k`` in ``column`` (0: name, 1: weight)."""
        return self.model.data(self.model.index(k, column)) or ""

    def cell_rect(self, k: int) -> QtCore.QRect:
        """Where blendshape ``k``'s name is drawn in the table's viewport (for clicks)."""
        return self.table.visualRect(self.model.index(k, 0))
