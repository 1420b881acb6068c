"""A big target keeps the GUI thread free: the mesh is read on a worker, and the closed-surface test
(``is_closed_outward``: a sort of every edge, 1-2 s at 700,000 triangles) runs once per mesh, on a
worker for a big one.  It ran on the GUI thread on every refresh of the Correspondence panel: when
a solve landed, when the fit distances arrived, on every marker edit and undo."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6 import QtWidgets

from meshes import subdivide


class Corr:
    """A correspondence made for the current inputs (no hashes): pairs, the deformed source, a report
    whose verdict depends on whether both meshes are closed (a third of the target not reached)."""

    def __init__(self, source):
        self.pairs = np.stack([np.arange(source.n_faces)] * 2, axis=1)
        self.deformed = source.vertices.copy()
        self.report = {"pairs": source.n_faces, "source_coverage": 1.0, "target_coverage": 0.66,
                       "p95_distance_pct": 0.1, "flipped": 0, "source_unmatched": 0.0, "target_unmatched": 0.34,
                       "source_unmatched_regions": [], "target_unmatched_regions": []}


@pytest.fixture
def watched(monkeypatch):
    """Every closed-surface test and every mesh read: (triangles, on the GUI thread?)."""
    from dtviewer.core import meshio

    calls = {"closed": [], "read": []}
    closed, read = meshio.is_closed_outward, meshio.load_mesh

    def is_closed_outward(V, F, *a, **k):
        calls["closed"].append((len(F), threading.current_thread() is threading.main_thread()))
        return closed(V, F, *a, **k)

    def load_mesh(*a, **k):
        mesh = read(*a, **k)
        calls["read"].append((mesh.n_faces, threading.current_thread() is threading.main_thread()))
        return mesh

    monkeypatch.setattr(meshio, "is_closed_outward", is_closed_outward)
    monkeypatch.setattr(meshio, "load_mesh", load_mesh)
    return calls


def test_a_big_target_is_read_and_tested_off_the_gui_thread_once(window, qtbot, dialogs, demo, tmp_path, watched):
    from dtviewer.app.mesh_facts import MeshFacts, known_closed
    from dtviewer.core.meshio import write_obj
    from dtviewer.core.quality import verdict

    scene, _ = demo
    V, F = subdivide(scene.target.vertices, scene.target.faces, 4)     # 131,136 triangles
    write_obj(tmp_path / "big.obj", V, F)
    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    small = st.source.n_faces
    window.load_target(tmp_path / "big.obj")
    big = st.target
    assert big.n_faces == len(F) == 131136
    assert watched["read"] == [(len(F), False)]                         # read on a worker
    # the closed-surface test of the big target runs on a worker, once
    facts = MeshFacts.of(st)
    qtbot.waitUntil(lambda: known_closed(big) is not None and not facts.job.busy, timeout=60000)
    QtWidgets.QApplication.processEvents()
    assert known_closed(big) is True
    assert [c for c in watched["closed"] if c[0] == len(F)] == [(len(F), False)]
    assert window.right.closed_surface() and window.right.culling()      # the view's back faces follow it
    st.set_markers(scene.markers)
    corr = Corr(st.source)
    st.set_correspondence(corr)
    QtWidgets.QApplication.processEvents()
    level, text = verdict(corr.report, small, None, whole_target=True)
    assert level == "poor" and text != verdict(corr.report, small, None, whole_target=False)[1]
    assert panel.verdict.text() == text[0].upper() + text[1:]
    # the refreshes that ran the test each time: the fit distances arriving, marker edits, undo, redo
    qtbot.waitUntil(lambda: st.result("distances") is not None, timeout=60000)
    QtWidgets.QApplication.processEvents()
    regions = st.result("distances").value.regions
    text = verdict(corr.report, small, regions, whole_target=True)[1]
    assert panel.verdict.text() == text[0].upper() + text[1:]
    stale = "out of date: " + verdict(corr.report, small, None, whole_target=True)[1]
    for _ in range(3):
        m = st.markers[0]
        st.move_marker(m.id, "target", m.target + 1)
        QtWidgets.QApplication.processEvents()
        assert st.status("correspondence") == "stale" and panel.verdict.text() == stale
        st.undo()
        QtWidgets.QApplication.processEvents()
        assert st.status("correspondence") == "current" and panel.verdict.text() == text[0].upper() + text[1:]
        st.redo()
        st.undo()
    panel.refresh()
    QtWidgets.QApplication.processEvents()
    # once per mesh in all: the big one on a worker, the small source (4,544 triangles) where asked
    assert [c for c in watched["closed"] if c[0] == len(F)] == [(len(F), False)]
    assert [c[0] for c in watched["closed"]].count(small) <= 1
    assert all(not on_gui for n, on_gui in watched["closed"] if n == len(F))


def test_the_verdict_waits_for_the_closed_surface_test_it_depends_on(window, qtbot, dialogs, demo, tmp_path,
                                                                    watched, monkeypatch):
    """Until a big mesh's test is known the verdict claims nothing it depends on; then it is shown."""
    from dtviewer.app import mesh_facts
    from dtviewer.core.meshio import write_obj
    from dtviewer.core.quality import verdict

    scene, _ = demo
    V, F = subdivide(scene.target.vertices, scene.target.faces, 4)
    write_obj(tmp_path / "big.obj", V, F)
    gate = threading.Event()
    real = mesh_facts.closed_outward

    def held(mesh):
        if mesh.n_faces >= mesh_facts.INLINE_BELOW:      # the worker's (the small source's is asked inline)
            gate.wait(60)
        return real(mesh)

    monkeypatch.setattr(mesh_facts, "closed_outward", held)
    try:
        window.open_demo("creature")
        st, panel = window.state, window.corr_panel
        window.load_target(tmp_path / "big.obj")
        st.set_markers(scene.markers)
        corr = Corr(st.source)
        st.set_correspondence(corr)
        QtWidgets.QApplication.processEvents()
        assert mesh_facts.known_closed(st.target) is None
        assert panel.verdict.text() == "judging the fit: are both meshes closed surfaces? ..."
    finally:
        gate.set()
    qtbot.waitUntil(lambda: mesh_facts.known_closed(st.target) is not None, timeout=60000)
    qtbot.waitUntil(lambda: not mesh_facts.MeshFacts.of(st).job.busy, timeout=60000)
    QtWidgets.QApplication.processEvents()
    level, text = verdict(corr.report, st.source.n_faces, None, whole_target=True)
    assert panel.verdict.text() == text[0].upper() + text[1:]
    assert [c for c in watched["closed"] if c[0] == len(F)] == [(len(F), False)]


def test_a_correspondence_file_is_read_off_the_gui_thread(window, qtbot, dialogs, demo, tmp_path, monkeypatch):
    import dtviewer.core.correspondence as correspondence

    real, seen = correspondence.load_correspondence, []

    def load_correspondence(*a, **k):
        seen.append(threading.current_thread() is threading.main_thread())
        return real(*a, **k)

    monkeypatch.setattr(correspondence, "load_correspondence", load_correspondence)
    demo[1].save(tmp_path / "creature.corr.npz")
    window.open_demo("creature")
    st = window.state
    window.load_correspondence(tmp_path / "creature.corr.npz")
    assert seen == [False]
    assert st.status("correspondence") == "current" and np.array_equal(st.correspondence.pairs, demo[1].pairs)
    assert window.statusBar().currentMessage().startswith(f"correspondence loaded: {len(demo[1].pairs)} triangle pairs")
