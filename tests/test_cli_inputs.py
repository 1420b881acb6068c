"""No output of a run replaces one of its inputs: ``dtviewer transfer -o FOLDER --force`` into the
folder holding the poses (the source, the rig...) is refused before any work, whatever spells the
same file (``.``, a symlinked folder, a hard link)."""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj
from dtviewer.core.subspace import TargetBasis

from meshes import bend_twist, cylinder


def digest(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


@pytest.fixture
def scene(tmp_path):
    V, F = cylinder(10, 6)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.5, 1.5], F)
    anim = tmp_path / "anim"
    for i, a in enumerate((0.2, 0.5), start=1):
        write_obj(anim / f"walk-{i}.obj", bend_twist(V, a, a / 2), F)
    np.savez(anim / "sequence.npz", vertices=np.stack([bend_twist(V, a, 0.1) for a in (0.3, 0.6)]),
             names=np.asarray(["a", "b"]))
    return tmp_path


def _transfer(s, out, poses, *extra):
    return main(["transfer", "--source", str(s / "src.obj"), "--target", str(s / "tgt.obj"),
                 "--poses", *map(str, poses), "-o", str(out), "-q", "--force", *extra])


def _digests(folder) -> dict:
    return {p.name: digest(p) for p in sorted(folder.iterdir())}


def test_force_into_the_folder_of_the_poses_is_refused_and_leaves_them(scene, monkeypatch, capsys):
    anim = scene / "anim"
    before = _digests(anim)
    monkeypatch.chdir(anim)
    assert _transfer(scene, ".", ["walk-1.obj", "walk-2.obj"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["dtviewer: error: walk-1.obj: is an input of this run (the poses), which an output would "
                   "replace; choose another output folder (-o): --force never writes over an input."]
    assert _digests(anim) == before          # the poses untouched, no manifest, nothing staged


def test_npz_poses_into_their_own_folder_as_npz(scene, capsys):
    anim = scene / "anim"
    before = _digests(anim)
    assert _transfer(scene, anim, [anim / "sequence.npz"], "--format", "npz") == 2
    assert f"{anim / 'sequence.npz'}: is an input of this run (the poses)" in capsys.readouterr().err
    assert _digests(anim) == before


def test_an_alias_of_the_folder_and_a_hard_link_are_the_same_file(scene, capsys):
    anim = scene / "anim"
    os.symlink(anim, scene / "alias")
    assert _transfer(scene, scene / "alias", [anim / "walk-1.obj"]) == 2
    assert f"{scene / 'alias' / 'walk-1.obj'}: is an input of this run (the poses ({anim / 'walk-1.obj'}))" \
        in capsys.readouterr().err
    # the output folder holds a hard link to the target under the name of an output
    out = scene / "out"
    out.mkdir()
    os.link(scene / "tgt.obj", out / "walk-1.obj")
    before = digest(scene / "tgt.obj")
    assert _transfer(scene, out, [anim / "walk-1.obj"]) == 2
    assert f"{out / 'walk-1.obj'}: is an input of this run (the target ({scene / 'tgt.obj'}))" \
        in capsys.readouterr().err
    assert digest(scene / "tgt.obj") == before


def test_the_rig_path_refuses_to_replace_its_source_rig(scene, capsys):
    from dtviewer.core.meshio import load_mesh

    src = load_mesh(scene / "src.obj")
    out = scene / "rigout"
    out.mkdir()
    rig = out / "target-rig.npz"          # --source-basis writes OUTPUT/target-rig.npz
    basis = np.stack([bend_twist(src.vertices, 0.4, 0.0) - src.vertices])
    TargetBasis(src.vertices, basis, ["bend"]).save(rig)
    before = digest(rig)
    assert _transfer(scene, out, [scene / "anim" / "walk-1.obj"], "--source-basis", str(rig)) == 2
    assert f"{rig}: is an input of this run (the source rig)" in capsys.readouterr().err
    assert digest(rig) == before


def test_outputs_beside_the_inputs_but_not_over_them_are_written(scene):
    # the poses' folder is fine as long as no output is an input: npz poses written as obj frames
    anim = scene / "anim"
    assert _transfer(scene, anim, [anim / "sequence.npz"]) == 0
    assert (anim / "a.obj").is_file() and (anim / "manifest.json").is_file()
