"""A decimated stand-in for a big mesh, and carrying a deformation from it back to the full mesh.

The correspondence of a big source (:func:`dtviewer.core.correspondence.correspond_iter` with
``CorrespondenceParams.coarse_above``) runs its closest-point schedule on a decimated copy of
the source and only its last step on the full mesh; these are the two pieces it needs:

- :func:`decimate`: quadric-error decimation (Garland & Heckbert 1997) through the
  ``fast-simplification`` package (the ``[fast]`` extra);
- :func:`carry`: each full-mesh point follows the closest triangle of the decimated reference,
  by that triangle's deformation gradient: ``p' = c' + T (p - c)``, with ``c`` the closest
  point, ``c'`` the same barycentric point of the deformed triangle and ``T`` its deformation
  gradient (:func:`dtviewer.core.gradients.deformation_gradients`).  A similarity of the coarse
  mesh is carried exactly.
"""

from __future__ import annotations

import threading

import numpy as np

from .closest import SurfaceQuery
from .gradients import degenerate_faces, deformation_gradients

#: fast-simplification keeps its mesh in module state: one decimation at a time
_LOCK = threading.Lock()


def decimation_available() -> bool:
    """True when the ``fast-simplification`` package (``pip install 'dtviewer[fast]'``) imports."""
    try:
        import fast_simplification  # noqa: F401
    except ImportError:
        return False
    return True


