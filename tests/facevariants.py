"""Expressive variants of the built-in face demo, from the demo's own blendshape rig.

The demo ships its source rig (``source-rig.npz``: the neutral, one delta per
blendshape and their names); a variant is ``neutral + weight * delta`` for
one or several blendshapes, exactly how the demo's animation is made.  Only
the scene files and the rig are used, so the variants follow the demo when
it changes.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from dtviewer.core.meshio import Mesh
from dtviewer.demos import load_demo

#: the expressions the tests use: name -> blendshapes at full weight
EXPRESSIONS: dict[str, dict[str, float]] = {
    "open jaw": {"jaw_open": 1.0},
    "smile": {"smile_L": 1.0, "smile_R": 1.0},
    "raised brows": {"brow_up": 1.0},
}


@lru_cache(maxsize=1)
def scene():
    """The face demo scene (rigged source face, target face, expression poses, markers)."""
    return load_demo("face")


@lru_cache(maxsize=1)
def rig():
    """The demo's source rig (:class:`dtviewer.core.subspace.TargetBasis`-like: ``names``, ``basis``)."""
    from dtviewer.core.subspace import load_target_basis
    from dtviewer.demos import face

    sc = scene()
    return load_target_basis(sc.source_path.parent / face.FILES["rig"], sc.source)


def vertices(expression: str, weight: float = 1.0) -> np.ndarray:
    """The source face's vertices ``(n, 3)`` in ``expression`` (a key of :data:`EXPRESSIONS`) at ``weight``."""
    r = rig()
    V = scene().source.vertices.copy()
    for shape, w in EXPRESSIONS[expression].items():
        V = V + weight * w * r.basis[r.names.index(shape)]
    return V


def expressive(expression: str, weight: float = 1.0) -> Mesh:
    """The source face in ``expression`` at ``weight`` as a mesh."""
    return Mesh(vertices(expression, weight), scene().source.faces, name=f"{expression} x{weight:g}")
