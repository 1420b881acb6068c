"""A source pose with NaN or inf is refused by the subspace (rig) solve with its one user-facing
error, naming the vertex (and the frame of several): it failed in SciPy's Cholesky solve with
`ValueError: array must not contain infs or NaNs`.  The command line's readers refuse such files
before; this is the Python API's boundary."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dtviewer.core.errors import DtviewerError
from dtviewer.core.meshio import Mesh
from dtviewer.core.subspace import SubspaceError, SubspaceTransfer


@pytest.fixture(scope="module")
def rig():
    sphere = trimesh.creation.icosphere(2)
    V, F = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    T = V * [1.5, 0.7, 1.0]
    B = np.stack([0.1 * np.sin(T * k + k) for k in range(1, 4)])
    return SubspaceTransfer(Mesh(T, F), B, None, source=Mesh(V, F)), V


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_pose_is_refused_naming_the_vertex(rig, bad):
    st, V = rig
    P = V * [1.0, 1.2, 1.0]
    good = st.weights(P)
    assert np.isfinite(good).all()
    Q = P.copy()
    Q[17, 1] = bad
    for call in (st.weights, st.pose, st.rhs):
        with pytest.raises(SubspaceError) as err:
            call(Q)
        assert isinstance(err.value, DtviewerError)
        assert str(err.value).startswith("source pose: vertex 17 has a non-finite coordinate (NaN or inf)")
    frames = np.stack([P, P, Q])
    for call in (st.weights_many, st.rhs_many, lambda x: list(st.sequence(x)), lambda x: list(st.sequence(x, batch=2))):
        with pytest.raises(SubspaceError, match=r"^source pose \(frame index 2\): vertex 17 has a non-finite"):
            call(frames)
    np.testing.assert_allclose(st.weights_many(np.stack([P, P]))[1], good, rtol=0, atol=1e-12)   # as before
