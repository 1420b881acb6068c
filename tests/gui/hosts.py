"""Helpers of the GUI tests: mesh views in a shown top-level window (closed afterwards); the demo
opened with its correspondence solved."""

from __future__ import annotations

from contextlib import contextmanager

from PySide6 import QtWidgets


@contextmanager
def hosted(qapp, views, size, horizontal=False):
    """Put ``views`` side by side (or one above the other) in a shown window of ``size`` (w, h);
    on leaving, close every view and the window."""
    host = QtWidgets.QWidget()
    layout = (QtWidgets.QHBoxLayout if horizontal else QtWidgets.QVBoxLayout)(host)
    for v in views:
        layout.addWidget(v)
    host.resize(*size)
    host.show()
    qapp.processEvents()
    try:
        yield host
    finally:
        for v in views:
            v.close_view()
        host.close()
        host.deleteLater()
        qapp.processEvents()


def open_solved_demo(window, demo, precompute=True):
    """Open the creature demo in ``window`` with the ``demo`` fixture's correspondence, the
    timeline precomputing every frame unless ``precompute`` is False."""
    scene, corr = demo
    window.open_demo("creature")
    window.playback.precompute = precompute
    window.state.set_correspondence(corr)
    QtWidgets.QApplication.processEvents()
