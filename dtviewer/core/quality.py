"""Judging a correspondence: the fit per vertex and triangle, the worst regions, a verdict in words.

:func:`fit_details` measures, for a correspondence's deformed source (the source fitted onto the
target, in the target's frame):

- ``source_distance (n_s,)``: each deformed source vertex's distance to the target surface;
- ``target_distance (n_t,)``: each target vertex's distance to the deformed source surface (so the
  heatmap colours both meshes, in the target's units);
- ``flipped (m_s,)``: deformed source triangles whose normal points away (more than 90 degrees) from
  the target surface's normal at the point closest to their centroid -- the quality report's
  ``flipped`` count, per triangle;
- ``regions``: the worst regions, edge-connected sets of source triangles that are flipped or lie
  farther than :data:`FAR_PCT` % of the target's diagonal from it, largest first, named after the
  markers nearest to them when those are named (``"near left ear, forelock"``), else by their place
  in the source's bounding box.

:func:`verdict` turns the quality report (and the regions) into a level (``good``, ``check``,
``poor``) and one sentence, e.g. ``"good: 100 % covered, fit within 0.1 % of the size"`` or
``"check: 12 % of the triangles are flipped -- add markers near the regions listed"``.  The
thresholds are :data:`LIMITS`; a partial map (a face mask onto a head) is said, not failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .closest import SurfaceQuery
from .errors import DtviewerWarning
from .gradients import degenerate_faces, face_normals
from .meshio import bbox_diagonal, surface_points
from .progress import Progress
from .regions import regions as connected_regions

#: a deformed source vertex farther than this (% of the target's diagonal) from the target is "far"
FAR_PCT = 1.0
#: the regions listed (the largest)
MAX_REGIONS = 6
#: (good up to, check up to) per figure; beyond the second it is "poor"
#: (calibrated on the paper's horse -> camel: 2.7 % flipped with its 107 markers, 4.9 % and 9 % of
#: the camel unreached with 5 of them; the creature demo: 1.7 % flipped)
LIMITS = {
    "flipped_share": (0.03, 0.10),        # share of the source's triangles
    "p95_distance_pct": (0.5, 2.0),       # 95th percentile distance, % of the target's diagonal
    "source_uncovered": (0.02, 0.10),     # share of the source's triangles no pair names
    "target_uncovered": (0.02, 0.10),     # share of the target's triangles, judged when both are closed
}
#: regions smaller than this (triangles) are not listed
MIN_REGION = 3


@dataclass
class FitDetails:
    """Per-vertex and per-triangle fit of a correspondence (see the module docstring)."""

    source_distance: np.ndarray
    target_distance: np.ndarray
    flipped: np.ndarray
    diagonal: float
    regions: list = field(default_factory=list)

    @property
    def source_distance_pct(self) -> np.ndarray:
        return self.source_distance / (self.diagonal or 1.0) * 100.0

    @property
    def target_distance_pct(self) -> np.ndarray:
        return self.target_distance / (self.diagonal or 1.0) * 100.0


def fit_details_iter(source, target, deformed: np.ndarray, pairs: np.ndarray, markers=None):
    """Generator yielding :class:`~dtviewer.core.progress.Progress` and returning the
    :class:`FitDetails` of the correspondence (``deformed (n_s, 3)`` in the target's frame,
    ``pairs (k, 2)``; ``markers``: a :class:`~dtviewer.core.markers.Markers`, to name the regions)."""
    X = np.asarray(deformed, np.float64)
    diag = bbox_diagonal(surface_points(target)) or 1.0
    yield Progress("fit", 0, 3, "measuring how far the fitted source lies from the target")
    on_target = SurfaceQuery(target.vertices, target.faces)
    src_d = np.asarray(on_target.query(X, k=16, max_candidates=64).distances, np.float64)
    good = ~degenerate_faces(X, source.faces)
    flipped = np.zeros(len(source.faces), bool)
    if good.any():
        centroids = X[source.faces[good]].mean(axis=1)
        hit = on_target.query(centroids, k=8, max_candidates=8)
        dots = np.einsum("ij,ij->i", face_normals(X, source.faces)[good], on_target.normals[hit.faces])
        flipped[np.flatnonzero(good)] = dots < 0
    yield Progress("fit", 1, 3, "measuring how far the target lies from the fitted source")
    tgt_d = np.asarray(SurfaceQuery(X, source.faces[good] if good.any() else source.faces)
                       .query(target.vertices, k=16, max_candidates=64).distances, np.float64)
    yield Progress("fit", 2, 3, "finding the regions that fit worst")
    details = FitDetails(src_d, tgt_d, flipped, float(diag))
    details.regions = problem_regions(source, target, X, pairs, details, markers)
    yield Progress("fit", 3, 3, f"{len(details.regions)} region(s) to look at")
    return details


def fit_details(source, target, deformed, pairs, markers=None) -> FitDetails:
    """:func:`fit_details_iter` run to its end."""
    gen = fit_details_iter(source, target, deformed, pairs, markers)
    while True:
        try:
            next(gen)
        except StopIteration as stop:
            return stop.value


def _nearest_marker_names(point: np.ndarray, markers, source_vertices: np.ndarray, reach: float,
                          count: int = 2) -> list[str]:
    if markers is None or not len(markers):
        return []
    # a marker without a name is called by its number (its row, 0-based, as a .cons file lists
    # them and the viewer numbers them): a region is near "marker 12" rather than only "+y +z #2"
    names = [n if n and str(n).strip() else f"marker {i}" for i, n in enumerate(markers.names)]
    P = source_vertices[np.asarray(markers.pairs)[:, 0]]
    d = np.linalg.norm(P - point, axis=1)
    out = []
    for i in np.argsort(d):
        if d[i] > reach or len(out) == count:
            break
        if names[i] and names[i] not in out:
            out.append(names[i])
    return out


def _near_name(near: list[str]) -> str:
    """``"near left hoof, left knee"``; markers called by number: ``"near markers 99, 80"``."""
    numbers = [n[len("marker "):] for n in near if n.startswith("marker ") and n[len("marker "):].isdigit()]
    if len(numbers) == len(near) > 1:
        return "near markers " + ", ".join(numbers)
    return "near " + ", ".join(near)


def named_regions(regions: list[dict], markers, source) -> list[dict]:
    """``regions`` (:func:`problem_regions`) named after ``markers`` as they are now (a marker
    renamed since the fit was measured): the same list when no name changes, else copies with the
    new ``name``.  The places and the nearest markers are the fit's; only the names are read again."""
    if not regions:
        return regions
    reach = 0.15 * (bbox_diagonal(surface_points(source)) or 1.0)
    out = []
    for r in regions:
        near = _nearest_marker_names(np.asarray(r["source_center"], float), markers, source.vertices, reach)
        name = _near_name(near) if near else r["place"]
        out.append(r if name == r["name"] else {**r, "name": name})
    return regions if all(a is b for a, b in zip(out, regions)) else out


