"""File > Load poses reads the pose files and hashes them (the digests that tell a file changed on
disk later, dtviewer/app/stamps.py) on a worker, not on the GUI thread: the hashing alone added
about a tenth to their load time there, and the window froze while they were read. The stamps are
those of the same files taken directly, and a pose file rewritten afterwards is still told changed."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def _write_poses(scene, folder):
    from dtviewer.core.meshio import write_obj

    folder.mkdir()
    paths = []
    for k in range(3):
        paths.append(folder / f"walk-{k:02d}.obj")
        write_obj(paths[-1], scene.poses.vertices[k], scene.source.faces)
    return paths


@pytest.mark.parametrize("as_folder", [False, True], ids=["files", "folder"])
def test_pose_files_are_hashed_on_the_worker_with_the_same_stamps(window, demo, tmp_path, monkeypatch, dialogs,
                                                                as_folder):
    from dtviewer.app import session, stamps
    from dtviewer.core.meshio import load_mesh

    st = demo_from_files(window, demo, tmp_path)
    paths = _write_poses(demo[0], tmp_path / "poses")
    real, hashed = stamps.file_digest, []

    def recorded(path):
        hashed.append((str(path), threading.current_thread()))
        return real(path)

    monkeypatch.setattr(stamps, "file_digest", recorded)
    window.load_poses(tmp_path / "poses" if as_folder else paths)
    monkeypatch.setattr(stamps, "file_digest", real)
    assert st.poses is not None and len(st.poses) == 3
    np.testing.assert_array_equal(st.poses.vertices[2], load_mesh(paths[2]).vertices)
    # every pose file hashed once, none of them on the GUI thread
    assert sorted(p for p, _ in hashed) == sorted(str(p) for p in paths)
    assert all(t is not threading.main_thread() for _, t in hashed)
    # the stamps are the ones taken of the same files here
    specs = [str(tmp_path / "poses")] if as_folder else [str(p) for p in paths]
    direct = stamps.stamp_after(stamps.stamp_before(", ".join(specs), specs,
                                                    leave_out=(st.source.path, st.target.path)))
    got = st.poses.file_stamp
    assert (got.name, got.specs, got.listing) == (direct.name, direct.specs, direct.listing)
    assert [(f.path, f.stat, f.digest) for f in got.files] == [(f.path, f.stat, f.digest) for f in direct.files]
    assert all(f.digest is not None for f in got.files)
    assert session.changed_on_disk(st) == {}
    # a pose rewritten afterwards is told changed
    from dtviewer.core.meshio import write_obj

    write_obj(paths[1], demo[0].poses.vertices[1] + 0.25, demo[0].source.faces)
    assert "poses" in session.changed_on_disk(st)


def test_poses_read_for_a_source_replaced_meanwhile_are_not_loaded(window, demo, tmp_path, monkeypatch, dialogs):
    """The source replaced while the poses are read (the window is live meanwhile): they are not
    made the poses of the new source."""
    from dtviewer.app import session

    st = demo_from_files(window, demo, tmp_path)
    paths = _write_poses(demo[0], tmp_path / "poses")
    real = session.read_source_poses
    replaced, swapped = threading.Event(), threading.Event()

    def meanwhile(*args):
        got = real(*args)
        replaced.set()
        assert swapped.wait(60)           # the GUI thread replaces the source before this read ends
        return got

    monkeypatch.setattr(session, "read_source_poses", meanwhile)

    from PySide6 import QtCore

    from dtviewer.core.meshio import Mesh

    def swap():
        if replaced.is_set():
            timer.stop()
            st.set_mesh("source", Mesh(st.source.vertices.copy(), st.source.faces, name="other"))
            swapped.set()

    timer = QtCore.QTimer()
    timer.timeout.connect(swap)
    timer.start(5)
    window.load_poses(paths)
    timer.stop()
    assert st.poses is None and st.source.name == "other"
    assert window.statusBar().currentMessage() == ("the poses were not loaded: the source or the target was "
                                                   "replaced while they were read; load them again")
