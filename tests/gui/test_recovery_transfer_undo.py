"""A recovered session's transfer settings are part of the restore's one undo step: Undo brings
back the settings the window had with its meshes and markers.  They were set outside the undo
history, so an Undo of the restore kept the autosaved ones (Qt-free)."""

from __future__ import annotations

from dtviewer.app.session import RecoveryPlan, apply_recovery
from dtviewer.app.state import AppState, Marker, TransferSettings
from meshes import sym_grid


def test_the_restore_and_its_transfer_settings_are_one_undo_step():
    st = AppState()
    mine = (sym_grid(4, 3), sym_grid(5, 2))
    st.set_mesh("source", mine[0])
    st.set_mesh("target", mine[1])
    st.add_marker(1, 2)
    st.set_transfer_settings(keep_cuts=True)
    before = st.transfer_settings
    source, target = sym_grid(8, 6), sym_grid(10, 4, scale=1.5)
    record = {"markers": [Marker(0, 3, 4, "a")], "pins": [{"vertex": 5, "mode": "reference"}],
              "transfer": {"unmatched_weight": 1.0}, "poses": []}
    plan = RecoveryPlan("session", record, "", loaded=(source, target, None, None))
    apply_recovery(st, plan)
    assert st.transfer_settings == TransferSettings(unmatched_weight=1.0)
    assert st.source is source and [(m.source, m.target) for m in st.markers] == [(3, 4)]
    seen = []
    st.events.transfer.connect(lambda: seen.append(st.transfer_settings))
    assert st.undo() == "recover session"
    assert st.transfer_settings == before and seen == [before]
    assert (st.source, st.target) == mine and [(m.source, m.target) for m in st.markers] == [(1, 2)]
    st.redo()
    assert st.transfer_settings == TransferSettings(unmatched_weight=1.0) and st.source is source


def test_an_undo_of_the_restore_takes_back_the_autosaved_project_s_name_too(tmp_path):
    """The restore names the autosaved session's project (its Save target); it was set outside the
    undo step, so after an Undo of the restore the window held its earlier inputs under that
    project's name, and Ctrl+S wrote them over the user's project without asking."""
    st = AppState()
    mine = (sym_grid(4, 3), sym_grid(5, 2))
    st.set_mesh("source", mine[0])
    st.set_mesh("target", mine[1])
    record = {"markers": [Marker(0, 3, 4, "a")], "pins": [], "poses": [],
              "project": str(tmp_path / "work.dtvproj")}
    plan = RecoveryPlan("session", record, "", loaded=(sym_grid(8, 6), sym_grid(10, 4, scale=1.5), None, None))
    apply_recovery(st, plan)
    assert st.project_path == tmp_path / "work.dtvproj"
    assert st.undo() == "recover session"
    assert st.project_path is None and (st.source, st.target) == mine
    st.redo()
    assert st.project_path == tmp_path / "work.dtvproj"
