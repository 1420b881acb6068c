"""Neutral-pose comparability check: are two reference meshes in a comparable pose?

Deformation transfer copies the change *source reference -> source pose* onto
the target.  If the two references are not in a comparable pose (one mouth
open and the other closed, one leg bent), that difference is baked into every
transferred pose.  :func:`check_neutral` answers the question before a
transfer, for the user's own meshes.

Method (see the README section "dtviewer check")
------------------------------------------------
1. **Control points.**  The marker pairs, plus, when a correspondence is
   given, a farthest-point sample of ``dense_points`` of its corresponded
   triangles (centroid to centroid).  Neighbourhood sizes then grow with the
   density, so the analysis keeps the scale set by the markers and the dense
   points add support (and coverage of the regions), not finer resolution.
2. **Neighbourhoods on the surface.**  The geodesic (edge-graph) distances
   between control points are computed on both meshes; the neighbours of a
   point are its ``neighbours`` nearest other points under
   ``max(scale * d_source, d_target)`` -- so a neighbourhood never jumps
   between two legs, or across a mouth, on either mesh.
3. **Global similarity alignment** (Umeyama) of the source control points
   onto the target's: this removes translation, rotation and uniform scale.
4. **Local deformation.**  For each control point, the aligned source
   neighbourhood is mapped onto the target's (Gaussian weights with sigma =
   the distance to the ``sigma``-th nearest marker):

   - its *rotation* is the Kabsch fit of the centred offsets (scale and
     proportion changes do not produce a rotation, which is what makes a
     horse and a camel comparable): a bent limb, an open jaw, a turned head
     show up as a cluster of large angles;
   - its *stretch* comes from the full local affine fit in the
     neighbourhood's tangent plane, ``M = U S V^T`` (ridge-regularized
     towards the local similarity, so directions the neighbourhood does not
     span, such as across a limb sampled along one line, report no stretch):
     the largest principal log-stretch ``max |log s_i|``, reported in per
     cent (``100 (e^x - 1)``).  An open mouth or raised brows stretch the
     skin more than they turn it.
5. **Robust re-alignment, without thresholds.**  The rotations are measured
   against the rotation most of the body shares (:func:`consensus_rotation`,
   the mode of the points' own local rotations), the scale fitted on the
   points of that mode that stretch least (:data:`SCALE_QUANTILE`): a
   moved part neither drags the alignment of the rest nor shares its angle
   with it (a tube bent at its middle reads the bend, not half of it on each
   half), and the measurement is the same for every threshold (they only
   judge it).
6. **Score.**  Each measure is smoothed by the median over the point and its
   ``smooth`` nearest neighbours (one stray marker cannot fail the check; a
   moved part, covered by several points, does).  The scores are the largest
   smoothed values; a point's *severity* is the larger of its two values
   over their thresholds, and the references are comparable when no
   severity exceeds 1 -- and, with source poses, when no pose matches the
   target clearly better than the reference (step 8).
7. **Regions.**  Points with severity above 1 are grouped into geodesically
   connected clusters.  Each region lists its markers, its vertices on each
   mesh (the geodesic Voronoi cells of its points), its largest angle and
   stretch, and a name: the names of its markers when they are named ("left
   front hoof, left knee"), else its position in the source's bounding box
   (e.g. "+z -y": the +z end, low y; always in ``place``).
8. **Poses.**  Each source pose is scored like the reference.  A pose
   *matches clearly better* when, on the reference's worst points (severity
   at least :data:`WORST_FRACTION` of its largest, and on average at least
   :data:`POSE_MIN_SEVERITY`), its mean severity is at most the reference's
   divided by ``better_ratio`` and lower by at least ``better_margin``, and
   its largest severity is not above the reference's; the verdict is then
   "not comparable" and names that pose (of several, their medoid:
   :meth:`NeutralCheck._best_pose`).  Without such a pose, the pose with the
   lowest severity is reported.

Presets
-------
Thresholds and neighbourhood sizes come from a *preset* (:data:`PRESETS`,
calibrated by ``benchmarks/calibrate_check.py``, see the README): ``body``
judges the rotation only (different characters' proportions stretch every
neighbourhood, by up to 2.7 times from the paper's horse to its camel),
``face`` judges rotation and stretch with smaller neighbourhoods.
``preset="auto"`` (the default) chooses from the data: with source poses that
move, from how they move against their own reference (:func:`pose_spread`: an
expression sequence stretches the surface more than it turns it, a body
sequence bends limbs); without poses, an open surface (a face mask,
:func:`is_open_surface`) means ``face``, closed surfaces ``body``.  Any
explicit parameter overrides the preset's value.

Everything is invariant to translation, rotation and uniform scale of either
mesh (the geodesics scale with the mesh, the local fits are rotation
invariant).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .align import Similarity, fit_similarity, orientation_of
from .progress import Progress, Work
from .regions import box_name, named_after_markers
from .errors import DtviewerError
from .markers import Markers
from .meshio import Mesh, PoseSequence, bbox_diagonal, surface_points

#: rotation threshold of the body preset (degrees), see the README
DEFAULT_THRESHOLD_DEG = 35.0
#: the rest-pose test of the face preset (:class:`RestPose`): the source reference against the
#: rest state of its own poses, largest smoothed local rotation (degrees) and stretch (per cent)
#: still at rest (calibrated by benchmarks/calibrate_check.py --section rest, see the README: ten
#: identities' neutral faces against their animation reach severity 0.47, their smiles, raised
#: brows and frowns at half weight 1.5 and more)
REST_THRESHOLD_DEG = 5.0
REST_STRETCH_THRESHOLD_PCT = 5.0
#: sample points, neighbours and smoothing of the rest-pose test (on the source alone)
REST_POINTS = 400
REST_NEIGHBOURS = 16
REST_SMOOTH = 2
#: refinements of the rest state: the median over the frames at rest (:meth:`RestPose.rest_shape`)
REST_ITERATIONS = 2
#: a place is judged only where its rest state is seen: at least this fraction of the frames (and
#: at least 3) at rest there; elsewhere the sequence shows no rest state and the test cannot tell
#: (README: with the face demo's animation, a smile, a frown or raised brows had 9 of 32 frames
#: or more at rest where flagged; without its neutral frames, neutral references were flagged for
#: 70 % of ten identities without this rule and 50 % with it)
REST_SUPPORT = 0.15
#: cap on the neighbourhood size with dense control points
MAX_NEIGHBOURS = 80


@dataclass(frozen=True)
class Preset:
    """Thresholds and neighbourhood sizes for one kind of data.

    threshold_deg : largest smoothed local rotation still comparable (degrees)
    stretch_threshold_pct : largest smoothed local stretch still comparable (per cent);
        None: the stretch is reported but not judged
    neighbours : control points in each local neighbourhood (besides the point itself)
    smooth : neighbours whose values are median-smoothed with the point's own
    """

    name: str
    threshold_deg: float
    stretch_threshold_pct: float | None
    neighbours: int
    smooth: int
    description: str = ""
    rest_threshold_deg: float | None = None
    rest_stretch_threshold_pct: float | None = None


#: the calibrated presets (calibration: benchmarks/calibrate_check.py; figures in the README)
PRESETS: dict[str, Preset] = {
    "body": Preset("body", DEFAULT_THRESHOLD_DEG, None, 14, 3,
                   "bodies: local rotations (bent limbs, turned heads) above 35 degrees"),
    "face": Preset("face", 12.0, 40.0, 8, 2,
                   "faces: local rotations above 12 degrees or stretch above 40 %",
                   REST_THRESHOLD_DEG, REST_STRETCH_THRESHOLD_PCT),
}
PRESET_NAMES = ("auto", *PRESETS)
#: auto: source poses whose 90th-percentile stretch (per cent) against their own reference is at
#: least this many times their 90th-percentile rotation (degrees) form an expression sequence
#: (:func:`pose_spread`; calibrated in the README: the face demo's animation 2.4, the creature's walk
#: 0.6, the horse poses 0.8)
EXPRESSION_RATIO = 1.4
#: the pose verdict compares a pose with the reference on the reference's worst points: those
#: with a severity of at least this fraction of its largest
WORST_FRACTION = 0.75
#: a pose can match clearly better only when the reference's worst points have at least this mean
#: severity (the neutral pairs of the calibration reach 0.66, the intended detections start at 0.76)
POSE_MIN_SEVERITY = 0.6
#: of the poses that match clearly better, those improving the reference's worst points by at
#: least this fraction of the largest improvement are as good; their medoid is offered
NEAR_BEST = 0.8
#: auto without poses: a mesh whose boundary is at least this long (in bounding-box diagonals)
#: is an open surface such as a face mask
MASK_BOUNDARY = 1.0


class CheckError(DtviewerError):
    """Bad input for the neutral-pose check; the message says how to fix it."""


@dataclass
class CheckParams:
    """Parameters of the check (all have documented defaults).

    preset : "auto" (chosen from the data, see the module docstring), "face" or "body"
    threshold_deg : comparable when the smoothed local rotation is at most this (degrees);
        None: the preset's
    stretch_threshold_pct : comparable when the smoothed local stretch is at most this (per
        cent); None: the preset's; ``math.inf``: not judged
    neighbours : control points in each local neighbourhood (besides the point itself); None: the preset's
    smooth : neighbours whose values are median-smoothed with the point's own; None: the preset's
    iterations : robust re-alignment rounds (the scale's refits; the consensus rotation takes
        up to ``iterations * CONSENSUS_ROUNDS`` mean-shift steps)
    dense_points : control points sampled from a correspondence (0 = markers only)
    region_neighbours : neighbours that link two offending points into one region
    sigma : the Gaussian weights' sigma is the distance to the sigma-th nearest marker (0: uniform)
    inlier_fraction : not used any more (the alignment no longer depends on the thresholds:
        :func:`consensus_rotation`); kept so that existing calls still work
    better_ratio, better_margin : a source pose matches the target clearly better than the
        reference when, on the reference's worst points (:func:`improvement`), its mean severity
        is at most the reference's / better_ratio and lower by at least better_margin (severity:
        the larger of rotation / threshold and stretch / threshold), and its largest severity is
        not above the reference's
    ridge : regularization of the local affine fit towards the local similarity (fraction of the
        neighbourhood's mean squared extent)
    rest_threshold_deg, rest_stretch_threshold_pct : with source poses, the source reference is
        the rest pose of its poses when its smoothed local rotation (degrees) and stretch (per
        cent) against their median shape are at most these (:class:`RestPose`); None: the
        preset's (the body preset does not judge it); ``math.inf``: not judged
    """

    preset: str = "auto"
    threshold_deg: float | None = None
    stretch_threshold_pct: float | None = None
    neighbours: int | None = None
    smooth: int | None = None
    iterations: int = 3
    dense_points: int = 300
    region_neighbours: int = 4
    sigma: int = 5
    inlier_fraction: float = 0.5
    better_ratio: float = 1.6
    better_margin: float = 0.25
    ridge: float = 0.1
    rest_threshold_deg: float | None = None
    rest_stretch_threshold_pct: float | None = None

    @classmethod
    def from_kwargs(cls, **params) -> "CheckParams":
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(params) - known)
        if unknown:
            raise TypeError(f"unknown check parameter(s) {unknown}; known: {sorted(known)}")
        out = cls(**params)
        if out.preset not in PRESET_NAMES:
            raise CheckError(f"preset {out.preset!r}: choose one of {', '.join(PRESET_NAMES)}.")
        if out.threshold_deg is not None and not (0 < out.threshold_deg < 180):
            raise CheckError(f"threshold {out.threshold_deg} degrees: choose a value in (0, 180).")
        if out.stretch_threshold_pct is not None and not out.stretch_threshold_pct > 0:
            raise CheckError(f"stretch threshold {out.stretch_threshold_pct} %: choose a positive value "
                             "(inf: do not judge the stretch).")
        if out.neighbours is not None and out.neighbours < 3:
            raise CheckError(f"neighbours={out.neighbours}: a local fit needs at least 3.")
        if out.smooth is not None and out.smooth < 0:
            raise CheckError(f"smooth={out.smooth}: choose 0 (no smoothing) or more.")
        for name in ("rest_threshold_deg", "rest_stretch_threshold_pct"):
            v = getattr(out, name)
            if v is not None and not v > 0:
                raise CheckError(f"{name}={v}: choose a positive value (inf: do not judge the rest pose).")
        if not out.better_ratio >= 1.0 or not out.better_margin >= 0.0:
            raise CheckError(f"better_ratio={out.better_ratio}, better_margin={out.better_margin}: the ratio "
                             "must be at least 1 and the margin at least 0.")
        return out

    def resolve(self, preset: str, reason: str = "") -> "Settings":
        """The concrete settings for ``preset`` ("face" or "body"), explicit parameters first."""
        p = PRESETS[preset]
        stretch = p.stretch_threshold_pct if self.stretch_threshold_pct is None else self.stretch_threshold_pct
        if stretch is not None and math.isinf(stretch):
            stretch = None

        def rest(mine, preset_value):
            v = preset_value if mine is None else mine
            return None if v is None or math.isinf(v) else float(v)

        rest_deg = rest(self.rest_threshold_deg, p.rest_threshold_deg)
        rest_pct = rest(self.rest_stretch_threshold_pct, p.rest_stretch_threshold_pct)
        return Settings(
            preset=preset, reason=reason,
            threshold_deg=float(p.threshold_deg if self.threshold_deg is None else self.threshold_deg),
            stretch_threshold_pct=None if stretch is None else float(stretch),
            neighbours=int(p.neighbours if self.neighbours is None else self.neighbours),
            smooth=int(p.smooth if self.smooth is None else self.smooth),
            iterations=self.iterations, region_neighbours=self.region_neighbours,
            inlier_fraction=self.inlier_fraction, better_ratio=self.better_ratio,
            better_margin=self.better_margin, ridge=self.ridge,
            rest_threshold_deg=rest_deg, rest_stretch_threshold_pct=rest_pct)


@dataclass(frozen=True)
class Settings:
    """The settings one analysis runs with: a preset resolved against the explicit parameters."""

    preset: str
    reason: str
    threshold_deg: float
    stretch_threshold_pct: float | None
    neighbours: int
    smooth: int
    iterations: int
    region_neighbours: int
    inlier_fraction: float
    better_ratio: float
    better_margin: float
    ridge: float
    rest_threshold_deg: float | None = None
    rest_stretch_threshold_pct: float | None = None

    @property
    def stretch_threshold_log(self) -> float | None:
        s = self.stretch_threshold_pct
        return None if s is None else math.log1p(s / 100.0)

    @property
    def judges_rest(self) -> bool:
        """Whether the rest-pose test runs (with source poses)."""
        return self.rest_threshold_deg is not None or self.rest_stretch_threshold_pct is not None


@dataclass
class CheckResult:
    """Verdict of :func:`check_neutral`.

    comparable : no point above a threshold, and no source pose matching the target clearly
        better than the reference
    reasons : why not comparable (empty when comparable): "rotation" and/or "stretch" (the
        reference against the target), "pose" (a source pose matches the target clearly better),
        "rest" (the reference is not the rest pose of its own poses, and the target does not share
        the difference)
    score : largest smoothed local rotation angle (degrees; 0 for identical poses)
    threshold : the rotation threshold used (degrees)
    stretch_score : largest smoothed local stretch (per cent; 0 for identical poses)
    stretch_threshold : the stretch threshold used (per cent), None when the stretch is not judged
    severity : the largest point severity (max of rotation / threshold and stretch / threshold;
        comparable up to 1)
    preset, preset_reason : the preset used and why it was chosen
    regions : offending regions, worst first; each a dict with ``name``,
        ``markers`` (marker row ids), ``source_vertices``, ``target_vertices``,
        ``angle_deg`` (the region's largest smoothed angle), ``stretch_pct``,
        ``severity`` and ``center`` (centroid in the target's frame)
    best_source_pose : with poses, ``{"index", "name", "score", "stretch_pct", "severity",
        "comparable", "clearly_better"}`` of the source pose closest to the target's pose; else None
    marker_angles, marker_stretch : (k,) smoothed rotation (degrees) and stretch (per cent) per marker row
    pose_scores, pose_stretch, pose_severity : with poses, each pose's scores
    details : alignment, sizes, the source poses' own spread (JSON-able)
    orientation : how the target's axes sit relative to the source's, fitted to the control points
        (:meth:`dtviewer.core.align.Orientation.to_dict`): turned by an axis rotation (Z-up vs Y-up:
        comparable, the transfer carries the deformation turned so), by no axis rotation (the pose
        is judged as before, the report warns: the transfer would carry the deformation in the
        source's axes) or mirrored (not comparable, reason "mirrored")
    rest_pose : with poses and a preset that judges it (face), whether the source reference is
        the rest pose of its own poses (:meth:`NeutralCheck.rest_pose`): ``{"at_rest",
        "severity", "score", "stretch_pct", "threshold_deg", "stretch_threshold_pct", "regions"
        (as above, ``severity`` against the rest thresholds), "closest_pose"
        {"index", "name", "severity", "at_rest"}, ...}``; else None
    """

    comparable: bool
    score: float
    threshold: float
    regions: list[dict]
    best_source_pose: dict | None = None
    marker_angles: list[float] = field(default_factory=list)
    pose_scores: list[float] | None = None
    details: dict[str, Any] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)
    stretch_score: float = 0.0
    stretch_threshold: float | None = None
    severity: float = 0.0
    preset: str = "body"
    preset_reason: str = ""
    marker_stretch: list[float] = field(default_factory=list)
    pose_stretch: list[float] | None = None
    pose_severity: list[float] | None = None
    rest_pose: dict | None = None
    orientation: dict | None = None

    def to_dict(self) -> dict:
        """A JSON-able dict (lists and plain numbers only)."""
        return _plain(asdict(self))

    def summary(self) -> str:
        """One sentence: the verdict and its reason."""
        return verdict_text(self)


def verdict_text(r: CheckResult) -> str:
    """One sentence saying whether ``r``'s references are comparable, and why not."""
    if r.comparable:
        return "comparable reference poses"
    if r.reasons and r.reasons[0] == "mirrored":
        return "not comparable: " + r.orientation["message"]
    if r.reasons == ["pose"]:
        b = r.best_source_pose
        return (f"not comparable: source pose #{b['index']} {b['name']} matches the target clearly better "
                f"than the source reference (severity {b['severity']:.2f} against {r.severity:.2f})")
    parts = []
    if "rotation" in r.reasons:
        parts.append(f"local rotation {r.score:.1f} deg > {r.threshold:g} deg")
    if "stretch" in r.reasons:
        parts.append(f"local stretch {r.stretch_score:.0f} % > {r.stretch_threshold:g} %")
    if "pose" in r.reasons:
        b = r.best_source_pose
        parts.append(f"source pose #{b['index']} {b['name']} matches the target clearly better")
    if "rest" in r.reasons:
        parts.append(rest_text(r.rest_pose))
    return "not comparable: " + ", ".join(parts)


def rest_text(rest: dict) -> str:
    """What the rest-pose test found: where the reference is not at rest, and the pose closest to rest."""
    where = rest["regions"][0]["name"] if rest["regions"] else "somewhere"
    more = len(rest["regions"]) - 1
    c = rest["closest_pose"]
    out = (f"the source reference is not the rest pose of its poses at {where}"
           + (f" (and {more} more region{'s' if more > 1 else ''})" if more > 0 else "")
           + f" (rest severity {rest['severity']:.2f})")
    if c["at_rest"]:
        out += f"; source pose #{c['index']} {c['name']} is at rest"
    else:
        out += f"; no source pose is at rest (closest: #{c['index']} {c['name']}, {c['severity']:.2f})"
    return out


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


# ---------------------------------------------------------------------------
# geometry helpers


def _unique_ints(a: np.ndarray) -> np.ndarray:
    """``np.unique`` of a 1-d integer array, by sorting: numpy 2.4's default (hashing) takes 4 s
    for the 2 M edge keys of a 700 k triangle mesh, a sort 0.06 s; the result is the same."""
    s = np.sort(a)
    return s[np.r_[True, s[1:] != s[:-1]]] if len(s) else s


def edge_graph(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric sparse ``(n, n)`` matrix of edge lengths of the mesh ``(V, F)``."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = E[E[:, 0] != E[:, 1]]
    E = np.sort(E, axis=1)
    n = len(V)
    key = _unique_ints(E[:, 0] * n + E[:, 1])
    E = np.stack([key // n, key % n], axis=1)
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    w = np.maximum(w, 1e-300)  # zero-length edges still connect
    G = sp.coo_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n))
    return G.tocsr()


def geodesic_matrix(graph: sp.csr_matrix, points: np.ndarray, limit: float = np.inf) -> np.ndarray:
    """Edge-graph geodesic distances ``(k, k)`` between the vertices ``points (k,)``.

    Pairs farther than ``limit`` or unreachable (separate components) are ``inf``.
    """
    return dijkstra_rows(graph, points, points, limit)


#: sources per dijkstra call: scipy holds the GIL for a whole call, so long runs are split to let a
#: GUI thread run between them (and to keep the (sources, n) intermediate small)
DIJKSTRA_CHUNK = 16


def dijkstra_rows(graph: sp.csr_matrix, sources: np.ndarray, columns: np.ndarray,
                  limit: float = np.inf) -> np.ndarray:
    """Geodesic distances ``(len(sources), len(columns))`` on the edge graph, in chunks of sources."""
    sources = np.asarray(sources, np.int64)
    columns = np.asarray(columns, np.int64)
    out = np.empty((len(sources), len(columns)))
    for i in range(0, len(sources), DIJKSTRA_CHUNK):
        rows = dijkstra(graph, directed=True, indices=sources[i:i + DIJKSTRA_CHUNK], limit=limit)
        out[i:i + DIJKSTRA_CHUNK] = rows[:, columns]
    return out


def geodesic_voronoi(graph: sp.csr_matrix, points: np.ndarray) -> np.ndarray:
    """For every vertex, the row in ``points (k,)`` of its geodesically nearest point (``(n,)``; -1 when unreachable)."""
    return nearest_points(graph, points)[1]


def nearest_points(graph: sp.csr_matrix, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One multi-source Dijkstra from ``points (k,)``: for every vertex its geodesic distance to
    the nearest point and that point's row in ``points`` (``(n,)`` each; inf and -1 when unreachable)."""
    points = np.asarray(points, np.int64)
    dist, _, sources = dijkstra(graph, directed=True, indices=points, min_only=True,
                                return_predecessors=True)
    row = np.full(graph.shape[0], -1, np.int64)
    ok = sources >= 0
    if points.size and ok.any():
        order = np.argsort(points, kind="stable")
        # the last row of a repeated point, as a dict from vertex to row would give
        at = np.searchsorted(points[order], sources[ok], side="right") - 1
        row[ok] = order[at]
    return dist, row


def cell_bounds(graph: sp.csr_matrix, dist: np.ndarray, row: np.ndarray, k: int) -> np.ndarray:
    """Upper bounds ``(k, k)`` on the edge-graph geodesic distances between ``k`` points, from
    their geodesic Voronoi cells (:func:`nearest_points`: ``dist (n,)``, ``row (n,)``).

    Two cells that share an edge ``(u, v)`` are joined by the walk point -> u -> v -> point, of
    length ``dist[u] + |uv| + dist[v]``; the shortest chains of such walks (a Dijkstra on the
    ``k`` cells) are walks on the mesh, so no shorter than the geodesics.  inf between
    components."""
    g = graph.tocoo()
    a, b = row[g.row], row[g.col]
    ok = (a >= 0) & (b >= 0) & (a != b)
    if not ok.any():
        out = np.full((k, k), np.inf)
        np.fill_diagonal(out, 0.0)
        return out
    walk = dist[g.row[ok]] + g.data[ok] + dist[g.col[ok]]
    key = a[ok] * k + b[ok]
    order = np.argsort(key, kind="stable")
    key, walk = key[order], walk[order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    shortest = np.maximum(np.minimum.reduceat(walk, start), 1e-300)
    key = key[start]
    C = sp.csr_matrix((shortest, (key // k, key % k)), shape=(k, k))
    return dijkstra(C, directed=True)


def bounded_rows(graph: sp.csr_matrix, sources: np.ndarray, columns: np.ndarray,
                 limits: np.ndarray) -> np.ndarray:
    """:func:`dijkstra_rows` with a limit per source (``limits (len(sources),)``): exact up to
    each source's limit, inf beyond it."""
    sources = np.asarray(sources, np.int64)
    columns = np.asarray(columns, np.int64)
    out = np.empty((len(sources), len(columns)))
    for i, (s, lim) in enumerate(zip(sources, limits)):
        out[i] = dijkstra(graph, directed=True, indices=s, limit=float(lim))[columns]
    return out


def kabsch_batch(A: np.ndarray, B: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Best rotations ``(k, 3, 3)`` mapping point sets ``A (k, p, 3)`` onto ``B (k, p, 3)``.

    ``w (k, p)`` are optional point weights.  Each set is centred first (on
    its weighted mean), so only the orientation of the offsets counts (not
    translation, and not a uniform scale).
    """
    if w is None:
        w = np.ones(A.shape[:2])
    w = w / w.sum(axis=1, keepdims=True)
    A = A - np.einsum("kp,kpi->ki", w, A)[:, None]
    B = B - np.einsum("kp,kpi->ki", w, B)[:, None]
    H = np.einsum("kp,kpi,kpj->kij", w, B, A)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    d[d == 0] = 1.0
    U[:, :, 2] *= d[:, None]
    return U @ Vt


#: bandwidth (degrees) of the consensus rotation (:func:`consensus_rotation`): local rotations this
#: far from it weigh exp(-1) in it; a part turned by twice this, exp(-4) (README "check")
CONSENSUS_BANDWIDTH_DEG = 15.0
#: mean-shift steps of the consensus rotation per robust round (``CheckParams.iterations``)
CONSENSUS_ROUNDS = 10
#: the alignment's scale is fitted on the points whose stretch is at most this weighted quantile
SCALE_QUANTILE = 0.7


def pairwise_angles_deg(R: np.ndarray) -> np.ndarray:
    """Angles (degrees) ``(k, k)`` between the rotations ``R (k, 3, 3)``: of ``R_i R_j^T``."""
    flat = np.asarray(R, np.float64).reshape(len(R), 9)
    return np.degrees(np.arccos(np.clip((flat @ flat.T - 1.0) / 2.0, -1.0, 1.0)))


def project_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation nearest to ``M (3, 3)`` (Frobenius norm)."""
    U, _, Vt = np.linalg.svd(M)
    S = np.eye(3)
    if np.linalg.det(U @ Vt) < 0:
        S[2, 2] = -1.0
    return U @ S @ Vt


def consensus_rotation(R: np.ndarray, bandwidth_deg: float = CONSENSUS_BANDWIDTH_DEG,
                       iterations: int = 3 * CONSENSUS_ROUNDS) -> tuple[np.ndarray, np.ndarray]:
    """The rotation most of the local rotations ``R (k, 3, 3)`` share, and their weights ``(k,)``.

    A mode, not a mean: it starts at the local rotation with the most others near it (the sum of
    ``exp(-(angle / bandwidth)^2)`` over the others; ties go to the lowest index) and moves by
    mean shift (the nearest rotation to the weighted sum of the rotations, weights
    ``exp(-(angle / bandwidth)^2)``) to the mode of that cluster.  A part turned against the rest
    by several bandwidths gets no weight, so it does not pull the consensus towards itself: a
    tube bent by 60 degrees at its middle has the consensus on one half (the other half then reads
    60 degrees), where a least-squares fit lands halfway (both halves at 30).  No threshold takes
    part: the check's thresholds judge the angles against this rotation, they do not choose it.
    """
    R = np.asarray(R, np.float64)
    A = pairwise_angles_deg(R)
    density = np.exp(-(A / bandwidth_deg) ** 2).sum(axis=1)
    # rounding-level differences do not choose the start (rotated copies of the meshes agree)
    start = int(np.flatnonzero(density >= density.max() * (1.0 - 1e-9))[0])
    ref = R[start]
    weights = np.exp(-(A[start] / bandwidth_deg) ** 2)
    for _ in range(max(1, int(iterations))):
        new = project_rotation(np.einsum("k,kij->ij", weights, R))
        step = float(np.abs(new - ref).max())
        ref = new
        weights = np.exp(-(rotation_angle_deg(np.einsum("kij,lj->kil", R, ref)) / bandwidth_deg) ** 2)
        if step < 1e-13:
            break
    return ref, weights


def local_scales(A: np.ndarray, B: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Size ratios ``(k,)`` of the neighbourhoods ``B (k, p, 3)`` to ``A (k, p, 3)`` (root mean
    square extents about their ``w (k, p)``-weighted means)."""
    w = w / w.sum(axis=1, keepdims=True)
    X = A - np.einsum("kp,kpi->ki", w, A)[:, None]
    Y = B - np.einsum("kp,kpi->ki", w, B)[:, None]
    ex = np.einsum("kp,kpi,kpi->k", w, X, X)
    ey = np.einsum("kp,kpi,kpi->k", w, Y, Y)
    return np.sqrt(ey / np.maximum(ex, 1e-300))


def weighted_quantile(x: np.ndarray, w: np.ndarray, q: float = 0.5) -> float:
    """The ``w``-weighted ``q``-quantile of ``x`` (the lower value on a tie; ``q=0.5``: the median)."""
    o = np.argsort(x, kind="stable")
    c = np.cumsum(w[o])
    return float(x[o][min(int(np.searchsorted(c, q * c[-1])), len(x) - 1)])


def fit_similarity_rotation(P: np.ndarray, Q: np.ndarray, rotation: np.ndarray, weights: np.ndarray,
                            scales: np.ndarray) -> Similarity:
    """The similarity with the given ``rotation (3, 3)`` taking ``P (k, 3)`` to ``Q (k, 3)``: its
    scale the ``weights (k,)``-weighted median of the neighbourhoods' size ratios ``scales (k,)``
    (an opened jaw, larger on the target, does not enlarge the rest), its translation the one
    matching the weighted means."""
    w = np.asarray(weights, np.float64)
    w = w / w.sum()
    mp, mq = w @ P, w @ Q
    R = np.asarray(rotation, np.float64)
    if scales is None:
        RP = (P - mp) @ R.T
        scale = float((w * ((Q - mq) * RP).sum(axis=1)).sum() / max((w * (RP * RP).sum(axis=1)).sum(), 1e-300))
    else:
        scale = float(np.exp(weighted_quantile(np.log(np.maximum(scales, 1e-300)), w)))
    return Similarity(scale, R, mq - scale * R @ mp)


def rotation_angle_deg(R: np.ndarray) -> np.ndarray:
    """Rotation angle (degrees) of each matrix in ``R (..., 3, 3)``."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def farthest_point_sample(points: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """Indices ``(min(k, len(points)),)`` of a farthest-point sample of ``points (n, 3)`` (each step
    the first point at the largest distance)."""
    return farthest_point_sample_stable(points, k, start, tol=0.0)


def farthest_point_sample_stable(points: np.ndarray, k: int, start: int = 0, tol: float = 1e-9) -> np.ndarray:
    """:func:`farthest_point_sample` with ties broken by the lowest index: each step takes the
    first point within ``tol`` (relative) of the largest distance, so a moved, turned or scaled
    copy of a regular grid (whose distances tie exactly, up to rounding) gives the same sample."""
    P = np.asarray(points, np.float64)
    k = min(int(k), len(P))
    if k <= 0:
        return np.zeros(0, np.int64)
    idx = np.empty(k, np.int64)
    idx[0] = start
    d = np.linalg.norm(P - P[start], axis=1)
    for i in range(1, k):
        if tol:
            idx[i] = int(np.flatnonzero(d >= d.max() * (1.0 - tol))[0])
        else:
            idx[i] = int(np.argmax(d))                 # the first at the largest distance
        d = np.minimum(d, np.linalg.norm(P - P[idx[i]], axis=1))
    return idx


def singular_values_3x2(M: np.ndarray) -> np.ndarray:
    """Singular values ``(..., 2)`` (descending) of ``M (..., 3, 2)``, in closed form (the
    eigenvalues of the 2x2 ``M^T M``; batched SVD is much slower)."""
    c0, c1 = M[..., 0], M[..., 1]
    a, b, d = (c0 * c0).sum(-1), (c0 * c1).sum(-1), (c1 * c1).sum(-1)
    m = 0.5 * (a + d)
    r = np.sqrt(0.25 * (a - d) ** 2 + b * b)
    return np.sqrt(np.maximum(np.stack([m + r, m - r], axis=-1), 0.0))


def polar_rotation_3x2(M: np.ndarray) -> np.ndarray:
    """The orthonormal factor ``R (..., 3, 2)`` of the polar decomposition ``M = R S`` of
    ``M (..., 3, 2)`` (rank 2), in closed form: ``R = M (M^T M)^(-1/2)``."""
    c0, c1 = M[..., 0], M[..., 1]
    s00, s01, s11 = (c0 * c0).sum(-1), (c0 * c1).sum(-1), (c1 * c1).sum(-1)
    sq = np.sqrt(np.maximum(s00 * s11 - s01 * s01, 1e-300))
    t = np.sqrt(np.maximum(s00 + s11 + 2.0 * sq, 1e-300))
    a, b, d = (s00 + sq) / t, s01 / t, (s11 + sq) / t                       # sqrt(M^T M)
    rdet = np.maximum(a * d - b * b, 1e-300)
    # M @ inverse of [[a, b], [b, d]]
    r0 = (c0 * d[..., None] - c1 * b[..., None]) / rdet[..., None]
    r1 = (c1 * a[..., None] - c0 * b[..., None]) / rdet[..., None]
    return np.stack([r0, r1], axis=-1)


def local_stretch(A: np.ndarray, B: np.ndarray, w: np.ndarray, R: np.ndarray, ridge: float = 0.1) -> np.ndarray:
    """Largest principal log-stretch ``(k,)`` of the local affine maps of ``A (k, p, 3)`` onto ``B (k, p, 3)``.

    For each neighbourhood, the offsets from the weighted means are fitted by a
    linear map ``M (3, 2)`` from ``A``'s tangent plane (its two principal
    directions) to 3-D, by weighted least squares regularized towards the local
    similarity ``s R`` (``R (k, 3, 3)`` the neighbourhood's rotation, ``s`` the
    ratio of the neighbourhoods' extents) with the weight ``ridge`` times the
    neighbourhood's mean squared extent: a direction the neighbourhood does
    not span (points along a line) falls back to the similarity instead of an
    undefined stretch.  The result is ``max_i |log s_i|`` over the singular
    values ``s_i`` of ``M``: 0 for a similarity, ``log 1.5`` for a neighbourhood
    stretched by half in some direction (or shrunk to 2/3).  ``w (k, p)`` are
    the point weights.
    """
    w = w / w.sum(axis=1, keepdims=True)
    X = A - np.einsum("kp,kpi->ki", w, A)[:, None]
    Y = B - np.einsum("kp,kpi->ki", w, B)[:, None]
    C = np.einsum("kp,kpi,kpj->kij", w, X, X)
    _, vec = np.linalg.eigh(C)                         # ascending: the last two span the tangent plane
    T = vec[:, :, [2, 1]]                              # (k, 3, 2)
    x = np.einsum("kpi,kij->kpj", X, T)                # (k, p, 2)
    Sxx = np.einsum("kp,kpi,kpj->kij", w, x, x)
    Syx = np.einsum("kp,kpi,kpj->kij", w, Y, x)
    ex = np.einsum("kp,kpi,kpi->k", w, X, X)
    ey = np.einsum("kp,kpi,kpi->k", w, Y, Y)
    s = np.sqrt(ey / np.maximum(ex, 1e-300))
    lam = ridge * np.maximum(ex, 1e-300) / 2.0
    M0 = s[:, None, None] * (R @ T)                    # the similarity, in the same coordinates
    M = (Syx + lam[:, None, None] * M0) @ np.linalg.inv(Sxx + lam[:, None, None] * np.eye(2))
    sv = singular_values_3x2(M)
    return np.abs(np.log(np.maximum(sv, 1e-12))).max(axis=1)


def stretch_pct(log_stretch):
    """Per cent stretch ``100 (e^x - 1)`` of a log-stretch ``x``."""
    return 100.0 * np.expm1(log_stretch)


def boundary_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total length of the boundary edges (edges of exactly one triangle) of the mesh ``(V, F)``."""
    F = np.asarray(faces, np.int64)
    if not len(F):
        return 0.0
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    n = np.int64(max(len(vertices), 1))
    key, counts = np.unique(E[:, 0] * n + E[:, 1], return_counts=True)
    edge = key[counts == 1]
    V = np.asarray(vertices, np.float64)
    return float(np.linalg.norm(V[edge // n] - V[edge % n], axis=1).sum())


def is_open_surface(mesh: Mesh) -> bool:
    """True for a surface with a long open boundary, such as a face mask (not a closed body, and
    not a head that is only open at the neck or at the mouth): boundary length at least
    :data:`MASK_BOUNDARY` bounding-box diagonals."""
    diag = bbox_diagonal(surface_points(mesh))
    return diag > 0 and boundary_length(mesh.vertices, mesh.faces) >= MASK_BOUNDARY * diag


#: a pose's vertex farther from the pose's median point than this many times the reference's
#: farthest vertex (from its own median point, scaled by the pose's median size) is thrown out of
#: the surface (a stray vertex at 1e6): it is left out of the similarity that aligns the pose
POSE_OUTLIER = 4.0


def plausible_points(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``(k,)``: which pose points ``P (k, 3)`` lie where the pose's surface can be, given their
    reference points ``Q (k, 3)``: within :data:`POSE_OUTLIER` times the reference's extent from
    the pose's median point, the extent scaled by the ratio of the median distances (translation,
    rotation and scale of the pose drop out; the medians do not move for a few vertices)."""
    P = np.asarray(P, np.float64)
    Q = np.asarray(Q, np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        dP = np.linalg.norm(P - np.median(P, axis=0), axis=1)
    dQ = np.linalg.norm(Q - np.median(Q, axis=0), axis=1)
    mq = float(np.median(dQ)) if len(dQ) else 0.0
    if not len(P) or not mq > 0 or not np.isfinite(mq):
        return np.ones(len(P), bool)
    scale = float(np.median(dP)) / mq
    return dP <= POSE_OUTLIER * scale * float(dQ.max())


def fit_pose(P: np.ndarray, Q: np.ndarray) -> Similarity:
    """The similarity aligning pose points ``P (k, 3)`` onto reference points ``Q (k, 3)``, fitted on
    the :func:`plausible_points` (all of them in a pose without stray vertices: the plain fit). One
    vertex of a pose at 1e6 ruined the plain fit of every other vertex: the check's statistics of
    that pose (the 90th-percentile stretch 298245261 %), or, at 1e20, a fit undefined "because the
    markers are collinear"."""
    return _fit_kept(P, Q, plausible_points(P, Q))


def _fit_kept(P: np.ndarray, Q: np.ndarray, keep: np.ndarray) -> Similarity:
    if keep.all():
        return fit_similarity(P, Q)
    return fit_similarity(np.asarray(P, np.float64)[keep], np.asarray(Q, np.float64)[keep])


class TriangleDeformation:
    """Per-triangle rotation and stretch of poses of ``reference`` (same topology: exact).

    Each pose is aligned onto the reference by a similarity (translation, rotation and scale
    drop out); each triangle's deformation gradient is split into its rotation (degrees) and
    its stretch in the triangle's plane (``max |log s_i|`` of the two tangential singular
    values).  At most ``max_triangles`` triangles (a fixed random subset, with their areas as
    weights) are used, so big meshes stay fast.
    """

    def __init__(self, reference: Mesh, max_triangles: int = 10000) -> None:
        from .gradients import frames, inverse_frames

        self._frames = frames
        V0 = np.asarray(reference.vertices, np.float64)
        F = reference.faces
        e1 = V0[F[:, 1]] - V0[F[:, 0]]
        e2 = V0[F[:, 2]] - V0[F[:, 0]]
        n = np.cross(e1, e2)
        area = 0.5 * np.linalg.norm(n, axis=1)
        keep = np.flatnonzero(area > 1e-12 * max(float(area.max(initial=0.0)), 1e-300))
        if len(keep) > max_triangles:
            keep = np.sort(np.random.default_rng(0).choice(keep, max_triangles, replace=False))
        self.faces, e1, n, self.area = F[keep], e1[keep], n[keep], area[keep]
        self.u1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
        self.normal = n / np.linalg.norm(n, axis=1, keepdims=True)
        self.u2 = np.cross(self.normal, self.u1)
        tangent = np.stack([self.u1, self.u2], axis=2)                        # (m, 3, 2)
        self.to_plane = inverse_frames(frames(V0, self.faces)) @ tangent    # frame -> in-plane map
        self.used = np.unique(self.faces)
        self.reference = V0

    def __call__(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (degrees) and log-stretch ``(m,)`` of each kept triangle in ``pose (n, 3)``; NaN
        for a triangle with a vertex the pose throws out of the surface (:func:`plausible_points`)."""
        P = np.asarray(pose, np.float64)
        if not len(self.faces):
            return np.zeros(0), np.zeros(0)
        keep = plausible_points(P[self.used], self.reference[self.used])
        sim = _fit_kept(P[self.used], self.reference[self.used], keep)
        J = self._frames(sim.apply(P), self.faces) @ self.to_plane       # in-plane map (m, 3, 2)
        R = polar_rotation_3x2(J)
        r3 = np.cross(R[:, :, 0], R[:, :, 1])
        # rotation taking (u1, u2, normal) to (R u1, R u2, r3): cos = (trace - 1) / 2
        trace = (np.einsum("mi,mi->m", R[:, :, 0], self.u1) + np.einsum("mi,mi->m", R[:, :, 1], self.u2)
                 + np.einsum("mi,mi->m", r3, self.normal))
        rot = np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))
        stretch = np.abs(np.log(np.maximum(singular_values_3x2(J), 1e-12))).max(axis=1)
        if not keep.all():
            thrown = np.zeros(len(P), bool)
            thrown[self.used[~keep]] = True
            out = thrown[self.faces].any(axis=1)
            rot[out] = stretch[out] = np.nan
        return rot, stretch


def pose_spread(reference: Mesh, poses: np.ndarray, max_triangles: int = 10000, max_frames: int = 48
                ) -> tuple[float, float]:
    """How far poses ``(frames, n, 3)`` of ``reference`` move from it, per triangle
    (:class:`TriangleDeformation`): the area-weighted 90th percentiles over all triangles and
    poses, ``(rotation_deg, stretch_pct)``.  At most ``max_frames`` poses (evenly spaced) are used.
    """
    if not len(poses):
        return 0.0, 0.0
    tri = TriangleDeformation(reference, max_triangles)
    if not len(tri.faces):
        return 0.0, 0.0
    pick = np.unique(np.linspace(0, len(poses) - 1, min(len(poses), max_frames)).round().astype(int))
    rot, stretch = zip(*(tri(P) for P in np.asarray(poses, np.float64)[pick]))
    w = np.tile(tri.area, len(pick))

    def p90(x):
        x = np.concatenate(x)
        ok = np.isfinite(x)           # (a triangle a pose throws out of the surface: not measured)
        x, ww = (x, w) if ok.all() else (x[ok], w[ok])
        if not len(x):
            return 0.0
        o = np.argsort(x, kind="stable")
        c = np.cumsum(ww[o])
        return float(x[o][min(np.searchsorted(c, 0.9 * c[-1]), len(x) - 1)])

    return p90(rot), float(stretch_pct(p90(stretch)))


class RestPose:
    """Is a mesh the rest pose of its own poses?  (Same topology: no target involved.)

    An expression sequence is a rest state plus changes, each moving a few regions of the
    face; so, region by region, most frames are at rest, and the *median shape* of the poses
    (each aligned onto the mesh by a similarity, then the per-vertex median over the frames) is
    the rest state wherever a region moves in fewer than half of the frames, or moves in
    different directions.  A reference that smiles differs from that median at the mouth
    corners: every frame that does not smile has its mouth corners back, in the same direction.

    The comparison uses the check's own local measures (the rotation of the Kabsch fit and the
    stretch of the regularized affine fit, median-smoothed), on a farthest-point sample of
    ``points`` vertices, each with its ``neighbours`` geodesically nearest sample points
    (Gaussian weights, sigma the distance to the fifth), sampled and measured on the median
    shape of ``poses`` when given (else on the mesh): the scale follows the surface, not the
    markers, since no other character is compared.

    Everything is invariant to translation, rotation and uniform scale of the mesh and of each
    pose.
    """

    def __init__(self, mesh: Mesh, poses: np.ndarray | None = None, points: int = REST_POINTS,
                 neighbours: int = REST_NEIGHBOURS, smooth: int = REST_SMOOTH, ridge: float = 0.1,
                 max_align: int = 5000) -> None:
        V0 = np.asarray(mesh.vertices, np.float64)
        n = len(V0)
        # the mesh in its own principal axes: the per-coordinate median is taken there, so that it
        # does not depend on how the mesh lies in space (it is not rotation invariant; it is
        # invariant to flipping or swapping axes, so the axes' signs do not matter)
        c = V0.mean(axis=0)
        _, E = np.linalg.eigh((V0 - c).T @ (V0 - c))
        if np.linalg.det(E) < 0:                             # a rotation, not a reflection
            E[:, 2] = -E[:, 2]
        self.reference = (V0 - c) @ E
        self.align_idx = np.unique(np.linspace(0, n - 1, min(n, max_align)).round().astype(np.int64))
        # the sample and its neighbourhoods live on the poses' median shape when there are poses:
        # the same for every reference of those poses (an open jaw's stretched chin would
        # otherwise hold more sample points than the closed one's)
        V = self.reference if poses is None or not len(poses) else self.median_shape(poses)
        self.geometry = V
        pool = np.arange(n)
        if n > 20 * points:                  # sample from a fixed random subset: fast on big meshes
            pool = np.sort(np.random.default_rng(0).choice(n, 20 * points, replace=False))
        self.idx = pool[farthest_point_sample_stable(V[pool], points)]
        m = len(self.idx)
        K = max(1, min(neighbours, m - 1))
        graph = edge_graph(V, mesh.faces)
        area = 0.5 * np.linalg.norm(np.cross(V[mesh.faces[:, 1]] - V[mesh.faces[:, 0]],
                                             V[mesh.faces[:, 2]] - V[mesh.faces[:, 0]]), axis=1).sum()
        limit = 4.0 * np.sqrt((K + 1) * area / (np.pi * max(m, 1)))
        #: the distances' unit for ties: the whole computation's radius (scales with the mesh)
        self.unit = unit = float(limit) if limit > 0 and np.isfinite(limit) else 1.0
        # one multi-source Dijkstra: every vertex's nearest sample point (the cells) and its distance
        # (bounds on the geodesics between sample points)
        near = nearest_points(graph, self.idx)
        D = self._sample_distances(graph, K, limit, near)
        if not np.isfinite(D).all():         # separate components rank last, by straight distance
            Eu = np.linalg.norm(V[self.idx][:, None] - V[self.idx][None], axis=2)
            big = np.nanmax(np.where(np.isfinite(D), D, np.nan)) + 1.0
            D = np.where(np.isfinite(D), D, big + Eu)
        # ties (a regular grid has many) go to the lower index whatever the rounding: moved,
        # turned or scaled copies get the same neighbourhoods
        order = np.argsort(np.round(D / unit, 9), axis=1, kind="stable")
        order = np.concatenate([np.arange(m)[:, None], np.array([r[r != i][:K] for i, r in enumerate(order)])],
                               axis=1)
        self.neighbourhoods = order
        dn = D[np.arange(m)[:, None], order]
        sigma = np.maximum(dn[:, min(5, K)], 1e-300)[:, None]
        self.weights = np.exp(-(dn / sigma) ** 2)
        self.smooth = min(int(smooth) + 1, K + 1)
        self.ridge = ridge
        self.cell = near[1]                 # vertex -> sample point row (-1: unreachable)

    def _sample_distances(self, graph: sp.csr_matrix, K: int, limit: float, near) -> np.ndarray:
        """Geodesics ``(m, m)`` between the sample points: the entries the neighbourhoods read (each
        row's ``K`` nearest others, and every entry that ties with the farthest of them at the
        rounding of ties) are those of :meth:`_all_sample_distances`; others may be inf.

        Each point's Dijkstra run stops at a radius that holds its ``K`` nearest, bounded from the
        points' geodesic Voronoi cells (:func:`cell_bounds`, from the multi-source run ``near`` of
        :func:`nearest_points`), not at the one radius of the whole computation, which holds about
        two thirds of the surface with 400 points and 16 neighbours.  Rows the radius holds too
        few of are done as there; when what is read depends on the farthest entries (a separate
        part with fewer than ``K + 1`` points), the whole computation runs."""
        m = len(self.idx)
        bound = cell_bounds(graph, *near, m)
        bound[np.arange(m), np.arange(m)] = np.inf
        need = np.partition(bound, K - 1, axis=1)[:, K - 1] if m > 1 else np.zeros(m)
        # the bounds are sums of floats too; entries within 1e-9 units of the K-th tie with it
        reach = need * (1.0 + 1e-6) + 1e-6 * self.unit
        D = bounded_rows(graph, self.idx, self.idx, np.minimum(reach, limit))
        short = np.flatnonzero(np.isfinite(D).sum(axis=1) < K + 1)
        if short.size:
            D[short] = dijkstra_rows(graph, self.idx[short], self.idx)
        if (np.isfinite(D).sum(axis=1) < K + 1).any():
            return self._all_sample_distances(graph, K, limit)
        return D

    def _all_sample_distances(self, graph: sp.csr_matrix, K: int, limit: float) -> np.ndarray:
        """Geodesics ``(m, m)`` between the sample points up to the whole computation's radius
        ``limit``, rows that hold fewer than ``K + 1`` points there without a limit."""
        D = geodesic_matrix(graph, self.idx, limit)
        short = np.flatnonzero(np.isfinite(D).sum(axis=1) < K + 1)
        if short.size:
            D[short] = dijkstra_rows(graph, self.idx[short], self.idx)
        return D

    def median_shape(self, poses: np.ndarray, budget: int = 1 << 24) -> np.ndarray:
        """The per-vertex median ``(n, 3)`` of ``poses (frames, n, 3)``, each aligned onto
        :attr:`reference` by a similarity (in blocks of vertices of at most ``budget`` numbers)."""
        P = np.asarray(poses, np.float64)
        a = self.align_idx
        sims = [fit_pose(p[a], self.reference[a]) for p in P]
        n = P.shape[1]
        out = np.empty((n, 3))
        step = max(1, budget // (3 * len(P)))
        for lo in range(0, n, step):
            out[lo:lo + step] = np.median(np.stack([s.apply(p[lo:lo + step]) for s, p in zip(sims, P)]), axis=0)
        return out

    def aligned(self, poses: np.ndarray) -> np.ndarray:
        """The sample points ``(frames, points, 3)`` of ``poses (frames, n, 3)``, each pose aligned
        onto the mesh (in its principal axes, :attr:`reference`) by a similarity (fitted on up to
        ``max_align`` evenly spread vertices)."""
        a = self.align_idx
        return np.stack([fit_pose(P[a], self.reference[a]).apply(P[self.idx])
                         for P in np.asarray(poses, np.float64)])

    def rest_shape(self, X: np.ndarray, threshold_deg: float | None, stretch_threshold_pct: float | None,
                   iterations: int = REST_ITERATIONS) -> np.ndarray:
        """The rest state ``(points, 3)`` of the aligned sample points ``X (frames, points, 3)``.

        First the median over the frames; then, ``iterations`` times, each point's median over
        only the frames at rest there against the current estimate (severity at most 1 under the
        thresholds; at least three frames, else the point keeps its estimate).  The plain median
        leans towards what moves a region in many frames (the demo's jaw opens in 44 % of its
        frames, so the median mouth is slightly open); the frames at rest do not.
        """
        M = np.median(X, axis=0)
        for _ in range(iterations):
            calm = np.stack([self.severity(*self.measure(x, M), threshold_deg, stretch_threshold_pct) <= 1.0
                             for x in X])
            enough = calm.sum(axis=0) >= 3
            if not enough.any():
                break
            Y = np.where(calm[:, enough, None], X[:, enough], np.nan)   # every column has frames
            M = M.copy()
            M[enough] = np.nanmedian(Y, axis=0)
        return M

    def measure(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smoothed local rotation (degrees) and log-stretch ``(points,)`` of the sample points
        ``A (points, 3)`` mapped onto ``B (points, 3)``."""
        nb, w = self.neighbourhoods, self.weights
        R = kabsch_batch(A[nb], B[nb], w)
        angles = rotation_angle_deg(R)
        stretch = local_stretch(A[nb], B[nb], w, R, self.ridge)
        s = self.smooth
        if s > 1:
            angles = np.median(angles[nb[:, :s]], axis=1)
            stretch = np.median(stretch[nb[:, :s]], axis=1)
        return angles, stretch

    def severity(self, angles: np.ndarray, stretch: np.ndarray, threshold_deg: float | None,
                 stretch_threshold_pct: float | None) -> np.ndarray:
        """Per point, the larger of rotation / threshold and stretch / threshold (0 where not judged)."""
        sev = np.zeros(len(angles))
        if threshold_deg is not None:
            sev = np.maximum(sev, angles / threshold_deg)
        if stretch_threshold_pct is not None:
            sev = np.maximum(sev, stretch / math.log1p(stretch_threshold_pct / 100.0))
        return sev

    def judge(self, poses: np.ndarray, threshold_deg: float | None, stretch_threshold_pct: float | None,
              iterations: int = REST_ITERATIONS) -> dict:
        """The mesh against the rest state of ``poses (frames, n, 3)``: per sample point
        ``angles`` (degrees), ``stretch`` (log) and ``severity``, ``support`` (the frames at rest
        there) and ``supported`` (at least :data:`REST_SUPPORT` of the frames, and 3: the rest
        state is seen there); ``pose_severity`` (each pose's largest severity against the rest
        state) and ``closest``, the pose to offer: of the poses at rest (largest severity at most
        1) their :func:`medoid` (the poses at rest are the rest state plus small changes, so it
        sits among them); with fewer than three, the pose with the lowest severity."""
        thr = (threshold_deg, stretch_threshold_pct)
        V = np.asarray(poses, np.float64)
        X = self.aligned(V)
        M = self.rest_shape(X, *thr, iterations=iterations)
        ang, stretch = self.measure(self.reference[self.idx], M)
        per_pose = np.stack([self.severity(*self.measure(x, M), *thr) for x in X])     # (frames, points)
        pose_sev = [float(v) for v in per_pose.max(axis=1)]
        calm = [j for j, v in enumerate(pose_sev) if v <= 1.0]
        i = calm[medoid(V[calm], self.reference)] if len(calm) >= 3 else int(np.argmin(pose_sev))
        support = (per_pose <= 1.0).sum(axis=0)
        return {"angles": ang, "stretch": stretch, "severity": self.severity(ang, stretch, *thr),
                "pose_severity": pose_sev, "closest": i, "support": support,
                "supported": support >= max(3, math.ceil(REST_SUPPORT * len(X)))}

    def regions(self, offending: np.ndarray, links: int = 4) -> list[np.ndarray]:
        """Geodesically connected groups ``[(r,) sample point rows]`` of the ``offending (points,)
        bool`` points (linked through their ``links`` nearest neighbours), largest first."""
        from scipy.sparse.csgraph import connected_components

        bad = np.flatnonzero(offending)
        if not bad.size:
            return []
        m = len(self.idx)
        nb = self.neighbourhoods[bad, 1:links + 1]
        keep = offending[nb]
        rows = np.repeat(bad, nb.shape[1])[keep.ravel()]
        A = sp.coo_matrix((np.ones(len(rows)), (rows, nb.ravel()[keep.ravel()])), shape=(m, m))
        _, label = connected_components(A, directed=False)
        groups = [bad[label[bad] == lab] for lab in np.unique(label[bad])]
        groups.sort(key=lambda g: (-len(g), int(g[0])))
        return groups


# ---------------------------------------------------------------------------
# the check


def _pairs_of(correspondence) -> np.ndarray | None:
    if correspondence is None:
        return None
    pairs = getattr(correspondence, "pairs", correspondence)
    pairs = np.asarray(pairs)
    if pairs.ndim != 2 or pairs.shape[1] != 2 or not np.issubdtype(pairs.dtype, np.integer):
        raise CheckError(f"the correspondence must be a (k, 2) integer triangle map, got an array of "
                         f"shape {pairs.shape} and type {pairs.dtype}; make one with `dtviewer correspond`.")
    return pairs.astype(np.int64)


def _pose_array(poses, n_vertices: int) -> np.ndarray:
    V = poses.vertices if isinstance(poses, PoseSequence) else np.asarray(poses, np.float64)
    if V.ndim != 3 or V.shape[1:] != (n_vertices, 3):
        raise CheckError(f"source poses have shape {V.shape}; expected (frames, {n_vertices}, 3), "
                         "poses of the source reference.")
    return V


class NeutralCheck:
    """Precomputed comparability analysis of ``source`` against ``target``.

    Build once (geodesics, neighbourhoods, Voronoi cells), then
    :meth:`score` any pose of the source against the target cheaply, and
    :meth:`result` for the full verdict.

    Parameters
    ----------
    source, target : Mesh (the two reference meshes)
    markers : Markers, (k, 2) source/target vertex pairs (k >= 4, not collinear)
    correspondence : optional Correspondence (or (m, 2) triangle map) for a denser analysis
    **params : see :class:`CheckParams`
    """

    def __init__(self, source: Mesh, target: Mesh, markers: Markers, correspondence=None, **params) -> None:
        self.params = CheckParams.from_kwargs(**params)
        self.source = source
        self.target = target
        if not isinstance(markers, Markers):
            markers = Markers(np.asarray(markers))
        markers.validate(source, target)
        if len(markers) < 4:
            raise CheckError(f"the check needs at least 4 marker pairs spread over the body, got "
                             f"{len(markers)}; add markers (feet, head, tail, jaw...).")
        self.markers = markers
        self.n_markers = len(markers)
        # control points: markers (corners repeated), then sampled corresponded triangles
        src_corners = [np.repeat(markers.source[:, None], 3, axis=1)]
        tgt_corners = [np.repeat(markers.target[:, None], 3, axis=1)]
        pairs = _pairs_of(correspondence)
        if pairs is not None and len(pairs) and self.params.dense_points > 0:
            if pairs.min() < 0 or pairs[:, 0].max() >= source.n_faces or pairs[:, 1].max() >= target.n_faces:
                raise CheckError("the correspondence uses triangle ids outside the meshes "
                                 f"(source has {source.n_faces}, target {target.n_faces} triangles); "
                                 "it was made for other meshes: run `dtviewer correspond` again.")
            pool = np.arange(len(pairs))
            if len(pool) > 20 * self.params.dense_points:  # sample from a fixed random subset: fast
                pool = np.sort(np.random.default_rng(0).choice(pool, 20 * self.params.dense_points,
                                                               replace=False))
            cent = source.vertices[source.faces[pairs[pool, 0]]].mean(axis=1)
            pick = pool[farthest_point_sample(cent, self.params.dense_points)]
            src_corners.append(source.faces[pairs[pick, 0]])
            tgt_corners.append(target.faces[pairs[pick, 1]])
        self.src_corners = np.concatenate(src_corners)
        self.tgt_corners = np.concatenate(tgt_corners)
        self.src_vertex = self.src_corners[:, 0].copy()
        self.tgt_vertex = self.tgt_corners[:, 0].copy()
        # drop duplicated control vertices (a marker on a sampled triangle corner)
        key = self.src_vertex * (target.n_vertices + 1) + self.tgt_vertex
        _, first = np.unique(key, return_index=True)
        keep = np.sort(first)
        keep = keep[(keep < self.n_markers) | ~np.isin(self.src_vertex[keep], markers.source)]
        for name in ("src_corners", "tgt_corners", "src_vertex", "tgt_vertex"):
            setattr(self, name, getattr(self, name)[keep])
        self.k = len(self.src_vertex)
        self.target_points = target.vertices[self.tgt_corners].mean(axis=1)
        self.reference_points = self.source_points(source.vertices)
        # geodesics on both meshes
        gs = edge_graph(source.vertices, source.faces)
        gt = edge_graph(target.vertices, target.faces)
        us, inv_s = np.unique(self.src_vertex, return_inverse=True)
        ut, inv_t = np.unique(self.tgt_vertex, return_inverse=True)
        sim = fit_similarity(self.reference_points, self.target_points)
        #: the target's axes relative to the source's (turned, mirrored), from the same points
        self.orientation = orientation_of(self.reference_points, self.target_points,
                                          what="markers" if self.k == self.n_markers else "markers and map")
        # with dense points, neighbourhoods hold proportionally more points, so that they
        # cover the same surface as with the markers alone (the analysis scale is set by
        # the markers; dense points add support, not resolution).  They are built for the
        # largest size a preset may ask for; smaller ones use their first columns.
        self.density = self.k / self.n_markers
        K = self._columns(max(self._candidate_neighbours()))
        # one multi-source Dijkstra per mesh: every vertex's nearest point (the regions' cells)
        # and its distance (bounds on the geodesics between points)
        near_s = nearest_points(gs, us)
        near_t = nearest_points(gt, ut)
        D = self._neighbour_distances(gs, us, inv_s, gt, ut, inv_t, sim.scale, K, near_s, near_t)
        # unreachable pairs (separate components) rank after all reachable ones, by straight distance
        if not np.isfinite(D).all():
            P = self.target_points
            E = np.linalg.norm(P[:, None] - P[None], axis=2)
            big = np.nanmax(np.where(np.isfinite(D), D, np.nan)) + 1.0
            D = np.where(np.isfinite(D), D, big + E)
        self.distances = D
        order = np.argsort(D, axis=1, kind="stable")
        # the point itself first, whatever ties
        order = np.concatenate([np.arange(self.k)[:, None],
                                np.array([r[r != i][:K] for i, r in enumerate(order)])], axis=1)
        self.neighbourhoods = order  # (k, K+1)
        dn = D[np.arange(self.k)[:, None], order]
        if self.params.sigma > 0:
            # Gaussian weights; sigma = distance to the sigma-th nearest other marker
            Dm = D[:, : self.n_markers].copy()
            Dm[np.arange(self.n_markers), np.arange(self.n_markers)] = np.inf
            j = min(self.params.sigma, self.n_markers - 1) - 1
            sigma = np.partition(Dm, j, axis=1)[:, j][:, None]
            self.weights = np.exp(-(dn / np.maximum(sigma, 1e-300)) ** 2)
        else:
            self.weights = np.ones_like(dn)
        # vertex -> control point row, for region vertices
        rs, rt = near_s[1], near_t[1]
        # several control rows may share a vertex; the unique row maps to the first of them
        first_s = np.full(len(us), -1, np.int64)
        first_s[inv_s[::-1]] = np.arange(self.k)[::-1]
        first_t = np.full(len(ut), -1, np.int64)
        first_t[inv_t[::-1]] = np.arange(self.k)[::-1]
        self.source_owner = np.where(rs >= 0, first_s[np.maximum(rs, 0)], -1)
        self.target_owner = np.where(rt >= 0, first_t[np.maximum(rt, 0)], -1)
        # the source's bounding box, for region names
        self._axes = _box_axes(source.vertices)
        self._mesh_settings: Settings | None = None

    def _candidate_neighbours(self) -> list[int]:
        names = list(PRESETS) if self.params.preset == "auto" else [self.params.preset]
        return [self.params.resolve(n).neighbours for n in names]

    def _columns(self, neighbours: int) -> int:
        """Neighbours per control point for a preset's ``neighbours`` (grown with the density)."""
        return max(1, min(int(round(neighbours * self.density)), MAX_NEIGHBOURS, self.k - 1))

    def _needs(self, D: np.ndarray, K: int) -> np.ndarray:
        """Per control point, the distance ``(k,)`` within which lie all the entries of its row of
        ``D (k, k)`` the check reads: its K nearest other points (the neighbourhood), its
        ``sigma`` nearest other markers (the weights' sigma) and, for a dense point, its nearest
        marker (the regions' and the rest pose's lookups); inf when the row has fewer."""
        k, nm = self.k, self.n_markers
        others = D.copy()
        others[np.arange(k), np.arange(k)] = np.inf
        need = np.partition(others, K - 1, axis=1)[:, K - 1]
        if self.params.sigma > 0:
            j = min(self.params.sigma, nm - 1) - 1
            need = np.maximum(need, np.partition(others[:, :nm], j, axis=1)[:, j])
        if k > nm:
            need[nm:] = np.maximum(need[nm:], D[nm:, :nm].min(axis=1))
        return need

    def _neighbour_distances(self, gs, us, inv_s, gt, ut, inv_t, scale, K, near_s, near_t) -> np.ndarray:
        """``max(scale * d_source, d_target)`` between control points ``(k, k)``: the entries the
        check reads (:meth:`_needs`) are those of :meth:`_all_neighbour_distances`; others may be inf.

        Each point's Dijkstra runs stop at a radius that holds what it reads, bounded from the
        geodesic Voronoi cells of the points (:func:`cell_bounds`, from the multi-source runs
        ``near_s``, ``near_t`` of :func:`nearest_points`), not at the one radius of
        :meth:`_all_neighbour_distances`, which holds the whole surface with the paper's 107
        markers (one Dijkstra over each whole mesh per point).  Rows that read past that radius
        are done as there; when what is read depends on the farthest entries (separate
        components), the whole computation runs.
        """
        limit_t, limit_s = self._limits(us, ut, scale, K)
        if not (np.isfinite(scale) and scale > 0):
            return self._all_neighbour_distances(gs, us, inv_s, gt, ut, inv_t, scale, K)
        bound = np.maximum(scale * cell_bounds(gs, *near_s, len(us))[np.ix_(inv_s, inv_s)],
                           cell_bounds(gt, *near_t, len(ut))[np.ix_(inv_t, inv_t)])
        need = self._needs(bound, K)
        reach = need * (1.0 + 1e-6)               # the bounds are sums of floats too
        reach_s = np.zeros(len(us))
        np.maximum.at(reach_s, inv_s, reach / scale)
        reach_t = np.zeros(len(ut))
        np.maximum.at(reach_t, inv_t, reach)
        Ds = bounded_rows(gs, us, us, np.minimum(reach_s, limit_s))[np.ix_(inv_s, inv_s)]
        Dt = bounded_rows(gt, ut, ut, np.minimum(reach_t, limit_t))[np.ix_(inv_t, inv_t)]
        D = np.maximum(scale * Ds, Dt)
        # rows whose reads lie beyond their bound (past the whole computation's limit), as there:
        # without a limit, kept to what that limit holds unless it holds too few
        got = self._needs(D, K)
        redo = np.flatnonzero(~((got <= need) & np.isfinite(got)))
        short = redo[:0]
        if redo.size:
            rows_s = dijkstra_rows(gs, us[inv_s[redo]], us[inv_s])
            rows_t = dijkstra_rows(gt, ut[inv_t[redo]], ut[inv_t])
            held = (rows_s <= limit_s) & (rows_t <= limit_t)
            few = held.sum(axis=1) < K + 1
            D[redo] = np.where(few[:, None] | held, np.maximum(scale * rows_s, rows_t), np.inf)
            short = redo[few]
        if short.size:
            D[:, short] = D[short].T
        if not np.isfinite(self._needs(D, K)).all():
            # what the check reads depends on the farthest finite entry (see __init__)
            return self._all_neighbour_distances(gs, us, inv_s, gt, ut, inv_t, scale, K)
        return D

    def _limits(self, us, ut, scale, K) -> tuple[float, float]:
        """The radius of the whole computation on the target and on the source."""
        def radius(mesh, count):
            area = 0.5 * np.linalg.norm(np.cross(*(mesh.vertices[mesh.faces[:, i]] - mesh.vertices[mesh.faces[:, 0]]
                                                     for i in (1, 2))), axis=1).sum()
            return 4.0 * np.sqrt((K + 1) * area / (np.pi * max(count, 1)))

        limit_t = radius(self.target, len(ut))
        return limit_t, (limit_t / scale if scale > 0 else np.inf)

    def _all_neighbour_distances(self, gs, us, inv_s, gt, ut, inv_t, scale, K) -> np.ndarray:
        """``max(scale * d_source, d_target)`` between control points ``(k, k)``, exact up to
        each point's K-th neighbour (the Dijkstra runs stop at a radius that holds them;
        rows that need more are redone without the limit); farther entries may be inf."""
        limit_t, limit_s = self._limits(us, ut, scale, K)
        Ds = geodesic_matrix(gs, us, limit_s)[np.ix_(inv_s, inv_s)]
        Dt = geodesic_matrix(gt, ut, limit_t)[np.ix_(inv_t, inv_t)]
        D = np.maximum(scale * Ds, Dt)
        short = np.flatnonzero(np.isfinite(D).sum(axis=1) < K + 1)
        if short.size:
            rows_s = dijkstra_rows(gs, us[inv_s[short]], us[inv_s])
            rows_t = dijkstra_rows(gt, ut[inv_t[short]], ut[inv_t])
            D[short] = np.maximum(scale * rows_s, rows_t)
            D[:, short] = D[short].T
        return D

    # -- settings -------------------------------------------------------------

    def settings(self, poses=None) -> Settings:
        """The settings the verdict uses: the explicit preset, or the one the data points to.

        ``poses (frames, n_s, 3)``: source poses.  With ``preset="auto"``, poses that move
        decide (:func:`pose_spread`, the source against itself): an expression sequence
        stretches the surface (per cent) at least :data:`EXPRESSION_RATIO` times as much as it
        turns it (degrees), a body sequence turns it more; without moving poses an open surface
        (:func:`is_open_surface`) means a face, closed surfaces a body.
        """
        p = self.params
        if p.preset != "auto":
            return p.resolve(p.preset, f"preset {p.preset!r} chosen by the user")
        if poses is not None:
            V = _pose_array(poses, self.source.n_vertices)
            rot, stretch = pose_spread(self.source, V) if len(V) else (0.0, 0.0)
            if rot > 0.5 or stretch > 0.5:
                said = (f"the source poses stretch the surface by {stretch:.1f} % and turn it by {rot:.1f} deg "
                        f"(90th percentiles against their reference)")
                if stretch >= EXPRESSION_RATIO * rot:
                    return p.resolve("face", f"{said}: an expression sequence")
                return p.resolve("body", f"{said}: a body sequence")
        if self._mesh_settings is None:           # depends on the meshes only: computed once
            self._mesh_settings = p.resolve("body", "closed surfaces and no moving source poses: bodies (use "
                                                    "the face preset for faces)")
            for side, mesh in (("source", self.source), ("target", self.target)):
                if is_open_surface(mesh):
                    self._mesh_settings = p.resolve("face", f"the {side} is an open surface (a face mask)")
                    break
        return self._mesh_settings

    def _body(self) -> Settings:
        return self.params.resolve("body")

    # -- per pose -----------------------------------------------------------

    def source_points(self, vertices: np.ndarray) -> np.ndarray:
        """Control points ``(k, 3)`` on a source pose ``vertices (n_s, 3)``."""
        return np.asarray(vertices, np.float64)[self.src_corners].mean(axis=1)

    def _local(self, P: np.ndarray, Q: np.ndarray, st: Settings) -> dict:
        """Local rotation and stretch of the control points ``P (k, 3)`` against ``Q (k, 3)``.

        The measurement does not depend on the thresholds (they only judge it): each point's
        rotation is taken against the rotation most of the body shares (:func:`consensus_rotation`
        of the points' own local rotations), and the alignment's scale and translation are fitted
        with the consensus weights.
        """
        K = self._columns(st.neighbours)
        nb = self.neighbourhoods[:, :K + 1]
        w = self.weights[:, :K + 1]
        t_log = st.stretch_threshold_log
        R0 = kabsch_batch(P[nb], Q[nb], w)                 # each neighbourhood's own rotation
        R_ref, weights = consensus_rotation(R0, CONSENSUS_BANDWIDTH_DEG, max(1, st.iterations) * CONSENSUS_ROUNDS)
        try:
            fit_similarity(P, Q)                           # raises for collinear or coincident points
            sim = fit_similarity_rotation(P, Q, R_ref, weights, local_scales(P[nb], Q[nb], w))
        except ValueError:
            raise CheckError("the markers are collinear or coincide: the alignment is "
                             "undefined; add markers off the line.") from None
        R = np.einsum("kij,lj->kil", R0, R_ref)            # R0 R_ref^T: the rotation left after the alignment
        angles = rotation_angle_deg(R)
        scales = local_scales(P[nb], Q[nb], w)
        stretch = local_stretch(sim.apply(P)[nb], Q[nb], w, R, st.ridge)
        for _ in range(max(1, st.iterations)):
            # the scale again from the points that stretch least (a fixed rule, SCALE_QUANTILE): a
            # stretched part (an opened mouth) does not enlarge the rest
            calm = weights * (stretch <= weighted_quantile(stretch, weights, SCALE_QUANTILE))
            sim = fit_similarity_rotation(P, Q, R_ref, calm, None)
            stretch = local_stretch(sim.apply(P)[nb], Q[nb], w, R, st.ridge)
        inliers = weights >= 0.5
        s = min(int(round(st.smooth * self.density)) + 1, nb.shape[1])
        sm_angles = np.median(angles[nb[:, :s]], axis=1) if s > 1 else angles
        sm_stretch = np.median(stretch[nb[:, :s]], axis=1) if s > 1 else stretch
        severity = sm_angles / st.threshold_deg
        if t_log is not None:
            severity = np.maximum(severity, sm_stretch / t_log)
        return {"angles": angles, "stretch": stretch, "smoothed": sm_angles, "smoothed_stretch": sm_stretch,
                "stretch_pct": stretch_pct(sm_stretch), "severity": severity,
                "score": float(sm_angles.max()), "stretch_score": float(stretch_pct(sm_stretch.max())),
                "severity_score": float(severity.max()), "alignment": sim, "inliers": inliers}

    def analyse(self, source_vertices: np.ndarray | None = None, settings: Settings | None = None) -> dict:
        """Local rotation and stretch of a source pose against the target reference.

        ``settings``: from :meth:`settings` (default: the settings without poses).  Returns a
        dict with ``angles (k,)`` (raw, degrees), ``stretch (k,)`` (raw log-stretch),
        ``smoothed (k,)`` (degrees), ``stretch_pct (k,)`` (smoothed, per cent),
        ``severity (k,)``, ``score``, ``stretch_score``, ``severity_score``, ``alignment``
        (:class:`Similarity`, source -> target) and ``inliers (k,) bool``.
        """
        st = self.settings() if settings is None else settings
        V = self.source.vertices if source_vertices is None else source_vertices
        return self._local(self.source_points(V), self.target_points, st)

    def score(self, source_vertices: np.ndarray | None = None, settings: Settings | None = None) -> float:
        """The rotation score (degrees) of one source pose ``(n_s, 3)`` against the target reference."""
        return self.analyse(source_vertices, settings)["score"]

    # -- verdict ------------------------------------------------------------

    def regions(self, analysis: dict, settings: Settings | None = None, offending: np.ndarray | None = None
                ) -> list[dict]:
        """Offending regions of an :meth:`analyse` result, worst first.

        ``offending (k,) bool``: the points to group (default: severity above 1).
        """
        st = self.settings() if settings is None else settings
        smoothed = analysis["smoothed"]
        severity = analysis["severity"]
        bad = np.flatnonzero(severity > 1.0 if offending is None else offending)
        if not bad.size:
            return []
        K = self._columns(st.neighbours)
        m = min(int(round(st.region_neighbours * self.density)), K)
        rows, cols = [], []
        badset = np.zeros(self.k, bool)
        badset[bad] = True
        for i in bad:
            for j in self.neighbourhoods[i, 1:m + 1]:
                if badset[j]:
                    rows.append(i)
                    cols.append(j)
        from scipy.sparse.csgraph import connected_components

        A = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(self.k, self.k))
        _, label = connected_components(A, directed=False)
        out = []
        for lab in np.unique(label[bad]):
            members = bad[label[bad] == lab]
            member_mask = np.zeros(self.k, bool)
            member_mask[members] = True
            src_v = np.flatnonzero(member_mask[np.maximum(self.source_owner, 0)] & (self.source_owner >= 0))
            tgt_v = np.flatnonzero(member_mask[np.maximum(self.target_owner, 0)] & (self.target_owner >= 0))
            marker_rows = members[members < self.n_markers]
            if not marker_rows.size:  # dense points only: name the markers nearest to them
                marker_rows = np.unique(np.argmin(self.distances[np.ix_(members, np.arange(self.n_markers))],
                                                  axis=1))
            center_src = self.reference_points[members].mean(axis=0)
            out.append({
                "name": named_after_markers([self.markers.names[int(r)] for r in sorted(marker_rows)],
                                            self._name(center_src)),
                "place": self._name(center_src),
                "markers": sorted(int(r) for r in marker_rows),
                "marker_names": [self.markers.names[int(r)] for r in sorted(marker_rows)],
                "source_vertices": src_v.tolist(),
                "target_vertices": tgt_v.tolist(),
                "angle_deg": float(smoothed[members].max()),
                "stretch_pct": float(analysis["stretch_pct"][members].max()),
                "severity": float(severity[members].max()),
                "points": int(len(members)),
                "center": self.target_points[members].mean(axis=0).tolist(),
            })
        out.sort(key=lambda r: -r["severity"])
        return out

    def _name(self, point: np.ndarray) -> str:
        center, axes, half, labels = self._axes
        return box_name((point - center) @ axes.T, -half, half, labels)

    def _best_pose(self, a: dict, runs: list[dict], V: np.ndarray, st: Settings):
        """The pose to offer instead of the reference: ``(index, ratio, margin, worst, clearly)``.

        Poses that match the target clearly better (:func:`improvement` on the reference's worst
        points at least ``better_ratio`` and ``better_margin``, and no larger severity) are the
        candidates, when the reference's worst points are at least :data:`POSE_MIN_SEVERITY` on
        their way to a threshold (below, the two characters differ too little for a pose to be
        the better reference: a long chin of the target can look like a slightly open jaw); those that add no mismatch where the reference matched (off its worst points,
        severity up by at most ``better_margin``) are preferred.  Of those improving nearly as
        much as the best one (:data:`NEAR_BEST` of its margin), the :func:`medoid` is offered (the
        one closest to all the others; with fewer than three, the one improving most).  Expressions
        and body poses are a rest pose plus changes, so the rest pose sits among them: for an
        open-jawed reference, the closed-mouth candidates are the neutral face, smiling faces,
        blinking faces..., and their medoid is the neutral face.  Without candidates: the pose with the lowest
        severity.
        """
        sev_ref = a["severity_score"]
        imp = [improvement(a, r) for r in runs]
        worst_ref = float(a["severity"][imp[0][2]].mean()) if imp else 0.0
        cands = [j for j, (ratio, margin, _) in enumerate(imp)
                 if runs[j]["severity_score"] <= sev_ref and ratio >= st.better_ratio
                 and margin >= st.better_margin] if worst_ref >= POSE_MIN_SEVERITY else []
        if not cands:
            i = int(np.argmin([r["severity_score"] for r in runs]))
            return (i, *imp[i], False)
        # poses that add no mismatch where the reference matched (off its worst points)
        off = ~imp[cands[0]][2]
        clean = [j for j in cands
                 if not off.any() or (runs[j]["severity"][off] - a["severity"][off]).max() <= st.better_margin]
        cands = clean or cands
        top = max(imp[j][1] for j in cands)
        near = [j for j in cands if imp[j][1] >= NEAR_BEST * top]
        if len(near) < 3:
            i = max(near, key=lambda j: imp[j][1])
        else:
            i = near[medoid(V[near], self.source.vertices)]
        return (i, *imp[i], True)

    def rest_pose(self, V: np.ndarray, names: list[str], st: Settings) -> dict:
        """Is the source reference the rest pose of its poses ``V (frames, n_s, 3)``?

        The reference is compared with the median shape of the poses (:class:`RestPose`);
        points whose severity (rotation over ``rest_threshold_deg``, stretch over
        ``rest_stretch_threshold_pct``) exceeds 1 form the regions not at rest, named after the
        markers whose cells they lie in.  Points whose rest state no frame shows (fewer than
        :data:`REST_SUPPORT` of the frames at rest there) are not judged: their regions' names
        are listed as ``unjudged``.  Each pose is compared with the median shape the same
        way; of the poses at rest (largest severity at most 1), their :func:`medoid` is offered
        (the poses at rest are the rest state plus small changes, so the rest state sits among
        them); without three of them, the pose with the lowest severity.  The target plays no
        part: a target in the same expression as the reference cannot be told from a neutral
        one when the expression is smaller than the two faces' differences (README).
        """
        rp = RestPose(self.source, V, ridge=st.ridge)
        j = rp.judge(V, st.rest_threshold_deg, st.rest_stretch_threshold_pct)
        ang, stretch, sev, pose_sev, i = j["angles"], j["stretch"], j["severity"], j["pose_severity"], j["closest"]
        # where no frame shows the rest state, the test cannot tell: reported, not judged
        unseen = (sev > 1.0) & ~j["supported"]
        sev = np.where(j["supported"], sev, 0.0)
        # control point -> its nearest marker row (markers are their own)
        if self.k > self.n_markers:
            to_marker = np.argmin(self.distances[:, : self.n_markers], axis=1)
            to_marker[: self.n_markers] = np.arange(self.n_markers)
        else:
            to_marker = np.arange(self.k)
        regions = []
        for group in rp.regions(sev > 1.0):
            cells = np.flatnonzero(np.isin(rp.cell, group))
            owners = self.source_owner[rp.idx[group]]
            ok = owners >= 0
            rows = np.unique(owners[ok])
            # the markers whose cells hold the region's points, the most deformed first
            by_marker: dict[int, float] = {}
            for mrow, v in zip(to_marker[owners[ok]], sev[group][ok]):
                by_marker[int(mrow)] = max(by_marker.get(int(mrow), 0.0), float(v))
            marker_rows = sorted(by_marker, key=lambda r: (-by_marker[r], r))
            center_src = self.source.vertices[rp.idx[group]].mean(axis=0)
            regions.append({
                "name": named_after_markers([self.markers.names[int(r)] for r in marker_rows], self._name(center_src)),
                "place": self._name(center_src),
                "markers": [int(r) for r in marker_rows],
                "marker_names": [self.markers.names[int(r)] for r in marker_rows],
                "source_vertices": cells.tolist(),
                "target_vertices": np.flatnonzero(np.isin(self.target_owner, rows)).tolist() if rows.size else [],
                "angle_deg": float(ang[group].max()),
                "stretch_pct": float(stretch_pct(stretch[group].max())),
                "severity": float(sev[group].max()),
                "points": int(len(group)),
                "center": (self.target_points[rows].mean(axis=0).tolist() if rows.size else []),
            })
        regions.sort(key=lambda r: -r["severity"])
        unjudged = []
        for group in rp.regions(unseen):
            owners = self.source_owner[rp.idx[group]]
            rows = np.unique(owners[owners >= 0])
            near = [self.markers.names[int(r)] for r in np.unique(to_marker[rows])] if rows.size else []
            unjudged.append(named_after_markers(near, self._name(self.source.vertices[rp.idx[group]].mean(axis=0))))
        severity = float(sev.max(initial=0.0))
        return {"at_rest": bool(severity <= 1.0), "severity": severity,
                "score": float(ang[j["supported"]].max(initial=0.0)),
                "stretch_pct": float(stretch_pct(stretch[j["supported"]].max(initial=0.0))),
                "threshold_deg": st.rest_threshold_deg, "stretch_threshold_pct": st.rest_stretch_threshold_pct,
                "regions": regions, "unjudged": unjudged,
                "support_frames": int(max(3, math.ceil(REST_SUPPORT * len(V)))),
                "closest_pose": {"index": i, "name": str(names[i]), "severity": pose_sev[i],
                                 "at_rest": bool(pose_sev[i] <= 1.0)},
                "pose_severity": pose_sev, "points": int(len(rp.idx)), "frames": int(len(V))}

    def result(self, poses: PoseSequence | np.ndarray | None = None, names: list[str] | None = None) -> CheckResult:
        """The full verdict; with ``poses`` (frames, n_s, 3), also the best-matching source pose,
        and "not comparable" when one matches the target clearly better than the reference."""
        V = None
        if poses is not None:
            V = _pose_array(poses, self.source.n_vertices)
            if names is None:
                names = poses.names if isinstance(poses, PoseSequence) else [f"pose-{i}" for i in range(len(V))]
        st = self.settings(V)
        a = self.analyse(None, st)
        regions = self.regions(a, st)
        reasons = []
        if a["score"] > st.threshold_deg and (a["smoothed"] / st.threshold_deg > 1.0).any():
            reasons.append("rotation")
        t_log = st.stretch_threshold_log
        if t_log is not None and (a["smoothed_stretch"] > t_log).any():
            reasons.append("stretch")
        best = None
        pose_scores = pose_stretch = pose_severity = None
        if V is not None and len(V):
            runs = [self.analyse(v, st) for v in V]
            pose_scores = [r["score"] for r in runs]
            pose_stretch = [r["stretch_score"] for r in runs]
            pose_severity = [r["severity_score"] for r in runs]
            i, ratio, margin, worst, clearly = self._best_pose(a, runs, V, st)
            sev_ref, sev = a["severity_score"], pose_severity[i]
            best = {"index": i, "name": str(names[i]), "score": float(pose_scores[i]),
                    "stretch_pct": float(pose_stretch[i]), "severity": float(sev),
                    "comparable": bool(sev <= 1.0), "clearly_better": clearly,
                    "improvement_ratio": float(ratio), "improvement_margin": float(margin)}
            if clearly:
                reasons.append("pose")
                if not regions:   # show where the reference differs: its worst points, which the pose fixes
                    regions = self.regions(a, st, worst & (a["severity"] > runs[i]["severity"]))
        rest = None
        if V is not None and len(V) and st.judges_rest:
            rest = self.rest_pose(V, names, st)
            if not rest["at_rest"]:
                reasons.append("rest")
        if self.orientation.kind == "mirrored":
            reasons.insert(0, "mirrored")
        sim = a["alignment"]
        details = {"control_points": int(self.k), "markers": int(self.n_markers),
                   "dense": bool(self.k > self.n_markers),
                   "alignment_scale": float(sim.scale),
                   "inliers": int(a["inliers"].sum()),
                   "requested_preset": self.params.preset,
                   "settings": asdict(st)}
        return CheckResult(
            comparable=not reasons,
            score=a["score"],
            threshold=st.threshold_deg,
            regions=regions,
            best_source_pose=best,
            marker_angles=a["smoothed"][: self.n_markers].tolist(),
            pose_scores=pose_scores,
            details=details,
            reasons=reasons,
            stretch_score=a["stretch_score"],
            stretch_threshold=st.stretch_threshold_pct,
            severity=a["severity_score"],
            preset=st.preset,
            preset_reason=st.reason,
            marker_stretch=a["stretch_pct"][: self.n_markers].tolist(),
            pose_stretch=pose_stretch,
            pose_severity=pose_severity,
            rest_pose=rest,
            orientation=self.orientation.to_dict(),
        )


def medoid(poses: np.ndarray, reference: np.ndarray, max_vertices: int = 5000) -> int:
    """Index of the medoid of ``poses (c, n, 3)``: the pose with the smallest sum of distances to
    the others (root-mean-square vertex distance after aligning each onto ``reference (n, 3)`` by
    a similarity; at most ``max_vertices`` vertices, evenly spread over the vertex order)."""
    if len(poses) <= 2:
        return 0
    n = poses.shape[1]
    idx = np.unique(np.linspace(0, n - 1, min(n, max_vertices)).round().astype(int))
    X = np.stack([fit_pose(P[idx], reference[idx]).apply(P[idx]).ravel() for P in poses])
    sq = (X * X).sum(axis=1)
    D = np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2.0 * X @ X.T, 0.0))
    return int(np.argmin(D.sum(axis=1)))


def improvement(reference: dict, pose: dict) -> tuple[float, float, np.ndarray]:
    """How much better a pose matches the target than the reference, where the reference is worst.

    ``reference``, ``pose``: :meth:`NeutralCheck.analyse` results.  The reference's worst
    points are those with a severity of at least :data:`WORST_FRACTION` of its largest; over
    them, returns the ratio and the difference of the mean severities (reference / pose,
    reference - pose) and the mask ``(k,) bool`` of those points.  Comparing there, and not
    the two largest severities, keeps the difference both meshes share (two characters'
    proportions, wherever they are largest) from hiding what the pose changes.
    """
    sev_r, sev_p = reference["severity"], pose["severity"]
    worst = sev_r >= WORST_FRACTION * sev_r.max()
    r, q = float(sev_r[worst].mean()), float(sev_p[worst].mean())
    return r / max(q, 1e-12), r - q, worst


def _box_axes(points: np.ndarray):
    """Bounding-box centre, axes (the mesh's own x, y, z), half extents and labels for region names."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, np.eye(3), np.maximum((hi - lo) / 2, 1e-300), ["x", "y", "z"]


def check_neutral(source: Mesh, target: Mesh, markers: Markers, correspondence=None,
                  poses: PoseSequence | None = None, **params) -> CheckResult:
    """Are ``source`` and ``target`` (reference meshes) in a comparable pose?

    Parameters
    ----------
    source, target : Mesh
    markers : Markers (k >= 4 pairs, not collinear)
    correspondence : optional Correspondence or (m, 2) triangle map (denser analysis)
    poses : optional PoseSequence of the source (frames, n_s, 3): reports the pose that best
        matches the target reference's pose, and the verdict is "not comparable" when it
        matches clearly better than the source reference; with ``preset="auto"`` their spread
        also chooses the preset
    **params : :class:`CheckParams` fields (``preset``, ``threshold_deg``, ``stretch_threshold_pct``, ...)

    Returns
    -------
    CheckResult
    """
    return NeutralCheck(source, target, markers, correspondence, **params).result(poses)


def check_neutral_iter(source: Mesh, target: Mesh, markers: Markers, correspondence=None,
                       poses: PoseSequence | None = None, **params) -> Work[CheckResult]:
    """:func:`check_neutral` as long work (the viewer runs it on a worker): yields
    ``Progress("check", done, 2, message)`` between its steps (the references' comparison, then the
    source poses) and returns the :class:`CheckResult`.  Cancel with ``.close()``."""
    yield Progress("check", 0, 2, "checking the reference poses")
    check = NeutralCheck(source, target, markers, correspondence, **params)
    yield Progress("check", 1, 2, "comparing the source poses" if poses is not None else "verdict")
    return check.result(poses)
