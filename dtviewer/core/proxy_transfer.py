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
from .transfer import Transfer, TransferError, _centroids, _corner_mean, _fit_reference, _rigid_fits, _turning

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


def _nudged_weights(w: np.ndarray, lab: np.ndarray, n_comp: int, Vp: np.ndarray, lab_full: np.ndarray,
                    fw: np.ndarray, full_pos: np.ndarray) -> np.ndarray:
    """The proxy vertices' weights ``w (p,)`` (each part's summing to 1) nudged, least change, so that
    each part's weighted reference centroid is exactly the weighted mean (weights ``fw``, all alike
    where they sum to 0) of the full vertices ``full_pos`` nearest to it (``lab_full``: their
    proxy part): each part of 4 vertices or more moves its weights by ``A^T (A A^T)^+ r``, ``A``
    the rows ``[1, v]`` of its vertices, ``r`` the change ``[0, goal - w v]``; every part at
    once (sums per part by ``bincount``, the 4 x 4 pseudo-inverses stacked)."""
    p = len(lab)
    members = np.bincount(lab, minlength=n_comp)
    reached = np.bincount(lab_full, minlength=n_comp)
    parts = np.flatnonzero((reached > 0) & (members >= 4))
    if not len(parts):
        return w
    fsum = np.bincount(lab_full, weights=fw, minlength=n_comp)
    plain = fsum <= 0                                               # no weight: the plain mean
    fc = np.where(plain[lab_full], 1.0, fw)
    total = np.bincount(lab_full, weights=fc, minlength=n_comp)
    goal = np.stack([np.bincount(lab_full, weights=fc * full_pos[:, j], minlength=n_comp) for j in range(3)], 1)
    goal /= np.where(total > 0, total, 1.0)[:, None]
    have = np.stack([np.bincount(lab, weights=w * Vp[:, j], minlength=n_comp) for j in range(3)], 1)
    A1 = np.c_[np.ones(p), Vp]                                      # (p, 4): each vertex's [1, v]
    AAt = np.stack([np.stack([np.bincount(lab, weights=A1[:, i] * A1[:, j], minlength=n_comp)
                              for j in range(4)], 1) for i in range(4)], 1)     # (n_comp, 4, 4)
    r = np.c_[np.zeros(n_comp), goal - have]                        # (n_comp, 4)
    sol = np.zeros((n_comp, 4))
    sol[parts] = np.einsum("pij,pj->pi", np.linalg.pinv(AAt[parts], rcond=4 * np.finfo(float).eps), r[parts])
    return w + (A1 * sol[lab]).sum(axis=1)


def _most_common(lab: np.ndarray, other: np.ndarray, n_comp: int) -> np.ndarray:
    """Per part ``(n_comp,)``: the value of ``other`` most of its vertices (``lab``) have, the least
    of equally common ones (0 for a part with no vertex)."""
    out = np.zeros(n_comp, np.int64)
    if not len(lab):
        return out
    n_o = int(other.max()) + 1
    keys, counts = np.unique(lab.astype(np.int64) * n_o + other, return_counts=True)
    part, value = keys // n_o, keys % n_o
    order = np.lexsort((value, -counts, part))
    first = order[np.r_[True, part[order][1:] != part[order][:-1]]]
    out[part[first]] = value[first]
    return out


def _flat_sets(points: np.ndarray, set_of: np.ndarray, n: int) -> np.ndarray:
    """Whether each of the ``n`` point sets (``points (k, 3)``, ``set_of (k,)`` each one's set) is one
    point or on a line, to rounding: a rigid fit to it leaves a turn undetermined."""
    count = np.maximum(np.bincount(set_of, minlength=n), 1)
    mu = np.stack([np.bincount(set_of, points[:, i], n) for i in range(3)], axis=1) / count[:, None]
    q = points - mu[set_of]
    C = np.stack([np.bincount(set_of, q[:, i] * q[:, j], n) for i in range(3) for j in range(3)], axis=1)
    ev = np.linalg.eigvalsh(C.reshape(n, 3, 3))                    # ascending
    return ev[:, 1] <= 1e-12 * ev[:, 2]


