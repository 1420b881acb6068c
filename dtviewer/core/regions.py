"""Regions of a mesh: connected sets of triangles, and a name for where a place lies on a mesh.

A name is a place's position in a bounding box, in the mesh's own axes:
``"+y +z"`` is the high, +z end; an axis is named when the place lies in its
outer third on that side; ``"middle"`` when none is.  The neutral-pose check
and the partial-map report name their regions this way; the report names a
region whose centre is in the middle (one wrapped around the mesh, like the
back of a head around a face) by the side it leans to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .gradients import degenerate_faces


def box_name(point: np.ndarray, lo: np.ndarray, hi: np.ndarray, labels=("x", "y", "z")) -> str:
    """Name of ``point (3,)`` by its place in the box ``lo (3,)`` .. ``hi (3,)``, e.g. ``"+z -y"``."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    half = np.maximum((hi - lo) / 2, 1e-300)
    c = (np.asarray(point, np.float64) - (lo + hi) / 2) / half
    words = [("+" if coord > 0 else "-") + label for coord, label in zip(c, labels) if abs(coord) >= 1 / 3]
    return " ".join(words) if words else "middle"


def named_after_markers(names, fallback: str, limit: int = 3) -> str:
    """A region's name from the names of the markers it contains (``"left front hoof, left knee"``),
    the first ``limit`` of them and how many more; ``fallback`` (its box name) when none is named."""
    named = list(dict.fromkeys(str(n).strip() for n in names if n and str(n).strip()))
    if not named:
        return fallback
    more = len(named) - limit
    return ", ".join(named[:limit]) + (f" and {more} more" if more > 0 else "")


def unmatched_faces(vertices: np.ndarray, faces: np.ndarray, matched: np.ndarray,
                    degenerate: np.ndarray | None = None) -> np.ndarray:
    """Non-degenerate triangles ``(u,)`` of the mesh ``(vertices, faces (m, 3))`` not among the
    indices ``matched``: the part of a mesh a triangle map does not reach.  ``degenerate (m,)``:
    the mesh's :func:`degenerate_faces` when the caller has it already."""
    hit = np.zeros(len(faces), bool)
    hit[np.asarray(matched, np.int64)] = True
    if degenerate is None:
        degenerate = degenerate_faces(vertices, faces)
    return np.flatnonzero(~hit & ~degenerate)


def triangle_components(faces: np.ndarray, selected: np.ndarray) -> list[np.ndarray]:
    """Connected components of the triangles ``selected (s,)`` of ``faces (m, 3)``, two triangles
    being connected when they share an edge; each component is an array of triangle indices,
    largest first (ties: lowest index first)."""
    F = np.asarray(faces, np.int64)
    sel = np.unique(np.asarray(selected, np.int64))
    if sel.size == 0:
        return []
    sub = F[sel]
    s = len(sel)
    e = np.concatenate([sub[:, [0, 1]], sub[:, [1, 2]], sub[:, [2, 0]]])
    e.sort(axis=1)
    owner = np.tile(np.arange(s), 3)
    _, key = np.unique(e, axis=0, return_inverse=True)
    key = key.ravel()
    # triangles sharing an edge key are connected: link each to the first owner of its key
    first = np.full(key.max() + 1, -1, np.int64)
    order = np.argsort(key, kind="stable")
    k_sorted = key[order]
    starts = np.r_[0, np.flatnonzero(np.diff(k_sorted)) + 1]
    first[k_sorted[starts]] = owner[order][starts]
    A = sp.csr_matrix((np.ones(len(owner)), (owner, first[key])), shape=(s, s))
    n, labels = connected_components(A, directed=False)
    comps = [sel[labels == c] for c in range(n)]
    comps.sort(key=lambda c: (-len(c), int(c[0])))
    return comps


@dataclass
class Region:
    """A connected set of triangles of a mesh.

    Attributes
    ----------
    name : its place in the mesh's bounding box (:func:`box_name`; a region around the middle, such
        as the back of a head wrapped around a face, by the side it leans to); repeated names get
        ``" #2"``, ...
    faces : (r,) triangle indices
    share : fraction of the mesh's triangles
    area_share : fraction of the mesh's surface area
    center : (3,) area-weighted centroid
    """

    name: str
    faces: np.ndarray
    share: float
    area_share: float
    center: np.ndarray

    def to_dict(self) -> dict:
        """JSON-able summary (without the triangle list): name, triangles, share, area_share, center."""
        return {"name": self.name, "triangles": int(len(self.faces)), "share": float(self.share),
                "area_share": float(self.area_share), "center": [float(c) for c in self.center]}


def _lean_name(point: np.ndarray, lo: np.ndarray, hi: np.ndarray, labels=("x", "y", "z")) -> str:
    """Name of a place near the middle of the box by the side it leans to (the axes whose offset is
    at least half the largest); ``"middle"`` when it leans nowhere (under 5 % of the half extent)."""
    half = np.maximum((np.asarray(hi, np.float64) - lo) / 2, 1e-300)
    c = (np.asarray(point, np.float64) - (np.asarray(lo, np.float64) + hi) / 2) / half
    top = float(np.abs(c).max())
    if top < 0.05:
        return "middle"
    return " ".join(("+" if v > 0 else "-") + label for v, label in zip(c, labels) if abs(v) >= 0.5 * top)


def regions(vertices: np.ndarray, faces: np.ndarray, selected: np.ndarray) -> list[Region]:
    """The connected regions of triangles ``selected`` of the mesh ``(vertices (n, 3), faces (m, 3))``,
    largest first, named by their place in the mesh's bounding box."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    comps = triangle_components(F, selected)
    if not comps:
        return []
    T = V[F]
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    total = float(area.sum()) or 1.0
    centroid = T.mean(axis=1)
    used = V[np.unique(F)]
    lo, hi = used.min(axis=0), used.max(axis=0)
    out: list[Region] = []
    seen: dict[str, int] = {}
    for c in comps:
        a = area[c]
        center = (a @ centroid[c]) / a.sum() if a.sum() > 0 else centroid[c].mean(axis=0)
        name = box_name(center, lo, hi) if len(c) < len(F) else "whole mesh"
        if name == "middle":
            name = _lean_name(center, lo, hi)
        seen[name] = seen.get(name, 0) + 1
        if seen[name] > 1:
            name = f"{name} #{seen[name]}"
        out.append(Region(name, c, len(c) / len(F), float(a.sum()) / total, center))
    return out
