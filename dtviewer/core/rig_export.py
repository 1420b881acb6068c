"""Writing a rig-mode (subspace) result: one export path for the command line and the viewer.

A rig-mode export folder holds

- the solved meshes in the chosen format (:func:`dtviewer.core.export.export_sequence`; with
  ``usd``/``usda`` the file also carries the rig as a UsdSkel blend-shape binding), except with
  ``glb``, where the rig GLB below is the mesh output;
- ``weights.csv``: header ``frame,<blendshape names>``, one row per frame (``%.9g``);
- the rig GLB (``animation.glb``, or ``sequence.glb`` with ``--format glb``): morph targets = the
  blendshapes, animation = the weights;
- optionally ``fit-error.csv``: header ``frame,mean_pct,max_pct``, the rig fit error per frame
  (:func:`dtviewer.core.subspace.rig_fit_error`);
- ``manifest.json``, written last (a folder without it is an incomplete export); the whole export
  is staged and moved in as one unit (:class:`dtviewer.core.atomic.StagedOutput`).

:func:`export_rig_sequence` writes all of it; ``dtviewer transfer --target-basis`` and the
viewer's export in rig mode both call it, so they write the same bytes for the same result.

The CSVs' frame and blendshape names are written as spreadsheet text (:func:`csv_text`): a name
that starts with ``=``, ``+``, ``-``, ``@``, a tab, CR or LF would open as a formula (CSV
injection), so it gets a leading ``'`` as OWASP advises; :func:`read_rig_csv` gives the exact
names back, and the manifest and the GLB hold them as they are.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from . import export
from .atomic import StagedOutput, atomic_write, check_storable
from .inputs import export_inputs, refuse_export_inputs
from .names import text_name
from .progress import Progress, Work
from .subspace import TargetBasis

WEIGHTS_FILE = "weights.csv"
FIT_ERROR_FILE = "fit-error.csv"

#: first characters that make a spreadsheet take a cell for a formula (OWASP, CSV injection)
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r", "\n")


def csv_text(name: str) -> str:
    """``name`` as a CSV cell a spreadsheet opens as text: with a leading ``'`` when it starts with
    one of :data:`FORMULA_STARTS` (as OWASP advises against CSV injection), or with ``'`` itself (so
    that :func:`csv_name` recovers every name exactly); else as it is."""
    name = str(name)
    return "'" + name if name[:1] in FORMULA_STARTS or name[:1] == "'" else name


def csv_name(cell: str) -> str:
    """The name :func:`csv_text` wrote as ``cell``."""
    return cell[1:] if cell[:1] == "'" and (cell[1:2] in FORMULA_STARTS or cell[1:2] == "'") else cell


def read_rig_csv(path: str | os.PathLike) -> tuple[list[str], list[str], np.ndarray]:
    """Read ``weights.csv`` or ``fit-error.csv`` back: ``(columns, frame_names, values (frames,
    columns))``, the names exact (see :func:`csv_text`): the blendshape names of ``weights.csv``,
    ``["mean_pct", "max_pct"]`` for ``fit-error.csv``."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows or not rows[0] or rows[0][0] != "frame":
        raise export.ExportError(f"{path}: not a dtviewer weights.csv or fit-error.csv (its header does not "
                                 "start with 'frame')")
    columns = [csv_name(c) for c in rows[0][1:]]
    values = np.array([[float(x) for x in r[1:]] for r in rows[1:]], np.float64).reshape(len(rows) - 1,
                                                                                          len(columns))
    return columns, [csv_name(r[0]) for r in rows[1:]], values


def _cell(text: str) -> str:
    """A CSV field (RFC 4180): quoted when it holds a comma, a quote, CR or LF (Python's csv writer
    leaves a bare CR unquoted, which readers take for the end of the row)."""
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\r\n') else text


