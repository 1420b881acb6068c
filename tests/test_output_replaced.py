"""--force over an earlier export: files of the earlier export that the new one does not write are
left in place (one may be this run's input) but the user is told; unrelated files are not named."""

from __future__ import annotations

import json
import warnings

import numpy as np

from dtviewer.core.atomic import StagedOutput
from dtviewer.core.errors import DtviewerWarning


def export(folder, names, force=False):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with StagedOutput(folder, names, force=force) as out:
            for n in names:
                out.path(n).write_text(n)
            out.commit({"format": "test"})
    return [str(w.message) for w in caught if issubclass(w.category, DtviewerWarning)]


def test_replacing_a_longer_export_names_the_files_left_over(tmp_path):
    out = tmp_path / "out"
    assert export(out, ["a-1.obj", "a-2.obj", "a-3.obj", "a-4.obj"]) == []
    (out / "notes.txt").write_text("mine")
    msgs = export(out, ["a-1.obj", "a-2.obj"], force=True)
    assert len(msgs) == 1 and "2 file(s)" in msgs[0] and "(a-3.obj, a-4.obj)" in msgs[0]
    assert "notes.txt" not in msgs[0]
    # nothing is lost: the left-over files and the user's file are still there; the manifest is the new one's
    assert sorted(p.name for p in out.iterdir()) == ["a-1.obj", "a-2.obj", "a-3.obj", "a-4.obj",
                                                     "manifest.json", "notes.txt"]
    assert json.loads((out / "manifest.json").read_text())["files"] == ["a-1.obj", "a-2.obj"]
    # the next replacement no longer names them: the current manifest does not list them
    assert export(out, ["a-1.obj", "a-2.obj"], force=True) == []


def test_replacing_with_the_same_outputs_says_nothing(tmp_path):
    out = tmp_path / "out"
    export(out, ["x.npz"])
    assert export(out, ["x.npz"], force=True) == []
