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
- ``manifest.json``, written last (a folder without it is an incomplete export).

:func:`export_rig_sequence` writes all of it; ``dtviewer transfer --target-basis`` and the
viewer's export in rig mode both call it, so they write the same bytes for the same result.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from . import export
from .atomic import atomic_write
from .progress import Progress, Work
from .subspace import TargetBasis, weights_csv

WEIGHTS_FILE = "weights.csv"
FIT_ERROR_FILE = "fit-error.csv"


def fit_error_csv(frame_names: Sequence[str], mean_pct, max_pct) -> str:
    """CSV text: header ``frame,mean_pct,max_pct``, one row per frame (``%.9g``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["frame", "mean_pct", "max_pct"])
    for name, a, b in zip(frame_names, mean_pct, max_pct):
        w.writerow([name, f"{a:.9g}", f"{b:.9g}"])
    return buf.getvalue()


def rig_glb_path(outdir: str | os.PathLike, fmt: str) -> Path:
    """The rig GLB's path: ``sequence.glb`` when the mesh format is glb, else ``animation.glb``."""
    return Path(outdir) / ("sequence.glb" if fmt == "glb" else "animation.glb")


def rig_output_paths(outdir: str | os.PathLike, frame_names: Sequence[str], fmt: str, *,
                     fit_error: bool = False) -> list[Path]:
    """Every file :func:`export_rig_sequence` writes (meshes, weights, rig GLB, fit error, manifest)."""
    out = Path(outdir)
    meshes = [] if fmt == "glb" else export.output_paths(out, frame_names, fmt)
    extra = [out / WEIGHTS_FILE, rig_glb_path(out, fmt)]
    if fit_error:
        extra.append(out / FIT_ERROR_FILE)
    return meshes + extra + [out / export.MANIFEST]


def export_rig_sequence(outdir: str | os.PathLike, target_faces: np.ndarray, rig: TargetBasis,
                        weights: np.ndarray, vertices: np.ndarray, frame_names: Sequence[str],
                        fmt: str = "obj", *, force: bool = False, normals: bool = False, fps: float = 24.0,
                        meters_per_unit: float = 1.0, name: str | None = None,
                        fit_error: tuple[np.ndarray, np.ndarray] | None = None,
                        source="", target="", correspondence=None, anchor: str = "centroid",
                        source_paths: Sequence | None = None, indices: Sequence[int] | None = None,
                        manifest_extra: dict | None = None) -> Work[list[Path]]:
    """Write a rig-mode result into ``outdir`` (see the module docstring); a generator.

    Parameters
    ----------
    target_faces : (m, 3) the target's faces
    rig : the driven rig (its neutral is the target reference)
    weights : (frames, K) solved weights; vertices : (frames, n, 3) the rig evaluated at them
    frame_names : (frames,) names (file stems for obj/ply, CSV rows, GLB targets)
    fit_error : optional ``(mean_pct, max_pct)``, each (frames,): also write ``fit-error.csv``
    source, target, correspondence, anchor, source_paths, indices : what the manifest records
    manifest_extra : more manifest keys (the rig's origin, the solve's options, ...)

    Yields :class:`Progress` (``phase "export"``) and returns the files written, meshes first and
    the manifest last.  Raises :class:`dtviewer.core.export.ExportError` before writing anything
    when an output exists and ``force`` is False, or when the weights or vertices are not finite.
    """
    out = Path(outdir)
    W = np.asarray(weights, np.float64)
    V = np.asarray(vertices, np.float64)
    names = [str(s) for s in frame_names]
    if fmt not in export.FORMATS:
        raise export.ExportError(f"unknown export format {fmt!r}; choose one of {', '.join(export.FORMATS)}")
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
    fit = None
    if fit_error is not None:
        fit = tuple(np.asarray(a, np.float64) for a in fit_error)
        if any(a.shape != (len(names),) for a in fit):
            raise export.ExportError(f"fit error must be two ({len(names)},) arrays")
    planned = rig_output_paths(out, names, fmt, fit_error=fit is not None)
    existing = [p for p in planned if p.exists()]
    if existing and not force:
        raise export.ExportError(f"{existing[0]}: already exists; pass --force to overwrite, or choose "
                                 "another folder.")
    (out / export.MANIFEST).unlink(missing_ok=True)   # incomplete from here until the new manifest
    outputs: list[Path] = []
    if fmt != "glb":
        blendshapes = None
        if fmt in ("usd", "usda"):   # the USD file also carries the rig as a UsdSkel binding
            from .usd import BlendShapes

            blendshapes = BlendShapes(rig.neutral, rig.basis, rig.names, W)
        outputs = yield from export.export_sequence(out, V, target_faces, names, fmt, force=True,
                                                    normals=normals, fps=fps, reference=rig.neutral,
                                                    blendshapes=blendshapes, meters_per_unit=meters_per_unit,
                                                    name=name)
    out.mkdir(parents=True, exist_ok=True)
    glb = rig_glb_path(out, fmt)
    export.write_glb_blendshapes(glb, rig.neutral, target_faces, rig.basis, W, names, rig.names, fps,
                                 normals=normals)
    yield Progress("export", 1, 1, glb.name)
    with atomic_write(out / WEIGHTS_FILE) as fh:
        fh.write(weights_csv(names, rig.names, W))
    written = [out / WEIGHTS_FILE]
    if fit is not None:
        with atomic_write(out / FIT_ERROR_FILE) as fh:
            fh.write(fit_error_csv(names, *fit))
        written.append(out / FIT_ERROR_FILE)
    extra = {"mode": "subspace", "blendshapes": list(rig.names), "weights": WEIGHTS_FILE,
             "fit_error": FIT_ERROR_FILE if fit is not None else None, "glb": glb.name}
    extra.update(manifest_extra or {})
    manifest = export.write_manifest(out, outputs or [glb], names, source=source, target=target,
                                     correspondence=correspondence, anchor=anchor, output_format=fmt, fps=fps,
                                     source_paths=source_paths, indices=indices, extra=extra)
    return outputs + [glb] + written + [manifest]
