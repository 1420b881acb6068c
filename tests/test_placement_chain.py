"""Chains of following parts through parts the map does not reach: a matched ball on an unmatched hat
on the body (the hat follows the body, the ball the hat), and longer stacks.

A part the map does not reach keeps its shape (the identity term) and so cannot turn by its solve;
it used to be only translated by its host's motion, and a part following it was fitted to its
unturned surface: under a rigid turn of the source (0.6 rad) the hat ended 2.0 % of the diagonal off
the rigid motion and the ball on it 3.1 %, with every anchor (a stack of five spheres: up to 7.0 %).  Now such a part is
turned by its host's rigid motion (about its weighted centroid, which lands where it did), and what
follows it is carried by that turn too: a chain of follows reproduces a rigid motion exactly."""

from __future__ import annotations

import numpy as np
import pytest

import placement_scene as ps
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder, rotation

R0 = rotation([0.3, 1.0, 0.2], 0.6)
SHIFT = np.array([0.2, -0.1, 0.3])

#: spheres stacked above the body's far end, each smaller than the one below (a part follows the
#: nearest part placed before it, larger first): (radius, matched)
HAT = [(0.08, False), (0.04, True)]                                   # the hat and the ball on it
STACK = [(0.08, False), (0.06, True), (0.045, False), (0.035, False), (0.025, True)]


def stack_scene(spheres, stretch=ps.STRETCH) -> dict:
    """The body (a capped tube along x, matched) with ``spheres`` stacked along +z above it at
    x = 1.85, each touching the one below: ``V, F`` the target, ``parts`` the vertex slices (the
    body first), ``source`` the matched parts (body and the matched spheres) stretched per axis,
    ``pairs`` the identity map on them, ``matched`` per part."""
    Vb, Fb = cylinder(16, 12)
    pieces, z = [(Vb, Fb, True)], 0.3 + 0.02
    for r, matched in spheres:
        v, f = ps.sphere(r, [1.85, 0.0, z + r])
        pieces.append((v, f, matched))
        z += 2 * r + 0.01
    V, F, parts, n = [], [], [], 0
    for v, f, _ in pieces:
        parts.append(slice(n, n + len(v)))
        V.append(v)
        F.append(f + n)
        n += len(v)
    V, F = np.vstack(V), np.vstack(F)
    src_v, src_f, pairs, m_t, n_s = [], [], [], 0, 0
    for (v, f, matched), sl in zip(pieces, parts):
        if matched:
            src_v.append(v * stretch)
            src_f.append(f + n_s)
            pairs.append(np.stack([np.arange(len(f)) + sum(len(x) for x in src_f[:-1]), np.arange(len(f)) + m_t], 1))
            n_s += len(v)
        m_t += len(f)
    return dict(V=V, F=F, parts=parts, source=(np.vstack(src_v), np.vstack(src_f)), pairs=np.vstack(pairs),
                matched=[p[2] for p in pieces])


def offsets(S, X, R, t=None):
    """Per part: the largest distance of its vertices from the rigid motion ``R`` of the target (the
    translation ``t`` read off body vertex 0 when not given), in units of the diagonal."""
    V = S["V"]
    t = X[0] - R @ V[0] if t is None else t
    return np.array([np.abs(X[sl] - (V[sl] @ R.T + t)).max() for sl in S["parts"]]) / bbox_diagonal(V)


@pytest.fixture(scope="module")
def hat():
    return stack_scene(HAT)


@pytest.fixture(scope="module")
def stack():
    return stack_scene(STACK)


def test_the_scenes_chain_their_parts(hat, stack):
    """Each sphere follows the one below it (the hat the body)."""
    for S in (hat, stack):
        T = Transfer((S["V"], S["F"]), S["pairs"], source=S["source"])
        hosts = {at["part"]: at["host"] for at in T._attached}
        labels = T._layout.labels
        part = [int(labels[sl.start]) for sl in S["parts"]]
        assert hosts == {part[i]: part[i - 1] for i in range(1, len(part)) if i > 0}


