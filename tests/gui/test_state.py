"""The viewer's Qt-free model: picking, undo/redo, mirror, project file, autosave, colours."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.app import colors
from dtviewer.app.autosave import Autosave, RecentFiles
from dtviewer.app.project import (Project, ProjectError, read_project, restore_state, save_state,
                                  write_project)
from dtviewer.app.state import AppState, Marker, StateError, mirror_name, reflect, symmetry_plane
from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh, write_obj
from meshes import grid


def sym_grid(nx, ny, scale=1.0):
    """A curved grid symmetric about the plane x = scale (only that plane)."""
    V, F = grid(nx, ny)
    V[:, 2] = 0.2 * (V[:, 0] - 1.0) ** 2 + 0.5 * V[:, 1] ** 2
    return Mesh(V * scale, F, name=f"grid{nx}x{ny}"), (nx, ny)


def gidx(i, j, ny):
    return i * (ny + 1) + j


@pytest.fixture
def state():
    st = AppState()
    (src, _), (tgt, _) = sym_grid(8, 6), sym_grid(10, 4, scale=1.5)
    st.set_mesh("source", src)
    st.set_mesh("target", tgt)
    st.undo_stack.clear()             # loading the meshes is undoable too; these tests start after it
    st.mark_clean()
    return st


def table(st):
    return [(m.id, m.source, m.target, m.name) for m in st.markers]


def test_pick_source_then_target_commits_exactly_that_pair(state):
    events = []
    state.events.markers.connect(lambda: events.append("markers"))
    state.pick("source", 5)
    assert state.pending == ("source", 5) and state.markers == []
    state.pick("source", 7)                       # re-click on the same side replaces
    assert state.pending == ("source", 7)
    state.pick("target", 11)
    assert state.pending is None
    assert table(state) == [(0, 7, 11, "")]
    assert state.selected == 0 and events == ["markers"]
    state.pick("target", 3)                       # target first works too
    state.pick("source", 9)
    assert table(state)[1] == (1, 9, 3, "")


def test_vertex_used_twice_is_refused(state):
    state.add_marker(1, 2)
    state.add_marker(3, 4)
    with pytest.raises(StateError, match="already carries marker 0"):
        state.add_marker(1, 5)
    state.pick("target", 7)                       # a pick pending on the target: its partner
    with pytest.raises(StateError, match="already carries marker 0"):
        state.pick("source", 1)                   # cannot be a vertex in use
    assert state.pending == ("target", 7)         # the pending pick stays
    state.cancel_pick()
    state.select(None)
    assert "marker 0 selected" in state.pick("source", 1)   # else a click on a marker selects it
    assert state.selected == 0 and state.pending is None
    state.pick("source", 9)                       # a half-made pick on the same side
    state.pick("source", 3)                       # is dropped when a marker there is clicked
    assert state.selected == 1 and state.pending is None
    assert table(state) == [(0, 1, 2, ""), (1, 3, 4, "")]
    with pytest.raises(StateError, match="out of range"):
        state.add_marker(10_000, 3)
    assert table(state) == [(0, 1, 2, ""), (1, 3, 4, "")]


def test_undo_redo_restores_every_edit(state):
    snapshots = [table(state)]
    state.add_marker(1, 2, "a")
    snapshots.append(table(state))
    state.add_marker(3, 4, "b")
    snapshots.append(table(state))
    state.rename_marker(0, "nose")
    snapshots.append(table(state))
    state.move_marker(1, "target", 9)
    snapshots.append(table(state))
    state.delete_markers([0])
    snapshots.append(table(state))
    for expected in reversed(snapshots[:-1]):
        state.undo()
        assert table(state) == expected
    assert state.undo() is None
    for expected in snapshots[1:]:
        state.redo()
        assert table(state) == expected
    assert state.redo() is None


def test_repick_moves_one_end(state):
    state.add_marker(1, 2)
    state.start_repick(0, "source")
    msg = state.pick("target", 5)                  # wrong side: nothing happens
    assert "source" in msg and table(state) == [(0, 1, 2, "")]
    state.pick("source", 6)
    assert table(state) == [(0, 6, 2, "")] and state.repick is None
    state.undo()
    assert table(state) == [(0, 1, 2, "")]


def test_delete_undo_keeps_row_order(state):
    for k in range(4):
        state.add_marker(k, k)
    state.delete_markers([1, 3])
    assert [m.id for m in state.markers] == [0, 2]
    state.undo()
    assert [m.id for m in state.markers] == [0, 1, 2, 3]


def test_symmetry_plane_found_automatically():
    mesh, _ = sym_grid(8, 6, scale=1.5)
    normal, d = symmetry_plane(mesh.vertices)
    assert normal.tolist() == [1.0, 0.0, 0.0]
    assert d == pytest.approx(1.5, abs=1e-12)
    p = np.array([[0.25, 0.3, 0.7]])
    assert reflect(reflect(p, normal, d), normal, d) == pytest.approx(p)
    assert reflect(p, normal, d)[0, 0] == pytest.approx(2.75)


def test_mirror_creates_expected_partner_on_both_meshes(state):
    # source grid 8x6: vertex (i, j) mirrors to (8 - i, j); target 10x4: (10 - i, j)
    state.add_marker(gidx(2, 3, 6), gidx(1, 2, 4), "left_eye")
    state.add_marker(gidx(4, 1, 6), gidx(5, 1, 4), "chin")      # on the plane
    added, notes = state.mirror_markers()
    assert [(m.source, m.target, m.name) for m in added] == [(gidx(6, 3, 6), gidx(9, 2, 4), "right_eye")]
    assert any("plane" in n for n in notes)
    again, notes = state.mirror_markers()                           # partners exist now
    assert again == [] and sum("already carries" in n for n in notes) == 2
    assert f"marker 0 'left_eye': its mirror lands on source vertex {gidx(6, 3, 6)}, which already carries " \
        "marker 2 'right_eye': skipped" in notes
    state.undo()
    assert len(state.markers) == 2


def test_mirror_name():
    assert mirror_name("left_eye") == "right_eye"
    assert mirror_name("Right brow") == "Left brow"
    assert mirror_name("brow.L") == "brow.R"
    assert mirror_name("l_ear") == "r_ear"
    assert mirror_name("nose") == "nose (mirror)"
    assert mirror_name("") == ""


def test_set_markers_validates_and_round_trips(state):
    m = Markers(np.array([[1, 2], [3, 4]]), ["a", "b"])
    state.set_markers(m)
    out = state.to_markers()
    assert out.pairs.tolist() == [[1, 2], [3, 4]] and out.names == ["a", "b"]
    with pytest.raises(ValueError, match="source vertex 1 is used by markers"):
        state.set_markers(Markers(np.array([[1, 2], [1, 4]])))
    state.undo()
    assert state.markers == []


def test_dirty_follows_history(state):
    assert not state.dirty
    state.add_marker(1, 2)
    assert state.dirty
    state.mark_clean()
    assert not state.dirty
    state.undo()
    assert state.dirty
    state.redo()
    assert not state.dirty


def test_new_mesh_drops_out_of_range_markers(state):
    state.add_marker(60, 2)            # source grid 8x6 has 63 vertices
    state.add_marker(3, 4)
    small, _ = sym_grid(4, 4)          # 25 vertices
    notes = state.set_mesh("source", small)
    assert table(state) == [(1, 3, 4, "")]
    assert any("dropped" in n for n in notes)


# ---------------------------------------------------------------------------
# project file


@pytest.fixture
def files(tmp_path):
    (src, _), (tgt, _) = sym_grid(8, 6), sym_grid(10, 4, scale=1.5)
    (tmp_path / "meshes").mkdir()
    sp, tp = tmp_path / "meshes" / "src.obj", tmp_path / "meshes" / "tgt.obj"
    write_obj(sp, src.vertices, src.faces)
    write_obj(tp, tgt.vertices, tgt.faces)
    return sp, tp


def test_project_round_trip(tmp_path, files):
    from dtviewer.core.meshio import load_mesh

    sp, tp = files
    st = AppState()
    st.set_mesh("source", load_mesh(sp))
    st.set_mesh("target", load_mesh(tp))
    st.add_marker(1, 2, "a")
    st.add_marker(5, 6, "b")
    st.delete_markers([0])
    st.add_marker(7, 8)
    st.view.link_cameras = True
    st.view.color_mode = "field"
    path = tmp_path / "proj" / "p.dtvproj"
    save_state(path, st)
    assert not st.dirty
    data = json.loads(path.read_text())
    assert data["version"] == 5 and data["source"] == "../meshes/src.obj" and data["source_pose"] is None
    back = AppState()
    notes = restore_state(read_project(path), back, path)
    assert notes == []
    assert table(back) == table(st) == [(1, 5, 6, "b"), (2, 7, 8, "")]
    assert back.view.link_cameras and back.view.color_mode == "field"
    assert np.array_equal(back.source.vertices, st.source.vertices)
    assert back.target.path.resolve() == tp.resolve()
    assert back.add_marker(9, 9).id == 3     # ids continue after the restored ones
    assert not list(path.parent.glob(".*.part"))


def test_project_keeps_the_solve_settings_set_before_any_solve(tmp_path, files):
    from dtviewer.core.correspondence import CorrespondenceParams
    from dtviewer.core.meshio import load_mesh

    sp, tp = files
    st = AppState()
    st.set_mesh("source", load_mesh(sp))
    st.set_mesh("target", load_mesh(tp))
    chosen = CorrespondenceParams(w_smooth=2.5, w_identity=0.01, w_closest=(1.0, 50.0, 800.0), map_threshold=0.2)
    st.set_correspondence_params(chosen)
    path = tmp_path / "p.dtvproj"
    save_state(path, st)
    back = AppState()
    assert restore_state(read_project(path), back, path) == []
    assert back.correspondence_params.to_dict() == chosen.to_dict() != CorrespondenceParams().to_dict()
    # a project written before the settings were stored opens with the defaults, as it did
    data = json.loads(path.read_text())
    del data["solve"]
    path.write_text(json.dumps(data))
    old = AppState()
    restore_state(read_project(path), old, path)
    assert old.correspondence_params.to_dict() == CorrespondenceParams().to_dict()
    data["solve"] = {**chosen.to_dict(), "w_identity": 0.0}
    path.write_text(json.dumps(data))
    with pytest.raises(ProjectError, match="p.dtvproj: 'solve': w_identity must be > 0"):
        read_project(path)


def test_project_v0_and_v1_still_load(tmp_path, files):
    sp, tp = files
    (tmp_path / "m.cons").write_text("2\n1, 2\n3, 4\n")
    v0 = tmp_path / "old0.dtvproj"
    v0.write_text(json.dumps({"source_mesh": "meshes/src.obj", "target_mesh": "meshes/tgt.obj",
                              "marker_file": "m.cons"}))
    v1 = tmp_path / "old1.dtvproj"
    v1.write_text(json.dumps({"format": "dtviewer-project", "version": 1, "source": str(sp),
                              "target": "meshes/tgt.obj", "markers": [[1, 2], [3, 4]],
                              "marker_names": ["x", ""]}))
    for path, names in ((v0, ["", ""]), (v1, ["x", ""])):
        proj = read_project(path)
        assert proj.source.resolve() == sp.resolve() and proj.target.resolve() == tp.resolve()
        st = AppState()
        restore_state(proj, st, path)
        assert [(m.source, m.target, m.name) for m in st.markers] == [(1, 2, names[0]), (3, 4, names[1])]
        assert st.view.color_mode == "plain"


def test_project_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.dtvproj"
    bad.write_text("{not json")
    with pytest.raises(ProjectError, match="bad.dtvproj: not a readable"):
        read_project(bad)
    new = tmp_path / "new.dtvproj"
    new.write_text(json.dumps({"format": "dtviewer-project", "version": 99}))
    with pytest.raises(ProjectError, match="newer than this dtviewer"):
        read_project(new)
    other = tmp_path / "other.dtvproj"
    other.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ProjectError, match="not a dtviewer project"):
        read_project(other)
    missing = Project(source=tmp_path / "nope.obj")
    with pytest.raises(ValueError, match="nope.obj: no such file"):
        restore_state(missing, AppState())


def test_project_markers_out_of_range_refused(tmp_path, files):
    sp, tp = files
    path = tmp_path / "p.dtvproj"
    write_project(path, Project(source=sp, target=tp, markers=[Marker(0, 999, 1)]))
    with pytest.raises(ValueError, match="marker 0 uses source vertex 999"):
        restore_state(read_project(path), AppState(), path)


# ---------------------------------------------------------------------------
# autosave, recent files


def test_autosave_write_read_clear(tmp_path, state):
    auto = Autosave(tmp_path)
    assert auto.write(state) is None and auto.read() is None      # nothing to save
    state.add_marker(1, 2, "a")
    state.add_marker(3, 4)
    auto.write(state)
    rec = auto.read()
    assert [(m.id, m.source, m.target, m.name) for m in rec["markers"]] == table(state)
    assert rec["n_source"] == state.source.n_vertices
    auto.clear()
    assert auto.read() is None and not auto.path.exists()
    auto.path.write_text("garbage")
    assert auto.read() is None


def test_recent_files(tmp_path):
    rec = RecentFiles(tmp_path)
    for name in ("a", "b", "a", "c"):
        rec.add(tmp_path / name)
    assert [p.rsplit("/", 1)[1] for p in rec.list()] == ["c", "a", "b"]


# ---------------------------------------------------------------------------
# colours


def test_transfer_face_colors_is_the_mean_of_matched_source_faces():
    src = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    pairs = np.array([[0, 0], [1, 0], [2, 2]])
    out = colors.transfer_face_colors(src, pairs, 4)
    assert out[0].tolist() == [0.5, 0.5, 0.0]
    assert out[2].tolist() == [0.0, 0.0, 1.0]
    assert out[1].tolist() == colors.UNMATCHED.tolist() == out[3].tolist()
    un = colors.unmatched_colors(pairs, 3, 0)
    assert un.tolist() == [colors.MATCHED_GREY.tolist()] * 3


def test_smooth_field_is_smooth_and_spread():
    V, F = grid(30, 30)
    V[:, 2] = 0.1 * V[:, 0]
    C = colors.smooth_field(V)
    assert C.min() >= 0 and C.max() <= 1
    edge = np.abs(C[F[:, 0]] - C[F[:, 1]]).max()
    assert edge < 0.1                                   # neighbours look alike
    assert np.ptp(C, axis=0).max() > 0.6                # the extremes do not


def test_surface_distance_exact_on_a_plane():
    V, F = grid(4, 4)
    pts = np.array([[0.5, 0.5, 0.3], [1.0, 1.0, -0.2]])
    assert colors.surface_distance(pts, V, F) == pytest.approx([0.3, 0.2], abs=1e-9)


def test_a_pose_as_source_reference_survives_the_project(tmp_path, files):
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.meshio import load_mesh, load_poses

    sp, tp = files
    src = load_mesh(sp)
    pose_dir = tmp_path / "meshes" / "poses"
    pose_dir.mkdir()
    for k in range(3):
        V = src.vertices.copy()
        V[:, 2] += 0.1 * (k + 1) * np.sin(V[:, 0])          # a bend that grows with k
        write_obj(pose_dir / f"p{k}.obj", V, src.faces)
    st = AppState()
    st.set_mesh("source", src)
    st.set_mesh("target", load_mesh(tp))
    poses = load_poses([str(pose_dir)], src)
    st.set_poses(poses, [str(pose_dir)])
    for s, t in ((gidx(0, 0, 6), gidx(0, 0, 4)), (gidx(8, 6, 6), gidx(10, 4, 4)),
                 (gidx(8, 0, 6), gidx(10, 0, 4)), (gidx(4, 3, 6), gidx(5, 2, 4))):
        st.add_marker(s, t)
    st.use_pose_as_source(1)
    assert np.array_equal(st.source.vertices, poses.vertices[1]) and st.source.path is None
    assert st.source_origin == (1, sp) and len(st.poses) == 3 and len(st.markers) == 4
    st.correspondence = correspond(st.source, st.target, st.to_markers())
    path = tmp_path / "p.dtvproj"
    assert save_state(path, st) == []                     # nothing left out
    data = json.loads(path.read_text())
    assert data["source"] == "meshes/src.obj" and data["source_pose"] == 1
    back = AppState()
    assert restore_state(read_project(path), back, path) == []
    assert np.array_equal(back.source.vertices, poses.vertices[1])
    assert np.array_equal(back.source.faces, src.faces)
    assert back.source_origin[0] == 1 and back.source_origin[1].resolve() == sp.resolve()
    assert back.correspondence is not None                # made for the pose reference, and it fits
    np.testing.assert_array_equal(back.correspondence.pairs, st.correspondence.pairs)
    assert table(back) == table(st)
    # a chain of picks keeps pointing at the file the poses belong to
    back.use_pose_as_source(2)
    assert back.source_origin[0] == 2 and back.source_origin[1].resolve() == sp.resolve()
    # the poses loaded again: the reference is still pose 2 of them
    back.set_poses(load_poses([str(pose_dir)], back.source), [str(pose_dir)])
    assert back.source_origin[0] == 2 and back.source_origin[1].resolve() == sp.resolve()
    assert save_state(tmp_path / "q.dtvproj", back) == [
        "the correspondence was made for other meshes; it is not stored in the project"]
    assert json.loads((tmp_path / "q.dtvproj").read_text())["source_pose"] == 2
    # other poses, without it: the reference is no longer "pose k", and the project cannot store it
    back.set_poses(load_poses([str(pose_dir / "p0.obj")], back.source), [str(pose_dir / "p0.obj")])
    assert back.source_origin is None
    with pytest.raises(ProjectError, match=r"r\.dtvproj: not saved: the source reference .* has no file"):
        save_state(tmp_path / "r.dtvproj", back)
    assert not (tmp_path / "r.dtvproj").exists()
    with pytest.raises(StateError, match="pose 4 does not exist"):
        back.use_pose_as_source(3)


def test_project_source_pose_out_of_range_names_the_file(tmp_path, files):
    sp, tp = files
    bad = tmp_path / "bad.dtvproj"
    bad.write_text(json.dumps({"format": "dtviewer-project", "version": 4, "source": "meshes/src.obj",
                               "target": "meshes/tgt.obj", "poses": ["meshes/src.obj"], "source_pose": 5}))
    with pytest.raises(ProjectError, match=r"bad\.dtvproj: 'source_pose' 5 names pose 6, but the source has 1 poses"):
        restore_state(read_project(bad), AppState(), bad)
    bad.write_text(json.dumps({"format": "dtviewer-project", "version": 4, "source": "meshes/src.obj",
                               "source_pose": 0}))
    with pytest.raises(ProjectError, match=r"bad\.dtvproj: 'source_pose' must be null or the index"):
        read_project(bad)


def test_loading_unloading_and_a_new_target_undo_the_rig_with_its_results(state):
    from dtviewer.core.subspace import TargetBasis

    st = state
    tgt = st.target
    rig = TargetBasis(tgt.vertices.copy(), np.ones((2,) + tgt.vertices.shape), ["a", "b"], None)
    st.set_rig(rig, {"path": "rig.npz"})
    assert st.undo_stack.undo_text == "load rig" and st.dirty
    res = st.store("rig", "session")                   # a derived result made with the rig
    assert st.undo() == "load rig"
    assert st.rig is None and st.rig_origin is None and st.status("rig") == "stale" and not st.dirty
    assert st.redo() == "load rig"
    assert st.rig is rig and st.rig_origin == {"path": "rig.npz"} and st.result("rig") is res
    st.set_rig(None)
    assert st.undo_stack.undo_text == "unload rig" and st.rig is None
    st.undo()
    assert st.rig is rig and st.result("rig") is res
    # a new target unloads the rig in the same undo step as its load
    (other, _) = sym_grid(5, 5)
    notes = st.set_mesh("target", other)
    assert st.rig is None and any("rig was unloaded" in n for n in notes)
    assert st.undo() == "load target"
    assert st.target is tgt and st.rig is rig and st.rig_origin == {"path": "rig.npz"}
    # building names the step
    st.set_rig(rig, {"built_from": "source-rig.npz"})
    assert st.undo_stack.undo_text == "build rig" and st.rig_origin == {"built_from": "source-rig.npz"}