def csv_columns(columns: Sequence[str]) -> list[str]:
    """The header's names after ``frame``: each column's own, unless it is ``frame`` or an earlier
    one's: then it gets ``_2`` (``_3``, ...: the first free), so every column has its own name (a
    blendshape named ``frame`` is ``frame_2`` in ``weights.csv``; the rig and the GLB keep its name)."""
    used, out = {"frame"}, []
    for c in map(str, columns):
        name, i = c, 2
        while name in used:
            name, i = f"{c}_{i}", i + 1
        used.add(name)
        out.append(name)
    return out


def rig_csv(columns: Sequence[str], frame_names: Sequence[str], values) -> str:
    """CSV text: header ``frame,<columns>`` (each its own name, :func:`csv_columns`), one row per
    frame: its name and its ``values`` (``%.9g``), the names as spreadsheet text (:func:`csv_text`).
    ``weights.csv`` and ``fit-error.csv``."""
    lines = [",".join(_cell(csv_text(c)) for c in ["frame", *csv_columns(columns)])]
    for name, row in zip(frame_names, values):
        lines.append(",".join([_cell(csv_text(name)), *(f"{x:.9g}" for x in row)]))
    return "\n".join(lines) + "\n"


def weights_csv(frame_names: Sequence[str], shape_names: Sequence[str], weights) -> str:
    """CSV text: header ``frame,<shape names>``, one row per frame (``%.9g``), see :func:`rig_csv`.
    ``weights``: ``(frames, K)``."""
    return rig_csv(shape_names, frame_names, weights)


def fit_error_csv(frame_names: Sequence[str], mean_pct, max_pct) -> str:
    """CSV text: header ``frame,mean_pct,max_pct``, one row per frame (``%.9g``), see :func:`rig_csv`."""
    return rig_csv(["mean_pct", "max_pct"], frame_names, zip(mean_pct, max_pct))


def rig_glb_path(outdir: str | os.PathLike, fmt: str) -> Path:
    """The rig GLB's path: ``sequence.glb`` when the mesh format is glb, else ``animation.glb``."""
    return Path(outdir) / ("sequence.glb" if fmt == "glb" else "animation.glb")


def rig_output_names(frame_names: Sequence[str], fmt: str, *, fit_error: bool = False) -> list[str]:
    """The files :func:`export_rig_sequence` writes besides the manifest (meshes, weights, rig GLB,
    fit error)."""
    meshes = [] if fmt == "glb" else export.output_names(frame_names, fmt)
    extra = [WEIGHTS_FILE, rig_glb_path("", fmt).name]
    if fit_error:
        extra.append(FIT_ERROR_FILE)
    return meshes + extra


def rig_output_paths(outdir: str | os.PathLike, frame_names: Sequence[str], fmt: str, *,
                     fit_error: bool = False) -> list[Path]:
    """Every file :func:`export_rig_sequence` writes (meshes, weights, rig GLB, fit error, manifest)."""
    out = Path(outdir)
    return [out / n for n in rig_output_names(frame_names, fmt, fit_error=fit_error)] + [out / export.MANIFEST]


