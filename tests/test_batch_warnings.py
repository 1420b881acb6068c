"""A batch task's warnings come back with its result wherever it runs: on the local pool (the
process's main thread) and in a Dask worker's threads, which share the warnings state, each task
gets the warnings of its own thread, and the command prints them as its ``batch: <pair>: warning:``
lines and keeps them in the report."""

from __future__ import annotations

import json
import re
import threading
import warnings

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import batch
from dtviewer.core.errors import DtviewerWarning
from dtviewer.core.meshio import write_obj
from batchdata import slit_job
from meshes import bend_twist
from test_transfer_cuts import opened, slit_grid


def test_threads_of_one_process_each_get_their_own_warnings():
    """Two tasks in two threads at once (a Dask worker's): each record has its own warnings only,
    a repeated one once, again in a second run of the same code; another thread's warning meanwhile
    goes where it went before; the filters and showwarning are restored after."""
    both = threading.Barrier(2)

    @batch._with_warnings
    def task(name):
        warnings.warn(f"{name}: first", DtviewerWarning)
        both.wait(10)                                  # the two tasks collect at the same time
        warnings.warn(f"{name}: first", DtviewerWarning)
        warnings.warn(f"{name}: second", RuntimeWarning)
        both.wait(10)
        return {"name": name}

    records = {}
    shown = []
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = lambda message, *a, **k: shown.append(str(message))
        before = (list(warnings.filters), warnings.showwarning)
        for _ in range(2):                             # the same lines again: said again
            threads = [threading.Thread(target=lambda n=n: records.__setitem__(n, task(n))) for n in "ab"]
            for t in threads:
                t.start()
            for t in threads:
                t.join(30)
            for n in "ab":
                assert records[n] == {"name": n, "warnings": [f"{n}: first", f"{n}: second"]}
        assert (list(warnings.filters), warnings.showwarning) == before
        warnings.warn("the client's own", DtviewerWarning)
    assert shown == ["the client's own"]


def test_a_thread_s_warning_outside_the_tasks_goes_where_it_went_before():
    inside, outside = threading.Event(), threading.Event()

    @batch._with_warnings
    def task():
        inside.set()
        outside.wait(10)
        return {}

    shown = []
    with warnings.catch_warnings():
        warnings.showwarning = lambda message, *a, **k: shown.append(str(message))
        t = threading.Thread(target=lambda: shown.append(task()))
        t.start()
        inside.wait(10)
        warnings.warn("not a task's", DtviewerWarning)     # main thread, while the task collects
        outside.set()
        t.join(30)
    assert shown == ["not a task's", {}]


def _quad_ply(path):
    """A PLY of two quads: reading it says its faces were triangulated; its vertices and triangles."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)
    path.write_text("ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
                    + "".join(" ".join(map(str, v)) + "\n" for v in V) + "4 0 1 2 3\n4 1 4 5 2\n")
    return V, np.array([[0, 1, 2], [2, 3, 0], [1, 4, 5], [5, 2, 1]])


def _two_tasks(first, second):
    """Run the tasks ``first`` and ``second`` in two threads at once (``second`` collecting already
    when ``first`` runs its body, as tasks overlap on a worker); their records."""
    records = {}
    threads = [threading.Thread(target=lambda n=n, f=f: records.__setitem__(n, f()))
               for n, f in (("first", first), ("second", second))]
    for t in threads[::-1]:
        t.start()
    for t in threads:
        t.join(30)
    return records["first"], records["second"]


def _other_pair(started, inside, warned):
    """The other pair's task for :func:`_two_tasks`: it sets ``started``, waits for ``inside`` (the
    first task within its warnings block), warns its own warning, then sets ``warned``."""

    @batch._with_warnings
    def other():
        started.set()
        assert inside.wait(10)
        warnings.warn("the other pair's own", DtviewerWarning)
        warned.set()
        return {"pair": "other"}

    return other


def test_a_pose_s_warnings_block_in_one_task_keeps_to_its_thread(tmp_path, monkeypatch):
    """load_poses reads a PLY pose inside a warnings block that records the reader's notes: in a
    Dask worker's thread the block holds that thread's warnings only; another task's warning raised
    meanwhile stays that task's, and the pose's note is its own task's."""
    from dtviewer.core import meshio

    V, F = _quad_ply(tmp_path / "pose1.ply")
    reference = meshio.Mesh(V, F)
    started, inside, warned = threading.Event(), threading.Event(), threading.Event()
    real_load = meshio.load_mesh

    def held_load(path, **kw):                 # the pose task is inside load_poses' block now
        inside.set()
        assert warned.wait(10)
        return real_load(path, **kw)

    monkeypatch.setattr(meshio, "load_mesh", held_load)

    @batch._with_warnings
    def poses():
        assert started.wait(10)
        seq = meshio.load_poses([tmp_path / "pose1.ply"], reference)
        return {"frames": len(seq.vertices)}

    shown = []
    with warnings.catch_warnings():
        warnings.showwarning = lambda message, *a, **k: shown.append(str(message))
        a, b = _two_tasks(poses, _other_pair(started, inside, warned))
    note = (f"{tmp_path / 'pose1.ply'}: faces with more than three corners were triangulated "
            "(2 faces in the file became 4 triangles)")
    assert a == {"frames": 1, "warnings": [note]}
    assert b == {"pair": "other", "warnings": ["the other pair's own"]}
    assert shown == []


