"""Where a :class:`~dtviewer.app.views.MeshView` draws: two canvases, one interface.

``image`` (the default): :class:`ImageCanvas`, a plain ``QWidget`` in front of an off-screen
pyvista ``Plotter``. VTK renders into its own off-screen framebuffer. When the widget paints, the
frame is read back (``glReadPixels``: about 0.5 ms for a 420 x 660 view) and drawn as a
``QImage``. Qt then flushes only the view's rectangle.

``gl``: pyvistaqt's ``QtInteractor``, a ``QOpenGLWidget``. Qt composes every GL widget's
texture with the rest of the window and swaps the whole window on each frame.

Under software OpenGL (Mesa llvmpipe: virtual machines, remote desktops, CI), that composition
costs about 10 ms per frame on a 1400 x 820 window. Painting the image costs about 1.5 ms
(measured with ``benchmarks/bench_timeline.py --canvas gl|image``). With a GPU both canvases are
fast. ``dtviewer --canvas gl`` or ``DTVIEWER_CANVAS=gl`` selects the GL widget.

Both canvases give a MeshView the same things:

- ``widget``: the ``QWidget`` that gets mouse events and has the view's geometry;
- ``plotter``: the pyvista plotter API (``add_mesh``, ``renderer``, ``render_window``, ...);
- ``draw()``: render now and present the frame (repainted on the next event-loop pass);
- ``set_labels(points, texts)`` / ``move_labels(points)`` / ``show_labels(on)``: text anchored
  at 3-D points (the marker numbers). Text is the costliest thing VTK draws under software
  OpenGL: 107 labels add about 20 ms to a frame. The image canvas paints them with Qt
  instead, over the frame, at about 1 ms;
- ``presented``: a signal emitted when a new frame has been painted on screen (benchmarks).
"""

from __future__ import annotations

import functools
import os
import weakref

import numpy as np
import pyvista as pv
from PySide6 import QtCore, QtGui, QtWidgets
from PySide6.QtCore import Qt, Signal
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
from vtkmodules.vtkInteractionStyle import vtkInteractorStyleTrackballCamera
from vtkmodules.vtkRenderingUI import vtkGenericRenderWindowInteractor

from dtviewer.core.errors import DtviewerError

KINDS = ("image", "gl")
LABEL_PIXELS = 12         # label font size (pixels)


def default_kind() -> str:
    kind = os.environ.get("DTVIEWER_CANVAS", "image").strip().lower() or "image"
    if kind not in KINDS:
        raise DtviewerError(f"DTVIEWER_CANVAS={kind!r}: use one of {', '.join(KINDS)}")
    return kind


_LIVE: "weakref.WeakSet[ImageCanvas]" = weakref.WeakSet()


def close_all() -> int:
    """Close every open image canvas's render window (each holds an X connection of its own:
    close them while the display still exists). Runs when the application quits; returns the count."""
    n = 0
    for canvas in list(_LIVE):
        n += canvas.close_canvas()
    return n


def _release(plotter, iren) -> None:
    """A canvas widget was destroyed without :meth:`ImageCanvas.close_canvas`: free VTK's side."""
    if plotter.render_window is not None:
        iren.SetInteractorStyle(None)
        iren.SetRenderWindow(None)
        plotter.close()


def make_canvas(kind: str | None, parent: QtWidgets.QWidget, *, multi_samples: int = 0):
    """A canvas of ``kind`` (``image`` or ``gl``; None: ``$DTVIEWER_CANVAS`` or ``image``)."""
    kind = default_kind() if kind is None else kind
    if kind == "image":
        return ImageCanvas(parent, multi_samples=multi_samples)
    if kind == "gl":
        return GLCanvas(parent, multi_samples=multi_samples)
    raise DtviewerError(f"canvas {kind!r}: use one of {', '.join(KINDS)}")


