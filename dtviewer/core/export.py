"""Export a transferred sequence.

Formats:

- ``obj`` / ``ply``: one file per frame, ``<name>.obj``, in the target
  reference's vertex order with its faces (normals optional);
- ``npz``: one ``sequence.npz`` with ``vertices (frames, n, 3)``,
  ``faces (m, 3)`` and ``names (frames,)`` (unicode, loadable without pickle).

Every file is written atomically, and nothing is overwritten unless
``force=True``: existing outputs are detected before anything is written.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from .atomic import atomic_save_npz
from .meshio import vertex_normals, write_obj, write_ply
from .progress import Progress, Work

FORMATS = ("obj", "ply", "npz")


class ExportError(ValueError):
    """Export refused (existing files without force, bad arguments)."""


def output_paths(outdir: str | os.PathLike, names: Sequence[str], fmt: str) -> list[Path]:
    """The files :func:`export_sequence` writes for ``names`` in ``fmt``."""
    outdir = Path(outdir)
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt in ("obj", "ply"):
        stems = list(names)
        if len(set(stems)) != len(stems):
            seen: dict[str, int] = {}
            stems = []
            for s in names:
                seen[s] = seen.get(s, 0) + 1
                stems.append(s if seen[s] == 1 else f"{s}-{seen[s]}")
        return [outdir / f"{s}.{fmt}" for s in stems]
    return [outdir / f"sequence.{fmt}"]


def export_sequence(outdir: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
                    names: Sequence[str], fmt: str = "obj", *, force: bool = False,
                    normals: bool = False) -> Work[list[Path]]:
    """Write ``vertices (frames, n, 3)`` with ``faces (m, 3)`` as ``fmt`` into ``outdir``.

    A generator: yields one :class:`Progress` per file written and returns
    the list of paths.  Raises :class:`ExportError` before writing anything if
    an output exists and ``force`` is False.
    """
    V = np.asarray(vertices, np.float64)
    if V.ndim != 3 or V.shape[2] != 3:
        raise ExportError(f"vertices must be (frames, n, 3), got {V.shape}")
    if len(names) != len(V):
        raise ExportError(f"{len(names)} names for {len(V)} frames")
    paths = output_paths(outdir, names, fmt)
    existing = [p for p in paths if p.exists()]
    if existing and not force:
        raise ExportError(f"{existing[0]}: already exists ({len(existing)} of {len(paths)} outputs do); "
                          "pass --force to overwrite, or choose another folder.")
    Path(outdir).mkdir(parents=True, exist_ok=True)
    F = np.asarray(faces, np.int64)
    if fmt in ("obj", "ply"):
        writer = write_obj if fmt == "obj" else write_ply
        for i, (p, X) in enumerate(zip(paths, V)):
            writer(p, X, F, vertex_normals(X, F) if normals else None)
            yield Progress("export", i + 1, len(paths), p.name)
    else:
        atomic_save_npz(paths[0], vertices=V, faces=F, names=np.asarray(list(names), dtype=str))
        yield Progress("export", 1, 1, paths[0].name)
    return paths
