"""Work started in one session never lands in the next.  A correspondence solve (or a rig build)
runs; File > Open project opens another project: the running work is cancelled at once, and what
it would still deliver is dropped.  Before, the previous session's solve finished into the opened
project -- current there when it had the same meshes and markers, out of date otherwise -- marked
it modified, and Save wrote that map as the project's own <name>.corr.npz."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from PySide6 import QtWidgets
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from test_rig_mode import _open, face  # noqa: F401 - the fixture

pytestmark = pytest.mark.gui


def hold(monkeypatch, module, name):
    """``module.name`` (a core generator) waits for the returned gate before its first step; the
    returned record says whether it started, ran to its end, or was closed between steps."""
    gate, record = threading.Event(), {"started": 0, "ended": 0, "closed": 0}
    real = getattr(module, name)

    def held(*args, **kwargs):
        record["started"] += 1
        gate.wait(30)
        try:
            result = yield from real(*args, **kwargs)
        except GeneratorExit:
            record["closed"] += 1
            raise
        record["ended"] += 1
        return result

    monkeypatch.setattr(module, name, held)
    return gate, record


def open_project(window, path, monkeypatch):
    """File > Open project, the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()


def project(path, scene, markers):
    path.write_text(json.dumps({
        "format": "dtviewer-project", "version": 5, "source": str(scene.source_path),
        "target": str(scene.target_path), "poses": [],
        "markers": [{"id": i, "source": int(s), "target": int(t), "name": ""} for i, (s, t) in enumerate(markers)]}))
    return path


@pytest.mark.parametrize("markers", ["same", "other"])
def test_a_solve_running_when_another_project_opens_never_lands_in_it(window, qtbot, demo, dialogs, tmp_path,
                                                                        monkeypatch, markers):
    from dtviewer.core import correspondence

    scene, corr = demo
    pairs = scene.markers.pairs if markers == "same" else scene.markers.pairs[:-2]
    B = project(tmp_path / "B.dtvproj", scene, pairs)
    window.open_demo("creature")
    st, panel = window.state, window.corr_panel
    gate, record = hold(monkeypatch, correspondence, "correspond_iter")
    try:
        QTest.mouseClick(panel.solve_button, Qt.MouseButton.LeftButton)
        qtbot.waitUntil(lambda: record["started"] == 1, timeout=10000)
        assert panel.running
        open_project(window, B, monkeypatch)
        assert st.project_path is not None and st.project_path.name == "B.dtvproj"
        # cancelled at once: the panel is idle, B has no correspondence and is unmodified
        assert not panel.running and panel.solve_button.isEnabled() and not panel.cancel_button.isEnabled()
        assert st.status("correspondence") == "none" and not st.dirty
    finally:
        gate.set()
    qtbot.waitUntil(lambda: record["closed"] == 1, timeout=30000)      # stopped between two steps
    qtbot.wait(200)
    assert record["ended"] == 0 and st.latest("correspondence") is None and not st.dirty
    assert window.windowTitle().startswith("dtviewer - B.dtvproj")
    # Save writes no map of the other session
    window.act["save_project"].trigger()
    assert json.loads(B.read_text())["correspondence"] is None and not (tmp_path / "B.corr.npz").exists()
    # a solve started in B lands in B, current
    QTest.mouseClick(panel.solve_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not panel.running and st.correspondence is not None, timeout=60000)
    assert record["started"] == 2 and record["ended"] == 1 and st.dirty
    if markers == "same":
        np.testing.assert_array_equal(st.correspondence.pairs, corr.pairs)


def test_a_rig_build_running_when_another_project_opens_never_lands_in_it(window, qtbot, face, dialogs,  # noqa: F811
                                                                         tmp_path, monkeypatch):
    from dtviewer.core import subspace

    scene = face["scene"]
    B = project(tmp_path / "B.dtvproj", scene, scene.markers.pairs)
    _open(window, face)
    st, panel = window.state, window.rig_panel
    gate, record = hold(monkeypatch, subspace, "build_target_rig_iter")
    try:
        window.build_rig(face["source_rig"])
        qtbot.waitUntil(lambda: record["started"] == 1, timeout=10000)
        open_project(window, B, monkeypatch)
        assert st.project_path.name == "B.dtvproj"
        assert not panel.building and not panel.cancel_button.isVisible() and panel.build_button.isEnabled()
        assert st.rig is None and not st.dirty
    finally:
        gate.set()
    qtbot.waitUntil(lambda: record["closed"] == 1, timeout=30000)
    qtbot.wait(200)
    assert record["ended"] == 0 and st.rig is None and not st.dirty and st.undo_stack.undo_text in ("", None)


def test_an_export_running_when_another_project_opens_is_cancelled(window, qtbot, demo, dialogs, tmp_path,
                                                                     monkeypatch):
    """The export holds the inputs of its click, and its files are the previous session's: opening
    a project cancels it as its Cancel button does, and its end is said truly (nothing written)."""
    from dtviewer.app import export_dialog
    from test_export_dialog import dialog_for, open_solved_demo

    reached, release = threading.Event(), threading.Event()
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", str(10**9))
    real = export_dialog.export_transfer_iter

    def held(*a, **k):              # the worker waits after the export's first item
        work = real(*a, **k)
        yield next(work)
        reached.set()
        release.wait(60)
        return (yield from work)

    monkeypatch.setattr(export_dialog, "export_transfer_iter", held)
    open_solved_demo(window, demo)
    scene = demo[0]
    B = project(tmp_path / "B.dtvproj", scene, scene.markers.pairs)
    out = tmp_path / "made" / "export"
    d = dialog_for(window, out, first=1, last=4, extras=False)
    try:
        d.export_button.click()
        qtbot.waitUntil(reached.is_set, timeout=60000)
        open_project(window, B, monkeypatch)
        assert window.state.project_path.name == "B.dtvproj"
        release.set()                   # the export goes on: cancelled, or it would write its 5 files
        d.wait(60000)
        assert d.outcome == "cancelled", d.status.text()
        assert d.status.text() == "cancelled: nothing was written (the folder is as it was)"
        assert not out.exists() and not d.exporter.busy
    finally:
        release.set()
        d.close()
