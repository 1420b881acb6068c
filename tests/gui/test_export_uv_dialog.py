"""The viewer's export dialog writes a textured target's texture coordinates and says, word for
word as the command line's core call does, what the format cannot carry."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from PySide6 import QtWidgets

pytestmark = pytest.mark.gui


def textured_target(path, mesh):
    """``mesh`` as an OBJ whose faces carry per-corner texture coordinates (each face's own three:
    a seam everywhere) in two materials, each half a face group of its own (which a GLB cannot hold)."""
    V, F = mesh.vertices, mesh.faces
    lines = ["mtllib skin.mtl"] + ["v %.17g %.17g %.17g" % tuple(v) for v in V]
    uv = np.stack([(np.arange(3 * len(F)) % 97) / 97.0, (np.arange(3 * len(F)) // 97) / (3 * len(F) / 97 + 1)],
                  axis=1)
    lines += ["vt %.17g %.17g" % tuple(t) for t in uv]
    half = len(F) // 2
    for k, f in enumerate(F):
        if k in (0, half):
            lines.append("g " + ("top" if k == 0 else "bottom"))
            lines.append("usemtl " + ("skin" if k == 0 else "cloth"))
        lines.append("f " + " ".join(f"{v + 1}/{3 * k + c + 1}" for c, v in enumerate(f)))
    path.write_text("\n".join(lines) + "\n")
    (path.parent / "skin.mtl").write_text("newmtl skin\nKd 1 0 0\nnewmtl cloth\nKd 0 0 1\n")
    return uv.reshape(-1, 3, 2)


@pytest.mark.parametrize("mode", ["thread", "child"])
def test_the_dialogs_glb_carries_the_texture_coordinates_and_says_what_it_does_not(window, qtbot, demo, tmp_path,
                                                                                  monkeypatch, dialogs, mode):
    import warnings

    from dtviewer.app import export_dialog
    from dtviewer.core.meshio import load_mesh
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    scene, corr = demo
    monkeypatch.setattr(export_dialog.ExportDialog, "current_transfer", lambda self: None)
    monkeypatch.setenv("DTVIEWER_PROCESS_ABOVE", "0" if mode == "child" else str(10**9))
    window.open_demo("creature")
    path = tmp_path / "textured.obj"
    corner_uv = textured_target(path, scene.target)
    window.load_target(path)
    window.state.set_correspondence(corr)
    QtWidgets.QApplication.processEvents()
    assert window.state.target.path == path
    target = load_mesh(path)
    # what the core's export (the command line's call) says for the same export
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run(export_transfer_iter(tmp_path / "core", target, scene.poses.vertices[:2], scene.poses.names[:2],
                                 transfer=Transfer(target, corr.pairs, source=scene.source, anchor="centroid"),
                                 fmt="glb", force=True))
    expected = [str(w.message) for w in caught if "not exported" in str(w.message)]
    assert expected == [f"{path}: face groups are not exported (OBJ's g groups have no place in a GLB; export obj "
                        "or npz to keep them)"]
    out = tmp_path / "gui"
    d = window.export_dialog()
    d.format.setCurrentText("glb")
    d.first.setValue(1)
    d.last.setValue(2)
    d.folder.setText(str(out))
    d.extras.setChecked(False)
    try:
        d.export_button.click()
        d.wait(120000)
        assert d.outcome == "done", d.status.text()
        assert d.in_child is (mode == "child")
        assert d.warnings == expected
        assert d.warning.isVisible() and d.warning.text() == f"warning: {expected[0]}"
    finally:
        d.close()
    data = (out / "sequence.glb").read_bytes()
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + n])
    blob = data[20 + n + 8:]

    def acc(i, width, dt):
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        return np.frombuffer(blob, dt, a["count"] * width, view.get("byteOffset", 0)).reshape(-1, width)

    prim = doc["meshes"][0]["primitives"][0]
    T = acc(prim["attributes"]["TEXCOORD_0"], 2, "<f4")
    # a primitive per material (skin, then cloth: the faces in order)
    assert [p["material"] for p in doc["meshes"][0]["primitives"]] == [0, 1]
    assert [m["name"] for m in doc["materials"]] == ["skin", "cloth"]
    I = np.concatenate([acc(p["indices"], 1, "<u2" if doc["accessors"][p["indices"]]["componentType"] == 5123
                            else "<u4").reshape(-1, 3) for p in doc["meshes"][0]["primitives"]])
    expect = np.stack([corner_uv[..., 0], 1.0 - corner_uv[..., 1]], axis=-1).astype(np.float32)
    np.testing.assert_array_equal(T[I], expect)
    # the same bytes as the core's export of those frames
    assert data == (tmp_path / "core" / "sequence.glb").read_bytes()
