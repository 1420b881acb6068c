"""A target of many parts (hair cards: 200 separate strips of 3 quads on a tube): the host search
and the placement run for every part at once (one KD-tree for the host search, the parts' rigid
fits stacked), and each card lands exactly where it lands as the only card on the tube."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder, rotation

AROUND, ALONG = 40, 20
CARD = 0.03


def card(V: np.ndarray, v: int) -> np.ndarray:
    """A card's 8 vertices (4 rows of 2, along x) just off the tube at its vertex ``v``."""
    p = V[v]
    n = np.array([0.0, p[1], p[2]]) / np.hypot(p[1], p[2])
    t = np.cross([1.0, 0.0, 0.0], n)
    base = p + 0.15 * CARD * n
    rows = np.array([0.0, 1.0, 2.0, 3.0]) / 3.0 * CARD
    return np.concatenate([base + rows[:, None] * [1.0, 0.0, 0.0] + side * 0.15 * CARD * t for side in (-1, 1)])


QUADS = np.array([[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6]])


@pytest.fixture(scope="module")
def tube():
    Vb, Fb = cylinder(AROUND, ALONG)
    # 200 body vertices, 20 around x 10 along (every other ring, every other vertex)
    at = np.array([i * AROUND + j for i in range(1, ALONG, 2) for j in range(0, AROUND, 2)])
    cards = [card(Vb, v) for v in at]
    return Vb, Fb, cards


def with_cards(Vb, Fb, cards):
    V = np.vstack([Vb] + list(cards))
    F = np.vstack([Fb] + [QUADS + len(Vb) + 8 * i for i in range(len(cards))])
    return V, F


def pose_of(Vb, cards, bend, twist):
    """The tube bent and twisted; each card carried by its nearest body vertex's rigid motion
    (the ring around it) and turned a little about its own centre (its own motion)."""
    Pb = bend_twist(Vb, bend, twist)
    out = [Pb]
    for i, c in enumerate(cards):
        near = np.argsort(np.linalg.norm(Vb - c.mean(0), axis=1))[:12]
        A, B = Vb[near] - Vb[near].mean(0), Pb[near] - Pb[near].mean(0)
        U, _, Wt = np.linalg.svd(A.T @ B)
        R = Wt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(Wt.T @ U.T))]) @ U.T
        own = rotation([0.0, 0.0, 1.0], 0.2 * np.sin(i))
        m = c.mean(0)
        out.append(((c - m) @ own.T + m - Vb[near].mean(0)) @ R.T + Pb[near].mean(0))
    return np.vstack(out)


def test_a_self_transfer_of_200_cards_gives_every_card_back_and_poses_agree(tube):
    """Every card has pairs: its own motion against the body is the source's, so the result is the
    pose, for each card, one pose at a time and in a batch."""
    Vb, Fb, cards = tube
    V, F = with_cards(Vb, Fb, cards)
    T = Transfer((V, F), None, source=(V, F))
    assert len(T._attached) == 200 and {at["host"] for at in T._attached} == {T._root}
    Ps = np.stack([pose_of(Vb, cards, b, t) for b, t in ((0.3, 0.2), (0.9, 0.7), (0.0, 0.0), (1.4, -0.5))])
    diag = bbox_diagonal(V)
    many = T.poses(Ps)
    for P, X in zip(Ps, many):
        assert np.abs(X - P).max() <= 1e-9 * diag
        assert np.abs(T.pose(P) - X).max() <= 1e-9 * diag


@pytest.mark.parametrize("matched", [False, True])
def test_each_of_200_cards_lands_where_it_lands_alone(tube, matched):
    """The source of other proportions; the cards matched (a source with the same cards, scaled by
    1.25: a size ratio that does not depend on which cards there are) or not (the tube alone
    stretched per axis: parts the map does not reach).  Each card of the 200, and
    the body, as in the transfer onto the tube with that card only (to 1e-9 of the diagonal)."""
    Vb, Fb, cards = tube
    stretch = np.array([1.25] * 3) if matched else np.array([1.0, 1.3, 0.8])
    V, F = with_cards(Vb, Fb, cards)
    P = pose_of(Vb, cards, 0.8, 0.5) * stretch

    def transfer(chosen):
        Vt, Ft = with_cards(Vb, Fb, [cards[i] for i in chosen])
        if matched:
            Vs = Vt * stretch
            T = Transfer((Vt, Ft), None, source=(Vs, Ft))
            Ps = np.vstack([P[: len(Vb)]] + [P[len(Vb) + 8 * i: len(Vb) + 8 * i + 8] for i in chosen])
        else:
            T = Transfer((Vt, Ft), np.stack([np.arange(len(Fb))] * 2, axis=1), source=(Vb * stretch, Fb))
            Ps = P[: len(Vb)]
        return T, T.poses(np.stack([Ps, Ps]))[1]

    everything = list(range(len(cards)))
    T, X = transfer(everything)
    assert {at["host"] for at in T._attached} == {T._root}
    diag = bbox_diagonal(V)
    for i in range(0, len(cards), 23):
        _, Xi = transfer([i])
        assert np.abs(Xi[: len(Vb)] - X[: len(Vb)]).max() <= 1e-9 * diag
        sl = slice(len(Vb) + 8 * i, len(Vb) + 8 * i + 8)
        assert np.abs(Xi[len(Vb):] - X[sl]).max() <= 1e-9 * diag


