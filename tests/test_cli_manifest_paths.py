"""``transfer``'s manifest names its inputs by absolute paths: it recorded them as typed, relative to
the folder the command ran in, which it does not record, so from the output folder (or any other)
``"source": "hr.obj"`` named no file.  Links the user named are kept, not resolved; ``batch`` records
its inputs absolute already."""

from __future__ import annotations

import json
import os

import numpy as np

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj
from dtviewer.core.subspace import TargetBasis
from dtviewer.demos import face


def scene(root):
    d = face.generate(frames=3)
    (root / "in").mkdir()
    write_obj(root / "in" / "source.obj", d.source_vertices, d.source_faces)
    write_obj(root / "in" / "target.obj", d.source_vertices * 1.25, d.source_faces)
    os.symlink(root / "in" / "target.obj", root / "in" / "hero.obj")
    np.savez(root / "in" / "poses.npz", vertices=d.poses, names=np.asarray(d.pose_names))
    TargetBasis(d.source_vertices * 1.25, d.basis * 1.25, list(face.SHAPES)).save(root / "in" / "rig.npz")
    return d


def test_a_relative_run_records_absolute_input_paths(tmp_path, monkeypatch):
    d = scene(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["transfer", "--source", "in/source.obj", "--target", "in/hero.obj", "--poses", "in/poses.npz",
                 "-o", "out/free", "-q"]) == 0
    m = json.loads((tmp_path / "out" / "free" / "manifest.json").read_text())
    assert (m["source"], m["target"], m["correspondence"]) == (
        str(tmp_path / "in" / "source.obj"), str(tmp_path / "in" / "hero.obj"), None)     # the link as named
    assert [f["source_pose"] for f in m["frames"]] == [str(tmp_path / "in" / "poses.npz")] * len(d.pose_names)
    assert main(["transfer", "--source", "in/source.obj", "--target", "in/target.obj", "--poses", "in/poses.npz",
                 "--target-basis", "in/rig.npz", "-o", "out/rig", "-q"]) == 0
    m = json.loads((tmp_path / "out" / "rig" / "manifest.json").read_text())
    assert (m["source"], m["target"], m["rig"]) == (
        str(tmp_path / "in" / "source.obj"), str(tmp_path / "in" / "target.obj"), str(tmp_path / "in" / "rig.npz"))
    assert [f["source_pose"] for f in m["frames"]] == [str(tmp_path / "in" / "poses.npz")] * len(d.pose_names)


def test_a_parent_after_a_link_names_the_file_read(tmp_path, monkeypatch):
    # in/link is a link to elsewhere/sub: in/link/../source.obj is elsewhere/source.obj, which the
    # transfer reads; the manifest named in/source.obj (another file) when '..' was dropped with the link
    d = scene(tmp_path)
    (tmp_path / "elsewhere" / "sub").mkdir(parents=True)
    write_obj(tmp_path / "elsewhere" / "source.obj", d.source_vertices, d.source_faces)
    os.symlink(tmp_path / "elsewhere" / "sub", tmp_path / "in" / "link")
    (tmp_path / "in" / "source.obj").write_text("# another file\n")
    monkeypatch.chdir(tmp_path)
    assert main(["transfer", "--source", "in/link/../source.obj", "--target", "in/./target.obj",
                 "--poses", "in//poses.npz", "-o", "out", "-q"]) == 0
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert (m["source"], m["target"]) == (str(tmp_path / "in" / "link" / ".." / "source.obj"),
                                          str(tmp_path / "in" / "target.obj"))
    assert os.path.samefile(m["source"], tmp_path / "elsewhere" / "source.obj")
    assert [f["source_pose"] for f in m["frames"]] == [str(tmp_path / "in" / "poses.npz")] * len(d.pose_names)
