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
- ``overlay``: the view's 2-D layer (:class:`dtviewer.app.overlay.Overlay`: labels without
  overlaps, hover and drag marks, the colour bar), painted with Qt over each frame with that
  frame's camera. Text is the costliest thing VTK draws under software OpenGL (107 labels added
  about 20 ms to a frame); Qt paints them in about 1 ms. ``refresh_overlay()`` repaints the
  overlay alone, without rendering the 3-D scene again (a hover, a label appearing);
- ``set_labels(points, texts, rank, emphasis)`` / ``move_labels(points)`` / ``show_labels(on)`` /
  ``labels()``: the overlay's labels;
- ``presented``: a signal emitted when a new frame has been painted on screen (benchmarks);
- ``interactor_style()``: the VTK interactor style moving the camera (its ``Start/EndInteractionEvent``
  tell a view when the camera is being dragged: big meshes draw their proxy meanwhile).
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

from .overlay import Overlay

KINDS = ("image", "gl")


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


def camera_projection(renderer, w: int, h: int) -> tuple[np.ndarray, tuple]:
    """``(matrix (4, 4), viewport)`` of ``renderer`` in a ``w x h`` render window: world -> clip
    coordinates with its active camera, and its viewport (x0, y0, width, height) in device pixels."""
    x0, y0, x1, y1 = renderer.GetViewport()
    vw, vh = (x1 - x0) * w, (y1 - y0) * h
    m = renderer.GetActiveCamera().GetCompositeProjectionTransformMatrix(vw / max(vh, 1.0), -1, 1)
    return np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)]), (x0 * w, y0 * h, vw, vh)


