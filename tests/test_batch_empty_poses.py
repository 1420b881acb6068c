"""A clip whose ``poses`` is an empty list is said to be empty: the message was "must be a path or a
list of paths", which an empty list is."""

from __future__ import annotations

import pytest

from dtviewer.core.batch import BatchError, load_job


@pytest.mark.parametrize("poses, what", [
    ("[]", "clips[0].poses is an empty list; give a path (files, a folder, a glob or an .npz) or a list of paths"),
    ("[1, 2]", "clips[0].poses must be a path or a list of paths"),
])
def test_empty_or_wrong_poses(tmp_path, poses, what):
    (tmp_path / "s.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    job = tmp_path / "job.toml"
    job.write_text(f'version = 1\n[sources]\ns = "s.obj"\n[[characters]]\nname = "c"\ntarget = "s.obj"\n'
                   f'[[clips]]\nname = "a"\nsource = "s"\nposes = {poses}\n')
    with pytest.raises(BatchError) as info:
        load_job(job)
    assert str(info.value) == f"{job}: {what}"
