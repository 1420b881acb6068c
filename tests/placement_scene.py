"""A body with separate parts sitting on it (eyes, a hat), a differently proportioned source of the
same triangulation, and poses with a known answer: the placement tests' meshes.

The body is a capped tube along x (:func:`meshes.cylinder`); two small spheres sit on its surface
near the far end (the eyes) and a third floats above it (the hat).  The source is the target
stretched per axis (:data:`STRETCH`): the same triangles, so the identity map applies, but other
proportions, so a part moved by its source region's displacement times the size ratio lands
elsewhere than the body carries it.
"""

from __future__ import annotations

import numpy as np

from meshes import cylinder

#: the source is the target with coordinates scaled by this
STRETCH = np.array([1.0, 1.4, 0.75])
EYE_RADIUS = 0.05


def sphere(radius: float, centre, subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices, np.float64) + centre, np.asarray(s.faces, np.int64)


def scene(hat: bool = True) -> dict:
    """``V, F`` the target (body, eye, eye[, hat]); ``parts`` the vertex slices of each;
    ``source`` the stretched mesh (the hat left out: the map does not reach it); ``pairs``."""
    Vb, Fb = cylinder(16, 12)
    pieces = [(Vb, Fb)]
    for a in (0.6, -0.6):                                  # on the surface, near the far end
        r = 0.3 + 0.8 * EYE_RADIUS                         # (sunk a little into the body)
        pieces.append(sphere(EYE_RADIUS, [1.8, r * np.cos(a), r * np.sin(a)]))
    if hat:
        pieces.append(sphere(0.08, [1.85, 0.0, 0.5]))
    V, F, parts, n = [], [], [], 0
    for Vp, Fp in pieces:
        parts.append(slice(n, n + len(Vp)))
        V.append(Vp)
        F.append(Fp + n)
        n += len(Vp)
    V, F = np.vstack(V), np.vstack(F)
    m_src = len(F) - (len(pieces[-1][1]) if hat else 0)
    n_src = parts[-1].start if hat else len(V)
    source = (V[:n_src] * STRETCH, F[:m_src])
    pairs = np.stack([np.arange(m_src)] * 2, axis=1)
    return dict(V=V, F=F, parts=parts, source=source, pairs=pairs)


def kabsch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion ``(R, t)`` taking points ``A (k, 3)`` closest to ``B (k, 3)``: ``B ~ A R^T + t``."""
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - R @ ca


def carried(V_ref: np.ndarray, V_posed: np.ndarray, body: slice, point: np.ndarray, k: int = 40):
    """The rigid motion of the ``k`` body vertices nearest ``point`` from ``V_ref`` to ``V_posed``."""
    near = np.argsort(np.linalg.norm(V_ref[body] - point, axis=1))[:k] + body.start
    return kabsch(V_ref[near], V_posed[near])


def body_pose(S: dict, V: np.ndarray, bend: float, twist: float, rigid_eyes: bool = True) -> np.ndarray:
    """``V`` (the source's vertices) with the body bent and twisted, each other part carried rigidly
    by the body vertices nearest it (the eyes move with the head)."""
    from meshes import bend_twist

    body = S["parts"][0]
    P = V.copy()
    P[body] = bend_twist(V[body], bend, twist)
    for sl in S["parts"][1:]:
        if sl.stop > len(V):
            continue
        R, t = carried(V, P, body, V[sl].mean(0))
        P[sl] = V[sl] @ R.T + t
    return P


def cards(V: np.ndarray, F: np.ndarray, count: int, seed: int = 0):
    """``count`` cards ``(vertices, faces)`` (8 vertices, 6 triangles each) off the surface of
    ``V, F``: each at a triangle's centroid (distinct triangles, spread at random), lifted along its
    normal by a fifth of the card's length, lying along the triangle's first edge."""
    from dtviewer.core.meshio import bbox_diagonal

    rng = np.random.default_rng(seed)
    diag = bbox_diagonal(V)
    length = 0.01 * diag
    faces = rng.choice(len(F), size=count, replace=False)
    a, b, c = (V[F[faces, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    u = b - a
    u -= (u * n).sum(1, keepdims=True) * n
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    base = (a + b + c) / 3.0 + 0.2 * length * n
    s = np.array([0.0, 1.0, 2.0, 3.0]) / 3.0 * length          # 4 rows of 2 vertices: 3 quads
    Vc = np.concatenate([base[:, None, :] + s[None, :, None] * w[:, None, :]
                         + side * 0.15 * length * u[:, None, :] for side in (-1.0, 1.0)], axis=1)  # (count, 8, 3)
    quad = np.array([[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6]])
    Fc = quad[None] + 8 * np.arange(count)[:, None, None]
    return Vc.reshape(-1, 3), Fc.reshape(-1, 3), faces
