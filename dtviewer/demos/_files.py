"""Writing a demo scene's files (shared by the scene generators)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_scene(outdir, files: dict[str, str], data, note: str, source_label: str,
                target_label: str) -> dict[str, Path]:
    """Write the source and target OBJ, the poses ``.npz`` and the markers of ``data`` into
    ``outdir`` under the names in ``files``; returns every path of ``files`` (extra keys included,
    for the caller to write)."""
    from dtviewer.core.atomic import atomic_save_npz
    from dtviewer.core.markers import Markers, save_markers
    from dtviewer.core.meshio import write_obj

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = {key: outdir / fname for key, fname in files.items()}
    write_obj(paths["source"], data.source_vertices, data.source_faces, header=f"{note}\n{source_label}")
    write_obj(paths["target"], data.target_vertices, data.target_faces, header=f"{note}\n{target_label}")
    atomic_save_npz(paths["poses"], vertices=data.poses.astype(np.float32), names=np.asarray(data.pose_names))
    save_markers(paths["markers"], Markers(data.marker_pairs, data.marker_names))
    return paths
