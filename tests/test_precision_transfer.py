"""A transfer far from the origin is the transfer near it, translated.

Survey and CAD exports put a small mesh far from the origin: here 1e-3 wide at 1e5.  The pose
operators and the stiffness matrix map a translation to zero only up to rounding, so before the
solve measured positions from a point inside the mesh, the far transfer came out 4e-7 to 8e-7
of the diagonal (68 to 132 units in the last place) away from the near one translated.

The bound.  Every coordinate near 1e5 is a double on the grid of spacing ``ULP = 2**-36``
(``np.spacing(1e5)``, 1.5e-11: 6e-9 of these meshes' diagonal, so 1e-9 of the diagonal is finer than
the numbers can hold there).  The inputs are put on that grid, so the far meshes are exactly the near
ones translated.  The near result plus the offset is rounded once (half a spacing); the far result
is the solve's (in a frame where the far and near inputs agree to rounding at 1e-3) plus the origin,
rounded at most twice (one spacing).  Both are on the grid, so their difference is a whole number of
spacings below 1.5: at most one.  That is what is asserted, in every output path.
"""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")

ULP = np.spacing(1e5)
SOURCE_OFFSET = np.array([1e5, -1e5, 1e5])
TARGET_OFFSET = np.array([-1e5, 1e5, 1.2e5])


def on_grid(X):
    """``X`` rounded to multiples of ULP, so that adding an offset near 1e5 is exact."""
    return np.round(np.asarray(X) * 2.0 ** 36) / 2.0 ** 36


def meshes(kind):
    """``(Vs, Fs), (Vt, Ft), pairs, poses``: 1e-3 wide, near the origin, on the grid."""
    Vs, Fs = cylinder(16, 20)
    Vt = bend_twist(Vs * [1.0, 1.3, 0.8], 0.5, 0.3)
    Ft = Fs
    pairs = None
    if kind == "parts, partial":                  # a second part, and a map that misses some of both
        Vq, Fq = cylinder(6, 3, radius=0.1, length=0.5)
        Vq = Vq + [0.5, 0.8, 0.0]
        Vs, Fs = np.concatenate([Vs, Vq]), np.concatenate([Fs, Fq + len(Vs)])
        Vt, Ft = np.concatenate([Vt, Vq * 1.1]), np.concatenate([Ft, Fq + len(Vt)])
        keep = np.flatnonzero(Vs[Fs].mean(axis=1)[:, 0] < 1.6)
        pairs = np.stack([keep, keep], 1)
    if kind == "seams":                           # the target cut along a column, copies appended
        col = np.arange(21) * 16
        copies = len(Vt) + np.arange(len(col))
        side = np.isin(Ft, col + 15).any(axis=1) & np.isin(Ft, col).any(axis=1)
        new_of = np.arange(len(Vt))
        new_of[col] = copies
        Ft = Ft.copy()
        Ft[side] = new_of[Ft[side]]
        Vt = np.concatenate([Vt, Vt[col]])
        pairs = np.stack([np.arange(len(Fs))] * 2, 1)
    poses = np.stack([bend_twist(Vs, b, t) for b, t in [(0.9, 1.2), (1.4, 0.3), (0.5, 2.0), (1.1, 0.9),
                                                        (0.2, 0.1)]])
    return (on_grid(Vs * 1e-3), Fs), (on_grid(Vt * 1e-3), Ft), pairs, on_grid(poses * 1e-3)


def outputs(T, poses, pins):
    """Every output path: pose(), poses() (the multi-column solve from 4 poses when the machine has
    it), sequence() in float64 and solve() from the gradients."""
    out = [T.pose(poses[0], None if pins is None else pins[0]), T.poses(poses, pins)]
    T.MULTI_SEQUENCE_WORK = 0
    out.append(run(T.sequence(list(poses), pins)))
    out.append(T.solve(T.gradients(poses[1]), displacement=T.part_displacements(poses[1]),
                       constraint_positions=None if pins is None else pins[1]))
    return out


@pytest.mark.parametrize("kind", ["one part", "parts, partial", "seams"])
@pytest.mark.parametrize("anchor", ["centroid", "none", "vertex:3"])
@pytest.mark.parametrize("pinned", [False, True])
def test_a_transfer_far_from_the_origin_is_the_near_one_translated(kind, anchor, pinned):
    (Vs, Fs), (Vt, Ft), pairs, poses = meshes(kind)
    assert np.array_equal((Vs + SOURCE_OFFSET) - SOURCE_OFFSET, Vs)
    assert np.array_equal((Vt + TARGET_OFFSET) - TARGET_OFFSET, Vt)
    assert np.array_equal((poses + SOURCE_OFFSET) - SOURCE_OFFSET, poses)
    pins = [5, 200] if pinned else None
    goal = on_grid(Vt[pins] + [1e-5, -2e-5, 0.5e-5]) if pinned else None
    goals, far_goals = (None, None) if not pinned else ([goal] * len(poses), [goal + TARGET_OFFSET] * len(poses))
    near = Transfer((Vt, Ft), pairs, source=(Vs, Fs), anchor=anchor, constraints=pins)
    far = Transfer((Vt + TARGET_OFFSET, Ft), pairs, source=(Vs + SOURCE_OFFSET, Fs), anchor=anchor,
                   constraints=pins)
    for a, b in zip(outputs(near, poses, goals), outputs(far, poses + SOURCE_OFFSET, far_goals)):
        assert np.abs(b - (a + TARGET_OFFSET)).max() <= ULP
        if pinned:                                 # pins land where they are asked to, to the bit
            assert np.array_equal(b[..., pins, :], np.broadcast_to(far_goals[0], b[..., pins, :].shape))
    assert 1e-9 * bbox_diagonal(Vt) < ULP < 1e-8 * bbox_diagonal(Vt)          # what the bound means


def test_the_displacement_does_not_depend_on_where_the_source_is():
    (Vs, Fs), (Vt, Ft), pairs, poses = meshes("one part")
    near = Transfer((Vt, Ft), None, source=(Vs, Fs))
    far = Transfer((Vt, Ft), None, source=(Vs + SOURCE_OFFSET, Fs))
    d_near, d_far = near.displacement(poses[2]), far.displacement(poses[2] + SOURCE_OFFSET)
    # measured from the source's own box centre, the far pose's differences are exact; what is left
    # is rounding of numbers 1e-3 wide (before: means of numbers near 1e5, 8e-8 of the diagonal off)
    assert np.abs(d_far - d_near).max() <= 1e-12 * bbox_diagonal(Vt)


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("far", [1e6, 1e9, 1e12])
def test_a_stray_vertex_far_away_costs_the_surface_no_precision(far):
    # the solve's frame is centred on the vertices the faces use: a vertex no face uses, far away,
    # used to put it far from the surface (identity pose off by 4e-6 of the diagonal at 1e9, 5e-3 at 1e12)
    V, F = cylinder(16, 10)
    V2 = np.vstack([V, [[far, 0.0, 0.0]]])
    diag = bbox_diagonal(V)
    P = V2.copy()
    P[:-1] = bend_twist(V, 0.4, 0.3)
    with_stray = Transfer((V2, F), None, source=(V2, F))
    without = Transfer((V, F), None, source=(V, F))
    assert np.abs(with_stray.pose(V2)[:-1] - V).max() <= 1e-12 * diag
    assert np.abs(with_stray.pose(P)[:-1] - without.pose(P[:-1])).max() <= 1e-12 * diag
