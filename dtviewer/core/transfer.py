"""Deformation transfer (Sumner & Popovic 2004, section 4).

Given a target reference mesh, a triangle map ``M`` of ``(s, t)`` pairs and a
deformed source, find the deformed target vertices ``x`` minimizing

    sum_{(s, t) in M} || S_s - T_t(x) ||_F^2

where ``S_s`` is source triangle ``s``'s deformation gradient and
``T_t(x) = [x2-x1, x3-x1, x4-x1] inv(V_t)`` the target's, linear in the
target's vertices and the auxiliary fourth vertices ``x4``.

The matrix depends only on the target reference and ``M``, so it is built and
factorized once (:class:`Transfer`); each pose then costs the source
gradients, one sparse product for the right-hand side and one
back-substitution for x, y and z together.

Elimination of the fourth vertices.  Each ``x4_t`` appears only in the rows of
its own triangle ``t``, so the columns ``A4`` of the least-squares matrix
``A = [Av A4]`` are mutually orthogonal and ``A4^T A4 = D`` is diagonal.
Minimizing over ``x4`` exactly leaves ``Av^T P Av x = Av^T P c`` with the
projector ``P = I - A4 D^-1 A4^T``: a system of the target's vertex count
with the same vertex solution as the full one.

Placement.  Gradients fix each connected component up to a translation.
One vertex per component is held while solving and the component is then
translated.  A target of one part (wholly matched) follows ``anchor``:

- ``"centroid"`` (default): the target's centroid follows the source's
  centroid displacement, scaled by the ratio of the references' bounding-box
  diagonals;
- ``"none"``: the centroid stays at the target reference's;
- ``"vertex:K"`` (or an int ``K``): target vertex ``K`` stays at its reference
  position.

A target of several parts (connected components with an equation: a body
and its eyes, teeth, a prop): one part, the root, takes the anchor rule (the
largest by area the map reaches; its centroid rule over the source vertices
its pairs use).  With ``"vertex:K"`` on another part every moving part is then
shifted alike so that ``K`` is held (a part of one or two triangles cannot
lead: its host points' rigid motion is undetermined); when some part has pins,
the part of ``K`` is the root (refused when the map does not reach that part:
it cannot turn, so what follows it would not).  Every other part follows the
part it sits on, as the eye follows the head: in order (the pinned parts
placed as they are, then the others by decreasing area) each part's host is
the nearest part placed before it, and the part's weighted centroid goes where
the host's solved surface carries it: the least-squares rigid motion
(reference to solved) of the :data:`NEIGHBOURHOOD` host triangles nearest the
part, applied at the part's reference centroid.  Where the map reaches the
part, the source's own motion of the part against its neighbourhood is added:
the source part's displacement beyond the rigid motion of the source
triangles paired with those host triangles, in that motion's frame (so eyes
that roll in the source still roll), scaled, and turned with the host's
motion (with fewer than 3 pairs on those host triangles, a host the map does
not reach or its unmatched region, against the pairs nearest the contact of
the host or of its nearest ancestor with pairs).  A self-transfer therefore gives every part back exactly; a rigid
motion of the source carries every part rigidly whatever the proportions;
and ``"none"`` / ``"vertex:K"`` hold the root only, the other parts still
following it.  A part with pins is not translated (but is a host); a vertex
no equation holds moves as the root's centroid.
Positional constraints (``constraints=`` target vertex indices, with
per-pose positions) are eliminated from the unknowns, so they change the
right-hand side only: no refactorization per pose.

Partial maps.  A target triangle that no pair names (the source covers only
part of the target: a face mask driving a whole head) adds the identity term
``w_u || T_t(x) - I ||_F^2`` (``unmatched_weight``): its deformation gradient
stays the identity, so the region keeps its shape and follows the matched
region.  The rows touch only the triangle's own fourth vertex, so the
elimination above stays exact; their right-hand side is constant, folded
into one precomputed vector, and the matrix still depends only on the target
reference and the map.  With ``unmatched_weight=0`` unmatched triangles get
no equation (a vertex that no matched triangle uses is held at its reference
position and follows the anchor's translation).

Placement of a partly matched target (``unmatched_weight > 0`` and some
triangles unmatched): the unmatched part says nothing about where the target
is, so a part holding unmatched triangles is placed by the pair rule, linear
in the pose: the target triangles' centroids of its pairs, each pair weighed by
a weight set once from the reference (1, falling to 0 over the
:data:`BAND_RINGS` rings of vertices around the unmatched region, where the
band of extra pairs a correspondence adds along its border lies), move as the
source triangles' centroids of the same pairs, with the same weights, scaled
by the least-squares size ratio of the two weighted centroid sets.  Point
for point, so a localized motion (an opening jaw) is not read as a shift of
the whole (the skull stays), and a mask that moves as a whole moves the whole
head; and a smooth motion stays smooth (the medians per coordinate this
replaces changed their middle pair from frame to frame).  The pair rule is not
the centroid rule of a wholly matched part (horse -> camel: 2 % of the diagonal
apart), so a part whose unmatched share of area is below
:data:`UNMATCHED_SHARE` blends the two weights, the centroid rule's by ``1 -
share / UNMATCHED_SHARE``: one unmatched triangle (a double-sided face) changes
nothing measurable.  A part the map does not reach (a prop, an unmatched
eyeball) follows its host as above and, since its solve keeps its reference
orientation, is also turned about its weighted centroid by that rigid motion;
a part following it is carried by the turn too (the fit of its host points
composed with it), so a chain of parts follows a rigid motion rigidly.  One
the map covers wholly keeps the centroid rule.  When every target triangle is
matched nothing changes.

Frame.  The solve measures the target from the centre of its bounding box and each source pose
from the source reference's (:func:`_frame_origin`), and adds the target's back to every output:
a mesh far from the origin for its size keeps the accuracy it has at the origin (pinned vertices
are written at exactly the positions given).

Axes.  The source's gradients are measured in the target's axes: when the triangle map turns the
source onto the target by one of the 24 axis rotations (Z-up vs Y-up, facing +X vs -Z; within
:data:`dtviewer.core.align.AXIS_TOLERANCE_DEG`), the source reference and every pose are turned by
that exact rotation first (``S' = R S R^T``), :attr:`Transfer.orientation` says so; near the
identity nothing changes.

Seams.  A target cut at seams (vertices at exactly the same position, each
side's triangles using its own copy) is solved on its welded mesh
(:mod:`dtviewer.core.weld`): one unknown per position, faces re-indexed for
the system, every output the welded result copied back to each copy (the
file's vertex order and count are kept).  Pins on copies of one position are
one pin; the centroids count each position once (on the source too).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .align import map_orientation, turn_points
from .gradients import (blocks, degenerate_faces, frame_operator_coefficients, frames, inverse_frames,
                        reference_inverses)
from .linalg import Factor, estimate_factor_seconds, multi_solve_available, ordering_kept, spmm_add
from .meshio import Mesh, as_mesh, bbox_diagonal, surface_points
from .memory import check_memory, estimate_transfer_bytes
from .progress import LONG_CALL, Progress, Work, run
from .regions import unmatched_faces
from .slivers import degenerate_followers, follow
from .errors import DtviewerError
from .weld import OpeningCut, opening_cut, weld


#: default weight ``w_u`` of the identity term on target triangles the map does not reach
UNMATCHED_WEIGHT = 0.1
#: rings of target vertices around the unmatched region over which the placement's pair weights
#: rise from 0 to 1 (a partly matched target, see the module docstring)
BAND_RINGS = 3
#: host triangles nearest a part whose motion it follows (a target of several parts)
NEIGHBOURHOOD = 48
#: the unmatched share of a part's area from which its placement is the pair rule alone (below it,
#: blended with the centroid rule of a wholly matched part, which it is at 0; see the docstring)
UNMATCHED_SHARE = 0.05


class TransferError(DtviewerError):
    """Inputs that cannot be transferred (mapping missing or mismatched...)."""


def check_unmatched_weight(weight) -> float:
    """``weight`` as a float, or :class:`TransferError` when it is not finite and >= 0."""
    try:
        w = float(weight)
    except (TypeError, ValueError):
        raise TransferError(f"unmatched weight {weight!r} is not a number") from None
    if not (np.isfinite(w) and w >= 0):
        raise TransferError(f"unmatched weight {weight!r} must be a finite number >= 0 "
                            "(0: unmatched target triangles get no equation)")
    return w


def unmatched_triangles(target_vertices: np.ndarray, target_faces: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Indices ``(u,)`` of the non-degenerate target triangles that no pair of ``pairs (k, 2)`` names."""
    return unmatched_faces(target_vertices, target_faces, np.asarray(pairs, np.int64).reshape(-1, 2)[:, 1])


def identity_mapping(n_faces: int) -> np.ndarray:
    """The identity triangle map ``(n_faces, 2)``: ``(i, i)`` for every face."""
    idx = np.arange(n_faces, dtype=np.int64)
    return np.stack([idx, idx], axis=1)


def _check_mapping(mapping, n_source_faces: int | None, n_target_faces: int) -> np.ndarray:
    M = np.asarray(mapping)
    if M.ndim != 2 or M.shape[1] != 2 or len(M) == 0:
        raise TransferError(f"the triangle map must be a non-empty (k, 2) array of (source, target) "
                            f"triangle pairs, got shape {M.shape}")
    if not np.issubdtype(M.dtype, np.integer):
        raise TransferError("the triangle map must hold integer triangle indices")
    M = M.astype(np.int64)
    if M[:, 1].min() < 0 or M[:, 1].max() >= n_target_faces:
        raise TransferError(f"the triangle map names target triangle {int(M[:, 1].max())} but the target "
                            f"has {n_target_faces}; the correspondence belongs to another target mesh")
    if n_source_faces is not None and (M[:, 0].min() < 0 or M[:, 0].max() >= n_source_faces):
        raise TransferError(f"the triangle map names source triangle {int(M[:, 0].max())} but the source "
                            f"has {n_source_faces}; the correspondence belongs to another source mesh")
    return M


def parse_anchor(anchor) -> tuple[str, int | None]:
    """``"centroid" | "none" | "vertex:K" | K`` -> ``(mode, K)``."""
    if isinstance(anchor, (int, np.integer)) and not isinstance(anchor, bool):
        return "vertex", int(anchor)
    text = str(anchor).strip().lower()
    if text in ("centroid", "none"):
        return text, None
    if text.startswith("vertex:"):
        try:
            return "vertex", int(text.split(":", 1)[1])
        except ValueError:
            pass
    raise TransferError(f"anchor {anchor!r} is not one of centroid, none, vertex:K")


