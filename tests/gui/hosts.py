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


def demo_from_files(window, demo, folder, correspondence: bool = True):
    """The creature demo's meshes written to ``folder`` (``src.obj``, ``tgt.obj``) and loaded from
    there, with its markers and, unless ``correspondence`` is False, its correspondence: a session
    a project can store.  Returns the window's state."""
    from dtviewer.core.meshio import write_obj

    scene, corr = demo
    write_obj(folder / "src.obj", scene.source.vertices, scene.source.faces)
    write_obj(folder / "tgt.obj", scene.target.vertices, scene.target.faces)
    st = window.state
    st.clear()
    window.load_source(folder / "src.obj")
    window.load_target(folder / "tgt.obj")
    st.set_markers(scene.markers)
    if correspondence:
        st.set_correspondence(corr)
    return st


def press(window, shortcut: str) -> None:
    """A real key press of ``shortcut`` (e.g. Ctrl+S) on the main window, made the active window first."""
    from PySide6 import QtGui
    from PySide6.QtTest import QTest

    window.activateWindow()
    window.raise_()
    for _ in range(200):
        if QtWidgets.QApplication.activeWindow() is window:
            break
        QTest.qWait(10)
    assert QtWidgets.QApplication.activeWindow() is window
    combo = QtGui.QKeySequence(shortcut)[0]
    QTest.keyClick(window, combo.key(), combo.keyboardModifiers())
    QtWidgets.QApplication.processEvents()
