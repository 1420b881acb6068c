"""Pure numerical core: numpy, scipy and trimesh only (never Qt, VTK or pyvista).

Every function takes and returns plain arrays: vertices ``(n, 3) float64``,
faces ``(m, 3) int64``.  One concept per module:

- :mod:`~dtviewer.core.atomic`: atomic file writes
- :mod:`~dtviewer.core.meshio`: mesh and pose-sequence loading and validation
- :mod:`~dtviewer.core.markers`: marker pairs (``.cons`` and JSON)
- :mod:`~dtviewer.core.gradients`: per-triangle frames and deformation gradients
- :mod:`~dtviewer.core.align`: similarity alignment from point pairs
- :mod:`~dtviewer.core.linalg`: sparse Cholesky factorization backends
- :mod:`~dtviewer.core.transfer`: deformation transfer (precompute + per pose)
- :mod:`~dtviewer.core.correspondence`: marker-driven triangle map
- :mod:`~dtviewer.core.check`: neutral-pose comparability check
- :mod:`~dtviewer.core.export`: sequence export (OBJ/PLY/NPZ/GLB)
- :mod:`~dtviewer.core.subspace`: transfer into a linear blendshape subspace
- :mod:`~dtviewer.core.progress`: progress records yielded by long work
"""
