"""GUI fixtures: one real main window per test module (under Xvfb), dialogs captured."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _state_dir(tmp_path_factory):
    """Autosave and recent files of the GUI tests go to a temporary folder."""
    import os

    folder = tmp_path_factory.mktemp("dtviewer-state")
    old = os.environ.get("DTVIEWER_STATE_DIR")
    os.environ["DTVIEWER_STATE_DIR"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("DTVIEWER_STATE_DIR", None)
    else:
        os.environ["DTVIEWER_STATE_DIR"] = old


@pytest.fixture(scope="session", autouse=True)
def _release_x_resources():
    """Delete every window and close every VTK render window while the X server still runs.
    pytest-xvfb stops the server before the interpreter exits; a render window destroyed after
    that closes its X connection on a dead server, and Xlib ends the process with status 1."""
    yield
    import pyvista as pv
    from PySide6 import QtCore, QtWidgets

    from dtviewer.app import canvas

    app = QtWidgets.QApplication.instance()
    if app is not None:
        for widget in app.topLevelWidgets():
            widget.close()
            widget.deleteLater()
        app.sendPostedEvents(None, QtCore.QEvent.Type.DeferredDelete)
        app.processEvents()
    canvas.close_all()
    pv.close_all()


#: seconds a modal dialog may stay open before the watchdog closes it and fails the test
MODAL_LIMIT = 60.0


@pytest.fixture(autouse=True)
def _no_stuck_modal_dialog(request):
    """A modal dialog no test answers (opened with ``exec()``: e.g. a question a change added to a
    save path a test takes) would hang the whole run; closed after :data:`MODAL_LIMIT` seconds and
    the test failed, naming it (:class:`modal_watch.ModalWatch`)."""
    if "qapp" not in request.fixturenames and "qtbot" not in request.fixturenames \
            and "window" not in request.fixturenames:
        yield
        return
    from modal_watch import ModalWatch

    request.getfixturevalue("qapp")           # the timer needs the application
    watch = ModalWatch(MODAL_LIMIT)
    yield
    watch.stop()
    if watch.stuck:
        pytest.fail("a modal dialog stayed open %g s with no one to answer it (closed by the test watchdog): %s"
                    % (MODAL_LIMIT, "; ".join(f"{title!r}: {text!r}" for title, text in watch.stuck)))


@pytest.fixture(autouse=True)
def _no_held_modifiers(request):
    """Each test starts with no modifier key held.  A synthesized key click with modifiers (Ctrl+Z,
    Ctrl+Shift+Z) leaves them in Qt's record of the keyboard, as no release of the modifier keys
    themselves follows; a later test's selectRow() then extends a selection that does not exist
    and selects nothing (the panels test failed after the rig-mode tests)."""
    if "qapp" not in request.fixturenames and "qtbot" not in request.fixturenames \
            and "window" not in request.fixturenames:
        yield
        return
    from PySide6 import QtCore, QtWidgets
    from PySide6.QtTest import QTest

    app = QtWidgets.QApplication.instance()
    if app is not None and app.keyboardModifiers() != QtCore.Qt.KeyboardModifier.NoModifier:
        probe = QtWidgets.QWidget()
        probe.show()
        for key in (QtCore.Qt.Key.Key_Shift, QtCore.Qt.Key.Key_Control, QtCore.Qt.Key.Key_Alt,
                    QtCore.Qt.Key.Key_Meta):
            QTest.keyRelease(probe, key, QtCore.Qt.KeyboardModifier.NoModifier)
        probe.close()
        probe.deleteLater()
        app.processEvents()
        assert app.keyboardModifiers() == QtCore.Qt.KeyboardModifier.NoModifier
    yield


@pytest.fixture
def dialogs(monkeypatch):
    """Record QMessageBox calls instead of blocking; ``dialogs.answer`` is what question() returns."""
    from PySide6 import QtWidgets

    class Recorder:
        def __init__(self):
            self.warnings: list[tuple[str, str]] = []
            self.questions: list[str] = []
            self.answer = QtWidgets.QMessageBox.StandardButton.Yes

    rec = Recorder()

    def warning(parent, title, text, *a, **k):
        rec.warnings.append((title, text))
        return QtWidgets.QMessageBox.StandardButton.Ok

    def question(parent, title, text, *a, **k):
        rec.questions.append(text)
        return rec.answer

    monkeypatch.setattr(QtWidgets.QMessageBox, "warning", staticmethod(warning))
    monkeypatch.setattr(QtWidgets.QMessageBox, "question", staticmethod(question))
    monkeypatch.setattr(QtWidgets.QMessageBox, "information", staticmethod(warning))
    return rec


def settle_window(win, qapp, timeout: float = 10.0) -> None:
    """Until the shown window is exposed and each view's render window has its widget's size:
    a test that projects a vertex to a pixel before a late resize (the X server's configure
    events come when they come on a loaded machine) would click where the vertex no longer is."""
    import time

    from PySide6 import QtTest

    QtTest.QTest.qWaitForWindowExposed(win, int(timeout * 1000))
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        qapp.processEvents()
        sizes = [(v.plotter.render_window.GetSize(), v.widget.size(), v.widget.devicePixelRatioF())
                 for v in (win.left, win.right)]
        if all(tuple(rw) == (round(s.width() * r), round(s.height() * r)) for rw, s, r in sizes):
            return
        time.sleep(0.01)


@pytest.fixture(scope="module")
def window(qapp, tmp_path_factory):
    """A shown MainWindow, reused by the tests of one module (state cleared before each use)."""
    from dtviewer.app.main_window import MainWindow

    win = MainWindow(state_dir=tmp_path_factory.mktemp("win-state"))
    win.ask_on_close = False
    win.resize(1400, 820)          # the default size (tests click projected vertices)
    win.show()
    qapp.processEvents()
    settle_window(win, qapp)
    yield win
    win.shutdown()
    win.close()
    qapp.processEvents()



@pytest.fixture(scope="session")
def demo():
    """The creature demo and its correspondence with the preset markers (solved once)."""
    from dtviewer.core.correspondence import correspond
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    return scene, correspond(scene.source, scene.target, scene.markers)


@pytest.fixture(scope="session")
def reference_frames(demo):
    """The core's transfer of every demo pose (built independently of the GUI)."""
    import numpy as np

    from dtviewer.core.transfer import Transfer

    scene, corr = demo
    T = Transfer(scene.target, corr.pairs, source=scene.source)
    return np.stack([T.pose(P) for P in scene.poses.vertices])
