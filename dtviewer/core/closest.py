"""Closest points on a triangle surface, vectorized.

:func:`closest_point_on_triangles` is Ericson's region test ("Real-Time
Collision Detection", 5.1.5) over arrays of (point, triangle) pairs.

:class:`SurfaceQuery` answers "closest point of the surface to each of these
points", optionally restricted to triangles whose normal is within 90 degrees
of a given direction per point (the correspondence's *valid* closest point).
Candidates come from a k-d tree over triangle centroids: the ``k`` nearest
centroids are tested exactly, and the answer is *certified*: every triangle
not tested has its centroid at least as far as the ``k``-th one, so its
distance is at least ``|p - c_k| - r_max`` (``r_max`` the largest
centroid-to-corner distance of the surface).  Points whose best distance
exceeds that bound are queried again with twice as many candidates, up to
``max_candidates``; past that cap the best found is returned (for the
restricted query, a point with no compatible triangle among the candidates
gets ``valid = False``).  With ``max_candidates >= n_faces`` the answer is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gradients import face_normals


def closest_point_on_triangles(P: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Closest points ``(..., 3)`` of triangles ``(A, B, C)`` to points ``P`` (all ``(..., 3)``, broadcast).

    Ericson's Voronoi-region test, with the coordinates as separate arrays
    (several times faster than dot products over a last axis of 3).
    Degenerate triangles are handled (the answer is the closest of their
    edges' points).
    """
    P, A, B, C = (np.asarray(x, np.float64) for x in (P, A, B, C))
    shape = np.broadcast_shapes(P.shape, A.shape, B.shape, C.shape)
    a = [A[..., i] for i in range(3)]
    ab = [B[..., i] - a[i] for i in range(3)]
    ac = [C[..., i] - a[i] for i in range(3)]
    ap = [P[..., i] - a[i] for i in range(3)]

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    d1, d2 = dot(ab, ap), dot(ac, ap)
    aa, cc, bc = dot(ab, ab), dot(ac, ac), dot(ab, ac)
    d3, d4 = d1 - aa, d2 - bc          # ab.(p - b), ac.(p - b)
    d5, d6 = d1 - bc, d2 - cc          # ab.(p - c), ac.(p - c)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    # result = a + s ab + t ac; regions applied from lowest to highest priority
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        s, t = vb / denom, vc / denom                                   # face interior
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)             # edge bc
        u = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        s, t = np.where(m, 1.0 - u, s), np.where(m, u, t)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)                           # edge ac
        u = d2 / (d2 - d6)
        s, t = np.where(m, 0.0, s), np.where(m, u, t)
        m = (d6 >= 0) & (d5 <= d6)                                      # vertex c
        s, t = np.where(m, 0.0, s), np.where(m, 1.0, t)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)                           # edge ab
        u = d1 / (d1 - d3)
        s, t = np.where(m, u, s), np.where(m, 0.0, t)
        m = (d3 >= 0) & (d4 <= d3)                                      # vertex b
        s, t = np.where(m, 1.0, s), np.where(m, 0.0, t)
        m = (d1 <= 0) & (d2 <= 0)                                       # vertex a
        s, t = np.where(m, 0.0, s), np.where(m, 0.0, t)
    out = np.empty(shape)
    for i in range(3):
        out[..., i] = a[i] + ab[i] * s + ac[i] * t
    bad = ~np.isfinite(out).all(axis=-1)
    if bad.any():  # degenerate triangle: best of the three edges' closest points
        Pb, Ab, Bb, Cb = (np.broadcast_to(x, shape)[bad] for x in (P, A, B, C))
        cands = np.stack([_closest_on_segment(Pb, Ab, Bb), _closest_on_segment(Pb, Bb, Cb),
                          _closest_on_segment(Pb, Cb, Ab)], axis=-2)
        d = np.linalg.norm(cands - Pb[..., None, :], axis=-1)
        out[bad] = np.take_along_axis(cands, d.argmin(-1)[..., None, None], axis=-2)[..., 0, :]
    return out


