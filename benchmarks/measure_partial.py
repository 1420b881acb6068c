"""Accuracy of the ways to treat target triangles a partial map does not reach.

The known-answer pair (tests/partial_head.py): a face mask cut from a closed
head-like surface is the source, the whole head the target; poses (a raised
brow, an opened jaw, a smile) are smooth fields of the head's surface, so the
posed whole head is the answer.  Four cases:

- ``same``: the target is the head the mask was cut from, the map the mask's
  own triangles;
- ``remeshed``: the target is another triangulation of the same surface (four
  times the triangles, rotated icosphere), the map from
  :func:`dtviewer.core.correspondence.triangle_map` with the default 5 % threshold;
- ``... crossing``: the same, but the poses' fields reach across the mask's
  border into the head (as a real mask's border moves); outside the mask only a
  smooth continuation can be expected there, so the figures that matter are the
  matched part's and the border band's.

Variants: ``w_u = 0`` (the system before partial maps: no equation for
unmatched triangles, whole-mesh centroid placement), the identity term at
several weights (the default), a smoothness term (an unmatched triangle's
gradient equals its edge neighbours', several weights; it couples fourth
vertices of neighbours, so it is solved here on the full vertices + fourth
vertices system) and pins (every vertex no matched triangle uses held at its
reference position), and the identity term plus a soft hold of those vertices at their reference ("rest",
decay lengths 5-20 % of the diagonal).  All
but ``w_u = 0`` place the matched part by the same rule (the matched parts'
median, see dtviewer.core.transfer).

Errors are vertex distances to the answer in % of the head's bounding-box
diagonal: ``inner`` matched vertices 3 or more edges from the border, ``band``
vertices within 2 edges of it (both sides), ``outer`` unmatched vertices 3 or
more edges away; mean over vertices and poses, ``max`` the worst vertex;
``grad band`` / ``grad max``: ``||T_t(x) - T_t(answer)||_F`` over the band's
triangles, the mean and the worst (a seam shows there).  The last lines are
the README's table.

    python benchmarks/measure_partial.py
"""

from __future__ import annotations

import argparse

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import _util  # noqa: F401  (puts tests/ on the path)
from dtviewer.core.correspondence import edge_adjacent_pairs, triangle_map
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import Transfer, assemble, rhs_from_gradients
import partial_head as ph

IDENTITY_WEIGHTS = (0.001, 0.01, 0.1, 1.0, 10.0)
SMOOTH_WEIGHTS = (0.1, 1.0, 10.0)
REST_LENGTHS = (0.05, 0.1, 0.2)     # decay lengths of the soft hold, fractions of the diagonal


def case(remeshed: bool, crossing: bool, moving: bool = False):
    """``(source (V, F), target (V, F), pairs, poses [(source pose, answer)])``; ``moving``: the
    poses translated (a tracked face that moves: the whole head follows)."""
    V, F, D = ph.head(4)
    keep = ph.mask_faces(F, D)
    Vm, Fm, idx = ph.cut(V, F, keep)
    if remeshed:
        Vt, Ft, Dt = ph.head(5, rotation=ph._rotation([0.3, 1.0, 0.2], 0.5))
        pairs = triangle_map(Vm, Fm, Vt, Ft, 0.05 * bbox_diagonal(Vt))
    else:
        Vt, Ft, Dt = V, F, D
        pairs = np.stack([np.arange(len(Fm)), np.flatnonzero(keep)], 1)
    reach = dict(inner=0.0, outer=0.45) if crossing else {}
    poses = []
    move = np.array([0.0, 0.03, 0.05]) * bbox_diagonal(Vt) if moving else np.zeros(3)
    for name in ph.POSES:
        poses.append((ph.pose(V, D, name, **reach)[idx] + move, ph.pose(Vt, Dt, name, **reach) + move))
    return (Vm, Fm), (Vt, Ft), pairs, poses


def place_like(T: Transfer, X: np.ndarray, P: np.ndarray, movable: np.ndarray) -> np.ndarray:
    """Translate ``X[movable]`` so the median over the pairs of the target centroid displacement is
    ``T.displacement(P)`` (the rule ``T`` uses for a partly matched target)."""
    tf = T.target.faces[T.pairs[T._placement_sample(), 1]]
    ref = T.target.vertices
    moved = np.median(X[tf].mean(axis=1) - ref[tf].mean(axis=1), axis=0)
    out = X.copy()
    out[movable] += T.displacement(P) - moved
    return out


