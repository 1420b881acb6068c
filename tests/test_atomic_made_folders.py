"""An export that does not complete (cancelled, failed) leaves the folders it made for its output
folder as they were: StagedOutput removes the folders it made (the output folder and its missing
parents) when they are left empty, never one that existed before nor one another process put a
file in; the export in a child process removes them through the same StagedOutput."""

from __future__ import annotations

import numpy as np
import pytest

from meshes import export_scene


@pytest.fixture(scope="module")
def scene():
    return export_scene()


def _tree(root):
    """Every path under ``root`` (hidden ones included), relative, sorted."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _thread_export(scene, out, poses=None):
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    source, target, scene_poses, names = scene
    return export_transfer_iter(out, target, scene_poses if poses is None else poses, names,
                                transfer=Transfer.prepare(target, None, source=source))


def _nan_poses(scene):
    poses = np.array(scene[2])
    poses[2, 0, 0] = np.nan                  # frame walk-3 fails after the others are staged
    return poses


@pytest.mark.parametrize("existing", ["", "a", "a/b"])
def test_a_cancelled_export_on_the_thread_leaves_the_tree_as_it_was(scene, tmp_path, existing):
    """The generator closed (the dialog's cancel) after the first file is staged: the folders the
    export made are gone, those that were there stay."""
    if existing:
        (tmp_path / existing).mkdir(parents=True)
    before = _tree(tmp_path)
    out = tmp_path / "a" / "b" / "out"
    work = _thread_export(scene, out)
    for item in work:
        if item.phase == "export" and item.done >= 1:
            break
    else:
        raise AssertionError("the export ended before writing a file")
    assert (out / ".dtviewer.lock").exists()           # the export made the folders and held them
    work.close()
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("existing", ["", "a"])
def test_a_failed_export_on_the_thread_leaves_the_tree_as_it_was(scene, tmp_path, existing):
    from dtviewer.core.export import ExportError
    from dtviewer.core.progress import run

    if existing:
        (tmp_path / existing).mkdir()
    before = _tree(tmp_path)
    with pytest.raises(ExportError, match=r"walk-3.*NaN or inf.*nothing was written"):
        run(_thread_export(scene, tmp_path / "a" / "b" / "out", _nan_poses(scene)))
    assert _tree(tmp_path) == before


def test_a_folder_another_process_put_a_file_in_is_kept_with_its_parents(tmp_path):
    from dtviewer.core.atomic import StagedOutput

    out = tmp_path / "a" / "b" / "out"
    with pytest.raises(RuntimeError, match="stop"):
        with StagedOutput(out, ["x.obj"]) as staged:
            staged.path("x.obj").write_text("v 0 0 0\n")
            (tmp_path / "a" / "b" / "theirs.txt").write_text("someone else's")
            raise RuntimeError("stop")
    assert _tree(tmp_path) == ["a", "a/b", "a/b/theirs.txt"]


def test_a_committed_output_keeps_its_folders(tmp_path):
    from dtviewer.core.atomic import StagedOutput

    out = tmp_path / "a" / "out"
    with StagedOutput(out, ["x.obj"]) as staged:
        staged.path("x.obj").write_text("v 0 0 0\n")
        staged.commit({"format": "obj"})
    assert _tree(tmp_path) == ["a", "a/out", "a/out/manifest.json", "a/out/x.obj"]


def test_a_failed_export_in_the_child_leaves_the_tree_as_it_was(scene, tmp_path):
    """The child's export fails (it says so, and is not killed): its own StagedOutput removes the
    folders it made."""
    from dtviewer.core.export import ExportError
    from dtviewer.core.export_process import export_in_child
    from dtviewer.core.progress import run

    source, target, _, names = scene
    (tmp_path / "a").mkdir()
    before = _tree(tmp_path)
    with pytest.raises(ExportError, match=r"walk-3.*NaN or inf"):
        run(export_in_child(tmp_path / "a" / "b" / "out", target, _nan_poses(scene), names,
                            prepare=((target, None), dict(source=source))))
    assert _tree(tmp_path) == before


def test_the_child_tidy_removes_only_the_made_folders_left_empty(tmp_path):
    """What a killed child left (its lock, a staging folder with a file) is removed, then the
    folders it made, through StagedOutput given them; the folder that existed stays."""
    from dtviewer.core.atomic import FOLDER_LOCK, STAGING_PREFIX, missing_folders
    from dtviewer.core.export_process import _tidy

    (tmp_path / "a").mkdir()
    out = tmp_path / "a" / "b" / "out"
    made = missing_folders(out)
    assert made == [out, tmp_path / "a" / "b"]
    (out / f"{STAGING_PREFIX}killed").mkdir(parents=True)
    (out / f"{STAGING_PREFIX}killed" / "walk-1.obj").write_text("v 0 0 0\n")
    (out / FOLDER_LOCK).write_text("pid 1\n")
    _tidy(out, made)
    assert _tree(tmp_path) == ["a"]


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="the signal tests' patching")
def test_an_interrupted_transfer_on_the_command_line_leaves_the_tree_as_it_was(tmp_path):
    """Ctrl-C while the command line's export writes into a nested new folder: the program ends
    interrupted and the folders it made are gone, the one that existed stays."""
    import signal

    from dtviewer.core.meshio import write_obj
    from meshes import bend_twist, cylinder
    from test_cli_interrupt import SITE, _run_and_signal

    V, F = cylinder(n_around=12, n_along=10, radius=0.3, length=2.0)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.3, 0.8], F)
    np.savez(tmp_path / "poses.npz", vertices=np.stack([bend_twist(V, 0.4, 0.2), bend_twist(V, 0.8, 0.1)]))
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "sitecustomize.py").write_text(SITE)
    (tmp_path / "out").mkdir()
    out = tmp_path / "out" / "made" / "poses"
    command = ["transfer", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "tgt.obj"),
               "--poses", str(tmp_path / "poses.npz"), "-o", str(out), "-q"]
    returncode, err = _run_and_signal(tmp_path, "sleep:dtviewer.commands.transfer:say_partial", command,
                                      signal.SIGINT)
    assert (returncode, err.splitlines()) == (130, ["dtviewer: interrupted"])
    assert (tmp_path / "stopped").exists()                     # stopped inside the export's work
    assert _tree(tmp_path / "out") == []
