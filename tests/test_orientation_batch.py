"""The batch carries the deformation onto a character turned by an axis rotation as ``dtviewer
transfer`` does (the same Transfer), keeps the note in its report, and warns for a turn near no axis
rotation."""

from __future__ import annotations

import json

import numpy as np
from scipy.spatial.transform import Rotation

from dtviewer.cli import main
from dtviewer.core.align import turn_points
from dtviewer.core.meshio import bbox_diagonal, load_mesh, write_obj
from dtviewer.core.transfer import Transfer

from test_orientation import TURNS, blob


def test_batch_turned_and_skewed_characters(tmp_path, capfd):
    V, F = blob(2)
    write_obj(tmp_path / "src.obj", V, F)
    src = load_mesh(tmp_path / "src.obj")
    V = src.vertices
    T = V * [1.2, 0.9, 1.1]
    C = TURNS["x90"]
    write_obj(tmp_path / "zup.obj", T @ C.T, F)
    write_obj(tmp_path / "skew.obj", V @ Rotation.from_euler("y", 37, degrees=True).as_matrix().T, F)
    P = V.copy()
    P[:, 1] += 0.4 * np.maximum(P[:, 0], 0) ** 2
    np.savez(tmp_path / "bend.npz", vertices=P[None], names=np.asarray(["bent"]))
    (tmp_path / "job.toml").write_text("\n".join([
        "version = 1", "[options]", 'format = "npz"', "[sources]", 'blob = "src.obj"',
        "[[characters]]", 'name = "zup"', 'target = "zup.obj"',
        "[[characters]]", 'name = "skew"', 'target = "skew.obj"',
        "[[clips]]", 'name = "bend"', 'source = "blob"', 'poses = "bend.npz"']) + "\n")
    assert main(["batch", str(tmp_path / "job.toml"), "-o", str(tmp_path / "out"), "-q", "--workers", "1"]) == 0
    err = capfd.readouterr().err
    report = {r["character"]: r for r in json.loads((tmp_path / "out" / "batch-report.json").read_text())["pairs"]}
    assert report["zup"]["orientation"].startswith("the target is turned 90 deg about +X relative to the source")
    assert not any("turned" in w for w in report["zup"].get("warnings", []))
    skew = [w for w in report["skew"]["warnings"] if "turned 37 deg about +Y" in w]
    assert len(skew) == 1 and f"batch: skew/bend: warning: {skew[0]}" in err.splitlines()
    # the turned character's frame is the unturned one's turned
    zup = load_mesh(tmp_path / "zup.obj")
    want = turn_points(Transfer((turn_points(zup.vertices, C.T), F), None, source=src).pose(P), C)
    outs = sorted((tmp_path / "out").rglob("*.npz"))
    got = [np.load(p)["vertices"] for p in outs if "zup" in str(p)]
    assert len(got) == 1
    assert np.abs(got[0][0] - want).max() <= 1e-9 * bbox_diagonal(zup.vertices)
