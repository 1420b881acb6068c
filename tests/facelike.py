"""A synthetic face-like head with a hinged jaw, for the neutral-pose check tests.

The head is a UV sphere stretched into an egg (taller than wide, deeper at
the front), with a mouth slit: a band of faces is removed at the front so the
lips are separate surfaces, like a real face mesh.  The jaw is the part below
the mouth and in front of the hinge; :func:`open_jaw` rotates it about the
hinge axis (the x axis through the "ear" point), blending to the rest of the
head over a short band so the mesh stays smooth.

Axes: x to the side, y up, z forward (the nose points +z).
"""

from __future__ import annotations

import numpy as np

#: the hinge: x axis through this point (near the ears, at mouth height)
HINGE = np.array([0.0, -0.25, -0.1])
#: the mouth line height
MOUTH_Y = -0.3


def head(n_lat: int = 36, n_lon: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """The closed-mouth head: ``V (n, 3)``, ``F (m, 3)`` (mouth slit open by zero width).

    The slit is a row of removed faces at ``y ~ MOUTH_Y`` on the front, so
    the upper and lower lips are separate boundaries.
    """
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat + 1)[1:-1]
    lon = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    La, Lo = np.meshgrid(lat, lon, indexing="ij")
    x = 0.8 * np.cos(La) * np.sin(Lo)
    y = 1.1 * np.sin(La)
    z = np.cos(La) * np.cos(Lo)
    z = np.where(z > 0, 1.15 * z, z)  # a deeper face than back of the head
    V = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    south = len(V)
    north = south + 1
    V = np.vstack([V, [[0, -1.1, 0], [0, 1.1, 0]]])
    idx = np.arange(len(lat) * n_lon).reshape(len(lat), n_lon)
    F = []
    mouth_row = int(np.argmin(np.abs(1.1 * np.sin(lat) - MOUTH_Y)))
    for i in range(len(lat) - 1):
        for j in range(n_lon):
            a, b = idx[i, j], idx[i, (j + 1) % n_lon]
            c, d = idx[i + 1, j], idx[i + 1, (j + 1) % n_lon]
            front = abs(np.sin(lon[j] + np.pi / n_lon)) < 0.45 and np.cos(lon[j] + np.pi / n_lon) > 0
            if i == mouth_row and front:
                continue  # the mouth slit
            F += [[a, b, d], [a, d, c]]
    for j in range(n_lon):
        F.append([south, idx[0, (j + 1) % n_lon], idx[0, j]])
        F.append([north, idx[-1, j], idx[-1, (j + 1) % n_lon]])
    return V, np.asarray(F, np.int64)


def jaw_weight(V: np.ndarray) -> np.ndarray:
    """Weight ``(n,)`` in [0, 1] of each vertex's membership in the jaw (1 = rigidly in the jaw)."""
    def ramp(t, lo, hi):
        return np.clip((t - lo) / (hi - lo), 0.0, 1.0)

    below = ramp(-V[:, 1], -MOUTH_Y - 0.02, -MOUTH_Y + 0.02)   # below the mouth line
    front = ramp(V[:, 2], HINGE[2] - 0.05, HINGE[2] + 0.1)      # in front of the hinge
    return below * front


def open_jaw(V: np.ndarray, degrees: float) -> np.ndarray:
    """The head ``V (n, 3)`` with its jaw opened by ``degrees`` about the hinge (x axis)."""
    w = jaw_weight(V)
    a = np.radians(degrees) * w
    p = V - HINGE
    c, s = np.cos(a), np.sin(a)
    # rotate about +x by -a: the chin goes down and back
    y = c * p[:, 1] - s * p[:, 2]
    z = s * p[:, 1] + c * p[:, 2]
    return np.stack([V[:, 0], y, z], axis=1) + HINGE


def jaw_vertices(V: np.ndarray) -> np.ndarray:
    """Indices of the vertices fully in the jaw (weight 1)."""
    return np.flatnonzero(jaw_weight(V) >= 1.0)


def spread_markers(V: np.ndarray, k: int = 80, seed: int = 0) -> np.ndarray:
    """A farthest-point spread of ``k`` vertex indices."""
    from dtviewer.core.check import farthest_point_sample

    return farthest_point_sample(V, k, start=seed)
