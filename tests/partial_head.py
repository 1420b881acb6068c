"""A closed head-like surface, a face mask cut from it, and poses with a known answer.

The known-answer pair for partial maps: the source is the mask (the front
triangles of the head), the target the whole head, with the same geometry.
A pose is a smooth displacement field of the head's surface: a raised brow,
an opened jaw, a smile, defined as functions of each vertex's direction on
the unit sphere the head is made from, so the same pose applies to any
triangulation of the head (the remeshed target).  Its ``reach`` sets where
the field fades out: ``inner``/``outer`` levels of that direction's z; with
the default reach the field vanishes well inside the mask (the masked part
alone deforms, so the posed whole head is the right answer for the
transfer); a lower reach lets the deformation cross the mask's border into
the head (what a real face mask's border does), where only a smooth
continuation can be expected.

Axes: x to the side, y up, z forward (the face looks along +z).
"""

from __future__ import annotations

import numpy as np

#: the mask: triangles whose centroid's sphere direction has z above this
MASK_Z = 0.3
#: the jaw hinge: x axis through this point; the mouth line's height
HINGE = np.array([0.0, -0.2, -0.15])
MOUTH_Y = -0.35
#: default fade of the pose fields (sphere-direction z): zero below INNER, full above OUTER
INNER, OUTER = 0.5, 0.7


def _rotation(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def egg(D: np.ndarray) -> np.ndarray:
    """Head points ``(n, 3)`` for unit directions ``D (n, 3)``: an egg, deeper at the front, with a nose."""
    x, y, z = D.T
    front = np.clip(z, 0.0, None)
    r = 1.0 + 0.12 * np.exp(-(x ** 2 + (y + 0.05) ** 2) / 0.012) * front      # the nose
    return np.stack([0.8 * x * r, 1.1 * y * r, np.where(z > 0, 1.15, 1.0) * z * r], axis=1)


def head(subdivisions: int = 4, rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed head ``(V (n, 3), F (m, 3), D (n, 3))``: an icosphere (rotated by ``rotation``
    for another triangulation of the same surface) mapped through :func:`egg`; ``D`` are the
    vertices' unit directions."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    D = np.asarray(s.vertices, np.float64)
    if rotation is not None:
        D = D @ np.asarray(rotation).T
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    return egg(D), np.asarray(s.faces, np.int64), D


def mask_faces(F: np.ndarray, D: np.ndarray, level: float = MASK_Z) -> np.ndarray:
    """Boolean ``(m,)``: the triangles of the face mask (front, centroid direction z > level)."""
    c = D[F].mean(axis=1)
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    return c[:, 2] > level


def cut(V: np.ndarray, F: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sub-mesh of faces ``keep``: ``(V', F', vertex index into V (n',))``."""
    used = np.unique(F[keep])
    local = np.full(len(V), -1, np.int64)
    local[used] = np.arange(len(used))
    return V[used], local[F[keep]], used


def _fade(t: np.ndarray, inner: float, outer: float) -> np.ndarray:
    s = np.clip((t - inner) / (outer - inner), 0.0, 1.0)
    return s * s * (3 - 2 * s)


POSES = ("brow_raise", "jaw_open", "smile")


def pose(V: np.ndarray, D: np.ndarray, name: str, amount: float = 1.0, inner: float = INNER,
         outer: float = OUTER) -> np.ndarray:
    """Head vertices ``V (n, 3)`` (directions ``D``) in pose ``name`` at ``amount``; the field fades
    from full at direction-z ``outer`` to zero at ``inner``."""
    x, y, z = D.T
    reach = _fade(z, inner, outer)
    if name == "brow_raise":
        g = np.exp(-(x / 0.5) ** 2 - ((y - 0.42) / 0.16) ** 2) * reach
        return V + amount * 0.06 * g[:, None] * np.array([0.0, 1.0, 0.2])
    if name == "jaw_open":
        below = 1.0 / (1.0 + np.exp((V[:, 1] - MOUTH_Y) / 0.03))
        w = below * reach
        R = _rotation([1, 0, 0], np.radians(16.0 * amount))
        J = (V - HINGE) @ R.T + HINGE
        return V + w[:, None] * (J - V)
    if name == "smile":
        out = V.copy()
        for s in (-1.0, 1.0):
            g = np.exp(-((x - s * 0.28) / 0.16) ** 2 - ((y - MOUTH_Y) / 0.12) ** 2) * reach
            out += amount * g[:, None] * np.array([s * 0.03, 0.045, -0.01])
        return out
    raise ValueError(f"unknown pose {name!r}; choose one of {', '.join(POSES)}")


def border_vertices(F: np.ndarray, matched: np.ndarray) -> np.ndarray:
    """Vertices ``(b,)`` used by both a matched and an unmatched triangle (``matched (m,)`` bool)."""
    a = np.zeros(F.max() + 1, bool)
    b = np.zeros(F.max() + 1, bool)
    a[F[matched].ravel()] = True
    b[F[~matched].ravel()] = True
    return np.flatnonzero(a & b)


def ring_distance(F: np.ndarray, seeds: np.ndarray, n: int) -> np.ndarray:
    """Edge-graph hop count ``(n,)`` of every vertex from ``seeds`` (inf where unreachable)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    G = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    G = ((G + G.T) > 0).astype(float)
    return dijkstra(G, indices=seeds, min_only=True, unweighted=True)
