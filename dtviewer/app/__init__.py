"""The Qt viewer (PySide6 + pyvistaqt).

``state``, ``project``, ``autosave`` and ``colors`` are Qt-free; the widgets
(``views``, ``markers_panel``, ``correspondence_panel``, ``main_window``) and
``worker`` import PySide6.
"""