def export_rig_sequence(outdir: str | os.PathLike | StagedOutput, target_faces: np.ndarray, rig: TargetBasis,
                        weights: np.ndarray, vertices: np.ndarray, frame_names: Sequence[str],
                        fmt: str = "obj", *, force: bool = False, normals: bool = False, fps: float = 24.0,
                        meters_per_unit: float = 1.0, name: str | None = None, up_axis: str = "y",
                        fit_error: tuple[np.ndarray, np.ndarray] | None = None,
                        source="", target="", correspondence=None, anchor: str = "centroid",
                        source_paths: Sequence | None = None, indices: Sequence[int] | None = None,
                        manifest_extra: dict | None = None, inputs: Sequence[tuple] = (),
                        replaced: str = "keep", surface=None) -> Work[list[Path]]:
    """Write a rig-mode result into ``outdir`` (see the module docstring); a generator.

    Parameters
    ----------
    outdir : a folder, or a :class:`~dtviewer.core.atomic.StagedOutput` holding other files of the
        same export (a built rig, a correspondence); either way the export is staged and committed
        here with the manifest, so the folder holds the previous export or this one, never a mix
    target_faces : (m, 3) the target's faces
    rig : the driven rig (its neutral is the target reference)
    weights : (frames, K) solved weights; vertices : (frames, n, 3) the rig evaluated at them
    frame_names : (frames,) names (file stems for obj/ply, CSV rows, GLB targets)
    up_axis : the target's up axis, "y" or "z" (the GLBs turn their node, USD states it; the
        manifest records it)
    fit_error : optional ``(mean_pct, max_pct)``, each (frames,): also write ``fit-error.csv``
    source, target, correspondence, anchor, source_paths, indices : what the manifest records; no
        output may be one of these files (nor of ``inputs``, more ``(role, path)`` pairs: the rig)
    manifest_extra : more manifest keys (the rig's origin, the solve's options, ...)
    replaced : the replaced export's files this one does not write: ``"keep"`` (warned) or
        ``"remove"`` (see :class:`~dtviewer.core.atomic.StagedOutput`; a folder given)
    surface : the target's attributes (``Mesh.surface``, read with it by
        :func:`~dtviewer.core.meshio.load_mesh`): texture coordinates, materials, colours, which the
        meshes and the rig GLB carry where their format holds them (what they cannot is warned
        about, :func:`~dtviewer.core.transfer_export.warned_surface`)

    Yields :class:`Progress` (``phase "export"``) and returns the files written, meshes first and
    the manifest last.  Raises :class:`dtviewer.core.export.ExportError` before writing anything
    when an output exists and ``force`` is False (a folder given), or when the weights or vertices
    are not finite (or overflow float32).
    """
    W = np.asarray(weights, np.float64)
    V = np.asarray(vertices, np.float64)
    names = [text_name(s) for s in frame_names]     # CSV rows, GLB and USD names: valid text
    rig = _with_text_names(rig)
    if fmt not in export.FORMATS:
        raise export.ExportError(f"unknown export format {fmt!r}; choose one of {', '.join(export.FORMATS)}")
    if not names:     # as export_sequence refuses it, for every format (the rig GLB's bounds need a frame)
        raise export.ExportError("no frames to export; nothing was written. Give at least one pose.")
    if W.ndim != 2 or W.shape != (len(names), rig.K):
        raise export.ExportError(f"weights have shape {W.shape}; expected ({len(names)}, {rig.K})")
    if V.ndim != 3 or V.shape != (len(names),) + rig.neutral.shape:
        raise export.ExportError(f"vertices have shape {V.shape}; expected ({len(names)}, "
                                 f"{len(rig.neutral)}, 3)")
    for what, arr in (("weights", W), ("vertices", V)):
        if not np.isfinite(arr).all():
            bad = int(np.flatnonzero(~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1))[0])
            raise export.ExportError(f"frame {names[bad]!r}: the solved {what} are not finite; nothing "
                                     "was written (check that frame's source pose).")
    export.check_frames(V, names, "glb" if fmt == "glb" else fmt, faces=target_faces)
    check_storable(W, "the solved weights", float32=True)
    up_axis = export.check_up_axis(str(outdir.folder if isinstance(outdir, StagedOutput) else outdir), up_axis)
    fit = None
    if fit_error is not None:
        fit = tuple(np.asarray(a, np.float64) for a in fit_error)
        if any(a.shape != (len(names),) for a in fit):
            raise export.ExportError(f"fit error must be two ({len(names)},) arrays")
        check_storable(np.stack(fit), f"{FIT_ERROR_FILE}: the fit error")    # no 'nan' rows in the CSV
    files = rig_output_names(names, fmt, fit_error=fit is not None)
    refuse_export_inputs(outdir.folder if isinstance(outdir, StagedOutput) else outdir, files,
                         export_inputs(source, target, correspondence, source_paths, inputs), export.ExportError)
    from .transfer_export import warned_surface

    if surface is not None and (surface.n_vertices != len(rig.neutral) or not np.array_equal(surface.faces, target_faces)):
        raise export.ExportError(f"{surface.path}: its texture coordinates and materials are of another mesh "
                                 f"({surface.n_vertices} vertices) than the rig's ({len(rig.neutral)})")
    surface = warned_surface(surface, fmt, formats=("glb",), stacklevel=4)
    args = (target_faces, rig, W, V, names, fmt, normals, fps, (meters_per_unit, up_axis), name, fit, source, target,
            correspondence, anchor, source_paths, indices, manifest_extra, surface)
    if isinstance(outdir, StagedOutput):
        return (yield from _write(outdir, *args))
    with StagedOutput(outdir, files, force=force, manifest=export.MANIFEST, error=export.ExportError,
                      replaced=replaced) as out:
        return (yield from _write(out, *args))


