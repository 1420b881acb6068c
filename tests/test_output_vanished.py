"""An export whose folder is removed (or moved, or replaced by another) while its files are written
must fail and put nothing in place.  Before, ``atomic_write`` made the removed staging folder (and the
output folder) again, the frames written after the removal landed in it, and the commit moved them in
under a manifest: "done" over an export missing its first frames."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from dtviewer.core.atomic import OutputError, StagedOutput, atomic_write
from dtviewer.core.export import export_sequence
from meshes import bend_twist, cylinder


def _frames(k: int = 8):
    V, F = cylinder()
    return np.stack([bend_twist(V, 0.1 * i, 0.05 * i) for i in range(k)]), F


def _run_removing(work, when, remove):
    """Drive the generator ``work``, calling ``remove()`` after its ``when``-th progress record."""
    for i, _ in enumerate(work, 1):
        if i == when:
            remove()


@pytest.mark.parametrize("how", ["removed", "replaced"])
@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_an_export_whose_folder_goes_midway_fails_and_writes_no_manifest(tmp_path, how, fmt):
    V, F = _frames()
    out = tmp_path / "shots" / "out"
    names = [f"walk-{i + 1}" for i in range(len(V))]

    def remove():
        shutil.rmtree(tmp_path / "shots")
        if how == "replaced":                   # someone makes a folder of that name again
            out.mkdir(parents=True)

    with pytest.raises(OutputError, match="removed, moved or replaced while the files were written"):
        _run_removing(export_sequence(out, V, F, names, fmt), 3, remove)
    left = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*"))
    assert left == ([] if how == "removed" else ["shots", "shots/out"])


def test_atomic_write_never_makes_a_removed_staging_folder_again(tmp_path):
    with StagedOutput(tmp_path / "out", ["a.txt", "b.txt"]) as out:
        with atomic_write(out.path("a.txt")) as fh:
            fh.write("a")
        shutil.rmtree(tmp_path / "out")
        with pytest.raises(OutputError, match="nothing was put in place"):
            with atomic_write(out.path("b.txt")) as fh:
                fh.write("b")
    assert not (tmp_path / "out").exists()


def test_a_commit_without_every_planned_file_is_refused(tmp_path):
    with pytest.raises(OutputError, match="1 of the 2 planned files were not written"):
        with StagedOutput(tmp_path / "out", ["a.txt", "b.txt"]) as out:
            with atomic_write(out.path("a.txt")) as fh:
                fh.write("a")
            out.commit({"format": "txt"})
    assert not (tmp_path / "out").exists()


def test_a_whole_export_still_commits(tmp_path):
    V, F = _frames(3)
    paths = list(export_sequence(tmp_path / "out", V, F, ["a", "b", "c"], "obj"))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.obj", "b.obj", "c.obj"]
    assert paths and all(p.phase for p in paths)
