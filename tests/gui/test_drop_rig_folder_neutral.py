"""A rig folder that holds the target's own mesh (or a copy of it) is read without it: a shape equal
to the neutral moves nothing and is no blendshape (a zero one makes the rig's solve singular). It was
loaded as a zero blendshape named after the target's file; it is now left out with a note naming it,
and a folder of nothing else is refused."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from test_drop_folder_kind import drop

pytestmark = pytest.mark.gui


def rig_folder(tmp_path, scene):
    """``rig/``: the target's own file ``camel.obj``, ``same.obj`` (its bytes) and two blendshapes."""
    from dtviewer.core.meshio import load_mesh, write_obj

    rig = tmp_path / "rig"
    rig.mkdir()
    write_obj(rig / "camel.obj", scene.target.vertices, scene.target.faces)
    target = load_mesh(rig / "camel.obj")
    shutil.copy(rig / "camel.obj", rig / "same.obj")
    rng = np.random.default_rng(3)
    for name in ("blink", "smile"):
        write_obj(rig / f"{name}.obj", target.vertices + rng.normal(0, 0.01, target.vertices.shape), target.faces)
    return rig, target


def drop_rig(window, scene, rig) -> int:
    """A fresh session with the demo's source and ``rig/camel.obj`` as target, then ``rig/`` dropped
    on the target view; returns how many errors the window had before the drop."""
    window.state.clear()
    window.load_source(scene.source_path)
    window.load_target(rig / "camel.obj")
    n = len(window.errors)
    drop(window, [rig], window.right)
    return n


def test_the_targets_own_mesh_in_a_rig_folder_is_no_blendshape(window, demo, dialogs, tmp_path):
    from dtviewer.core.meshio import load_mesh

    scene = demo[0]
    rig, target = rig_folder(tmp_path, scene)
    st = window.state
    n = drop_rig(window, scene, rig)
    assert window.errors[n:] == [] and dialogs.warnings == []
    assert st.rig is not None and st.rig.names == ["blink", "smile"]
    np.testing.assert_array_equal(st.rig.neutral, target.vertices)
    for k, name in enumerate(st.rig.names):
        np.testing.assert_array_equal(st.rig.basis[k], load_mesh(rig / f"{name}.obj").vertices - target.vertices)
    assert window.statusBar().currentMessage() == (
        f"rig rig: 2 blendshapes  ({rig}: camel.obj, same.obj are the neutral (the target reference camel.obj) "
        "itself, not a blendshape (a shape that moves nothing); they were left out of the rig)")


def test_a_rig_folder_of_only_the_neutral_is_refused(window, demo, dialogs, tmp_path):
    scene = demo[0]
    rig, target = rig_folder(tmp_path, scene)
    for name in ("blink", "smile"):
        (rig / f"{name}.obj").unlink()
    st = window.state
    n = drop_rig(window, scene, rig)
    assert window.errors[n:] == [("Open", f"{rig}: holds no blendshapes: camel.obj, same.obj are the neutral (the "
                                  "target reference camel.obj) itself; put the target's blendshapes there (one "
                                  "mesh per shape).")]
    assert st.rig is None
