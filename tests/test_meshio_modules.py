"""The mesh readers' dependencies point one way: :mod:`dtviewer.core.meshio` reads a file's
attributes through :mod:`dtviewer.core.surface`, and nothing surface imports (anywhere in its code,
lazily or not, through any core module) is meshio: the OBJ text pieces both read with are in a
module both import (:mod:`dtviewer.core.obj_text`), and the check of a file's attributes against a
mesh made from arrays, which reads the file with ``load_mesh``, is meshio's ``path_surface``."""

from __future__ import annotations

import warnings

import numpy as np

from test_export_modules import core_imports, reached


def test_surface_never_imports_meshio():
    assert "surface" in core_imports("meshio")
    assert "obj_text" in core_imports("surface") and "obj_text" in core_imports("meshio")
    assert "meshio" not in reached("surface")
    assert "meshio" not in reached("obj_text")


def test_path_surface_is_the_loaded_files_surface_and_warns_for_another_mesh(tmp_path):
    from dtviewer.core.meshio import Mesh, load_mesh, path_surface

    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                    "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    read = load_mesh(path)
    mesh = Mesh(read.vertices.copy(), read.faces.copy(), path=path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = path_surface(path, mesh.vertices, mesh.faces)
    assert got is not None and np.array_equal(got.uv, read.surface.uv)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        assert path_surface(path, mesh.vertices + 1.0, mesh.faces) is None
    assert [str(w.message) for w in said] == [
        f"{path}: texture coordinates are not exported (the mesh given with this file is not the file's: its "
        "vertices are not the mesh's (up to 1 apart); it changed since, or the mesh was edited; load the "
        "target from its file and export)"]
