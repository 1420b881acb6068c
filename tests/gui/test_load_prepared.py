"""File > Load target (and a project's meshes) prepare on the worker that reads the file what the
view computed on the GUI thread before drawing it: the faces in VTK's layout, the vertex-normals
operator and the reference's normals (about 1 s of the GUI thread at 700,000 triangles).  The view
draws exactly what it drew."""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytestmark = pytest.mark.gui


def test_load_target_builds_the_normals_off_the_gui_thread_and_draws_the_same(window, demo, tmp_path, monkeypatch,
                                                                             dialogs):
    from dtviewer.app.vtk_arrays import faces_to_vtk
    from dtviewer.core import meshio
    from dtviewer.core.meshio import write_obj

    scene = demo[0]
    write_obj(tmp_path / "tgt.obj", scene.target.vertices, scene.target.faces)
    built, real = [], meshio.VertexNormals.__init__

    def init(self, *a, **k):
        built.append(threading.current_thread() is threading.main_thread())
        real(self, *a, **k)

    monkeypatch.setattr(meshio.VertexNormals, "__init__", init)
    st = window.state
    st.clear()
    window.load_target(tmp_path / "tgt.obj")
    assert st.target is not None and built == [False]          # built once, on the worker
    assert "display" not in st.target.__dict__                 # taken by the view: not kept with the mesh
    view = window.right
    expected = meshio.vertex_normals(st.target.vertices, st.target.faces)
    np.testing.assert_array_equal(np.asarray(view.poly.point_data["Normals"]), expected)
    np.testing.assert_array_equal(np.asarray(view.poly.faces), faces_to_vtk(st.target.faces))
    st.clear()
