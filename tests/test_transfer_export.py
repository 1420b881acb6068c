"""The export of a transferred sequence (dtviewer.core.transfer_export), the long work moved out of
the viewer (neutral check, fit distances): generators yielding Progress, cancellable."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.core.progress import Progress, run
from dtviewer.core.transfer import Transfer
from dtviewer.core.transfer_export import export_transfer_iter

from meshes import export_scene


@pytest.fixture
def scene():
    return export_scene()


def test_the_export_solves_the_transfer_writes_it_and_records_it(scene, tmp_path):
    from dtviewer.core.meshio import load_mesh

    source, target, poses, names = scene
    expect = run(Transfer(target, None, source=source).sequence(poses))      # as `dtviewer transfer` solves
    items = []
    done = run(export_transfer_iter(tmp_path / "out", target, poses, names, indices=[3, 4, 5, 6],
                                    transfer=Transfer.prepare(target, None, source=source), source="src.obj",
                                    target_path="tgt.obj", pins=[{"vertex": 0, "mode": "reference"}]),
               items.append)
    assert {p.phase for p in items} == {"factorize", "transfer", "export"} and all(isinstance(p, Progress) for p in items)
    assert [p.name for p in done.outputs] == [f"{n}.obj" for n in names]
    assert [p.name for p in done.files] == [f"{n}.obj" for n in names] + ["manifest.json"]
    for k, n in enumerate(names):
        np.testing.assert_array_equal(load_mesh(tmp_path / "out" / f"{n}.obj").vertices.astype(np.float32),
                                      expect[k].astype(np.float32))
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert [f["index"] for f in man["frames"]] == [3, 4, 5, 6] and man["frame_range"] == [3, 6]
    assert man["pins"] == [{"vertex": 0, "mode": "reference"}] and man["extras"] == []
    assert man["target_unmatched"] == 0.0 and man["unmatched_weight"] == done.transfer.unmatched_weight
    assert man["files"] == sorted(f"{n}.obj" for n in names)


def test_closing_the_export_between_steps_leaves_nothing(scene, tmp_path):
    source, target, poses, names = scene
    work = export_transfer_iter(tmp_path / "out", target, poses, names,
                                transfer=Transfer.prepare(target, None, source=source))
    for p in work:
        if p.phase == "export":          # the first file is staged: cancel now
            work.close()
            break
    assert not (tmp_path / "out").exists()


def test_pinned_vertices_follow_their_positions(scene, tmp_path):
    source, target, poses, names = scene
    pinned = [0, 5]
    where = lambda P: target.vertices[pinned] + 0.1     # noqa: E731
    done = run(export_transfer_iter(tmp_path / "out", target, poses, names, fmt="npz",
                                    transfer=Transfer(target, None, source=source, constraints=pinned),
                                    constraint_positions=where))
    with np.load(done.outputs[0], allow_pickle=False) as z:
        np.testing.assert_allclose(z["vertices"][:, pinned], np.broadcast_to(target.vertices[pinned] + 0.1,
                                                                              (len(poses), 2, 3)), atol=1e-12)


def test_the_neutral_check_as_long_work_is_the_check(scene):
    from dtviewer.core.check import check_neutral, check_neutral_iter
    from dtviewer.core.markers import Markers

    source, target, _, _ = scene
    idx = np.arange(0, source.n_vertices, 7)
    markers = Markers(np.stack([idx, idx], axis=1))
    items = []
    got = run(check_neutral_iter(source, target, markers), items.append)
    want = check_neutral(source, target, markers)
    assert [(p.phase, p.done, p.total) for p in items] == [("check", 0, 2), ("check", 1, 2)]
    assert got.to_dict() == want.to_dict()
