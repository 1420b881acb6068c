"""Copies of one position that a pose puts one float32 rounding apart are no cut that opens: a tool
that skins each copy of a seam separately in float32 writes them a unit in the last place apart.
Before, the limit was 1e-9 of the diagonal alone, finer than float32 keeps, so every such pose was
warned of as a cut that opens, with advice (``--keep-cuts``) that tears the seams apart."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.subspace import TargetBasis, _opening_cuts, rig_opens_cuts
from dtviewer.core.weld import ROUNDING, apart, opening_cut
from meshes import bend_twist
from test_transfer_cuts import opened, slit_grid


def _ulp_apart(P, copies, offset=0.0):
    """``P`` in float32 (moved by ``offset``), the copies one unit in the last place up."""
    Q = (P + offset).astype(np.float32)
    Q[copies] = np.nextafter(Q[copies], np.float32(np.inf))
    return Q.astype(np.float64)


@pytest.mark.parametrize("offset", [0.0, 1e4])
def test_copies_one_float32_rounding_apart_do_not_open(offset):
    V, F, originals, copies = slit_grid()
    P = _ulp_apart(bend_twist(V, 0.4, 0.3), copies, offset)
    assert np.abs(P[copies] - P[originals]).max() > 1e-9 * bbox_diagonal(V)    # apart by the old limit
    assert opening_cut(V + offset, P) is None
    assert list(_opening_cuts(V + offset, P)) == []


def test_a_real_opening_is_still_found_however_small_beside_the_mesh():
    V, F, originals, copies = slit_grid()
    P = bend_twist(V, 0.4, 0.3)
    P[copies, 2] += 1e-5 * bbox_diagonal(V)              # far narrower than any visible opening
    cut = opening_cut(V, P)
    assert cut is not None and cut.pose == 0 and len(cut.vertices) == 2
    assert set(cut.vertices.tolist()) <= set(originals.tolist()) | set(copies.tolist())
    cut = opening_cut(V, opened(V, copies))
    assert cut is not None and cut.distance == pytest.approx(0.8, rel=0.2)


def test_apart_counts_float32_rounding_of_the_larger_coordinate():
    A = np.array([[1e4, 0.0, 0.0]])
    step = 1e4 * ROUNDING
    assert not apart(A, A + [0.9 * step, 0, 0], 0.0).any()
    assert apart(A, A + [1.1 * step, 0, 0], 0.0).all()
    assert apart(A, A + [1e-3, 0, 0], 1e-4, at=np.zeros((1, 3))).all()    # a delta judged at its neutral


def test_a_rig_whose_copies_differ_by_rounding_opens_no_cut():
    V, F, originals, copies = slit_grid()
    delta = _ulp_apart(bend_twist(V, 0.4, 0.3), copies) - V
    rig = TargetBasis(V, delta[None], ["bend"])
    assert rig_opens_cuts(rig) is False
    lifted = delta.copy()
    lifted[copies, 2] += 0.5
    assert rig_opens_cuts(TargetBasis(V, lifted[None], ["open"])) is True
