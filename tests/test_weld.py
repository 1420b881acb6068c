"""A mesh cut at seams (coincident vertices, the triangles of each side using their own copy, as
glTF exporters write meshes) is solved as one surface: the transfer and the correspondence weld
coincident vertices for the solve and copy the result back to every copy."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer, TransferError
from dtviewer.core.weld import weld
from meshes import bend_twist, cylinder

pytestmark = pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")

N_AROUND, N_ALONG = 16, 12


def seamed_cylinder():
    """The capped cylinder cut along its length at angle 0: the column of vertices at angle 0 is
    duplicated (appended at the end) and the triangles on one side (between the last column and
    column 0, and the caps' triangles there) use the copies.  Returns ``V, F, copies (k,)``,
    ``originals (k,)``."""
    V, F = cylinder(N_AROUND, N_ALONG)
    col0 = np.arange(N_ALONG + 1) * N_AROUND                 # the vertices at angle 0
    copies = len(V) + np.arange(len(col0))
    new = np.arange(len(V))
    new_of = np.full(len(V), -1)
    new_of[col0] = copies
    last = N_AROUND - 1
    # triangles using a vertex of the last column: the side of the seam that gets the copies
    side = np.isin(F, np.arange(N_ALONG + 1) * N_AROUND + last).any(axis=1) & np.isin(F, col0).any(axis=1)
    F2 = F.copy()
    sub = F2[side]
    F2[side] = np.where(np.isin(sub, col0), new_of[sub], sub)
    del new
    return np.concatenate([V, V[col0]]), F2, copies, col0


def test_the_cut_is_real():
    V, F, copies, col0 = seamed_cylinder()
    assert np.array_equal(V[copies], V[col0])
    on_copies = np.isin(F, copies).any(axis=1)
    assert on_copies.any() and np.isin(F, col0).any(axis=1)[~on_copies].any()
    # the two sides share no vertex along the seam: no face uses both a copy and its original
    for c, o in zip(copies, col0):
        assert not ((F == c).any(axis=1) & (F == o).any(axis=1)).any()
    w = weld(V)
    assert w is not None and w.n_welded == len(V) - len(copies)
    assert np.array_equal(w.inverse[copies], w.inverse[col0])
    assert np.array_equal(w.keep, np.arange(len(V) - len(copies)))   # file order kept
    assert weld(cylinder(N_AROUND, N_ALONG)[0]) is None


def test_weld_joins_signed_zeros_and_keeps_file_order():
    V = np.array([[1.0, 0, 0], [0.0, -0.0, 0], [2, 0, 0], [-0.0, 0.0, 0.0], [1.0, 0, 0]])
    w = weld(V)
    assert np.array_equal(w.keep, [0, 1, 2]) and np.array_equal(w.inverse, [0, 1, 2, 1, 0])


def _check(out, pose, copies, col0, diag):
    assert out.shape == pose.shape
    assert np.abs(out - pose).max() <= 1e-9 * diag
    assert np.array_equal(out[..., copies, :], out[..., col0, :])          # copies coincide exactly


def poses_of(V):
    return np.stack([bend_twist(V, b, t) for b, t in [(0.9, 1.2), (1.4, 0.3), (0.5, 2.0), (1.1, 0.9),
                                                        (0.2, 0.1)]])


def test_a_seamed_cylinder_transferred_onto_itself_follows_the_pose():
    V, F, copies, col0 = seamed_cylinder()
    diag = bbox_diagonal(V)
    P = bend_twist(V, 0.9, 1.2)
    T = Transfer((V, F), None, source=(V, F))
    _check(T.pose(P), P, copies, col0, diag)
    # solve() from gradients too
    _check(T.solve(T.gradients(P), displacement=T.part_displacements(P)), P, copies, col0, diag)


def test_a_seamed_cylinder_through_poses_and_sequence():
    V, F, copies, col0 = seamed_cylinder()
    diag = bbox_diagonal(V)
    Ps = poses_of(V)
    T = Transfer((V, F), None, source=(V, F))
    _check(T.poses(Ps), Ps, copies, col0, diag)
    T.MULTI_SEQUENCE_WORK = 0                   # the multi-column path when the machine has it
    work = T.sequence(list(Ps))
    try:
        while True:
            next(work)
    except StopIteration as stop:
        out = stop.value
    _check(out, Ps, copies, col0, diag)


@pytest.mark.parametrize("pin_copy", [False, True])
def test_a_seamed_cylinder_with_pins(pin_copy):
    V, F, copies, col0 = seamed_cylinder()
    diag = bbox_diagonal(V)
    Ps = poses_of(V)
    pins = [int(col0[3]), 5, int(copies[7])]
    if pin_copy:
        pins.append(int(col0[7]))               # both copies of one position, pinned alike
    T = Transfer((V, F), None, source=(V, F), constraints=pins)
    _check(T.pose(Ps[0], Ps[0][pins]), Ps[0], copies, col0, diag)
    _check(T.poses(Ps, [P[pins] for P in Ps]), Ps, copies, col0, diag)


def test_two_pins_on_one_position_with_different_positions_are_refused():
    V, F, copies, col0 = seamed_cylinder()
    P = bend_twist(V, 0.9, 1.2)
    pins = [int(col0[4]), int(copies[4])]
    T = Transfer((V, F), None, source=(V, F), constraints=pins)
    pos = P[pins].copy()
    pos[1] += 0.01
    with pytest.raises(TransferError, match=f"vertices {pins[0]} and {pins[1]} sit at one position"):
        T.pose(P, pos)


# -- correspondence ---------------------------------------------------------------


def _corr_inputs():
    from dtviewer.core.markers import Markers
    V, F, copies, col0 = seamed_cylinder()
    n = len(V) - len(copies)
    Vt, Ft = cylinder(20, 14)
    Vt = bend_twist(Vt * np.array([1.0, 1.3, 0.8]), bend=0.8, twist=0.4)
    s = np.array([0, 7, 3 * N_AROUND + 4, 6 * N_AROUND + 11, 9 * N_AROUND + 2, 12 * N_AROUND + 9, n - 1, n - 2])
    Vp = V[:n]
    t = np.array([np.linalg.norm(Vt - bend_twist(Vp * np.array([1.0, 1.3, 0.8]), 0.8, 0.4)[i], axis=1).argmin()
                  for i in s])
    return (V, F, copies, col0, n), (Vt, Ft), s, t, Markers


def test_a_seamed_source_deforms_like_the_unseamed_one():
    from dtviewer.core.correspondence import correspond
    (V, F, copies, col0, n), (Vt, Ft), s, t, Markers = _corr_inputs()
    Vp, Fp = cylinder(N_AROUND, N_ALONG)
    assert np.array_equal(Vp, V[:n])
    plain = correspond((Vp, Fp), (Vt, Ft), Markers(np.stack([s, t], 1)))
    # the seamed source, one marker moved onto the copy of its vertex
    s2 = s.copy()
    s2[0] = copies[0]
    seamed = correspond((V, F), (Vt, Ft), Markers(np.stack([s2, t], 1)))
    diag = bbox_diagonal(Vt)
    assert seamed.deformed.shape == V.shape
    assert np.abs(seamed.deformed[:n] - plain.deformed).max() <= 1e-9 * diag
    assert np.array_equal(seamed.deformed[copies], seamed.deformed[col0])
    assert np.array_equal(seamed.pairs, plain.pairs)


def test_two_markers_on_one_source_position_to_different_targets_are_refused():
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.markers import MarkerError
    (V, F, copies, col0, n), (Vt, Ft), s, t, Markers = _corr_inputs()
    s2 = np.concatenate([s, [copies[5]]])
    t2 = np.concatenate([t, [(t[1] + 1)]])
    s2[1] = col0[5]
    with pytest.raises(MarkerError, match=f"source vertices {col0[5]} and {copies[5]} sit at one position"):
        correspond((V, F), (Vt, Ft), Markers(np.stack([s2, t2], 1)))


def test_a_copy_used_only_by_a_degenerate_triangle_moves_with_its_vertex():
    from meshes import grid
    V, F = grid(4, 4)
    V = np.vstack([V, V[6]])                      # a copy of vertex 6 ...
    F = np.vstack([F, [[6, len(V) - 1, 7]]])      # ... in a zero-area triangle only
    T = Transfer((V, F), None, source=(V, F))
    assert T.dropped_pairs == 1
    P = V.copy()
    P[:, 2] = 0.1 * P[:, 0] ** 2
    X = T.pose(P)
    assert np.array_equal(X[-1], X[6])            # before: held where the centroid took it
    assert np.abs(X - P).max() <= 1e-9 * bbox_diagonal(V)


@pytest.mark.parametrize("partial", [False, True])
@pytest.mark.parametrize("two_parts", [False, True])
def test_a_seamed_target_gives_the_uncut_targets_result(partial, two_parts):
    """Onto the cut cylinder from the uncut one (a partial map, a second part, the vertex anchor):
    the same vertices as onto the uncut cylinder, copied to the copies."""
    V, F, copies, col0 = seamed_cylinder()
    n = len(V) - len(copies)
    Vp, Fp = cylinder(N_AROUND, N_ALONG)
    if two_parts:                                  # a second, uncut part (a prop) after the cylinder
        Vq, Fq = cylinder(6, 3, radius=0.1, length=0.5)
        Vq = Vq + [0.5, 0.8, 0.0]
        Vp, Fp = np.concatenate([Vp, Vq]), np.concatenate([Fp, Fq + len(Vp)])
        # the cut cylinder's file: its vertices, the prop's, then the copies
        V = np.concatenate([V[:n], Vq, V[n:]])
        F = np.where(F >= n, F + len(Vq), F)
        F = np.concatenate([F, Fq + n])
        copies = copies + len(Vq)
        n = len(Vp)
    pairs = np.stack([np.arange(len(Fp))] * 2, 1)
    if partial:
        pairs = pairs[Vp[Fp].mean(axis=1)[:, 0] < 1.2]   # the map reaches part of the target only
    Ps = poses_of(Vp)
    diag = bbox_diagonal(Vp)
    for anchor in ("centroid", "vertex:5"):
        plain = Transfer((Vp, Fp), pairs, source=(Vp, Fp), anchor=anchor).poses(Ps)
        seamed = Transfer((V, F), pairs, source=(Vp, Fp), anchor=anchor).poses(Ps)
        assert seamed.shape == (len(Ps), len(V), 3)
        assert np.abs(seamed[:, :n] - plain).max() <= 1e-9 * diag
        assert np.array_equal(seamed[:, copies], seamed[:, col0])



@pytest.mark.parametrize("two_parts", [False, True])
def test_a_seamed_source_whose_first_copy_of_a_position_no_face_uses_counts_that_position(two_parts):
    """The source's centroid counts each position its faces use once, also when the first copy of
    a position (in file order) is a vertex no face uses and a later copy is the one the faces use.
    Before, that position was dropped from the source's centroid (the first copy stood for it, and
    no face uses it), so the self-transfer came out shifted.  The unused vertex is put far off in
    the pose: a vertex no face uses moves nothing."""
    V, F, copies, col0 = seamed_cylinder()
    Vp, Fp = cylinder(N_AROUND, N_ALONG)
    if two_parts:                                    # a second part (a prop) after the copies
        Vq, Fq = cylinder(6, 3, radius=0.1, length=0.5)
        Vq = Vq + [0.5, 0.8, 0.0]
        V, F = np.concatenate([V, Vq]), np.concatenate([F, Fq + len(V)])
        Vp, Fp = np.concatenate([Vp, Vq]), np.concatenate([Fp, Fq + len(Vp)])
    q = N_ALONG * N_AROUND + 5                       # on the far end: the bend moves it a lot
    V, F = np.concatenate([V[q][None], V]), F + 1    # vertex 0: a first copy of vertex q + 1, unused
    w = weld(V)
    assert w.keep[w.inverse[q + 1]] == 0 and not (F == 0).any() and (F == q + 1).any()
    pairs = np.stack([np.arange(len(F))] * 2, 1)     # the seamed file's triangles are the cylinder's
    P = bend_twist(V, 0.9, 1.2)
    P[0] += 5.0
    want = bend_twist(Vp, 0.9, 1.2)                  # the same bend: x from 0 to 2 in both
    T = Transfer((Vp, Fp), pairs, source=(V, F))
    assert np.abs(T.pose(P) - want).max() <= 1e-9 * bbox_diagonal(Vp)


def hard_edged_box(k: int = 4):
    """A box from -k/2 to k/2 whose six sides each have their own vertices (as exporters write a box
    with hard normals): unit squares, so every coordinate is a small integer."""
    r = np.arange(k + 1, dtype=float) - k / 2
    U, W = np.meshgrid(r, r, indexing="ij")
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    quad = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    Vs, Fs = [], []
    for axis in range(3):
        for side in (-k / 2, k / 2):
            P = np.empty((U.size, 3))
            P[:, axis] = side
            P[:, (axis + 1) % 3], P[:, (axis + 2) % 3] = U.ravel(), W.ravel()
            Fs.append((quad if side > 0 else quad[:, ::-1]) + sum(len(v) for v in Vs))
            Vs.append(P)
    return np.concatenate(Vs), np.concatenate(Fs)


def test_the_seam_report_groups_positions_as_the_weld_on_round_coordinates():
    """On a box with integer coordinates cut along its edges, the seam report counts every copy and
    names the first, as a plain dictionary of positions does.  Before, the report compared only
    neighbours in the order of a hash that round coordinates collide in, so copies with other
    positions between them were missed: this box (150 vertices, 52 copies) was reported as not cut
    at all."""
    from dtviewer.core.meshio import coincident_vertices
    V, F = hard_edged_box()
    first_at, count, first = {}, 0, None
    for i, p in enumerate(map(tuple, V)):
        if p in first_at:
            count += 1
            first = first or (first_at[p], i)
        else:
            first_at[p] = i
    assert count == 52 and len(first_at) == 98 and len(V) == 150
    assert coincident_vertices(V, np.unique(F)) == (count, first)
    w = weld(V)
    assert w.n_welded == len(first_at) and all(w.keep[w.inverse[i]] == first_at[tuple(V[i])] for i in range(len(V)))


def test_positions_sharing_a_hash_are_still_told_apart():
    """Two different positions made to share weld's hash (the only thing the fast path compares):
    they stay two positions, each with its own copies, in file order."""
    C = [0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9]
    M = (1 << 64) - 1

    def bits(x):
        return int(np.array(x, np.float64).view(np.uint64))

    def mixed(b):                                  # weld's folding of the high half into the low
        return b ^ (b >> 32)

    p = [1.0, 2.0, 3.0]
    target = (mixed(bits(p[1])) * C[1] ^ mixed(bits(p[2])) * C[2]) & M
    for y in np.linspace(2.5, 9.0, 200):          # the same x; z solved for from y
        g2 = ((target ^ (mixed(bits(y)) * C[1] & M)) * pow(C[2], -1, 1 << 64)) & M
        z = float(np.array(g2 ^ (g2 >> 32), np.uint64).view(np.float64))     # unfold
        if np.isfinite(z) and z != p[2]:
            break
    q = [p[0], float(y), z]
    assert (mixed(bits(q[1])) * C[1] ^ mixed(bits(q[2])) * C[2]) & M == target     # one hash
    w = weld(np.array([p, q, p, q, [0.0, 0.0, 0.0]]))
    assert np.array_equal(w.keep, [0, 1, 4]) and np.array_equal(w.inverse, [0, 1, 0, 1, 2])