def problem_regions(source, target, deformed: np.ndarray, pairs: np.ndarray, details: FitDetails,
                    markers=None, limit: int = MAX_REGIONS) -> list[dict]:
    """The worst regions of the fit, largest first (see the module docstring). Each a dict:
    ``name``, ``triangles`` (count), ``flipped`` (count), ``far`` (count), ``worst_pct`` (largest
    distance, % of the target's diagonal), ``share`` (of the source's triangles),
    ``source_center``, ``target_center`` ((3,) each: in the source, and on the target where the
    region was fitted), ``source_vertices`` and ``target_vertices`` (the region's vertices, and the
    target vertices of the triangles paired with it)."""
    F = np.asarray(source.faces, np.int64)
    far_v = details.source_distance_pct > FAR_PCT
    far_f = far_v[F].any(axis=1)
    bad = np.flatnonzero(details.flipped | far_f)
    if not bad.size:
        return []
    found = connected_regions(source.vertices, F, bad)
    P = np.asarray(pairs, np.int64).reshape(-1, 2)
    order = np.argsort(P[:, 0], kind="stable")
    Ps = P[order]
    reach = 0.15 * (bbox_diagonal(surface_points(source)) or 1.0)
    out = []
    for reg in [r for r in found if len(r.faces) >= MIN_REGION][:limit]:
        faces = reg.faces
        verts = np.unique(F[faces])
        lo, hi = np.searchsorted(Ps[:, 0], faces), np.searchsorted(Ps[:, 0], faces, side="right")
        tgt_faces = np.unique(np.concatenate([Ps[a:b, 1] for a, b in zip(lo, hi)] or [np.zeros(0, np.int64)]))
        tgt_verts = np.unique(np.asarray(target.faces, np.int64)[tgt_faces]) if tgt_faces.size else np.zeros(0, np.int64)
        near = _nearest_marker_names(reg.center, markers, source.vertices, reach)
        out.append({
            "name": _near_name(near) if near else reg.name,
            "place": reg.name,
            "triangles": int(len(faces)),
            "flipped": int(details.flipped[faces].sum()),
            "far": int(far_f[faces].sum()),
            "worst_pct": float(details.source_distance_pct[verts].max()),
            "share": float(reg.share),
            "source_center": [float(c) for c in reg.center],
            "target_center": [float(c) for c in np.asarray(deformed)[verts].mean(axis=0)],
            "source_vertices": verts.tolist(),
            "target_vertices": tgt_verts.tolist(),
        })
    return out


