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
4. **Local rotations.**  For each control point, the rotation that best maps
   its aligned source neighbourhood onto the target neighbourhood (Kabsch on
   the centred neighbour offsets, Gaussian weights with sigma = the distance
   to the ``sigma``-th nearest marker; scale and proportion changes do not
   produce a rotation, which is what makes a horse and a camel comparable).
   Its angle is the local orientation disagreement left after the global
   alignment: a bent limb, an open jaw, a turned head show up as a cluster of
   large angles.
5. **Robust re-alignment.**  The global alignment is refitted on the points
   that agree (angle below ``inlier_fraction * threshold``) and steps 4-5
   repeat, so a moved
   part does not drag the alignment of the rest.
6. **Score.**  Each angle is smoothed by the median over the point and its
   ``smooth`` nearest neighbours (one stray marker cannot fail the check; a
   moved part, covered by several points, does).  The score is the largest
   smoothed angle in degrees; comparable when ``score <= threshold``.
7. **Regions.**  Points above the threshold are grouped into geodesically
   connected clusters.  Each region lists its markers, its vertices on each
   mesh (the geodesic Voronoi cells of its points), its largest angle, and a
   name: the names of its markers when they are named ("left front hoof, left knee"), else its
   position in the source's bounding box (e.g. "+z -y": the +z end, low y; always in ``place``).

Everything is invariant to translation, rotation and uniform scale of either
mesh (the geodesics scale with the mesh, the local fits are rotation
invariant).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .align import Similarity, fit_similarity
from .markers import Markers
from .meshio import Mesh, PoseSequence
from .progress import Progress, Work
from .regions import box_name, named_after_markers
from .errors import DtviewerError

#: documented default threshold on the score (degrees), see the README
DEFAULT_THRESHOLD_DEG = 35.0
#: cap on the neighbourhood size with dense control points
MAX_NEIGHBOURS = 80


class CheckError(DtviewerError):
    """Bad input for the neutral-pose check; the message says how to fix it."""


@dataclass
class CheckParams:
    """Parameters of the check (all have documented defaults).

    threshold_deg : comparable when the score is at most this (degrees)
    neighbours : control points in each local neighbourhood (besides the point itself)
    smooth : neighbours whose angles are median-smoothed with the point's own
    iterations : robust re-alignment rounds
    dense_points : control points sampled from a correspondence (0 = markers only)
    region_neighbours : neighbours that link two offending points into one region
    """

    threshold_deg: float = DEFAULT_THRESHOLD_DEG
    neighbours: int = 14
    smooth: int = 3
    iterations: int = 3
    dense_points: int = 300
    region_neighbours: int = 4
    sigma: int = 5
    inlier_fraction: float = 0.5

    @classmethod
    def from_kwargs(cls, **params) -> "CheckParams":
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(params) - known)
        if unknown:
            raise TypeError(f"unknown check parameter(s) {unknown}; known: {sorted(known)}")
        out = cls(**params)
        if not (0 < out.threshold_deg < 180):
            raise CheckError(f"threshold {out.threshold_deg} degrees: choose a value in (0, 180).")
        if out.neighbours < 3:
            raise CheckError(f"neighbours={out.neighbours}: a local rotation needs at least 3.")
        return out


@dataclass
class CheckResult:
    """Verdict of :func:`check_neutral`.

    comparable : ``score <= threshold``
    score : largest smoothed local rotation angle (degrees; 0 for identical poses)
    threshold : the threshold used (degrees)
    regions : offending regions, worst first; each a dict with ``name``,
        ``markers`` (marker row ids), ``source_vertices``, ``target_vertices``,
        ``angle_deg`` (the region's largest smoothed angle) and ``center``
        (centroid in the target's frame)
    best_source_pose : with poses, ``{"index", "name", "score"}`` of the source
        pose closest to the target's pose; else None
    marker_angles : (k,) smoothed angle per marker row (degrees)
    pose_scores : with poses, the score of every pose
    details : alignment and sizes (JSON-able)
    """

    comparable: bool
    score: float
    threshold: float
    regions: list[dict]
    best_source_pose: dict | None = None
    marker_angles: list[float] = field(default_factory=list)
    pose_scores: list[float] | None = None
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """A JSON-able dict (lists and plain numbers only)."""
        return _plain(asdict(self))


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# ---------------------------------------------------------------------------
# geometry helpers