@pytest.mark.parametrize("anchor", ["centroid", "none", "vertex:5"])
@pytest.mark.parametrize("name", ["hat", "stack"])
def test_a_rigid_turn_carries_a_chain_through_unmatched_parts_rigidly(hat, stack, name, anchor):
    """A rigid turn of the source (other proportions): every part, the unmatched ones turned too, by
    the body's rigid motion to 1e-9 of the diagonal (before: the hat 2.0 %, the ball on it 3.1 %),
    one pose, a batch, and the solve from the gradients alike."""
    S = dict(hat=hat, stack=stack)[name]
    T = Transfer((S["V"], S["F"]), S["pairs"], source=S["source"], anchor=anchor)
    P = S["source"][0] @ R0.T + SHIFT
    for X in (T.pose(P), T.poses(np.stack([S["source"][0], P, P]))[1],
              T.solve(T.gradients(P), displacement=T.part_displacements(P))):
        assert (offsets(S, X, R0) <= 1e-9).all()
    if anchor == "vertex:5":
        assert np.abs(T.pose(P)[5] - S["V"][5]).max() <= 1e-12


@pytest.mark.parametrize("name", ["hat", "stack"])
def test_the_reference_pose_gives_the_reference_back(hat, stack, name):
    S = dict(hat=hat, stack=stack)[name]
    T = Transfer((S["V"], S["F"]), S["pairs"], source=S["source"])
    assert (offsets(S, T.pose(S["source"][0]), np.eye(3), np.zeros(3)) <= 1e-9).all()


@pytest.mark.parametrize("bend, twist", [(0.4, 0.2), (0.8, 0.5), (1.2, 0.8)])
def test_an_unmatched_part_turns_as_the_bent_body_under_it(hat, bend, twist):
    """The body bent and twisted: the hat keeps its shape exactly, turned by the rigid motion of the
    body's triangles nearest it, so it stays on the head as the head turns: within a tenth of the
    hat's radius of the rigid motion of the 24 body vertices nearest it (measured 0.01-0.06;
    before, unturned: 0.40-1.12)."""
    S = hat
    V = S["V"]
    T = Transfer((V, S["F"]), S["pairs"], source=S["source"])
    P = S["source"][0].copy()
    body = S["parts"][0]
    P[body] = bend_twist(P[body], bend, twist)
    X = T.pose(P)
    h = S["parts"][1]
    R, t = ps.carried(V, X, body, V[h].mean(0), k=24)
    assert np.abs(X[h] - (V[h] @ R.T + t)).max() <= 0.1 * HAT[0][0]
    Rh, th = ps.kabsch(V[h], X[h])                                  # a rigid copy of the reference
    assert np.abs(X[h] - (V[h] @ Rh.T + th)).max() <= 1e-9 * bbox_diagonal(V)


@pytest.mark.parametrize("name", ["hat", "stack"])
def test_a_proxy_that_is_the_full_mesh_turns_as_the_full_transfer(hat, stack, name):
    """The viewer's preview turns the same parts the same way: the full transfer to 1e-9."""
    from dtviewer.core.proxy_transfer import ProxyTransfer

    S = dict(hat=hat, stack=stack)[name]
    V, F = S["V"], S["F"]
    full = Transfer((V, F), S["pairs"], source=S["source"])
    pt = ProxyTransfer(full, F, np.arange(len(V)))
    P = S["source"][0].copy()
    body = S["parts"][0]
    P[body] = bend_twist(P[body], 0.6, 0.4)
    for Q in (P, S["source"][0] @ R0.T + SHIFT):
        assert np.abs(pt.pose(Q) - full.pose(Q)).max() <= 1e-9 * bbox_diagonal(V)


@pytest.mark.parametrize("name", ["hat", "stack"])
def test_a_vertex_anchor_on_an_unmatched_part_turns_the_whole_target_about_it(hat, stack, name):
    """``vertex:K`` on the hat, no pins: the body leads, the others follow it, and every part is moved
    alike so that K is held: the whole target turns rigidly about K, the hat with it (before: the
    hat unturned, K held on it; the body turned about the hat's unturned position)."""
    S = dict(hat=hat, stack=stack)[name]
    V = S["V"]
    K = S["parts"][1].start
    T = Transfer((V, S["F"]), S["pairs"], source=S["source"], anchor=f"vertex:{K}")
    P = S["source"][0] @ R0.T + SHIFT
    for X in (T.pose(P), T.poses(np.stack([P, S["source"][0]]))[0]):
        assert (offsets(S, X, R0, V[K] - R0 @ V[K]) <= 1e-9).all()
        assert np.abs(X[K] - V[K]).max() <= 1e-12


