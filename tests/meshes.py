"""Small synthetic meshes for tests (pure numpy)."""

from __future__ import annotations

import numpy as np


def grid(nx: int = 8, ny: int = 6, size=(2.0, 1.5)) -> tuple[np.ndarray, np.ndarray]:
    """A flat triangulated grid in the xy plane: ``V ((nx+1)(ny+1), 3)``, ``F (2 nx ny, 3)``."""
    xs = np.linspace(0, size[0], nx + 1)
    ys = np.linspace(0, size[1], ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    idx = np.arange(V.shape[0]).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def cylinder(n_around: int = 16, n_along: int = 12, radius: float = 0.3, length: float = 2.0,
             capped: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A (capped) cylinder along x: a closed genus-0 tube, handy for bends and twists."""
    t = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    xs = np.linspace(0, length, n_along + 1)
    V = np.array([[x, radius * np.cos(a), radius * np.sin(a)] for x in xs for a in t])
    F = []
    for i in range(n_along):
        for j in range(n_around):
            a = i * n_around + j
            b = i * n_around + (j + 1) % n_around
            c = a + n_around
            d = b + n_around
            F += [[a, b, d], [a, d, c]]
    if capped:
        c0 = len(V)
        c1 = c0 + 1
        V = np.vstack([V, [[0, 0, 0], [length, 0, 0]]])
        last = n_along * n_around
        for j in range(n_around):
            F.append([c0, (j + 1) % n_around, j])
            F.append([c1, last + j, last + (j + 1) % n_around])
    return np.asarray(V, float), np.asarray(F, np.int64)


def bend_twist(V: np.ndarray, bend: float = 0.6, twist: float = 0.8, axis_length: float | None = None) -> np.ndarray:
    """Bend about z and twist about x, smoothly along x."""
    L = axis_length or float(np.ptp(V[:, 0])) or 1.0
    x0 = V[:, 0].min()
    s = (V[:, 0] - x0) / L
    th = twist * s
    y = V[:, 1] * np.cos(th) - V[:, 2] * np.sin(th)
    z = V[:, 1] * np.sin(th) + V[:, 2] * np.cos(th)
    phi = bend * s
    r = L / bend if bend else None
    if r is None:
        return np.stack([V[:, 0], y, z], 1)
    xb = x0 + (r - y) * np.sin(phi)
    yb = r - (r - y) * np.cos(phi)
    return np.stack([xb, yb, z], 1)


def rotation(axis, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about ``axis`` by ``angle`` radians."""
    axis = np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
