"""The viewer never puts a marker on a vertex no face uses: a click snaps to the surface's vertices
only (such a vertex is not drawn; before, one floating in front of the mesh was the vertex nearest the
cursor and was picked), and File > Load markers refuses a file with a marker on one, naming the
file and the marker."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt

from dtviewer.core.markers import MarkerError, Markers, save_markers
from dtviewer.core.meshio import Mesh
from meshes import sym_grid
from test_editing import back_plane, load, pointer_to, settle

pytestmark = pytest.mark.gui


def plane_with_stray():
    """A back plane (z=0, vertices 1 apart) and one vertex no face uses just in front of its centre
    vertex (z=0.5, 0.03 to the side): on screen within the snap radius of the centre vertex."""
    back, F = back_plane()
    centre = int(np.flatnonzero(np.all(back == 0.0, axis=1))[0])
    V = np.vstack([back, [[0.03, 0.03, 0.5]]])
    return Mesh(V, F, name="plane"), centre, len(back)


def test_a_click_on_a_stray_vertex_picks_the_surface_vertex_nearest_it(window, qtbot):
    mesh, centre, stray = plane_with_stray()
    load(window, mesh, sym_grid(4, 3))
    view = window.left
    view.canvas.draw()
    at = view.from_world(mesh.vertices[stray])
    c = view.from_world(mesh.vertices[centre])
    assert 0 < np.hypot(*(at - c).toTuple()) <= 14          # the centre vertex is within the snap radius
    assert view.visible_points(mesh.vertices[[stray]])[0]     # nothing hides the stray vertex
    pointer_to(view.widget, at)
    assert view.hover_vertex == centre
    qtbot.mouseClick(view.widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, pos=at)
    settle()
    assert window.state.pending == ("source", centre)
    window.state.cancel_pick()


def test_loading_markers_with_one_on_a_stray_vertex_is_refused_naming_file_and_marker(window, tmp_path):
    mesh, centre, stray = plane_with_stray()
    load(window, mesh, sym_grid(4, 3))
    path = tmp_path / "m.json"
    save_markers(path, Markers(np.array([[0, 0], [stray, 5], [centre, 7]]), ["", "nose", ""]))
    with pytest.raises(MarkerError) as err:          # File > Load markers, a dropped markers file
        window.load_markers(path)
    assert str(err.value) == (f"{path}: marker 1 'nose' is on source vertex {stray}, which no face of the "
                              "source mesh uses: it is not on the surface, so it cannot be matched (the fit "
                              "would be pulled to it); move the marker to a vertex of the surface, or delete it.")
    assert window.state.markers == []