def _closest_on_segment(P, A, B):
    ab = B - A
    L = np.einsum("...i,...i->...", ab, ab)
    t = np.divide(np.einsum("...i,...i->...", P - A, ab), L, out=np.zeros_like(L), where=L > 0)
    return A + ab * np.clip(t, 0.0, 1.0)[..., None]


@dataclass
class ClosestResult:
    """Per query point: ``points (q, 3)``, ``distances (q,)``, ``faces (q,)`` (-1 when none),
    ``valid (q,)`` bool (a compatible triangle was found), ``certified (q,)`` bool (provably the
    closest among all compatible triangles)."""

    points: np.ndarray
    distances: np.ndarray
    faces: np.ndarray
    valid: np.ndarray
    certified: np.ndarray


def _subdivision_samples(corners: np.ndarray, radius: np.ndarray, r_ref: float):
    """Sample points on triangles so every surface point is within ``r_ref`` of a sample of its own
    triangle: triangle ``t`` is cut into ``s_t^2`` similar copies (``s_t = ceil(r_t / r_ref)``) and
    sampled at their centroids.  Returns ``(points (q, 3), face (q,), r_s)`` with ``r_s`` the
    achieved sample radius (``max r_t / s_t``)."""
    m = len(corners)
    s = np.maximum(1, np.ceil(radius / max(r_ref, 1e-300) - 1e-9)).astype(np.int64)
    pts, fid = [corners.mean(axis=1)[s == 1]], [np.flatnonzero(s == 1)]
    for level in np.unique(s[s > 1]):
        faces = np.flatnonzero(s == level)
        i, j = np.meshgrid(np.arange(level), np.arange(level), indexing="ij")
        up = (i + j) <= level - 1
        dn = (i + j) <= level - 2
        uv = np.concatenate([np.stack([i[up] + 1 / 3, j[up] + 1 / 3], 1),
                             np.stack([i[dn] + 2 / 3, j[dn] + 2 / 3], 1)]) / level    # (level^2, 2)
        c = corners[faces]
        P = c[:, None, 0] + uv[None, :, 0, None] * (c[:, None, 1] - c[:, None, 0]) \
            + uv[None, :, 1, None] * (c[:, None, 2] - c[:, None, 0])
        pts.append(P.reshape(-1, 3))
        fid.append(np.repeat(faces, len(uv)))
    r_s = float((radius / s).max()) if m else 0.0
    return np.concatenate(pts), np.concatenate(fid), r_s


#: (point, candidate) pairs from which a candidate test runs compiled (numba): below it the
#: vectorized test is fast enough and a process need not load numba
COMPILED_MIN_PAIRS = 1 << 20


def compiled_available() -> bool:
    """True when numba can be imported (the ``[fast]`` extra): big queries test candidates compiled."""
    from .linalg import numba_available

    return numba_available()


