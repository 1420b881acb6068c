"""A cut modelled with coincident vertices (closed lips, an eyelid slit: the vertices of the
slit written once per side at the same positions) must open when a pose opens it: the transfer joins
coincident vertices by default (so UV seams stay closed), ``keep_cuts=True`` keeps them apart, and
:func:`dtviewer.core.weld.opening_cut` finds the source cuts that open in the poses."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer
from dtviewer.core.weld import opening_cut
from meshes import bend_twist
from test_weld import poses_of, seamed_cylinder

pytestmark = pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")

N = 10


def slit_grid():
    """A 10 x 10 grid (z a gentle wave) with a slit along row 5 from column 2 to 6: the slit's three
    inner vertices are copied (appended at the end) and the quads above the slit use the copies, so
    the slit's ends are shared and its lips coincide.  Returns ``V, F, originals, copies``."""
    V, F, [(originals, copies)] = slits_grid((5,))
    return V, F, originals, copies


def slits_grid(rows):
    """The 10 x 10 grid of :func:`slit_grid` with a slit along each of ``rows`` (columns 2 to 6, in
    that order: each slit's copies appended after the previous one's).  Returns ``V, F`` and a list
    of ``(originals, copies)``, one per row."""
    x, y = np.meshgrid(np.arange(N, dtype=float), np.arange(N, dtype=float), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), 0.1 * np.sin(x.ravel())], 1)
    idx = np.arange(N * N).reshape(N, N)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]    # quad (i, j) corners
    F = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], 2).reshape(-1, 3)
    qi, qj = np.meshgrid(np.arange(N - 1), np.arange(N - 1), indexing="ij")
    slits, n = [], N * N
    for row in rows:
        above = np.repeat(((qj == row) & (qi >= 2) & (qi <= 5)).ravel(), 2)     # the quads above the slit
        originals = idx[3:6, row]
        copies = n + np.arange(len(originals))
        new_of = np.arange(n + len(copies))
        new_of[originals] = copies
        F[above] = new_of[F[above]]
        V = np.concatenate([V, V[originals]])
        n += len(copies)
        slits.append((originals, copies))
    return V, F, slits


def opened(V, copies):
    """The slit's upper lip lifted by 0.8, the rest bent: a pose in which the slit opens."""
    P = bend_twist(V, 0.4, 0.3)
    P[copies, 2] += 0.8
    return P


def test_the_slit_is_a_cut():
    V, F, originals, copies = slit_grid()
    assert np.array_equal(V[copies], V[originals])
    for c, o in zip(copies, originals):       # no triangle uses both lips of a slit vertex
        assert (F == c).any() and (F == o).any() and not ((F == c).any(1) & (F == o).any(1)).any()


def test_an_identity_transfer_with_keep_cuts_opens_the_slit_as_the_pose_does():
    V, F, originals, copies = slit_grid()
    P = opened(V, copies)
    diag = bbox_diagonal(P)
    kept = Transfer((V, F), None, source=(V, F), keep_cuts=True)
    assert kept.keep_cuts
    assert np.abs(kept.pose(P) - P).max() <= 1e-9 * diag
    assert np.abs(kept.poses(np.stack([P, V]))[0] - P).max() <= 1e-9 * diag
    # the default joins the lips: the slit stays shut and the result is far from the pose
    joined = Transfer((V, F), None, source=(V, F))
    R = joined.pose(P)
    assert not joined.keep_cuts
    assert np.array_equal(R[copies], R[originals])
    assert np.abs(R - P).max() > 0.02 * diag          # 0.8 of opening shut: 0.43 of error


def test_a_uv_seam_stays_closed_by_default():
    V, F, copies, col0 = seamed_cylinder()
    Vp = V[: len(V) - len(copies)]
    P = bend_twist(V, 0.9, 1.2)
    T = Transfer((V, F), None, source=(V, F))
    R = T.pose(P)
    assert np.array_equal(R[copies], R[col0])
    assert np.abs(R - P).max() <= 1e-9 * bbox_diagonal(P)
    assert opening_cut(V, poses_of(V)) is None                 # a seam's copies move together
    assert opening_cut(Vp, poses_of(Vp)) is None               # no coincident vertices at all


def test_opening_cut_names_the_first_pose_and_vertices_that_open():
    V, F, originals, copies = slit_grid()
    still = bend_twist(V, 0.4, 0.3)
    P = np.stack([V, still, opened(V, copies), opened(V, copies)])
    found = opening_cut(V, P)
    assert found.pose == 2
    assert np.array_equal(found.vertices, [originals[0], copies[0]])
    assert abs(found.distance - np.linalg.norm(P[2, copies[0]] - P[2, originals[0]])) <= 1e-12
    assert opening_cut(V, P[:2]) is None
    assert opening_cut(V, P, chunk=1).pose == 2            # across chunks of frames
    # one lip moving by less than 1e-9 of the diagonal is no opening
    tiny = V.copy()
    tiny[copies[1], 2] += 1e-10 * bbox_diagonal(V)
    assert opening_cut(V, tiny) is None
    msg = found.message("walk-3")
    assert msg.startswith(f"source vertices {originals[0]}, {copies[0]} share one position")
    assert "in pose 3 (walk-3)" in msg and "pass --keep-cuts if they must open too" in msg


def test_keep_cuts_with_pins_on_both_lips_and_batched_poses():
    """With keep_cuts each lip of a slit vertex is its own pin: both land exactly where they are
    held, apart, in one pose and in a batch (which equals the poses one at a time); joined, two
    pins on one position held apart are refused."""
    from dtviewer.core.transfer import TransferError

    V, F, originals, copies = slit_grid()
    P = opened(V, copies)
    pins = [int(originals[1]), int(copies[1])]
    kept = Transfer((V, F), None, source=(V, F), keep_cuts=True, constraints=pins)
    held = P[pins] + [[0.0, 0.0, -0.05], [0.0, 0.0, 0.05]]                  # the lips apart
    one = kept.pose(P, held)
    np.testing.assert_array_equal(one[pins], held)
    assert np.abs(one - P).max() <= 0.05 * bbox_diagonal(P)
    frames = np.stack([V, P, opened(V, copies) * 1.01])
    positions = [frames[k][pins] for k in range(3)]
    batch = kept.poses(frames, positions)
    for k in range(3):
        np.testing.assert_allclose(batch[k], kept.pose(frames[k], positions[k]), atol=1e-12 * bbox_diagonal(P))
        np.testing.assert_array_equal(batch[k][pins], positions[k])
    joined = Transfer((V, F), None, source=(V, F), constraints=pins)
    with pytest.raises(TransferError):
        joined.pose(P, held)


def test_keep_cuts_on_a_target_of_two_parts_opens_each_part_s_slit():
    """Two slit grids side by side (two parts): keep_cuts opens both slits, each part where its pose
    puts it (an identity transfer gives the two-part pose back)."""
    V, F, originals, copies = slit_grid()
    V2 = np.concatenate([V, V + [20.0, 0.0, 0.0]])
    F2 = np.concatenate([F, F + len(V)])
    P = opened(V, copies)
    P2 = np.concatenate([P, opened(V + [20.0, 0.0, 0.0], copies) + [0.0, 0.0, 1.5]])
    kept = Transfer((V2, F2), None, source=(V2, F2), keep_cuts=True)
    out = kept.pose(P2)
    assert np.abs(out - P2).max() <= 1e-9 * bbox_diagonal(P2)
    for shift in (0, len(V)):
        assert np.abs(out[copies + shift] - out[originals + shift]).max() > 0.5
