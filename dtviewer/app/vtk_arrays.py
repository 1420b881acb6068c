"""Arrays in the layouts VTK takes (no VTK import: plain numpy, usable on workers)."""

from __future__ import annotations

import numpy as np


def faces_to_vtk(F: np.ndarray) -> np.ndarray:
    """Triangles ``F (m, 3)`` as VTK's flat cell array ``(4 m,)``: ``3, a, b, c`` per triangle."""
    F = np.asarray(F, np.int64)
    return np.hstack([np.full((len(F), 1), 3, np.int64), F]).ravel()
