"""A project save is one unit as far as the file system allows: the derived files
(``<name>.corr.npz``, ``<name>.rig.npz``) and the project are all written to temporary files
beside their final ones first and renamed into place only then, the project last.  They were
written under their final names before the project, so a project write that failed (disk full,
permission denied) left them newer than the project, which reopened with a map and a rig it was
not saved with, silently.  The project records the SHA-256 of each derived file it wrote: a reopen
that finds another file there (a rename that failed half way, a file replaced since) says so in
the "Not loaded" dialog and does not use it; a project without the record opens as before."""

from __future__ import annotations

import errno
import json
import os
from dataclasses import replace

import numpy as np
import pytest

from hosts import demo_from_files, press
from test_project_rig_saved import bumps

pytestmark = pytest.mark.gui

DERIVED = ("p.corr.npz", "p.rig.npz", "p.dtvproj")


def _other_map(corr):
    """The same inputs (meshes, markers, settings), another triangle map."""
    pairs = corr.pairs.copy()
    pairs[::7, 1] = pairs[::-7, 1][: len(pairs[::7])]
    return replace(corr, pairs=pairs)


def _reopen(window, path, monkeypatch, dialogs):
    """File > Open project (the file dialog answering ``path``): the (title, text) of the dialogs shown."""
    from PySide6 import QtWidgets

    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    n = len(dialogs.warnings)
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()
    return dialogs.warnings[n:]


def _bytes(folder):
    return {name: (folder / name).read_bytes() for name in DERIVED}


def test_a_failed_project_write_changes_none_of_its_files_and_a_mismatch_is_said(window, qtbot, demo, tmp_path,
                                                                                 monkeypatch, dialogs):
    import dtviewer.core.atomic as atomic
    from dtviewer.app.project import file_sha256

    monkeypatch.setattr(window, "interactive", True)       # dialogs shown (and recorded), as for a user
    st = demo_from_files(window, demo, tmp_path)
    first_rig = bumps(st.target, 2, 0.01)
    st.set_rig(first_rig, {"built_from": str(tmp_path / "source-rig.npz")})     # as a build ends
    project = tmp_path / "p.dtvproj"
    window.save_project(project)
    saved = _bytes(tmp_path)
    data = json.loads(saved["p.dtvproj"])
    assert data["correspondence_sha256"] == file_sha256(tmp_path / "p.corr.npz")
    assert data["rig"]["sha256"] == file_sha256(tmp_path / "p.rig.npz")
    names = sorted(os.listdir(tmp_path))

    # new work: another map, another rig, a renamed marker
    other = _other_map(demo[1])
    st.set_correspondence(other)
    second_rig = bumps(st.target, 3, 0.02)
    st.set_rig(second_rig, {"built_from": str(tmp_path / "another-source-rig.npz")})
    st.rename_marker(st.markers[0].id, "renamed")

    # Ctrl+S with the disk full once the project file itself is written
    real_fsync = os.fsync

    def full_at_the_project(fd):
        if ".p.dtvproj." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(atomic.os, "fsync", full_at_the_project)
    n = len(window.errors)
    press(window, "Ctrl+S")
    monkeypatch.setattr(atomic.os, "fsync", real_fsync)
    [(title, text)] = window.errors[n:]
    assert title == "Save project" and text.startswith(f"{project}: ") and "space" in text.lower()
    assert ".part" not in text                                     # the file asked for, never a temporary one
    assert _bytes(tmp_path) == saved and sorted(os.listdir(tmp_path)) == names   # nothing changed, nothing left
    assert st.dirty and st.correspondence is other and st.rig is second_rig
    assert "path" not in st.rig_origin                            # the new rig is in no file yet

    # the project reopens as it was saved: its map and its rig, and says nothing
    seen = _reopen(window, project, monkeypatch, dialogs)
    assert seen == []
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)
    np.testing.assert_array_equal(st.rig.basis, first_rig.basis)
    assert st.markers[0].name == demo[0].markers.names[0]

    # the renames themselves fail after the derived files moved in (the project's own rename refused):
    # the project on disk is the earlier one, its files are not; the reopen says so and uses neither
    st.set_correspondence(other)
    st.set_rig(second_rig, {"built_from": str(tmp_path / "another-source-rig.npz")})
    real_move = atomic.move_into_place

    def refuse_the_project(written, path):
        if os.path.basename(path) == "p.dtvproj":
            raise atomic.OutputError(f"{path}: permission denied; choose another folder.")
        return real_move(written, path)

    monkeypatch.setattr(atomic, "move_into_place", refuse_the_project)
    n = len(window.errors)
    press(window, "Ctrl+S")
    monkeypatch.setattr(atomic, "move_into_place", real_move)
    assert window.errors[n:] == [("Save project", f"{project}: permission denied; choose another folder.")]
    assert (tmp_path / "p.dtvproj").read_bytes() == saved["p.dtvproj"] and sorted(os.listdir(tmp_path)) == names
    assert (tmp_path / "p.corr.npz").read_bytes() != saved["p.corr.npz"]
    seen = _reopen(window, project, monkeypatch, dialogs)
    changed = ("was written after the project, by a save that did not finish or by another program; its content "
               "is not the one the project recorded")
    assert seen == [("Not loaded", "\n".join([
        f"the project's correspondence {tmp_path / 'p.corr.npz'} is not the file the project was saved with "
        f"(it {changed}), so the project opened without it (the markers are loaded): press Solve (Ctrl+R) to "
        "compute it again, or load the file with File > Load correspondence if it is the one wanted",
        f"the project's rig {tmp_path / 'p.rig.npz'} is not the file the project was saved with (it {changed}), "
        "so the project opened without rig mode: load or build the rig again (File > Load target rig, File > "
        "Build target rig)"]))]
    assert st.status("correspondence") == "none" and st.rig is None and len(st.markers) == len(demo[0].markers)

    # a project written before the record (no hashes) opens its files as it always did
    data = json.loads(saved["p.dtvproj"])
    del data["correspondence_sha256"], data["rig"]["sha256"]
    (tmp_path / "old.dtvproj").write_text(json.dumps(data))
    seen = _reopen(window, tmp_path / "old.dtvproj", monkeypatch, dialogs)
    assert seen == [] and st.rig is not None
    np.testing.assert_array_equal(st.correspondence.pairs, other.pairs)
    np.testing.assert_array_equal(st.rig.basis, second_rig.basis)

    # saved again (nothing fails): the project and its files agree, and reopen together
    st.set_correspondence(other)
    window.save_project(project)
    seen = _reopen(window, project, monkeypatch, dialogs)
    assert seen == [] and not st.dirty
    np.testing.assert_array_equal(st.correspondence.pairs, other.pairs)
    np.testing.assert_array_equal(st.rig.basis, second_rig.basis)


