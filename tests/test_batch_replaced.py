"""A batch pair redone with other outputs (the format changed) removes the earlier run's files it no
longer writes, and says nothing else: before, the export's commit warned that they "were left in the
folder ... delete them" while the batch then deleted them.  The export outside the batch keeps them
and warns (one may be an input of that run)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.atomic import StagedOutput
from dtviewer.core.errors import DtviewerWarning
from dtviewer.core.meshio import load_mesh
from dtviewer.core.subspace import TargetBasis

import batchdata


def _rerun_in_another_format(tmp_path, capsys, rig: bool) -> tuple:
    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    job = lib["job"]
    text = job.read_text()
    if rig:
        V = load_mesh(lib["targets"]["stretched"]).vertices
        basis = np.stack([np.where(V[:, :1] > 1.5, [0.0, 0.3, 0.0], 0.0), 0.1 * (V - V.mean(axis=0))])
        TargetBasis(V, basis, ["tip up", "grow"]).save(lib["data"] / "rig.npz")
        text = text.replace('target = "data/stretched.obj"\n',
                            'target = "data/stretched.obj"\ntarget_basis = "data/rig.npz"\n')
    assert 'format = "obj"' in text
    job.write_text(text.replace('format = "obj"', 'format = "ply"'))
    out = tmp_path / "out"
    assert main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"]) == 0
    pair = out / "stretched" / "bend"
    before = sorted(p.name for p in pair.iterdir())
    capsys.readouterr()
    job.write_text(text.replace('format = "ply"', 'format = "obj"'))
    assert main(["batch", str(job), "-o", str(out), "--workers", "1"]) == 0
    return pair, before, capsys.readouterr().err


@pytest.mark.parametrize("rig", [False, True], ids=["free", "rig"])
def test_a_redone_pair_removes_its_earlier_files_without_a_false_warning(tmp_path, capsys, rig):
    pair, before, err = _rerun_in_another_format(tmp_path, capsys, rig)
    assert {"bend-1.ply", "bend-2.ply"} <= set(before)
    after = sorted(p.name for p in pair.iterdir())
    manifest = json.loads((pair / "manifest.json").read_text())
    assert after == sorted(manifest["files"] + ["manifest.json"])      # exactly the new export
    assert {"bend-1.obj", "bend-2.obj"} <= set(after) and not any(n.endswith(".ply") for n in after)
    assert "left in the folder" not in err and "warning" not in err


@pytest.mark.parametrize("replaced", ["keep", "remove"])
def test_staged_output_keeps_and_warns_or_removes_the_replaced_files(tmp_path, replaced):
    folder = tmp_path / "out"
    with StagedOutput(folder, ["a.txt", "b.txt"]) as out:
        for n in ("a.txt", "b.txt"):
            out.path(n).write_text(n)
        out.commit({"format": "txt"})
    (tmp_path / "other.txt").write_text("not listed")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with StagedOutput(folder, ["a.txt"], force=True, replaced=replaced) as out:
            out.path("a.txt").write_text("new a")
            out.commit({"format": "txt"})
    said = [str(w.message) for w in caught if issubclass(w.category, DtviewerWarning)]
    assert (folder / "a.txt").read_text() == "new a"
    if replaced == "keep":
        assert (folder / "b.txt").read_text() == "b.txt"
        assert len(said) == 1 and "were left in the folder (b.txt)" in said[0]
    else:
        assert not (folder / "b.txt").exists() and said == []
    assert sorted(p.name for p in folder.iterdir()) == sorted(["a.txt", "manifest.json"]
                                                              + (["b.txt"] if replaced == "keep" else []))


def test_staged_output_refuses_an_unknown_replaced_policy(tmp_path):
    with pytest.raises(ValueError, match="replaced must be 'keep' or 'remove'"):
        StagedOutput(tmp_path / "out", ["a.txt"], replaced="delete")
