"""A vertex that only zero-area triangles use (a vertex in the middle of an edge, used by the
collinear sliver a, b, m alone) has no equation in the transfer: it was left at its reference
position, off its edge in every pose (horse: 2-5 % of the diagonal, at t = 2.3 and 4.4 along the
edge).  Now it follows the other corners of its sliver: at its reference place along the line
through them (dtviewer.core.slivers), in every output path; no other vertex moves."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import Mesh, bbox_diagonal, write_obj
from dtviewer.core.progress import run
from dtviewer.core.slivers import degenerate_followers
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder


def _with_slivers(V, F):
    """``(V, F)`` plus vertex m at 0.3 along edge a -> b of face 0 (used by the collinear sliver
    a, b, m only) and vertex k halfway between a and m (used by the sliver a, m, k only: it follows
    m, which follows a and b)."""
    a, b = F[0, 0], F[0, 1]
    m, k = len(V), len(V) + 1
    Vm = np.vstack([V, V[a] + 0.3 * (V[b] - V[a]), V[a] + 0.15 * (V[b] - V[a])])
    return Vm, np.vstack([F, [[a, b, m], [m, a, k]]]), (a, b, m, k)


def _poses(V):
    return np.stack([bend_twist(V, bend=0.7, twist=0.4), bend_twist(V, bend=-0.5, twist=1.1) * 1.2 + 0.3])


def test_followers_are_their_place_along_the_sliver():
    V, F = cylinder(n_around=12, n_along=8)
    Vm, Fm, (a, b, m, k) = _with_slivers(V, F)
    fol = degenerate_followers(Vm, Fm)
    assert [r.tolist() for r in fol.v] == [[m], [k]]            # k waits for m
    assert (fol.p[0].tolist(), fol.q[0].tolist()) == ([a], [b])
    assert (fol.p[1].tolist(), fol.q[1].tolist()) == ([m], [a])  # the other corners of m, a, k
    assert abs(fol.t[0][0] - 0.3) < 1e-12 and abs(fol.t[1][0] - 0.5) < 1e-12
    assert np.abs(np.concatenate(fol.offset)).max() < 1e-15
    assert degenerate_followers(V, F) is None


def test_a_pinned_or_lone_degenerate_vertex_is_not_placed():
    V, F = cylinder(n_around=12, n_along=8)
    Vm, Fm, (a, b, m, k) = _with_slivers(V, F)
    fol = degenerate_followers(Vm, Fm, exclude=[m])
    assert fol.v[0].tolist() == [k] and len(fol.v) == 1      # m pinned: k follows it and a
    lone = np.vstack([Vm, [[5.0, 5.0, 5.0], [6.0, 5.0, 5.0], [7.0, 5.0, 5.0]]])
    n = len(Vm)
    fol = degenerate_followers(lone, np.vstack([Fm, [[n, n + 1, n + 2]]]))
    assert sorted(fol.vertices.tolist()) == [m, k]           # a sliver on its own has nothing to follow


@pytest.mark.parametrize("path", ["poses", "sequence", "pose", "solve"])
def test_the_vertex_stays_on_its_edge_and_no_other_vertex_moves(path):
    V, F = cylinder(n_around=12, n_along=8)
    Vm, Fm, (a, b, m, k) = _with_slivers(V, F)
    P = _poses(V)
    Pm = np.stack([_with_slivers(p, F)[0] for p in P])       # the posed slivers, same places
    plain = Transfer(Mesh(V, F), source=Mesh(V, F)).poses(P)
    t = Transfer(Mesh(Vm, Fm), source=Mesh(Vm, Fm))
    if path == "poses":
        out = t.poses(Pm)
    elif path == "sequence":
        out = run(t.sequence(Pm))
    elif path == "pose":
        out = np.stack([t.pose(p) for p in Pm])
    else:
        out = np.stack([t.solve(t.gradients(p), displacement=t.part_displacements(p)) for p in Pm])
    diag = bbox_diagonal(V)
    for i in range(len(P)):
        X = out[i]
        # no other vertex moves: the transfer of the mesh without the slivers, to 1e-12
        assert np.abs(X[: len(V)] - plain[i]).max() <= 1e-12 * diag
        # on its edge, at its place: 0.3 (m) and 0.15 (k) along a -> b of the transferred pose
        assert np.abs(X[m] - (X[a] + 0.3 * (X[b] - X[a]))).max() <= 1e-12 * diag
        assert np.abs(X[k] - (X[a] + 0.15 * (X[b] - X[a]))).max() <= 1e-12 * diag
        # a self-transfer gives the pose: m and k too (they are where the pose puts them)
        d = X - Pm[i]
        assert np.abs(d - d[0]).max() <= 1e-9 * diag


def test_a_pin_on_it_holds_it_where_asked():
    V, F = cylinder(n_around=12, n_along=8)
    Vm, Fm, (a, b, m, k) = _with_slivers(V, F)
    Pm = np.stack([_with_slivers(p, F)[0] for p in _poses(V)])
    t = Transfer(Mesh(Vm, Fm), source=Mesh(Vm, Fm), constraints=[m])
    X = t.pose(Pm[0], constraint_positions=np.array([[9.0, 8.0, 7.0]]))
    assert X[m].tolist() == [9.0, 8.0, 7.0]
    assert np.abs(X[k] - (X[m] + 0.5 * (X[a] - X[m]))).max() <= 1e-12 * bbox_diagonal(V)


def test_the_command_line_transfer_keeps_it_on_its_edge(tmp_path):
    V, F = cylinder(n_around=12, n_along=8)
    Vm, Fm, (a, b, m, k) = _with_slivers(V, F)
    write_obj(tmp_path / "ref.obj", Vm, Fm)
    for i, p in enumerate(_poses(V)):
        write_obj(tmp_path / f"p{i + 1}.obj", _with_slivers(p, F)[0], Fm)
    assert main(["transfer", "--source", str(tmp_path / "ref.obj"), "--target", str(tmp_path / "ref.obj"),
                 "--poses", str(tmp_path / "p1.obj"), str(tmp_path / "p2.obj"), "--format", "npz",
                 "-o", str(tmp_path / "out"), "-q"]) == 0
    out = np.load(tmp_path / "out" / "sequence.npz", allow_pickle=False)["vertices"]
    diag = bbox_diagonal(V)
    for X in out:           # (the OBJ text rounds the written places along the edge to about 1e-9)
        assert np.abs(X[m] - (X[a] + 0.3 * (X[b] - X[a]))).max() <= 1e-8 * diag
        assert np.abs(X[k] - (X[a] + 0.15 * (X[b] - X[a]))).max() <= 1e-8 * diag
