"""Compiled candidate test of :class:`dtviewer.core.closest.SurfaceQuery` (numba, the ``[fast]``
extra), for big queries.

:func:`best_candidates` does what ``SurfaceQuery._test`` does with numpy -- the closest point of
each candidate triangle (Ericson's region test, the same formulas in the same order, IEEE
arithmetic without fast-math), the distance, the normal test, the closest candidate -- one
(point, candidate) pair at a time, without the ``(q, k, 3, 3)`` temporaries the vectorized test
builds.  Imported only for queries of :data:`dtviewer.core.closest.COMPILED_MIN_PAIRS` pairs or
more: numba's import and the load of the compiled kernel from its cache take a few tenths of a
second, the first compilation on a machine a few seconds (cached on disk after that).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):  # pragma: no cover - compiled
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    aa = abx * abx + aby * aby + abz * abz
    cc = acx * acx + acy * acy + acz * acz
    bc = abx * acx + aby * acy + abz * acz
    d3, d4 = d1 - aa, d2 - bc
    d5, d6 = d1 - bc, d2 - cc
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    # the regions from the highest priority down (the vectorized test applies them the other way
    # round, each overriding the previous)
    if d1 <= 0 and d2 <= 0:                                   # vertex a
        s, t = 0.0, 0.0
    elif d3 >= 0 and d4 <= d3:                                # vertex b
        s, t = 1.0, 0.0
    elif vc <= 0 and d1 >= 0 and d3 <= 0:                     # edge ab
        s, t = d1 / (d1 - d3), 0.0
    elif d6 >= 0 and d5 <= d6:                                # vertex c
        s, t = 0.0, 1.0
    elif vb <= 0 and d2 >= 0 and d6 <= 0:                     # edge ac
        s, t = 0.0, d2 / (d2 - d6)
    elif va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:       # edge bc
        u = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        s, t = 1.0 - u, u
    else:                                                     # face interior
        denom = va + vb + vc
        s, t = vb / denom, vc / denom
    ox = ax + abx * s + acx * t
    oy = ay + aby * s + acy * t
    oz = az + abz * s + acz * t
    if math.isfinite(ox) and math.isfinite(oy) and math.isfinite(oz):
        return ox, oy, oz
    # degenerate triangle: the closest of its three edges' closest points (the first on ties)
    best = np.inf
    rx, ry, rz = ox, oy, oz
    for e in range(3):
        if e == 0:
            sx, sy, sz, ex, ey, ez = ax, ay, az, bx, by, bz
        elif e == 1:
            sx, sy, sz, ex, ey, ez = bx, by, bz, cx, cy, cz
        else:
            sx, sy, sz, ex, ey, ez = cx, cy, cz, ax, ay, az
        ux, uy, uz = ex - sx, ey - sy, ez - sz
        L = ux * ux + uy * uy + uz * uz
        w = ((px - sx) * ux + (py - sy) * uy + (pz - sz) * uz) / L if L > 0 else 0.0
        w = min(max(w, 0.0), 1.0)
        qx, qy, qz = sx + ux * w, sy + uy * w, sz + uz * w
        dx, dy, dz = qx - px, qy - py, qz - pz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if e == 0 or d < best:
            best = d
            rx, ry, rz = qx, qy, qz
    return rx, ry, rz


@numba.njit(cache=True, nogil=True, error_model="numpy")
def best_candidates(P, Nrm, use_normals, idx, corners, normals):  # pragma: no cover - compiled
    """For each point ``P[i]`` and its candidate triangles ``idx[i] (k,)``: the closest point, its
    distance and triangle among the candidates (those facing ``Nrm[i]``'s way, a positive dot
    product of the normals, when ``use_normals``); distance ``inf`` when none qualifies."""
    q, k = idx.shape
    out_p = np.empty((q, 3))
    out_d = np.empty(q)
    out_f = np.empty(q, np.int64)
    for i in range(q):
        px, py, pz = P[i, 0], P[i, 1], P[i, 2]
        bd = np.inf
        first = True
        for j in range(k):
            f = idx[i, j]
            c = corners[f]
            ox, oy, oz = _closest_on_triangle(px, py, pz, c[0, 0], c[0, 1], c[0, 2], c[1, 0], c[1, 1], c[1, 2],
                                              c[2, 0], c[2, 1], c[2, 2])
            dx, dy, dz = ox - px, oy - py, oz - pz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if use_normals and not (normals[f, 0] * Nrm[i, 0] + normals[f, 1] * Nrm[i, 1]
                                    + normals[f, 2] * Nrm[i, 2] > 0):
                d = np.inf
            if first or d < bd:          # the first minimum, as argmin
                first = False
                bd = d
                out_p[i, 0], out_p[i, 1], out_p[i, 2] = ox, oy, oz
                out_f[i] = f
        out_d[i] = bd
    return out_p, out_d, out_f
