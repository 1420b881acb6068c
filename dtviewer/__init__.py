"""dtviewer: deformation transfer for triangle meshes (Sumner & Popovic 2004).

``dtviewer.core`` is the pure numpy/scipy/trimesh engine; ``dtviewer.app`` is
the Qt viewer; ``dtviewer.cli`` the headless command line.
"""

__version__ = "0.1.0"
