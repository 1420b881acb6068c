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


def subdivide(V: np.ndarray, F: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Cut every triangle into ``s * s`` similar triangles (flat: the surface does not change).

    The original vertices keep their indices (so marker pairs stay valid); each edge gets ``s - 1``
    new vertices shared by its two faces, each face ``(s - 1)(s - 2) / 2`` interior ones.
    Returns ``V' (n', 3)``, ``F' (s^2 m, 3)`` with the orientation of ``F``.  ``s = 2, 4, 8`` take
    the camel's 43,814 triangles to 175 k, 700 k and 2.8 M; ``s = 5`` gives about a million.
    """
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    n, m = len(V), len(F)
    if s < 1:
        raise ValueError("s must be >= 1")
    if s == 1:
        return V.copy(), F.copy()
    # unique edges, each with s - 1 points ordered from its lower to its higher vertex
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])          # (3m, 2) face edge k
    lo, hi = e.min(axis=1), e.max(axis=1)
    key = lo * n + hi
    uniq, edge_of = np.unique(key, return_inverse=True)
    ne = len(uniq)
    elo, ehi = uniq // n, uniq % n
    t = np.arange(1, s) / s                                                 # (s-1,)
    edge_pts = V[elo][:, None] * (1 - t)[None, :, None] + V[ehi][:, None] * t[None, :, None]
    edge_base = n + edge_of.reshape(3, m).T * (s - 1)                      # (m, 3) first point id
    forward = (e[:, 0] < e[:, 1]).reshape(3, m).T                            # (m, 3): lo -> hi order
    # interior points of each face, barycentric (i, j) with i, j >= 1, i + j <= s - 1
    ii, jj = np.meshgrid(np.arange(s + 1), np.arange(s + 1), indexing="ij")
    inner = (ii >= 1) & (jj >= 1) & (ii + jj <= s - 1)
    ni = int(inner.sum())
    face_base = n + ne * (s - 1) + np.arange(m) * ni
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    ui, uj = ii[inner] / s, jj[inner] / s
    inner_pts = (a[:, None] * (1 - ui - uj)[None, :, None] + b[:, None] * ui[None, :, None]
                 + c[:, None] * uj[None, :, None])
    # vertex id of lattice point (i, j) (weight i on corner 1, j on corner 2) for every face
    ids = np.full((m, s + 1, s + 1), -1, np.int64)
    ids[:, 0, 0], ids[:, s, 0], ids[:, 0, s] = F[:, 0], F[:, 1], F[:, 2]
    k = np.arange(1, s)

    def along(edge: int, step: np.ndarray) -> np.ndarray:
        """Ids of the points at ``step/s`` from the edge's first face corner, (m, s-1)."""
        fw = forward[:, edge][:, None]
        pos = np.where(fw, step[None, :] - 1, s - 1 - step[None, :])
        return edge_base[:, edge][:, None] + pos

    ids[:, k, 0] = along(0, k)                       # corner 0 -> corner 1: i = k, j = 0
    ids[:, s - k, k] = along(1, k)                   # corner 1 -> corner 2
    ids[:, 0, s - k] = along(2, k)                   # corner 2 -> corner 0: j = s - k
    if ni:
        ids[:, ii[inner], jj[inner]] = face_base[:, None] + np.arange(ni)[None, :]
    up_i, up_j = np.nonzero((ii + jj) <= s - 1)
    dn_i, dn_j = np.nonzero((ii + jj) <= s - 2)
    up = np.stack([ids[:, up_i, up_j], ids[:, up_i + 1, up_j], ids[:, up_i, up_j + 1]], axis=2)
    dn = np.stack([ids[:, dn_i + 1, dn_j], ids[:, dn_i + 1, dn_j + 1], ids[:, dn_i, dn_j + 1]], axis=2)
    Fs = np.concatenate([up, dn], axis=1).reshape(-1, 3)
    Vs = np.concatenate([V, edge_pts.reshape(-1, 3), inner_pts.reshape(-1, 3)])
    return Vs, Fs


def sym_grid(nx, ny, scale=1.0):
    """A grid bent into a symmetric bowl (x mirrored about 1.0), as a Mesh named ``grid{nx}x{ny}``."""
    from dtviewer.core.meshio import Mesh

    V, F = grid(nx, ny)
    V[:, 2] = 0.2 * (V[:, 0] - 1.0) ** 2 + 0.5 * V[:, 1] ** 2
    return Mesh(V * scale, F, name=f"grid{nx}x{ny}")


def gidx(i, j, ny):
    """Index of grid vertex (i, j) of a grid with ``ny`` rows of cells."""
    return i * (ny + 1) + j


def export_scene():
    """The export tests' scene: a 10 x 8 cylinder as source, the same 1.4 times wider as target,
    four bend-twist poses named walk-1 to walk-4.  Returns ``source Mesh, target Mesh, poses, names``."""
    from dtviewer.core.meshio import Mesh

    V, F = cylinder(10, 8)
    source = Mesh(V, F, name="src")
    target = Mesh(V * [1.0, 1.4, 1.4], F, name="tgt")
    poses = np.stack([bend_twist(V, a, a / 2) for a in (0.2, 0.4, 0.6, 0.8)])
    return source, target, poses, [f"walk-{i}" for i in range(1, 5)]


def write_rig_scene(root, mesh: str, rig: str):
    """A small transfer on disk: ``cylinder(8, 6)`` as ``root/mesh`` (OBJ), three bend-twist poses
    as ``root/poses.npz``, and a rig of two blendshapes (``bend.obj``, ``twist.obj``) in the folder
    ``root/rig``.  Returns ``V, F``."""
    from dtviewer.core.meshio import write_obj

    V, F = cylinder(8, 6)
    write_obj(root / mesh, V, F)
    np.savez(root / "poses.npz", vertices=np.stack([bend_twist(V, 0.2 * k, 0.1 * k) for k in range(1, 4)]))
    (root / rig).mkdir()
    write_obj(root / rig / "bend.obj", bend_twist(V, 0.5, 0.0), F)
    write_obj(root / rig / "twist.obj", bend_twist(V, 0.0, 0.5), F)
    return V, F


def bump(V: np.ndarray, centre: np.ndarray, radius: float, offset) -> np.ndarray:
    """``(n, 3)``: a smooth Gaussian bump of ``offset`` around ``centre`` (a blendshape's delta)."""
    w = np.exp(-np.sum((V - centre) ** 2, axis=1) / radius ** 2)[:, None]
    return w * np.asarray(offset, float)


def four_bumps(V: np.ndarray) -> np.ndarray:
    """``(4, n, 3)``: four independent smooth bumps on a ``cylinder(16, 10)`` (a small rig's basis)."""
    return np.stack([bump(V, V[i], 0.45, off) for i, off in
                     ((20, [0.0, 0.2, 0.1]), (75, [0.1, -0.15, 0.0]), (130, [0.0, 0.1, -0.2]),
                      (150, [-0.1, 0.0, 0.15]))])