def test_every_part_follows_the_nearest_part_placed_before_it(tube):
    """The hosts are those of the search part by part (the nearest part, by vertex distance, among
    the root and the parts placed before it), also for a stack of cards nearer each other than to
    the tube (their nearest vertices are all of later cards: the query widens)."""
    Vb, Fb, cards = tube
    top = np.array([1.0, 0.0, 0.3 + 0.05])
    stack = [card(np.array([top + [0.0, 0.0, 0.002 * i]]), 0) for i in range(6)]
    V, F = with_cards(Vb, Fb, cards[:40] + stack)
    T = Transfer((V, F), None, source=(V, F))
    lab = T._layout.labels
    placed = [T._root]
    for at in T._attached:
        gaps = [np.linalg.norm(V[lab == at["part"]][:, None] - V[lab == h][None], axis=2).min() for h in placed]
        assert at["host"] == placed[int(np.argmin(gaps))]
        placed.append(at["part"])
    stacked = {int(lab[len(Vb) + 8 * (40 + i)]) for i in range(6)}
    assert sum(at["host"] in stacked for at in T._attached) == 5       # each stacked card but one on another


# -- the viewer's preview (dtviewer.core.proxy_transfer) with many parts --------------------------

def _cards_on_cards(tube):
    """The tube's 200 cards and a stack of 3 cards on the first card (cards following cards)."""
    Vb, Fb, cards = tube
    stack = [cards[0] + [0.0, 0.0, 0.004 * (i + 1)] for i in range(3)]
    return with_cards(Vb, Fb, cards + stack)


@pytest.mark.parametrize("matched", [True, False])
def test_a_proxy_that_is_the_full_mesh_of_200_cards_is_the_full_transfer(tube, matched):
    """Every card's proxy part follows the proxy's body as the full card follows the full body (the
    fits stacked, the shifts host before part): the full transfer to 1e-9 of the diagonal."""
    from dtviewer.core.proxy_transfer import ProxyTransfer

    Vb, Fb, cards = tube
    V, F = _cards_on_cards(tube)
    stretch = np.array([1.0, 1.3, 0.8])
    P = pose_of(Vb, cards + [cards[0] + [0.0, 0.0, 0.004 * (i + 1)] for i in range(3)], 0.8, 0.5) * stretch
    if matched:
        full = Transfer((V, F), None, source=(V * stretch, F))
    else:
        full = Transfer((V, F), np.stack([np.arange(len(Fb))] * 2, axis=1), source=(Vb * stretch, Fb))
        P = P[: len(Vb)]
    assert len(full._follow["levels"]) >= 2
    pt = ProxyTransfer(full, F, np.arange(len(V)))
    assert len(pt._follow["parts"]) == 203 and len(pt._follow["levels"]) >= 2
    diag = bbox_diagonal(V)
    for Q in (P, P @ rotation([0.2, 1.0, 0.1], 0.7).T + [0.3, -0.1, 0.2]):
        assert np.abs(pt.pose(Q) - full.pose(Q)).max() <= 1e-9 * diag


def test_the_proxys_weights_and_parts_are_those_of_the_loops_they_replace():
    """The preview's per-part set-up, every part at once: the weights nudged so that each part's
    weighted centroid is its full vertices' weighted mean, and each part's most common full part,
    as the per-part loops gave them (to 1e-12; exactly)."""
    from dtviewer.core.proxy_transfer import _most_common, _nudged_weights

    rng = np.random.default_rng(3)
    n_comp, p, n_full = 40, 600, 900
    lab = np.sort(rng.integers(0, n_comp, p))
    lab[:3] = 5                                                     # a part of few vertices
    lab[lab == 7] = 8                                               # a part with no vertex
    Vp = rng.normal(size=(p, 3))
    Vp[lab == 9, 2] = 0.25                                          # a flat part (a card): A A^T singular
    lab_full = rng.choice(np.unique(lab), n_full)
    fw = rng.uniform(0.0, 1.0, n_full)
    fw[lab_full == 11] = 0.0                                        # no weight: the plain mean
    full_pos = rng.normal(size=(n_full, 3))
    w = rng.uniform(0.5, 1.5, p)
    w /= np.bincount(lab, w, minlength=n_comp)[lab]
    want = w.copy()
    for c in np.flatnonzero(np.bincount(lab_full, minlength=n_comp)):
        members = np.flatnonzero(lab == c)
        if len(members) < 4:
            continue
        mine = lab_full == c
        fc = fw[mine] if fw[mine].sum() > 0 else np.ones(int(mine.sum()))
        goal = fc @ full_pos[mine] / fc.sum()
        A = np.vstack([np.ones(len(members)), Vp[members].T])
        r = np.concatenate([[0.0], goal - want[members] @ Vp[members]])
        want[members] += A.T @ np.linalg.lstsq(A @ A.T, r, rcond=None)[0]
    got = _nudged_weights(w, lab, n_comp, Vp, lab_full, fw, full_pos)
    assert np.abs(got - want).max() <= 1e-12
    f_of = rng.integers(0, 6, p)
    loop = np.zeros(n_comp, np.int64)
    for c in range(n_comp):
        if (lab == c).any():
            loop[c] = np.bincount(f_of[lab == c]).argmax()
    assert np.array_equal(_most_common(lab, f_of, n_comp), loop)