def _with_text_names(rig: TargetBasis) -> TargetBasis:
    """``rig`` with its blendshape names as valid text (the stems of a rig folder's files may hold
    undecodable bytes, which ``weights.csv``'s header and the GLB's ``targetNames`` cannot store)."""
    names = [text_name(s) for s in rig.names]
    if names == [str(s) for s in rig.names]:
        return rig
    import dataclasses

    return dataclasses.replace(rig, names=names)


def _write(out: StagedOutput, target_faces, rig, W, V, names, fmt, normals, fps, units, name, fit,
           source, target, correspondence, anchor, source_paths, indices, manifest_extra,
           surface=None) -> Work[list[Path]]:
    from .transfer_export import surface_manifest

    meters_per_unit, up_axis = units
    outputs: list[Path] = []
    if fmt != "glb":
        blendshapes = None
        if fmt in ("usd", "usda"):   # the USD file also carries the rig as a UsdSkel binding
            from .usd import BlendShapes

            blendshapes = BlendShapes(rig.neutral, rig.basis, rig.names, W)
        outputs = yield from export.export_sequence(out, V, target_faces, names, fmt, normals=normals, fps=fps,
                                                    reference=rig.neutral, blendshapes=blendshapes,
                                                    meters_per_unit=meters_per_unit, name=name, up_axis=up_axis,
                                                    surface=surface)
    glb = rig_glb_path("", fmt).name
    export.write_glb_blendshapes(out.path(glb), rig.neutral, target_faces, rig.basis, W, names, rig.names, fps,
                                 normals=normals, meters_per_unit=meters_per_unit, up_axis=up_axis, name=name,
                                 surface=surface)
    yield Progress("export", 1, 1, glb)
    with atomic_write(out.path(WEIGHTS_FILE)) as fh:
        fh.write(weights_csv(names, rig.names, W))
    written = [out.final(WEIGHTS_FILE)]
    if fit is not None:
        with atomic_write(out.path(FIT_ERROR_FILE)) as fh:
            fh.write(fit_error_csv(names, *fit))
        written.append(out.final(FIT_ERROR_FILE))
    extra = {"mode": "subspace", "blendshapes": list(rig.names), "weights": WEIGHTS_FILE,
             "fit_error": FIT_ERROR_FILE if fit is not None else None, "glb": glb, "up_axis": up_axis,
             **surface_manifest(surface, fmt, out.folder, glb=True)}
    extra.update(manifest_extra or {})
    out.commit(export.manifest_data(outputs or [out.final(glb)], names, source=source, target=target,
                                    correspondence=correspondence, anchor=anchor, output_format=fmt, fps=fps,
                                    source_paths=source_paths, indices=indices, extra=extra))
    return outputs + [out.final(glb)] + written + [out.final(export.MANIFEST)]


def solve_rig_planned_names(frame_names: Sequence[str], fmt: str, *, fit: bool = False, markers: bool = False,
                            correspondence: bool = False) -> list[str]:
    """Every file :func:`solve_rig_export_iter` writes besides the manifest."""
    from .transfer_export import extra_names

    return rig_output_names(frame_names, fmt, fit_error=fit) + extra_names(markers, correspondence)


