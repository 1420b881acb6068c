"""A METIS-ordered factor, simplicial against supernodal, on one transfer matrix.

The camel subdivided by ``--size`` s (10: 4.4 M triangles, 2.2 M unknowns) onto itself: the
transfer's matrix ``K_ff`` is captured from its set-up (``Transfer.prepare``'s ``factorize``
hook), then factorized ``--rounds`` times each way, alternating which goes first, as
``linalg.Factor(K, ordering="metis", cache=True, supernodal=...)`` does it (the ordering computed
once and kept in the ordering cache, so the first factorization of the run pays for METIS).
For each: the factorization, a one-pose solve (3 columns, twice), the multi-column solve's build
and a 4-pose multi-column solve (12 columns, twice), CPU and wall seconds, and the process's peak.
This measures where ``linalg.ORDERED_SUPERNODAL_FROM`` should be.

    python benchmarks/bench_factor_mode.py --size 10 --rounds 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=10, help="subdivision level s of the camel")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()

    import numpy as np
    from _util import shared_file
    from bench_scale import _peak_gib, _reset_peak
    from meshes import subdivide

    from dtviewer.core import linalg
    from dtviewer.core.meshio import Mesh, load_mesh
    from dtviewer.core.transfer import Transfer

    camel = load_mesh(shared_file("camel-reference.obj"))
    mesh = Mesh(*subdivide(camel.vertices, camel.faces, args.size)) if args.size > 1 else camel
    got = {}

    class Captured(Exception):
        pass

    def capture(K, backend, step):
        got["K"] = K
        raise Captured
        yield step                      # (a generator)

    try:
        for _ in Transfer.prepare(mesh, None, source=mesh, factorize=capture):
            pass
    except Captured:
        pass
    K = got.pop("K")
    n = K.shape[0]
    print(f"{mesh.n_faces:,} triangles, {n:,} unknowns", file=sys.stderr, flush=True)
    rng = np.random.default_rng(0)
    B3, B12 = rng.standard_normal((n, 3)), rng.standard_normal((n, 12))

    def timed(fn):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        return out, time.process_time() - c0, time.perf_counter() - t0

    res: dict[str, dict[str, list]] = {"simplicial": {}, "supernodal": {}}
    for r in range(args.rounds):
        for mode in ("simplicial", "supernodal") if r % 2 == 0 else ("supernodal", "simplicial"):
            rec = res[mode]
            _reset_peak()
            f, c, w = timed(lambda: linalg.Factor(K, "cholmod", ordering="metis", cache=True,
                                                  supernodal=mode == "supernodal"))
            rec.setdefault("factorize", []).append([c, w, f.ordering_source])
            for _ in range(2):
                rec.setdefault("solve_3", []).append(list(timed(lambda: f.solve(B3))[1:]))
            m, c, w = timed(f.multi_solver)
            rec.setdefault("multi_build", []).append([c, w])
            for _ in range(2):
                rec.setdefault("multi_12", []).append(list(timed(lambda: m.solve(B12))[1:]))
            rec.setdefault("peak_gib", []).append(_peak_gib())
            print(f"round {r} {mode}: " + ", ".join(f"{k} {v[-1]}" for k, v in rec.items())
                  + f"; load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)
            del f, m
    print("| CPU / wall seconds (medians) | simplicial | supernodal |\n| --- | --- | --- |")
    for key in ("factorize", "solve_3", "multi_build", "multi_12"):
        cells = []
        for mode in ("simplicial", "supernodal"):
            runs = [v for v in res[mode][key] if key != "factorize" or v[2] == "read"] or res[mode][key]
            cells.append(f"{np.median([v[0] for v in runs]):.2f} / {np.median([v[1] for v in runs]):.2f}")
        print(f"| {key}{' (ordering read)' if key == 'factorize' else ''} | {cells[0]} | {cells[1]} |")
    print(f"| peak | {max(res['simplicial']['peak_gib']):.2f} GiB | {max(res['supernodal']['peak_gib']):.2f} GiB |")
    print(json.dumps({"size": args.size, "unknowns": n, **res}))


if __name__ == "__main__":
    main()