def test_a_reader_s_ignoring_block_in_one_task_silences_no_other_thread(tmp_path, monkeypatch):
    """meshio's trimesh reader ignores trimesh's own warnings: in a Dask worker's thread only that
    thread's, another task's warning raised meanwhile is still its record's."""
    import trimesh

    from dtviewer.core import meshio

    V, F = _quad_ply(tmp_path / "mesh.ply")
    started, inside, warned = threading.Event(), threading.Event(), threading.Event()
    real = trimesh.load

    def held(*a, **k):                          # inside _trimesh_read's block now
        inside.set()
        assert warned.wait(10)
        warnings.warn("trimesh's own, ignored", UserWarning)
        return real(*a, **k)

    monkeypatch.setattr(trimesh, "load", held)

    @batch._with_warnings
    def reader():
        assert started.wait(10)
        Vr, Fr = meshio._trimesh_read(tmp_path / "mesh.ply", ".ply")
        return {"vertices": np.abs(Vr - V).max()}

    a, b = _two_tasks(reader, _other_pair(started, inside, warned))
    assert a == {"vertices": 0.0}
    assert b == {"pair": "other", "warnings": ["the other pair's own"]}


def test_filters_added_by_another_thread_while_tasks_run_are_kept():
    """When the last task ends the filters before it are put back, and a filter another thread
    added meanwhile stays (in front, where it was added)."""
    inside, added = threading.Event(), threading.Event()

    @batch._with_warnings
    def task():
        inside.set()
        assert added.wait(10)
        return {}

    with warnings.catch_warnings():
        warnings.resetwarnings()
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        warnings.filterwarnings("error", message="before")
        before = list(warnings.filters)
        t = threading.Thread(target=task)
        t.start()
        assert inside.wait(10)
        warnings.filterwarnings("ignore", message="meanwhile")
        mine = warnings.filters[0]
        added.set()
        t.join(30)
        assert warnings.filters == [mine] + before
        assert warnings.filters[0][:2] == ("ignore", re.compile("meanwhile", re.I))


@pytest.fixture
def lips(tmp_path):
    V, F, originals, copies = slit_grid()
    write_obj(tmp_path / "face.obj", V, F)
    for name, P in (("talk", np.stack([bend_twist(V, 0.4, 0.3), opened(V, copies)])),
                    ("shout", np.stack([opened(V, copies), bend_twist(V, 0.2, 0.1)]))):
        np.savez(tmp_path / f"{name}.npz", vertices=P, names=np.asarray(["a", "b"]))
    slit_job(tmp_path, clips=("talk", "shout"))
    return tmp_path


def test_dask_worker_threads_report_their_warnings_as_local_workers_do(lips, capfd):
    import distributed

    root = lips
    assert main(["batch", str(root / "job.toml"), "-o", str(root / "local"), "-q", "--workers", "1"]) == 0
    local_err = capfd.readouterr().err
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0",
                                  protocol="tcp", host="127.0.0.1") as cluster:
        assert main(["batch", str(root / "job.toml"), "-o", str(root / "dask"), "-q",
                     "--scheduler", cluster.scheduler_address]) == 0
    err = capfd.readouterr().err
    local = {r["clip"]: r for r in json.loads((root / "local" / "batch-report.json").read_text())["pairs"]}
    dask = {r["clip"]: r for r in json.loads((root / "dask" / "batch-report.json").read_text())["pairs"]}
    assert sum(r["factorized"] for r in dask.values()) == 1       # the other pair reused the solver
    for runs, text in ((dask, err), (local, local_err)):
        lines = text.splitlines()
        for clip, pose in (("talk", 2), ("shout", 1)):
            r = runs[clip]
            # the target's seam note comes with its loading: the pair that factorized
            seam = [w for w in r.get("warnings", []) if "lie exactly on another vertex" in w]
            assert len(seam) == int(r["factorized"]) and r.get("warnings", []) == seam
            assert f"share one position in the reference but move apart in pose {pose} " in r["warning"]
            for w in seam + [r["warning"]]:
                assert f"batch: lips/{clip}: warning: {w}" in lines
        assert "dtviewer: warning:" not in text and "MeshWarning" not in text
    assert {c: r["warning"] for c, r in dask.items()} == {c: r["warning"] for c, r in local.items()}