def test_a_vertex_anchor_on_an_unmatched_part_with_pins_is_refused(hat):
    """With pins, K's part leads the placement; a part the map does not reach keeps its reference
    orientation, so the body following it did not turn with the source: under a rigid turn (the
    pins where it takes them) the body ended 21 % of the diagonal off, the hat 3.6 %.  Refused, one
    line naming the anchor, the part and the fix; a matched part's vertex, or no pins, still work."""
    from dtviewer.core.errors import EXIT_USER, DtviewerError, report
    from dtviewer.core.transfer import TransferError

    S = hat
    V, F = S["V"], S["F"]
    K = S["parts"][1].start
    ball = S["parts"][2]
    pins = np.arange(ball.start, ball.start + 3)
    with pytest.raises(TransferError) as got:
        Transfer((V, F), S["pairs"], source=S["source"], anchor=f"vertex:{K}", constraints=pins)
    msg = str(got.value)
    assert isinstance(got.value, DtviewerError) and "\n" not in msg
    assert msg.startswith(f"anchor vertex:{K} with pins: vertex {K} is on a part of the target the triangle "
                          f"map does not reach ({len(ps.sphere(0.08, [0, 0, 0])[1])} triangles, all unmatched)")
    assert msg.endswith("anchor a vertex of a matched part (vertex:0 is on the largest), or use anchor centroid or none")
    assert report(got.value).exit_code == EXIT_USER
    # the fix it names: the body's vertex 0 held, every part turned rigidly about it
    want = (V - V[0]) @ R0.T + V[0]
    T = Transfer((V, F), S["pairs"], source=S["source"], anchor="vertex:0", constraints=pins)
    X = T.pose(S["source"][0] @ R0.T + SHIFT, want[pins])
    assert np.abs(X - want).max() <= 1e-9 * bbox_diagonal(V)


@pytest.mark.parametrize("turn", [False, True])
def test_a_matched_part_on_an_unmatched_one_keeps_its_own_source_motion(turn):
    """The source's ball slides on the head (the source has no hat) while the source stands still or
    turns rigidly: the target's ball, on the hat, slides by as much, turned with the head, exactly
    (its source motion measured against the head's pairs nearest its contact, the hat having
    none; before, none was measured: the slide was lost, 1.6 % of the diagonal)."""
    from dtviewer.core.proxy_transfer import ProxyTransfer

    S = stack_scene(HAT, stretch=np.ones(3))                 # the proportions alike: a known answer
    V, F = S["V"], S["F"]
    T = Transfer((V, F), S["pairs"], source=S["source"])
    src = S["source"][0]
    body, ball = S["parts"][0], S["parts"][2]
    slide = np.array([0.03, 0.0, 0.02])
    P = src.copy()
    P[body.stop:] += slide                                 # the source's ball: after the body
    R, t = (R0, SHIFT) if turn else (np.eye(3), np.zeros(3))
    P = P @ R.T + t
    want = V @ R.T + t
    want[ball] = (V[ball] + slide) @ R.T + t
    diag = bbox_diagonal(V)
    pt = ProxyTransfer(T, F, np.arange(len(V)))
    for X in (T.pose(P), T.poses(np.stack([src, P]))[1], pt.pose(P)):
        t_X = X[0] - R @ V[0]                               # (the anchor's translation)
        assert np.abs(X - (want - t + t_X)).max() <= 1e-9 * diag


def test_a_matched_part_on_the_unmatched_region_of_its_host_keeps_its_own_source_motion():
    """A ball over the half of the body the map does not reach (the source: the other half and the
    ball): its host triangles nearest it have no pairs, so its slide in the source is measured
    against the body's pairs nearest it, and the target's ball slides as much (before: lost)."""
    Vb, Fb = cylinder(16, 12)
    vb, fb = ps.sphere(0.04, [1.8, 0.0, 0.35])
    V, F = np.vstack([Vb, vb]), np.vstack([Fb, fb + len(Vb)])
    body_f = np.flatnonzero(Vb[Fb].mean(axis=1)[:, 0] < 1.0)
    keep_f = np.r_[body_f, np.arange(len(Fb), len(F))]
    used, src_f = np.unique(F[keep_f], return_inverse=True)
    source = (V[used], src_f.reshape(-1, 3))
    pairs = np.stack([np.arange(len(keep_f)), keep_f], axis=1)
    T = Transfer((V, F), pairs, source=source)
    assert [(at["part"], at["src_pairs"] is not None) for at in T._attached] == [(1, True)]
    slide = np.array([0.03, 0.0, 0.02])
    P = source[0].copy()
    P[used >= len(Vb)] += slide
    X = T.pose(P)
    diag = bbox_diagonal(V)
    assert np.abs(X[len(Vb):] - (V[len(Vb):] + slide)).max() <= 1e-9 * diag
    assert np.abs(X[: len(Vb)] - Vb).max() <= 1e-9 * diag