def test_a_project_without_the_record_saves_the_map_it_shows_not_the_file_changed_since(
        window, qtbot, demo, tmp_path, monkeypatch, dialogs):
    """A project written before the record opens its own <name>.corr.npz unchecked; a save then kept
    that file as unchanged when it had not been written or read in this process, and recorded the
    SHA-256 of whatever it held at the save: a file another program replaced after the open was
    recorded as the project's, and the project reopened with a map the window never showed."""
    from dtviewer.app import project as project_module
    from dtviewer.app.project import file_sha256

    st = demo_from_files(window, demo, tmp_path)
    project = tmp_path / "p.dtvproj"
    window.save_project(project)
    data = json.loads(project.read_text())
    del data["correspondence_sha256"]                       # as a project of the previous release
    project.write_text(json.dumps(data))
    monkeypatch.setattr(project_module, "_FILE_SHA", {})     # opened in another run of the viewer
    assert _reopen(window, project, monkeypatch, dialogs) == []
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)
    _other_map(demo[1]).save(tmp_path / "p.corr.npz")       # another program, after the open
    window.save_project(project)
    assert json.loads(project.read_text())["correspondence_sha256"] == file_sha256(tmp_path / "p.corr.npz")
    assert _reopen(window, project, monkeypatch, dialogs) == []
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)   # the map the window showed


def test_a_loaded_map_that_becomes_the_project_s_own_file_is_saved_as_shown(window, qtbot, demo, tmp_path,
                                                                            monkeypatch, dialogs):
    """File > Load correspondence of <name>.corr.npz (and Load target rig of <name>.rig.npz), then
    Save as <name>.dtvproj: the loaded files are the project's own. Nothing noted what it held when it was read, so a save took it as unchanged
    and recorded the SHA-256 of whatever it held at the save: replaced in between, the project
    reopened with a map the window never showed, the check passing."""
    from dtviewer.app.project import file_sha256

    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    demo[1].save(tmp_path / "p.corr.npz")
    window.load_correspondence(tmp_path / "p.corr.npz")
    qtbot.waitUntil(lambda: st.correspondence is not None, timeout=20000)
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)
    shown_rig = bumps(st.target, 2, 0.01)                    # and the rig, File > Load target rig
    shown_rig.save(tmp_path / "p.rig.npz")
    window.rig_panel.load_rig(tmp_path / "p.rig.npz")
    np.testing.assert_array_equal(st.rig.basis, shown_rig.basis)
    _other_map(demo[1]).save(tmp_path / "p.corr.npz")       # another program, after the loads
    bumps(st.target, 3, 0.02).save(tmp_path / "p.rig.npz")
    project = tmp_path / "p.dtvproj"
    window.save_project(project)
    data = json.loads(project.read_text())
    assert data["correspondence_sha256"] == file_sha256(tmp_path / "p.corr.npz")
    assert data["rig"]["sha256"] == file_sha256(tmp_path / "p.rig.npz")
    assert _reopen(window, project, monkeypatch, dialogs) == []
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)   # the map the window showed
    np.testing.assert_array_equal(st.rig.basis, shown_rig.basis)            # and its rig


def test_a_file_put_there_right_after_the_save_s_rename_is_not_taken_for_the_one_saved(
        window, qtbot, demo, tmp_path, monkeypatch, dialogs):
    """The save noted the file it wrote by the file's signature read after the rename: another
    program's file put there in between was noted as the save's own, so the next save kept it (and
    recorded the first map's hash for it), and the project reopened without its map. The signature
    is the one the written file had when it was hashed (a rename keeps it)."""
    import dtviewer.core.atomic as atomic

    st = demo_from_files(window, demo, tmp_path)
    project = tmp_path / "p.dtvproj"
    real = atomic.StagedFiles.commit

    def commit_then_replaced(self):
        real(self)
        _other_map(demo[1]).save(tmp_path / "p.corr.npz")   # another program, right after the rename

    monkeypatch.setattr(atomic.StagedFiles, "commit", commit_then_replaced)
    window.save_project(project)
    monkeypatch.setattr(atomic.StagedFiles, "commit", real)
    st.rename_marker(st.markers[0].id, "renamed")            # more work, saved again
    window.save_project(project)
    assert _reopen(window, project, monkeypatch, dialogs) == []
    np.testing.assert_array_equal(st.correspondence.pairs, demo[1].pairs)   # the map the window showed
