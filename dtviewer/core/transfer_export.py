"""Exporting a transferred sequence: the one path of ``dtviewer transfer`` and the viewer's export.

:func:`export_transfer_iter` solves the frames with a factorized
:class:`~dtviewer.core.transfer.Transfer` (given ready, or as the generator of
:meth:`Transfer.prepare <dtviewer.core.transfer.Transfer.prepare>`, so the
factorization is part of the cancellable work), writes them in the chosen
format (:func:`dtviewer.core.export.export_sequence`), the optional extras
(``markers.json`` and ``markers.cons``, ``correspondence.npz``) and commits
the staged folder with ``manifest.json`` last
(:class:`dtviewer.core.atomic.StagedOutput`).  The command line and the viewer
both call it, so for the same inputs they write the same bytes, manifest
included.

The manifest (:func:`dtviewer.core.export.manifest_data`) also records the
pinned target vertices (``pins``, ``[]`` without), the exported range of source
pose indices (``frame_range``, 0-based, both ends included), the transfer's
``unmatched_weight`` and the share of target triangles the map does not reach
(``target_unmatched``), and the extra files (``extras``).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from . import export
from .atomic import StagedOutput
from .inputs import export_inputs, refuse_export_inputs
from .progress import Progress, Work

MARKER_FILES = ("markers.json", "markers.cons")
CORRESPONDENCE_FILE = "correspondence.npz"


def extra_names(markers: bool, correspondence: bool) -> list[str]:
    """The extra files of an export: the markers (both formats) and the correspondence."""
    return (list(MARKER_FILES) if markers else []) + ([CORRESPONDENCE_FILE] if correspondence else [])


def planned_names(frame_names: Sequence[str], fmt: str, *, markers: bool = False,
                  correspondence: bool = False) -> list[str]:
    """Every file :func:`export_transfer_iter` writes besides the manifest."""
    return export.output_names(frame_names, fmt) + extra_names(markers, correspondence)


def unmatched_share(target, unmatched: np.ndarray) -> float:
    """Share of ``target``'s triangles in ``unmatched (u,)`` (the triangles the map does not reach),
    as the command line reports it (the sum of the regions' shares)."""
    from .regions import regions

    return float(sum(r.share for r in regions(target.vertices, target.faces, unmatched)))


@dataclass
class TransferExport:
    """What :func:`export_transfer_iter` did."""

    outputs: list[Path]                     # the frame files (one per frame, or one file)
    files: list[Path]                       # every file written: outputs, extras, the manifest last
    transfer: object                        # the factorized Transfer used
    per_pose_seconds: list[float] = field(default_factory=list)
    write_seconds: float = 0.0
    target_unmatched: float = 0.0


def export_transfer_iter(out: str | os.PathLike | StagedOutput, target, poses: np.ndarray,
                         frame_names: Sequence[str], *, transfer, fmt: str = "obj",
                         indices: Sequence[int] | None = None, source_paths: Sequence | None = None,
                         constraint_positions: Callable[[np.ndarray], np.ndarray | None] | None = None,
                         normals: bool = False, fps: float = 24.0, meters_per_unit: float = 1.0,
                         up_axis: str = "y", force: bool = False, markers=None, correspondence=None,
                         source="", target_path="", correspondence_path=None, anchor: str = "centroid",
                         pins: Sequence[dict] = (), manifest_extra: dict | None = None,
                         inputs: Sequence[tuple] = (), replaced: str = "keep") -> Work[TransferExport]:
    """Solve ``poses`` onto ``target`` and export them into ``out``; a generator (cancel: ``close()``).

    Parameters
    ----------
    out : the output folder, or a :class:`~dtviewer.core.atomic.StagedOutput` already holding other
        files of this export (then its planned names must include these); either way nothing is in
        place before the commit, which moves the files in and writes the manifest last
    target : Mesh, the target reference
    poses : (frames, n_s, 3) the source poses to export; frame_names : (frames,) their names
    transfer : a :class:`~dtviewer.core.transfer.Transfer`, or the generator of
        ``Transfer.prepare(...)`` (run here: its progress is this export's)
    up_axis : the target's up axis, "y" or "z" (glb turns its node, usd states it; the manifest
        records it)
    indices : (frames,) each frame's source pose index (default 0..frames-1), for the manifest
    constraint_positions : optional ``pose (n_s, 3) -> (c, 3)``: the pinned vertices' positions for
        each frame (the transfer's ``constraints``)
    markers : a :class:`~dtviewer.core.markers.Markers` to write as ``markers.json`` and
        ``markers.cons``; correspondence : a :class:`~dtviewer.core.correspondence.Correspondence`
        to write as ``correspondence.npz`` (None: not written)
    source, target_path, correspondence_path, anchor, source_paths, pins, manifest_extra : what
        the manifest records; no output may be one of these files (nor of ``inputs``, more
        ``(role, path)`` pairs): :class:`~dtviewer.core.export.ExportError`, ``force`` or not
    replaced : the replaced export's files this one does not write: ``"keep"`` (warned) or
        ``"remove"`` (see :class:`~dtviewer.core.atomic.StagedOutput`; a folder given)

    Yields :class:`Progress` (``factorize`` when ``transfer`` is a generator, ``transfer`` per frame,
    ``export`` per file, ``extras``) and returns a :class:`TransferExport`.  Raises
    :class:`~dtviewer.core.export.ExportError` before anything is in place (existing outputs
    without ``force``, non-finite frames); a cancelled export leaves the folder as it was.
    """
    names = [str(n) for n in frame_names]
    P = np.asarray(poses, np.float64)
    if P.ndim != 3 or len(P) != len(names):
        raise export.ExportError(f"{len(names)} frame names for source poses of shape {P.shape}")
    if not names:
        raise export.ExportError("no frames to export")
    idx = list(range(len(names))) if indices is None else [int(i) for i in indices]
    folder = out.folder if isinstance(out, StagedOutput) else Path(out)
    up_axis = export.check_up_axis(str(folder), up_axis)
    extras = extra_names(markers is not None, correspondence is not None)
    planned = export.output_names(names, fmt) + extras
    # the correspondence written here replaces the file it was read from, if that is the one: the same map
    refuse_export_inputs(folder, planned, export_inputs(source, target_path, correspondence_path if correspondence
                                                        is None else None, source_paths, inputs), export.ExportError)
    surface = target_surface(target, target_path, fmt)
    if fmt == "glb":   # before solving: a GLB holds at most 4 GiB (with the copies made at UV seams)
        export.check_glb_size(str(folder / planned[0]), target.n_vertices, target.n_faces, len(names), normals,
                              surface, names)
    if isinstance(out, StagedOutput):
        missing = [n for n in planned if n not in out.names]
        if missing:
            raise ValueError(f"the staged output does not plan {missing}")
        return (yield from _export(out, target, P, names, transfer, fmt, idx, source_paths, constraint_positions,
                                   normals, fps, (meters_per_unit, up_axis), markers, correspondence, extras, source,
                                   target_path, correspondence_path, anchor, pins, manifest_extra, surface))
    with StagedOutput(out, planned, force=force, manifest=export.MANIFEST, error=export.ExportError,
                      replaced=replaced) as staged:
        return (yield from _export(staged, target, P, names, transfer, fmt, idx, source_paths, constraint_positions,
                                   normals, fps, (meters_per_unit, up_axis), markers, correspondence, extras, source,
                                   target_path, correspondence_path, anchor, pins, manifest_extra, surface))


def target_surface(target, target_path=None, fmt: str = "obj", formats: Sequence[str] = ()):
    """The target's texture coordinates, materials and colours (:func:`mesh_surface`), None
    without; what ``fmt`` (and the other ``formats`` the export writes, a rig's GLB) cannot carry
    is warned about here, once, before any work: one ``<target file>: ... are not exported (...)``
    warning per kind."""
    return warned_surface(mesh_surface(target, target_path, stacklevel=4), fmt, formats, stacklevel=4)


def mesh_surface(target, target_path=None, *, stacklevel: int = 2):
    """The attributes an export of ``target`` writes: ``target.surface``, read with its mesh by
    :func:`~dtviewer.core.meshio.load_mesh` (the file is not read again: a file changed, moved or
    replaced since gives nothing of another mesh).  A target made from arrays (``Mesh(V, F,
    path=...)``, not read by ``load_mesh``) has its file read now, its ``path`` (else
    ``target_path``), whose attributes are taken only when its vertices and triangles are the
    target's, else said not exported (:func:`dtviewer.core.meshio.path_surface`)."""
    surface = getattr(target, "surface", None)
    if surface is not None or getattr(target, "surface_read", False):
        return surface
    path = getattr(target, "path", None) or target_path or None
    if not path:
        return None
    from .meshio import path_surface

    return path_surface(path, target.vertices, target.faces, stacklevel=stacklevel + 1)


def warned_surface(surface, fmt: str, formats: Sequence[str] = (), stacklevel: int = 3):
    """``surface`` (a :class:`~dtviewer.core.surface.Surface` or None), what ``fmt`` and ``formats``
    cannot carry of it warned about once per kind."""
    if surface is not None:
        surface.warn_unexported(fmt, also=formats, stacklevel=stacklevel)
    return surface


def surface_manifest(surface, fmt: str, folder: Path, glb: bool = False) -> dict:
    """The manifest's ``surface`` entry: what the export carried of the target's attributes."""
    if surface is None:
        return {}
    from .surface import mtllib_reference

    entry = surface.manifest(fmt)
    if fmt == "obj" and surface.mtllibs:
        entry["mtllib"] = [r for r in (mtllib_reference(m, folder) for m in surface.mtllibs) if r is not None]
    if (fmt == "glb" or glb) and surface.uv is not None:
        split = export.glb_split(surface)
        entry["glb_vertices"] = len(split[0])
        entry["glb_seam_copies"] = len(split[0]) - surface.n_vertices
    return {"surface": entry} if entry else {}


def _export(out: StagedOutput, target, P, names, transfer, fmt, idx, source_paths, constraint_positions, normals,
            fps, units, markers, correspondence, extras, source, target_path, correspondence_path,
            anchor, pins, manifest_extra, surface=None) -> Work[TransferExport]:
    from .transfer import Transfer

    meters_per_unit, up_axis = units
    if not isinstance(transfer, Transfer):
        transfer = yield from transfer
    cps = None if constraint_positions is None else [constraint_positions(p) for p in P]
    per_pose: list[float] = []
    # obj/ply: each solved frame is written on worker threads while the next batch is solved
    writer = export.FrameWriter(out, names, target.faces, fmt, target.n_vertices, normals=normals,
                                surface=surface) if fmt in ("obj", "ply") else None
    try:
        solving = transfer.sequence(P, cps)        # progress per pose, cancellable between batches
        while True:
            try:
                item = next(solving)
            except StopIteration as stop:
                frames = stop.value
                break
            per_pose.append(item.data["seconds"])
            k = item.done - 1
            if writer is not None:
                writer.submit(k, item.data["vertices"])
            yield Progress("transfer", item.done, item.total,
                           f"solving frame {idx[k] + 1} ({item.done} of {item.total})",
                           {"index": k, "seconds": item.data["seconds"]})
        t0 = time.perf_counter()
        if writer is not None:
            outputs = yield from writer.finish(frames)
        else:
            outputs = yield from export.export_sequence(out, frames, target.faces, names, fmt, normals=normals,
                                                        fps=fps, reference=target.vertices,
                                                        meters_per_unit=meters_per_unit, name=target.name,
                                                        up_axis=up_axis, surface=surface)
    finally:
        if writer is not None:
            writer.close()         # nothing writes into the staging folder once this export is left
    if markers is not None:
        from .markers import save_markers

        for name in MARKER_FILES:
            save_markers(out.path(name), markers)
        yield Progress("extras", 1, 2, "markers")
    if correspondence is not None:
        correspondence.save(out.path(CORRESPONDENCE_FILE))
        yield Progress("extras", 2, 2, "correspondence")
    share = unmatched_share(target, transfer.unmatched)
    extra = {"pins": [dict(p) for p in pins], "frame_range": [idx[0], idx[-1]],
             "unmatched_weight": transfer.unmatched_weight, "keep_cuts": getattr(transfer, "keep_cuts", False),
             "target_unmatched": share, "up_axis": up_axis, "extras": extras,
             **surface_manifest(surface, fmt, out.folder)}
    extra.update(manifest_extra or {})
    out.commit(export.manifest_data(outputs, names, source=source, target=target_path,
                                    correspondence=correspondence_path, anchor=anchor, output_format=fmt, fps=fps,
                                    source_paths=source_paths, indices=idx, extra=extra))
    files = list(outputs) + [out.final(e) for e in extras] + [out.final(export.MANIFEST)]
    return TransferExport(outputs=list(outputs), files=files, transfer=transfer, per_pose_seconds=per_pose,
                          write_seconds=time.perf_counter() - t0, target_unmatched=share)
