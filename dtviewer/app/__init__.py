"""The Qt viewer (PySide6, pyvista; pyvistaqt for the GL canvas).

``state``, ``project``, ``autosave``, ``colors`` and ``playback`` (the transfer session and its
solver thread) are Qt-free; the widgets (``canvas``, ``views``, the panels, ``timeline``,
``main_window``) and ``worker`` import PySide6.
"""