def assemble(target_vertices: np.ndarray, target_faces: np.ndarray, pairs: np.ndarray
             ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Least-squares blocks ``Av (3k, n)`` and ``A4 (3k, m)`` of the transfer.

    Row ``3p + c`` of ``[Av A4] @ X`` is column ``c`` of ``T_t`` (for one
    coordinate), for pair ``p = (s, t)``; the matching right-hand side row is
    ``S_s[:, c]``.  ``X`` stacks the ``n`` target vertices, then the ``m``
    fourth vertices.
    """
    V = np.asarray(target_vertices, np.float64)
    F = np.asarray(target_faces, np.int64)
    n, m = len(V), len(F)
    G = frame_operator_coefficients(inverse_frames(frames(V, F)))  # (m, 4, 3)
    t = pairs[:, 1]
    k = len(pairs)
    rows = (3 * np.arange(k)[:, None] + np.arange(3)[None, :])  # (k, 3)
    Gt = G[t]  # (k, 4, 3)
    r_v = np.repeat(rows[:, None, :], 3, axis=1)  # (k, 3 corners, 3 cols)
    c_v = np.repeat(F[t][:, :, None], 3, axis=2)
    Av = sp.csr_matrix((Gt[:, :3, :].ravel(), (r_v.ravel(), c_v.ravel())), shape=(3 * k, n))
    A4 = sp.csr_matrix((Gt[:, 3, :].ravel(), (rows.ravel(), np.repeat(t, 3))), shape=(3 * k, m))
    return Av, A4


def projected_blocks(target_vertices: np.ndarray, target_faces: np.ndarray, compiled: bool | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The transfer's per-triangle blocks with the fourth vertex eliminated, for triangles ``F (t, 3)``
    of ``V (n, 3)``: ``H (t, 3, 3)`` and ``KB (t, 3, 3)``.

    With ``G`` the triangle's :func:`~dtviewer.core.gradients.frame_operator_coefficients` (rows
    ``G3`` for its corners, ``g`` for its fourth vertex), the fourth vertex, which no other triangle
    shares, is eliminated from the least-squares rows of every pair on the triangle:
    ``H[i, c] = G3[i, c] - (G3[i] . g / g . g) g[c]`` is the row of corner ``i`` of ``R = Av^T P``
    (``P`` the projector that eliminates the fourth vertices, see :func:`assemble`) in the column of
    gradient column ``c``, and ``KB = H G3^T = G3 G3^T - (G3 g)(G3 g)^T / g . g`` (symmetric) is the
    triangle's block of ``K = Av^T P Av`` per unit weight of its rows: a triangle with ``w`` pairs
    adds ``w KB``.  The same matrices as the sparse products of :meth:`Transfer.full_system`'s
    blocks, without forming them.

    ``compiled``: one pass of :mod:`dtviewer.core._assembly_kernels` (the same arithmetic to
    rounding; a singular frame's triangle gets numpy's pseudo-inverse); None (default): from
    :data:`COMPILED_FROM` triangles on, when numba is installed."""
    F = np.asarray(target_faces)
    if _compiled(len(F)) if compiled is None else compiled:
        from . import _assembly_kernels

        V = np.ascontiguousarray(target_vertices, np.float64)
        Fc = np.ascontiguousarray(F)
        H, KB, bad = np.empty((len(F), 3, 3)), np.empty((len(F), 3, 3)), np.zeros(len(F), bool)
        _assembly_kernels.projected_blocks(V, Fc, H, KB, bad)
        if bad.any():
            H[bad], KB[bad] = projected_blocks(V, Fc[bad], compiled=False)
        return H, KB
    H, KB = np.empty((len(F), 3, 3)), np.empty((len(F), 3, 3))
    for b in blocks(len(F)):                                  # temporaries in the cache
        G = frame_operator_coefficients(inverse_frames(frames(target_vertices, F[b])))
        G3, g = G[:, :3, :], G[:, 3, :]
        a = np.einsum("tic,tc->ti", G3, g)
        a_over = a / np.einsum("tc,tc->t", g, g)[:, None]
        H[b] = G3 - a_over[:, :, None] * g[:, None, :]
        kb = np.einsum("tic,tjc->tij", G3, G3) - a_over[:, :, None] * a[:, None, :]
        KB[b] = 0.5 * (kb + kb.transpose(0, 2, 1))
    return H, KB


def _index_dtype(*sizes: int):
    """int32 when every index and count fits (half the memory traffic of int64), else int64."""
    return np.int32 if max(sizes) < 2**31 - 1 else np.int64


#: triangles (or pairs) from which the transfer's set-up computes its per-triangle blocks and
#: scatters them compiled (:mod:`dtviewer.core._assembly_kernels`, numba): below it numpy's arrays
#: fit the cache and a process need not load numba, whose import and kernels cost about half a
#: second of CPU.  Camel self-transfers: at 700 k triangles the compiled set-up took 2.8 s against
#: numpy's 2.4 s (the loading is more than it saves there), at 1.1 M 6.0 s against 11.5 s (CPU:
#: 3.5 s against 5.9 s), at 2.8 M 9.3 s against 13.2 s
COMPILED_FROM = 1_000_000


def _compiled(count: int) -> bool:
    """Whether set-up steps over ``count`` triangles run compiled (:data:`COMPILED_FROM`)."""
    from .linalg import numba_available

    return count >= COMPILED_FROM and numba_available()


def _scatter_blocks(B: np.ndarray, rows: np.ndarray, cols: np.ndarray, shape, compiled: bool = False
                    ) -> sp.csr_matrix:
    """The sum of blocks ``B (t, r, c)`` placed at rows ``rows (t, r)`` and columns ``cols (t, c)``
    (CSR, ``shape``; a negative row is left out).  ``compiled``: each row's entries placed by a
    count and sorted within the row (:func:`dtviewer.core._assembly_kernels.csr_blocks`: no COO
    sort of the whole; equal columns summed in the blocks' order, so a symmetric sum of symmetric
    blocks is exactly symmetric); else SciPy's COO -> CSR conversion."""
    t, r, c = B.shape
    index = _index_dtype(*shape, B.size)
    if compiled:
        from . import _assembly_kernels

        indptr, indices, data = _assembly_kernels.csr_blocks(
            np.ascontiguousarray(rows, index), np.ascontiguousarray(cols, index),
            np.ascontiguousarray(B, np.float64), shape[0])
        M = sp.csr_matrix((data, indices, indptr.astype(index)), shape=shape)
        M.has_sorted_indices = True
        M.has_canonical_format = True
        return M
    R = np.repeat(np.asarray(rows, index)[:, :, None], c, axis=2).ravel()
    C = np.repeat(np.asarray(cols, index)[:, None, :], r, axis=1).ravel()
    vals = B.ravel()
    if R.size and R.min() < 0:
        on = R >= 0
        R, C, vals = R[on], C[on], vals[on]
    return sp.csr_matrix((vals, (R, C)), shape=shape)


def _split_free_fixed(K: sp.csr_matrix, free: np.ndarray, fixed: np.ndarray
                      ) -> tuple[sp.csc_matrix, sp.csr_matrix]:
    """``K[free][:, free]`` (CSC) and ``K[free][:, fixed]`` (CSR) of an exactly symmetric ``K`` (CSR,
    sorted columns) in one compiled pass over its rows: the free block's CSR arrays are its CSC
    ones (it is symmetric), so neither block is sorted or transposed."""
    from . import _assembly_kernels

    n = K.shape[0]
    index = K.indices.dtype
    col_free = np.full(n, -1, index)
    col_free[free] = np.arange(len(free), dtype=index)
    col_fixed = np.full(n, -1, index)
    col_fixed[fixed] = np.arange(len(fixed), dtype=index)
    pa, ia, da, pb, ib, db = _assembly_kernels.split_columns(
        K.indptr, K.indices, K.data, np.asarray(free, index), col_free, col_fixed)
    nf = len(free)
    K_ff = sp.csc_matrix((da, ia, pa.astype(index)), shape=(nf, nf))
    K_ff.has_sorted_indices = True
    K_fc = sp.csr_matrix((db, ib, pb.astype(index)), shape=(nf, len(fixed)))
    K_fc.sort_indices()             # (the fixed vertices are not in increasing order)
    return K_ff, K_fc


def rhs_from_gradients(S: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Right-hand side ``C (3k, 3)`` for source gradients ``S (m_s, 3, 3)``."""
    return np.ascontiguousarray(S[pairs[:, 0]].transpose(0, 2, 1)).reshape(-1, 3)


def _centroids(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle centroids ``(k, 3)`` of faces ``F (k, 3)`` of vertices ``V (n, 3)``."""
    return (V[F[:, 0]] + V[F[:, 1]] + V[F[:, 2]]) / 3.0


def _ring_hops(F: np.ndarray, seeds: np.ndarray, n: int, rings: int) -> np.ndarray:
    """Edge hops ``(n,)`` of every vertex of faces ``F`` from ``seeds``, counted up to ``rings`` (``rings``
    for every vertex farther away or unreachable)."""
    hops = np.full(n, float(rings))
    if not len(seeds) or rings <= 0:
        return hops
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    G = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    G = G + G.T
    reached = np.zeros(n, bool)
    reached[seeds] = True
    hops[seeds] = 0.0
    for h in range(1, rings):
        grown = (G @ reached.astype(np.float64)) > 0
        new = grown & ~reached
        hops[new] = h
        reached |= new
    return hops


def _corner_mean(F: np.ndarray, n: int) -> sp.csr_matrix:
    """``(k, n)``: row ``i`` averages the three corners of triangle ``F[i]`` (its centroid)."""
    k = len(F)
    return sp.csr_matrix((np.full(3 * k, 1.0 / 3.0), (np.repeat(np.arange(k), 3), F.ravel())), shape=(k, n))


def _svd_rotations(C: np.ndarray) -> np.ndarray:
    """The rotations ``R (..., 3, 3)`` maximizing ``tr(R C)`` for cross-covariances ``C (..., 3, 3)``
    by the SVD (Kabsch: ``R = V diag(1, 1, d) U^T``, ``d`` the sign making ``det R = 1``): the
    answer the closed form below is checked against, and its fallback."""
    U, _, Vt = np.linalg.svd(C)
    d = np.where(np.linalg.det(np.matmul(U, Vt)) < 0, -1.0, 1.0)
    Vt[..., 2, :] *= d[..., None]
    return np.matmul(np.swapaxes(Vt, -1, -2), np.swapaxes(U, -1, -2))


#: :func:`_rotations` takes the closed form where the two largest eigenvalues of Horn's matrix are
#: at least this far apart, relative to the largest (there the rotation is well determined: within
#: 3e-13 of the exact one, and of the SVD's where that is as accurate); nearer, the SVD (a rank-1 or
#: zero covariance: collinear or coincident points, a single point)
ROTATION_GAP = 1e-3
#: Laguerre steps :func:`_rotations` takes at most (from the upper bound: 4-6 to rounding)
LAGUERRE_STEPS = 16
#: matrices :func:`_rotations` works on at once (its arrays stay in the cache: 8192 took half the
#: time per matrix of 65536)
ROTATION_CHUNK = 1 << 13
#: fewer matrices than this :func:`_rotations` leaves to the SVD (its few hundred array operations
#: cost 0.2 ms however few the matrices; the SVDs of 128 about as much)
ROTATION_MIN = 128


def _minors4(m) -> tuple:
    """The 2 x 2 minors of the top two rows ``s0..s5`` and of the bottom two ``c0..c5`` of the 4 x 4
    matrices ``m (16, k)`` (row-major entries, one matrix per column)."""
    return (m[0] * m[5] - m[4] * m[1], m[0] * m[6] - m[4] * m[2], m[0] * m[7] - m[4] * m[3],
            m[1] * m[6] - m[5] * m[2], m[1] * m[7] - m[5] * m[3], m[2] * m[7] - m[6] * m[3],
            m[8] * m[13] - m[12] * m[9], m[8] * m[14] - m[12] * m[10], m[8] * m[15] - m[12] * m[11],
            m[9] * m[14] - m[13] * m[10], m[9] * m[15] - m[13] * m[11], m[10] * m[15] - m[14] * m[11])


def _det4(m) -> np.ndarray:
    """The determinants ``(k,)`` of the 4 x 4 matrices ``m (16, k)``."""
    s0, s1, s2, s3, s4, s5, c0, c1, c2, c3, c4, c5 = _minors4(m)
    return s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0


def _adjugate4(m) -> np.ndarray:
    """The adjugates ``(16, k)`` of the 4 x 4 matrices ``m (16, k)`` (row-major entries, one
    matrix per column), from their 2 x 2 minors (:func:`_minors4`)."""
    s0, s1, s2, s3, s4, s5, c0, c1, c2, c3, c4, c5 = _minors4(m)
    A = np.empty_like(m)
    A[0] = m[5] * c5 - m[6] * c4 + m[7] * c3
    A[1] = m[2] * c4 - m[1] * c5 - m[3] * c3
    A[2] = m[13] * s5 - m[14] * s4 + m[15] * s3
    A[3] = m[10] * s4 - m[9] * s5 - m[11] * s3
    A[4] = m[6] * c2 - m[4] * c5 - m[7] * c1
    A[5] = m[0] * c5 - m[2] * c2 + m[3] * c1
    A[6] = m[14] * s2 - m[12] * s5 - m[15] * s1
    A[7] = m[8] * s5 - m[10] * s2 + m[11] * s1
    A[8] = m[4] * c4 - m[5] * c2 + m[7] * c0
    A[9] = m[1] * c2 - m[0] * c4 - m[3] * c0
    A[10] = m[12] * s4 - m[13] * s2 + m[15] * s0
    A[11] = m[9] * s2 - m[8] * s4 - m[11] * s0
    A[12] = m[5] * c1 - m[4] * c3 - m[6] * c0
    A[13] = m[0] * c3 - m[1] * c1 + m[2] * c0
    A[14] = m[13] * s1 - m[12] * s3 - m[14] * s0
    A[15] = m[8] * s3 - m[9] * s1 + m[10] * s0
    return A


def _rotations(C: np.ndarray) -> np.ndarray:
    """:func:`_svd_rotations` of ``C (..., 3, 3)`` in closed form (Horn 1987): the rotation is that of
    the unit quaternion ``q`` maximizing ``q^T N q``, ``N`` the symmetric 4 x 4 matrix of ``C``'s
    entries, so ``q`` is the eigenvector of ``N``'s largest eigenvalue ``l``.  ``l`` is the
    largest root of ``N``'s characteristic polynomial ``l^4 - 2 |C|^2 l^2 - 8 det(C) l + det(N)``,
    found by Laguerre's iteration from the upper bound ``sqrt(3) |C|`` (all four roots are real,
    so it falls monotonically onto the largest, cubically); ``q`` is the adjugate of ``N - l I``
    (rank one, ``q q^T`` times the product of the other eigenvalues' distances to ``l``) applied to
    its own largest column, an inverse-iteration step that leaves ``q`` right to rounding even
    where ``l`` is a little off.  Elementwise over the stacked matrices, a few hundred array operations in
    all, against one LAPACK call per matrix.  A reflection (``det C < 0``) needs nothing more:
    the quaternion is always a rotation, the best one (Kabsch's ``d = -1``); a planar set
    (``det C = 0``, a flat card) is as any other.  Where the rotation is not well determined,
    the gap to the second eigenvalue below :data:`ROTATION_GAP` of ``l`` (bounded below by
    ``P'(l) / (4 l^2)``: ``P'(l)`` is the product of the three distances, and the product of the
    other two is at most ``(2 l)^2``; a rank-1 or zero covariance, collinear or coincident points,
    a one-point set), or the iteration not settled, the matrix takes :func:`_svd_rotations`, the
    answer before, exactly.  On the horse with 5,000 cards no fit falls back.  Fewer than
    :data:`ROTATION_MIN` matrices go to the SVD whole (there it is the faster)."""
    flat = C.reshape(-1, 3, 3)
    if len(flat) < ROTATION_MIN:
        return _svd_rotations(C)
    return _rotations_soa(np.ascontiguousarray(flat.reshape(-1, 9).T)).T.reshape(C.shape)


def _rotations_soa(c: np.ndarray) -> np.ndarray:
    """:func:`_rotations` with the matrices as columns: ``c (9, k)`` (row ``3 i + j`` entry ``(i, j)``
    of every matrix) to ``R (9, k)`` alike, :data:`ROTATION_CHUNK` columns at a time (the layout
    the stacked fits make and use: no transposes)."""
    k = c.shape[1]
    if k < ROTATION_MIN:
        return np.ascontiguousarray(_svd_rotations(c.T.reshape(-1, 3, 3)).reshape(k, 9).T)
    R = np.empty((9, k))
    for i in range(0, k, ROTATION_CHUNK):
        R[:, i: i + ROTATION_CHUNK] = _rotations_columns(c[:, i: i + ROTATION_CHUNK])
    return R


def _rotations_chunk(C: np.ndarray) -> np.ndarray:
    """:func:`_rotations` of ``C (k, 3, 3)`` by the closed form whatever ``k`` (tests)."""
    return _rotations_columns(np.ascontiguousarray(C.reshape(-1, 9).T)).T.reshape(C.shape)


def _rotations_columns(C: np.ndarray) -> np.ndarray:
    """The closed form of :func:`_rotations` on ``C (9, k)`` (one matrix per column of each array
    operation), ``(9, k)``."""
    with np.errstate(all="ignore"):         # (the columns not usable are the SVD's, below)
        return _rotations_columns_of(C)


def _rotations_columns_of(C: np.ndarray) -> np.ndarray:
    c = C
    k = c.shape[1]
    # scaled by the largest entry first: |C|^2 of entries near 1e-160 or 1e160 under- or overflows
    big = np.abs(c).max(axis=0)
    usable = np.isfinite(big) & (big > 0)
    c = c / np.where(usable, big, 1.0)
    norm = np.sqrt(np.einsum("ik,ik->k", c, c))
    c = c / np.where(usable, norm, 1.0)                                     # |C| = 1 from here
    xx, xy, xz, yx, yy, yz, zx, zy, zz = c
    N = np.empty((16, k))
    N[0] = xx + yy + zz
    N[1] = N[4] = yz - zy
    N[2] = N[8] = zx - xz
    N[3] = N[12] = xy - yx
    N[5] = xx - yy - zz
    N[6] = N[9] = xy + yx
    N[7] = N[13] = zx + xz
    N[10] = yy - xx - zz
    N[11] = N[14] = yz + zy
    N[15] = zz - xx - yy
    # the characteristic polynomial l^4 - 2 l^2 + k1 l + k0
    k1 = -8.0 * (xx * (yy * zz - yz * zy) - xy * (yx * zz - yz * zx) + xz * (yx * zy - yy * zx))
    k0 = _det4(N)
    top = np.sqrt(3.0)
    lam = np.full(k, top)
    with np.errstate(all="ignore"):
        for settled in [False] * (LAGUERRE_STEPS - 1) + [True]:
            l2 = lam * lam
            P = (l2 - 2.0) * l2 + k1 * lam + k0
            dP = 4.0 * lam * (l2 - 1.0) + k1
            ddP = 12.0 * l2 - 4.0
            den = dP + np.sqrt(np.maximum(3.0 * (3.0 * dP * dP - 4.0 * P * ddP), 0.0))
            step = np.where(den > 0, 4.0 * P / den, 0.0)
            lam = np.clip(lam - step, 0.0, top)
            if settled or not (np.abs(step[usable]) > 1e-9).any():
                break
        # the last step small, l above the deflated cubic's roots (its derivatives at l, P'(l),
        # 6 l^2 - 2 and 8 l, all positive), and the gap wide enough
        l2 = lam * lam
        dP = 4.0 * lam * (l2 - 1.0) + k1
        good = usable & (np.abs(step) <= 1e-9) & (6.0 * l2 > 2.0) & (dP >= 4.0 * ROTATION_GAP * l2 * lam)
        N[[0, 5, 10, 15]] -= lam
        A = _adjugate4(N).reshape(4, 4, k)
        d = np.abs(A[[0, 1, 2, 3], [0, 1, 2, 3]])                         # (4, k): c q_i^2
        col = np.where(d[0] >= d[1], 0, 1)
        col = np.where(d[2] > np.take_along_axis(d, col[None], 0)[0], 2, col)
        col = np.where(d[3] > np.take_along_axis(d, col[None], 0)[0], 3, col)
        q = np.take_along_axis(A, col[None, None, :], axis=1)[:, 0]        # (4, k)
        q = np.einsum("ijk,jk->ik", A, q)
        q /= np.sqrt(np.einsum("ik,ik->k", q, q))
        good &= np.isfinite(q).all(axis=0)
    w, x, y, z = q
    R = np.empty((9, k))
    R[0] = w * w + x * x - y * y - z * z
    R[4] = w * w - x * x + y * y - z * z
    R[8] = w * w - x * x - y * y + z * z
    R[1], R[3] = 2.0 * (x * y - w * z), 2.0 * (x * y + w * z)
    R[2], R[6] = 2.0 * (x * z + w * y), 2.0 * (x * z - w * y)
    R[5], R[7] = 2.0 * (y * z - w * x), 2.0 * (y * z + w * x)
    bad = np.flatnonzero(~good)
    if len(bad):
        R[:, bad] = _svd_rotations(C[:, bad].T.reshape(-1, 3, 3)).reshape(-1, 9).T
    return R


def _rigid_fit(Y0c: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotations ``R (b, 3, 3)`` and centroids ``mu (b, 3)`` of the least-squares rigid motions
    taking the centred reference points ``Y0c (k, 3)`` to ``Y (b, k, 3)`` (``y ~ R y0 + mu``, Kabsch;
    the rotation of the cross-covariance by :func:`_rotations`)."""
    mu = Y.mean(axis=1)
    C = np.einsum("ki,bkj->bij", Y0c, Y - mu[:, None, :])
    return _rotations(C), mu


def _fit_operators(rows: np.ndarray, counts: np.ndarray, n: int) -> dict:
    """The operators of :func:`_rigid_fits` for point sets that are centroids of triangles: the
    triangles ``rows (k, 3)`` (vertex indices into ``n`` vertices), set ``i`` the ``counts[i]``
    from the sum of the counts before it.  Given the sets' reference points ``Y0 (k, 3)`` (set with
    ``reference``)."""
    G = _corner_mean(rows, n)
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    set_of = np.repeat(np.arange(len(counts)), counts)
    return dict(G=G, starts=starts, counts=counts, set_of=set_of)


def _fit_reference(ops: dict, Y0: np.ndarray) -> None:
    """Complete :func:`_fit_operators`' ``ops`` with the reference points ``Y0 (k, 3)`` (each set's
    rows): ``mu0 (p, 3)`` the sets' centroids, ``Y0c`` the points centred, and ``M (3 p, n)`` whose
    rows ``3 i + c`` take vertices to ``sum_k Y0c[k, c] (G X)[k]`` of set ``i``, ``A (p, n)`` to
    its centroid, stacked (``MA``): the fits' cross-covariances and centroids are one sparse
    product per batch."""
    counts, starts, set_of, G = ops["counts"], ops["starts"], ops["set_of"], ops["G"]
    mu0 = np.add.reduceat(Y0, starts, axis=0) / counts[:, None]
    Y0c = Y0 - mu0[set_of]
    k, p = len(Y0), len(counts)
    S = sp.csr_matrix((Y0c.T.ravel(), ((3 * set_of[None, :] + np.arange(3)[:, None]).ravel(),
                                       np.tile(np.arange(k), 3))), shape=(3 * p, k))
    A = sp.csr_matrix((1.0 / counts[set_of], (set_of, np.arange(k))), shape=(p, k))
    ops.update(mu0=mu0, Y0c_sum=np.add.reduceat(Y0c, starts, axis=0), MA=(sp.vstack([S, A]) @ G).tocsr())


def _rigid_fits(ops: dict, Xf: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_rigid_fit` of many point sets at once (:func:`_fit_reference`'s ``ops``): the
    rotations ``R (p, b, 3, 3)`` and centroids ``mu (p, b, 3)`` taking each set's centred reference
    points to its points ``G X`` in the ``b`` poses ``Xf (n, 3 b)`` (each vertex's row the poses'
    coordinates); :func:`_rigid_fits_soa`'s, transposed."""
    R, mu = _rigid_fits_soa(ops, Xf, b)
    return R.transpose(2, 3, 0, 1), mu.transpose(1, 2, 0)


def _rigid_fits_soa(ops: dict, Xf: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_rigid_fits` with the sets and poses last: ``R (3, 3, p, b)``, ``mu (3, p, b)``.  The
    cross-covariance ``sum_k Y0c_k (Y_k - mu)^T`` is ``M X`` less ``(sum_k Y0c_k) mu^T`` (0 to
    rounding), both from one sparse product; the rotations by :func:`_rotations_soa`."""
    p = len(ops["counts"])
    MAX = np.asarray(ops["MA"] @ Xf)
    mu = MAX[3 * p:].reshape(p, b, 3).transpose(2, 0, 1)                    # (3, p, b)
    C = np.empty((3, 3, p, b))
    np.multiply(ops["Y0c_sum"].T[:, None, :, None], mu[None], out=C)
    np.subtract(MAX[: 3 * p].reshape(p, 3, b, 3).transpose(1, 3, 0, 2), C, out=C)
    return _rotations_soa(C.reshape(9, p * b)).reshape(3, 3, p, b), mu


def _turning(parts: np.ndarray, hosts: np.ndarray, turns: np.ndarray, labels: np.ndarray,
             n_comp: int) -> dict | None:
    """What :meth:`Transfer._part_shifts` needs to turn the following ``parts`` that ``turns`` marks
    (the map does not reach them: their solve keeps their reference orientation) by their host's
    rigid motion, and to carry a part following one of them by that turn too: ``host_turns`` whether
    each following part's host turns, ``of`` each part's index among the turning ones (-1: it does not
    turn), ``turning`` their indices among the following parts, ``parts`` theirs, ``vertices`` their
    vertices (a slice when they are consecutive) and ``index`` each one's index among the turning
    parts.  None when no part turns."""
    if not turns.any():
        return None
    turning = np.flatnonzero(turns)
    of = np.full(n_comp, -1, np.int64)
    of[parts[turning]] = np.arange(len(turning))
    vertices = np.flatnonzero(of[labels] >= 0)
    index = of[labels[vertices]]
    if vertices[-1] - vertices[0] + 1 == len(vertices):
        vertices = slice(int(vertices[0]), int(vertices[-1]) + 1)
    return dict(host_turns=of[hosts] >= 0, of=of, turning=turning, parts=parts[turning],
                vertices=vertices, index=index)


def _nearest(points: np.ndarray, queries: np.ndarray, k: int) -> np.ndarray:
    """The indices ``(q, k)`` of the ``k`` of ``points`` nearest each of ``queries`` (a KD-tree)."""
    from scipy.spatial import cKDTree

    got = cKDTree(points).query(queries, k=k)[1]
    return np.asarray(got).reshape(len(queries), k)


def _same_mesh(a: Mesh, b: Mesh) -> bool:
    """Whether meshes ``a`` and ``b`` have the same vertices and faces (a self-transfer: the same
    object, or equal arrays)."""
    if a is b:
        return True
    same = lambda x, y: x is y or (x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y))
    return same(a.vertices, b.vertices) and same(a.faces, b.faces)


def _frame_origin(V: np.ndarray) -> np.ndarray:
    """The centre ``(3,)`` of the bounding box of ``V (n, 3)``: the origin the solve measures a mesh
    from.  The pose operators and the stiffness matrix map a translation to zero only up to
    rounding, so coordinates far from the origin (a scan in survey coordinates: a mesh 1e-3 wide at
    1e5) lose to cancellation what they do not lose from the centre (there, 1e-6 of the diagonal
    before); the differences from a point within the mesh's box are exact for such coordinates, and
    the origin is added back once, to the result.  Given a mesh's :func:`surface_points`: a vertex
    no face uses, far away, would put the origin far from the surface (4e-6 of the diagonal lost to
    one at 1e9)."""
    return (V.min(axis=0) + V.max(axis=0)) * 0.5


def identity_rhs(count: int) -> np.ndarray:
    """Right-hand side ``(3 count, 3)`` of ``count`` triangles whose gradient should be the identity."""
    return np.tile(np.eye(3), (count, 1))


@dataclass
class _Layout:
    free: np.ndarray        # (nf,) unknown vertices
    fixed: np.ndarray       # (nc,) eliminated vertices: user constraints first, then gauges
    n_user: int             # how many of ``fixed`` are user constraints
    labels: np.ndarray      # (n,) component label of every vertex
    translate: np.ndarray   # (n_comp,) bool: component placed by the anchor rule


class Transfer:
    """Deformation transfer onto one target, factorized once.

    Parameters
    ----------
    target : Mesh or (vertices (n, 3), faces (m, 3)): the target reference
    mapping : (k, 2) int array of (source triangle, target triangle) pairs, or
        None for the identity (source and target share topology)
    source : Mesh or (vertices, faces): the source reference; needed by
        :meth:`pose` (gradients are measured against it) and for the centroid
        anchor
    anchor : ``"centroid"`` (default), ``"none"``, ``"vertex:K"`` or ``K``
    constraints : (c,) target vertex indices held at given positions per pose
        (default positions: the target reference's)
    unmatched_weight : weight ``w_u >= 0`` of ``||T_t - I||^2`` for every target
        triangle the map does not name (default :data:`UNMATCHED_WEIGHT`;
        0: no equation for them)
    keep_cuts : solve the target (and measure the source) unwelded: vertices at one position stay
        separate unknowns, so a cut modelled with coincident vertices (closed lips, an eyelid slit)
        can open in the poses; a seam then opens too (default False: coincident vertices are joined,
        see :mod:`dtviewer.core.weld` and :func:`dtviewer.core.weld.opening_cut`)
    backend : sparse solver, see :mod:`dtviewer.core.linalg`

    Attributes
    ----------
    factor_seconds : time spent assembling and factorizing
    factorization_seconds : of which the sparse Cholesky factorization itself
    pairs : (k, 2) the pairs used (degenerate triangles dropped)
    unmatched : (u,) the non-degenerate target triangles no pair names
    unmatched_weight : the ``w_u`` used
    keep_cuts : whether coincident vertices were kept apart
    """

    def __init__(self, target, mapping=None, *, source=None, anchor="centroid",
                 constraints: Sequence[int] | np.ndarray | None = None,
                 unmatched_weight: float = UNMATCHED_WEIGHT, keep_cuts: bool = False, backend: str = "auto",
                 factorize=None) -> None:
        run(self._prepare(target, mapping, source=source, anchor=anchor, constraints=constraints,
                          unmatched_weight=unmatched_weight, keep_cuts=keep_cuts, backend=backend,
                          factorize=factorize))

    @classmethod
    def prepare(cls, target, mapping=None, **kwargs) -> Work["Transfer"]:
        """:class:`Transfer` as long work: yields ``Progress("factorize", done, total, message)``
        between its steps (checking the inputs and the memory it needs, assembling, factorizing,
        the pose operators) and returns the ready object.  Cancel with ``.close()``.  Same
        arguments as the constructor; ``factorize(K, backend, step)``, a generator returning the factor
        of the free vertices' matrix, replaces the in-process :class:`Factor` (the viewer's
        :func:`dtviewer.core.factor_process.factorize_in_child`: the factorization in a child
        process, its items relayed)."""
        self = cls.__new__(cls)
        yield from self._prepare(target, mapping, **kwargs)
        return self

    def _prepare(self, target, mapping=None, *, source=None, anchor="centroid",
                 constraints: Sequence[int] | np.ndarray | None = None,
                 unmatched_weight: float = UNMATCHED_WEIGHT, keep_cuts: bool = False,
                 backend: str = "auto", factorize=None) -> Work[None]:
        t0 = time.perf_counter()
        steps = 5
        self.target = as_mesh(target, "target")
        self.source = as_mesh(source, "source") if source is not None else None
        n, m = self.target.n_vertices, self.target.n_faces
        if mapping is None:
            if self.source is not None and (self.source.faces.shape != self.target.faces.shape
                                            or not np.array_equal(self.source.faces, self.target.faces)):
                raise TransferError(
                    f"source ({self.source.n_vertices} vertices, {self.source.n_faces} triangles) and target "
                    f"({n} vertices, {m} triangles) do not share topology, so the identity map does not "
                    "apply; compute a correspondence first (dtviewer correspond, or --markers).")
            mapping = identity_mapping(m)
        pairs = _check_mapping(mapping, self.source.n_faces if self.source else None, m)
        # the solve's mesh: vertices at exactly one position (a mesh cut at seams) are one unknown;
        # every result is copied back to each file vertex (see dtviewer.core.weld); keep_cuts: unwelded
        self.keep_cuts = bool(keep_cuts)
        self._weld = None if self.keep_cuts else weld(self.target.vertices)
        V_t = self.target.vertices if self._weld is None else self.target.vertices[self._weld.keep]
        F_t = self.target.faces if self._weld is None else self._weld.faces(self.target.faces)
        # ... measured from the centre of its bounding box (see _frame_origin), added back to every output
        self._origin = _frame_origin(surface_points(Mesh(V_t, F_t)))
        self._mesh = Mesh(V_t - self._origin, F_t, name=self.target.name, path=self.target.path)
        # a self-transfer's source is its target: its degenerate triangles and weld are the target's
        same = self.source is not None and _same_mesh(self.source, self.target)
        degenerate_t = degenerate_faces(self.target.vertices, self.target.faces)
        keep = ~degenerate_t[pairs[:, 1]]
        if self.source is not None:
            self._src_degenerate = degenerate_t if same else degenerate_faces(self.source.vertices, self.source.faces)
            keep &= ~self._src_degenerate[pairs[:, 0]]
        self.dropped_pairs = int((~keep).sum())
        pairs = pairs[keep]
        if len(pairs) == 0:
            raise TransferError("every triangle pair involves a degenerate (zero-area) triangle")
        self.pairs = pairs
        # a target turned by an axis rotation (Z-up vs Y-up) takes the deformation in its own axes:
        # the source and every pose are measured turned the same way (dtviewer.core.align)
        self.orientation = map_orientation(self.source, self.target, pairs) if self.source is not None else None
        self._turn = self.orientation.turn if self.orientation is not None else None
        if self._turn is not None:
            self.source = Mesh(turn_points(self.source.vertices, self._turn), self.source.faces,
                               name=self.source.name, path=self.source.path)
        self.anchor = parse_anchor(anchor)
        if self.anchor[0] == "vertex" and not 0 <= self.anchor[1] < n:
            raise TransferError(f"anchor vertex {self.anchor[1]} is out of range for the target "
                                f"({n} vertices)")
        cons = np.unique(np.asarray([] if constraints is None else constraints, np.int64))
        if cons.size and (cons.min() < 0 or cons.max() >= n):
            raise TransferError(f"constrained vertex {int(cons.max())} is out of range for the target "
                                f"({n} vertices)")
        self.constraints = np.asarray([] if constraints is None else constraints, np.int64).ravel()
        if len(cons) != len(self.constraints):
            raise TransferError("a constrained target vertex is listed twice")
        self._cons_first = None
        cons_w = self.constraints
        if self._weld is not None:
            # pins on copies of one welded vertex are one pin (their positions must agree, per pose)
            w_of = self._weld.inverse[self.constraints]
            first = np.sort(np.unique(w_of, return_index=True)[1])
            cons_w = w_of[first]
            if len(first) != len(w_of):
                owner = np.empty(self._mesh.n_vertices, np.int64)
                owner[w_of[first]] = first
                self._cons_first, self._cons_lead = first, owner[w_of]   # each pin's first pin
        if self.anchor[0] == "vertex" and self._weld is not None:
            self._anchor_w = int(self._weld.inverse[self.anchor[1]])
        else:
            self._anchor_w = self.anchor[1]
        n = self._mesh.n_vertices
        self.unmatched_weight = check_unmatched_weight(unmatched_weight)
        # unmatched_triangles, with the degenerate test above
        self.unmatched = unmatched_faces(self.target.vertices, self.target.faces, pairs[:, 1], degenerate=degenerate_t)
        # vertices only zero-area triangles use (no equation): placed along their degenerate triangle
        self._followers = degenerate_followers(self._mesh.vertices, self._mesh.faces, cons_w, degenerate_t)
        del degenerate_t
        # the identity rows of unmatched triangles, and the placement that compares matched parts only
        self._partial = self.unmatched_weight > 0 and len(self.unmatched) > 0

        check_memory(estimate_transfer_bytes(n, m, len(pairs) + len(self.unmatched),
                                             self.source.n_vertices if self.source else 0,
                                             self.source.n_faces if self.source else 0),
                     f"the transfer onto the target ({n:,} vertices, {m:,} triangles)")
        yield Progress("factorize", 1, steps, f"assembling {len(pairs):,} triangle pairs")
        # the fourth vertices eliminated triangle by triangle (see projected_blocks): K and the
        # right-hand side's operators are sums of 3 x 3 blocks, scattered once
        V_s, F_s = self._mesh.vertices, self._mesh.faces
        weight = np.bincount(pairs[:, 1], minlength=m).astype(np.float64)
        if self._partial:
            weight[self.unmatched] = self.unmatched_weight
        rowed = np.flatnonzero(weight > 0)
        # big meshes compiled (COMPILED_FROM): the same blocks, scattered without a COO sort
        self._compiled = compiled = _compiled(len(rowed))
        H, KB = projected_blocks(V_s, F_s[rowed], compiled=compiled)
        KB *= weight[rowed][:, None, None]
        K = _scatter_blocks(KB, F_s[rowed], F_s[rowed], (n, n), compiled=compiled)
        del KB
        if not compiled:        # (the compiled scatter's K is exactly symmetric already)
            K = ((K + K.T) * 0.5).tocsr()
        self._layout = self._make_layout(K, cons_w)
        if not len(self._layout.free):
            raise TransferError(f"target: all of its {self.target.n_vertices:,} vertices are pinned ({len(self.constraints):,} pins), so the "
                                "transfer has nothing left to solve; unpin some vertices")
        self._pins_ref = V_t[self._layout.fixed[: self._layout.n_user]]    # the pins' reference positions
        free, fixed = self._layout.free, self._layout.fixed
        labels = self._layout.labels
        n_comp = len(self._layout.translate)
        counts = np.bincount(labels, minlength=n_comp).astype(np.float64)
        # per-component averaging (the batched placement's centroids) and the reference's centroids
        self._comp_mean = sp.csr_matrix((1.0 / counts[labels], (labels, np.arange(n))), shape=(n_comp, n))
        self._ref_centroids = np.asarray(self._comp_mean @ self._mesh.vertices)
        self._free_row = np.full(n, -1, np.int64)
        self._free_row[free] = np.arange(len(free))
        # each target triangle's block (rows of H for the triangles the pairs use)
        block_of = np.full(m, -1, np.int64)
        block_of[rowed] = np.arange(len(rowed))
        self._pair_H = H[block_of[pairs[:, 1]]]                  # (k, 3, 3), freed after the pose operators
        # constant part of the reduced right-hand side: the identity rows' (None without them)
        self._rhs_constant = None
        if self._partial:
            Hu = self.unmatched_weight * H[block_of[self.unmatched]]       # (u, corner, coordinate)
            rows = self._free_row[F_s[self.unmatched]].ravel()
            on = rows >= 0
            self._rhs_constant = np.stack([np.bincount(rows[on], Hu[:, :, c].ravel()[on], minlength=len(free))
                                           for c in range(3)], axis=1)
        del H, block_of
        if compiled:
            self._K_ff, self._K_fc = _split_free_fixed(K, free, fixed)
        else:
            Kc = K[free]
            self._K_ff = Kc[:, free].tocsc()
            self._K_fc = Kc[:, fixed].tocsr()
            del Kc
        del K
        self._make_placement()
        # one call into the sparse Cholesky library: it holds the interpreter lock until it returns,
        # so no progress can be reported and no cancel can act inside it; say how long it may take
        # (from linalg.ORDERED_FROM unknowns on, METIS's ordering: read when an earlier set-up of
        # this target kept it, else computed first, which the estimate includes)
        estimate = estimate_factor_seconds(len(free), backend, kept=ordering_kept(self._K_ff, backend))
        note = (f" (estimated {estimate:.0f} s; {LONG_CALL})"
                if estimate >= 2 and factorize is None else "")
        step = Progress("factorize", 2, steps, f"factorizing {len(free):,} unknowns{note}",
                        {"estimated_seconds": estimate})
        yield step
        t_factor = time.perf_counter()
        if factorize is None:
            self._factor = Factor(self._K_ff, backend, ordering="auto")
        else:                       # its items: ``step`` again, with data of its own
            self._factor = yield from factorize(self._K_ff, backend, step)
        self.backend = self._factor.backend
        self.factorization_seconds = time.perf_counter() - t_factor

        self._src_inv = None
        # the source triangles the pairs use, sorted (a count, not np.unique's hash: 0.01 s, not 2 s, at 2.8 M)
        self._src_used = np.flatnonzero(np.bincount(pairs[:, 0], minlength=self.source.n_faces if self.source else 0))
        yield Progress("factorize", 3, steps, f"factorized {len(free):,} unknowns in "
                       f"{self.factorization_seconds:.1f} s; source operators")
        if self.source is not None:
            self._src_inv = reference_inverses(self.source.vertices, self.source.faces,
                                               compiled=_compiled(self.source.n_faces))
            self._src_weld = src_weld = (None if self.keep_cuts else self._weld if same
                                         else weld(self.source.vertices))
            # the source's positions from its own box centre: poses are read in that frame too
            self._src_origin = _frame_origin(surface_points(self.source))
            src_V = self.source.vertices - self._src_origin
            # the welded source (one vertex per position, read on a copy its faces use): what the
            # centroids and sizes are measured on, as the target's welded mesh is
            self._src_rep = None if src_weld is None else src_weld.on_faces(self.source.faces)
            src_mesh = self.source if src_weld is None else Mesh(
                self.source.vertices[self._src_rep], src_weld.faces(self.source.faces))
            if self._partial:
                # matched parts only: the source triangles of the pairs and the matched target triangles
                src_used = np.unique(self.source.faces[pairs[:, 0]])
                tgt_used = np.unique(self._mesh.faces[pairs[:, 1]])
                self._scale = (bbox_diagonal(self._mesh.vertices[tgt_used])
                               / max(bbox_diagonal(src_V[src_used]), 1e-300))
            else:
                # measured on the surface: a source vertex no face uses moves nothing
                self._scale = (bbox_diagonal(surface_points(self._mesh))
                               / max(bbox_diagonal(surface_points(src_mesh)), 1e-300))
            used = np.zeros(src_mesh.n_vertices, bool)
            used[src_mesh.faces[~self._src_degenerate].ravel()] = True
            # each position the faces use, once (the source vertex standing for it; a vertex only
            # zero-area triangles use moves nothing, as a target vertex they alone use is not counted)
            on_surface = np.flatnonzero(used) if src_weld is None else self._src_rep[used]
            self._src_on_surface = None if len(on_surface) == self.source.n_vertices else on_surface
            self._src_centroid = self._src_mean(src_V)
            self._make_source_placement(src_V)
            yield Progress("factorize", 4, steps, "pose operators")
            self._build_pose_operators()
        self.__dict__.pop("_pair_H", None)
        self._order_operators()
        self.factor_seconds = time.perf_counter() - t0
        yield Progress("factorize", steps, steps, f"factorized in {self.factor_seconds:.1f} s")

    @property
    def joined_vertices(self) -> int:
        """How many target vertices the solve joins to another one at their position (0 with
        ``keep_cuts`` or a target without coincident vertices)."""
        return 0 if self._weld is None else self.target.n_vertices - self._weld.n_welded

    def opening_cut(self, source_poses: np.ndarray) -> OpeningCut | None:
        """The first source cut that opens in ``source_poses (frames, n_s, 3)`` while the solve joins
        the target's coincident vertices (see :func:`dtviewer.core.weld.opening_cut`): the target's
        matching cut, if any, then stays shut.  None when nothing is joined or no cut opens."""
        if self.source is None or not self.joined_vertices:
            return None
        return opening_cut(self.source.vertices, source_poses)

    def _rows(self) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """``Av``, ``A4`` of the whole least-squares problem: the pairs' rows, then (if any) the
        identity rows of the unmatched triangles scaled by ``sqrt(w_u)``."""
        V, F = self._mesh.vertices, self._mesh.faces
        Av, A4 = assemble(V, F, self.pairs)
        if not self._partial:
            return Av, A4
        w = np.sqrt(self.unmatched_weight)
        Uv, U4 = assemble(V, F, np.stack([self.unmatched, self.unmatched], axis=1))
        return sp.vstack([Av, w * Uv]).tocsr(), sp.vstack([A4, w * U4]).tocsr()

    # -- placement (see the module docstring's Placement and Partial maps) -------------

    _placement = False          # whether the parts' placement below is used (else one translation)
    _follow = None              # the following parts' stacked arrays (see _find_hosts), None: none

    def _make_placement(self) -> None:
        """The target's side of the placement, from the reference and the map only: which parts
        (connected components with an equation) there are, each part's vertex weights, the part the
        anchor rule places (the root), and for every other part the part it follows (its host) and
        the points of the host's surface whose motion it follows.  A target of one part, wholly
        matched, keeps the single translation (``_placement`` False)."""
        lay = self._layout
        labels = lay.labels
        V, F = self._mesh.vertices, self._mesh.faces
        n, n_comp = len(V), len(lay.translate)
        pairs = self.pairs
        t_faces = F[pairs[:, 1]]
        eq_faces = np.unique(pairs[:, 1]) if not self._partial else np.union1d(pairs[:, 1], self.unmatched)
        real = np.zeros(n_comp, bool)                    # parts with an equation (not a stray vertex)
        real[labels[F[eq_faces, 0]]] = True
        self._real_parts = real
        if real.sum() <= 1 and not self._partial:
            return
        self._placement = True
        # each pair's weight: 1, falling to 0 over the BAND_RINGS rings of target vertices around
        # the unmatched region (the band of extra pairs a correspondence adds along its border)
        omega = np.ones(len(pairs))
        if self._partial:
            matched = np.zeros(len(F), bool)
            matched[pairs[:, 1]] = True
            on_matched = np.zeros(n, bool)
            on_matched[F[matched].ravel()] = True
            on_unmatched = np.zeros(n, bool)
            on_unmatched[F[self.unmatched].ravel()] = True
            hops = _ring_hops(F[eq_faces], np.flatnonzero(on_matched & on_unmatched), n, BAND_RINGS)
            omega = np.minimum(hops[t_faces].min(axis=1) / BAND_RINGS, 1.0)
        self._pair_weight = omega
        part_of_pair = labels[t_faces[:, 0]]
        has_pairs = np.bincount(part_of_pair, minlength=n_comp) > 0
        # a part too small to leave the band: all its pairs count
        part_w = np.bincount(part_of_pair, omega, minlength=n_comp)
        omega = np.where((part_w > 0)[part_of_pair], omega, 1.0)
        self._pair_weight = omega
        self._part_has_pairs = has_pairs
        # the parts' areas, and the unmatched share of each (the blend of the two rules below)
        e = F[eq_faces]
        face_area = 0.5 * np.linalg.norm(np.cross(V[e[:, 1]] - V[e[:, 0]], V[e[:, 2]] - V[e[:, 0]]), axis=1)
        area = np.bincount(labels[e[:, 0]], face_area, minlength=n_comp)
        self._part_area = area
        lam = np.ones(n_comp)
        if self._partial:
            um = self.unmatched
            u_area = 0.5 * np.linalg.norm(np.cross(V[F[um, 1]] - V[F[um, 0]], V[F[um, 2]] - V[F[um, 0]]), axis=1)
            share = np.bincount(labels[F[um, 0]], u_area, minlength=n_comp) / np.maximum(area, 1e-300)
            lam = np.clip(1.0 - share / UNMATCHED_SHARE, 0.0, 1.0)
        self._part_lambda = np.where(has_pairs, lam, 1.0)
        # target vertex weights: the whole part's vertices alike (the centroid rule), blended with
        # the pairs' target triangle corners, each pair by its weight (the pair rule)
        uni = np.bincount(labels, minlength=n_comp).astype(np.float64)
        pw = np.bincount(t_faces.ravel(), np.repeat(omega / 3.0, 3), minlength=n)
        psum = np.bincount(labels, pw, minlength=n_comp)
        lv = self._part_lambda[labels]
        w = lv / uni[labels] + (1.0 - lv) * np.divide(pw, psum[labels], out=np.zeros(n), where=psum[labels] > 0)
        self._vertex_weight = w                           # (n,) each part's sum to 1
        self._part_A = sp.csr_matrix((w, (labels, np.arange(n))), shape=(n_comp, n))
        self._part_A_ref = np.asarray(self._part_A @ V)
        # the root: the anchor vertex's part, else the largest part (by area) the map reaches
        mode = self.anchor[0]
        self._root_hold = None                            # the vertex the root holds (vertex anchor)
        self._hold_all = None                             # the vertex every part is shifted to hold
        cand = np.flatnonzero(real & has_pairs) if (real & has_pairs).any() else np.flatnonzero(real)
        root = int(cand[np.argmax(area[cand])])            # (the first of equal ones)
        if mode == "vertex" and real[labels[self._anchor_w]]:
            k = int(self._anchor_w)
            if labels[k] != root and (real & ~lay.translate).any() and not has_pairs[labels[k]] \
                    and lay.translate[labels[k]]:
                # with pins, K's part leads (below); one the map does not reach keeps its reference
                # orientation, so what follows it would not turn with the source
                file_labels = labels if self._weld is None else labels[self._weld.inverse]
                raise TransferError(
                    f"anchor vertex:{self.anchor[1]} with pins: vertex {self.anchor[1]} is on a part of the "
                    f"target the triangle map does not reach "
                    f"({int(np.bincount(labels[F[:, 0]], minlength=n_comp)[labels[k]])} triangles, all "
                    "unmatched), which keeps its shape and cannot turn, so the parts following it would not "
                    "turn with the source; anchor a vertex of a matched part "
                    f"(vertex:{int(np.flatnonzero(file_labels == root)[0])} is on the largest), or use "
                    "anchor centroid or none")
            if labels[k] == root or (real & ~lay.translate).any():
                root, self._root_hold = int(labels[k]), k  # (pinned parts stay: the vertex's part leads)
            else:
                # the largest part leads and the others follow it, then all move so that vertex k
                # is held: a small part (one triangle) cannot lead, its rigid motion is undetermined
                self._hold_all = k
        self._root = root
        # the others in order: each follows the nearest part placed before it (the root, the
        # pinned parts, then the others by decreasing area: a part follows one at least its size)
        placed = [root] + [int(c) for c in np.flatnonzero(real & ~lay.translate) if c != root]
        rest = [int(c) for c in np.flatnonzero(real) if c not in placed]
        rest.sort(key=lambda c: (-area[c], c))
        self._attached = self._find_hosts(placed, rest, has_pairs, eq_faces)

    def _find_hosts(self, placed: list, rest: list, has_pairs: np.ndarray, eq_faces: np.ndarray) -> list:
        """Each part of ``rest`` in order: its host (the nearest part, by vertex distance, of those
        before it: ``placed``, then ``rest``'s earlier ones), the host's triangles nearest the contact
        (by centroid) whose motion it follows, or the pairs on them when the part has pairs.  One
        KD-tree of every part's vertices answers all parts at once (each vertex's nearest vertex of a
        part placed before its own, the query widened for the few whose nearest ones are all of
        later parts), so thousands of parts (hair cards) cost a few queries, not one per pair of
        parts; the host's triangles are found host by host.  Sets ``_follow`` (the stacked arrays
        :meth:`_part_shifts` and :meth:`_source_moves` use); returns one dict per following part
        (``part``, ``host``, ``fit``: the target triangles its host points are the centroids of,
        ``src_pairs``: the pairs on them, or on the host's or an ancestor's triangles nearest the
        contact when they have too few (:meth:`_ancestor_pairs`), or None)."""
        from scipy.spatial import cKDTree

        lay = self._layout
        labels = lay.labels
        V, F = self._mesh.vertices, self._mesh.faces
        n, n_comp = len(V), len(lay.translate)
        pairs = self.pairs
        self._follow = None
        if not rest:
            return []
        rank = np.full(n_comp, np.iinfo(np.int64).max)
        rank[np.asarray(placed + rest)] = np.arange(len(placed) + len(rest))
        # every real part's vertices (the candidates), and the following parts' vertices grouped by part
        cand = np.flatnonzero(rank[labels] < len(placed) + len(rest))
        cand_rank = rank[labels[cand]]
        tree = cKDTree(V[cand])
        rest_a = np.asarray(rest)
        order = np.argsort(labels, kind="stable")
        starts = np.searchsorted(labels[order], np.arange(n_comp + 1))
        seg_len = starts[rest_a + 1] - starts[rest_a]
        q_of = np.repeat(np.arange(len(rest)), seg_len)           # (queried vertex) -> index into rest
        qv = order[np.concatenate([np.arange(starts[c], starts[c + 1]) for c in rest])]
        dist = np.full(len(rest), np.inf)
        contact = np.full(len(rest), -1, np.int64)
        todo = np.arange(len(rest))
        k = 16
        while len(todo):
            kk = min(k, len(cand))
            on = np.isin(q_of, todo)
            qi, verts = q_of[on], qv[on]
            # (in chunks: a cluster of parts nearer each other than to what was placed widens the query)
            step = max(1, (1 << 22) // kk)
            got = [tree.query(V[verts[a: a + step]], k=kk) for a in range(0, len(verts), step)]
            d = np.concatenate([g[0].reshape(-1, kk) for g in got])
            i = np.concatenate([g[1].reshape(-1, kk) for g in got])
            ok = cand_rank[i] < rank[rest_a[qi]][:, None]        # a vertex of a part placed before
            first = np.argmax(ok, axis=1)
            rows = np.arange(len(verts))
            has = ok[rows, first]
            dv = np.where(has, d[rows, first], np.inf)
            # a vertex none of whose kk nearest qualifies: its nearest qualifying one is beyond d[:, -1]
            bound = np.where(has | (kk == len(cand)), np.inf, d[:, -1])
            seg = np.flatnonzero(np.r_[True, qi[1:] != qi[:-1]])
            best = np.minimum.reduceat(dv, seg)
            idx = np.where(dv == np.repeat(best, np.diff(np.r_[seg, len(qi)])), rows, len(rows))
            at = np.minimum.reduceat(idx, seg)                  # the first vertex at the least distance
            done = best <= np.minimum.reduceat(bound, seg)
            parts_here = qi[seg]
            dist[parts_here[done]] = best[done]
            contact[parts_here[done]] = cand[i[at[done], first[at[done]]]]
            todo = parts_here[~done]
            k *= 4
        host = labels[contact]
        # the host's triangles nearest the contact (by centroid), host by host
        face_part = labels[F[:, 0]]
        eq_of = np.zeros(len(F), bool)
        eq_of[eq_faces] = True
        pair_order = np.argsort(pairs[:, 1], kind="stable")
        sorted_t = pairs[pair_order, 1]
        eq_sorted = eq_faces[np.argsort(face_part[eq_faces], kind="stable")]     # each part's, in order
        eq_starts = np.searchsorted(face_part[eq_sorted], np.arange(n_comp + 1))
        near_of: list = [None] * len(rest)
        for h in np.unique(host):
            mine = np.flatnonzero(host == h)
            hf = eq_sorted[eq_starts[h]: eq_starts[h + 1]]
            kh = min(NEIGHBOURHOOD, len(hf))
            got = cKDTree(_centroids(V, F[hf])).query(V[contact[mine]], k=kh)[1]
            got = hf[np.asarray(got).reshape(len(mine), kh)]
            for r, g in zip(mine, got):
                near_of[r] = g
        # the pairs on them, when the part has pairs of its own (its source motion is measured
        # against theirs: at least 3); else the triangles themselves; all parts at once
        near_n = np.array([len(g) for g in near_of])
        near = np.concatenate(near_of)
        lo = np.searchsorted(sorted_t, near, side="left")
        cnt = np.searchsorted(sorted_t, near, side="right") - lo
        part_of = np.repeat(np.repeat(np.arange(len(rest)), near_n), cnt)
        on = pair_order[np.repeat(lo - np.r_[0, np.cumsum(cnt)[:-1]], cnt) + np.arange(int(cnt.sum()))]
        on = on[np.lexsort((on, part_of))]                   # each part's pairs sorted
        on_n = np.bincount(part_of, minlength=len(rest))
        use_pairs = has_pairs[rest_a] & (on_n >= 3)
        on_split = np.split(on, np.cumsum(on_n)[:-1])
        near_split = np.split(near, np.cumsum(near_n)[:-1])
        # a part with pairs on host points with too few (a host the map does not reach: the source
        # has nothing of it; or the unmatched region of one): its source motion is measured against
        # the pairs nearest its contact of the host itself or its nearest ancestor with pairs (the
        # host's host, ...), its host points staying the host's triangles
        anc_src = self._ancestor_pairs(rest_a, host, contact, has_pairs & self._real_parts,
                                       ~use_pairs & has_pairs[rest_a], eq_sorted, eq_starts, sorted_t, pair_order)
        kind = np.where(use_pairs, 1, np.where([a is not None for a in anc_src], 2, 0))
        # parts with one contact vertex (cards side by side on a scalp) follow the same host points:
        # one fit for them all
        first, fit_set = np.unique(contact * 3 + kind, return_index=True, return_inverse=True)[1:]
        attached, fits = [], []
        for r, c in enumerate(rest):
            src_pairs = on_split[r] if use_pairs[r] else anc_src[r]
            fit = F[pairs[src_pairs, 1]] if use_pairs[r] else F[near_split[r]]
            if len(fit) < 3:
                # a host of one or two triangles: their centroids leave the rotation undetermined, so
                # its fit is on their corners (each as a point: a "triangle" of one vertex thrice)
                fit = np.repeat(np.unique(fit)[:, None], 3, axis=1)
            attached.append(dict(part=c, host=int(host[r]), fit=fit, src_pairs=src_pairs, fit_set=int(fit_set[r])))
        fits = [attached[r]["fit"] for r in first]
        # stacked: the host points of every set (rows of one operator), their reference positions
        # centred per set, and the order of placement by depth (a part after its host)
        fit_all = np.concatenate(fits)
        ops = _fit_operators(fit_all, np.array([len(f) for f in fits]), n)
        _fit_reference(ops, _centroids(V, fit_all))
        depth = np.zeros(n_comp, np.int64)
        for c, h in zip(rest, host):
            depth[c] = depth[h] + 1
        d_rest = depth[rest_a]
        levels = [np.flatnonzero(d_rest == lv) for lv in range(1, int(d_rest.max()) + 1)]
        self._follow = dict(parts=rest_a, hosts=host, fit=ops, set=fit_set.ravel(), first=first,
                            nu0=ops["mu0"][fit_set.ravel()], point=self._part_A_ref[rest_a], levels=levels,
                            rel=np.ascontiguousarray((self._part_A_ref[rest_a] - ops["mu0"][fit_set.ravel()]).T),
                            moving_levels=[lv[lay.translate[rest_a[lv]]] for lv in levels], turn=None)
        self._follow["turn"] = _turning(rest_a, host, ~has_pairs[rest_a] & lay.translate[rest_a], labels, n_comp)
        return attached

    def _ancestor_pairs(self, rest_a, host, contact, with_pairs, ask, eq_sorted, eq_starts, sorted_t,
                        pair_order) -> list:
        """For each following part ``rest_a[r]`` that ``ask`` marks: the pairs (sorted, at least 3) on
        the :data:`NEIGHBOURHOOD` triangles, nearest its contact vertex, of its nearest ancestor in
        ``with_pairs`` (its host's host, ...), else None; None for the others.  One KD-tree per
        ancestor."""
        V, F = self._mesh.vertices, self._mesh.faces
        out: list = [None] * len(rest_a)
        if not ask.any():
            return out
        host_of = np.full(len(with_pairs), -1, np.int64)
        host_of[rest_a] = host
        anc = np.full(len(rest_a), -1, np.int64)
        for r in np.flatnonzero(ask):
            a = int(host[r])
            while not with_pairs[a] and host_of[a] >= 0:
                a = int(host_of[a])
            anc[r] = a if with_pairs[a] else -1
        for a in np.unique(anc[anc >= 0]):
            mine = np.flatnonzero(anc == a)
            hf = eq_sorted[eq_starts[a]: eq_starts[a + 1]]
            hf = hf[np.searchsorted(sorted_t, hf, side="right") > np.searchsorted(sorted_t, hf, side="left")]
            kh = min(NEIGHBOURHOOD, len(hf))
            got = _nearest(_centroids(V, F[hf]), V[contact[mine]], kh)
            for r, g in zip(mine, hf[got]):
                lo = np.searchsorted(sorted_t, g, side="left")
                hi = np.searchsorted(sorted_t, g, side="right")
                on = np.sort(pair_order[np.concatenate([np.arange(x, y) for x, y in zip(lo, hi)])])
                if len(on) >= 3:
                    out[r] = on
        return out

    def _make_source_placement(self, src_V: np.ndarray) -> None:
        """The source's side of the placement: each part's source vertex weights (the pairs'
        weights carried to their source triangles' vertices, each position once) and, per part
        that follows a host and has pairs, the source points its motion is measured against."""
        if not self._placement:
            return
        lay = self._layout
        n_comp = len(lay.translate)
        n_s = self.source.n_vertices
        pairs = self.pairs
        part_of_pair = lay.labels[self._mesh.faces[pairs[:, 1], 0]]
        lam = self._part_lambda[self._root]
        if lam < 1.0:
            # the pair rule's size ratio: the least-squares scale taking the root's pairs' source
            # triangle centroids to their target triangles' (weighted as the pairs are), not a ratio
            # of bounding boxes, which the band of extra pairs along the border widens
            on = part_of_pair == self._root
            w = self._pair_weight[on]
            ct = _centroids(self._mesh.vertices, self._mesh.faces[pairs[on, 1]])
            cs = _centroids(src_V, self.source.faces[pairs[on, 0]])
            ct = ct - w @ ct / w.sum()
            cs = cs - w @ cs / w.sum()
            ratio = float(w @ (ct * cs).sum(axis=1)) / max(float(w @ (cs * cs).sum(axis=1)), 1e-300)
            self._scale = lam * self._scale + (1.0 - lam) * ratio
        corners = self.source.faces[pairs[:, 0]]
        if self._src_weld is not None:                 # each position once (its standing vertex)
            corners = self._src_rep[self._src_weld.inverse[corners]]
        rows = np.repeat(part_of_pair, 3)
        # the pair rule: each pair's source triangle corners by its weight
        pw = sp.csr_matrix((np.repeat(self._pair_weight / 3.0, 3), (rows, corners.ravel())), shape=(n_comp, n_s))
        pw.sum_duplicates()
        # the centroid rule: the part's pairs' source vertices alike (each position once); of the
        # only part with pairs, every source vertex a face uses (as a target of one part)
        uni = pw.copy()
        uni.data[:] = 1.0
        if self._part_has_pairs.sum() == 1:
            on = np.arange(n_s) if self._src_on_surface is None else self._src_on_surface
            uni = sp.csr_matrix((np.ones(len(on)), (np.full(len(on), self._root), on)), shape=(n_comp, n_s))

        def normalized(M):
            sums = np.asarray(M.sum(axis=1)).ravel()
            return sp.diags(np.divide(1.0, sums, out=np.zeros(n_comp), where=sums > 0)) @ M

        lam = self._part_lambda
        self._part_B = (sp.diags(lam) @ normalized(uni) + sp.diags(1.0 - lam) @ normalized(pw)).tocsr()
        self._part_B.eliminate_zeros()
        self._part_B_ref = np.asarray(self._part_B @ src_V)
        # the following parts with pairs: their host's source points (the source triangles of the
        # pairs on the host points), stacked as the target's are
        self._follow_src = None
        mine = [i for i, at in enumerate(self._attached) if at["src_pairs"] is not None]
        if mine:
            # one fit per set of host points (see _find_hosts)
            sets, part_set = np.unique(self._follow["set"][mine], return_inverse=True)
            lead = self._follow["first"][sets]
            counts = np.array([len(self._attached[i]["src_pairs"]) for i in lead])
            f = self.source.faces[pairs[np.concatenate([self._attached[i]["src_pairs"] for i in lead]), 0]]
            if self._src_weld is not None:
                f = self._src_rep[self._src_weld.inverse[f]]
            ops = _fit_operators(f, counts, n_s)
            _fit_reference(ops, _centroids(src_V, f))
            parts = self._follow["parts"][mine]
            part_set = part_set.ravel()
            self._follow_src = dict(parts=parts, fit=ops, set=part_set, mu0=ops["mu0"][part_set], B=self._part_B[parts],
                                    B_ref=self._part_B_ref[parts],
                                    B_rel=np.ascontiguousarray((self._part_B_ref[parts] - ops["mu0"][part_set]).T))

    def _source_moves(self, W: np.ndarray) -> np.ndarray:
        """``D (b, n_comp, 3)`` of the source poses ``W (n_s, b, 3)`` (from the source's origin): the
        root's row its anchor displacement (its source vertices' weighted mean displacement,
        scaled), a following part's row its source motion against its host's source points, in
        their frame (what is left of it once their rigid motion is taken out), scaled; 0 else."""
        n_s, b = W.shape[0], W.shape[1]
        D = np.zeros((b, len(self._layout.translate), 3))
        Wf = W.reshape(n_s, 3 * b)
        r = self._root
        if self._part_has_pairs[r]:
            D[:, r] = self._scale * ((self._part_B[r] @ Wf).reshape(b, 3) - self._part_B_ref[r])
        fs = self._follow_src
        if fs is not None:                     # every following part with pairs at once
            q = np.asarray(fs["B"] @ Wf).reshape(-1, b, 3).transpose(2, 0, 1)          # (3, parts, b)
            R, mu = _rigid_fits_soa(fs["fit"], Wf, b)
            R, mu = np.take(R, fs["set"], axis=2), np.take(mu, fs["set"], axis=1)
            moved = np.einsum("jipb,jpb->ipb", R, q - mu) - fs["B_rel"][:, :, None]     # R^T (q - mu) - (B_ref - mu0)
            D[:, fs["parts"]] = self._scale * moved.transpose(2, 1, 0)
        return D

    def _part_shifts(self, X: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Translations ``(b, n_comp, 3)`` (in the solve's frame) of the parts of the solved poses ``X
        (b, n, 3)`` given :meth:`_source_moves`' ``D (b, n_comp, 3)``: the root by the anchor rule,
        each other part in order so that its weighted centroid lands where its host's solved surface
        carries it (the rigid motion of the host's points nearest to it, reference to solved), plus
        its source motion against its host (turned as the host's points turn); a part with pins
        is not moved; a stray vertex moves as the root's centroid."""
        lay = self._layout
        (b, n), n_comp = X.shape[:2], len(lay.translate)
        Xf = np.ascontiguousarray(X.transpose(1, 0, 2)).reshape(n, 3 * b)   # each vertex's row: the poses
        cen = np.asarray(self._part_A @ Xf).reshape(n_comp, b, 3).transpose(1, 0, 2)      # (b, n_comp, 3)
        shift = np.zeros((b, n_comp, 3))
        r = self._root
        if lay.translate[r]:
            if self._root_hold is not None:
                k = self._root_hold
                shift[:, r] = self._mesh.vertices[k] - X[:, k]
            else:
                shift[:, r] = self._part_A_ref[r] - cen[:, r]
                if self.anchor[0] == "centroid":
                    shift[:, r] += D[:, r]
        f = self._follow
        turned = None
        if f is not None:
            # every following part's host points' rigid motion at once (the host's own shift, a
            # translation, only moves the fit's centroid), then the shifts host before part, depth
            # by depth
            R, nu = _rigid_fits_soa(f["fit"], Xf, b)
            R, nu = np.take(R, f["set"], axis=2), np.take(nu, f["set"], axis=1)         # (3, 3, parts, b)
            v = f["rel"][:, :, None] + D[:, f["parts"]].transpose(2, 1, 0)               # (3, parts, b)
            own = (np.einsum("ijpb,jpb->ipb", R, v) + nu).transpose(2, 1, 0) - cen[:, f["parts"]]   # (b, parts, 3)
            tn = f["turn"]
            for lv in f["moving_levels"]:
                shift[:, f["parts"][lv]] = own[:, lv] + shift[:, f["hosts"][lv]]
                if tn is None:
                    continue
                # a host the map does not reach is turned about its centroid by its own host's rigid
                # motion (its solve keeps its reference orientation): what follows it is carried by
                # that turn too, its host points' fit composed with it (R <- G R, about the host's
                # placed centroid), so a chain of parts follows a rigid motion rigidly
                on = lv[tn["host_turns"][lv]]
                if len(on):
                    h = f["hosts"][on]
                    Gh = np.take(R, tn["turning"][tn["of"][h]], axis=2)                  # (3, 3, k, b)
                    ch = cen[:, h].transpose(2, 1, 0)                                     # (3, k, b)
                    a = np.einsum("ijkb,jkb->ikb", R[:, :, on], v[:, on]) + nu[:, on] - ch
                    at = np.einsum("ijkb,jkb->ikb", Gh, a) + ch + shift[:, h].transpose(2, 1, 0)
                    shift[:, f["parts"][on]] = at.transpose(2, 1, 0) - cen[:, f["parts"][on]]
                    R[:, :, on] = np.einsum("ijkb,jlkb->ilkb", Gh, R[:, :, on])
            if tn is not None:
                # the turning parts' rotations, and their shifts made such that G x + shift turns
                # each about its centroid (cen + shift is where it lands, as for any part)
                turned = np.take(R, tn["turning"], axis=2)                                # (3, 3, t, b)
                c = cen[:, tn["parts"]].transpose(2, 1, 0)                               # (3, t, b)
                shift[:, tn["parts"]] += (c - np.einsum("ijtb,jtb->itb", turned, c)).transpose(2, 1, 0)
        stray = ~self._real_parts & lay.translate
        if stray.any():
            shift[:, stray] = (cen[:, r] + shift[:, r] - self._part_A_ref[r])[:, None, :]
        if self._hold_all is not None:          # every moving part alike, so that the vertex is held
            k = self._hold_all
            xk = X[:, k]
            i = -1 if turned is None else tn["of"][lay.labels[k]]
            if i >= 0:                                                                  # K's part turns
                xk = np.einsum("ijb,bj->bi", turned[:, :, i], xk)
            held = self._mesh.vertices[k] - xk - shift[:, lay.labels[k]]
            shift[:, lay.translate] += held[:, None, :]
        elif self.anchor[0] == "vertex" and self._root_hold is None:     # held on a stray vertex
            shift[:, lay.labels[self._anchor_w]] = 0.0
        return shift, turned

    def _turn_parts(self, X: np.ndarray, turned) -> None:
        """Turn, in place, the vertices of the following parts the map does not reach in the solved
        poses ``X (b, n, 3)`` by :meth:`_part_shifts`' ``turned`` (their rotations ``(3, 3, t, b)``;
        its shifts, added after, complete the turn about each part's centroid)."""
        if turned is None:
            return
        tn = self._follow["turn"]
        vs = tn["vertices"]
        G = np.take(turned, tn["index"], axis=2)                                 # (3, 3, nv, b)
        x = np.ascontiguousarray(X[:, vs].transpose(2, 1, 0))                    # (3, nv, b)
        out = G[:, 0] * x[0]
        out += G[:, 1] * x[1]
        out += G[:, 2] * x[2]
        X[:, vs] = out.transpose(2, 1, 0)


    _R_free_built = None

    @property
    def _R_free(self) -> sp.csr_matrix:
        """``R = Av^T P`` of the pairs' rows restricted to the free vertices ``(nf, 3k)``: the
        reduced right-hand side of source gradients ``C (3k, 3)`` is ``R C`` (:meth:`solve`; the pose
        operators fold it in).  Built on first use from :func:`projected_blocks`."""
        if self._R_free_built is None:
            H, _ = projected_blocks(self._mesh.vertices, self._mesh.faces[self.pairs[:, 1]])
            self._R_free_built = self._pair_rows(H, self._free_row)
        return self._R_free_built

    def _pair_rows(self, H: np.ndarray, row_of: np.ndarray) -> sp.csr_matrix:
        """``R (nf, 3k)`` of the pairs' blocks ``H (k, 3, 3)`` (:func:`projected_blocks` of each pair's
        target triangle), the row of target vertex ``v`` being ``row_of[v]`` (-1: a fixed vertex, left
        out).  Made as its transpose, whose row ``3p + c`` holds pair ``p``'s three corners: no sort."""
        k, nf = len(H), len(self._layout.free)
        index = _index_dtype(9 * k + 1, nf + 1)
        idx = row_of[self._mesh.faces[self.pairs[:, 1]]].astype(index)    # (k, corner)
        idx[idx < 0] = nf                                                 # fixed: a row dropped at the end
        cols = np.broadcast_to(idx[:, None, :], (k, 3, 3)).ravel()
        vals = H.transpose(0, 2, 1).ravel()                               # row 3p + c: H[p, :, c]
        RT = sp.csr_matrix((vals, cols, np.arange(0, 9 * k + 1, 3, dtype=index)), shape=(3 * k, nf + 1))
        R = RT.T.tocsr()
        end = R.indptr[nf]                                                # the last row is the dropped one
        return sp.csr_matrix((R.data[:end], R.indices[:end], R.indptr[: nf + 1]), shape=(nf, 3 * k))

    def _build_pose_operators(self) -> None:
        """Fold the source gradients into the right-hand side (rows in the factor's order, see
        :meth:`_order_operators`).

        ``C`` is linear in the source pose's vertices ``P`` and its scaled
        normals ``E = (v2-v1)x(v3-v1)/sqrt(|.|)``: ``C = Ml P + Mn E``.  So
        the reduced right-hand side is ``r = (R Ml) P + (R Mn) E``, two sparse
        products with precomputed matrices restricted to the free vertices:
        no 3x3 products per triangle per pose.
        """
        src = self.source
        pairs = self.pairs
        k = len(pairs)
        s = pairs[:, 0]
        nf = len(self._layout.free)
        # R's rows in the factor's fill-reducing order (see _order_operators), -1 for fixed vertices
        row_of = self._free_row
        order = self._factor.permutation()
        if order is not None:
            at = np.empty(nf, np.int64)
            at[order] = np.arange(nf)
            row_of = np.where(row_of >= 0, at[np.maximum(row_of, 0)], -1)
        Vi = self._src_inv[s]                                   # (k, 3, 3)
        used = self._src_used
        col_of = np.full(src.n_faces, -1, np.int64)
        col_of[used] = np.arange(len(used))
        if _compiled(k):
            # pair p adds H_p coef_p (target corners x source corners) to R Ml and H_p Vi[p, 2] to
            # R Mn: both products are sums of per-pair blocks, scattered without forming R, Ml, Mn
            rows = row_of[self._mesh.faces[pairs[:, 1]]]                     # (k, corner), -1: fixed
            from . import _assembly_kernels

            Bpos, Bnrm = np.empty((k, 3, 3)), np.empty((k, 3, 1))
            _assembly_kernels.pair_blocks(np.ascontiguousarray(self._pair_H), np.ascontiguousarray(Vi),
                                          Bpos, Bnrm)
            del self._pair_H, Vi
            self._L_pos = _scatter_blocks(Bpos, rows, src.faces[s], (nf, src.n_vertices), compiled=True)
            del Bpos
            self._L_nrm = _scatter_blocks(Bnrm, rows, col_of[s][:, None], (nf, len(used)), compiled=True)
        else:
            R = self._pair_rows(self._pair_H, row_of)
            del self._pair_H
            # row 3p + c of Ml: pair p's three source corners j, coefficients coef[p, j, c]
            coef = np.stack([-(Vi[:, 0] + Vi[:, 1]), Vi[:, 0], Vi[:, 1]], axis=2)  # (k, c, corner)
            corners = np.broadcast_to(src.faces[s][:, None, :], (k, 3, 3)).ravel()
            Ml = sp.csr_matrix((coef.ravel(), corners, np.arange(0, 9 * k + 1, 3)), shape=(3 * k, src.n_vertices))
            del coef, corners
            self._L_pos = (R @ Ml).tocsr()
            del Ml
            # row 3p + c of Mn: the scaled normal of pair p's source triangle, coefficient Vi[p, 2, c]
            Mn = sp.csr_matrix((Vi[:, 2].ravel(), np.repeat(col_of[s], 3), np.arange(3 * k + 1)),
                               shape=(3 * k, len(used)))
            self._L_nrm = (R @ Mn).tocsr()
        self._src_used_faces = src.faces[used]
        self._src_corners = [np.ascontiguousarray(self._src_used_faces[:, k]) for k in range(3)]
        self._compiled_normals = _compiled(len(used))

    # -- set-up helpers -------------------------------------------------

    def _make_layout(self, K: sp.csr_matrix, user: np.ndarray) -> _Layout:
        n = K.shape[0]
        diag = K.diagonal()
        active = diag > 1e-14 * max(float(np.abs(diag).max()), 1e-300)
        coupling = sp.csr_matrix((np.ones(K.nnz), K.indices, K.indptr), shape=K.shape)
        _, labels = connected_components(coupling, directed=False)
        n_comp = int(labels.max()) + 1
        has_user = np.zeros(n_comp, bool)
        has_user[labels[user]] = True
        fixed = list(user.tolist())
        is_fixed = np.zeros(n, bool)
        is_fixed[user] = True
        # one gauge vertex per component without a user constraint: its first active vertex
        order = np.argsort(labels, kind="stable")
        first = np.searchsorted(labels[order], np.arange(n_comp))
        for c in np.flatnonzero(~has_user):
            members = order[first[c]: first[c + 1] if c + 1 < n_comp else n]
            act = members[active[members]]
            pick = act[0] if act.size else members[0]
            fixed.append(int(pick))
            is_fixed[pick] = True
        # inactive vertices (no equation at all) become singleton components, pinned
        for v in np.flatnonzero(~active & ~is_fixed):
            fixed.append(int(v))
            is_fixed[v] = True
        fixed_arr = np.asarray(fixed, np.int64)
        return _Layout(np.flatnonzero(~is_fixed), fixed_arr, len(user), labels, ~has_user)

    # -- per pose -------------------------------------------------------

    def _check_pose(self, source_pose: np.ndarray) -> np.ndarray:
        if self.source is None:
            raise TransferError("Transfer was built without source=; pass the source reference to use pose()")
        P = np.asarray(source_pose, np.float64)
        if P.shape != self.source.vertices.shape:
            raise TransferError(f"source pose has shape {P.shape}, the source reference "
                                f"{self.source.vertices.shape}")
        return P

    def gradients(self, source_pose: np.ndarray) -> np.ndarray:
        """Source deformation gradients ``S (m_s, 3, 3)`` for ``source_pose (n_s, 3)``."""
        P = turn_points(self._check_pose(source_pose), self._turn)
        S = np.zeros((self.source.n_faces, 3, 3))
        u = self._src_used
        S[u] = np.matmul(frames(P, self.source.faces[u]), self._src_inv[u])
        return S

    def displacement(self, source_pose: np.ndarray) -> np.ndarray:
        """Centroid displacement ``(3,)`` the target follows for ``source_pose`` under the centroid anchor
        (of a partly matched target: the matched part's, see the module's docstring)."""
        if self.source is None:
            return np.zeros(3)
        return self._displacement(turn_points(np.asarray(source_pose, np.float64), self._turn) - self._src_origin)

    def _displacement(self, P: np.ndarray) -> np.ndarray:
        """:meth:`displacement` of a pose ``P (n_s, 3)`` measured from the source's origin (with
        several parts or a partly matched target: the root part's, see :meth:`_source_moves`)."""
        if self._placement:
            return self._source_moves(P[:, None, :])[0, self._root]
        return self._scale * (self._src_mean(P) - self._src_centroid)

    def part_displacements(self, source_pose: np.ndarray) -> np.ndarray:
        """:meth:`displacement`, per part for a target of several parts or a partly matched one
        ``(n_comp, 3)`` (:meth:`_source_moves`: the root's row its displacement, a following part's
        its source motion against its host), else ``(3,)``."""
        if self.source is None:
            return np.zeros(3)
        return self._part_displacements(turn_points(np.asarray(source_pose, np.float64), self._turn)
                                        - self._src_origin)

    def _part_displacements(self, P: np.ndarray) -> np.ndarray:
        """:meth:`part_displacements` of a pose ``P (n_s, 3)`` measured from the source's origin."""
        if self._placement:
            return self._source_moves(P[:, None, :])[0]
        return self._displacement(P)

    _src_on_surface = None      # source vertices the faces use, None when all are

    def _src_mean(self, P: np.ndarray) -> np.ndarray:
        """Mean over the source vertices the faces use of ``P (n_s, ...)``: ``(...)``."""
        return P.mean(axis=0) if self._src_on_surface is None else P[self._src_on_surface].mean(axis=0)

    def solve(self, S: np.ndarray, *, displacement: np.ndarray | None = None,
              constraint_positions: np.ndarray | None = None) -> np.ndarray:
        """Deformed target ``(n, 3)`` whose gradients best match ``S (m_s, 3, 3)`` over the map.

        ``displacement (3,)``: centroid displacement for the centroid anchor
        (default zero), or ``(n_comp, 3)`` one per part (:meth:`part_displacements`).  ``constraint_positions (c, 3)``: positions of the
        constrained vertices (default: their reference positions).
        """
        C = rhs_from_gradients(np.asarray(S, np.float64), self.pairs)
        r_free = self._R_free @ C
        return self._solve_reduced(r_free, displacement, constraint_positions)

    def _solve_reduced(self, r_free: np.ndarray, displacement, constraint_positions) -> np.ndarray:
        """``r_free (nf, 3)``: the pairs' part of the reduced right-hand side (the constant part of
        the identity rows is added here)."""
        if self._rhs_constant is not None:
            r_free = r_free + self._rhs_constant
        lay = self._layout
        ref = self._mesh.vertices
        x_c = ref[lay.fixed].copy()
        pins = self._pins_ref
        if lay.n_user and constraint_positions is not None:
            pins = self._constraint_positions(constraint_positions)
            x_c[: lay.n_user] = pins - self._origin
        X = ref.copy()
        X[lay.fixed] = x_c
        X[lay.free] = self._factor.solve(r_free - self._K_fc @ x_c)
        X = self._place(X, displacement)
        X[lay.fixed[: lay.n_user]] = pins             # pins land exactly where asked (not via the frame)
        follow(X, self._followers)
        return X if self._weld is None else self._weld.expand(X)

    _cons_first = None      # with pins on copies of one welded vertex: the first pin of each

    def _constraint_positions(self, positions) -> np.ndarray:
        """Positions ``(c, 3)`` of the constrained vertices (one per listed vertex) as the solve's
        ``(c_w, 3)``: pins on copies of one welded vertex must agree, and count once."""
        c = len(self.constraints)
        pos = np.asarray(positions, np.float64)
        if pos.shape != (c, 3):
            raise TransferError(f"constraint positions must be ({c}, 3), got {pos.shape}")
        first = self._cons_first
        if first is None:
            return pos
        lead = self._cons_lead                               # the first pin on each pin's welded vertex
        bad = np.flatnonzero((pos != pos[lead]).any(axis=1))
        if bad.size:
            i, j = int(self.constraints[lead[bad[0]]]), int(self.constraints[bad[0]])
            raise TransferError(
                f"constrained target vertices {i} and {j} sit at one position (a mesh cut at a seam: "
                f"they are one vertex in the solve) but are pinned to different positions "
                f"{pos[lead[bad[0]]].tolist()} and {pos[bad[0]].tolist()}; pin only one of them, or give "
                "both the same position")
        return pos[first]

    def _place(self, X: np.ndarray, displacement: np.ndarray | None) -> np.ndarray:
        """The solved vertices ``X (n, 3)`` (in the solve's frame, see :func:`_frame_origin`) placed
        by the anchor rule, in the target's coordinates; ``displacement``: the root's ``(3,)`` or
        every part's ``(n_comp, 3)`` (:meth:`part_displacements`), None for zero."""
        lay = self._layout
        ref = self._mesh.vertices
        labels = lay.labels
        n_comp = len(lay.translate)
        if self._placement:
            D = np.zeros((1, n_comp, 3))
            if displacement is not None:
                d = np.asarray(displacement, np.float64)
                if d.ndim == 1:
                    D[0, self._root] = d
                else:
                    D[0] = d
            shift, turned = self._part_shifts(X[None], D)
            if turned is not None:
                X = X[None].copy()
                self._turn_parts(X, turned)
                X = X[0]
            return X + np.take(shift[0] + self._origin, labels, axis=0)
        counts = np.bincount(labels, minlength=n_comp).astype(np.float64)[:, None]

        def centroids(P):
            return np.stack([np.bincount(labels, P[:, j], minlength=n_comp) for j in range(3)], 1) / counts

        # base: the shift that brings each component's centroid back to where it was in the reference
        base = centroids(ref) - centroids(X)
        mode, k = self.anchor[0], self._anchor_w
        d = np.zeros(3)
        if mode == "centroid" and displacement is not None:
            d = np.asarray(displacement, np.float64)
        elif mode == "vertex" and lay.translate[labels[k]]:
            # the displacement every component's reference point gets so that vertex k lands home
            d = ref[k] - X[k] - base[labels[k]]
        shift = base + d
        move = np.where(lay.translate[:, None], shift, 0.0) + self._origin      # back from the solve's frame
        return X + move[labels]

    def pose(self, source_pose: np.ndarray, constraint_positions: np.ndarray | None = None) -> np.ndarray:
        """Transfer one source pose ``(n_s, 3)``; returns the deformed target ``(n, 3)``.

        Same result as ``solve(gradients(P), displacement=part_displacements(P))``
        (to rounding), computed through the precomputed pose operators.
        """
        P = self._check_pose(source_pose)
        return self.poses(P[None], None if constraint_positions is None else [constraint_positions])[0]

    _compiled = False           # whether the set-up ran compiled (see COMPILED_FROM)
    _compiled_normals = False   # whether the poses' scaled normals do (the source triangles the pairs use)

    def _pose_kernels(self):
        """:mod:`dtviewer.core._kernels` for the poses' scaled normals when the pairs use
        :data:`COMPILED_FROM` source triangles or more (a big source: numba is loaded by the set-up
        and the pass over millions of triangles repays it), else None."""
        if not self._compiled_normals:
            return None
        from . import _kernels

        return _kernels

    def _scaled_normals(self, W: np.ndarray, kernels=None, out: np.ndarray | None = None) -> np.ndarray:
        """``E (m_u, b, 3)``: ``(v2-v1)x(v3-v1)/sqrt(|.|)`` of the used source triangles of the poses
        ``W (n_s, b, 3)`` (C order: one gather of whole rows per corner; with ``kernels``,
        :mod:`dtviewer.core._kernels`, one compiled pass)."""
        f0, f1, f2 = self._src_corners
        m, b = len(f0), W.shape[1]
        if kernels is not None:
            E = np.empty((m, b, 3)) if out is None else out
            kernels.scaled_normals(W, f0, f1, f2, E)
            return E
        out = np.empty((m, b, 3)) if out is None else out
        for blk in blocks(m):               # BLOCK triangles at a time: the temporaries stay in the cache
            E, B, C = W[f0[blk]], W[f1[blk]], W[f2[blk]]
            B -= E
            C -= E
            bx, by, bz = (B[..., j] for j in range(3))
            cx, cy, cz = (C[..., j] for j in range(3))
            E[..., 0] = by * cz - bz * cy
            E[..., 1] = bz * cx - bx * cz
            E[..., 2] = bx * cy - by * cx
            length = np.sqrt(np.sqrt(np.einsum("mbi,mbi->mb", E, E)))
            np.divide(1.0, length, out=length, where=length > 0)     # 0 stays 0: a degenerate triangle
            E *= length[..., None]
            out[blk] = E
        return out

    #: batches of at least this many poses use the multi-column solve (when available)
    MULTI_MIN = 4
    #: a :meth:`sequence` loads the multi-column solve's compiled kernels (numba: a few tenths of a
    #: second) only when poses x unknowns reach this, where the faster substitutions repay it
    #: (horse -> camel: from about 230 poses; a 550 k-unknown target: from 10)
    MULTI_SEQUENCE_WORK = 5_000_000

    def _multi_pays(self, poses: int) -> bool:
        """Whether a sequence of ``poses`` should use the multi-column solve: when the work repays
        loading its kernels.  It depends on the inputs only, never on what this process ran
        before, so the same sequence gives the same bits in the command line, the viewer's export
        and a batch worker."""
        return poses * len(self._layout.free) >= self.MULTI_SEQUENCE_WORK

    def multi_solver(self, dtype=np.float64):
        """The factor's :class:`~dtviewer.core.linalg.MultiSolve` in ``dtype`` (built on first use),
        or None when this machine has none (no ``[fast]`` extra, or a backend other than
        CHOLMOD's)."""
        return self._factor.multi_solver(dtype)

    def poses(self, source_poses: np.ndarray, constraint_positions: Sequence[np.ndarray] | None = None,
              *, precision: str = "float64") -> np.ndarray:
        """Transfer several source poses ``(b, n_s, 3)`` at once; returns ``(b, n, 3)``.

        One sparse product per operator and one back-substitution for all ``b`` poses' right-hand
        sides (``3 b`` columns), so the operators and the factor are read once per batch, and the
        placement is done for the whole batch.  ``constraint_positions``: ``b`` arrays ``(c, 3)``,
        or None for the reference positions.

        From :attr:`MULTI_MIN` poses, with the ``[fast]`` extra, the back-substitution reads each
        entry of the factor once for all ``3 b`` columns (:meth:`multi_solver`); the result equals
        :meth:`pose`'s to rounding.  ``precision="float32"`` stores that factor in single precision
        (half its memory traffic; sums in float64, solved for the displacement from the reference:
        within 2e-7 of the target's bounding-box diagonal on horse -> camel, tested to ``1e-6``);
        without the multi-column solve it is the float64 path.
        """
        if precision not in ("float64", "float32"):
            raise TransferError(f"precision must be 'float64' or 'float32', got {precision!r}")
        if self.source is None:
            raise TransferError("Transfer was built without source=; pass the source reference to use pose()")
        Ps = turn_points(np.asarray(source_poses, np.float64), self._turn)
        if Ps.ndim != 3 or Ps.shape[1:] != self.source.vertices.shape:
            raise TransferError(f"source poses have shape {Ps.shape}, expected (b, "
                                f"{self.source.n_vertices}, 3) like the source reference")
        b = len(Ps)
        ws = self._workspace(b, precision)
        W = ws["W"]                                                         # (n_s, b, 3)
        np.subtract(Ps, self._src_origin, out=W.transpose(1, 0, 2))         # the source's frame
        out = np.empty((b, self._mesh.n_vertices, 3))
        self._poses(ws, constraint_positions, precision, out)
        self._release(ws)
        return out if self._weld is None else self._weld.expand(out, axis=1)

    def _workspace(self, b: int, precision: str) -> dict:
        """Buffers of a batch of ``b`` poses, kept between batches (fresh memory costs a page fault
        per 4 KiB, as much as the arithmetic here); taken from the object while in use, so two
        threads never share one (the viewer's export solves with the timeline's Transfer while the
        timeline solves frames: the pool is changed under a lock)."""
        import threading

        with self.__dict__.setdefault("_ws_lock", threading.Lock()):
            ws = self.__dict__.setdefault("_ws_pool", {}).pop((b, precision), None)
        if ws is None:
            nf, nc, n_s = len(self._layout.free), len(self._layout.fixed), self.source.n_vertices
            ws = {"key": (b, precision), "W": np.empty((n_s, b, 3)),
                  "E": np.empty((len(self._src_corners[0]), b, 3)), "R": np.empty((nf, b, 3)),
                  "x_c": np.empty((nc, b, 3)) if nc else None,
                  "pins": np.empty((self._layout.n_user, b, 3))}
        return ws

    def _release(self, ws: dict) -> None:
        """Give a batch's buffers back (at most two sizes are kept; under the pool's lock, so that
        two threads giving theirs back at once never drop the same one)."""
        import threading

        with self.__dict__.setdefault("_ws_lock", threading.Lock()):
            pool = self.__dict__.setdefault("_ws_pool", {})
            while len(pool) >= 2:
                pool.pop(next(iter(pool)))
            pool[ws["key"]] = ws

    def _poses(self, ws: dict, constraint_positions, precision: str, out: np.ndarray,
               allow_multi: bool = True) -> None:
        """:meth:`poses` of the poses in ``ws["W"] (n_s, b, 3)`` (each vertex's row holds the ``b``
        poses' coordinates, measured from the source's origin: the column layout of the right-hand
        sides), into ``out (b, n, 3)``."""
        W, R = ws["W"], ws["R"]
        b = W.shape[1]
        lay = self._layout
        ref = self._mesh.vertices
        nf, nc = len(lay.free), len(lay.fixed)
        multi = self.multi_solver(precision) if allow_multi and b >= self.MULTI_MIN else None
        # compiled normals with the multi-column solve, and for a big source (COMPILED_FROM: numba
        # is loaded by the set-up already; the same arithmetic to rounding)
        kernels = multi._kernels if multi is not None else self._pose_kernels()
        E = self._scaled_normals(W, kernels, ws["E"])  # (m_u, b, 3)
        # the right-hand sides, rows in the factor's order (see _order_operators); with the float32
        # factor for the displacement from the reference (x = ref + d), whose error is relative to
        # the motion rather than to the coordinates (a mesh far from the origin keeps its accuracy)
        single = multi is not None and precision == "float32"
        R[...] = (self._single_operators()[0] if single else self._ops_constant)[:, None, :]
        R2 = R.reshape(nf, 3 * b)
        spmm_add(self._L_pos, W.reshape(len(W), 3 * b), R2)
        spmm_add(self._L_nrm, E.reshape(len(E), 3 * b), R2)
        if nc:
            x_c = ws["x_c"]
            x_c[...] = ref[lay.fixed][:, None, :]
            if lay.n_user:
                pins = ws["pins"]                       # the pins' positions as given (target frame)
                pins[...] = self._pins_ref[:, None, :]
                for i, cp in enumerate(() if constraint_positions is None else constraint_positions):
                    if cp is not None:
                        pins[:, i] = self._constraint_positions(cp)
                np.subtract(pins, self._origin, out=x_c[: lay.n_user])
            spmm_add(self._ops_K_fc, x_c.reshape(nc, 3 * b), R2)            # minus K_fc x_c
            out[:, lay.fixed] = x_c.transpose(1, 0, 2)
        if multi is not None:
            Z = multi.solve_permuted(R2)
            if single:
                Z.reshape(nf, b, 3)[...] += self._single_operators()[1][:, None, :]
            if self._fast_placement():
                # one connected target, centroid or no anchor: the placement's shift from the sums
                # of the solved rows, applied while scattering them into the poses' arrays
                mean = Z.sum(axis=0).reshape(b, 3)
                if nc:
                    mean += ws["x_c"].sum(axis=0)
                mean /= len(ref)
                shift = self._ref_centroids[0][None] - mean
                if self.anchor[0] == "centroid":
                    shift += self._scale * (self._src_mean(W) - self._src_centroid[None, :])
                if not lay.translate[0]:
                    shift[...] = 0.0
                shift += self._origin                   # back from the solve's frame
                multi._kernels.scatter_shift(Z, self._ops_rows, shift, out)
                if nc:
                    out[:, lay.fixed] += shift[:, None, :]
            else:
                out[:, self._ops_rows] = Z.reshape(nf, b, 3).transpose(1, 0, 2)
                self._place_batch(out, W)
        else:
            # one pose: solved in the factor's order (3 columns: 0.31 against 0.37 s CPU at 1.4 M
            # unknowns); batches keep the permuting solve, whose scatter into the poses is sequential
            permuted = getattr(self._factor, "solve_permuted", None) if b == 1 else None   # (shipped: none)
            Z = permuted(R2) if permuted is not None and self._ops_order is not None else None
            if Z is not None:                   # solved in the factor's order (no permutations)
                out[:, self._ops_rows] = Z.reshape(nf, b, 3).transpose(1, 0, 2)
            else:
                if self._ops_order is not None:
                    R2 = np.empty_like(R2)
                    R2[self._ops_order] = R.reshape(nf, 3 * b)
                out[:, lay.free] = self._factor.solve(R2).reshape(nf, b, 3).transpose(1, 0, 2)
            self._place_batch(out, W)
        if lay.n_user:                                  # pins land exactly where asked
            out[:, lay.fixed[: lay.n_user]] = ws["pins"].transpose(1, 0, 2)
        follow(out, self._followers)

    def _fast_placement(self) -> bool:
        """The placement of a batch reduces to one translation per pose (a single connected
        component, fully matched, anchor centroid or none)."""
        return (len(self._layout.translate) == 1 and not self._placement
                and self.anchor[0] in ("centroid", "none"))

    def _order_operators(self) -> None:
        """Rows of the pose operators in the factor's fill-reducing order (CHOLMOD's), so the
        multi-column solve reads the right-hand sides as they are made; ``_ops_rows`` the target
        vertex of each row.  The constant part (identity rows) and ``-K_fc`` are kept in that order
        too."""
        lay = self._layout
        order = self._factor.permutation()
        self._ops_order = order
        const = self._rhs_constant if self._rhs_constant is not None else np.zeros((len(lay.free), 3))
        neg_K_fc = (-self._K_fc).tocsr()
        if order is None:
            self._ops_rows = lay.free
            self._ops_constant, self._ops_K_fc = const, neg_K_fc
            return
        self._ops_rows = lay.free[order]
        self._ops_constant = np.ascontiguousarray(const[order])
        self._ops_K_fc = neg_K_fc[order].tocsr()       # (the pose operators are built in this order)

    def _single_operators(self) -> tuple[np.ndarray, np.ndarray]:
        """The float32 path's ``(constant part, reference rows) (nf, 3)`` in the factor's order (see
        :meth:`_poses`: it solves for the displacement from the reference), made on its first use
        (a product with ``K_ff`` and two gathers of every row: a few tenths of a second at millions
        of triangles that the float64 path never needs) and kept."""
        got = self.__dict__.get("_ops_single")
        if got is None:
            lay, order = self._layout, self._ops_order
            ref = self._mesh.vertices[self._ops_rows]
            delta = self._ops_constant - (self._K_ff @ self._mesh.vertices[lay.free])[order]
            got = self._ops_single = (delta, ref)
        return got

    def _place_batch(self, X: np.ndarray, W: np.ndarray) -> None:
        """:meth:`_place` of every pose of a batch, in place: ``X (b, n, 3)`` the solved target
        vertices in the solve's frame, ``W (n_s, b, 3)`` the source poses from the source's origin (for
        the displacement)."""
        b = X.shape[0]
        if self._placement:                            # several parts, or partly matched
            D = self._source_moves(W)
            shift, turned = self._part_shifts(X, D)
            self._turn_parts(X, turned)
            shift += self._origin
            X += np.take(shift, self._layout.labels, axis=1)        # (a gather 5x faster than shift[:, labels])
            return
        lay = self._layout
        ref = self._mesh.vertices
        labels = lay.labels
        n_comp = len(lay.translate)
        if n_comp == 1:
            base = self._ref_centroids[None] - X.mean(axis=1)[:, None]              # (b, 1, 3)
        else:
            base = self._ref_centroids[None] - np.stack([self._comp_mean @ x for x in X])   # (b, n_comp, 3)
        mode, k = self.anchor[0], self._anchor_w
        d = np.zeros((b, 3))
        if mode == "centroid" and self.source is not None:
            d = self._scale * (self._src_mean(W) - self._src_centroid[None, :])
            d = d[:, None]
        elif mode == "vertex" and lay.translate[labels[k]]:
            d = (ref[k][None, :] - X[:, k] - base[:, labels[k]])[:, None]
        else:
            d = d[:, None]
        shift = base + d
        shift[:, ~lay.translate] = 0.0
        shift += self._origin                           # back from the solve's frame
        if n_comp == 1:
            X += shift
        else:
            X += shift[:, labels]

    #: poses solved together by :meth:`sequence` (fewer on big meshes, see :meth:`batch_size`)
    BATCH = 32
    #: bytes the buffers of one batch may take
    BATCH_BYTES = 256 << 20

    def batch_size(self, multi: bool = False) -> int:
        """Poses per batch of :meth:`sequence`: :attr:`BATCH`, or fewer so that one batch's buffers
        (right-hand sides, source poses and normals, solved vertices: about ``24 (2 n + n_s + m_s)``
        bytes per pose) stay within :attr:`BATCH_BYTES` (a 1.4 M-unknown target: 2 poses).  With a
        supernodal factor at least 2: its solve of 6 columns costs little more than of 3 (1.4 M
        unknowns: 0.36 s against 0.29 s), so two poses together cost 0.18 s each instead of 0.29 s.
        For a sequence on the multi-column solve (``multi``) at least :attr:`MULTI_MIN`: a
        simplicial factor's own solve costs the same per pose for any number of poses (a METIS-
        ordered 1.4 M-unknown factor: 0.35-0.48 s CPU a pose), the multi-column one reads the
        factor once for all of them (4 poses: 0.17-0.31 s a pose), worth the buffers of two more
        poses (about 100 MB each at that size)."""
        n_s = self.source.n_vertices if self.source is not None else 0
        per_pose = 24 * (len(self._layout.free) + self.target.n_vertices + n_s + len(self._src_corners[0])
                         if self.source is not None else 1)
        floor = self.MULTI_MIN if multi else 2 if getattr(self._factor, "supernodal", False) else 1
        return max(floor, min(self.BATCH, int(self.BATCH_BYTES // max(per_pose, 1))))

    def sequence_batches(self, total: int) -> list[tuple[int, int, bool]]:
        """How :meth:`sequence` solves ``total`` poses: its batches ``(start, stop, multi)``, poses
        ``start:stop`` together, with the multi-column solve when ``multi`` (the sequence's work
        repays its kernels, :meth:`_multi_pays`, and the batch has at least :attr:`MULTI_MIN`
        poses, :meth:`batch_size`'s floor for such a sequence; a machine without it solves such a
        batch with the factor's own solve)."""
        multi = self._multi_pays(total) if self.source is not None else False
        batch = self.batch_size(multi and total >= self.MULTI_MIN and self.backend == "cholmod"
                                and multi_solve_available())
        return [(start, min(start + batch, total), multi and min(start + batch, total) - start >= self.MULTI_MIN)
                for start in range(0, total, batch)]

    def sequence(self, source_poses: Iterable[np.ndarray],
                 constraint_positions: Sequence[np.ndarray] | None = None, *,
                 precision: str = "float64") -> Work[np.ndarray]:
        """Generator over poses: yields ``Progress("pose", i + 1, total, data={"index", "vertices",
        "seconds"})`` per pose and returns the ``(frames, n, 3)`` result.  Cancel with ``.close()``.

        Poses are solved :meth:`batch_size` at a time (:meth:`poses`, ``precision`` as there; the
        multi-column solve when :attr:`MULTI_SEQUENCE_WORK` says it repays loading its kernels);
        ``seconds`` is the batch's time per pose."""
        if precision not in ("float64", "float32"):
            raise TransferError(f"precision must be 'float64' or 'float32', got {precision!r}")
        poses = list(source_poses) if not isinstance(source_poses, np.ndarray) else source_poses
        total = len(poses)
        out = np.empty((total, self.target.n_vertices, 3))
        for start, stop, multi in self.sequence_batches(total):
            t0 = time.perf_counter()
            ws = self._workspace(stop - start, precision)
            for i, P in enumerate(poses[start:stop]):
                np.subtract(turn_points(self._check_pose(P), self._turn), self._src_origin, out=ws["W"][:, i])
            cps = None if constraint_positions is None else list(constraint_positions[start:stop])
            if self._weld is None:
                self._poses(ws, cps, precision, out[start:stop], multi)
            else:                                   # solved on the welded mesh, copied to each copy
                done = ws.get("X")
                if done is None:
                    done = ws["X"] = np.empty((stop - start, self._mesh.n_vertices, 3))
                self._poses(ws, cps, precision, done, multi)
                self._weld.expand(done, axis=1, out=out[start:stop])
            self._release(ws)
            seconds = (time.perf_counter() - t0) / (stop - start)
            for i in range(start, stop):
                yield Progress("pose", i + 1, total, f"pose {i + 1}/{total}",
                               {"index": i, "vertices": out[i], "seconds": seconds})
        return out

    # -- reference / testing ---------------------------------------------

    def full_system(self) -> tuple[sp.csr_matrix, np.ndarray]:
        """The uneliminated least-squares matrix ``A (3k [+ 3u], n + m)`` and the fixed vertex indices.

        Solving ``A^T A [x; x4] = A^T C`` (``C`` from :meth:`full_rhs`) with
        the same vertices held gives the same vertex solution as
        :meth:`solve` (used by tests and the benchmark baseline).  The rows
        are the pairs', then the unmatched triangles' identity rows when
        ``unmatched_weight > 0``.  Columns and fixed indices are the solve's
        vertices: those of the welded target for a target cut at seams
        (see :mod:`dtviewer.core.weld`), else the target's own.
        """
        Av, A4 = self._rows()
        return sp.hstack([Av, A4]).tocsr(), self._layout.fixed

    def full_rhs(self, S: np.ndarray) -> np.ndarray:
        """Right-hand side ``C`` of :meth:`full_system` for source gradients ``S (m_s, 3, 3)``."""
        C = rhs_from_gradients(np.asarray(S, np.float64), self.pairs)
        if not self._partial:
            return C
        return np.vstack([C, np.sqrt(self.unmatched_weight) * identity_rhs(len(self.unmatched))])


def transfer(source_reference, source_poses, target_reference, mapping=None, **kwargs) -> np.ndarray:
    """One-shot deformation transfer.

    Parameters
    ----------
    source_reference, target_reference : Mesh or (vertices, faces)
    source_poses : (frames, n_s, 3) or (n_s, 3) array
    mapping : (k, 2) triangle map, None for the identity
    **kwargs : passed to :class:`Transfer` (anchor, constraints, unmatched_weight, backend)

    Returns
    -------
    (frames, n_t, 3) deformed target vertices ((n_t, 3) for a single pose).
    """
    T = Transfer(target_reference, mapping, source=source_reference, **kwargs)
    P = np.asarray(source_poses, np.float64)
    if P.ndim == 2:
        return T.pose(P)
    return np.stack([T.pose(p) for p in P])
