"""An .npz pose sequence's errors number its frames from 1, as everywhere else ("frame 2" is the
second frame): a NaN in the second frame said "frame 1", and so did a bad name of the second frame."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.errors import DtviewerError
from dtviewer.core.meshio import as_mesh, load_poses
from meshes import cylinder


@pytest.fixture
def tube():
    return cylinder(n_around=8, n_along=4)


def test_a_nan_in_the_second_frame_is_frame_2(tmp_path, tube):
    V, F = tube
    P = np.stack([V, V, V])
    P[1, 3, 0] = np.nan
    path = tmp_path / "poses.npz"
    np.savez(path, vertices=P)
    with pytest.raises(DtviewerError) as err:
        load_poses(path, as_mesh((V, F)))
    assert str(err.value) == f"{path}: frame 2 has non-finite coordinates (NaN or inf)."


def test_a_bad_name_of_the_second_frame_is_frame_2(tmp_path, tube):
    V, F = tube
    path = tmp_path / "poses.npz"
    np.savez(path, vertices=np.stack([V, V]), names=np.asarray(["walk", ""]))
    with pytest.raises(DtviewerError) as err:
        load_poses(path, as_mesh((V, F)))
    assert str(err.value).startswith(f"{path}: frame 2: ")
    assert str(err.value).endswith("Frame names become output file names.")
