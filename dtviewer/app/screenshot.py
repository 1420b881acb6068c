"""Screenshots of the whole window (``--screenshot``, File > Save screenshot)."""

from __future__ import annotations

import os
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from .views import numpy_to_qimage


def grab_image(window) -> QtGui.QImage:
    """The whole window as an image. An image canvas paints its frame and labels as any widget
    does; a GL canvas's frame is read back from its render window and painted in."""
    window.render_all()
    pixmap = window.grab()
    image = pixmap.toImage().convertToFormat(QtGui.QImage.Format.Format_RGB888)
    ratio = pixmap.devicePixelRatio()
    painter = QtGui.QPainter(image)
    try:
        for view in window.views.values():
            if view.canvas.kind != "gl":
                continue
            arr = view.image()
            top_left = view.widget.mapTo(window, QtCore.QPoint(0, 0))
            target = QtCore.QRectF(top_left.x() * ratio, top_left.y() * ratio,
                                   view.widget.width() * ratio, view.widget.height() * ratio)
            painter.drawImage(target, numpy_to_qimage(arr))
    finally:
        painter.end()
    return image


def save_screenshot(window, path) -> Path:
    """Write the window as a PNG at ``path`` (atomically: a temporary file, then a rename). A place
    that cannot be written raises the one-line user error naming the file."""
    from dtviewer.core.errors import DtviewerError

    path = Path(path)
    image = grab_image(window)
    fix = "choose a folder you can write to"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DtviewerError(f"{path}: cannot create its folder ({exc.strerror or exc}); {fix}.") from None
    tmp = path.with_name(f".{path.name}.part.png")
    try:
        if not image.save(str(tmp), "PNG"):
            raise DtviewerError(f"{path}: the screenshot cannot be written there; {fix}.")
        try:
            os.replace(tmp, path)
        except OSError as exc:
            raise DtviewerError(f"{path}: the screenshot cannot be written there ({exc.strerror or exc}); "
                                f"{fix}.") from None
    except BaseException:
        tmp.unlink(missing_ok=True)   # never leave the temporary file behind
        raise
    return path


def wait_rendered(app: QtWidgets.QApplication, passes: int = 3) -> None:
    for _ in range(passes):
        app.processEvents()
