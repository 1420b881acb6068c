"""A batch pair's cache key across the options added to jobs later (keep_cuts, up_axis): a job that
leaves them at their defaults keeps the key its pairs had before the options existed, so a rerun
after an upgrade skips the finished pairs instead of redoing them."""

from __future__ import annotations

import hashlib
import json

from dtviewer.core import batch

from batchdata import write_library

#: options that jobs did not have when their pairs were first run
LATER = ("keep_cuts", "up_axis")


def _key_before_the_options(hashes: dict, poses: list, options: dict) -> str:
    """The key as batch computed it before keep_cuts and up_axis existed."""
    blob = json.dumps({"version": batch.JOB_FORMAT_VERSION, "inputs": hashes, "poses": [h for _, h in poses],
                       "options": options}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _keys(job_path, outdir, extra: str = "") -> dict:
    if extra:
        text = job_path.read_text()
        job_path.write_text(text.replace("[options]\n", "[options]\n" + extra + "\n", 1))
    _, pairs = batch.plan(batch.load_job(job_path), outdir)
    out = {}
    for task in pairs:
        hashes, poses = batch.pair_inputs(task)
        old = {k: v for k, v in task.options.items() if k not in LATER}
        out[(task.character, task.clip)] = (batch.pair_key(hashes, poses, task.options),
                                            _key_before_the_options(hashes, poses, old))
    return out


def test_a_job_at_the_default_up_axis_keeps_the_key_its_pairs_had_before_the_option(tmp_path):
    lib = write_library(tmp_path)
    keys = _keys(lib["job"], tmp_path / "out")
    assert len(keys) == 6
    for pair, (new, old) in keys.items():
        assert new == old, pair                  # before: every pair's key changed with up_axis = "y"


def test_up_axis_y_written_out_keeps_the_old_key_and_z_changes_every_key(tmp_path):
    lib = write_library(tmp_path / "y")
    for pair, (new, old) in _keys(lib["job"], tmp_path / "y" / "out", 'up_axis = "Y"').items():
        assert new == old, pair
    lib = write_library(tmp_path / "z")
    z = _keys(lib["job"], tmp_path / "z" / "out", 'up_axis = "z"')
    assert all(new != old for new, old in z.values())
    assert len({new for new, _ in z.values()}) == 6


def test_pair_key_leaves_out_only_the_later_options_at_their_defaults():
    hashes, poses = {"target": "a", "source": "b"}, [("p.obj", "c")]
    before = {k: v for k, v in batch.OPTIONS.items() if k not in LATER}
    old = _key_before_the_options(hashes, poses, before)
    assert batch.pair_key(hashes, poses, dict(batch.OPTIONS)) == old
    assert batch.pair_key(hashes, poses, before) == old
    for key, value in (("up_axis", "z"), ("keep_cuts", True), ("fps", 30.0), ("format", "glb")):
        assert batch.pair_key(hashes, poses, {**batch.OPTIONS, key: value}) != old, key
    # keep_cuts = 0 is not the default False (the job reader refuses it; the key does not take it for False)
    assert batch.pair_key(hashes, poses, {**batch.OPTIONS, "keep_cuts": 0}) != old