def edge_graph(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric sparse ``(n, n)`` matrix of edge lengths of the mesh ``(V, F)``."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = E[E[:, 0] != E[:, 1]]
    E = np.sort(E, axis=1)
    n = len(V)
    key = np.unique(E[:, 0] * n + E[:, 1])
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
    _, _, sources = dijkstra(graph, directed=True, indices=points, min_only=True,
                             return_predecessors=True)
    row = np.full(graph.shape[0], -1, np.int64)
    lookup = {int(v): i for i, v in enumerate(points)}
    ok = sources >= 0
    row[ok] = [lookup[int(s)] for s in sources[ok]]
    return row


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


def rotation_angle_deg(R: np.ndarray) -> np.ndarray:
    """Rotation angle (degrees) of each matrix in ``R (..., 3, 3)``."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def farthest_point_sample(points: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """Indices ``(min(k, len(points)),)`` of a farthest-point sample of ``points (n, 3)``."""
    P = np.asarray(points, np.float64)
    k = min(int(k), len(P))
    if k <= 0:
        return np.zeros(0, np.int64)
    idx = np.empty(k, np.int64)
    idx[0] = start
    d = np.linalg.norm(P - P[start], axis=1)
    for i in range(1, k):
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, np.linalg.norm(P - P[idx[i]], axis=1))
    return idx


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
        markers.validate(source.n_vertices, target.n_vertices)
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
        # geodesics on both meshes
        gs = edge_graph(source.vertices, source.faces)
        gt = edge_graph(target.vertices, target.faces)
        us, inv_s = np.unique(self.src_vertex, return_inverse=True)
        ut, inv_t = np.unique(self.tgt_vertex, return_inverse=True)
        sim = fit_similarity(self.source_points(source.vertices), self.target_points)
        # with dense points, neighbourhoods hold proportionally more points, so that they
        # cover the same surface as with the markers alone (the analysis scale is set by
        # the markers; dense points add support, not resolution)
        self.density = self.k / self.n_markers
        K = min(int(round(self.params.neighbours * self.density)), MAX_NEIGHBOURS, self.k - 1)
        D = self._neighbour_distances(gs, us, inv_s, gt, ut, inv_t, sim.scale, K)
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
        rs = geodesic_voronoi(gs, us)
        rt = geodesic_voronoi(gt, ut)
        # several control rows may share a vertex; the unique row maps to the first of them
        first_s = np.full(len(us), -1, np.int64)
        first_s[inv_s[::-1]] = np.arange(self.k)[::-1]
        first_t = np.full(len(ut), -1, np.int64)
        first_t[inv_t[::-1]] = np.arange(self.k)[::-1]
        self.source_owner = np.where(rs >= 0, first_s[np.maximum(rs, 0)], -1)
        self.target_owner = np.where(rt >= 0, first_t[np.maximum(rt, 0)], -1)
        # the source's bounding box, for region names
        self._axes = _box_axes(source.vertices)

    def _neighbour_distances(self, gs, us, inv_s, gt, ut, inv_t, scale, K) -> np.ndarray:
        """``max(scale * d_source, d_target)`` between control points ``(k, k)``, exact up to
        each point's K-th neighbour (the Dijkstra runs stop at a radius that holds them;
        rows that need more are redone without the limit); farther entries may be inf."""
        def radius(mesh, count):
            area = 0.5 * np.linalg.norm(np.cross(*(mesh.vertices[mesh.faces[:, i]] - mesh.vertices[mesh.faces[:, 0]]
                                                     for i in (1, 2))), axis=1).sum()
            return 4.0 * np.sqrt((K + 1) * area / (np.pi * max(count, 1)))

        limit_t = radius(self.target, len(ut))
        limit_s = limit_t / scale if scale > 0 else np.inf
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

    # -- per pose -----------------------------------------------------------

    def source_points(self, vertices: np.ndarray) -> np.ndarray:
        """Control points ``(k, 3)`` on a source pose ``vertices (n_s, 3)``."""
        return np.asarray(vertices, np.float64)[self.src_corners].mean(axis=1)

    def analyse(self, source_vertices: np.ndarray | None = None) -> dict:
        """Local rotation analysis of a source pose against the target reference.

        Returns a dict with ``angles (k,)`` (raw), ``smoothed (k,)``, ``score``,
        ``alignment`` (:class:`Similarity`, source -> target) and ``inliers (k,) bool``.
        """
        p = self.params
        V = self.source.vertices if source_vertices is None else source_vertices
        P = self.source_points(V)
        Q = self.target_points
        nb = self.neighbourhoods
        inliers = np.ones(self.k, bool)
        sim = Similarity.identity()
        angles = np.zeros(self.k)
        for _ in range(max(1, p.iterations)):
            try:
                sim = fit_similarity(P[inliers], Q[inliers])
            except ValueError:
                if inliers.all():
                    raise CheckError("the markers are collinear or coincide: the alignment is "
                                     "undefined; add markers off the line.") from None
                break
            A = sim.apply(P)
            R = kabsch_batch(A[nb], Q[nb], self.weights)
            angles = rotation_angle_deg(R)
            new = angles <= p.inlier_fraction * p.threshold_deg
            if new.sum() < 3 or np.array_equal(new, inliers):
                break
            inliers = new
        s = min(int(round(p.smooth * self.density)) + 1, nb.shape[1])
        smoothed = np.median(angles[nb[:, :s]], axis=1) if s > 1 else angles
        return {"angles": angles, "smoothed": smoothed, "score": float(smoothed.max()),
                "alignment": sim, "inliers": inliers}

    def score(self, source_vertices: np.ndarray | None = None) -> float:
        """The score (degrees) of one source pose ``(n_s, 3)`` against the target reference."""
        return self.analyse(source_vertices)["score"]

    # -- verdict ------------------------------------------------------------

    def regions(self, smoothed: np.ndarray) -> list[dict]:
        """Offending regions for smoothed angles ``(k,)``, worst first."""
        p = self.params
        bad = np.flatnonzero(smoothed > p.threshold_deg)
        if not bad.size:
            return []
        m = min(int(round(p.region_neighbours * self.density)), self.neighbourhoods.shape[1] - 1)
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
            center_src = self.source_points(self.source.vertices)[members].mean(axis=0)
            out.append({
                "name": named_after_markers([self.markers.names[int(r)] for r in sorted(marker_rows)],
                                            self._name(center_src)),
                "place": self._name(center_src),
                "markers": sorted(int(r) for r in marker_rows),
                "marker_names": [self.markers.names[int(r)] for r in sorted(marker_rows)],
                "source_vertices": src_v.tolist(),
                "target_vertices": tgt_v.tolist(),
                "angle_deg": float(smoothed[members].max()),
                "points": int(len(members)),
                "center": self.target_points[members].mean(axis=0).tolist(),
            })
        out.sort(key=lambda r: -r["angle_deg"])
        return out

    def _name(self, point: np.ndarray) -> str:
        center, axes, half, labels = self._axes
        return box_name((point - center) @ axes.T, -half, half, labels)

    def result(self, poses: PoseSequence | np.ndarray | None = None, names: list[str] | None = None) -> CheckResult:
        """The full verdict; with ``poses`` (frames, n_s, 3), also the best-matching source pose."""
        p = self.params
        a = self.analyse()
        regions = self.regions(a["smoothed"])
        best = None
        pose_scores = None
        if poses is not None:
            V = poses.vertices if isinstance(poses, PoseSequence) else np.asarray(poses, np.float64)
            if names is None:
                names = poses.names if isinstance(poses, PoseSequence) else [f"pose-{i}" for i in range(len(V))]
            if V.ndim != 3 or V.shape[1:] != (self.source.n_vertices, 3):
                raise CheckError(f"source poses have shape {V.shape}; expected (frames, "
                                 f"{self.source.n_vertices}, 3), poses of the source reference.")
            pose_scores = [self.score(v) for v in V]
            if pose_scores:
                i = int(np.argmin(pose_scores))
                best = {"index": i, "name": str(names[i]), "score": float(pose_scores[i]),
                        "comparable": bool(pose_scores[i] <= p.threshold_deg)}
        sim = a["alignment"]
        return CheckResult(
            comparable=bool(a["score"] <= p.threshold_deg),
            score=a["score"],
            threshold=float(p.threshold_deg),
            regions=regions,
            best_source_pose=best,
            marker_angles=a["smoothed"][: self.n_markers].tolist(),
            pose_scores=pose_scores,
            details={"control_points": int(self.k), "markers": int(self.n_markers),
                     "dense": bool(self.k > self.n_markers),
                     "alignment_scale": float(sim.scale),
                     "inliers": int(a["inliers"].sum()),
                     "params": asdict(p)},
        )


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
    poses : optional PoseSequence of the source (frames, n_s, 3): reports the pose
        that best matches the target reference's pose
    **params : :class:`CheckParams` fields (``threshold_deg``, ``neighbours``, ...)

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
