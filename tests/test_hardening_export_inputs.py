"""The core's exports (the command line's and the viewer's export dialog's path) refuse an output
that is one of the export's inputs, ``force`` or not: the source and target references, the
correspondence read, each frame's source pose, what ``inputs`` adds (a rig).  Before, exporting
into the folder holding the poses with overwrite on replaced them."""

from __future__ import annotations

import hashlib
from types import SimpleNamespace

import numpy as np
import pytest

from dtviewer.core.correspondence import Correspondence, mesh_hash
from dtviewer.core.export import ExportError
from dtviewer.core.meshio import write_obj
from dtviewer.core.progress import run
from dtviewer.core.rig_export import solve_rig_export_iter
from dtviewer.core.subspace import TargetBasis
from dtviewer.core.transfer import Transfer
from dtviewer.core.transfer_export import export_transfer_iter

from meshes import export_scene


def digests(folder) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture
def on_disk(tmp_path):
    """The export scene's poses as walk-1.obj ... in ``tmp_path/anim``, the folder exported into."""
    source, target, poses, names = export_scene()
    anim = tmp_path / "anim"
    for P, n in zip(poses, names):
        write_obj(anim / f"{n}.obj", P, source.faces)
    return source, target, poses, names, anim, [anim / f"{n}.obj" for n in names]


def test_a_transfer_export_over_its_source_poses_is_refused(on_disk):
    source, target, poses, names, anim, paths = on_disk
    before = digests(anim)
    with pytest.raises(ExportError) as err:
        run(export_transfer_iter(anim, target, poses, names, transfer=Transfer(target, None, source=source),
                                 force=True, source_paths=paths, source="src.obj", target_path="tgt.obj"))
    assert str(err.value) == (f"{paths[0]}: is an input of this run (the poses), which an output would replace; "
                              "choose another output folder.")
    assert digests(anim) == before


def test_a_rig_export_over_its_rig_is_refused_before_the_solve(on_disk):
    source, target, poses, names, anim, paths = on_disk
    rig = TargetBasis(target.vertices, np.stack([np.full_like(target.vertices, 0.01)]), ["up"])
    rig.path = anim / "weights.csv"           # say the rig was read from where weights.csv goes
    rig.path.write_text("not a rig\n")
    before = digests(anim)
    settings = SimpleNamespace(objective="edge", bounds=None, tikhonov=0.0)
    work = solve_rig_export_iter(anim, target, source, None, rig, settings, poses, range(len(names)),
                                 [f"frame-{n}" for n in names], "obj", force=True,
                                 manifest={"source": "src.obj", "target": "tgt.obj"})
    with pytest.raises(ExportError) as err:
        next(work)                            # the first step: nothing solved yet
    assert str(err.value) == (f"{anim / 'weights.csv'}: is an input of this run (the rig), which an output would "
                              "replace; choose another output folder.")
    assert digests(anim) == before


def test_the_correspondence_an_export_writes_again_is_not_an_input_it_replaces(on_disk, tmp_path):
    # an export whose extras rewrite the map it was read from (the same map) is allowed
    source, target, poses, names, anim, paths = on_disk
    out = tmp_path / "out"
    out.mkdir()
    n = len(source.faces)
    corr = Correspondence(pairs=np.stack([np.arange(n), np.arange(n)], axis=1), deformed=source.vertices, params={},
                          source_hash=mesh_hash(source.vertices, source.faces),
                          target_hash=mesh_hash(target.vertices, target.faces), markers_hash="")
    corr.save(out / "correspondence.npz")
    done = run(export_transfer_iter(out, target, poses, names, transfer=Transfer(target, corr.pairs, source=source),
                                    force=True, correspondence=corr, correspondence_path=out / "correspondence.npz",
                                    source_paths=paths))
    assert [p.name for p in done.files][-2:] == ["correspondence.npz", "manifest.json"]