def decimate(vertices: np.ndarray, faces: np.ndarray, n_triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadric-error decimation of ``(V (n, 3), F (m, 3))`` to about ``n_triangles`` triangles.

    Returns ``(Vc (nc, 3) float64, Fc (mc, 3) int64)``: every vertex of ``Vc`` is used by a face
    of ``Fc`` and no face repeats a vertex, except that a mesh of no more than ``n_triangles``
    triangles is returned unchanged (copied).  Raises ``ImportError`` naming the extra when
    ``fast-simplification`` is missing.
    """
    V = np.ascontiguousarray(vertices, np.float64)
    F = np.ascontiguousarray(faces, np.int64)
    if len(F) <= n_triangles:
        return V.copy(), F.copy()
    try:
        import fast_simplification
    except ImportError:
        raise ImportError("decimating a big source needs the fast-simplification package: "
                          "pip install 'dtviewer[fast]'") from None
    # degenerate triangles (no area, no surface) stall the decimator: it cannot collapse around them
    Vc, Fc = V, F[~degenerate_faces(V, F)]
    # the decimator stops when its error threshold schedule runs out, which happens early on very
    # regular flat meshes (a subdivided surface): a new pass starts the schedule again
    for _ in range(DECIMATION_PASSES):
        with _LOCK:
            Vc, Fc = fast_simplification.simplify(Vc, Fc.astype(np.int32), target_count=int(n_triangles))
        Vc, Fc = np.asarray(Vc, np.float64), np.asarray(Fc, np.int64).reshape(-1, 3)
        if len(Fc) <= 1.1 * n_triangles:
            break
    return collapse_slivers(Vc, Fc)


#: decimation passes at most (:func:`decimate`)
DECIMATION_PASSES = 4


def triangle_quality(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Shape quality ``(m,)`` of each triangle: ``4 sqrt(3) area / (sum of squared edge lengths)``,
    1 for an equilateral triangle, 0 for a degenerate one."""
    V, F = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    edges = np.sum((b - a) ** 2, axis=1) + np.sum((c - b) ** 2, axis=1) + np.sum((a - c) ** 2, axis=1)
    return np.divide(2.0 * np.sqrt(3.0) * area2, edges, out=np.zeros(len(F)), where=edges > 0)


#: triangles of a decimated mesh worse than this are collapsed (:func:`collapse_slivers`)
SLIVER_QUALITY = 1e-3


def collapse_slivers(vertices: np.ndarray, faces: np.ndarray, min_quality: float = SLIVER_QUALITY,
                     rounds: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Remove near-degenerate triangles from ``(V (n, 3), F (m, 3))``: each round collapses the
    shortest edge of every triangle of quality below ``min_quality`` (:func:`triangle_quality`)
    whose two vertices no other collapse of the round touches, to its midpoint; triangles left
    with a repeated vertex or repeating another triangle's vertices are dropped.  Quadric
    decimation leaves such slivers in flat regions (three corners on a line), and their
    deformation gradients make the correspondence's system numerically singular.  After
    ``rounds`` rounds the remaining slivers are dropped.

    Returns ``(V', F')`` with every vertex used by a face.
    """
    V = np.array(vertices, np.float64)
    F = np.array(faces, np.int64)
    for round_ in range(rounds + 1):           # it always ends at a break, its faces cleaned
        F = _clean_faces(F)
        q = triangle_quality(V, F)
        bad = np.flatnonzero(q < min_quality)
        if bad.size == 0:
            break
        if round_ == rounds:
            F = np.delete(F, bad, axis=0)
            break
        bad = bad[np.argsort(q[bad], kind="stable")]
        corner = F[bad]                                              # (b, 3)
        length = np.stack([np.sum((V[corner[:, (i + 1) % 3]] - V[corner[:, i]]) ** 2, axis=1)
                           for i in range(3)], axis=1)
        k = length.argmin(axis=1)
        a = corner[np.arange(len(bad)), k]
        b = corner[np.arange(len(bad)), (k + 1) % 3]
        rep = np.arange(len(V))
        touched = np.zeros(len(V), bool)
        for u, v in zip(a.tolist(), b.tolist()):                     # worst first, disjoint collapses
            if touched[u] or touched[v]:
                continue
            touched[u] = touched[v] = True
            rep[v] = u
            V[u] = 0.5 * (V[u] + V[v])
        F = rep[F]
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    new = np.cumsum(used) - 1
    return V[used], new[F]


def _clean_faces(F: np.ndarray) -> np.ndarray:
    """``F`` without triangles that repeat a vertex or repeat an earlier triangle's vertex set."""
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    return F[np.sort(first)]


def nearest_vertices(points: np.ndarray, vertices: np.ndarray, point_normals: np.ndarray | None = None,
                     vertex_normals: np.ndarray | None = None, k: int = 16) -> np.ndarray:
    """Index ``(q,)`` of the nearest of ``vertices (n, 3)`` to each of ``points (q, 3)``.

    With ``point_normals (q, 3)`` and ``vertex_normals (n, 3)``: the nearest of the ``k`` nearest
    whose normal is within 90 degrees of the point's (a point on one side of a thin part does not
    take a vertex of the other side), else the nearest.
    """
    from scipy.spatial import cKDTree

    P = np.asarray(points, np.float64)
    V = np.asarray(vertices, np.float64)
    tree = cKDTree(V)
    if point_normals is None or vertex_normals is None:
        return tree.query(P)[1].astype(np.int64)
    k = min(k, len(V))
    _, idx = tree.query(P, k=k)
    idx = idx.reshape(len(P), k)
    ok = np.einsum("qkj,qj->qk", np.asarray(vertex_normals, np.float64)[idx], np.asarray(point_normals)) > 0
    first = np.where(ok.any(axis=1), ok.argmax(axis=1), 0)
    return idx[np.arange(len(P)), first].astype(np.int64)


#: candidate triangles per carried point (the closest of them carries it; it need not be the
#: certified closest: neighbouring triangles carry a point almost alike)
CARRY_CANDIDATES = 8


def carry(points: np.ndarray, ref_vertices: np.ndarray, faces: np.ndarray, def_vertices: np.ndarray,
          normals: np.ndarray | None = None) -> np.ndarray:
    """Carry ``points (q, 3)`` from a coarse reference ``(ref_vertices (n, 3), faces (m, 3))`` to its
    deformed state ``def_vertices (n, 3)``: ``(q, 3)`` positions.

    Each point follows the closest of :data:`CARRY_CANDIDATES` nearby reference triangles:
    ``p' = c' + T (p - c)`` (see the module docstring).  ``normals (q, 3)``: the points' surface
    normals; only triangles facing the same way (within 90 degrees) carry a point, so a point
    of a thin part is not carried by the part's other side.  A point with no such triangle
    among the candidates takes the closest one of any orientation.
    """
    P = np.asarray(points, np.float64)
    R = np.asarray(ref_vertices, np.float64)
    D = np.asarray(def_vertices, np.float64)
    F = np.asarray(faces, np.int64)
    query = SurfaceQuery(R, F)
    res = query.query(P, normals, k=CARRY_CANDIDATES, max_candidates=CARRY_CANDIDATES)
    if normals is not None and not res.valid.all():
        miss = np.flatnonzero(~res.valid)
        any_side = query.query(P[miss], k=CARRY_CANDIDATES, max_candidates=CARRY_CANDIDATES)
        res.points[miss], res.faces[miss] = any_side.points, any_side.faces
    f = res.faces
    a, b, c = R[F[f, 0]], R[F[f, 1]], R[F[f, 2]]
    bary = _barycentric(res.points, a, b, c)                              # (q, 3)
    corners = D[F[f]]                                                     # (q, 3, 3)
    moved = np.einsum("qk,qki->qi", bary, corners)
    T = deformation_gradients(R, D, F)[f]                                 # (q, 3, 3)
    return moved + np.einsum("qij,qj->qi", T, P - res.points)


def _barycentric(p, a, b, c):
    """Barycentric coordinates ``(q, 3)`` of ``p`` in triangles ``(a, b, c)`` (each ``(q, 3)``);
    a degenerate triangle gives its first corner."""
    e1, e2, d = b - a, c - a, p - a
    d11 = np.einsum("qi,qi->q", e1, e1)
    d12 = np.einsum("qi,qi->q", e1, e2)
    d22 = np.einsum("qi,qi->q", e2, e2)
    d1 = np.einsum("qi,qi->q", d, e1)
    d2 = np.einsum("qi,qi->q", d, e2)
    den = d11 * d22 - d12 * d12
    ok = den > 1e-300
    safe = np.where(ok, den, 1.0)
    v = np.where(ok, (d22 * d1 - d12 * d2) / safe, 0.0)
    w = np.where(ok, (d11 * d2 - d12 * d1) / safe, 0.0)
    return np.stack([1.0 - v - w, v, w], axis=1)
