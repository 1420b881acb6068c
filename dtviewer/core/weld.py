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
        used = np.unique(np.asarray(faces, np.int64))
        welded, first = np.unique(self.inverse[used], return_index=True)
        out = self.keep.copy()
        out[welded] = used[first]
        return out

    def expand(self, X: np.ndarray, axis: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """Welded values ``X`` copied back to every file vertex (one gather along ``axis``)."""
        return np.take(X, self.inverse, axis=axis, out=out)


def weld(vertices: np.ndarray) -> Weld | None:
    """The :class:`Weld` of ``vertices (n, 3)``, or ``None`` when no two vertices share a position
    (the mesh is its own welded mesh)."""
    V = np.asarray(vertices, np.float64)
    n = len(V)
    if n < 2:
        return None
    X = np.ascontiguousarray(V + 0.0)                    # -0.0 and 0.0 are one position
    h = X.view(np.uint64).reshape(n, 3)
    with np.errstate(over="ignore"):
        key = ((h[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ (h[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F))
               ^ (h[:, 2] * np.uint64(0x165667B19E3779F9)))
    if not (np.diff(np.sort(key)) == 0).any():           # different hashes: different positions
        return None
    # exact grouping: sort by the coordinates' bits, ties in file order
    order = np.lexsort((np.arange(n), h[:, 2], h[:, 1], h[:, 0]))
    hs = h[order]
    start = np.ones(n, bool)
    start[1:] = (hs[1:] != hs[:-1]).any(axis=1)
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
