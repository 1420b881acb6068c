"""Vertices that only zero-area triangles use.

A zero-area (degenerate) triangle has no deformation gradient, so the transfer drops its pairs: a
vertex that only such triangles use (a vertex in the middle of an edge, used by the collinear
sliver ``a, b, m`` alone) gets no equation and was left at its reference position, off its edge in
every pose (horse with such a vertex: 2-5 % of the diagonal away, at 2.3 and 4.4 times the edge's
length along it).  :func:`degenerate_followers` works out, once per mesh, where each such vertex
sits relative to two other vertices of one of its degenerate triangles (its position along the line
through them, plus the small offset from that line, in the reference), and :func:`follow` puts it
there in each solved pose: it stays on its edge, at its place along it.  No other vertex moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gradients import degenerate_faces


@dataclass
class Followers:
    """Rounds of followers: in round ``r``, vertex ``v[r][i]`` is placed at
    ``X[p] + t (X[q] - X[p]) + offset`` from ``p[r][i]`` and ``q[r][i]`` (vertices of the surface or of
    an earlier round)."""

    v: list[np.ndarray]
    p: list[np.ndarray]
    q: list[np.ndarray]
    t: list[np.ndarray]
    offset: list[np.ndarray]

    @property
    def vertices(self) -> np.ndarray:
        """Every vertex placed (in placing order)."""
        return np.concatenate(self.v) if self.v else np.zeros(0, np.int64)


def degenerate_followers(vertices: np.ndarray, faces: np.ndarray, exclude=None,
                         degenerate: np.ndarray | None = None) -> Followers | None:
    """The vertices ``(V (n, 3), F (m, 3))`` only zero-area triangles use, each with the two other
    corners ``p, q`` of the first such triangle (in file order) whose other corners are already
    placed (used by a triangle of non-zero area, pinned, or placed in an earlier round) at distinct
    positions; its position along the line ``p -> q`` as ``t`` (0 at ``p``, 1 at ``q``) and its offset
    from that line (zero for a collinear sliver).  ``exclude``: vertices never placed (pins; others may follow them).  A
    vertex with no such triangle (a zero-area triangle on its own) is left out.  None when there is
    no such vertex."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64).reshape(-1, 3)
    deg = degenerate_faces(V, F) if degenerate is None else np.asarray(degenerate, bool)
    if not deg.any():
        return None
    n = len(V)
    known = np.zeros(n, bool)
    known[F[~deg].ravel()] = True
    wanted = np.zeros(n, bool)
    wanted[F[deg].ravel()] = True
    wanted &= ~known
    if exclude is not None:                  # pinned: where it is asked to be, and known from there
        pinned = np.asarray(exclude, np.int64).ravel()
        wanted[pinned] = False
        known[pinned] = True
    if not wanted.any():
        return None
    Fd = F[deg]
    # each degenerate triangle three times: (vertex, the other two corners), in file order
    corner = np.concatenate([Fd[:, [c, (c + 1) % 3, (c + 2) % 3]] for c in range(3)])
    order = np.argsort(np.tile(np.arange(len(Fd)), 3), kind="stable")
    corner = corner[order]
    corner = corner[wanted[corner[:, 0]]]
    out = Followers([], [], [], [], [])
    while len(corner):
        v, p, q = corner.T
        d = V[q] - V[p]
        length2 = np.einsum("ij,ij->i", d, d)
        ok = known[p] & known[q] & (length2 > 0)
        if not ok.any():
            break
        first = np.unique(v[ok], return_index=True)[1]
        take = np.flatnonzero(ok)[first]
        v, p, q, d, length2 = v[take], p[take], q[take], d[take], length2[take]
        t = np.einsum("ij,ij->i", V[v] - V[p], d) / length2
        offset = V[v] - (V[p] + t[:, None] * d)
        out.v.append(v)
        out.p.append(p)
        out.q.append(q)
        out.t.append(t)
        out.offset.append(offset)
        known[v] = True
        corner = corner[~known[corner[:, 0]]]
    return out if out.v else None


def follow(X: np.ndarray, followers: Followers | None) -> np.ndarray:
    """Place the followers in ``X (..., n, 3)`` (solved poses, in place); returns ``X``."""
    if followers is None:
        return X
    for v, p, q, t, offset in zip(followers.v, followers.p, followers.q, followers.t, followers.offset):
        Xp = X[..., p, :]
        X[..., v, :] = Xp + t[:, None] * (X[..., q, :] - Xp) + offset
    return X
