"""The target's up axis, checked the same way by every export format (:mod:`dtviewer.core.export`
for obj, ply, npz and glb, :mod:`dtviewer.core.usd` for USD): both import it, neither imports the
other for it."""

from __future__ import annotations

#: the target's up axis: ``y`` (glTF's and the default USD stage's) or ``z`` (Blender, many scans and CAD)
UP_AXES = ("y", "z")


def check_up_axis(where: str, up_axis, error: type[Exception]) -> str:
    """``up_axis`` as ``"y"`` or ``"z"`` (either case), else ``error`` naming ``where``."""
    axis = up_axis.lower() if isinstance(up_axis, str) else up_axis
    if axis not in UP_AXES:
        raise error(f"{where}: up axis {up_axis!r}; choose y (the default) or z (a Z-up target: "
                    "Blender, many scans and CAD)")
    return axis
