"""Facts of a mesh computed once: whether it is a closed surface facing outward.

The Correspondence panel's verdict (does the source reach all of the target?) and the views' back-face
culling both ask whether a mesh is closed (:func:`dtviewer.core.meshio.is_closed_outward`: a sort
of its 3 m edges, 1-2 s on the GUI thread at 700,000 triangles).  The answer is kept on the mesh
object (:func:`closed_outward`), so it is computed once per mesh, never per refresh; for a mesh
of more than :data:`INLINE_BELOW` triangles it is computed on a worker (:class:`MeshFacts`, one
per model, started as soon as the mesh is loaded), and whoever asked is told when it is known
(``ready``).  Until then :meth:`MeshFacts.closed` answers None.
"""

from __future__ import annotations

from PySide6 import QtCore

from dtviewer.core import meshio
from dtviewer.core.progress import Progress

from .worker import LatestJob

#: meshes of fewer triangles than this get their facts on the spot (about 30 ms at 50,000)
INLINE_BELOW = 50_000


def known_closed(mesh) -> bool | None:
    """Whether ``mesh`` is closed and faces outward, if computed already (None otherwise)."""
    got = getattr(mesh, "_dt_closed", None)
    if got is not None and got[0] is mesh.vertices and got[1] is mesh.faces:
        return got[2]
    return None


def closed_outward(mesh) -> bool:
    """Whether ``mesh`` is closed and faces outward, computed once per mesh (its arrays)."""
    known = known_closed(mesh)
    if known is None:
        V, F = mesh.vertices, mesh.faces
        known = bool(meshio.is_closed_outward(V, F))
        mesh._dt_closed = (V, F, known)
    return known


def facts_iter(meshes):
    """Generator (a worker's): the closed-surface test of each mesh of ``meshes`` not known yet."""
    todo = [m for m in meshes if known_closed(m) is None]
    for i, mesh in enumerate(todo):
        yield Progress("facts", i, len(todo), f"is {mesh.name} a closed surface?")
        closed_outward(mesh)
    return meshes


class MeshFacts(QtCore.QObject):
    """The facts of a model's meshes, computed on a worker for big meshes.  ``ready()``: a fact
    asked for before is known now (refresh what used it)."""

    ready = QtCore.Signal()

    def __init__(self, state, parent=None) -> None:
        super().__init__(parent)
        self.state = state
        self.job = LatestJob("mesh facts", self)
        self.job.finished.connect(lambda meshes: self.ready.emit())
        self.job.failed.connect(lambda f: None)      # the fact stays unknown: nothing is claimed
        state.events.meshes.connect(self.prefetch)
        self.prefetch()

    @classmethod
    def of(cls, state) -> "MeshFacts":
        """The model's one :class:`MeshFacts` (made on first use)."""
        facts = getattr(state, "_mesh_facts", None)
        if facts is None:
            facts = state._mesh_facts = cls(state)
        return facts

    def prefetch(self) -> None:
        """Start the worker for the model's big meshes whose facts are not known."""
        big = [m for m in (self.state.source, self.state.target)
               if m is not None and m.n_faces >= INLINE_BELOW and known_closed(m) is None]
        if big:
            self.job.start(lambda: facts_iter(big))

    def closed(self, mesh) -> bool | None:
        """Whether ``mesh`` is closed and faces outward: computed here for a small mesh; for a big
        one, the worker's answer, or None while it works (``ready`` follows)."""
        if mesh is None:
            return None
        known = known_closed(mesh)
        if known is not None:
            return known
        if mesh.n_faces < INLINE_BELOW:
            return closed_outward(mesh)
        if not self.job.busy:
            self.job.start(lambda: facts_iter([mesh]))
        return None

    def shutdown(self) -> None:
        self.job.shutdown()
