"""A small deformation transfer on a coarse copy of the target: the viewer's scrubbing preview.

A million-triangle target costs a few tenths of a second per pose (one back-substitution of its
million unknowns), too slow to follow a slider.  A coarse copy of the target whose vertices are a
subset of the full target's (the viewer's interaction proxy: ``faces (k, 3)`` over ``vertex_map
(p,)`` full vertices) gets a transfer of its own, built once from the full one
(:class:`ProxyTransfer`), whose poses cost a few milliseconds.  Its result is an approximation of
the full transfer at the proxy's vertices, drawn while the full frame is being solved; it is never
a result (nothing is exported, cached or picked from it).

Triangle map.  Each proxy triangle takes the pairs of one full target triangle: of the
:data:`CANDIDATES` full triangles whose centroids are nearest the proxy triangle's centroid (in the
references), the nearest whose normal is within 60 degrees of the proxy triangle's (the nearest of
all when none is).  So it is driven by the source triangles that drive the full target there; a
proxy triangle over an unmatched region is unmatched too and keeps its shape with the same
``unmatched_weight`` (the identity term, see :mod:`dtviewer.core.transfer`).  On a proxy equal to
the full mesh every triangle takes its own pairs: the proxy transfer is the full one (but for loose
vertices, below).

Placement.  The full transfer moves each part's weighted vertex centroid (see
:mod:`dtviewer.core.transfer`'s Placement: the root part by the anchor rule, every other part where
its host's solved surface carries it).  The proxy is solved with no anchor of its own and then
translated, per part, so that its *weighted* vertex centroid moves as the full part's does, each
proxy vertex weighted by the full part's weights of the full vertices nearest to it (it stands for
them), the weights nudged so that the weighted reference centroid is exactly those full vertices'
weighted mean: the proxy's centroid is then the full centroid's estimate (exact for an affine
pose), and the proxy frame does not jump when the full frame replaces it.  The proxy's parts of the
full root follow the root's displacement; a proxy part of a full part that follows a host follows
the proxy's part of that host, fitted on the proxy vertices nearest the full host's points, plus
the full part's source motion against its host.  A part with a pin is not translated (as in the
full transfer).

Loose vertices.  A proxy vertex that only zero-area proxy triangles use (quadric clustering leaves
a few) has no equation; it moves with the nearest vertex of a real triangle, so its sliver does not
open into a spike.  (The full transfer keeps such a vertex at its reference position, moved by the
anchor: on a proxy equal to the full mesh those vertices are the one difference.)

Pins.  A pinned full vertex that is a proxy vertex pins that proxy vertex at its position; one
that is not pins the nearest proxy vertex (in the reference), moved by the pin's displacement from
its reference position.  Two pins on one proxy vertex: the first counts.
"""

from __future__ import annotations

import time

import numpy as np

from .align import turn_points
from .gradients import degenerate_faces, face_normals
from .meshio import Mesh
from .progress import Progress, Work, run
from .transfer import Transfer, TransferError, _centroids, _corner_mean, _rigid_fit

#: full triangles looked at per proxy triangle (nearest centroids first)
CANDIDATES = 8
#: a candidate's unit normal must have at least this dot product with the proxy triangle's
NORMAL_DOT = 0.5


def nearest_full_triangles(full_vertices: np.ndarray, full_faces: np.ndarray, proxy_vertices: np.ndarray,
                           proxy_faces: np.ndarray, candidates: int = CANDIDATES) -> np.ndarray:
    """For each proxy triangle ``(k,)`` the full triangle standing for it (see the module docstring)."""
    from scipy.spatial import cKDTree

    V, F = np.asarray(full_vertices, np.float64), np.asarray(full_faces, np.int64)
    Vp, Fp = np.asarray(proxy_vertices, np.float64), np.asarray(proxy_faces, np.int64)
    c_full = _centroids(V, F)
    c_proxy = _centroids(Vp, Fp)
    k = int(min(max(candidates, 1), len(F)))
    _, idx = cKDTree(c_full).query(c_proxy, k=k)
    idx = np.asarray(idx, np.int64).reshape(len(Fp), k)
    n_full = face_normals(V, F)
    n_proxy = face_normals(Vp, Fp)
    dots = np.einsum("kcj,kj->kc", n_full[idx], n_proxy)
    ok = dots >= NORMAL_DOT
    first = np.where(ok.any(axis=1), ok.argmax(axis=1), 0)
    return idx[np.arange(len(Fp)), first]


