"""Inspection colours (numpy only, no Qt).

- :func:`smooth_field`: a smooth colour per source vertex (low-frequency
  functions of the position in the bounding box mapped to RGB);
- :func:`transfer_face_colors`: each target triangle gets the mean colour of its
  matched source triangles (unmatched ones :data:`UNMATCHED`), so regions the
  correspondence maps wrongly show up as colour mismatches;
- :func:`surface_distance`: per-vertex distance of points to a triangle surface,
  for the fit heatmap;
- :func:`coloring`: the colouring policy -- what each view shows for a colour mode, given the
  current correspondence and distances (plain when a result is missing or out of date).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UNMATCHED = np.array([1.0, 0.0, 1.0])   # magenta
PLAIN_SOURCE = (0.80, 0.82, 0.86)
PLAIN_TARGET = (0.86, 0.80, 0.74)
MATCHED_GREY = np.array([0.78, 0.78, 0.80])


def smooth_field(vertices: np.ndarray) -> np.ndarray:
    """Colours ``(n, 3)`` in [0, 1]: smooth over the surface, distinct across the bbox.

    Uses the position normalized per bbox axis (longest first), passed through a
    half-period of a cosine per channel with mixed axes so that every part of the
    mesh gets a different hue.
    """
    V = np.asarray(vertices, np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    q = (V - lo) / np.maximum(hi - lo, 1e-12)               # per-axis [0, 1]
    order = np.argsort(-(hi - lo))                          # longest axis first
    a, b, c = q[:, order[0]], q[:, order[1]], q[:, order[2]]
    r = 0.5 - 0.5 * np.cos(np.pi * a)
    g = 0.5 - 0.5 * np.cos(np.pi * (0.6 * b + 0.4 * (1 - a)))
    bl = 0.5 - 0.5 * np.cos(np.pi * (0.7 * c + 0.3 * (1 - b)))
    return np.clip(np.stack([0.1 + 0.85 * r, 0.1 + 0.85 * g, 0.1 + 0.85 * bl], axis=1), 0, 1)


def face_colors(vertex_colors: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-face mean of ``vertex_colors (n, 3)`` over ``faces (m, 3)``: ``(m, 3)``."""
    C = np.asarray(vertex_colors, np.float64)
    return C[np.asarray(faces)].mean(axis=1)


def transfer_face_colors(source_face_colors: np.ndarray, pairs: np.ndarray, n_target_faces: int,
                         unmatched=UNMATCHED) -> np.ndarray:
    """Target face colours ``(m_t, 3)``: the mean colour of each target triangle's matched
    source triangles (``pairs (k, 2)`` of source/target triangle), ``unmatched`` where none."""
    P = np.asarray(pairs, np.int64).reshape(-1, 2)
    S = np.asarray(source_face_colors, np.float64)
    count = np.bincount(P[:, 1], minlength=n_target_faces).astype(np.float64)
    out = np.empty((n_target_faces, 3))
    for ch in range(3):
        out[:, ch] = np.bincount(P[:, 1], S[P[:, 0], ch], minlength=n_target_faces)
    hit = count > 0
    out[hit] /= count[hit, None]
    out[~hit] = unmatched
    return out


def matched_mask(pairs: np.ndarray, n_faces: int, column: int) -> np.ndarray:
    """(n_faces,) bool: faces appearing in ``pairs[:, column]``."""
    mask = np.zeros(n_faces, bool)
    P = np.asarray(pairs, np.int64).reshape(-1, 2)
    mask[P[:, column]] = True
    return mask


def unmatched_colors(pairs: np.ndarray, n_faces: int, column: int) -> np.ndarray:
    """(n_faces, 3): grey for matched faces, :data:`UNMATCHED` for the others."""
    mask = matched_mask(pairs, n_faces, column)
    out = np.tile(MATCHED_GREY, (n_faces, 1))
    out[~mask] = UNMATCHED
    return out