def _follow_hosts(full: Transfer, full_part: np.ndarray, lab: np.ndarray, used: np.ndarray, Vp: np.ndarray):
    """The proxy's side of the full transfer's following parts (``full._attached``): each proxy part of
    a full part that follows a host follows the proxy's part of that host (its part with most
    vertices, the first of equal ones), fitted on the proxy vertices (of that part, used by a face)
    nearest the full host points.  One fit per full part (its proxy parts share it), stacked as
    :func:`~dtviewer.core.transfer._rigid_fits` takes them; the proxy parts in the full parts'
    order, with their depth (a part after its host).  None when no proxy part follows."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    n_comp, n_full = len(full_part), len(full._layout.translate)
    size = np.bincount(lab, minlength=n_comp)
    order = np.lexsort((np.arange(n_comp), -size, full_part))
    keep = np.r_[True, full_part[order][1:] != full_part[order][:-1]]
    lead = np.full(n_full, -1, np.int64)
    lead[full_part[order[keep]]] = order[keep]                     # each full part's largest proxy part
    by_full = np.argsort(full_part, kind="stable")
    starts = np.searchsorted(full_part[by_full], np.arange(n_full + 1))
    entries = []                                                    # (proxy host, full part, fit, proxy parts)
    for at in full._attached:
        h = int(lead[at["host"]])
        mine = by_full[starts[at["part"]]: starts[at["part"] + 1]]
        mine = mine[mine != h]
        if h < 0 or not len(mine):
            continue
        entries.append((h, at["part"], at["fit"], mine))
    if not entries:
        return None
    # the full host points (triangle centroids) of every fit, their corners moved to the nearest
    # proxy vertex of the host part: one KD-tree per host part
    fits = [e[2] for e in entries]
    counts = np.array([len(fit) for fit in fits])
    G = _corner_mean(np.concatenate(fits), full._mesh.n_vertices).tocoo()
    host_of_row = np.repeat(np.array([e[0] for e in entries]), counts)[G.row]
    full_V = full._mesh.vertices + full._origin
    to = np.empty(len(G.col), np.int64)
    for h in np.unique(host_of_row):
        rows = np.flatnonzero(host_of_row == h)
        hv = np.flatnonzero((lab == h) & used)
        to[rows] = hv[cKDTree(Vp[hv]).query(full_V[G.col[rows]])[1]]
    set_of = np.repeat(np.arange(len(fits)), counts)
    Gp = sp.csr_matrix((G.data, (G.row, to)), shape=(G.shape[0], len(Vp)))
    points = np.asarray(Gp @ Vp)
    flat = _flat_sets(points, set_of, len(fits))
    if flat.any():
        # a fit whose points the proxy took to one or two of its vertices, or onto a line (a small
        # host's proxy part has a few): its rotation is undetermined (under a rigid turn of the source
        # the part following it turned another way), so it is fitted on the host part's proxy
        # vertices nearest its points' centroid instead
        add_set, add_col = [], []
        for k in np.flatnonzero(flat):
            hv = np.flatnonzero((lab == entries[k][0]) & used)
            near = hv[np.atleast_1d(cKDTree(Vp[hv]).query(points[set_of == k].mean(axis=0), k=min(len(hv), 8))[1])]
            add_set.append(np.full(len(near), k))
            add_col.append(near)
        add_set, add_col = np.concatenate(add_set), np.concatenate(add_col)
        kept = np.flatnonzero(~flat[set_of])
        every = np.concatenate([set_of[kept], add_set])            # the points' sets, kept then added
        order = np.argsort(every, kind="stable")                   # renumbered set by set
        new = np.empty(len(order), np.int64)
        new[order] = np.arange(len(order))
        old_to_new = np.full(len(set_of), -1, np.int64)
        old_to_new[kept] = new[:len(kept)]
        stays = old_to_new[G.row] >= 0
        Gp = sp.csr_matrix((np.r_[G.data[stays], np.ones(len(add_col))],
                            (np.r_[old_to_new[G.row[stays]], new[len(kept):]], np.r_[to[stays], add_col])),
                           shape=(len(order), len(Vp)))
        set_of = every[order]
        counts = np.bincount(set_of, minlength=len(fits))
    ops = dict(G=Gp, starts=np.r_[0, np.cumsum(counts)[:-1]], counts=counts, set_of=set_of)
    _fit_reference(ops, np.asarray(Gp @ Vp))
    parts = np.concatenate([e[3] for e in entries])
    sets = np.repeat(np.arange(len(entries)), [len(e[3]) for e in entries])
    hosts = np.array([e[0] for e in entries])[sets]
    depth = np.zeros(n_comp, np.int64)
    for c, h in zip(parts.tolist(), hosts.tolist()):
        depth[c] = depth[h] + 1
    d = depth[parts]
    return dict(fit=ops, set=sets, parts=parts, hosts=hosts, full=np.array([e[1] for e in entries])[sets],
                nu0=ops["mu0"][sets], levels=[np.flatnonzero(d == lv) for lv in range(1, int(d.max()) + 1)])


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
        # a proxy triangle whose corners are vertices of different full parts (quadric clustering joins
        # a hat to the head under it, an eye to its socket) is drawn but not solved: in the solve it
        # made the two one part, solved and placed as one, unlike the full transfer (a rigid turn of the
        # source: the preview 24 % of the diagonal off the full frame with one such triangle); a vertex
        # only those use follows the nearest solved one
        f_lab = full._layout.labels if full._weld is None else full._layout.labels[full._weld.inverse]
        corner_parts = f_lab[vmap][Fp]
        solved = (corner_parts == corner_parts[:, :1]).all(axis=1)
        if not solved.any():
            solved[:] = True
        Fs = Fp if solved.all() else Fp[solved]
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
        if Fs is not Fp:
            self.pairs = self.pairs[solved[self.pairs[:, 1]]]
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
        in_solve = np.cumsum(solved) - 1                            # a proxy triangle's index in Fs
        self.transfer = yield from Transfer.prepare(
            Mesh(Vp, Fs, name="proxy"), np.stack([s_pairs.ravel(), in_solve[self.pairs[:, 1]]], axis=1),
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
        used[Fs.ravel()] = True                                     # nearest proxy vertex a face uses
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
        w = _nudged_weights(w, lab, n_comp, Vp, lab[near], fw, full_pos)
        # the parts' weighted centroids of points X (p, 3) are self._averaging @ X
        self._averaging = sp.csr_matrix((w, (lab, np.arange(len(lab)))), shape=(n_comp, len(lab)))
        self._ref_centroids = self._part_centroids(Vp)
        self._translate = T._layout.translate
        # the full part each proxy part follows: the one most of its vertices belong to
        self._full_part = _most_common(lab, f_lab[vmap], n_comp)
        # a full part that follows its host: the proxy's parts of it follow the proxy's part of the
        # host (the one with most vertices), fitted on the proxy vertices nearest the full host points
        self._follow = _follow_hosts(full, self._full_part, lab, used, Vp) if full._placement else None
        # a full part the map does not reach that the full transfer turns with its host: its proxy
        # parts are turned so here (Transfer._part_shifts), not by the proxy's own transfer
        if T._follow is not None:
            T._follow = dict(T._follow, turn=None)
        f = self._follow
        full_turn = None if full._follow is None else full._follow["turn"]
        if f is not None:
            turns = np.zeros(len(f["parts"]), bool)
            if full_turn is not None:
                turns = (full_turn["of"][f["full"]] >= 0) & self._translate[f["parts"]]
            f["turn"] = _turning(f["parts"], f["hosts"], turns, lab, n_comp)
        # vertices only degenerate proxy triangles use (quadric clustering leaves a few slivers): no
        # equation holds them, so they would stay at the reference and open their sliver into a
        # spike; they follow the nearest vertex of a real triangle instead
        real = np.zeros(n_comp, bool)
        real[lab[Fs[~degenerate_faces(Vp, Fs), 0]]] = True
        loose = used & ~real[lab]
        if Fs is not Fp:                                            # only on triangles not solved
            drawn = np.zeros(len(Vp), bool)
            drawn[Fp.ravel()] = True
            loose |= drawn & ~used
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

    def displacements(self, source_pose: np.ndarray, _parts: np.ndarray | None = None) -> np.ndarray:
        """The full transfer's anchor displacement ``(n_parts, 3)`` of the full part (or, on a target
        of several parts, the root) each proxy part's centroid follows for ``source_pose (n_s, 3)``
        (zero without the centroid anchor).  ``_parts``: the full transfer's
        :meth:`~dtviewer.core.transfer.Transfer.part_displacements` of the pose when known."""
        full = self.full
        n = len(self._full_part)
        if full.anchor[0] != "centroid":
            return np.zeros((n, 3))
        P = np.asarray(source_pose, np.float64)
        if full._placement:
            D = full.part_displacements(P) if _parts is None else _parts
            return np.repeat(np.asarray(D, np.float64)[full._root][None], n, axis=0)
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
        f = self._follow
        D = np.asarray(self.full.part_displacements(P), np.float64) if f is not None else None
        d = self.displacements(P, D)
        cen = self._part_centroids(X)
        shift = d + self._ref_centroids - cen
        shift[~self._translate] = 0.0
        if f is not None:
            # the full transfer's parts that follow their host: as there (Transfer._part_shifts), all
            # fits at once (the host's shift, a translation, only moves a fit's centroid), then the
            # shifts host before part, depth by depth
            R, nu = _rigid_fits(f["fit"], X, 1)
            R, nu = R[f["set"], 0], nu[f["set"], 0]
            c = f["parts"]
            v = self._ref_centroids[c] - f["nu0"] + D[f["full"]]
            own = np.einsum("pij,pj->pi", R, v) + nu - cen[c]
            tn = f["turn"]
            for lv in f["levels"]:
                lv = lv[self._translate[c[lv]]]
                shift[c[lv]] = own[lv] + shift[f["hosts"][lv]]
                on = lv[tn["host_turns"][lv]] if tn is not None else lv[:0]
                if len(on):             # on a turned host: carried by its turn too (as there)
                    h = f["hosts"][on]
                    Gh = R[tn["turning"][tn["of"][h]]]
                    a = np.einsum("pij,pj->pi", R[on], v[on]) + nu[on] - cen[h]
                    shift[c[on]] = np.einsum("pij,pj->pi", Gh, a) + cen[h] + shift[h] - cen[c[on]]
                    R[on] = Gh @ R[on]
            if tn is not None:          # the parts the map does not reach turned about their centroids
                vs, cv = tn["vertices"], cen[tn["parts"]][tn["index"]]
                X[vs] = np.einsum("vij,vj->vi", R[tn["turning"]][tn["index"]], X[vs] - cv) + cv
        X += np.take(shift, self._labels, axis=0)
        if len(self._loose):
            X[self._loose] = self.vertices[self._loose] + (X[self._loose_lead] - self.vertices[self._loose_lead])
        if cp is not None:          # pins land exactly where asked
            X[self._pin_vertices] = cp
        return X
