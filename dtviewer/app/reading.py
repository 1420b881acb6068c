"""What the session's loaders (:mod:`dtviewer.app.session`) and the project file
(:mod:`dtviewer.app.project`) both use, so that neither imports the other for it: the
:class:`Notice` a note the user must act on is, :func:`read_mesh` (a mesh with its file's
signature) and :func:`with_check_record` (a correspondence as a file saved from the viewer holds
it).  The session imports the project; the project imports only this.  Nothing here imports Qt.
"""

from __future__ import annotations

import os
from dataclasses import replace

from .stamps import stamp_after, stamp_before
from .state import AppState


class Notice(str):
    """A note the user must act on (a file of the project that was not loaded): the window shows it
    in a dialog titled :attr:`title`, not only in the status bar."""

    title = "Not loaded"

    def __new__(cls, text: str, title: str = "Not loaded") -> "Notice":
        note = super().__new__(cls, text)
        note.title = title
        return note


def read_mesh(path):
    """The mesh of the file at ``path``, with its :class:`InputStamp` (``mesh.file_stamp``: the
    file's stat before it was read and its content's digest): :func:`~dtviewer.app.session.changed_on_disk`
    tells a file changed since."""
    from dtviewer.core.meshio import load_mesh

    begun = stamp_before(path)
    mesh = load_mesh(path)
    mesh.file_stamp = stamp_after(begun)
    return mesh


def prepare_display(mesh):
    """What a view computes of ``mesh`` before drawing it, computed here instead (a worker, where
    the mesh was read): its faces as VTK's cell array and its topology's vertex-normals operator
    with the reference's normals (``mesh.display``; about 1 s of the GUI thread at 700,000
    triangles).  Plain numpy, no VTK; the view takes them once (:meth:`~dtviewer.app.views.MeshView.set_mesh`).
    Returns ``mesh``."""
    from dtviewer.core.meshio import VertexNormals

    from .vtk_arrays import faces_to_vtk

    op = VertexNormals(mesh.faces, mesh.n_vertices)
    mesh.display = (mesh.faces, mesh.vertices, faces_to_vtk(mesh.faces), op, op(mesh.vertices))
    return mesh


def read_poses(specs, source, target=None):
    """The source poses of ``specs`` (files, folders, globs or an .npz: the core's
    :func:`~dtviewer.core.meshio.load_poses`), with their :class:`InputStamp` (``poses.file_stamp``)."""
    from dtviewer.core.meshio import load_poses

    specs = [str(s) for s in ([specs] if isinstance(specs, (str, os.PathLike)) else specs)]
    refs = (getattr(source, "path", None), getattr(target, "path", None))     # no poses of a folder
    begun = stamp_before(", ".join(specs), specs, leave_out=refs)
    poses = load_poses(specs, source, target)
    poses.file_stamp = stamp_after(begun)
    return poses


def with_check_record(state: AppState, corr, made: dict | None = None):
    """``corr`` as a file saved from the viewer holds it: a copy whose report's pose check record is
    ``made`` (a record :func:`~dtviewer.core.check_record.record_iter` made at the save, used only
    when it is trusted for ``corr``'s own inputs), else :func:`pose_check_record` (or none); the
    model's correspondence stays as it was."""
    from dtviewer.core.check_record import KEY, file_hashes, trusted_record

    report = {k: v for k, v in corr.report.items() if k != KEY}
    record = made if made is not None and trusted_record({KEY: made}, file_hashes(corr))[0] is not None \
        else pose_check_record(state, corr)
    if record is not None:
        report[KEY] = record
    return replace(corr, report=report)


def pose_check_record(state: AppState, corr) -> dict | None:
    """The pose check record (:mod:`dtviewer.core.check_record`) a correspondence file saved from
    the viewer carries, so that ``dtviewer transfer`` on it trusts it: the Neutral pose panel's
    check of the current source, target and markers when it is the check the record stands for --
    markers only (no correspondence, no source poses: the panel checks so before a solve and keeps
    that result), of the auto preset and the default parameters -- and ``corr`` was made for those
    inputs; else the record ``corr`` holds when it is trusted for its inputs (a file of ``dtviewer
    correspond`` saved again); else None (never a record of other inputs: a marker edit not
    checked again records none)."""
    from dtviewer.core.check_record import file_hashes as hashes_in, hashes_of, record_from, trusted_record

    file_hashes = hashes_in(corr)
    if state.source is not None and state.target is not None and state.markers:
        markers = state.to_markers()
        if hashes_of(state.source, state.target, markers) == file_hashes:
            checked = state.kept_result("check", state.markers_only_check_fingerprint())
            if checked is not None and _markers_only_default(checked.value):
                return record_from(checked.value, len(markers), file_hashes)
    rec, _ = trusted_record(corr.report, file_hashes)
    return rec


def _markers_only_default(result) -> bool:
    """``result`` is a markers-only check of the default parameters (what a record stands for)."""
    from dtviewer.core.check import CheckParams

    d = result.details
    return (not d.get("dense") and d.get("requested_preset") == CheckParams().preset
            and result.best_source_pose is None and result.rest_pose is None)
