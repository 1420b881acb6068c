"""A property of the placement over its combinations: a rigid motion of the source moves the whole
target by one rigid motion (to 1e-9 of the diagonal), whatever the target's parts (a chain through
unmatched parts, two bodies, a part of one or two triangles), its frame (the source's axes, turned
by an axis rotation, or mirrored), the anchor (centroid, none, a vertex on the body, on a small or
an unmatched part) and the pins (none, or a whole part pinned where the rigid motion takes it).

Found so: with pins, ``vertex:K`` on a part of one or two triangles made that part lead (pinned or
not), and the body following it was fitted to one or two triangle centroids, whose rotation is
undetermined (the body 7.6 % of the diagonal off a rigid turn on a triangle, 17.6 % on a quad); a
host of fewer than three triangles is now fitted on their corners.  (``vertex:K`` with pins on a part the map does not
reach is refused: tests/test_placement_chain.py.)  Not a placement matter, so not here: a few pins
on a part the map does not reach fight its identity term, so that part bends (1.7-4.7 % with three
pins on the hat) and what follows it follows the bent part."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import placement_scene as ps
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer, TransferError
from meshes import cylinder, rotation
from test_placement_chain import HAT, STACK, stack_scene

TURN = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])      # Y-up -> Z-up
MIRROR = np.diag([-1.0, 1.0, 1.0])
SMALL = {"triangle": (np.array([[1.0, 0.0, 0.31], [1.05, 0.03, 0.31], [1.02, -0.03, 0.32]]), [[0, 1, 2]]),
         "quad": (np.array([[1.0, 0.0, 0.31], [1.05, 0.0, 0.31], [1.05, 0.05, 0.31], [1.0, 0.05, 0.31]]),
                  [[0, 1, 2], [0, 2, 3]])}


def _joined(S: dict, V2, F2, matched: bool) -> dict:
    """``S`` with one more part ``V2, F2`` (in the source too, stretched, when ``matched``)."""
    n, m = len(S["V"]), len(S["F"])
    F2 = np.asarray(F2, np.int64)
    out = dict(V=np.vstack([S["V"], V2]), F=np.vstack([S["F"], F2 + n]), parts=S["parts"] + [slice(n, n + len(V2))],
               source=S["source"], pairs=S["pairs"])
    if matched:
        sv, sf = S["source"]
        out["source"] = (np.vstack([sv, V2 * ps.STRETCH]), np.vstack([sf, F2 + len(sv)]))
        out["pairs"] = np.vstack([S["pairs"], np.stack([np.arange(len(F2)) + len(sf), np.arange(len(F2)) + m], 1)])
    return out


def scenes() -> dict:
    """The targets: a ball on an unmatched hat; a stack of five spheres (matched and not); two
    bodies, each with parts on it; the body, its eyes and a part of one triangle or of two (matched)."""
    out = {"hat": stack_scene(HAT), "stack": stack_scene(STACK)}
    Vb, Fb = cylinder(16, 12)
    out["two bodies"] = _joined(stack_scene(HAT), Vb + [0.0, 0.0, -0.75], Fb, True)
    eyes = ps.scene(hat=False)
    for name, (pv, pf) in SMALL.items():
        out[name] = _joined(eyes, pv, pf, True)
    return out


SCENES = scenes()
FRAMES = ["same", "turned", "mirrored"]
ANCHORS = ["centroid", "none", "vertex:body", "vertex:last"]
PINS = [None, 1, -1]                      # no pins, the first part after the body, the last part
CASES = list(itertools.product(sorted(SCENES), FRAMES, ANCHORS, PINS))


def _run(name, frame, anchor, pin_part, seed):
    S = SCENES[name]
    V, F = S["V"], S["F"]
    if frame == "turned":
        V = V @ TURN.T
    elif frame == "mirrored":
        V, F = V @ MIRROR.T, F[:, ::-1]
    a = {"vertex:body": "vertex:5", "vertex:last": f"vertex:{S['parts'][-1].start}"}.get(anchor, anchor)
    rng = np.random.default_rng(seed)
    R = rotation(rng.normal(size=3), rng.uniform(0.3, 1.5))
    src = S["source"][0]
    P = src @ R.T + rng.normal(size=3) * 0.3
    body = S["parts"][0]
    kw, cp = {}, None
    if pin_part is not None:
        sl = S["parts"][pin_part]
        kw["constraints"] = pins = np.arange(sl.start, sl.stop)
        # where the rigid motion takes the pinned part: the body's motion without the pins
        X0 = Transfer((V, F), S["pairs"], source=S["source"], anchor=a).pose(P)
        Rb, tb = ps.kabsch(V[body], X0[body])
        cp = V[pins] @ Rb.T + tb
    try:
        T = Transfer((V, F), S["pairs"], source=S["source"], anchor=a, **kw)
    except TransferError as exc:               # (none is: K is never on a part the map does not reach)
        return None, str(exc)
    X = T.pose(P, cp)
    Xs = T.poses(np.stack([src, P]), None if cp is None else [V[kw["constraints"]], cp])
    return (V, S["parts"], X, Xs), None


@pytest.mark.parametrize("name, frame, anchor, pin_part", CASES,
                         ids=[f"{n}-{f}-{a}-pins{p}" for n, f, a, p in CASES])
def test_a_rigid_source_motion_moves_the_whole_target_rigidly(name, frame, anchor, pin_part):
    got, refused = _run(name, frame, anchor, pin_part, seed=CASES.index((name, frame, anchor, pin_part)))
    assert refused is None
    V, parts, X, Xs = got
    body = parts[0]
    Rb, tb = ps.kabsch(V[body], X[body])
    assert np.linalg.det(Rb) > 0
    diag = bbox_diagonal(V)
    for sl in parts:
        assert np.abs(X[sl] - (V[sl] @ Rb.T + tb)).max() <= 1e-9 * diag
    assert np.abs(Xs[1] - X).max() <= 1e-9 * diag                    # a batch gives the same
    if anchor == "vertex:body":
        assert np.abs(X[5] - V[5]).max() <= 1e-12 * diag
