"""A project copied into another folder that holds other files of the same names: the path relative
to the project's folder is taken first (a project moved or copied with its files finds them there),
and when the file it names there is another than the one the project was saved with, which exists
too where it was, the notes say so, naming both; it opened the other file without a word (another
character's mesh under the project's markers and pins)."""

from __future__ import annotations

import shutil
from pathlib import Path

from dtviewer.app.project import Project, read_project, write_project
from dtviewer.core.meshio import write_obj

from meshes import cylinder


def _saved(root: Path) -> Path:
    V, F = cylinder(8, 4)
    (root / "A").mkdir()
    write_obj(root / "A" / "src.obj", V, F)
    write_obj(root / "A" / "camel.obj", V * 2.0, F)
    path = root / "A" / "p.dtvproj"
    write_project(path, Project(source=root / "A" / "src.obj", target=root / "A" / "camel.obj"))
    return path


def test_a_relative_path_naming_another_file_than_the_saved_one_is_said(tmp_path):
    path = _saved(tmp_path)
    (tmp_path / "B").mkdir()
    shutil.copyfile(tmp_path / "A" / "src.obj", tmp_path / "B" / "src.obj")           # the same file, copied
    V, F = cylinder(8, 4)
    write_obj(tmp_path / "B" / "camel.obj", V * 3.0 + 0.125, F)                        # another character
    shutil.copyfile(path, tmp_path / "B" / "p.dtvproj")
    p = read_project(tmp_path / "B" / "p.dtvproj")
    assert (p.source, p.target) == (tmp_path / "B" / "src.obj", tmp_path / "B" / "camel.obj")
    assert p.located == [f"the target mesh camel.obj was read from {tmp_path / 'B' / 'camel.obj'} (the project's "
                         f"path for it, 'camel.obj', from its folder), which is another file than "
                         f"{(tmp_path / 'A' / 'camel.obj').as_posix()}, the one the project was saved with, which "
                         "is there too: if that one is meant, open the project from the folder it was saved in"]


def test_a_project_copied_with_its_files_or_opened_where_it_was_saved_says_nothing(tmp_path):
    path = _saved(tmp_path)
    assert read_project(path).located == []
    shutil.copytree(tmp_path / "A", tmp_path / "C")                   # the folder copied: the same bytes
    p = read_project(tmp_path / "C" / "p.dtvproj")
    assert (p.target, p.located) == (tmp_path / "C" / "camel.obj", [])


def test_a_saved_place_that_is_not_absolute_is_not_read_from_the_working_folder(tmp_path, monkeypatch):
    # a hand-edited (or foreign) "absolute" entry holding a relative path: it was looked up from the
    # viewer's working folder, and a file of that name there was opened as the project's target
    import json

    path = _saved(tmp_path)
    data = json.loads(path.read_text())
    data["absolute"]["target"] = "camel.obj"
    (tmp_path / "B").mkdir()
    (tmp_path / "B" / "p.dtvproj").write_text(json.dumps(data))
    shutil.copyfile(tmp_path / "A" / "src.obj", tmp_path / "B" / "src.obj")
    (tmp_path / "cwd").mkdir()
    shutil.copyfile(tmp_path / "A" / "camel.obj", tmp_path / "cwd" / "camel.obj")
    monkeypatch.chdir(tmp_path / "cwd")
    p = read_project(tmp_path / "B" / "p.dtvproj")
    assert (p.target, p.located) == (tmp_path / "B" / "camel.obj", [])
