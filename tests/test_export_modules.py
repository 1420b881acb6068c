"""The export modules' dependencies point one way: :mod:`dtviewer.core.export` writes USD through
:mod:`dtviewer.core.usd`, and nothing usd imports (anywhere in its code, lazily or not, through any
core module) is the export module: what both need is in a module both import
(:mod:`dtviewer.core.up_axis`)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import dtviewer.core

CORE = Path(dtviewer.core.__file__).parent


def core_imports(name: str) -> set[str]:
    """The core modules module ``name``'s code imports, at its top or in a function."""
    out = set()
    for node in ast.walk(ast.parse((CORE / f"{name}.py").read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            out.update([node.module.split(".")[0]] if node.module else [a.name for a in node.names])
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dtviewer.core."):
            out.add(node.module.split(".")[2])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[2] for a in node.names if a.name.startswith("dtviewer.core."))
    return {m for m in out if (CORE / f"{m}.py").is_file()}


def reached(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        for m in core_imports(todo.pop()) - seen:
            seen.add(m)
            todo.append(m)
    return seen


def test_usd_never_imports_the_export_module():
    assert "usd" in core_imports("export")
    assert "up_axis" in core_imports("usd") and "up_axis" in core_imports("export")
    assert "export" not in reached("usd")


@pytest.mark.parametrize("writer", ["export", "usd"])
def test_both_modules_refuse_an_up_axis_with_the_same_words(tmp_path, writer):
    import numpy as np

    from dtviewer.core.export import ExportError, export_sequence
    from dtviewer.core.progress import run

    V = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]])
    F = np.array([[0, 1, 2]])
    if writer == "usd":
        pytest.importorskip("pxr")
        from dtviewer.core.usd import UsdError, usd_sequence_iter

        where, error = tmp_path / "out.usda", UsdError
        with pytest.raises(UsdError) as err:
            usd_sequence_iter(where, F, V, ["f"], up_axis="x")
    else:
        where, error = tmp_path / "out", ExportError
        with pytest.raises(ExportError) as err:
            run(export_sequence(where, V, F, ["f"], "obj", up_axis="x"))
    assert type(err.value) is error
    assert str(err.value) == (f"{where}: up axis 'x'; choose y (the default) or z (a Z-up target: Blender, many "
                              "scans and CAD)")
    assert not where.exists()
