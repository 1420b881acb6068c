"""The viewer's export in a child process (dtviewer.core.export_process) and the batching rule it
and the export dialog share with Transfer.sequence (Transfer.sequence_batches)."""

from __future__ import annotations

import numpy as np
import pytest

from meshes import bend_twist, cylinder


@pytest.fixture(scope="module")
def tube():
    V, F = cylinder(16, 12)
    poses = np.stack([bend_twist(V, bend=0.1 * k, twist=-0.05 * k) for k in range(11)])
    return V, F, poses


@pytest.mark.parametrize("batch, work, frames", [(32, 5_000_000, 11), (4, 1, 11), (4, 1, 8), (4, 1, 3),
                                                 (3, 1, 1), (5, 10**9, 11)])
def test_sequence_batches_are_the_batches_sequence_solves(tube, batch, work, frames):
    """Transfer.sequence solves exactly the batches sequence_batches names, each with the
    multi-column solve exactly when it says so (the rule the export dialog reads to know whether a
    factor made in a child gives the command line's bytes)."""
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer

    V, F, poses = tube
    T = Transfer((V, F), None, source=(V, F))
    T.BATCH, T.MULTI_SEQUENCE_WORK = batch, work
    seen = []
    real = T._poses

    def recording(ws, cps, precision, out, allow_multi=True):
        seen.append((ws["W"].shape[1], bool(allow_multi and ws["W"].shape[1] >= T.MULTI_MIN)))
        return real(ws, cps, precision, out, allow_multi)

    T._poses = recording
    run(T.sequence(poses[:frames]))
    plan = T.sequence_batches(frames)
    assert [(stop - start, multi) for start, stop, multi in plan] == seen
    assert [start for start, _, _ in plan] == list(range(0, frames, batch))
    assert plan[-1][1] == frames
    expect_multi = [work <= frames * len(T._layout.free) and min(batch, frames - s) >= T.MULTI_MIN
                    for s in range(0, frames, batch)]
    assert [multi for _, _, multi in plan] == expect_multi