def _level(value: float, key: str) -> int:
    good, check = LIMITS[key]
    return 0 if value <= good else 1 if value <= check else 2


def _pct(x: float) -> str:
    """A share in words: ``"12 %"``, ``"0.4 %"``, ``"100 %"`` (never "100 %" for less than all)."""
    v = 100.0 * x
    if 99.5 <= v < 100.0:
        return f"{v:.1f} %"
    return f"{v:.0f} %" if v >= 10 or v == 0 else f"{v:.1f} %" if v >= 0.1 else f"{v:.2f} %"


def _size(pct: float) -> str:
    return f"{pct:.2g} %"


class FitWarning(DtviewerWarning):
    """A correspondence whose fit :func:`verdict` judges ``check`` or ``poor``."""


def report_verdict(report: dict, source, target, regions: list | None = None, listed: bool = True
                   ) -> tuple[str, str]:
    """:func:`verdict` of a correspondence's ``report`` for meshes ``source`` and ``target``
    (:class:`~dtviewer.core.meshio.Mesh`) as the viewer's panel judges it: the whole target when
    both are closed, outward-facing surfaces; ``regions``: the fit's worst regions
    (:func:`problem_regions`), which the advice names (``listed`` False: no list of them is shown
    where the verdict is said)."""
    from .meshio import is_closed_outward

    whole = bool(is_closed_outward(source.vertices, source.faces)) and bool(
        is_closed_outward(target.vertices, target.faces))
    return verdict(report, source.n_faces, regions, whole_target=whole, listed=listed)


def fit_verdict(report: dict, source, target, correspondence=None, markers=None) -> tuple[str, str]:
    """:func:`report_verdict` as the command line says it, where no list of regions is shown: when
    it is not ``good`` and the ``correspondence`` (its ``deformed`` source and ``pairs``) is given,
    the advice names the regions :func:`fit_details` finds (after the nearest ``markers``), as the
    viewer's panel names them; without one, it says where they are named.  Before, a folded map
    was told to "add markers near the regions listed", and none of those regions was listed."""
    level, text = report_verdict(report, source, target, listed=False)
    deformed = getattr(correspondence, "deformed", None)
    pairs = getattr(correspondence, "pairs", None)
    if level == "good" or deformed is None or pairs is None or report.get("markers_one_based") \
            or report.get("markers_unrelated"):       # (then the advice is to fix the marker file)
        return level, text
    regions = fit_details(source, target, deformed, pairs, markers).regions
    return report_verdict(report, source, target, regions, listed=False)


#: the report's figures :func:`verdict` judges (a correspondence file's report holds them all)
JUDGED = ("flipped", "p95_distance_pct", "source_coverage", "target_coverage")


def judgeable(report) -> bool:
    """Whether a correspondence ``report`` (a file's, perhaps hand-edited or damaged) holds the
    figures :func:`verdict` judges, each a finite number (a bool is no figure)."""
    if not isinstance(report, dict):
        return False
    for key in JUDGED:
        value = report.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            return False
    return True