def surface_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Distance ``(k,)`` of each of ``points (k, 3)`` to the triangle surface (V, F)
    (certified nearest-triangle search of :class:`dtviewer.core.closest.SurfaceQuery`)."""
    from dtviewer.core.closest import SurfaceQuery

    query = SurfaceQuery(np.asarray(vertices, np.float64), np.asarray(faces, np.int64))
    res = query.query(np.asarray(points, np.float64), k=16, max_candidates=256)
    return np.asarray(res.distances, np.float64)


HEAT_STOPS = ((0.0, (0.15, 0.25, 0.85)), (0.5, (0.95, 0.9, 0.25)), (1.0, (0.85, 0.1, 0.1)))
#: the heatmap's absolute scale: red at this distance (% of the target's diagonal) and beyond
HEAT_MAX_PCT = 1.0


def heat_colors(values: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """Map ``values (k,) >= 0`` to the blue-yellow-red ramp :data:`HEAT_STOPS` ``(k, 3)``, red from
    ``vmax`` on (default: the 95th percentile)."""
    v = np.asarray(values, np.float64)
    top = float(vmax) if vmax else float(np.percentile(v, 95)) if v.size else 1.0
    t = np.clip(v / max(top, 1e-12), 0, 1)[:, None]
    stops = np.array([rgb for _, rgb in HEAT_STOPS])
    lo = np.where(t < 0.5, stops[0], stops[1])
    hi = np.where(t < 0.5, stops[1], stops[2])
    u = np.where(t < 0.5, t * 2, (t - 0.5) * 2)
    return lo + (hi - lo) * u


@dataclass(frozen=True)
class ColorBar:
    """An on-screen colour scale: ``title``, values from 0 to ``vmax`` along ``stops`` ((position
    0..1, rgb) each), ``ticks`` ((value, text) each)."""

    title: str
    vmax: float
    ticks: tuple
    stops: tuple = HEAT_STOPS


def _units(x: float) -> str:
    return f"{x:.2g}" if x < 1e4 else f"{x:.3g}"


def heat_bar(diagonal: float) -> ColorBar:
    """The heatmap's colour bar: the distance to the other mesh from 0 to :data:`HEAT_MAX_PCT` % of
    the target's ``diagonal`` (its size, in the title in the meshes' units; red beyond), ticks in %
    of it, the last also in units."""
    vmax = HEAT_MAX_PCT / 100.0 * diagonal
    ticks = tuple((f * vmax, f"{f * HEAT_MAX_PCT:g} %" if f < 1 else f">= {HEAT_MAX_PCT:g} % ({_units(vmax)})")
                  for f in (0.0, 0.25, 0.5, 1.0))
    return ColorBar(f"fit distance, % of the size ({_units(diagonal)})", vmax, ticks)


def partial_map_report(source, target, corr) -> dict:
    """The partial-map fields of ``corr``'s report (:func:`dtviewer.core.correspondence.partial_map_report`),
    computed from its pairs when the report lacks them (a file from before they were reported)."""
    report = getattr(corr, "report", None) or {}
    if "target_unmatched_regions" in report and "source_unmatched_regions" in report:
        return report
    # computed once per map and pair of meshes (the panel asks on every refresh)
    kept = getattr(corr, "_dt_partial", None)
    if kept is not None and kept[0] is source and kept[1] is target and kept[2] is corr.pairs:
        return kept[3]
    from dtviewer.core.correspondence import partial_map_report as compute

    out = compute(source, target, corr.pairs)
    try:
        corr._dt_partial = (source, target, corr.pairs, out)
    except AttributeError:               # an object that takes no attribute: computed each time
        pass
    return out


def unmatched_text(report: dict, side: str, regions: int = 3) -> str:
    """``"71.3 % of the triangles (71.5 % of the area) in 1 region: -z 71.5 %"`` for ``side``."""
    share = report.get(f"{side}_unmatched")
    if share is None:
        return "-"
    regs = report.get(f"{side}_unmatched_regions") or []
    if not regs:
        return "none"
    count = report.get(f"{side}_unmatched_region_count", len(regs))
    names = ", ".join(f"{r['name']} {r['area_share']:.1%}" for r in regs[:regions])
    more = f", {count - regions} more" if count > regions else ""
    return (f"{share:.1%} of the triangles ({report.get(f'{side}_unmatched_area', 0.0):.1%} of the area) in "
            f"{count} region{'s' if count > 1 else ''}: {names}{more}")


def unmatched_line(report: dict, unmatched_weight: float | None) -> str:
    """The status line of the unmatched-triangles colouring: each mesh's unmatched part, and how
    the transfer treats the target's (the identity term with its weight, or no equation)."""
    line = f"unmatched (magenta): source {unmatched_text(report, 'source')}; target {unmatched_text(report, 'target')}"
    if report.get("target_unmatched_regions") and unmatched_weight is not None:
        line += (f" -- they keep their shape (unmatched weight {unmatched_weight:g})" if unmatched_weight > 0
                 else " -- they get no equation (unmatched weight 0)")
    return line


def coloring(mode: str, source, target, corr, distances=None, unmatched_weight=None) -> tuple[dict, dict, str]:
    """The colouring policy: ``(source view, target view, status line)``.

    Each view's part is the keyword arguments of ``MeshView.set_colors``: ``{"mode": "plain"}``,
    ``{"mode": ..., "point_rgb": (n, 3)}`` or ``{"mode": ..., "cell_rgb": (m, 3)}``. ``corr`` is the
    *current* correspondence (None when missing or out of date: the views are plain, except the
    source's own colour field); ``distances`` the fit (a :class:`dtviewer.core.quality.FitDetails`;
    heatmap, on both meshes at the absolute scale of :func:`heat_bar`, whose colour bar the views'
    parts carry as ``"colorbar"``; None while it is measured); ``unmatched_weight`` the transfer's,
    named in the unmatched colouring's line.
    """
    plain = {"mode": "plain"}
    if source is None:
        return plain, plain, ""
    if mode == "field":
        field = smooth_field(source.vertices)
        left = {"mode": "field", "point_rgb": field}
        if corr is None or target is None:
            return left, plain, ""
        cells = transfer_face_colors(face_colors(field, source.faces), corr.pairs, target.n_faces)
        return left, {"mode": "field", "cell_rgb": cells}, ""
    if corr is None or target is None or mode == "plain":
        return plain, plain, ""
    if mode == "unmatched":
        return ({"mode": "unmatched", "cell_rgb": unmatched_colors(corr.pairs, source.n_faces, 0)},
                {"mode": "unmatched", "cell_rgb": unmatched_colors(corr.pairs, target.n_faces, 1)},
                unmatched_line(partial_map_report(source, target, corr), unmatched_weight))
    if mode == "heatmap":
        if distances is None:
            return plain, plain, "measuring the fit for the heatmap..."
        bar = heat_bar(distances.diagonal)
        left = {"mode": "heatmap", "point_rgb": heat_colors(distances.source_distance, bar.vmax), "colorbar": bar}
        right = {"mode": "heatmap", "point_rgb": heat_colors(distances.target_distance, bar.vmax), "colorbar": bar}
        d = distances.source_distance_pct
        return (left, right, f"fit distance: mean {d.mean():.3f} %, largest {d.max():.3f} % of the target's "
                             "diagonal (left: the fitted source to the target; right: the target to it)")
    return plain, plain, ""
