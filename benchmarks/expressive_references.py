"""Must the source and target both start neutral?  Measured on the face demo.

For each case, the demo's 32-frame animation (made on the neutral source face)
is transferred onto the target with the references of that case, the
correspondence computed from those references and the demo's markers, as a
user would; every frame is compared with the transfer between the two neutral
references (the correct result).  The error is the distance per target vertex,
in per cent of the target's bounding-box diagonal: the mean over vertices and
frames, and the largest.  The check's verdict is printed for each case,
without and with the animation as source poses.

- source expressive: the source reference is the neutral face plus a
  blendshape of the demo's rig (open jaw, smile = both smile shapes, raised
  brows) at half or full weight; the target is neutral;
- target expressive: the target reference is the neutral target plus the same
  expression transferred onto it (the rig built by deformation transfer from
  the neutral pair, the paper's Figure 7); the source is neutral;
- both: the source and the target in the same expression.

    python benchmarks/expressive_references.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _util import machine  # noqa: E402  (also puts tests/ on the path)
from dtviewer.core.check import check_neutral  # noqa: E402
from dtviewer.core.correspondence import correspond  # noqa: E402
from dtviewer.core.meshio import Mesh, bbox_diagonal  # noqa: E402
from dtviewer.core.subspace import build_target_rig  # noqa: E402
from dtviewer.core.transfer import Transfer  # noqa: E402

import facevariants as fv  # noqa: E402


def transfer_all(source: Mesh, target: Mesh, markers, poses: np.ndarray) -> np.ndarray:
    corr = correspond(source, target, markers)
    T = Transfer(target, corr.pairs, source=source)
    return np.stack([T.pose(P) for P in poses])


def verdict(r) -> str:
    rest = ""
    if r.rest_pose is not None:
        rest = f"; rest severity {r.rest_pose['severity']:.2f}"
    if r.comparable:
        return "comparable" + rest
    extra = ""
    if r.best_source_pose is not None and r.best_source_pose["clearly_better"]:
        extra = f", names {r.best_source_pose['name']}"
    if "rest" in r.reasons and r.rest_pose["closest_pose"]["at_rest"]:
        extra += f", at rest: {r.rest_pose['closest_pose']['name']}"
    return f"NOT comparable ({'+'.join(r.reasons)}{extra}{rest})"


def main() -> None:
    sc = fv.scene()
    poses = sc.poses.vertices
    src, tgt, markers = sc.source, sc.target, sc.markers
    print(f"machine: {machine()}")
    t0 = time.perf_counter()
    baseline = transfer_all(src, tgt, markers, poses)
    diag = bbox_diagonal(tgt.vertices)
    # the target's expressions: the demo's source rig transferred onto the neutral target
    corr = correspond(src, tgt, markers)
    target_rig = build_target_rig(src, fv.rig(), tgt, corr.pairs)

    def target_in(expression: str, weight: float) -> Mesh:
        V = tgt.vertices.copy()
        for shape, w in fv.EXPRESSIONS[expression].items():
            V = V + weight * w * target_rig.basis[target_rig.names.index(shape)]
        return Mesh(V, tgt.faces, name=f"target {expression} x{weight:g}")

    print("case                          | error mean / max (% of target diagonal) | check without poses | "
          "check with the animation as poses")
    r0, rp = check_neutral(src, tgt, markers), check_neutral(src, tgt, markers, poses=sc.poses)
    print(f"{'both neutral':29s} | {0.0:5.2f} / {0.0:5.2f}                           | {verdict(r0):19s} | {verdict(rp)}")
    for case in ("source", "target", "both"):
        for expression in fv.EXPRESSIONS:
            for weight in (0.5, 1.0):
                s = fv.expressive(expression, weight) if case in ("source", "both") else src
                t = target_in(expression, weight) if case in ("target", "both") else tgt
                out = transfer_all(s, t, markers, poses)
                err = 100 * np.linalg.norm(out - baseline, axis=2) / diag
                a = check_neutral(s, t, markers)
                b = check_neutral(s, t, markers, poses=sc.poses)
                label = f"{case}: {expression} x{weight:g}"
                print(f"{label:29s} | {err.mean():5.2f} / {err.max():5.2f}                           "
                      f"| {verdict(a):19s} | {verdict(b)}", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
