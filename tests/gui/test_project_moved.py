"""A project folder moved or copied elsewhere opens. The project stored only the paths of its
inputs relative to its own folder, so a project moved (or copied to a colleague) whose meshes
stayed where they were was refused as a whole -- markers, pins, settings -- with "no such file;
check the path", which did not help. It now records each input's absolute path too: the relative
path is tried first (a project moved with its files finds them there), then the absolute one,
and the status line says which file was read from where it was when the project was saved. An
input in neither place is named with both places and what to do; a project written before the
absolute paths (relative only) keeps opening, and when moved without its files says that its
paths are relative to its folder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PySide6 import QtWidgets

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def saved(window, demo, root):
    """The creature demo's meshes and two poses in ``root/meshes`` (the poses as the folder
    ``poses``), its markers and correspondence, saved as the project ``root/proj/p.dtvproj`` (its
    correspondence beside it as ``p.corr.npz``)."""
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    (root / "meshes" / "poses").mkdir(parents=True)
    (root / "proj").mkdir()
    st = demo_from_files(window, demo, root / "meshes")
    for k in range(2):
        write_obj(root / "meshes" / "poses" / f"walk-{k:02d}.obj", scene.poses.vertices[k], scene.source.faces)
    window.load_poses(root / "meshes" / "poses")
    assert st.poses is not None and len(st.poses) == 2
    window.save_project(root / "proj" / "p.dtvproj")
    assert not st.dirty and (root / "proj" / "p.corr.npz").exists()
    return root / "proj" / "p.dtvproj"


def open_project(window, path, monkeypatch):
    """File > Open project, the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()


def located(what, name, here, text, there) -> str:
    return (f"the {what} {name} is not at {here} (the project's path for it, '{text}', from its folder), so it was "
            f"read from {there}, where it was when the project was saved; Save the project to refer to it from "
            "the project's new place")


def assert_opened_whole(st, demo, source, poses_folder):
    """The session is the saved one: the meshes from ``source``'s folder, the markers, the two
    poses of ``poses_folder``, the correspondence current."""
    scene, corr = demo
    assert Path(st.source.path) == source and Path(st.target.path) == source.parent / "tgt.obj"
    assert [(m.source, m.target) for m in st.markers] == [tuple(p) for p in scene.markers.pairs.tolist()]
    assert st.pose_specs == [str(poses_folder)] and len(st.poses) == 2
    from dtviewer.core.meshio import load_mesh

    np.testing.assert_array_equal(st.poses.vertices[1], load_mesh(poses_folder / "walk-01.obj").vertices)
    assert st.status("correspondence") == "current"
    np.testing.assert_array_equal(st.correspondence.pairs, corr.pairs)


def test_a_moved_project_opens_its_inputs_from_where_they_were_saved(window, demo, tmp_path, monkeypatch,
                                                                     dialogs):
    root = tmp_path / "work"
    saved(window, demo, root)
    data = json.loads((root / "proj" / "p.dtvproj").read_text())
    meshes = root / "meshes"
    assert data["source"] == "../meshes/src.obj" and data["absolute"] == {
        "source": str(meshes / "src.obj"), "target": str(meshes / "tgt.obj"), "poses": [str(meshes / "poses")],
        "correspondence": str(root / "proj" / "p.corr.npz")}
    deep = tmp_path / "elsewhere" / "a" / "b"
    deep.mkdir(parents=True)
    shutil.move(root / "proj", deep / "proj")            # the project moved, with its own p.corr.npz
    moved = deep / "proj" / "p.dtvproj"
    window.open_demo("creature")
    n = len(window.errors)
    open_project(window, moved, monkeypatch)
    st = window.state
    assert window.errors[n:] == [] and st.project_path == moved
    assert_opened_whole(st, demo, meshes / "src.obj", meshes / "poses")
    # its own correspondence moved with it: read beside it, not from the old place (gone)
    assert st.shown("correspondence").path == deep / "proj" / "p.corr.npz"
    message = window.statusBar().currentMessage()
    ghost = deep / "meshes"
    for what, name, text in (("source mesh", "src.obj", "../meshes/src.obj"),
                             ("target mesh", "tgt.obj", "../meshes/tgt.obj"),
                             ("source poses", "poses", "../meshes/poses")):
        assert located(what, name, ghost / name, text, meshes / name) in message
    assert "correspondence" not in message.split("opened")[1]
    # saved at its new place, it refers to them from there and reopens without a note
    window.save_project(moved)
    data = json.loads(moved.read_text())
    assert data["source"] == "../../../../work/meshes/src.obj" and data["absolute"]["source"] == str(meshes / "src.obj")
    open_project(window, moved, monkeypatch)
    assert window.statusBar().currentMessage() == "project p.dtvproj opened"
    assert_opened_whole(window.state, demo, meshes / "src.obj", meshes / "poses")


def test_a_copied_project_reads_its_own_copy_first(window, demo, tmp_path, monkeypatch, dialogs):
    root = tmp_path / "work"
    saved(window, demo, root)
    shutil.copytree(root / "proj", tmp_path / "colleague")       # the original stays in place
    copy = tmp_path / "colleague" / "p.dtvproj"
    window.open_demo("creature")
    open_project(window, copy, monkeypatch)
    st = window.state
    assert st.project_path == copy
    assert_opened_whole(st, demo, root / "meshes" / "src.obj", root / "meshes" / "poses")
    # the copy's correspondence (both exist: the relative path first)
    assert st.shown("correspondence").path == tmp_path / "colleague" / "p.corr.npz"
    message = window.statusBar().currentMessage()
    assert located("source mesh", "src.obj", tmp_path / "meshes" / "src.obj", "../meshes/src.obj",
                   root / "meshes" / "src.obj") in message
    assert "the correspondence" not in message


