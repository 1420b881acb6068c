"""Bent-limb variants of the built-in creature demo (a pony and a camel), for the neutral-pose check tests.

The demo's 27 preset markers are too sparse to resolve one limb segment (a
neighbourhood of the check then spans half the animal), so :func:`markers`
places more landmarks the way the demo does (a ray from a point on a skeleton
primitive's axis, marched to the implicit surface of each animal, snapped to
the nearest vertex): several along every leg segment, the neck, head, tail
and body, on both animals.  :func:`bend` poses the pony by the
demo's own linear blend skinning (its bones and weights).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh
from dtviewer.demos import creature, load_demo

#: bent variants at full weight: joint -> (axis, degrees), the demo's bone names
BENDS: dict[str, dict[str, tuple[str, float]]] = {
    "front knee": {"fl_lower": ("z", -70.0)},
    "hind leg": {"hl_upper": ("z", 45.0), "hl_lower": ("z", -50.0)},
    "front leg forward": {"fr_upper": ("z", 50.0)},
    "neck down": {"neck": ("z", -45.0)},
    "head turned": {"head": ("y", 50.0)},
}


@lru_cache(maxsize=1)
def scene():
    """The creature demo scene (pony source, camel target)."""
    return load_demo("creature")


_AXES = {"+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
         "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0)}


def _directions(prim) -> dict[str, np.ndarray]:
    """The coordinate directions made perpendicular to a primitive's axis (those not along it), by name."""
    axis = prim.axis()
    out = {}
    for name, d in _AXES.items():
        d = np.asarray(d)
        d = d - (d @ axis) * axis
        if np.linalg.norm(d) > 0.5:
            out[name] = d / np.linalg.norm(d)
    return out


def landmark_points(animal) -> dict[str, np.ndarray]:
    """Named surface points of an animal: rays from points along each primitive's axis, marched to
    the implicit surface (the demo's :func:`~dtviewer.demos.creature.surface_point`)."""
    out = {}
    for prim in animal.prims:
        if prim.name.startswith("ear"):
            continue
        ts = (0.25, 0.75) if prim.kind == "capsule" else (0.2, 0.5, 0.8)
        for t in ts:
            for label, d in _directions(prim).items():
                try:
                    out[f"{prim.name} {t:g} {label}"] = creature.surface_point(animal, prim.axis_point(t), d,
                                                                               samples=48)
                except ValueError:
                    continue
    return out


@lru_cache(maxsize=1)
def markers() -> Markers:
    """Landmark markers pony -> camel, one per named point found on both animals (distinct vertices)."""
    sc = scene()
    pairs, names, used_s, used_t = [], [], set(), set()
    src = landmark_points(creature.pony())
    tgt = landmark_points(creature.camel())
    for name, p in src.items():
        if name not in tgt:
            continue
        s = int(np.argmin(np.linalg.norm(sc.source.vertices - p, axis=1)))
        t = int(np.argmin(np.linalg.norm(sc.target.vertices - tgt[name], axis=1)))
        if s in used_s or t in used_t:
            continue
        used_s.add(s)
        used_t.add(t)
        pairs.append((s, t))
        names.append(name)
    return Markers(np.asarray(pairs, np.int64), names)


@lru_cache(maxsize=1)
def _skin():
    sc = scene()
    return creature.skin_weights(creature.pony(), sc.source.vertices, sc.source.faces)


def bend(angles: dict[str, tuple[str, float]], weight: float = 1.0) -> np.ndarray:
    """The pony's vertices ``(n, 3)`` with its joints turned by ``weight`` times ``angles``."""
    sc = scene()
    names, W = _skin()
    world = creature.pose_transforms(creature.pony(), {k: (a, weight * d) for k, (a, d) in angles.items()})
    return creature.skin(sc.source.vertices, names, W, world)


def bent_pony(name: str, weight: float = 1.0) -> Mesh:
    """The pony in bent variant ``name`` of :data:`BENDS` at ``weight``."""
    sc = scene()
    return Mesh(bend(BENDS[name], weight), sc.source.faces, name=f"pony {name} x{weight:g}")
