"""Per-triangle frames and deformation gradients (Sumner & Popovic 2004, section 3).

For triangle ``(v1, v2, v3)`` a fourth vertex is added along the normal,
scaled by the square root of twice the area,

    v4 = v1 + (v2 - v1) x (v3 - v1) / sqrt(|(v2 - v1) x (v3 - v1)|),

and the frame is ``V = [v2 - v1, v3 - v1, v4 - v1]`` (3 x 3, edges as columns).
The deformation gradient from a reference to a deformed triangle is
``S = V_def @ inv(V_ref)``.

Degenerate (zero-area) triangles have a singular frame; their inverse is
replaced by the pseudo-inverse so no NaN or inf is produced, and
:func:`degenerate_faces` reports them so solvers can drop them.
"""

from __future__ import annotations

import numpy as np

#: relative area below which a triangle counts as degenerate
DEGENERATE_RTOL = 1e-12


def face_normals_raw(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unnormalized face normals ``(m, 3)``: ``(v2 - v1) x (v3 - v1)``."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces)
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals ``(m, 3)`` (zero for degenerate faces)."""
    n = face_normals_raw(vertices, faces)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def fourth_vertices(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The paper's auxiliary vertices ``v4 (m, 3)``; ``v4 = v1`` for degenerate faces."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces)
    n = face_normals_raw(V, F)
    length = np.sqrt(np.linalg.norm(n, axis=1, keepdims=True))
    return V[F[:, 0]] + np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def frames(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle frames ``(m, 3, 3)``: columns ``v2 - v1``, ``v3 - v1``, ``v4 - v1``."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces)
    v1 = V[F[:, 0]]
    e1 = V[F[:, 1]] - v1
    e2 = V[F[:, 2]] - v1
    n = np.cross(e1, e2)
    length = np.sqrt(np.linalg.norm(n, axis=1, keepdims=True))
    e3 = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return np.stack([e1, e2, e3], axis=2)


#: triangles per block of the blocked per-triangle computations (:func:`reference_inverses`,
#: :func:`degenerate_faces`): their temporaries stay in the cache instead of going through memory,
#: which made these steps grow about 2.5x faster than the mesh from 700 k to 2.8 M triangles
BLOCK = 1 << 15


def blocks(m: int):
    """Slices ``(a, a + BLOCK)`` covering ``range(m)``, for blocked per-triangle computations."""
    return (slice(a, min(a + BLOCK, m)) for a in range(0, m, BLOCK))


def degenerate_faces(vertices: np.ndarray, faces: np.ndarray, rtol: float = DEGENERATE_RTOL) -> np.ndarray:
    """Boolean mask ``(m,)`` of triangles whose area is negligible for the mesh size (the extent of
    the vertices the faces use: a vertex no face uses, far away, does not make every triangle small)."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces)
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    W = V if used.all() else V[used]
    scale = float(np.ptp(W, axis=0).max()) if len(W) else 1.0
    limit = rtol * (scale or 1.0) ** 2
    out = np.empty(len(F), bool)
    for b in blocks(len(F)):
        out[b] = np.linalg.norm(face_normals_raw(V, F[b]), axis=1) <= limit
    return out


def inverse_frames(frames_: np.ndarray) -> np.ndarray:
    """Batched inverse of frames ``(m, 3, 3)``; pseudo-inverse where singular.

    Closed form: for columns ``a, b, c`` the rows of the inverse are
    ``b x c``, ``c x a``, ``a x b`` divided by ``det = a . (b x c)``.
    """
    F = np.asarray(frames_, np.float64)
    a, b, c = F[:, :, 0], F[:, :, 1], F[:, :, 2]
    bc, ca, ab = np.cross(b, c), np.cross(c, a), np.cross(a, b)
    det = np.einsum("ij,ij->i", a, bc)
    scale = np.einsum("mij,mij->m", F, F) ** 1.5
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    out = np.stack([bc, ca, ab], axis=1)
    out[ok] /= det[ok, None, None]
    if (~ok).any():
        out[~ok] = np.linalg.pinv(F[~ok])
    return out


def reference_inverses(vertices: np.ndarray, faces: np.ndarray, compiled: bool = False) -> np.ndarray:
    """``inverse_frames(frames(vertices, faces))`` ``(m, 3, 3)``, computed :data:`BLOCK` triangles at
    a time (the same values: each triangle's arithmetic is its own).  ``compiled``: in one pass of
    :mod:`dtviewer.core._assembly_kernels` (numba; the same arithmetic to rounding, numpy's
    pseudo-inverse for a singular frame), for big meshes."""
    F = np.asarray(faces)
    if compiled:
        from . import _assembly_kernels

        out, bad = np.empty((len(F), 3, 3)), np.zeros(len(F), bool)
        V = np.ascontiguousarray(vertices, np.float64)
        _assembly_kernels.reference_inverses(V, np.ascontiguousarray(F), out, bad)
        if bad.any():
            out[bad] = inverse_frames(frames(V, F[bad]))
        return out
    out = np.empty((len(F), 3, 3))
    for b in blocks(len(F)):
        out[b] = inverse_frames(frames(vertices, F[b]))
    return out


def deformation_gradients(ref_vertices: np.ndarray, def_vertices: np.ndarray, faces: np.ndarray,
                          ref_inverse: np.ndarray | None = None) -> np.ndarray:
    """Deformation gradients ``S (m, 3, 3)`` with ``S = V_def @ inv(V_ref)``.

    Parameters
    ----------
    ref_vertices, def_vertices : (n, 3) reference and deformed positions
    faces : (m, 3)
    ref_inverse : optional precomputed ``inverse_frames(frames(ref, faces))``
    """
    if ref_inverse is None:
        ref_inverse = inverse_frames(frames(ref_vertices, faces))
    return np.matmul(frames(def_vertices, faces), ref_inverse)


def frame_operator_coefficients(ref_inverse: np.ndarray) -> np.ndarray:
    """Coefficients ``G (m, 4, 3)`` with ``T = X @ G`` for ``X = [x1 x2 x3 x4]`` (3 x 4).

    ``G = D @ inv(V_ref)`` with ``D = [[-1, -1, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]]``,
    so that the gradient of a deformed triangle is linear in its four vertices.
    """
    Vi = np.asarray(ref_inverse)
    G = np.empty((Vi.shape[0], 4, 3))
    G[:, 1:] = Vi
    G[:, 0] = -Vi.sum(axis=1)
    return G
