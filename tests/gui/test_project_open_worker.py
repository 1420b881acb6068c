"""Opening a project reads its files on a worker (the viewer's LatestJob policy), its progress and a
Cancel button in the status bar: it read every mesh, pose, correspondence and rig file on the GUI
thread, which froze the window for seconds on big meshes.  Until the files are read the window's
session stays whole and current (nothing of the project is shown); a Cancel leaves it as it was;
an edit made meanwhile is not replaced without asking."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from PySide6 import QtCore, QtWidgets

from dtviewer.core.meshio import write_obj
from meshes import gidx, sym_grid
from test_editing import click, pixel, settle

pytestmark = pytest.mark.gui


@pytest.fixture
def held_reads(monkeypatch, grids_and_project):
    """Every mesh read from now on (the grids loaded) as (triangles, on the GUI thread?); a read on a
    worker waits for ``gate``."""
    from dtviewer.core import meshio

    gate, reads, real = threading.Event(), [], meshio.load_mesh
    waiting = threading.Event()

    def load_mesh(*a, **k):
        on_gui = threading.current_thread() is threading.main_thread()
        if not on_gui:
            waiting.set()
            gate.wait(60)
        mesh = real(*a, **k)
        reads.append((mesh.n_faces, on_gui))
        return mesh

    monkeypatch.setattr(meshio, "load_mesh", load_mesh)
    return gate, waiting, reads


def in_turn(steps):
    """Run each ``(ready, act)`` of ``steps`` in turn from a timer (the test itself waits inside the
    window's open, which keeps the event loop turning)."""
    left = list(steps)

    def look():
        if left and left[0][0]():
            left.pop(0)[1]()

    timer = QtCore.QTimer()
    timer.timeout.connect(look)
    timer.start(30)
    return timer, left


@pytest.fixture
def grids_and_project(window, tmp_path, demo):
    """The creature demo saved as a project; the window then holds two grids of its own (from files)."""
    window.open_demo("creature")
    project = tmp_path / "creature.dtvproj"
    window.save_project(project)
    for name, mesh in (("grid-src.obj", sym_grid(8, 6)), ("grid-tgt.obj", sym_grid(10, 4, scale=1.5))):
        write_obj(tmp_path / name, mesh.vertices, mesh.faces)
    window.state.clear()
    window.load_source(tmp_path / "grid-src.obj")
    window.load_target(tmp_path / "grid-tgt.obj")
    for view in window.views.values():
        view.plotter.view_xy()
    settle()
    window.errors.clear()
    return project, demo[0]


def test_the_files_are_read_on_a_worker_and_cancel_leaves_the_window_as_it_was(window, qtbot, dialogs, held_reads,
                                                                             grids_and_project):
    gate, waiting, reads = held_reads
    project, scene = grids_and_project
    st = window.state
    grids, title = (st.source, st.target), window.windowTitle()
    bar = window._reading_bar(None)
    seen = {}

    def while_reading():
        seen["status"] = window.statusBar().currentMessage()
        seen["shown"] = (st.source, st.target, st.project_path, window.windowTitle(), bar.isVisible())
        qtbot.mouseClick(bar.cancel, QtCore.Qt.MouseButton.LeftButton)
        gate.set()

    def reading():                # the worker waits in the source's read, and its progress was delivered
        return waiting.is_set() and window.statusBar().currentMessage().startswith("opening creature.dtvproj: ")

    timer, left = in_turn([(reading, while_reading)])
    try:
        window.open_project(project)
    finally:
        gate.set()
        timer.stop()
    assert left == []
    assert seen["status"] == f"opening creature.dtvproj: reading the source ({Path(scene.source.path).name}) ..."
    assert seen["shown"] == (*grids, None, title, True)        # the session as it was, a Cancel at hand
    qtbot.waitUntil(lambda: len(reads) == 1, timeout=30000)   # the read the Cancel dropped ends by itself
    assert reads == [(scene.source.n_faces, False)]            # on a worker; the target never read
    assert (st.source, st.target) == grids and st.project_path is None and window.windowTitle() == title
    assert window.statusBar().currentMessage() == ("opening creature.dtvproj was cancelled: nothing of it was "
                                                   "loaded, the window is as it was")
    assert not bar.isVisible() and window.errors == [] and dialogs.questions == []
    # opened again, to its end: every file read on the worker, the project the session
    gate.set()
    window.open_project(project)
    assert reads[1:] == [(scene.source.n_faces, False), (scene.target.n_faces, False)]
    assert st.project_path == project and st.source.n_faces == scene.source.n_faces
    assert [(m.source, m.target) for m in st.markers] == [tuple(p) for p in scene.markers.pairs.tolist()]
    assert len(st.poses) == len(scene.poses) and not st.dirty and not bar.isVisible()


def _edit_while_reading(window, qtbot, dialogs, held_reads, grids_and_project, answer):
    gate, waiting, reads = held_reads
    project, scene = grids_and_project
    st = window.state
    dialogs.answer = answer
    left_view, right_view = window.left, window.right

    def edit():                                   # the user goes on meanwhile: a marker, two real clicks
        click(qtbot, left_view, pixel(left_view, gidx(2, 2, 6)))
        click(qtbot, right_view, pixel(right_view, gidx(3, 1, 4)))
        gate.set()

    timer, left = in_turn([(waiting.is_set, edit)])
    try:
        window.open_project(project)
    finally:
        gate.set()
        timer.stop()
    assert left == [] and all(not on_gui for _, on_gui in reads)
    return project, scene


QUESTION = ("While creature.dtvproj was being read, you edited the markers. Opening it replaces the session, and "
            "those edits with it. Save them first?")


def test_cancel_keeps_an_edit_made_while_the_project_was_read(window, qtbot, dialogs, held_reads, grids_and_project):
    project, _ = _edit_while_reading(window, qtbot, dialogs, held_reads, grids_and_project,
                                     QtWidgets.QMessageBox.StandardButton.Cancel)
    st = window.state
    assert dialogs.questions == [QUESTION]
    assert [(m.source, m.target) for m in st.markers] == [(gidx(2, 2, 6), gidx(3, 1, 4))]
    assert st.source.name == "grid-src" and st.project_path is None and st.dirty
    assert window.statusBar().currentMessage() == (
        "creature.dtvproj was not opened (you edited the markers while it was read): your edits are kept; open it "
        "again to replace them")


def test_discard_opens_the_project_over_that_edit(window, qtbot, dialogs, held_reads, grids_and_project):
    project, scene = _edit_while_reading(window, qtbot, dialogs, held_reads, grids_and_project,
                                         QtWidgets.QMessageBox.StandardButton.Discard)
    st = window.state
    assert dialogs.questions == [QUESTION]
    assert st.project_path == project and not st.dirty
    assert [(m.source, m.target) for m in st.markers] == [tuple(p) for p in scene.markers.pairs.tolist()]


def test_the_demo_opened_while_the_project_is_read_stops_the_read(window, qtbot, dialogs, held_reads,
                                                                  grids_and_project):
    """Another session opened meanwhile (the demo) wins: nothing of the project lands after it, and the
    read's progress bar and Cancel go with it."""
    gate, waiting, reads = held_reads
    project, scene = grids_and_project
    st = window.state
    bar = window._reading_bar(None)

    def open_demo():
        window.open_demo("creature")            # the user opens the demo meanwhile (File > Open demo)
        gate.set()

    timer, left = in_turn([(waiting.is_set, open_demo)])
    try:
        window.open_project(project)
    finally:
        gate.set()
        timer.stop()
    qtbot.waitUntil(lambda: not window._off_thread.busy, timeout=20000)
    QtWidgets.QApplication.processEvents()
    assert left == [] and st.project_path is None and not bar.isVisible()
    assert st.source.n_faces == scene.source.n_faces and len(st.markers) == len(scene.markers)
    assert window.statusBar().currentMessage().startswith("demo 'creature': 27 preset markers.")
    assert window.errors == [] and dialogs.questions == []


def test_cancel_during_a_long_read_acts_at_once_and_leaves_the_document_exactly_as_it_was(
        window, qtbot, dialogs, held_reads, grids_and_project):
    """A big file is one read: a Cancel clicked while it runs ends the open at once (it waited for
    the read to end), the document exactly as it was and usable; the read, when it ends, lands nothing."""
    gate, waiting, reads = held_reads
    project, scene = grids_and_project
    st = window.state
    st.add_marker(gidx(2, 2, 6), gidx(3, 1, 4), "before")      # a document with an edit to keep
    window.state.set_transfer_settings(unmatched_weight=0.5)

    def document():
        return (st.source, st.target, st.poses, [(m.id, m.source, m.target, m.name) for m in st.markers],
                list(st.pins), st.transfer_settings, st.correspondence_params, st.project_path, st.view.to_dict(),
                st.undo_stack.undo_text, st.undo_stack.can_redo, st.dirty, st.session_id, window.windowTitle())

    before = document()
    bar = window._reading_bar(None)
    seen = {}

    def cancel():                              # the worker is inside the source's read, held there
        qtbot.mouseClick(bar.cancel, QtCore.Qt.MouseButton.LeftButton)
        seen["clicked"] = True

    def reading():
        return waiting.is_set() and bar.isVisible()

    timer, left = in_turn([(reading, cancel)])
    try:
        window.open_project(project)           # returns while the read is still held
        assert seen.get("clicked") and not gate.is_set() and reads == []
        assert document() == before
        assert window.statusBar().currentMessage() == ("opening creature.dtvproj was cancelled: nothing of it "
                                                       "was loaded, the window is as it was")
        assert not bar.isVisible() and window.errors == [] and dialogs.questions == []
        window.undo()                          # usable: the edits undo and redo as before
        assert [m.name for m in st.markers] == ["before"] and st.transfer_settings.unmatched_weight != 0.5
        window.redo()
        assert document()[:12] == before[:12]
    finally:
        gate.set()
        timer.stop()
    job = window._off_thread.job
    qtbot.waitUntil(lambda: len(reads) == 1, timeout=30000)   # the held read ends ...
    for _ in range(20):
        QtWidgets.QApplication.processEvents()
        qtbot.wait(20)
    assert document()[:12] == before[:12] and job is None       # ... and nothing of it lands
