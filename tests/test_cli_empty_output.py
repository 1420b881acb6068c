"""``-o ""`` is refused in one line: ``Path("")`` is ``.``, and the run wrote into the current folder."""

from __future__ import annotations

import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder


@pytest.mark.parametrize("command", ["transfer", "batch"])
def test_an_empty_output_path_is_refused_and_nothing_is_written(tmp_path, monkeypatch, capsys, command):
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "pose.obj", bend_twist(V, 0.3, 0.1), F)
    (tmp_path / "job.toml").write_text('[[characters]]\ntarget = "src.obj"\n[[clips]]\nsource = "src.obj"\n'
                                       'poses = "pose.obj"\n')
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    args = (["transfer", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "src.obj"),
             "--poses", str(tmp_path / "pose.obj")] if command == "transfer" else ["batch", str(tmp_path / "job.toml")])
    assert main([*args, "-o", "", "-q"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "dtviewer: error: -o/--output is empty; give an output folder (-o . for the current folder)"]
    assert list(cwd.iterdir()) == []
