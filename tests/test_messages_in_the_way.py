"""An output path blocked by something already there names what it is and the fix: a tester saw
``afile: already exists`` (a file where the output's folder should be: ``-o afile/c.npz``) and
``dang_out: already exists`` (a symbolic link to nothing), neither with a fix."""

from __future__ import annotations

import errno
import os

from dtviewer.cli import main
import numpy as np

from dtviewer.core.errors import os_error_message
from dtviewer.core.markers import Markers, save_markers
from dtviewer.core.meshio import write_obj
from meshes import cylinder


def _cli(capsys, *args) -> tuple[int, str]:
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def test_a_file_where_the_output_folder_should_be(tmp_path, capsys):
    V, F = cylinder(8, 6)
    write_obj(tmp_path / "s.obj", V, F)
    write_obj(tmp_path / "t.obj", V * 1.2, F)
    idx = np.array([0, 5, 20, len(V) - 1])
    save_markers(tmp_path / "m.cons", Markers(np.stack([idx, idx], 1)))
    (tmp_path / "afile").write_text("x")
    code, err = _cli(capsys, "correspond", "--source", tmp_path / "s.obj", "--target", tmp_path / "t.obj",
                     "--markers", tmp_path / "m.cons", "-o", tmp_path / "afile" / "c.npz", "-q")
    assert code == 2
    assert err.strip().splitlines()[-1] == (
        f"dtviewer: error: {tmp_path / 'afile'}: a file of that name is in the way; remove it or choose "
        "another path")
    assert (tmp_path / "afile").read_text() == "x"


def test_each_kind_of_thing_in_the_way(tmp_path):
    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    os.symlink("nowhere", tmp_path / "l")
    os.symlink(tmp_path / "d", tmp_path / "ld")
    said = {name: os_error_message(FileExistsError(errno.EEXIST, "File exists", str(tmp_path / name)))
            for name in ("f", "d", "l", "ld", "gone")}
    assert said == {
        "f": f"{tmp_path / 'f'}: a file of that name is in the way; remove it or choose another path",
        "d": f"{tmp_path / 'd'}: a folder of that name is in the way; remove it or choose another path",
        "l": f"{tmp_path / 'l'}: is a symbolic link to 'nowhere', which does not exist; remove the link or "
             "choose another path",
        "ld": f"{tmp_path / 'ld'}: a folder of that name is in the way; remove it or choose another path",
        "gone": f"{tmp_path / 'gone'}: already exists",      # nothing there any more: the plain words
    }
