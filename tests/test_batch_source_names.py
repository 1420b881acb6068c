"""``dtviewer batch``: two different source meshes that one character's maps would know by one name
(clips giving ``a/reference.obj`` and ``b/reference.obj``: both named ``reference``) are refused when
planning.  Before, they shared ``correspondences/reference.npz``: the second clip's pairs failed on
every rerun with "made for another source mesh", a fix that did not help."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from dtviewer.cli import main
from dtviewer.core.meshio import load_mesh, write_obj

import batchdata


def _batch(job, out) -> int:
    return main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"])


def _two_folders(root: Path, stretch: float = 1.3) -> None:
    """``a/reference.obj`` (the library's tube) and ``b/reference.obj`` (the tube stretched along y
    unless ``stretch`` is 1: then a copy), one pose each."""
    batchdata.write_library(root)
    tube = load_mesh(root / "data" / "tube.obj")
    for sub, s in (("a", 1.0), ("b", stretch)):
        (root / sub).mkdir()
        V = tube.vertices * np.array([1.0, s, 1.0])
        write_obj(root / sub / "reference.obj", V, tube.faces)
        shutil.copy(root / "data" / "wave-1.obj", root / sub / "pose.obj")
        if s != 1.0:
            W = load_mesh(root / "data" / "wave-1.obj").vertices * np.array([1.0, s, 1.0])
            write_obj(root / sub / "pose.obj", W, tube.faces)


def _job(root: Path, character: str, sources: tuple[str, str]) -> Path:
    lines = ["version = 1", "[options]", 'format = "npz"',
             "[sources]", 'reference = "a/reference.obj"', "[[characters]]", character]
    for name, src in zip(("clipA", "clipB"), sources):
        lines += ["[[clips]]", f'name = "{name}"', f'source = "{src}"', f'poses = "{src.split("/")[0]}/pose.obj"'
                  if "/" in src else 'poses = "a/pose.obj"']
    job = root / "job.toml"
    job.write_text("\n".join(lines) + "\n")
    return job


FAT = 'name = "fat"\ntarget = "data/fat.obj"\nmarkers = "data/tube-fat.json"'
SAME = 'name = "same"\ntarget = "data/stretched.obj"'


def test_two_sources_of_one_file_name_are_refused_before_any_work(tmp_path, capsys):
    _two_folders(tmp_path)
    job = _job(tmp_path, FAT, ("a/reference.obj", "b/reference.obj"))
    out = tmp_path / "out"
    assert _batch(job, out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"dtviewer: error: {job}: clips 'clipA' and 'clipB' use two different source meshes named 'reference' "
        f"({tmp_path / 'a' / 'reference.obj'}, {tmp_path / 'b' / 'reference.obj'}), which character 'fat''s maps "
        "would not tell apart; name them apart in [sources] (for example a_reference = \"a/reference.obj\") and "
        "give those names as the clips' source (and in the character's markers or correspondence tables)"]
    assert not out.exists()


def test_a_path_named_like_a_sources_entry_of_another_file_is_refused(tmp_path, capsys):
    _two_folders(tmp_path)
    job = _job(tmp_path, FAT, ("reference", "b/reference.obj"))   # [sources] reference = a/..., a path b/...
    assert _batch(job, tmp_path / "out") == 2
    assert "two different source meshes named 'reference'" in capsys.readouterr().err


def test_named_apart_each_source_gets_its_own_map(tmp_path):
    _two_folders(tmp_path)
    job = _job(tmp_path, FAT, ("a/reference.obj", "b/reference.obj"))
    job.write_text(job.read_text().replace('reference = "a/reference.obj"',
                                           'a_ref = "a/reference.obj"\nb_ref = "b/reference.obj"')
                   .replace('source = "a/reference.obj"', 'source = "a_ref"')
                   .replace('source = "b/reference.obj"', 'source = "b_ref"'))
    out = tmp_path / "out"
    assert _batch(job, out) == 0
    maps = sorted(p.name for p in (out / "fat" / "correspondences").glob("*.npz"))
    assert maps == ["a_ref.npz", "b_ref.npz"]
    assert _batch(job, out) == 0      # the rerun skips both pairs, no "made for another source mesh"


def test_the_same_file_under_its_name_twice_is_fine(tmp_path):
    _two_folders(tmp_path)
    job = _job(tmp_path, FAT, ("reference", "a/reference.obj"))   # one file, by its [sources] name and path
    out = tmp_path / "out"
    assert _batch(job, out) == 0
    assert [p.name for p in (out / "fat" / "correspondences").glob("*.npz")] == ["reference.npz"]


def test_characters_without_maps_keep_sources_of_one_name(tmp_path):
    # same topology, no markers: the name is no key, so the two folders' references stay allowed
    _two_folders(tmp_path, stretch=1.0)
    job = _job(tmp_path, SAME, ("a/reference.obj", "b/reference.obj"))
    out = tmp_path / "out"
    assert _batch(job, out) == 0
    assert sorted(p.name for p in (out / "same").iterdir()) == ["clipA", "clipB"]


def test_copies_of_one_reference_in_each_clip_s_folder_share_its_map(tmp_path):
    # one folder per clip, each with its own copy of the reference: one mesh, one map, as before
    _two_folders(tmp_path, stretch=1.0)
    assert (tmp_path / "a" / "reference.obj").read_bytes() == (tmp_path / "b" / "reference.obj").read_bytes()
    job = _job(tmp_path, FAT, ("a/reference.obj", "b/reference.obj"))
    out = tmp_path / "out"
    assert _batch(job, out) == 0
    assert [p.name for p in (out / "fat" / "correspondences").glob("*.npz")] == ["reference.npz"]
    assert sorted(p.name for p in (out / "fat").iterdir()) == ["clipA", "clipB", "correspondences"]
    assert _batch(job, out) == 0


def test_names_that_differ_only_in_case_are_told_so(tmp_path, capsys):
    _two_folders(tmp_path)
    job = _job(tmp_path, FAT, ("Horse", "horse"))
    job.write_text(job.read_text().replace('reference = "a/reference.obj"',
                                           'Horse = "a/reference.obj"\nhorse = "b/reference.obj"')
                   .replace('poses = "a/pose.obj"\n[[clips]]', 'poses = "a/pose.obj"\n[[clips]]', 1))
    assert _batch(job, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"dtviewer: error: {job}: clips 'clipA' and 'clipB' use the sources 'Horse' and 'horse' "
        f"({tmp_path / 'a' / 'reference.obj'}, {tmp_path / 'b' / 'reference.obj'}), whose maps on character 'fat' "
        "would be one file, correspondences/Horse.npz (and horse.npz, where case is ignored); give the sources "
        "names that differ in more than case and in the characters a file name cannot hold"]
