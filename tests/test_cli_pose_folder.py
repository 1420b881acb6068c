"""``dtviewer transfer --poses FOLDER`` leaves out the folder's --target file as it leaves out the
--source file: the references are no poses. A target of the source's topology in the poses' folder
was transferred as one more frame (the paper's folder, whose camel-reference.obj has other vertices,
failed on its vertex count)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from dtviewer.core.meshio import load_mesh, write_obj
from meshes import bend_twist, cylinder


def dtv(*args):
    return subprocess.run([sys.executable, "-m", "dtviewer", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "default"})


def test_the_poses_folder_leaves_out_the_target_file(tmp_path):
    V, F = cylinder(12, 8)
    data = tmp_path / "data"
    write_obj(data / "src.obj", V, F)
    write_obj(data / "tgt.obj", V * [1.0, 1.5, 1.5], F)        # the source's topology: it fits as a pose
    for i, a in enumerate((0.2, 0.5, 0.8), start=1):
        write_obj(data / f"walk-{i}.obj", bend_twist(V, a, a / 2), F)
    out = dtv("transfer", "--source", data / "src.obj", "--target", data / "tgt.obj", "--poses", data,
              "-o", tmp_path / "out", "--json", "-q")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert [os.path.basename(p) for p in info["outputs"]] == ["walk-1.obj", "walk-2.obj", "walk-3.obj"]
    assert f"tgt.obj: the target reference, matched by {data}; it is not a pose, so it was left out" in out.stderr
    assert f"src.obj: the source reference, matched by {data}; it is not a pose, so it was left out" in out.stderr
    # the same frames as the pose files named one by one
    out2 = dtv("transfer", "--source", data / "src.obj", "--target", data / "tgt.obj", "--poses",
               *(data / f"walk-{i}.obj" for i in (1, 2, 3)), "-o", tmp_path / "out2", "--json", "-q")
    assert out2.returncode == 0, out2.stderr
    for a, b in zip(info["outputs"], json.loads(out2.stdout)["outputs"]):
        np.testing.assert_array_equal(load_mesh(a).vertices, load_mesh(b).vertices)


def test_a_folder_of_only_the_references_is_refused_naming_both(tmp_path):
    V, F = cylinder(12, 8)
    data = tmp_path / "data"
    write_obj(data / "src.obj", V, F)
    write_obj(data / "tgt.obj", V * [1.0, 1.5, 1.5], F)
    out = dtv("transfer", "--source", data / "src.obj", "--target", data / "tgt.obj", "--poses", data,
              "-o", tmp_path / "out", "-q")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].endswith(
        f"{data}: matches only the source reference {data / 'src.obj'} and the target reference "
        f"{data / 'tgt.obj'}; pass the pose files.")
    assert not (tmp_path / "out").exists()
