"""A correspondence file's version is checked and a missing entry is named: a tester's files with
``version`` 99 or 0 were used silently, and one without ``markers_hash`` was called "not a dtviewer
correspondence file" although its ``format`` says it is one."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.correspondence import (Correspondence, CorrespondenceError, load_correspondence, markers_hash,
                                         mesh_hash)
from dtviewer.core.markers import Markers
from meshes import cylinder


@pytest.fixture
def saved(tmp_path):
    V, F = cylinder(8, 6)
    corr = Correspondence(pairs=np.stack([np.arange(len(F))] * 2, 1), deformed=V.copy(), params={},
                          source_hash=mesh_hash(V, F), target_hash=mesh_hash(V, F),
                          markers_hash=markers_hash(Markers(np.array([[0, 0], [1, 1], [5, 5]]))))
    corr.save(tmp_path / "c.npz")
    return tmp_path / "c.npz", (V, F)


def _rewrite(path, **change):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in change.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    np.savez(path, **arrays)


def test_the_file_as_written_reads_and_without_a_version_as_version_1(saved):
    path, mesh = saved
    assert len(load_correspondence(path, mesh, mesh).pairs) == len(mesh[1])
    _rewrite(path, version=None)
    assert len(load_correspondence(path, mesh, mesh).pairs) == len(mesh[1])


@pytest.mark.parametrize("version,said", [
    (np.array(99), "written by a newer dtviewer (correspondence file version 99; this one reads up to 1): "
                   "update dtviewer, or make the file again with this one (`dtviewer correspond`)."),
    (np.array(0), "correspondence file version 0 does not exist (versions start at 1); the file is damaged: "
                  "make it again with `dtviewer correspond`."),
    (np.array(1.5), "'version' must be one whole number, got float64 of shape (); the file is damaged: make it "
                    "again with `dtviewer correspond`."),
])
def test_a_version_this_code_does_not_read_is_refused(saved, version, said):
    path, mesh = saved
    _rewrite(path, version=version)
    with pytest.raises(CorrespondenceError) as caught:
        load_correspondence(path, mesh, mesh)
    assert str(caught.value) == f"{path}: {said}"


def test_a_missing_entry_is_named(saved):
    path, mesh = saved
    _rewrite(path, markers_hash=None, deformed=None)
    with pytest.raises(CorrespondenceError) as caught:
        load_correspondence(path, mesh, mesh)
    assert str(caught.value) == (f"{path}: a dtviewer correspondence file without 'deformed', 'markers_hash'; "
                                 "it is damaged: make it again with `dtviewer correspond`.")