class _Labels:
    """The label calls of a canvas, forwarded to its :class:`~dtviewer.app.overlay.Overlay`."""

    overlay: Overlay

    def set_labels(self, points, texts=None, rank=None, emphasis=None) -> None:
        """Text ``texts[i]`` at world point ``points[i]`` (``(k, 3)``), placed without overlaps
        (``rank``: order, ``emphasis``: boxed); None removes them. Shown from the next paint on."""
        self.overlay.set_labels(points, texts, rank, emphasis)

    def move_labels(self, points: np.ndarray) -> None:
        """New anchor points for the current labels (same count), e.g. when a pose moves them."""
        self.overlay.move_labels(points)

    def show_labels(self, on: bool) -> None:
        self.overlay.labels_on = bool(on)

    def labels(self) -> list[str]:
        """The label texts set (drawn when shown and not hidden or crowded out)."""
        return list(self.overlay.label_texts)

    def label_positions(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Widget pixels ``(k, 2)`` of the labels' points in the last frame and which were drawn
        ``(k,)`` in the last paint."""
        ov = self.overlay
        if not ov.ready or ov.label_points is None:
            return None
        xy, _ = ov.project(ov.label_points)
        drawn = np.zeros(len(xy), bool)
        drawn[[i for i, _ in ov.drawn]] = True
        return xy, drawn


def make_canvas(kind: str | None, parent: QtWidgets.QWidget, *, multi_samples: int = 0):
    """A canvas of ``kind`` (``image`` or ``gl``; None: ``$DTVIEWER_CANVAS`` or ``image``)."""
    kind = default_kind() if kind is None else kind
    if kind == "image":
        return ImageCanvas(parent, multi_samples=multi_samples)
    if kind == "gl":
        return GLCanvas(parent, multi_samples=multi_samples)
    raise DtviewerError(f"canvas {kind!r}: use one of {', '.join(KINDS)}")


class ImageCanvas(_Labels, QtWidgets.QWidget):
    """An off-screen pyvista plotter presented as an image, with VTK's trackball camera.

    Mouse and wheel events are forwarded to a ``vtkGenericRenderWindowInteractor``, so the camera
    behaves as in any VTK window (left drag rotates, middle or Shift+left pans, right drag or wheel
    zooms). Keys are not forwarded: they belong to the application's shortcuts. A press reaches
    VTK with the first move after it (at the press's position), so a click that never moves starts
    no camera interaction and renders no frame.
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
        self._pressed_at = None        # (position, modifiers, repeat) of a press not given to VTK yet
        self._wheel = 0
        self._closed = False
        self.overlay = Overlay(self)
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

    def interactor_style(self):
        return self.iren.GetInteractorStyle()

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
        renders. The overlay is placed with this frame's camera."""
        w, h = self.rw.GetSize()
        if w < 1 or h < 1:
            return
        self._fresh = (w, h)
        matrix, viewport = camera_projection(self.plotter.renderer, w, h)
        self.overlay.set_projection(matrix, viewport, self.devicePixelRatioF(), self.height())
        self.update()

    def refresh_overlay(self) -> None:
        """Repaint the overlay over the last frame (no new render)."""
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

    def paintEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._read_back()
        painter = QtGui.QPainter(self)
        try:
            if self._image is None:
                painter.fillRect(self.rect(), QtGui.QColor.fromRgbF(*self.plotter.background_color.float_rgb))
            else:
                painter.drawImage(QtCore.QRectF(self.rect()), self._image)
                self.overlay.paint(painter)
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
        self._button = event.button()
        # VTK gets the press with the first move: a click that never moves is no camera
        # interaction (VTK would render a frame for its end, a full frame of a big mesh)
        self._pressed_at = (QtCore.QPointF(event.position()), event.modifiers(), repeat)

    mouseDoubleClickEvent = mousePressEvent

    def _forward_press(self) -> None:
        if self._pressed_at is not None and self._button is not None:
            pos, modifiers, repeat = self._pressed_at
            self._pressed_at = None
            self._event_info(pos, modifiers, repeat)
            getattr(self.iren, self._PRESS[self._button])()

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self._button is None:
            return
        button, self._button = self._button, None
        if self._pressed_at is not None:
            self._pressed_at = None          # a click: VTK never saw its press
            return
        self._event_info(event.position(), event.modifiers())
        getattr(self.iren, self._RELEASE[button])()

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._forward_press()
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


class _OverlayWidget(QtWidgets.QWidget):
    """A transparent child of the GL widget that paints its overlay (mouse events pass through)."""

    def __init__(self, parent, overlay_owner) -> None:
        super().__init__(parent)
        self.owner = overlay_owner
        self.setAttribute(Qt.WidgetAttribute.WA_TransparentForMouseEvents)
        self.setAttribute(Qt.WidgetAttribute.WA_NoSystemBackground)
        self.setAttribute(Qt.WidgetAttribute.WA_TranslucentBackground)
        self.setGeometry(parent.rect())
        parent.installEventFilter(self)

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt API
        if event.type() == QtCore.QEvent.Type.Resize:
            self.setGeometry(obj.rect())
        return False

    def paintEvent(self, event) -> None:  # noqa: N802 - Qt API
        painter = QtGui.QPainter(self)
        try:
            self.owner.overlay.paint(painter)
        finally:
            painter.end()


class GLCanvas(_Labels):
    """pyvistaqt's ``QtInteractor`` (a ``QOpenGLWidget``) behind the canvas interface; the overlay is
    a transparent child widget over it."""

    kind = "gl"

    def __init__(self, parent=None, *, multi_samples: int = 0) -> None:
        from pyvistaqt import QtInteractor

        self.plotter = QtInteractor(parent, auto_update=False, multi_samples=multi_samples, lighting="none")
        self.widget = self.plotter
        self.presented = self.plotter.frameSwapped      # after Qt composed and swapped the window
        self._closed = False
        self.overlay = Overlay(self.widget)
        self._overlay_widget = _OverlayWidget(self.widget, self)
        self.plotter.render_window.AddObserver("EndEvent", self._frame_done)

    def _frame_done(self, *_) -> None:
        w, h = self.plotter.render_window.GetSize()
        if w < 1 or h < 1:
            return
        matrix, viewport = camera_projection(self.plotter.renderer, w, h)
        self.overlay.set_projection(matrix, viewport, self.widget.devicePixelRatioF(), self.widget.height())
        self._overlay_widget.update()

    def refresh_overlay(self) -> None:
        self._overlay_widget.update()

    def interactor_style(self):
        iren = getattr(self.plotter, "iren", None)
        return iren.interactor.GetInteractorStyle() if iren is not None else None

    def draw(self) -> None:
        if not self._closed:
            self.plotter._render()

    def frame(self) -> None:
        return None                      # read back through the render window instead

    def close_canvas(self) -> bool:
        """Close the widget's render window (idempotent); True when this call closed it."""
        if self._closed:
            return False
        self._closed = True
        self.plotter.close()
        return True
