"""``dtviewer check --json`` says what the text report's warning says of poses in another unit than
the source reference (the median ratio of their edges' lengths to the reference's beyond 2 times):
``pose_units`` with the poses concerned, their ratio and the warning line itself."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import MeshWarning, load_mesh, load_poses, pose_scales, write_obj
from meshes import cylinder, rotation


@pytest.fixture
def tube(tmp_path):
    V, F = cylinder(16, 12)
    write_obj(tmp_path / "ref.obj", V, F)
    (tmp_path / "m.json").write_text(json.dumps({"format": "dtviewer-markers", "version": 1, "markers": [
        {"source": i, "target": i} for i in range(0, len(V), 17)]}))
    return V, F


def check(capsys, tmp_path, *more):
    code = main(["check", "--source", str(tmp_path / "ref.obj"), "--target", str(tmp_path / "ref.obj"),
                 "--markers", str(tmp_path / "m.json"), *map(str, more)])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_names_the_poses_in_another_unit_as_the_warning_does(capsys, tmp_path, tube):
    V, F = tube
    R = rotation([1, 2, 3], 0.7)
    write_obj(tmp_path / "mixed" / "a.obj", V @ R.T + [5.0, -3.0, 2.0], F)      # the reference's unit
    write_obj(tmp_path / "mixed" / "b.obj", (V @ R.T) / 100.0, F)                # centimetres -> metres
    write_obj(tmp_path / "mixed" / "c.obj", V * 2.54 + 1.0, F)                   # inches
    code, out, err = check(capsys, tmp_path, "--poses", tmp_path / "mixed", "--json")
    assert code in (0, 1)
    units = json.loads(out)["pose_units"]
    warning = (f"{tmp_path / 'mixed' / 'b.obj'}: its edges are 1/100 as long as the reference "
               f"{tmp_path / 'ref.obj'}'s (the median ratio of their lengths; 2 of the 3 poses, this one first): "
               "a pose keeps the reference's size within 2 times, so the poses look exported in another unit; "
               "export them in the reference's unit (scale by 100).")
    assert units["band"] == 2.0 and units["warning"] == warning
    assert [(u["index"], u["name"], u["file"]) for u in units["other_unit"]] == \
        [(1, "b", str(tmp_path / "mixed" / "b.obj")), (2, "c", str(tmp_path / "mixed" / "c.obj"))]
    # each pose's median edge-length ratio as read (the OBJ files keep about 9 digits)
    with pytest.warns(MeshWarning):
        read = load_poses(tmp_path / "mixed", load_mesh(tmp_path / "ref.obj"))
    scales = pose_scales(read.vertices, load_mesh(tmp_path / "ref.obj"))
    assert [u["edge_ratio"] for u in units["other_unit"]] == [float(scales[1]), float(scales[2])]
    assert [u["scale_by"] for u in units["other_unit"]] == [float(1 / scales[1]), float(1 / scales[2])]
    np.testing.assert_allclose(scales, [1.0, 0.01, 2.54], rtol=1e-8)
    # the line on stderr is the same, with --json as without
    assert err.splitlines().count(f"dtviewer: warning: {warning}") == 1
    _, text, text_err = check(capsys, tmp_path, "--poses", tmp_path / "mixed")
    assert text_err.splitlines().count(f"dtviewer: warning: {warning}") == 1


def test_json_pose_units_without_poses_and_with_poses_of_the_reference_unit(capsys, tmp_path, tube):
    V, F = tube
    write_obj(tmp_path / "ok" / "a.obj", V @ rotation([0, 1, 0], 2.0).T + 40.0, F)
    write_obj(tmp_path / "ok" / "b.obj", V * [2, 2 ** -0.5, 2 ** -0.5], F)      # stretched 2x, its volume kept
    code, out, err = check(capsys, tmp_path, "--poses", tmp_path / "ok", "--json")
    assert json.loads(out)["pose_units"] == {"band": 2.0, "warning": None, "other_unit": []}
    assert "another unit" not in err
    code, out, _ = check(capsys, tmp_path, "--json")
    assert code == 0 and json.loads(out)["pose_units"] is None
