"""A project owns the derived files it refers to: the correspondence and the rig it writes beside
itself (``<name>.corr.npz``, ``<name>.rig.npz``).  After Save As B, B refers to its own copies, so
saving A again (a new solve, a rebuilt rig) never changes what B reopens with.  A file of another
name, loaded from elsewhere, stays referenced where it is."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6 import QtWidgets

from hosts import demo_from_files

pytestmark = pytest.mark.gui


def save_as(window, path, monkeypatch):
    """File > Save project as..., the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["save_project_as"].trigger()
    QtWidgets.QApplication.processEvents()


def ctrl_s(window):
    window.act["save_project"].trigger()
    QtWidgets.QApplication.processEvents()


def open_project(window, path, monkeypatch):
    """File > Open project, the file dialog answering ``path``."""
    from dtviewer.app import files

    monkeypatch.setattr(files, "ask", lambda *a, **k: str(path))
    window.act["open_project"].trigger()
    QtWidgets.QApplication.processEvents()


def bumps(target, amount):
    """A rig of two bumps on ``target`` (its neutral is the target), scaled by ``amount``."""
    from dtviewer.core.subspace import TargetBasis

    basis = np.zeros((2,) + target.vertices.shape)
    basis[0, :, 1] = amount
    basis[1, :10, 0] = 2 * amount
    return TargetBasis(target.vertices.copy(), basis, ["up", "ten"])


def test_save_as_writes_its_own_rig_and_saving_the_first_project_leaves_it(window, demo, dialogs, tmp_path,
                                                                            monkeypatch):
    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    st.set_correspondence(demo[1])
    first = bumps(st.target, 0.01)
    st.set_rig(first, {"built_from": str(tmp_path / "source-rig.npz")})       # built in the viewer
    save_as(window, tmp_path / "A.dtvproj", monkeypatch)
    assert json.loads((tmp_path / "A.dtvproj").read_text())["rig"]["path"] == "A.rig.npz"
    save_as(window, tmp_path / "B.dtvproj", monkeypatch)
    assert json.loads((tmp_path / "B.dtvproj").read_text())["rig"]["path"] == "B.rig.npz"
    assert st.rig_origin["path"] == str(tmp_path / "B.rig.npz")
    # back in A: the rig built again (other weights), Ctrl+S rewrites A's own rig file
    open_project(window, tmp_path / "A.dtvproj", monkeypatch)
    assert st.project_path == tmp_path / "A.dtvproj" and st.rig is not None
    second = bumps(st.target, 0.03)
    st.set_rig(second, {"built_from": str(tmp_path / "source-rig.npz")})
    ctrl_s(window)
    assert window.errors == [] and not st.dirty
    open_project(window, tmp_path / "A.dtvproj", monkeypatch)
    np.testing.assert_array_equal(st.rig.basis, second.basis)
    # B reopens with the rig it was saved with
    open_project(window, tmp_path / "B.dtvproj", monkeypatch)
    assert window.errors == [] and st.rig is not None
    np.testing.assert_array_equal(st.rig.basis, first.basis)
    np.testing.assert_array_equal(st.rig.neutral, first.neutral)
    assert st.rig_origin == {"path": str(tmp_path / "B.rig.npz"), "built_from": str(tmp_path / "source-rig.npz")}


def test_a_rig_file_of_the_users_own_stays_referenced_after_save_as(window, demo, dialogs, tmp_path, monkeypatch):
    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    rig = bumps(st.target, 0.02)
    rig.save(tmp_path / "bumps.npz")
    window.load_rig(tmp_path / "bumps.npz")
    assert st.rig_origin == {"path": str(tmp_path / "bumps.npz")}
    save_as(window, tmp_path / "A.dtvproj", monkeypatch)
    save_as(window, tmp_path / "B.dtvproj", monkeypatch)
    for name in ("A", "B"):
        assert json.loads((tmp_path / f"{name}.dtvproj").read_text())["rig"]["path"] == "bumps.npz"
    assert not (tmp_path / "A.rig.npz").exists() and not (tmp_path / "B.rig.npz").exists()


def test_save_as_writes_its_own_correspondence_and_a_new_solve_in_the_first_leaves_it(window, demo, dialogs,
                                                                                     tmp_path, monkeypatch):
    from dataclasses import replace

    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    corr = demo[1]
    st.set_correspondence(corr)                                   # solved, never saved
    save_as(window, tmp_path / "A.dtvproj", monkeypatch)
    assert json.loads((tmp_path / "A.dtvproj").read_text())["correspondence"] == "A.corr.npz"
    save_as(window, tmp_path / "B.dtvproj", monkeypatch)
    assert json.loads((tmp_path / "B.dtvproj").read_text())["correspondence"] == "B.corr.npz"
    assert st.result("correspondence").path == tmp_path / "B.corr.npz"
    # back in A: a marker deleted and the map solved again (other pairs), Ctrl+S rewrites A.corr.npz
    open_project(window, tmp_path / "A.dtvproj", monkeypatch)
    assert st.project_path == tmp_path / "A.dtvproj" and st.status("correspondence") == "current"
    st.delete_markers([st.markers[-1].id])
    from dtviewer.core.correspondence import markers_hash

    pairs = np.array([[m.source, m.target] for m in st.markers])
    again = replace(corr, pairs=corr.pairs[::2].copy(), markers_hash=markers_hash(pairs))
    st.set_correspondence(again)
    assert st.status("correspondence") == "current"
    ctrl_s(window)
    assert window.errors == [] and not st.dirty
    open_project(window, tmp_path / "A.dtvproj", monkeypatch)
    np.testing.assert_array_equal(st.correspondence.pairs, again.pairs)
    # B reopens with its markers and the map it was saved with, current
    n = len(dialogs.warnings)
    open_project(window, tmp_path / "B.dtvproj", monkeypatch)
    assert window.errors == [] and dialogs.warnings[n:] == []
    assert len(st.markers) == len(demo[0].markers) and st.status("correspondence") == "current"
    np.testing.assert_array_equal(st.correspondence.pairs, corr.pairs)


def test_a_correspondence_file_of_the_users_own_stays_referenced_after_save_as(window, demo, dialogs, tmp_path,
                                                                              monkeypatch):
    st = demo_from_files(window, demo, tmp_path, correspondence=False)
    demo[1].save(tmp_path / "horse-camel.npz")
    window.load_correspondence(tmp_path / "horse-camel.npz")
    assert st.status("correspondence") == "current"
    save_as(window, tmp_path / "A.dtvproj", monkeypatch)
    save_as(window, tmp_path / "B.dtvproj", monkeypatch)
    for name in ("A", "B"):
        assert json.loads((tmp_path / f"{name}.dtvproj").read_text())["correspondence"] == "horse-camel.npz"
    assert not (tmp_path / "A.corr.npz").exists() and not (tmp_path / "B.corr.npz").exists()
