"""A new target (or source) of another vertex count is another mesh: the markers it keeps (those
whose vertex number still fits) mark other places on it, and a dialog says so, naming both meshes
and the fix.  Only the dropped ones were named, in the status bar, as if the kept ones were right."""

from __future__ import annotations

import numpy as np
import pytest

from test_recovery_changed import write_meshes

pytestmark = pytest.mark.gui


def smaller_target(scene, path):
    """The creature's target cut to the faces of its first half of vertices (another mesh)."""
    from dtviewer.core.meshio import write_obj

    V, F = scene.target.vertices, scene.target.faces
    keep = F[(F < len(V) // 2).all(axis=1)]
    used = np.unique(keep)
    index = np.full(len(V), -1)
    index[used] = np.arange(len(used))
    write_obj(path, V[used], index[keep])
    return len(used)


def test_markers_kept_on_a_target_of_another_vertex_count_are_said_in_a_dialog(window, tmp_path, dialogs):
    scene = write_meshes(tmp_path)
    n_small = smaller_target(scene, tmp_path / "small.obj")
    st = window.state
    st.clear()
    window.load_source(tmp_path / "src.obj")
    window.load_target(tmp_path / "tgt.obj")
    n_target = st.target.n_vertices
    st.add_marker(1, 2, "fits")
    st.add_marker(3, n_small - 1, "fits too")
    st.add_marker(5, n_target - 1, "beyond")
    window.load_target(tmp_path / "tgt.obj")            # the same mesh again: nothing to say
    assert [t for t, _ in dialogs.warnings if t == "Markers kept"] == []
    before = [(m.source, m.target, m.name) for m in st.markers]
    window.load_target(tmp_path / "small.obj")
    assert st.target.n_vertices == n_small
    assert [m.name for m in st.markers] == ["fits", "fits too"]
    said = [text for title, text in dialogs.warnings if title == "Markers kept"]
    assert len(said) == 1
    assert said[0].startswith("2 markers were kept with target vertex numbers of the previous target (tgt, "
                              f"{n_target} vertices); on small ({n_small} vertices) they mark other places.")
    assert "Markers > Load markers" in said[0] and "Ctrl+Z" in said[0]
    window.undo()
    assert [(m.source, m.target, m.name) for m in st.markers] == before