def fit_warning_text(level: str, text: str, where) -> str | None:
    """The one warning line for a fit :func:`verdict` judged ``level`` (``check`` or ``poor``;
    None for ``good``), ``text`` its sentence, ``where`` the correspondence file it is about."""
    if level == "good":
        return None
    what = "poor" if level == "poor" else "to be checked"
    return f"{where}: the correspondence's fit is {what}: {text.removeprefix(level + ': ')}"


def warn_fit(report: dict, source, target, where, correspondence=None, markers=None
             ) -> tuple[str, str] | None:
    """:func:`fit_verdict` of ``report``, warned of (:class:`FitWarning`, one line naming
    ``where``) when it is ``check`` or ``poor``: ``(level, sentence)``, or None (nothing judged)
    for a report without its figures (:func:`judgeable`).  ``correspondence``: the map just
    computed, whose worst regions the advice names (finding them costs about a quality report: a
    map read from a file, already judged when it was made, is judged from its report alone)."""
    import warnings

    if not judgeable(report):
        return None
    level, text = fit_verdict(report, source, target, correspondence, markers)
    line = fit_warning_text(level, text, where)
    if line is not None:
        warnings.warn(line, FitWarning, stacklevel=2)
    return level, text


def verdict(report: dict, n_source_faces: int, regions: list | None = None,
            whole_target: bool = False, listed: bool = True) -> tuple[str, str]:
    """``(level, sentence)`` for a correspondence's quality ``report``: level ``good``, ``check`` or
    ``poor`` (see :data:`LIMITS`), the sentence saying what to do. ``whole_target``: the source
    and the target are both closed surfaces, so the source should reach all of the target (a face
    mask onto a head does not, by design: then the unreached part is said, not judged)."""
    flipped = float(report.get("flipped", 0)) / max(int(n_source_faces), 1)
    p95 = float(report.get("p95_distance_pct", 0.0))
    src_cov = float(report.get("source_coverage", 1.0))
    tgt_cov = float(report.get("target_coverage", 1.0))
    levels = {"flipped_share": _level(flipped, "flipped_share"),
              "p95_distance_pct": _level(p95, "p95_distance_pct"),
              "source_uncovered": _level(1.0 - src_cov, "source_uncovered"),
              "target_uncovered": _level(1.0 - tgt_cov, "target_uncovered") if whole_target else 0}
    worst = max(levels.values())
    note = ""
    if not whole_target and tgt_cov < 0.98:
        note = (f"; {_pct(1.0 - tgt_cov)} of the target is not reached by the source (right for a face mask "
                "onto a head: those parts keep their shape)")
    if worst == 0:
        return "good", (f"good: {_pct(min(src_cov, tgt_cov) if whole_target else src_cov)} covered, fit "
                        f"within {_size(p95)} of the size" + note)
    level = "check" if worst == 1 else "poor"
    problems = []
    if levels["flipped_share"]:
        problems.append(f"{_pct(flipped)} of the triangles are flipped")
    if levels["p95_distance_pct"]:
        problems.append(f"the fit is off by up to {_size(p95)} of the size (95th percentile)")
    if levels["source_uncovered"]:
        problems.append(f"{_pct(1.0 - src_cov)} of the source is not matched")
    if levels["target_uncovered"]:
        problems.append(f"{_pct(1.0 - tgt_cov)} of the target is not reached")
    where = ""
    if regions:
        names = list(dict.fromkeys(r["name"].removeprefix("near ") for r in regions[:2]))
        where = " near " + ", ".join(names)
    advice = f"add markers{where or ' near the regions listed'}, then solve again"
    if not where and not listed:     # said where no list of the regions is shown
        advice = ("add markers where the fit is worst (`dtviewer correspond` names those regions, the viewer's "
                  "correspondence panel shows them), then solve again")
    # markers a file holds wrong as a whole (1-based, or for other meshes): more markers cannot help
    if report.get("markers_one_based"):
        advice = "the markers look 1-based: subtract 1 from every index in the marker file first, then solve again"
    elif report.get("markers_unrelated"):
        advice = ("the markers fit no rotation and scale between the meshes: check that they are for these meshes "
                  "first, then solve again")
    return level, f"{level}: " + "; ".join(problems) + f" -- {advice}" + note