class Smooth:
    """Pairs' rows plus ``w_s ||T_t - T_t'||^2`` over edge-adjacent (t, t') with an unmatched one,
    on the full vertices + fourth vertices system (one vertex held, then placed)."""

    def __init__(self, source, target, pairs, weight: float) -> None:
        V, F = target
        self.T = Transfer(target, pairs, source=source, unmatched_weight=1.0)   # for gradients, placement
        n, m = len(V), len(F)
        Av, A4 = assemble(V, F, pairs)
        matched = np.zeros(m, bool)
        matched[pairs[:, 1]] = True
        adj = edge_adjacent_pairs(F)
        adj = adj[~(matched[adj[:, 0]] & matched[adj[:, 1]])]
        Ba, Ba4 = assemble(V, F, np.stack([adj[:, 0], adj[:, 0]], 1))
        Bb, Bb4 = assemble(V, F, np.stack([adj[:, 1], adj[:, 1]], 1))
        w = np.sqrt(weight)
        A = sp.vstack([sp.hstack([Av, A4]), w * sp.hstack([Ba - Bb, Ba4 - Bb4])]).tocsr()
        self.A, self.pairs, self.n = A, pairs, n
        K = (A.T @ A).tocsr()
        used = np.asarray(abs(K).sum(axis=1)).ravel() > 0
        self.keep = np.flatnonzero(used)[1:]          # hold the first used unknown (a vertex)
        self.held = np.flatnonzero(used)[0]
        self.lu = spla.splu(K[self.keep][:, self.keep].tocsc())
        self.K = K
        self.ref = V

    def pose(self, P: np.ndarray) -> np.ndarray:
        C = rhs_from_gradients(self.T.gradients(P), self.pairs)
        C = np.vstack([C, np.zeros((self.A.shape[0] - len(C), 3))])
        rhs = self.A.T @ C
        x0 = self.ref[self.held]
        b = rhs[self.keep] - self.K[self.keep][:, [self.held]] @ x0[None]
        X = np.zeros((self.A.shape[1], 3))
        X[self.held] = x0
        X[self.keep] = self.lu.solve(b)
        X = X[: self.n]
        return place_like(self.T, X, P, np.ones(self.n, bool))


class Rest:
    """The identity term plus ``w_r ||x_v - x_v^ref||^2`` on the vertices no matched triangle uses
    (a soft hold at the reference, decay length ``length``: w_r = 1 / (2 length^2)), then the whole
    mesh translated by the placement rule; full system, solved directly."""

    def __init__(self, source, target, pairs, length: float, unmatched_weight: float = 0.1) -> None:
        V, F = target
        self.T = Transfer(target, pairs, source=source, unmatched_weight=unmatched_weight)
        A, _ = self.T.full_system()
        n = len(V)
        in_matched = np.zeros(n, bool)
        in_matched[F[self.T.pairs[:, 1]].ravel()] = True
        held = np.flatnonzero(~in_matched & np.isin(np.arange(n), F))
        w = np.sqrt(0.5) / length
        Pm = sp.csr_matrix((np.full(len(held), w), (np.arange(len(held)), held)), shape=(len(held), A.shape[1]))
        self.A = sp.vstack([A, Pm]).tocsr()
        self.c_rest = w * V[held]
        K = (self.A.T @ self.A).tocsc()
        used = np.asarray(abs(K).sum(axis=1)).ravel() > 0
        self.keep = np.flatnonzero(used)
        self.lu = spla.splu(K[self.keep][:, self.keep].tocsc())
        self.n = n

    def pose(self, P: np.ndarray) -> np.ndarray:
        C = np.vstack([self.T.full_rhs(self.T.gradients(P)), self.c_rest])
        X = np.zeros((self.A.shape[1], 3))
        X[self.keep] = self.lu.solve((self.A.T @ C)[self.keep])
        return place_like(self.T, X[: self.n], P, np.ones(self.n, bool))


def variants(source, target, pairs):
    V, F = target
    out = [("w_u = 0 (before)", Transfer(target, pairs, source=source, unmatched_weight=0.0).pose)]
    for w in IDENTITY_WEIGHTS:
        out.append((f"identity w_u = {w:g}", Transfer(target, pairs, source=source, unmatched_weight=w).pose))
    for w in SMOOTH_WEIGHTS:
        out.append((f"smoothness w = {w:g}", Smooth(source, target, pairs, w).pose))
    matched = np.zeros(len(F), bool)
    matched[pairs[:, 1]] = True
    in_matched = np.zeros(len(V), bool)
    in_matched[F[matched].ravel()] = True
    pins = np.flatnonzero(~in_matched & np.isin(np.arange(len(V)), F))
    Tp = Transfer(target, pairs, source=source, unmatched_weight=0.0, constraints=pins)
    Tr = Transfer(target, pairs, source=source, unmatched_weight=1.0)

    def pinned(P):      # the pins stay; the matched part is placed like the others
        return place_like(Tr, Tp.pose(P), P, in_matched)

    out.append(("pins", pinned))
    diag = bbox_diagonal(V)
    for frac in REST_LENGTHS:
        out.append((f"identity + rest {frac:g}", Rest(source, target, pairs, frac * diag).pose))
    return out, matched


