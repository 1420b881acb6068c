"""A Transfer's batch buffers when two threads solve with it at once (the viewer's timeline worker
and the export dialog's worker, which exports with the timeline's factorized Transfer while the
timeline solves frames): giving buffers back never fails, and each call holds buffers no other
call holds."""

from __future__ import annotations

import threading

import numpy as np

from dtviewer.core.transfer import Transfer, identity_mapping
from meshes import bend_twist, cylinder


class _HeldPool(dict):
    """A buffer pool whose iteration (the release's choice of the buffers to drop) waits a moment,
    after picking its key, for another thread to pick one too: the two releases' steps interleave,
    as two threads' can."""

    def __init__(self, *a):
        super().__init__(*a)
        self.meet = threading.Barrier(2)

    def __iter__(self):
        for key in list(super().__iter__()):
            try:
                self.meet.wait(0.5)
            except threading.BrokenBarrierError:
                pass
            yield key


def _transfer():
    V, F = cylinder(8, 6)
    return V, F, Transfer((V, F), identity_mapping(len(F)), source=(V, F))


def test_two_threads_give_batch_buffers_back_at_once():
    V, F, T = _transfer()
    pool = _HeldPool({(b, "float64"): T._workspace(b, "float64") for b in (1, 2)})
    T._ws_pool = pool
    given = [T._workspace(b, "float64") for b in (3, 4)]     # two calls' buffers, released together
    errors = []

    def release(ws):
        try:
            T._release(ws)
        except BaseException as exc:          # noqa: BLE001 - reported by the test
            errors.append(exc)

    threads = [threading.Thread(target=release, args=(ws,)) for ws in given]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert errors == []
    # the two kept are the two given back (each release drops the oldest), each under its own key
    assert set(pool) == {(3, "float64"), (4, "float64")}
    assert pool[(3, "float64")] is given[0] and pool[(4, "float64")] is given[1]


def test_poses_from_two_threads_at_once_are_each_the_one_thread_result():
    """The timeline's single frames and an export's batches on one Transfer at once: every result
    is the one a single thread gives."""
    V, F, T = _transfer()
    P = np.stack([bend_twist(V, 0.1 * k, 0.05 * k) for k in range(6)])
    alone = T.poses(P)
    got, errors = {}, []
    start = threading.Barrier(2)

    def frames():                                 # the timeline: one pose at a time
        try:
            start.wait(10)
            for _ in range(20):
                got.setdefault("frames", []).append(np.stack([T.pose(p) for p in P]))
        except BaseException as exc:              # noqa: BLE001
            errors.append(exc)

    def batches():                                # the export: batches of 2 and 4 poses
        try:
            start.wait(10)
            for _ in range(20):
                got.setdefault("batches", []).append(np.concatenate([T.poses(P[:2]), T.poses(P[2:])]))
        except BaseException as exc:              # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=f) for f in (frames, batches)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert errors == []
    scale = np.linalg.norm(np.ptp(alone[0], axis=0))
    for runs in got.values():
        assert len(runs) == 20
        for X in runs:
            assert np.abs(X - alone).max() <= 1e-9 * scale
