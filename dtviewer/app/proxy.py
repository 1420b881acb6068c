"""The interaction proxy of a big mesh: a coarse copy drawn while the view moves.

Under software OpenGL a frame's cost grows with the triangles drawn: a million-triangle mesh
takes several hundred milliseconds to rasterize, so rotating or scrubbing it would not be
interactive.  A :class:`~dtviewer.app.views.MeshView` showing a mesh of more than
:data:`PROXY_ABOVE` triangles therefore builds a proxy of about :data:`PROXY_TRIANGLES`
triangles (on a worker: :func:`build_proxy_iter`), draws it while the camera moves or the shown
pose changes (timeline scrubbing and playback), and draws the full mesh again once nothing has
moved for :data:`IDLE_MS` milliseconds.  Smaller meshes never get a proxy.  Picking, hover and
marker snapping always work on the full mesh.

The proxy is made by VTK's quadric clustering (``vtkQuadricClustering``: the mesh's bounding box
cut into cells, the vertices of each cell merged into one, triangles whose corners fall into fewer
than three cells dropped) with ``UseInputPoints``: every proxy vertex *is* a vertex of the full
mesh.  :attr:`Proxy.vertex_map` says which, so a pose of the full mesh gives the proxy's points by
indexing (``Proxy.points``): scrubbing shows the proxy of the current pose.  Clustering 1.1 M
triangles takes about 0.1 s, the map (a k-d tree query) about as much.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from dtviewer.core.progress import Progress

#: meshes with more triangles than this get an interaction proxy (``$DTVIEWER_PROXY_ABOVE``)
PROXY_ABOVE = int(os.environ.get("DTVIEWER_PROXY_ABOVE", "300000"))
#: about this many triangles in the proxy
PROXY_TRIANGLES = 50_000
#: the full mesh comes back after this long without a camera move or a new pose
IDLE_MS = 250


@dataclass
class Proxy:
    """A coarse copy of a mesh whose vertices are a subset of the full mesh's.

    faces : (k, 3) int64 triangles over the proxy's vertices
    vertex_map : (p,) int64 the full-mesh vertex of each proxy vertex
    n_full : vertex count of the full mesh
    closed : whether the full mesh is closed and faces outward
        (:func:`dtviewer.core.meshio.is_closed_outward`; None: not tested)
    """

    faces: np.ndarray
    vertex_map: np.ndarray
    n_full: int
    closed: bool | None = None

    @property
    def n_vertices(self) -> int:
        return len(self.vertex_map)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def points(self, full: np.ndarray) -> np.ndarray:
        """The proxy's points for the full mesh's points ``full (n, 3)`` (a pose)."""
        return np.asarray(full)[self.vertex_map]

    def point_colors(self, point_rgb: np.ndarray) -> np.ndarray:
        """Per-vertex colours of the full mesh ``(n, c)`` -> the proxy's ``(p, c)``."""
        return np.asarray(point_rgb)[self.vertex_map]

    def colors_from_cells(self, full_faces: np.ndarray, cell_rgb: np.ndarray) -> np.ndarray:
        """Per-face colours of the full mesh ``(m, c)`` -> per-vertex colours of the proxy ``(p, c)``:
        the mean colour of the full faces around each proxy vertex."""
        F = np.asarray(full_faces, np.int64)
        C = np.asarray(cell_rgb, np.float64).reshape(len(F), -1)
        acc = np.zeros((self.n_full, C.shape[1]))
        for c in range(3):
            for ch in range(C.shape[1]):
                acc[:, ch] += np.bincount(F[:, c], weights=C[:, ch], minlength=self.n_full)
        count = np.bincount(F.ravel(), minlength=self.n_full).astype(np.float64)
        out = acc[self.vertex_map] / np.maximum(count[self.vertex_map], 1.0)[:, None]
        return out


def wants_proxy(n_faces: int, above: int | None = None) -> bool:
    """Whether a mesh of ``n_faces`` triangles gets an interaction proxy."""
    return n_faces > (PROXY_ABOVE if above is None else above)


def build_proxy_iter(vertices: np.ndarray, faces: np.ndarray, target: int | None = None,
                     closed_test: bool = False):
    """Generator: yields :class:`~dtviewer.core.progress.Progress`, returns a :class:`Proxy` of
    about ``target`` triangles (:data:`PROXY_TRIANGLES`) of the mesh ``vertices (n, 3)``, ``faces
    (m, 3)``; ``closed_test``: also whether the mesh is closed and faces outward (the view's
    back-face culling needs it).  Runs on a worker (no rendering)."""
    import pyvista as pv
    from scipy.spatial import cKDTree
    from vtkmodules.vtkFiltersCore import vtkQuadricClustering

    from .vtk_arrays import faces_to_vtk

    target = PROXY_TRIANGLES if target is None else int(target)
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    yield Progress("proxy", 0, 3, "interaction proxy: clustering")
    poly = pv.PolyData(V, faces_to_vtk(F))
    lo, hi = V.min(axis=0), V.max(axis=0)
    e = V[F]
    area = 0.5 * float(np.linalg.norm(np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0]), axis=1).sum())
    del e
    # a surface of area A cut by cells of size h has about A / h^2 clusters and twice as many
    # triangles; refine h once by the count the first try gave
    h = np.sqrt(2.0 * max(area, 1e-30) / max(target, 1))
    out = None
    for _ in range(3):
        divisions = [int(min(1024, max(2, np.ceil((hi[k] - lo[k]) / h)))) for k in range(3)]
        qc = vtkQuadricClustering()
        qc.SetInputData(poly)
        qc.SetNumberOfDivisions(*divisions)
        qc.UseInputPointsOn()
        qc.Update()
        out = pv.wrap(qc.GetOutput())
        got = out.n_cells
        if got <= 1.3 * target or got == 0:
            break
        h *= np.sqrt(got / target)
        yield Progress("proxy", 1, 3, "interaction proxy: clustering again")
    yield Progress("proxy", 2, 3, "interaction proxy: vertex map")
    P = np.asarray(out.points, np.float64)
    faces_out = np.asarray(out.faces, np.int64).reshape(-1, 4)[:, 1:] if out.n_cells else np.zeros((0, 3), np.int64)
    _, vertex_map = cKDTree(V).query(P)
    closed = None
    if closed_test:
        from dtviewer.core.meshio import is_closed_outward

        yield Progress("proxy", 3, 3, "closed surface?")
        closed = bool(is_closed_outward(V, F))
    return Proxy(np.ascontiguousarray(faces_out), np.asarray(vertex_map, np.int64), len(V), closed)
