"""The viewer's preview (ProxyTransfer) of a target of several parts whose proxy has a triangle
across two of them: quadric clustering joins a hat to the head under it, an eye to its socket, when
they are closer than a cell.  Such a triangle made the two one part in the proxy's solve, solved and
placed as one, unlike the full transfer: under a rigid turn of the source the preview was 24 % of
the diagonal off the full frame with one such triangle (the hat scene), 11 % under a bend.  It is
drawn but not solved now, and a vertex only such triangles use follows the nearest solved one.  And a
part following a host the proxy keeps a few vertices of, whose host points all went to one or two of
them, is fitted on the host's proxy vertices nearest those points (a fit to a line left its turn
undetermined)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.proxy_transfer import ProxyTransfer
from dtviewer.core.transfer import Transfer
from meshes import bend_twist
from test_placement_chain import HAT, R0, SHIFT, STACK, stack_scene


def _bridged(S) -> np.ndarray:
    """The full mesh's triangles and one more, from the hat's lowest vertex to the two body vertices
    nearest it: what clustering leaves across the gap."""
    V, F = S["V"], S["F"]
    body, hat = S["parts"][0], S["parts"][1]
    h = hat.start + int(np.argmin(V[hat, 2]))
    b = np.argsort(np.linalg.norm(V[body] - V[h], axis=1))[:2] + body.start
    return np.vstack([F, [[h, b[0], b[1]]]])


@pytest.mark.parametrize("spheres", [HAT, STACK], ids=["hat", "stack"])
def test_a_proxy_triangle_across_two_parts_leaves_the_preview_the_full_transfer_s(spheres):
    S = stack_scene(spheres)
    V = S["V"]
    full = Transfer((V, S["F"]), S["pairs"], source=S["source"])
    pt = ProxyTransfer(full, _bridged(S), np.arange(len(V)))
    assert len(pt.faces) == len(S["F"]) + 1 and pt.pairs[:, 1].max() < len(S["F"])
    bent = S["source"][0].copy()
    body = S["parts"][0]
    bent[body] = bend_twist(bent[body], 0.6, 0.4)
    for Q in (S["source"][0] @ R0.T + SHIFT, bent, S["source"][0]):
        assert np.abs(pt.pose(Q) - full.pose(Q)).max() <= 1e-9 * bbox_diagonal(V)


def test_a_vertex_only_a_triangle_across_two_parts_uses_follows_the_nearest_solved_one():
    S = stack_scene(HAT)
    V, F = S["V"], S["F"]
    extra = V[S["parts"][1]][np.argmin(V[S["parts"][1], 2])] - [0.0, 0.0, 0.005]   # in the gap
    Vx = np.vstack([V, extra])
    tri = _bridged(S)[-1]
    Fp = np.vstack([F, [[len(V), tri[1], tri[2]]]])                  # the new vertex and two body ones
    full = Transfer((Vx, F), S["pairs"], source=S["source"])
    pt = ProxyTransfer(full, Fp, np.arange(len(Vx)))
    Q = S["source"][0] @ R0.T + SHIFT
    X, Y = pt.pose(Q), full.pose(Q)
    assert np.abs(X[:len(V)] - Y[:len(V)]).max() <= 1e-9 * bbox_diagonal(V)
    lead = pt._loose_lead[list(pt._loose).index(len(V))]
    assert np.abs(X[len(V)] - (Vx[len(V)] + X[lead] - Vx[lead])).max() <= 1e-12
    assert np.isfinite(X).all()



def test_a_part_on_a_host_the_proxy_keeps_few_vertices_of_turns_rigidly(monkeypatch):
    # the stack of spheres, finer, and the viewer's proxy of half its triangles: the third sphere's
    # proxy part keeps 14 vertices, and the full host points under the fourth all went to two of them,
    # a fit to a line, whose turn about it is undetermined: under a rigid turn of the source the fourth
    # sphere turned 1.5 off the source's rotation (and the fifth, on it, was placed 9 % of the diagonal
    # off). Now such a fit is on the host part's proxy vertices nearest its points: every proxy part
    # turns by the source's rotation
    import placement_scene as ps
    import test_placement_chain as chain
    from dtviewer.app.proxy import build_proxy_iter
    from dtviewer.core.progress import run

    fine_sphere, tube = ps.sphere, chain.cylinder
    monkeypatch.setattr(chain, "cylinder", lambda a, b: tube(64, 48))
    monkeypatch.setattr(ps, "sphere", lambda r, c, subdivisions=1: fine_sphere(r, c, 3))
    S = stack_scene(STACK)
    V, F = S["V"], S["F"]
    full = Transfer((V, F), S["pairs"], source=S["source"])
    proxy = run(build_proxy_iter(V, F, len(F) // 2))
    pt = ProxyTransfer(full, proxy.faces, proxy.vertex_map)
    X, Vp = pt.pose(S["source"][0] @ R0.T + SHIFT), V[proxy.vertex_map]
    part = np.zeros(len(V), np.int64)
    for i, sl in enumerate(S["parts"]):
        part[sl] = i
    of = part[proxy.vertex_map]
    assert sorted(set(of.tolist())) == list(range(len(S["parts"])))
    for i in range(len(S["parts"])):
        R, t = ps.kabsch(Vp[of == i], X[of == i])
        assert np.abs(R - R0).max() <= 1e-9
        assert np.abs(Vp[of == i] @ R.T + t - X[of == i]).max() <= 1e-9 * bbox_diagonal(V)