def solve_rig_export_iter(outdir: str | os.PathLike | StagedOutput, target, source, pairs, rig: TargetBasis,
                          settings, poses: np.ndarray, indices: Sequence[int], frame_names: Sequence[str],
                          fmt: str, *, force: bool = False, normals: bool = False, fps: float = 24.0,
                          fit: tuple[np.ndarray, np.ndarray] | None = None, markers=None, correspondence=None,
                          manifest: dict | None = None, unmatched_weight: float | None = None,
                          poses_offset: int = 0) -> Work[list[Path]]:
    """Solve the rig's weights of ``poses[indices]`` (as ``dtviewer transfer --target-basis`` does:
    :meth:`~dtviewer.core.subspace.SubspaceTransfer.sequence`), then stage the extras (``markers``
    as ``markers.json`` and ``markers.cons``, ``correspondence`` as ``correspondence.npz``) and the
    rig-mode folder (:func:`export_rig_sequence`) and commit them with the manifest; a generator.

    ``settings`` has ``objective``, ``bounds`` and ``tikhonov``; ``manifest`` holds the keyword
    arguments of :func:`export_rig_sequence`'s manifest (``source``, ``target``, ``correspondence``,
    ``anchor``, ``source_paths``, ``extra``).  ``poses[i - poses_offset]`` is the sequence's pose
    ``i`` (``poses`` may be the range of the exported frames only).  ``outdir`` may be a
    :class:`~dtviewer.core.atomic.StagedOutput` planned with :func:`solve_rig_planned_names` (the
    export's child process, :mod:`dtviewer.core.export_process`), which this commits.  Returns every
    file written, the manifest last."""
    from .subspace import SubspaceTransfer
    from .transfer_export import extra_names, mesh_surface

    manifest = dict(manifest or {})
    indices = [int(i) for i in indices]
    planned = solve_rig_planned_names(frame_names, fmt, fit=fit is not None, markers=markers is not None,
                                      correspondence=correspondence is not None)
    refuse_export_inputs(outdir.folder if isinstance(outdir, StagedOutput) else outdir, planned,   # before the solve
                         export_inputs(manifest.get("source"), manifest.get("target"),
                                       manifest.get("correspondence") if correspondence is None else None,
                                       manifest.get("source_paths"), [("rig", getattr(rig, "path", None))]),
                         export.ExportError)
    surface = mesh_surface(target, stacklevel=3)       # a mesh made from arrays: its file read before the solve
    yield Progress("rig", 0, len(indices), "precomputing the rig's solve")
    kwargs = {} if unmatched_weight is None else {"unmatched_weight": unmatched_weight}
    solver = SubspaceTransfer(target, rig, pairs, source=source, objective=settings.objective,
                              bounds=settings.bounds, tikhonov=settings.tikhonov, **kwargs)
    weights, vertices = yield from solver.sequence(np.asarray(poses)[[i - poses_offset for i in indices]])
    extras = extra_names(markers is not None, correspondence is not None)
    args = (target, rig, weights, vertices, indices, frame_names, fmt, normals, fps, fit, markers, correspondence,
            manifest, extras, surface)
    if isinstance(outdir, StagedOutput):
        return (yield from _solved_into(outdir, *args))
    with StagedOutput(outdir, planned, force=force, manifest=export.MANIFEST, error=export.ExportError) as out:
        return (yield from _solved_into(out, *args))


def _solved_into(out: StagedOutput, target, rig, weights, vertices, indices, frame_names, fmt, normals, fps, fit,
                 markers, correspondence, manifest, extras, surface=None) -> Work[list[Path]]:
    from .transfer_export import CORRESPONDENCE_FILE, MARKER_FILES

    if markers is not None:
        from .markers import save_markers

        for name in MARKER_FILES:
            save_markers(out.path(name), markers)
    if correspondence is not None:
        correspondence.save(out.path(CORRESPONDENCE_FILE))
    extra = {**manifest.pop("extra", {}), "extras": extras}
    written = yield from export_rig_sequence(out, target.faces, rig, weights, vertices, frame_names, fmt,
                                             normals=normals, fps=fps, name=target.name, fit_error=fit,
                                             indices=indices, manifest_extra=extra,
                                             surface=surface, **manifest)
    return list(written[:-1]) + [out.final(e) for e in extras] + [written[-1]]
