"""``--anchor vertex:K`` on a vertex of a part of one or two triangles: the rest of the target used to
follow that part, whose nearest-triangle rigid fit (one or two centroids) has an undetermined
rotation, so under a rigid turn of the source the body landed 8-24 % of the diagonal off while K was
held.  Now the largest part leads, the others follow it, and every part is moved alike so that K is
held: a rigid source motion turns the whole target rigidly about K."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer
from meshes import cylinder, rotation

SMALL = {"one triangle": (np.array([[1.8, 0.0, 0.33], [1.85, 0.03, 0.33], [1.82, -0.03, 0.34]]),
                          np.array([[0, 1, 2]])),
         "a quad": (np.array([[1.0, 0.0, 0.33], [1.05, 0.0, 0.33], [1.05, 0.05, 0.33], [1.0, 0.05, 0.33]]),
                    np.array([[0, 1, 2], [0, 2, 3]]))}
STRETCH = np.array([1.0, 1.4, 0.75])


def _scene(name):
    Vb, Fb = cylinder(16, 12)
    pv, pf = SMALL[name]
    return np.vstack([Vb, pv]), np.vstack([Fb, pf + len(Vb)]), len(Vb)


@pytest.mark.parametrize("name", sorted(SMALL))
@pytest.mark.parametrize("axis, angle", [([0.3, 1.0, 0.2], 0.6), ([1.0, 0.0, 0.0], 1.2)])
def test_a_vertex_anchor_on_a_small_part_turns_the_whole_target_rigidly_about_it(name, axis, angle):
    V, F, K = _scene(name)
    R = rotation(axis, angle)
    T = Transfer((V, F), None, source=(V * STRETCH, F), anchor=f"vertex:{K}")
    P = (V * STRETCH) @ R.T + [0.2, -0.1, 0.3]
    X = T.pose(P)
    want = (V - V[K]) @ R.T + V[K]
    assert np.abs(X - want).max() <= 1e-9 * bbox_diagonal(V)
    assert np.array_equal(X[K], V[K])
    Y = T.poses(np.stack([P, V * STRETCH]))
    assert np.abs(Y[0] - X).max() <= 1e-9 * bbox_diagonal(V)
    assert np.abs(Y[1] - V).max() <= 1e-9 * bbox_diagonal(V)


def test_a_vertex_anchor_on_the_largest_part_is_unchanged_by_the_small_part():
    V, F, K = _scene("one triangle")
    R = rotation([0.3, 1.0, 0.2], 0.6)
    P = (V * STRETCH) @ R.T
    X = Transfer((V, F), None, source=(V * STRETCH, F), anchor="vertex:5").pose(P)
    assert np.abs(X - ((V - V[5]) @ R.T + V[5])).max() <= 1e-9 * bbox_diagonal(V)