class ImageCanvas(QtWidgets.QWidget):
    """An off-screen pyvista plotter presented as an image, with VTK's trackball camera.

    Mouse and wheel events are forwarded to a ``vtkGenericRenderWindowInteractor``, so the camera
    behaves as in any VTK window (left drag rotates, middle or Shift+left pans, right drag or wheel
    zooms). Keys are not forwarded: they belong to the application's shortcuts.
    """

    kind = "image"
    presented = Signal()

    def __init__(self, parent=None, *, multi_samples: int = 0) -> None:
        super().__init__(parent)
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMinimumSize(64, 64)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Expanding, QtWidgets.QSizePolicy.Policy.Expanding)
        self.plotter = pv.Plotter(off_screen=True, window_size=(300, 300), lighting="none")
        self.rw = self.plotter.render_window
        self.rw.SetMultiSamples(int(multi_samples))
        self.iren = vtkGenericRenderWindowInteractor()
        self.iren.SetRenderWindow(self.rw)
        self.iren.SetInteractorStyle(vtkInteractorStyleTrackballCamera())
        self.iren.EnableRenderOn()
        # Initialize() (which opens the render window and its display connection) waits for the
        # first frame: a canvas that is never shown holds no X resources
        self._pixels = vtkUnsignedCharArray()
        self._buffer = None
        self._fresh: tuple[int, int] | None = None         # (w, h) of a frame not read back yet
        self._image: QtGui.QImage | None = None
        self._button = None
        self._wheel = 0
        self._closed = False
        self._label_points: np.ndarray | None = None      # (k, 3) world
        self._label_texts: list[str] = []
        self._labels_on = True
        self._label_xy: np.ndarray | None = None          # (k, 2) widget pixels in the last frame
        self._label_ok: np.ndarray | None = None          # (k,) in front of the camera
        self.rw.AddObserver("EndEvent", self._frame_done)
        _LIVE.add(self)
        self.destroyed.connect(functools.partial(_release, self.plotter, self.iren))
        app = QtWidgets.QApplication.instance()
        if app is not None and not app.property("dtviewer_canvas_cleanup"):
            app.setProperty("dtviewer_canvas_cleanup", True)
            app.aboutToQuit.connect(close_all)

    # -- frames ---------------------------------------------------------------
    @property
    def widget(self) -> QtWidgets.QWidget:
        return self

    def draw(self) -> None:
        """Render now; the frame is read back and the widget repainted."""
        if self._closed:
            return
        if not self.iren.GetInitialized():
            self.iren.Initialize()
        self.rw.Render()

    def _frame_done(self, *_) -> None:
        """A render finished. The pixels are read back when painted, not now: OpenGL may still be
        rasterizing (Mesa's llvmpipe does it on its own threads), and meanwhile the other view
        renders. The labels are placed with this frame's camera."""
        w, h = self.rw.GetSize()
        if w < 1 or h < 1:
            return
        self._fresh = (w, h)
        self._project_labels(w, h)
        self.update()

    def _read_back(self) -> None:
        if self._fresh is None or self._closed:
            return
        w, h = self._fresh
        self._fresh = None
        self.rw.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, self._pixels)
        rows = vtk_to_numpy(self._pixels).reshape(h, w, 4)
        self._buffer = np.ascontiguousarray(rows[::-1])          # GL rows run bottom-up
        image = QtGui.QImage(self._buffer.data, w, h, 4 * w, QtGui.QImage.Format.Format_RGBX8888)
        image.setDevicePixelRatio(self.devicePixelRatioF())
        self._image = image

    def frame(self) -> np.ndarray | None:
        """The last rendered frame, ``(h, w, 3)`` uint8, top row first (None before the first)."""
        self._read_back()
        return None if self._buffer is None else self._buffer[:, :, :3].copy()

    # -- labels -----------------------------------------------------------------
    def set_labels(self, points: np.ndarray | None, texts: list[str] | None = None) -> None:
        """Text ``texts[i]`` at world point ``points[i]`` (``(k, 3)``), drawn in front of the
        surface; None removes them. Shown from the next frame on."""
        if points is None or not len(points):
            self._label_points, self._label_texts = None, []
            self._label_xy = self._label_ok = None
        else:
            self._label_points = np.array(points, np.float64).reshape(-1, 3)
            self._label_texts = list(texts or [])
            if len(self._label_texts) != len(self._label_points):
                raise ValueError(f"{len(self._label_texts)} label texts for {len(self._label_points)} points")

    def move_labels(self, points: np.ndarray) -> None:
        """New anchor points for the current labels (same count), e.g. when a pose moves them."""
        if self._label_points is not None:
            self._label_points[:] = np.asarray(points, np.float64).reshape(-1, 3)

    def show_labels(self, on: bool) -> None:
        self._labels_on = bool(on)

    def labels(self) -> list[str]:
        """The label texts set (drawn when shown)."""
        return list(self._label_texts)

    def label_positions(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Widget pixels ``(k, 2)`` of the labels in the last frame and which are drawn ``(k,)``."""
        if self._label_xy is None:
            return None
        return self._label_xy.copy(), self._label_ok.copy()

    def _project_labels(self, w: int, h: int) -> None:
        """World -> widget pixels with the camera of the frame just rendered."""
        if self._label_points is None:
            self._label_xy = self._label_ok = None
            return
        ren = self.plotter.renderer
        x0, y0, x1, y1 = ren.GetViewport()
        vw, vh = (x1 - x0) * w, (y1 - y0) * h
        m = ren.GetActiveCamera().GetCompositeProjectionTransformMatrix(vw / max(vh, 1.0), -1, 1)
        M = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        P = np.c_[self._label_points, np.ones(len(self._label_points))] @ M.T
        ok = P[:, 3] > 1e-12
        ndc = P[:, :3] / np.where(ok, P[:, 3], 1.0)[:, None]
        ok &= np.all(np.abs(ndc) <= 1.0, axis=1)
        dpr = self.devicePixelRatioF()
        dx = x0 * w + (ndc[:, 0] + 1) / 2 * vw
        dy = y0 * h + (ndc[:, 1] + 1) / 2 * vh
        # the inverse of MeshView.to_display: widget y = height - 1 - display y (VTK's y points up)
        self._label_xy = np.c_[dx / dpr, self.height() - 1 - dy / dpr]
        self._label_ok = ok

    def _paint_labels(self, painter: QtGui.QPainter) -> None:
        if not self._labels_on or self._label_xy is None:
            return
        font = QtGui.QFont(self.font())
        font.setPixelSize(LABEL_PIXELS)
        font.setBold(True)
        painter.setFont(font)
        shadow, white = QtGui.QColor(0, 0, 0, 200), QtGui.QColor(255, 255, 255)
        for (x, y), ok, text in zip(self._label_xy, self._label_ok, self._label_texts):
            if not ok:
                continue
            at = QtCore.QPointF(x + 3.0, y - 3.0)          # beside the glyph, like VTK's labels
            painter.setPen(shadow)
            painter.drawText(at + QtCore.QPointF(1.0, 1.0), text)
            painter.setPen(white)
            painter.drawText(at, text)

    def paintEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._read_back()
        painter = QtGui.QPainter(self)
        try:
            if self._image is None:
                painter.fillRect(self.rect(), QtGui.QColor.fromRgbF(*self.plotter.background_color.float_rgb))
            else:
                painter.drawImage(QtCore.QRectF(self.rect()), self._image)
                self._paint_labels(painter)
        finally:
            painter.end()
        self.presented.emit()

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        if self._closed:
            return
        dpr = self.devicePixelRatioF()
        w, h = max(1, round(self.width() * dpr)), max(1, round(self.height() * dpr))
        self.rw.SetSize(w, h)
        self.iren.UpdateSize(w, h)
        if self.isVisible():
            self.draw()

    def showEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().showEvent(event)
        self.draw()            # renders were skipped while hidden: the last frame may be stale

    def close_canvas(self) -> bool:
        """Release the render window (idempotent); True when this call closed it."""
        if self._closed:
            return False
        self._closed = True
        _LIVE.discard(self)
        self.rw.RemoveAllObservers()
        _release(self.plotter, self.iren)
        # the last reference: the render window's destructor closes an X connection of its own,
        # which must happen while the display still exists (not at interpreter exit)
        self.rw = None
        return True

    # -- events -> VTK ----------------------------------------------------------
    def _event_info(self, pos, modifiers, repeat: int = 0) -> None:
        dpr = self.devicePixelRatioF()
        self.iren.SetEventInformation(round(pos.x() * dpr), round((self.height() - pos.y() - 1) * dpr),
                                      int(bool(modifiers & Qt.KeyboardModifier.ControlModifier)),
                                      int(bool(modifiers & Qt.KeyboardModifier.ShiftModifier)),
                                      "\0", repeat, None)
        self.iren.SetAltKey(int(bool(modifiers & Qt.KeyboardModifier.AltModifier)))

    _PRESS = {Qt.MouseButton.LeftButton: "LeftButtonPressEvent",
              Qt.MouseButton.MiddleButton: "MiddleButtonPressEvent",
              Qt.MouseButton.RightButton: "RightButtonPressEvent"}
    _RELEASE = {Qt.MouseButton.LeftButton: "LeftButtonReleaseEvent",
                Qt.MouseButton.MiddleButton: "MiddleButtonReleaseEvent",
                Qt.MouseButton.RightButton: "RightButtonReleaseEvent"}

    def mousePressEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.button() not in self._PRESS:
            return
        repeat = 1 if event.type() == QtCore.QEvent.Type.MouseButtonDblClick else 0
        self._event_info(event.position(), event.modifiers(), repeat)
        self._button = event.button()
        getattr(self.iren, self._PRESS[self._button])()

    mouseDoubleClickEvent = mousePressEvent

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self._button is None:
            return
        self._event_info(event.position(), event.modifiers())
        button, self._button = self._button, None
        getattr(self.iren, self._RELEASE[button])()

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._event_info(event.position(), event.modifiers())
        self.iren.MouseMoveEvent()

    def wheelEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._event_info(event.position(), event.modifiers())
        self._wheel += event.angleDelta().y()
        while abs(self._wheel) >= 120:
            if self._wheel > 0:
                self.iren.MouseWheelForwardEvent()
                self._wheel -= 120
            else:
                self.iren.MouseWheelBackwardEvent()
                self._wheel += 120

    def enterEvent(self, event) -> None:  # noqa: N802 - Qt API
        self.iren.EnterEvent()

    def leaveEvent(self, event) -> None:  # noqa: N802 - Qt API
        self.iren.LeaveEvent()


class GLCanvas:
    """pyvistaqt's ``QtInteractor`` (a ``QOpenGLWidget``) behind the canvas interface."""

    kind = "gl"

    def __init__(self, parent=None, *, multi_samples: int = 0) -> None:
        from pyvistaqt import QtInteractor

        self.plotter = QtInteractor(parent, auto_update=False, multi_samples=multi_samples, lighting="none")
        self.widget = self.plotter
        self.presented = self.plotter.frameSwapped      # after Qt composed and swapped the window
        self._closed = False

    def draw(self) -> None:
        if not self._closed:
            self.plotter._render()

    def frame(self) -> None:
        return None                      # read back through the render window instead

    # -- labels: VTK point labels ------------------------------------------------
    _label_poly = None
    _label_actor = None
    _labels_on = True

    def set_labels(self, points: np.ndarray | None, texts: list[str] | None = None) -> None:
        for name in [k for k in self.plotter.actors if k == "labels" or k.startswith("labels-")]:
            self.plotter.remove_actor(name, render=False)       # pyvista names them labels-labels
        self._label_poly = self._label_actor = None
        if points is None or not len(points):
            return
        self._label_poly = pv.PolyData(np.array(points, np.float64).reshape(-1, 3))
        self._label_poly.point_data["labels"] = np.array(list(texts or []))
        self._label_actor = self.plotter.add_point_labels(
            self._label_poly, "labels", name="labels", font_size=11, point_size=1, shape=None,
            always_visible=True, show_points=False, bold=True, reset_camera=False, pickable=False,
            text_color="white", render=False)
        self._label_actor.SetVisibility(self._labels_on)

    def move_labels(self, points: np.ndarray) -> None:
        if self._label_poly is not None:
            self._label_poly.points[:] = np.asarray(points, np.float64).reshape(-1, 3)
            self._label_poly.GetPoints().Modified()
            self._label_poly.Modified()

    def show_labels(self, on: bool) -> None:
        self._labels_on = bool(on)
        if self._label_actor is not None:
            self._label_actor.SetVisibility(self._labels_on)

    def labels(self) -> list[str]:
        return [] if self._label_poly is None else [str(t) for t in self._label_poly.point_data["labels"]]

    def label_positions(self) -> None:
        return None

    def close_canvas(self) -> bool:
        """Close the widget's render window (idempotent); True when this call closed it."""
        if self._closed:
            return False
        self._closed = True
        self.plotter.close()
        return True