class SurfaceQuery:
    """Closest-point queries against one triangle surface ``V (n, 3)``, ``F (m, 3)``.

    ``sample_radius``: large triangles are represented in the candidate tree by
    several samples so that no point of a triangle is farther than this from
    one of its samples (default: twice the median centroid-to-corner distance);
    this keeps the certification bound tight on meshes with uneven triangles.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, sample_radius: float | None = None) -> None:
        self.V = np.asarray(vertices, np.float64)
        self.F = np.asarray(faces, np.int64)
        self.corners = self.V[self.F]                          # (m, 3, 3)
        self.centroids = self.corners.mean(axis=1)
        self.normals = face_normals(self.V, self.F)
        radius = np.linalg.norm(self.corners - self.centroids[:, None], axis=2).max(axis=1)
        if sample_radius is None:
            sample_radius = 2.0 * float(np.median(radius)) if len(radius) else 1.0
        self.samples, self.sample_face, self.r_max = _subdivision_samples(self.corners, radius,
                                                                          sample_radius)
        from scipy.spatial import cKDTree   # imported when needed: scipy.spatial is slow to import

        self.tree = cKDTree(self.samples)

    @property
    def n_faces(self) -> int:
        return len(self.F)

    def _test(self, P: np.ndarray, idx: np.ndarray, normals: np.ndarray | None, big: bool = False):
        """Best candidate per row of ``idx (q, k)`` (face indices): (points, dist, face).  From
        :data:`COMPILED_MIN_PAIRS` (point, candidate) pairs on (in this call, or with ``big`` in the
        whole query it is a chunk of), with numba installed, the compiled test
        (:mod:`dtviewer.core._closest_kernels`: the same arithmetic, no temporaries)."""
        if (big or idx.size >= COMPILED_MIN_PAIRS) and compiled_available():
            from ._closest_kernels import best_candidates

            use = normals is not None
            return best_candidates(np.ascontiguousarray(P, np.float64),
                                   np.ascontiguousarray(normals if use else P, np.float64), use,
                                   np.ascontiguousarray(idx, np.int64), self.corners, self.normals)
        tri = self.corners[idx]                               # (q, k, 3, 3)
        cp = closest_point_on_triangles(P[:, None, :], tri[:, :, 0], tri[:, :, 1], tri[:, :, 2])
        diff = cp - P[:, None, :]
        d = np.sqrt(np.einsum("qki,qki->qk", diff, diff))
        if normals is not None:
            ok = np.einsum("qki,qi->qk", self.normals[idx], normals) > 0
            d = np.where(ok, d, np.inf)
        j = d.argmin(axis=1)
        rows = np.arange(len(P))
        return cp[rows, j], d[rows, j], idx[rows, j]

    #: points queried at a time: the candidate tests hold about ``k x 1.5`` kB per point
    CHUNK = 65536

    def query(self, points: np.ndarray, normals: np.ndarray | None = None, *, k: int = 8,
              max_candidates: int = 64) -> ClosestResult:
        """Closest surface points to ``points (q, 3)``.

        ``normals (q, 3)``: when given, only triangles whose normal has a positive
        dot product with the point's normal count (within 90 degrees).
        ``k``: candidate samples per point at first; doubled for uncertified
        points up to ``max_candidates``.  Points are answered :attr:`CHUNK` at a time
        (each independently: the same answers, bounded temporaries).
        """
        P = np.asarray(points, np.float64).reshape(-1, 3)
        Nrm = None if normals is None else np.asarray(normals, np.float64).reshape(-1, 3)
        # a query of many points is big even when each chunk is not: its chunks test compiled
        big = len(P) * max(int(k), 1) >= COMPILED_MIN_PAIRS
        if len(P) > self.CHUNK:
            parts = [self._query(P[i:i + self.CHUNK], None if Nrm is None else Nrm[i:i + self.CHUNK],
                                 k, max_candidates, big) for i in range(0, len(P), self.CHUNK)]
            return ClosestResult(*(np.concatenate([getattr(r, f) for r in parts])
                                   for f in ("points", "distances", "faces", "valid", "certified")))
        return self._query(P, Nrm, k, max_candidates, big)

    def _query(self, P: np.ndarray, Nrm: np.ndarray | None, k: int, max_candidates: int,
               big: bool = False) -> ClosestResult:
        q = len(P)
        n_s = len(self.samples)
        out_p = np.zeros((q, 3))
        out_d = np.full(q, np.inf)
        out_f = np.full(q, -1, np.int64)
        cert = np.zeros(q, bool)
        todo = np.arange(q)
        kk = min(max(int(k), 1), n_s)
        while todo.size:
            dk, idx = self.tree.query(P[todo], k=kk, workers=-1)
            if kk == 1:
                dk, idx = dk[:, None], idx[:, None]
            p_, d_, f_ = self._test(P[todo], self.sample_face[idx], None if Nrm is None else Nrm[todo], big)
            better = d_ < out_d[todo]
            sel = todo[better]
            out_p[sel], out_d[sel], out_f[sel] = p_[better], d_[better], f_[better]
            if kk >= n_s:
                cert[todo] = True
                break
            done = out_d[todo] <= dk[:, -1] - self.r_max
            cert[todo[done]] = True
            if kk >= max_candidates:
                break
            todo = todo[~done]
            kk = min(2 * kk, n_s, max(max_candidates, 1))
        return ClosestResult(out_p, out_d, out_f, out_f >= 0, cert)
