"""Welding of coincident vertices for the solves.

Meshes exported by game engines and glTF exporters are cut at UV or normal seams: a vertex on a
seam is written once per side, at exactly the same position, and the triangles of each side use
their own copy.  Nothing in a gradient-based solve ties the copies together, so a deformation opens
the cut.  The solves therefore work on the welded mesh: vertices with bitwise equal coordinates
(``-0.0`` and ``0.0`` are one position) are one unknown, faces are re-indexed to the welded
vertices, and each result is copied back to every copy, so the file's vertex order and count are
kept and the copies stay exactly together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import DtviewerWarning


@dataclass(frozen=True)
class Weld:
    """Index map of a welded mesh.

    Attributes
    ----------
    keep : (nw,) the file vertex standing for each welded vertex (the first of its copies, in file
        order, so the welded vertices keep the file's order)
    inverse : (n,) the welded vertex of each file vertex (``keep[inverse[i]]`` sits on vertex ``i``)
    """

    keep: np.ndarray
    inverse: np.ndarray

    @property
    def n_welded(self) -> int:
        return len(self.keep)

    def faces(self, faces: np.ndarray) -> np.ndarray:
        """``faces`` re-indexed to the welded vertices."""
        return self.inverse[np.asarray(faces, np.int64)]

    def on_faces(self, faces: np.ndarray) -> np.ndarray:
        """``(nw,)`` the file vertex standing for each welded vertex on the surface of ``faces``:
        its first copy a face uses (:attr:`keep`'s where no face uses any), so that a pose is read
        where its triangles are (a vertex no face uses moves nothing, wherever a pose puts it)."""
        used = np.flatnonzero(np.bincount(np.asarray(faces, np.int64).ravel(), minlength=len(self.inverse)))
        first = np.full(self.n_welded, len(self.inverse), np.int64)
        np.minimum.at(first, self.inverse[used], used)          # each welded vertex's first used copy
        return np.where(first < len(self.inverse), first, self.keep)

    def expand(self, X: np.ndarray, axis: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """Welded values ``X`` copied back to every file vertex (one gather along ``axis``)."""
        return np.take(X, self.inverse, axis=axis, out=out)


def weld(vertices: np.ndarray) -> Weld | None:
    """The :class:`Weld` of ``vertices (n, 3)``, or ``None`` when no two vertices share a position
    (the mesh is its own welded mesh).

    One position: bitwise equal coordinates once ``-0.0`` is made ``0.0`` (so equal values); a vertex
    with a NaN coordinate shares its position with no other, as NaN equals nothing.  This is the one
    grouping of vertices by position: the seam report (:func:`dtviewer.core.meshio.coincident_vertices`)
    and the joining of an STL's corners use it too."""
    V = np.asarray(vertices, np.float64)
    n = len(V)
    if n < 2:
        return None
    X = np.ascontiguousarray(V + 0.0)                    # -0.0 and 0.0 are one position
    h = X.view(np.uint64).reshape(n, 3)
    # a hash of the bits, only to tell quickly that all positions differ; the high half is folded
    # into the low one first, as a product carries bits upward only and round coordinates (small
    # integers: a box, a voxel or CAD mesh) differ in their high bits only
    g = (h >> np.uint64(32)) ^ h
    with np.errstate(over="ignore"):
        key = ((g[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ (g[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F))
               ^ (g[:, 2] * np.uint64(0x165667B19E3779F9)))
    if not (np.diff(np.sort(key)) == 0).any():           # different hashes: different positions
        return None
    # exact grouping: equal hashes together, in file order; where one hash is shared by different
    # positions (rare), by the coordinates' bits themselves
    order = np.argsort(key, kind="stable")
    hs = h[order]
    start = np.ones(n, bool)
    start[1:] = (hs[1:] != hs[:-1]).any(axis=1)
    ks = key[order]
    if (start[1:] & (ks[1:] == ks[:-1])).any():
        order = np.lexsort((np.arange(n), h[:, 2], h[:, 1], h[:, 0]))
        hs = h[order]
        start[1:] = (hs[1:] != hs[:-1]).any(axis=1)
    start |= np.isnan(X[order]).any(axis=1)               # NaN is no position another vertex shares
    if start.all():
        return None
    group = np.cumsum(start) - 1                          # group of each sorted position
    first = order[start]                                  # each group's first file vertex
    rank = np.empty(len(first), np.int64)
    by_file = np.argsort(first, kind="stable")
    rank[by_file] = np.arange(len(first))
    inverse = np.empty(n, np.int64)
    inverse[order] = rank[group]
    return Weld(np.sort(first), inverse)


class OpeningCutWarning(DtviewerWarning):
    """A source cut opens in a pose while the target's coincident vertices are joined for the solve."""


#: how far apart (a fraction of the reference's bounding-box diagonal) copies of one position must
#: move in a pose to count as a cut that opens
OPENING_TOLERANCE = 1e-9

#: copies closer than this times their largest coordinate (in magnitude) are not apart: two float32
#: roundings of one position differ by at most ``sqrt(3) * eps`` of it (a pose written by a tool that
#: skins each copy separately in float32), and no cut that opens visibly is that narrow
ROUNDING = 4 * float(np.finfo(np.float32).eps)


def apart(A: np.ndarray, B: np.ndarray, limit: float, at: np.ndarray | None = None) -> np.ndarray:
    """``(..., c)`` bool: the points ``A`` and ``B`` ``(..., c, 3)`` are farther apart than ``limit``
    and than float32 rounding (:data:`ROUNDING`) of their coordinates; ``at`` (``(..., c, 3)``,
    broadcast): the positions whose rounding counts instead of ``A`` and ``B`` (a rig's neutral for
    its blendshape deltas)."""
    d = np.linalg.norm(A - B, axis=-1)
    size = np.maximum(np.abs(A).max(axis=-1), np.abs(B).max(axis=-1)) if at is None else np.abs(at).max(axis=-1)
    return d > np.maximum(limit, ROUNDING * size)


@dataclass(frozen=True)
class OpeningCut:
    """Coincident vertices of a reference that move apart in a pose (see :func:`opening_cut`).

    Attributes
    ----------
    pose : index of the first pose in which they do
    vertices : (c,) the file vertices of the first such position (in file order)
    distance : how far apart the farthest copy moves from the first one in that pose
    """

    pose: int
    vertices: np.ndarray
    distance: float

    def message(self, pose_name: str | None = None, fix: str = "pass --keep-cuts",
                joined: str = "the target's cuts are joined for the solve") -> str:
        """The warning for a transfer that joins the target's coincident vertices: which source
        vertices open in which pose, what keeps the target's together (``joined``), and ``fix``."""
        shown = ", ".join(str(int(v)) for v in self.vertices[:4]) + (", ..." if len(self.vertices) > 4 else "")
        name = "" if pose_name is None or pose_name == str(self.pose + 1) else f" ({pose_name})"
        return (f"source vertices {shown} share one position in the reference but move apart in pose "
                f"{self.pose + 1}{name} by {self.distance:.3g} (a cut that opens, such as lips); {joined}; "
                f"{fix} if they must open too")


def coincident_copies(vertices: np.ndarray, tolerance: float = OPENING_TOLERANCE):
    """``(weld, copies, lead, limit)`` of ``vertices (n, 3)``: its :func:`weld`, every copy of a
    shared position but each position's first (``copies (c,)``), the first copy of each
    (``lead (c,)``), and ``tolerance`` times the bounding-box diagonal of the finite vertices (how
    far apart copies may move and still count as closed); None without coincident vertices."""
    V = np.asarray(vertices, np.float64)
    w = weld(V)
    if w is None:
        return None
    copies = np.flatnonzero(w.keep[w.inverse] != np.arange(len(V)))   # every copy but each first one
    finite = np.isfinite(V).all(axis=1)
    lo, hi = V[finite].min(axis=0), V[finite].max(axis=0)
    return w, copies, w.keep[w.inverse[copies]], tolerance * float(np.linalg.norm(hi - lo))


def opening_cut(vertices: np.ndarray, poses: np.ndarray, tolerance: float = OPENING_TOLERANCE,
                chunk: int = 64) -> OpeningCut | None:
    """The first cut of a reference that opens in ``poses``, or ``None``.

    ``vertices (n, 3)`` the reference, ``poses (frames, n, 3)`` (or one ``(n, 3)`` pose): vertices that
    share one position in the reference (grouped as :func:`weld` groups them) and are farther apart than
    ``tolerance`` times the reference's bounding-box diagonal in some pose, and farther than float32
    rounding of their coordinates (:func:`apart`).  A seam's copies move together; a slit written
    with coincident vertices (closed lips) opens.  Frames are compared
    ``chunk`` at a time, on the copies only."""
    cuts = coincident_copies(vertices, tolerance)
    if cuts is None:
        return None
    w, copies, lead, limit = cuts
    P = np.asarray(poses)
    if P.ndim == 2:
        P = P[None]
    for start in range(0, len(P), chunk):
        block = np.asarray(P[start:start + chunk], np.float64)
        d = np.linalg.norm(block[:, copies] - block[:, lead], axis=2)         # (b, copies)
        over = apart(block[:, copies], block[:, lead], limit)
        if over.any():
            f = int(np.flatnonzero(over.any(axis=1))[0])
            j = copies[np.flatnonzero(over[f])[0]]                           # first opening copy
            group = np.flatnonzero(w.inverse == w.inverse[j])
            far = float(d[f][w.inverse[copies] == w.inverse[j]].max())
            return OpeningCut(start + f, group, far)
    return None