class ProxyTransfer:
    """The transfer onto a proxy of the full transfer ``full``'s target (see the module docstring).

    Parameters
    ----------
    full : the full target's :class:`~dtviewer.core.transfer.Transfer` (built with ``source=``;
        anchor ``"centroid"`` or ``"none"``); its pairs, unmatched weight, cuts setting, pins and
        backend are the proxy's
    proxy_faces : (k, 3) triangles over the proxy's vertices
    vertex_map : (p,) the full target vertex of each proxy vertex (distinct)

    Attributes
    ----------
    transfer : the proxy's own :class:`~dtviewer.core.transfer.Transfer`
    vertices : (p, 3) the proxy's reference positions (the full target's at ``vertex_map``)
    pairs : (k', 2) its (source triangle, proxy triangle) pairs
    build_seconds : time to build it
    """

    def __init__(self, full: Transfer, proxy_faces: np.ndarray, vertex_map: np.ndarray) -> None:
        run(self._prepare(full, proxy_faces, vertex_map))

    @classmethod
    def prepare(cls, full: Transfer, proxy_faces: np.ndarray, vertex_map: np.ndarray) -> Work["ProxyTransfer"]:
        """The same as long work: yields ``Progress("proxy-transfer", ...)`` items (the proxy's
        factorization's too) and returns the object.  Cancel with ``.close()``."""
        self = cls.__new__(cls)
        yield from self._prepare(full, proxy_faces, vertex_map)
        return self

    def _prepare(self, full: Transfer, proxy_faces, vertex_map) -> Work[None]:
        import scipy.sparse as sp
        from scipy.spatial import cKDTree

        t0 = time.perf_counter()
        if full.source is None:
            raise TransferError("the proxy transfer needs a full transfer built with source=")
        mode = full.anchor[0]
        if mode not in ("centroid", "none"):
            raise TransferError(f"the proxy transfer follows the centroid anchor or none, not {mode!r}")
        target = full.target
        vmap = np.asarray(vertex_map, np.int64).ravel()
        Fp = np.asarray(proxy_faces, np.int64).reshape(-1, 3)
        if vmap.size == 0 or len(Fp) == 0:
            raise TransferError("the proxy has no triangles")
        if vmap.min() < 0 or vmap.max() >= target.n_vertices or len(np.unique(vmap)) != len(vmap):
            raise TransferError("the proxy's vertex map must name distinct vertices of the target")
        if Fp.min() < 0 or Fp.max() >= len(vmap):
            raise TransferError("the proxy's faces name vertices it does not have")
        self.full = full
        self.vertex_map = vmap
        self.faces = Fp
        self.vertices = Vp = target.vertices[vmap]
        steps = 3
        yield Progress("proxy-transfer", 0, steps, "proxy transfer: triangle map")
        tri = nearest_full_triangles(target.vertices, target.faces, Vp, Fp)
        # every pair of the full triangle standing for each proxy triangle, renamed to the proxy's
        P = full.pairs
        order = np.argsort(P[:, 1], kind="stable")
        sorted_t = P[order, 1]
        lo = np.searchsorted(sorted_t, tri, side="left")
        hi = np.searchsorted(sorted_t, tri, side="right")
        count = hi - lo
        proxy_tri = np.repeat(np.arange(len(Fp)), count)
        starts = np.repeat(lo - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
        rows = order[starts + np.arange(len(proxy_tri))]
        self.pairs = np.stack([P[rows, 0], proxy_tri], axis=1).astype(np.int64)
        self.full_triangles = tri
        if len(self.pairs) == 0:
            raise TransferError("no proxy triangle lies over a matched triangle of the target")
        # pins: on the proxy vertex itself, else on the nearest proxy vertex (first pin wins)
        tree = cKDTree(Vp)
        pins = np.asarray(full.constraints, np.int64)
        where = np.full(target.n_vertices, -1, np.int64)
        where[vmap] = np.arange(len(vmap))
        q = where[pins] if len(pins) else pins
        if len(pins) and (q < 0).any():
            q = q.copy()
            q[q < 0] = tree.query(target.vertices[pins[q < 0]])[1]
        _, first = np.unique(q, return_index=True) if len(q) else (q, q)
        self._pin_rows = np.sort(first).astype(np.int64)             # the full pins that count
        self._pin_vertices = q[self._pin_rows]
        self._pin_offsets = Vp[self._pin_vertices] - target.vertices[pins[self._pin_rows]]
        yield Progress("proxy-transfer", 1, steps, f"proxy transfer: {len(Fp):,} triangles, "
                       f"{len(self.pairs):,} pairs")
        # the source triangles the proxy's pairs use, on their own: a pose is read at their vertices
        # only (the same gradients; a pose of a million-vertex source is not copied whole)
        src = full.source
        s_tri, s_pairs = np.unique(self.pairs[:, 0], return_inverse=True)
        self._src_vertices, s_faces = np.unique(src.faces[s_tri], return_inverse=True)
        sub_source = Mesh(src.vertices[self._src_vertices], s_faces.reshape(-1, 3), name="proxy source")
        self.transfer = yield from Transfer.prepare(
            Mesh(Vp, Fp, name="proxy"), np.stack([s_pairs.ravel(), self.pairs[:, 1]], axis=1),
            source=sub_source, anchor="none",
            constraints=self._pin_vertices if len(self._pin_vertices) else None,
            unmatched_weight=full.unmatched_weight, keep_cuts=full.keep_cuts, backend=full.backend)
        yield Progress("proxy-transfer", 2, steps, "proxy transfer: placement")
        # placement: each proxy part's weighted centroid follows its full part's displacement
        T = self.transfer
        lab = T._layout.labels if T._weld is None else T._layout.labels[T._weld.inverse]
        self._labels = lab                                          # (p,) proxy part of each vertex
        n_comp = len(T._layout.translate)
        # what the full parts' centroids average: the vertices their faces use (a vertex no face
        # uses is a part of its own in the full transfer, so it must not weigh on a proxy part)
        full_used = np.flatnonzero(np.bincount(full._mesh.faces.ravel(), minlength=full._mesh.n_vertices))
        full_pos = full._mesh.vertices[full_used] + full._origin
        used = np.zeros(len(Vp), bool)                              # each full vertex stands with the
        used[Fp.ravel()] = True                                     # nearest proxy vertex a face uses
        on_faces = np.flatnonzero(used)
        near = on_faces[cKDTree(Vp[on_faces]).query(full_pos)[1]]
        # each full vertex counts with its weight in its part's centroid (all alike but on a target
        # of several parts or a partly matched one, see Transfer._make_placement)
        fw = full._vertex_weight[full_used] if full._placement else np.ones(len(full_used))
        w = np.bincount(near, weights=fw, minlength=len(Vp)).astype(np.float64)
        sums = np.bincount(lab, weights=w, minlength=n_comp)
        w = np.where(sums[lab] > 0, w, 1.0)                         # a part no full vertex is near: plain mean
        sums = np.bincount(lab, weights=w, minlength=n_comp)
        w = w / sums[lab]
        # ... nudged (least change) so that each part's weighted reference centroid is exactly the
        # weighted mean of the full vertices nearest to it: then an affine pose moves the estimate
        # exactly as it moves the full centroid
        lab_full = lab[near]
        for c in np.flatnonzero(np.bincount(lab_full, minlength=n_comp)):
            members = np.flatnonzero(lab == c)
            if len(members) < 4:
                continue
            mine = lab_full == c
            fc = fw[mine] if fw[mine].sum() > 0 else np.ones(int(mine.sum()))
            goal = fc @ full_pos[mine] / fc.sum()
            A = np.vstack([np.ones(len(members)), Vp[members].T])          # (4, p_c)
            r = np.concatenate([[0.0], goal - w[members] @ Vp[members]])
            w[members] += A.T @ np.linalg.lstsq(A @ A.T, r, rcond=None)[0]
        # the parts' weighted centroids of points X (p, 3) are self._averaging @ X
        self._averaging = sp.csr_matrix((w, (lab, np.arange(len(lab)))), shape=(n_comp, len(lab)))
        self._ref_centroids = self._part_centroids(Vp)
        self._translate = T._layout.translate
        # the full part each proxy part follows: the one most of its vertices belong to
        f_lab = full._layout.labels if full._weld is None else full._layout.labels[full._weld.inverse]
        f_of = f_lab[vmap]
        self._full_part = np.zeros(n_comp, np.int64)
        for c in range(n_comp):
            members = f_of[lab == c]
            if len(members):
                self._full_part[c] = np.bincount(members).argmax()
        # a full part that follows its host: the proxy's parts of it follow the proxy's part of the
        # host (the one with most vertices), fitted on the proxy vertices nearest the full host points
        self._attached = []
        if full._placement:
            size = np.bincount(lab, minlength=n_comp)
            full_V = full._mesh.vertices + full._origin
            for at in full._attached:
                hosts = np.flatnonzero(self._full_part == at["host"])
                mine = np.flatnonzero(self._full_part == at["part"])
                if not len(hosts) or not len(mine):
                    continue
                h = int(hosts[np.argmax(size[hosts])])
                hv = np.flatnonzero((lab == h) & used)
                G = _corner_mean(at["fit"], full._mesh.n_vertices).tocoo()    # the full host points
                to = hv[cKDTree(Vp[hv]).query(full_V[G.col])[1]]
                Gp = sp.csr_matrix((G.data, (G.row, to)), shape=(G.shape[0], len(Vp)))
                G_ref = np.asarray(Gp @ Vp)
                for c in mine:
                    if c != h:
                        self._attached.append(dict(part=int(c), host=h, full=at["part"], G=Gp,
                                                   nu0=G_ref.mean(axis=0), G0c=G_ref - G_ref.mean(axis=0)))
        # vertices only degenerate proxy triangles use (quadric clustering leaves a few slivers): no
        # equation holds them, so they would stay at the reference and open their sliver into a
        # spike; they follow the nearest vertex of a real triangle instead
        real = np.zeros(n_comp, bool)
        real[lab[Fp[~degenerate_faces(Vp, Fp), 0]]] = True
        loose = used & ~real[lab]
        self._loose = np.flatnonzero(loose)
        self._loose_lead = np.zeros(0, np.int64)
        if len(self._loose) and real[lab].any():
            held = np.flatnonzero(real[lab])
            self._loose_lead = held[cKDTree(Vp[held]).query(Vp[self._loose])[1]]
        else:
            self._loose = np.zeros(0, np.int64)
        self.build_seconds = time.perf_counter() - t0
        yield Progress("proxy-transfer", steps, steps, f"proxy transfer built in {self.build_seconds:.2f} s")

    @property
    def n_vertices(self) -> int:
        return len(self.vertex_map)

    def _part_centroids(self, X: np.ndarray) -> np.ndarray:
        """The parts' weighted centroids ``(n_parts, 3)`` of the proxy's points ``X (p, 3)``."""
        return np.asarray(self._averaging @ X)

    def displacements(self, source_pose: np.ndarray) -> np.ndarray:
        """The full transfer's anchor displacement ``(n_parts, 3)`` of the full part (or, on a target
        of several parts, the root) each proxy part's centroid follows for ``source_pose (n_s, 3)``
        (zero without the centroid anchor)."""
        full = self.full
        n = len(self._full_part)
        if full.anchor[0] != "centroid":
            return np.zeros((n, 3))
        P = np.asarray(source_pose, np.float64)
        if full._placement:
            return np.repeat(np.asarray(full.part_displacements(P), np.float64)[full._root][None], n, axis=0)
        # one translation: the source surface's mean displacement, scaled (Transfer._displacement's,
        # without copying the pose into the solve's frame first)
        if getattr(self, "_src_weights", None) is None:
            on = full._src_on_surface                       # None: every source vertex counts
            w = np.zeros(len(P))
            w[slice(None) if on is None else on] = 1.0 / (len(P) if on is None else len(on))
            self._src_weights = w
        # one BLAS product (numpy's mean over rows, and a gather, cost 20x more at 1 M), in the axes
        # the full transfer measures the source in
        mean = turn_points(self._src_weights @ P, getattr(full, "_turn", None)) - full._src_origin
        return np.repeat((full._scale * (mean - full._src_centroid))[None], n, axis=0)

    def pose(self, source_pose: np.ndarray, constraint_positions: np.ndarray | None = None) -> np.ndarray:
        """The proxy's vertices ``(p, 3)`` for ``source_pose (n_s, 3)``; ``constraint_positions (c, 3)``
        the full transfer's pins' positions (as for the full :meth:`Transfer.pose`)."""
        P = np.asarray(source_pose, np.float64)
        cp = None
        if len(self._pin_rows):
            if constraint_positions is None:
                pos = self.full.target.vertices[self.full.constraints]
            else:
                pos = np.asarray(constraint_positions, np.float64)
                if pos.shape != (len(self.full.constraints), 3):
                    raise TransferError(f"constraint positions must be ({len(self.full.constraints)}, 3), "
                                        f"got {pos.shape}")
            cp = pos[self._pin_rows] + self._pin_offsets
        if P.shape != self.full.source.vertices.shape:
            raise TransferError(f"source pose has shape {P.shape}, the source reference "
                                f"{self.full.source.vertices.shape}")
        # the sub-transfer's source is the full one's as it measures it (turned into the target's axes)
        X = self.transfer.pose(turn_points(P[self._src_vertices], getattr(self.full, "_turn", None)), cp)
        d = self.displacements(P)
        cen = self._part_centroids(X)
        shift = d + self._ref_centroids - cen
        shift[~self._translate] = 0.0
        if self._attached:
            # the full transfer's parts that follow their host: as there (Transfer._part_shifts)
            D = np.asarray(self.full.part_displacements(P), np.float64)
            for at in self._attached:
                c = at["part"]
                Y = (at["G"] @ X + shift[at["host"]])[None]
                R, nu = _rigid_fit(at["G0c"], Y)
                if self._translate[c]:
                    shift[c] = R[0] @ (self._ref_centroids[c] - at["nu0"] + D[at["full"]]) + nu[0] - cen[c]
        X += shift[self._labels]
        if len(self._loose):
            X[self._loose] = self.vertices[self._loose] + (X[self._loose_lead] - self.vertices[self._loose_lead])
        if cp is not None:          # pins land exactly where asked
            X[self._pin_vertices] = cp
        return X
