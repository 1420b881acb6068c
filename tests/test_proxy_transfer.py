"""The proxy-level transfer (dtviewer.core.proxy_transfer): the viewer's scrubbing preview.

Exact where it must be (the identity pose gives the proxy's reference back; a proxy that is the
full mesh gives the full transfer, pins, partial maps and parts included) and close where it is an
approximation (a decimated camel: within a stated fraction of the diagonal of the full frame)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.proxy_transfer import ProxyTransfer, nearest_full_triangles
from dtviewer.core.transfer import Transfer, TransferError, identity_mapping
from meshes import bend_twist, cylinder, rotation


def diag(V):
    return float(np.linalg.norm(np.ptp(V, axis=0)))


def decimated(mesh, triangles=4000):
    """The viewer's interaction proxy of ``mesh`` (VTK's quadric clustering; no display needed)."""
    pytest.importorskip("vtkmodules")
    from dtviewer.app.proxy import build_proxy_iter
    from dtviewer.core.progress import run

    return run(build_proxy_iter(mesh.vertices, mesh.faces, target=triangles))


@pytest.fixture(scope="module")
def camel_proxy(camel):
    return decimated(camel)


@pytest.fixture(scope="module")
def camel_full(camel):
    return Transfer(camel, None, source=camel)


def used_vertices(px):
    used = np.zeros(px.n_vertices, bool)
    used[px.faces.ravel()] = True
    return used


def test_the_identity_pose_gives_the_proxys_own_positions(camel, camel_full, camel_proxy):
    pt = ProxyTransfer(camel_full, camel_proxy.faces, camel_proxy.vertex_map)
    assert np.array_equal(pt.vertices, camel.vertices[camel_proxy.vertex_map])
    X = pt.pose(camel.vertices)
    assert X.shape == (camel_proxy.n_vertices, 3)
    assert np.abs(X - pt.vertices).max() <= 1e-9 * diag(camel.vertices)


def test_a_proxy_that_is_the_full_mesh_is_the_full_transfer(camel, camel_full):
    pt = ProxyTransfer(camel_full, camel.faces, np.arange(camel.n_vertices))
    # every triangle stands for itself: the same pairs
    assert np.array_equal(pt.full_triangles, np.arange(camel.n_faces))
    assert np.array_equal(np.sort(pt.pairs, axis=0), np.sort(camel_full.pairs, axis=0))
    for P in (bend_twist(camel.vertices), camel.vertices @ rotation([0.2, 1, 0.1], 0.7).T + [0.3, -0.1, 2.0]):
        assert np.abs(pt.pose(P) - camel_full.pose(P)).max() <= 1e-9 * diag(camel.vertices)


@pytest.mark.parametrize("case", ["pins", "partial", "parts", "partial-parts-pins"])
def test_equal_to_the_full_transfer_with_pins_partial_maps_and_parts(case):
    V, F = cylinder(16, 12)
    if "parts" in case:                       # a second tube, apart from the first: two parts
        V2, F2 = cylinder(12, 8, radius=0.2)
        V = np.vstack([V, V2 + [0.0, 1.5, 0.0]])
        F = np.vstack([F, F2 + len(V) - len(V2)])
    pairs = identity_mapping(len(F))
    if "partial" in case:                     # the far end of the tube unmatched
        c = V[F].mean(axis=1)
        pairs = pairs[c[:, 0] < 1.4]
    pins = [3, 40, 100] if "pins" in case else None
    full = Transfer((V, F), pairs, source=(V, F), constraints=pins)
    assert full._partial == ("partial" in case)
    pt = ProxyTransfer(full, F, np.arange(len(V)))
    P = bend_twist(V, 0.9, 1.1) + [0.1, 0.2, -0.3]
    cp = V[pins] + [[0.05, 0.0, 0.0], [0.0, -0.03, 0.02], [0.01, 0.01, 0.01]] if pins else None
    got, want = pt.pose(P, cp), full.pose(P, cp)
    assert np.abs(got - want).max() <= 1e-9 * diag(V)
    if pins:
        assert np.array_equal(got[pins], cp)


def test_a_decimated_camel_is_close_to_the_full_frame(camel, camel_full, camel_proxy):
    """The approximation's size, stated: at the proxy's vertices (those its triangles use) the proxy
    frame is within 0.5 % of the diagonal of the full frame on average and 3 % at worst, for bends
    of the camel onto itself (measured 0.11-0.34 % and 0.4-1.5 %)."""
    pt = ProxyTransfer(camel_full, camel_proxy.faces, camel_proxy.vertex_map)
    used = used_vertices(camel_proxy)
    d = diag(camel.vertices)
    for b in (0.3, 1.0):
        P = bend_twist(camel.vertices, b, b)
        err = np.linalg.norm(pt.pose(P) - camel_full.pose(P)[camel_proxy.vertex_map], axis=1)[used] / d
        moved = np.linalg.norm(P - camel.vertices, axis=1).max() / d
        assert err.mean() <= 0.005 and err.max() <= 0.03 < moved, (b, err.mean(), err.max(), moved)


def test_the_proxy_follows_the_full_transfers_placement(camel, camel_full, camel_proxy):
    """A translated and rotated pose: the proxy frame is the full frame at the proxy's vertices to
    1e-9 (its weighted centroid moves as the full centroid does: no jump when the full frame
    replaces it)."""
    pt = ProxyTransfer(camel_full, camel_proxy.faces, camel_proxy.vertex_map)
    P = camel.vertices @ rotation([0, 0, 1], 0.4).T + [2.0, -1.0, 0.5]
    full = camel_full.pose(P)
    X = pt.pose(P)
    used = used_vertices(camel_proxy)
    err = np.linalg.norm(X - full[camel_proxy.vertex_map], axis=1)[used]
    assert err.max() <= 1e-9 * diag(camel.vertices)                # a rigid motion is exact


def test_pins_off_the_proxy_pin_the_nearest_proxy_vertex(camel, camel_proxy):
    inside = int(camel_proxy.vertex_map[10])
    outside = int(np.setdiff1d(np.arange(camel.n_vertices), camel_proxy.vertex_map)[500])
    full = Transfer(camel, None, source=camel, constraints=[inside, outside])
    pt = ProxyTransfer(full, camel_proxy.faces, camel_proxy.vertex_map)
    cp = camel.vertices[[inside, outside]] + [[0.01, 0, 0], [0, 0.02, 0]]
    X = pt.pose(bend_twist(camel.vertices, 0.5, 0.5), cp)
    assert np.array_equal(X[10], cp[0])
    q = int(np.argmin(np.linalg.norm(pt.vertices - camel.vertices[outside], axis=1)))
    np.testing.assert_allclose(X[q], pt.vertices[q] + [0, 0.02, 0], rtol=0, atol=1e-12)


def test_nearest_full_triangles_skips_a_triangle_facing_away():
    # two copies of one triangle at one place, facing opposite ways: the proxy's takes the one it faces like
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    F = np.array([[0, 2, 1], [0, 1, 2]])
    assert nearest_full_triangles(V, F, V, np.array([[0, 1, 2]])).tolist() == [1]
    assert nearest_full_triangles(V, F, V, np.array([[0, 2, 1]])).tolist() == [0]


def test_bad_proxies_are_refused(camel, camel_full):
    with pytest.raises(TransferError, match="distinct"):
        ProxyTransfer(camel_full, camel.faces[:10], np.zeros(camel.n_vertices, np.int64))
    with pytest.raises(TransferError, match="faces name"):
        ProxyTransfer(camel_full, camel.faces, np.arange(10))


def test_a_vertex_only_a_degenerate_proxy_triangle_uses_moves_with_its_neighbour():
    """Quadric clustering leaves a few zero-area triangles; a vertex only they use has no equation.
    It follows the nearest vertex of a real triangle, so its sliver does not open into a spike (left
    at its reference position it ended 4 % of the diagonal off at 1.1 M triangles)."""
    V, F = cylinder(16, 12)
    a, b = F[40, 0], F[40, 1]
    V = np.vstack([V, (V[a] + V[b]) / 2])                     # on the edge a-b: a triangle of no area
    extra = len(V) - 1
    Fp = np.vstack([F, [[a, b, extra]]])
    full = Transfer((V, F), identity_mapping(len(F)), source=(V, F))
    pt = ProxyTransfer(full, Fp, np.arange(len(V)))
    P = bend_twist(V, 1.2, 1.0) + [0.5, 0.0, 0.0]
    X, Xf = pt.pose(P), full.pose(P)
    np.testing.assert_allclose(X[:extra], Xf[:extra], rtol=0, atol=1e-9 * diag(V))   # the rest: the full transfer
    mid = (Xf[a] + Xf[b]) / 2                                   # where the edge's midpoint went
    assert np.linalg.norm(X[extra] - mid) <= 0.02 * diag(V) < np.linalg.norm(Xf[extra] - mid)


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("far", [5.0, 50.0])
def test_a_target_vertex_no_face_uses_does_not_move_the_preview(far):
    # the full transfer makes such a vertex a part of its own: it must not weigh on the proxy part's
    # placement (it did: 4.9e-3 of the diagonal at x = 5, 6.0e-2 at x = 50, on a rigid pose)
    from dtviewer.core.meshio import Mesh

    V, F = cylinder(16, 12)
    target = Mesh(np.vstack([V * [1.0, 1.3, 1.3], [far, 0.0, 0.0]]), F, name="t")
    full = Transfer(target, identity_mapping(len(F)), source=Mesh(V, F, name="s"))
    pt = ProxyTransfer(full, F, np.arange(len(V)))                 # the proxy is the whole surface
    for P in (V @ rotation([0.0, 0.0, 1.0], 0.6).T + [0.3, -0.2, 0.1], bend_twist(V)):
        assert np.abs(pt.pose(P) - full.pose(P)[: len(V)]).max() <= 1e-9 * diag(V)
