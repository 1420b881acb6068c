"""Render the README's partial-map picture (resources/partial-map-face.png) off screen.

    python resources/make_partial_figure.py [--frame 5] [-o resources/partial-map-face.png]

The face demo: the source face mask drives the whole target head; left, the
head with the part the correspondence does not reach in magenta; middle, a
jaw-open frame transferred with ``unmatched_weight=0`` (the system before:
no equation for those triangles, the border tears); right, the same frame
with the default identity term.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))   # run from a checkout without installing


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", type=int, default=5, help="the face demo's frame (default 5: jaw open)")
    parser.add_argument("-o", "--output", type=Path, default=HERE / "partial-map-face.png")
    args = parser.parse_args(argv)

    import numpy as np
    import pyvista as pv

    from dtviewer.core.correspondence import correspond
    from dtviewer.core.transfer import UNMATCHED_WEIGHT, Transfer
    from dtviewer.demos import load_demo

    scene = load_demo("face")
    head = scene.target
    corr = correspond(scene.source, head, scene.markers)
    P = scene.poses.vertices[args.frame]
    before = Transfer(head, corr.pairs, source=scene.source, unmatched_weight=0.0).pose(P)
    after = Transfer(head, corr.pairs, source=scene.source).pose(P)
    unmatched = np.zeros(head.n_faces)
    unmatched[Transfer(head, corr.pairs, source=scene.source).unmatched] = 1.0

    faces = np.hstack([np.full((head.n_faces, 1), 3), head.faces]).ravel()
    panels = [(head.vertices, "target head: unmatched part in magenta", unmatched),
              (before, f"frame {args.frame}, unmatched_weight=0 (before)", None),
              (after, f"frame {args.frame}, unmatched_weight={UNMATCHED_WEIGHT:g} (default)", None)]
    pl = pv.Plotter(off_screen=True, window_size=(1500, 560), shape=(1, 3), border=False)
    for i, (X, title, scalars) in enumerate(panels):
        pl.subplot(0, i)
        mesh = pv.PolyData(np.asarray(X), faces)
        if scalars is None:
            pl.add_mesh(mesh, color="#d9d4cc", smooth_shading=True)
        else:
            mesh.cell_data["unmatched"] = scalars
            pl.add_mesh(mesh, scalars="unmatched", cmap=["#d9d4cc", "#d13fd1"], show_scalar_bar=False,
                        smooth_shading=True)
        pl.add_text(title, font_size=9, color="black")
        pl.camera_position = [(6.2, -2.9, 6.4), (0.0, -0.55, 0.0), (0.0, 1.0, 0.0)]
    pl.set_background("white")
    pl.screenshot(str(args.output))
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
