"""Panels on a bare document model: no window, no canvas (a stub stands in for the target view)."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore

from dtviewer.app.state import AppState
from meshes import grid
from dtviewer.core.meshio import Mesh

pytestmark = pytest.mark.gui


class StubView(QtCore.QObject):
    """What the playback controller needs of a view: somewhere to put the points, and the
    interaction proxy's signal and slot (a small mesh: no proxy, so no preview)."""

    proxy_ready = QtCore.Signal()

    def __init__(self):
        super().__init__()
        self.points = []
        self.proxy = None

    def set_points(self, X, normals=None):
        self.points.append(np.asarray(X))


class FakeCorr:
    def __init__(self, n_faces, vertices):
        self.pairs = np.stack([np.arange(n_faces)] * 2, axis=1)
        self.deformed = vertices
        self.report = {"pairs": n_faces, "source_coverage": 1.0}


@pytest.fixture
def state():
    st = AppState()
    V, F = grid(6, 4)
    st.set_mesh("source", Mesh(V, F, name="s"))
    st.set_mesh("target", Mesh(V * 2.0, F, name="t"))
    for i in range(4):
        st.add_marker(i, i)
    return st


def test_correspondence_panel_follows_the_model_alone(qtbot, state):
    from dtviewer.app.correspondence_panel import CorrespondencePanel

    panel = CorrespondencePanel(state)
    qtbot.addWidget(panel)
    assert panel.phase.text() == "not solved"
    state.set_correspondence(FakeCorr(state.source.n_faces, state.source.vertices))
    assert panel.phase.text() == f"{state.source.n_faces} triangle pairs" and panel.solve_button.text() == "Solve"
    state.move_marker(state.markers[0].id, "target", 30)
    assert panel.phase.text() == "out of date (the markers changed) -- Solve again"
    assert panel.solve_button.text() == "Solve again" and panel.report_labels["pairs"].styleSheet()
    state.undo()
    assert panel.phase.text() == f"{state.source.n_faces} triangle pairs"
    # the colour buttons are the model's setting, both ways
    panel.mode_buttons["unmatched"].click()
    assert state.view.color_mode == "unmatched"
    state.set_view(color_mode="field")
    assert panel.mode_buttons["field"].isChecked()
    errors = []
    panel.failed.connect(lambda title, exc: errors.append(str(exc)))
    state.set_markers([])
    panel.solve_button.click()
    assert errors and "at least 3 markers" in errors[-1]


def test_the_decimated_schedule_switch_is_an_undoable_solve_setting(qtbot, state):
    """The panel's "Big sources" box (a real click) turns the decimated schedule off and on; the
    correspondence made with the other setting goes out of date; undo brings it back."""
    from PySide6.QtCore import QPoint, Qt

    from dtviewer.app.correspondence_panel import CorrespondencePanel

    panel = CorrespondencePanel(state)
    qtbot.addWidget(panel)
    panel.show()
    qtbot.waitExposed(panel)
    box = panel.decimate_big
    assert box.isChecked() and state.correspondence_params.coarse_above == 400_000
    assert "400,000 triangles" in box.toolTip()
    state.set_correspondence(FakeCorr(state.source.n_faces, state.source.vertices))
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=QPoint(8, box.height() // 2))
    assert not box.isChecked() and state.correspondence_params.coarse_above == 0
    assert panel.phase.text().startswith("out of date")
    state.undo()
    assert box.isChecked() and state.correspondence_params.coarse_above == 400_000
    assert panel.phase.text() == f"{state.source.n_faces} triangle pairs"
    from dtviewer.core.correspondence import CorrespondenceParams

    # a map made on the decimated copy says so next to its time
    corr = FakeCorr(state.source.n_faces, state.source.vertices)
    corr.report.update(seconds=3.25, coarse={"triangles": 100}, schedule="7 steps on 100 triangles + 1 on the full mesh")
    state.set_correspondence(corr)
    assert panel.report_labels["seconds"].text() == "3.2 s, decimated copy"
    assert panel.report_labels["seconds"].toolTip() == "7 steps on 100 triangles + 1 on the full mesh"
    # a loaded correspondence's own threshold is kept when the box is on, and after off and on again
    state.set_correspondence_params(CorrespondenceParams(coarse_above=50_000))
    panel.w_smooth.setValue(2.0)
    assert state.correspondence_params.coarse_above == 50_000 and state.correspondence_params.w_smooth == 2.0
    for _ in range(2):
        qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=QPoint(8, box.height() // 2))
    assert box.isChecked() and state.correspondence_params.coarse_above == 50_000


def test_timeline_and_playback_on_a_stub_view(qtbot, state):
    from dtviewer.app.timeline import PlaybackController, TimelinePanel
    from dtviewer.core.meshio import PoseSequence
    from dtviewer.core.transfer import Transfer

    view = StubView()
    pb = PlaybackController(state, view)
    panel = TimelinePanel(state, pb)
    qtbot.addWidget(panel)
    P = np.stack([state.source.vertices * (1 + 0.1 * k) for k in range(3)])
    state.set_poses(PoseSequence(P, ["a", "b", "c"], [None] * 3))
    corr = FakeCorr(state.source.n_faces, state.source.vertices)
    state.set_correspondence(corr)
    panel.inputs_changed()
    qtbot.waitUntil(lambda: pb.session is not None, timeout=20000)
    state.set_pose_index(2)
    assert pb.show(2) in (True, False)
    qtbot.waitUntil(lambda: pb.shown == 2, timeout=20000)
    T = Transfer(state.target, corr.pairs, source=state.source)
    np.testing.assert_allclose(view.points[-1], T.pose(P[2]), atol=1e-9)
    assert panel.frame_label.text() == "frame 3 of 3: c"
    state.add_marker(10, 10)                  # the correspondence is out of date: nothing served
    panel.inputs_changed()
    assert not pb.active and panel.solve_button.isVisibleTo(panel)
    pb.shutdown()


def test_pins_and_markers_panels_edit_the_model(qtbot, state):
    from dtviewer.app.markers_panel import MarkersPanel
    from dtviewer.app.pins import PinsPanel

    pins, markers = PinsPanel(state), MarkersPanel(state)
    qtbot.addWidget(pins)
    qtbot.addWidget(markers)
    pins.toggle(7)
    assert state.pins.vertices() == [7] and pins.table.rowCount() == 1
    state.undo()
    assert state.pins.vertices() == [] and pins.table.rowCount() == 0
    requested = []
    markers.repickRequested.connect(requested.append)
    markers.table.selectRow(1)
    markers.repick_target.click()
    assert requested == ["target"] and state.selected == state.markers[1].id
    markers.center.setChecked(False)
    assert not state.view.center_on_selection
