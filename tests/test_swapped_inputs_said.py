"""Inputs given the wrong way round are said as such: a marker file whose columns are (target,
source), and a correspondence file made from the target onto the source.  Before, the first was
"the markers belong to other meshes, or the file is 1-based", the second "was made for another
source mesh than this one"."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dtviewer.core.correspondence import (Correspondence, CorrespondenceError, load_correspondence,
                                          markers_hash, mesh_hash)
from dtviewer.core.markers import MarkerError, Markers, load_markers, save_markers
from dtviewer.core.meshio import Mesh


def _meshes():
    a, b = trimesh.creation.icosphere(1), trimesh.creation.icosphere(2)
    return Mesh(np.asarray(a.vertices), np.asarray(a.faces), "small"), Mesh(np.asarray(b.vertices) * 2, np.asarray(b.faces), "big")


def test_marker_columns_swapped(tmp_path):
    small, big = _meshes()              # 42 and 162 vertices
    path = tmp_path / "m.json"
    save_markers(path, Markers(np.array([[100, 3], [5, 7], [150, 40]])))     # (big, small) pairs
    with pytest.raises(MarkerError) as err:
        load_markers(path, small, big)
    assert str(err.value) == (f"{path}: marker 0 uses source vertex 100, but the source mesh has 42 vertices "
                              "(valid 0..41); every index fits the other mesh: the columns are probably "
                              "(target, source); write each pair as source, target.")
    assert load_markers(path, big, small).pairs.tolist() == [[100, 3], [5, 7], [150, 40]]
    save_markers(path, Markers(np.array([[100, 3], [5, 7], [150, 140]])))    # 140 fits neither way
    with pytest.raises(MarkerError) as err:
        load_markers(path, small, big)
    assert str(err.value).endswith("(valid 0..41); the markers belong to other meshes, or the file is 1-based "
                                   "(.cons is 0-based).")


def test_correspondence_the_other_way_round(tmp_path):
    small, big = _meshes()
    markers = Markers(np.array([[0, 0], [1, 1], [2, 2], [3, 3]]))
    path = tmp_path / "c.npz"
    Correspondence(pairs=np.array([[0, 0], [1, 5]]), deformed=small.vertices.copy(), params={},
                   source_hash=mesh_hash(small.vertices, small.faces), target_hash=mesh_hash(big.vertices, big.faces),
                   markers_hash=markers_hash(markers), report={}).save(path)
    assert load_correspondence(path, small, big).pairs.tolist() == [[0, 0], [1, 5]]
    with pytest.raises(CorrespondenceError) as err:
        load_correspondence(path, big, small)
    assert str(err.value) == (f"{path}: was made for these meshes the other way round: from small (its source) "
                              "onto big (its target); swap the source and the target, or make a correspondence "
                              "in this direction with `dtviewer correspond`.")
    other = Mesh(big.vertices * 1.5, big.faces, "other")
    with pytest.raises(CorrespondenceError, match="was made for another source mesh than this one"):
        load_correspondence(path, other, small)