def groups(F, matched, n):
    """Vertex groups (inner, band, outer) and the band's triangles (all three vertices in the band)."""
    border = ph.border_vertices(F, matched)
    hops = ph.ring_distance(F, border, n)
    in_matched = np.zeros(n, bool)
    in_matched[F[matched].ravel()] = True
    g = {"inner": in_matched & (hops >= 3), "band": hops <= 2, "outer": ~in_matched & (hops >= 3)}
    return g, np.flatnonzero((hops[F] <= 2).all(axis=1))


def gradient_error(V, F, X, answer, faces):
    """``||T_t(X) - T_t(answer)||_F (len(faces),)``: how far each triangle's deformation is from the answer's."""
    from dtviewer.core.gradients import deformation_gradients

    f = F[faces]
    return np.linalg.norm(deformation_gradients(V, X, f) - deformation_gradients(V, answer, f), axis=(1, 2))


CASES = (("same", False, False, False), ("same, crossing", False, True, False),
         ("remeshed", True, False, False), ("remeshed, crossing", True, True, False),
         ("same, moving", False, False, True))


def measure(title: str, remeshed: bool, crossing: bool, moving: bool) -> dict[str, dict]:
    """``{variant: {"inner", "band", "outer", "max", "grad_band", "grad_max"}}`` for one case (printed)."""
    source, target, pairs, poses = case(remeshed, crossing, moving)
    V, F = target
    diag = bbox_diagonal(V)
    vs, matched = variants(source, target, pairs)
    g, band_faces = groups(F, matched, len(V))
    print(f"\n{title}: target {len(V)} vertices, {len(F)} triangles, {matched.mean():.1%} matched; "
          f"poses move vertices up to {max(np.abs(a - V).max() for _, a in poses) / diag:.1%} of the diagonal")
    print(f"  {'variant':24s} {'inner':>8s} {'band':>8s} {'outer':>8s} {'max':>8s} {'band/inner':>10s}"
          f" {'grad band':>10s} {'grad max':>9s}")
    out = {}
    for label, fn in vs:
        X = [fn(P) for P, _ in poses]
        errs = np.stack([np.linalg.norm(x - a, axis=1) / diag * 100 for x, (_, a) in zip(X, poses)])
        ge = np.concatenate([gradient_error(V, F, x, a, band_faces) for x, (_, a) in zip(X, poses)])
        m = {k: float(errs[:, sel].mean()) for k, sel in g.items()}
        m.update(max=float(errs.max()), grad_band=float(ge.mean()), grad_max=float(ge.max()))
        ratio = m["band"] / m["inner"] if m["inner"] > 1e-9 else float("nan")
        print(f"  {label:24s} {m['inner']:8.4f} {m['band']:8.4f} {m['outer']:8.4f} {m['max']:8.4f} "
              f"{ratio:10.2f} {m['grad_band']:10.4f} {m['grad_max']:9.4f}")
        out[label] = m
    return out


def markdown(results: dict[str, dict[str, dict]]) -> str:
    """The README's table: per case, the figures that decide it."""
    cols = [("same", ("max",)), ("remeshed", ("inner", "band", "outer")),
            ("same, crossing", ("inner", "band", "outer", "grad_max")),
            ("remeshed, crossing", ("inner", "band", "outer", "grad_max")),
            ("same, moving", ("max",))]
    cols = [(c, keys) for c, keys in cols if c in results]
    head = "| variant | " + " | ".join(f"{c}: {' / '.join(k.replace('_', ' ') for k in keys)}" for c, keys in cols) + " |"
    lines = [head, "| --- " * (len(cols) + 1) + "|"]
    for label in next(iter(results.values())):
        cells = [" / ".join(f"{results[c][label][k]:.3f}" for k in keys) for c, keys in cols]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=[c[0] for c in CASES], help="cases to run (by title)")
    args = parser.parse_args()
    results = {title: measure(title, *flags) for title, *flags in CASES if title in args.cases}
    print("\n" + markdown(results))


if __name__ == "__main__":
    main()
