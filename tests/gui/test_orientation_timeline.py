"""The viewer carries the deformation onto a target turned by an axis rotation (Z-up vs Y-up) as
the command line does (the same Transfer), and its timeline line says so with the command line's
words."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.gui, pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")]


def test_turned_target_in_the_viewer(window, qtbot, tmp_path):
    import trimesh

    from dtviewer.core.align import turn_points
    from dtviewer.core.correspondence import Correspondence, markers_hash, mesh_hash
    from dtviewer.core.meshio import PoseSequence, bbox_diagonal, load_mesh, write_obj
    from dtviewer.core.transfer import Transfer, identity_mapping

    s = trimesh.creation.icosphere(2)
    V = np.asarray(s.vertices) * [1.6, 1.0, 0.7] + 0.15 * np.c_[np.sin(3 * s.vertices[:, 1]),
                                                              np.zeros(len(s.vertices)), s.vertices[:, 0] ** 2]
    F = np.asarray(s.faces, np.int64)
    C = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])                  # +90 deg about X: Y-up -> Z-up
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", (V * [1.2, 0.9, 1.1]) @ C.T, F)
    source, target = load_mesh(tmp_path / "src.obj"), load_mesh(tmp_path / "tgt.obj")
    V = source.vertices
    P = V.copy()
    P[:, 1] += 0.4 * np.maximum(P[:, 0], 0) ** 2
    st = window.state
    st.clear()
    st.set_mesh("source", source)
    st.set_mesh("target", target)
    st.set_poses(PoseSequence(np.stack([V, P]), ["rest", "bent"], [None, None]))
    st.set_correspondence(Correspondence(
        pairs=identity_mapping(len(F)), deformed=V, params={}, source_hash=mesh_hash(V, F),
        target_hash=mesh_hash(target.vertices, F), markers_hash=markers_hash(np.zeros((0, 2), np.int64))))
    window.set_pose(1)
    pb = window.playback
    qtbot.waitUntil(lambda: pb.session is not None and getattr(pb.session, "transfer", None) is not None
                    and pb.shown == 1, timeout=60000)
    info = window.timeline.info
    assert ("note: the target is turned 90 deg about +X relative to the source (the source's +Y is the "
            "target's +Z, its +Z the target's -Y, e.g. Y-up vs Z-up): the deformation is carried turned the "
            "same way") in info.text()
    # the frame shown is the unturned target's result turned
    base = Transfer((turn_points(target.vertices, C.T), F), None, source=source).pose(P)   # turned back exactly
    diag = bbox_diagonal(target.vertices)
    assert np.abs(pb.session.cache[1] - turn_points(base, C)).max() <= 1e-9 * diag
    shown = np.asarray(window.right.poly.points, np.float64)      # the view holds float32
    assert np.abs(shown - turn_points(base, C)).max() <= 1e-6 * diag


def _solve(window, qtbot):
    from PySide6.QtCore import Qt

    panel = window.corr_panel
    said = []
    panel.landed.connect(said.append)
    button = panel.solve_button
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton, pos=button.rect().center())
    qtbot.waitUntil(lambda: window.state.correspondence is not None and bool(said), timeout=60000)
    panel.landed.disconnect(said.append)
    return said[-1]


def test_a_solve_says_the_turn_the_mirror_and_the_rewound_faces(window, qtbot):
    """A real Solve: its status line says what the command line warns (the target turned or
    mirrored, faces wound against their neighbours)."""
    import trimesh

    from dtviewer.core.meshio import Mesh

    s = trimesh.creation.icosphere(3)
    V, F = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
    V = V * [1.6, 1.0, 0.7] + 0.15 * np.c_[np.sin(3 * V[:, 1]), np.zeros(len(V)), V[:, 0] ** 2]
    flip = np.flatnonzero(V[F].mean(axis=1)[:, 0] > 0.3)
    mixed = F.copy()
    mixed[flip] = mixed[flip][:, ::-1]
    C = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    st = window.state
    for target in (Mesh((V * [1.3, 1, 1]) @ C.T, mixed, name="turned"), Mesh(V * [1, 1, -1], F[:, ::-1], name="mirror")):
        st.clear()
        st.set_mesh("source", Mesh(V, F, name="src"))
        st.set_mesh("target", target)
        for i in (0, 3, 7, 11, 50, 120, 300, 500):
            st.add_marker(i, i)
        line = _solve(window, qtbot)
        report = st.correspondence.report
        head = f"correspondence solved: {len(st.correspondence.pairs)} triangle pairs; "
        if target.name == "turned":
            assert report["orientation_message"].startswith("the target is turned 90 deg about +X")
            assert line == (head + "note: " + report["orientation_message"] + f"; warning: {len(flip):,} target faces "
                            "are wound against their neighbours: the correspondence treats them as turned; fix the "
                            "normals in the modeller, e.g. Recalculate Outside")
        else:
            assert report["orientation_message"].startswith("the target is mirrored relative to the source")
            assert line == head + "warning: " + report["orientation_message"]


def test_a_solve_says_the_markers_fit_no_similarity(window, qtbot):
    """A real Solve onto the same mesh with its vertices renumbered (a re-export that did not keep
    the vertex order): the status line says the markers fit no rotation and scale, first."""
    import trimesh

    from dtviewer.core.meshio import Mesh

    s = trimesh.creation.icosphere(3)
    V, F = np.asarray(s.vertices, np.float64) * [1.6, 1.0, 0.7], np.asarray(s.faces, np.int64)
    perm = np.random.default_rng(3).permutation(len(V))          # new index -> old vertex
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    st = window.state
    st.clear()
    st.set_mesh("source", Mesh(V, F, name="src"))
    st.set_mesh("target", Mesh(V[perm], inv[F], name="renumbered"))
    for i in range(0, 640, 32):
        st.add_marker(i, i)
    line = _solve(window, qtbot)
    text = st.correspondence.report["markers_unrelated"]
    assert text.startswith("the 20 markers fit no rotation and scale between the meshes")
    head = f"correspondence solved: {len(st.correspondence.pairs)} triangle pairs; "
    assert line.startswith(head + "warning: " + text)
