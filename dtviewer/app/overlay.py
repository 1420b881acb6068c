"""What a view draws in 2-D over its 3-D frame, with Qt: labels, marks and a colour bar.

Both canvases (:mod:`dtviewer.app.canvas`) own one :class:`Overlay`.  The image canvas paints it
over the frame it read back; the GL canvas paints it on a transparent child widget over the GL
widget.  Each rendered frame hands the overlay that frame's camera (:meth:`Overlay.set_projection`),
so the 2-D things stay on the 3-D points shown; changing them (a hover mark, the labels of the
hovered marker) repaints the overlay only, never the 3-D scene: under software OpenGL a frame of the
camel costs about 11 ms, a repaint of the overlay about 1 ms.

- **Labels** (:meth:`Overlay.set_labels`): text anchored at 3-D points, drawn without overlaps.
  Labels are placed in rank order (the selected marker's first, then the hovered one, then the
  others): each tries four places around its point (right-up, right-down, left-up, left-down) and is
  skipped when all four would collide with a label already placed.  A label whose point is hidden
  behind the surface is not drawn (``visible_fn``, the view's ray test), except an emphasized one.
- **Marks** (:meth:`Overlay.set_marks`): rings and discs at 3-D points: the vertex a click would
  pick (``hover``), the marker a click would select and its partner on the other mesh
  (``hover-marker``, ``partner``), where a dragged marker end would land (``drag``) or that it
  cannot land there (``refused``).
- **Colour bar** (:meth:`Overlay.set_colorbar`): a :class:`dtviewer.app.colors.ColorBar`, the
  heatmap's absolute scale.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtGui

LABEL_PIXELS = 12          # label font size (pixels)
MARK_KINDS = ("hover", "hover-marker", "partner", "drag", "refused")
_OFFSETS = ((5.0, -5.0), (5.0, 5.0), (-5.0, -5.0), (-5.0, 5.0))   # label places around its point
_CELL = 24.0               # collision grid cell (pixels)


def project(points: np.ndarray, matrix: np.ndarray, viewport: tuple, dpr: float,
            height: float) -> tuple[np.ndarray, np.ndarray]:
    """Widget pixels ``(k, 2)`` of world ``points (k, 3)`` for the camera ``matrix (4, 4)`` (world ->
    clip) and ``viewport`` (x0, y0, width, height in device pixels, origin bottom-left) of a widget
    ``height`` pixels high, and which are in front of the camera and inside the view ``(k,)``."""
    P = np.asarray(points, np.float64).reshape(-1, 3)
    C = np.c_[P, np.ones(len(P))] @ np.asarray(matrix, np.float64).T
    ok = C[:, 3] > 1e-12
    ndc = C[:, :3] / np.where(ok, C[:, 3], 1.0)[:, None]
    ok &= np.all(np.abs(ndc[:, :2]) <= 1.0, axis=1) & (np.abs(ndc[:, 2]) <= 1.0)
    x0, y0, vw, vh = viewport
    dx = x0 + (ndc[:, 0] + 1) / 2 * vw
    dy = y0 + (ndc[:, 1] + 1) / 2 * vh
    # VTK's display y points up; widget y points down
    return np.c_[dx / dpr, height - 1 - dy / dpr], ok


class Overlay:
    """The 2-D layer of one view (see the module docstring). ``widget`` gives the coordinates and
    the font; ``update()`` is called on it when something changed."""

    def __init__(self, widget) -> None:
        self.widget = widget
        self._matrix: np.ndarray | None = None       # 4x4 world -> clip of the last frame
        self._viewport = (0.0, 0.0, 1.0, 1.0)        # x0, y0, width, height in device pixels
        self._dpr = 1.0
        self._height = 1.0                           # widget height (logical pixels)
        self._frame = 0                              # bumped by every projection
        self.label_points: np.ndarray | None = None  # (k, 3) world
        self.label_texts: list[str] = []
        self.label_rank = np.zeros(0, np.int64)      # (k,) lower is placed first
        self.label_emphasis = np.zeros(0, bool)      # (k,) drawn boxed, even when hidden
        self.labels_on = True
        self.visible_fn = None                       # callable (k, 3) points -> (k,) bool, or None
        self._visible: tuple | None = None           # (frame, version, mask)
        self._label_version = 0
        self.drawn: list[tuple[int, QtCore.QRectF]] = []   # (label row, rectangle) of the last paint
        self.marks: list[tuple[np.ndarray, str]] = []
        self.colorbar = None

    # -- projection -----------------------------------------------------------
    def set_projection(self, matrix: np.ndarray, viewport: tuple, dpr: float, height: float) -> None:
        """The camera of the frame just rendered: ``matrix (4, 4)`` world -> clip coordinates,
        ``viewport`` (x0, y0, width, height) in device pixels (origin bottom-left)."""
        self._matrix = np.asarray(matrix, np.float64)
        self._viewport = tuple(float(v) for v in viewport)
        self._dpr, self._height = float(dpr), float(height)
        self._frame += 1

    @property
    def ready(self) -> bool:
        return self._matrix is not None

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Widget pixels ``(k, 2)`` of world ``points (k, 3)`` in the last frame, and which are in
        front of the camera and inside the view ``(k,)``."""
        if self._matrix is None:
            k = len(np.asarray(points).reshape(-1, 3))
            return np.zeros((k, 2)), np.zeros(k, bool)
        return project(points, self._matrix, self._viewport, self._dpr, self._height)

    # -- labels -----------------------------------------------------------------
    def set_labels(self, points: np.ndarray | None, texts: list[str] | None = None, rank=None,
                   emphasis=None) -> None:
        """Text ``texts[i]`` at world ``points[i]`` (``(k, 3)``); None removes them. ``rank (k,)``:
        placement order (lower first); ``emphasis (k,)``: drawn boxed, and also when hidden."""
        self._label_version += 1
        if points is None or not len(points):
            self.label_points, self.label_texts = None, []
            self.label_rank, self.label_emphasis = np.zeros(0, np.int64), np.zeros(0, bool)
            return
        self.label_points = np.array(points, np.float64).reshape(-1, 3)
        self.label_texts = [str(t) for t in (texts or [])]
        k = len(self.label_points)
        if len(self.label_texts) != k:
            raise ValueError(f"{len(self.label_texts)} label texts for {k} points")
        self.label_rank = np.asarray(rank if rank is not None else np.zeros(k), np.int64).reshape(k)
        self.label_emphasis = np.asarray(emphasis if emphasis is not None else np.zeros(k), bool).reshape(k)

    def move_labels(self, points: np.ndarray) -> None:
        """New anchor points for the current labels (same count), e.g. when a pose moves them."""
        if self.label_points is not None:
            self.label_points[:] = np.asarray(points, np.float64).reshape(-1, 3)
            self._label_version += 1

    def _label_visibility(self) -> np.ndarray:
        k = len(self.label_texts)
        if self.visible_fn is None or self.label_points is None:
            return np.ones(k, bool)
        key = (self._frame, self._label_version)
        if self._visible is None or self._visible[0] != key:
            self._visible = (key, np.asarray(self.visible_fn(self.label_points), bool).reshape(k))
        return self._visible[1]

    # -- marks and colour bar -------------------------------------------------------
    def set_marks(self, marks) -> None:
        """``[(point (3,), kind), ...]`` with kind in :data:`MARK_KINDS`; [] removes them."""
        out = []
        for point, kind in marks or []:
            if kind not in MARK_KINDS:
                raise ValueError(f"mark kind {kind!r}: use one of {', '.join(MARK_KINDS)}")
            out.append((np.asarray(point, np.float64).reshape(3), kind))
        self.marks = out

    def set_colorbar(self, bar) -> None:
        """Show ``bar`` (a :class:`dtviewer.app.colors.ColorBar`), or nothing with None."""
        self.colorbar = bar

    # -- painting -------------------------------------------------------------------
    def font(self) -> QtGui.QFont:
        font = QtGui.QFont(self.widget.font())
        font.setPixelSize(LABEL_PIXELS)
        font.setBold(True)
        return font

    def paint(self, painter: QtGui.QPainter) -> None:
        """Draw everything (after the frame)."""
        if self._matrix is None:
            return
        painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing, True)
        if self.colorbar is not None:
            self._paint_colorbar(painter, self.colorbar)
        self.drawn = []
        if self.labels_on and self.label_points is not None:
            self._paint_labels(painter)
        if self.marks:
            self._paint_marks(painter)

    def place_labels(self, fm: QtGui.QFontMetricsF) -> list[tuple[int, QtCore.QRectF]]:
        """Where the labels go in the last frame: ``(row, rectangle)`` for each label drawn, none
        overlapping another (see the module docstring)."""
        xy, ok = self.project(self.label_points)
        vis = self._label_visibility()
        ok &= vis | self.label_emphasis
        w, h = float(self.widget.width()), float(self.widget.height())
        bounds = QtCore.QRectF(0, 0, w, h)
        grid: dict[tuple[int, int], list[QtCore.QRectF]] = {}
        placed: list[tuple[int, QtCore.QRectF]] = []
        height = fm.height() + 2
        order = sorted(np.flatnonzero(ok).tolist(), key=lambda i: (int(self.label_rank[i]), i))
        for i in order:
            width = fm.horizontalAdvance(self.label_texts[i]) + 6
            x, y = float(xy[i, 0]), float(xy[i, 1])
            for ox, oy in _OFFSETS:
                left = x + ox if ox > 0 else x + ox - width
                top = y + oy - height if oy < 0 else y + oy
                rect = QtCore.QRectF(left, top, width, height)
                if not bounds.contains(rect):
                    continue
                cells = [(cx, cy) for cx in range(int(rect.left() // _CELL), int(rect.right() // _CELL) + 1)
                         for cy in range(int(rect.top() // _CELL), int(rect.bottom() // _CELL) + 1)]
                if any(rect.intersects(r) for c in cells for r in grid.get(c, ())):
                    continue
                for c in cells:
                    grid.setdefault(c, []).append(rect)
                placed.append((i, rect))
                break
        return placed

    def _paint_labels(self, painter: QtGui.QPainter) -> None:
        font = self.font()
        painter.setFont(font)
        fm = QtGui.QFontMetricsF(font)
        self.drawn = self.place_labels(fm)
        shadow, white = QtGui.QColor(0, 0, 0, 210), QtGui.QColor(255, 255, 255)
        box = QtGui.QColor(20, 22, 28, 200)
        flags = int(QtCore.Qt.AlignmentFlag.AlignCenter)
        for i, rect in self.drawn:
            text = self.label_texts[i]
            if self.label_emphasis[i]:
                painter.setPen(QtCore.Qt.PenStyle.NoPen)
                painter.setBrush(box)
                painter.drawRoundedRect(rect, 3.0, 3.0)
            else:
                painter.setPen(shadow)
                painter.drawText(rect.translated(1.0, 1.0), flags, text)
            painter.setPen(white)
            painter.drawText(rect, flags, text)

    _MARK_STYLE = {                     # kind: (radius, ring colour, fill colour or None)
        "hover": (7.0, (255, 255, 255), None),
        "hover-marker": (11.0, (255, 221, 51), None),
        "partner": (11.0, (255, 221, 51), None),
        "drag": (7.0, (255, 255, 255), (26, 242, 77)),
        "refused": (9.0, (255, 64, 64), None),
    }

    def _paint_marks(self, painter: QtGui.QPainter) -> None:
        pts = np.array([p for p, _ in self.marks])
        xy, ok = self.project(pts)
        for (x, y), good, (_, kind) in zip(xy, ok, self.marks):
            if not good:
                continue
            radius, ring, fill = self._MARK_STYLE[kind]
            c = QtCore.QPointF(float(x), float(y))
            painter.setBrush(QtGui.QColor(*fill) if fill else QtCore.Qt.BrushStyle.NoBrush)
            painter.setPen(QtGui.QPen(QtGui.QColor(0, 0, 0, 180), 4.0))
            painter.drawEllipse(c, radius, radius)
            painter.setPen(QtGui.QPen(QtGui.QColor(*ring), 2.0))
            painter.drawEllipse(c, radius, radius)

    def _paint_colorbar(self, painter: QtGui.QPainter, bar) -> None:
        font = QtGui.QFont(self.widget.font())
        font.setPixelSize(11)
        painter.setFont(font)
        fm = QtGui.QFontMetricsF(font)
        width = min(220.0, max(80.0, self.widget.width() - 40.0))
        ramp_h = 10.0
        margin = 10.0
        line = fm.height()
        panel = QtCore.QRectF(margin, self.widget.height() - margin - (2 * line + ramp_h + 12),
                              width + 16, 2 * line + ramp_h + 12)
        painter.setPen(QtCore.Qt.PenStyle.NoPen)
        painter.setBrush(QtGui.QColor(20, 22, 28, 190))
        painter.drawRoundedRect(panel, 4.0, 4.0)
        white = QtGui.QColor(235, 235, 235)
        painter.setPen(white)
        painter.drawText(QtCore.QRectF(panel.left() + 8, panel.top() + 3, width, line),
                         int(QtCore.Qt.AlignmentFlag.AlignLeft), fm.elidedText(bar.title, QtCore.Qt.TextElideMode.ElideRight, width))
        ramp = QtCore.QRectF(panel.left() + 8, panel.top() + 5 + line, width, ramp_h)
        grad = QtGui.QLinearGradient(ramp.left(), 0, ramp.right(), 0)
        for pos, rgb in bar.stops:
            grad.setColorAt(float(pos), QtGui.QColor.fromRgbF(*[float(c) for c in rgb]))
        painter.fillRect(ramp, QtGui.QBrush(grad))
        for value, text in bar.ticks:
            t = min(max(value / bar.vmax, 0.0), 1.0) if bar.vmax > 0 else 0.0
            x = ramp.left() + t * ramp.width()
            painter.setPen(white)
            painter.drawLine(QtCore.QPointF(x, ramp.bottom()), QtCore.QPointF(x, ramp.bottom() + 3))
            tw = fm.horizontalAdvance(text)
            left = min(max(x - tw / 2, ramp.left() - 4), ramp.right() + 4 - tw)
            painter.drawText(QtCore.QPointF(left, ramp.bottom() + 3 + fm.ascent()), text)