def test_a_project_moved_with_its_meshes_reads_them_at_the_new_place(window, demo, tmp_path, monkeypatch,
                                                                     dialogs):
    root = tmp_path / "work"
    saved(window, demo, root)
    shutil.move(root, tmp_path / "moved")            # the whole tree: project and meshes
    window.open_demo("creature")
    open_project(window, tmp_path / "moved" / "proj" / "p.dtvproj", monkeypatch)
    st = window.state
    meshes = tmp_path / "moved" / "meshes"
    assert_opened_whole(st, demo, meshes / "src.obj", meshes / "poses")
    assert window.statusBar().currentMessage() == "project p.dtvproj opened"


def test_a_mesh_in_neither_place_is_named_with_both_and_the_fix(window, demo, tmp_path, monkeypatch, dialogs):
    root = tmp_path / "work"
    saved(window, demo, root)
    shutil.move(root / "proj", tmp_path / "proj")
    (root / "meshes" / "tgt.obj").rename(root / "meshes" / "tgt-old.obj")
    window.open_demo("creature")
    before = [(m.id, m.source, m.target) for m in window.state.markers]
    n = len(window.errors)
    moved = tmp_path / "proj" / "p.dtvproj"
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.No      # not located: "Locate the target mesh now?"
    open_project(window, moved, monkeypatch)
    assert dialogs.questions[-1].endswith("Locate the target mesh now? The project then opens with it, and Save "
                                          "refers to it there.")
    assert window.errors[n:] == [("Open project", (
        f"{moved}: the target mesh tgt.obj is missing: it is neither at {tmp_path / 'meshes' / 'tgt.obj'} (the "
        f"project's path for it, '../meshes/tgt.obj', from its folder) nor at {root / 'meshes' / 'tgt.obj'}, where "
        "it was when the project was saved; put the file back in one of those places and open the project again."))]
    assert [(m.id, m.source, m.target) for m in window.state.markers] == before   # the window as it was
    # put back where it was saved, it opens
    (root / "meshes" / "tgt-old.obj").rename(root / "meshes" / "tgt.obj")
    open_project(window, moved, monkeypatch)
    assert len(window.errors) == n + 1 and window.state.project_path == moved
    assert_opened_whole(window.state, demo, root / "meshes" / "src.obj", root / "meshes" / "poses")


def test_a_project_from_before_the_absolute_paths_keeps_opening(window, demo, tmp_path, monkeypatch, dialogs):
    root = tmp_path / "work"
    path = saved(window, demo, root)
    data = json.loads(path.read_text())
    del data["absolute"]                               # as written before the record
    path.write_text(json.dumps(data))
    window.open_demo("creature")
    open_project(window, path, monkeypatch)
    assert window.statusBar().currentMessage() == "project p.dtvproj opened"
    assert_opened_whole(window.state, demo, root / "meshes" / "src.obj", root / "meshes" / "poses")
    # moved without its meshes: the message says the paths are relative to the project's folder
    shutil.move(root / "proj", tmp_path / "proj")
    moved = tmp_path / "proj" / "p.dtvproj"
    n = len(window.errors)
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.No
    open_project(window, moved, monkeypatch)
    assert window.errors[n:] == [("Open project", (
        f"{moved}: the source mesh {tmp_path / 'meshes' / 'src.obj'} is missing. The project names it relative to "
        "its own folder ('../meshes/src.obj'), so a project moved or copied without its files does not find them: "
        "put the file there, or open the project from the folder it was saved in."))]


def test_a_missing_mesh_can_be_located_and_the_project_opens_with_it(window, demo, tmp_path, monkeypatch, dialogs):
    """Answered Yes to "Locate the target mesh now?", the file chosen is read in its place (the
    note says so), and a save refers to it there."""
    from dtviewer.app import files

    root = tmp_path / "work"
    saved(window, demo, root)
    shutil.move(root / "proj", tmp_path / "proj")
    (tmp_path / "found").mkdir()
    (root / "meshes" / "tgt.obj").rename(tmp_path / "found" / "camel.obj")     # renamed and moved away
    moved = tmp_path / "proj" / "p.dtvproj"
    asked = []

    def ask(parent, kind, folder, name=""):
        asked.append((kind, name))
        return str(moved) if kind == "project" else str(tmp_path / "found" / "camel.obj")

    monkeypatch.setattr(files, "ask", ask)
    window.open_demo("creature")
    n = len(window.errors)
    dialogs.answer = QtWidgets.QMessageBox.StandardButton.Yes
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()
    st = window.state
    assert window.errors[n:] == [] and asked == [("project", ""), ("target", "tgt.obj")]
    assert st.project_path == moved and Path(st.target.path) == tmp_path / "found" / "camel.obj"
    assert Path(st.source.path) == root / "meshes" / "src.obj"
    assert st.status("correspondence") == "current" and len(st.poses) == 2
    assert (f"the target mesh tgt.obj was missing, so it was read from {tmp_path / 'found' / 'camel.obj'}, the file "
            "you located; Save the project to refer to it there") in window.statusBar().currentMessage()
    window.save_project(moved)
    data = json.loads(moved.read_text())
    assert data["target"] == "../found/camel.obj" and data["absolute"]["target"] == str(tmp_path / "found" / "camel.obj")
