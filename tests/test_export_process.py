"""The viewer's export in a child process (dtviewer.core.export_process) and the batching rule it
and the export dialog share with Transfer.sequence (Transfer.sequence_batches)."""

from __future__ import annotations

import numpy as np
import pytest

from meshes import bend_twist, cylinder, export_scene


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


# ---------------------------------------------------------------------------
# the export in a child process


@pytest.fixture
def scene():
    return export_scene()


def _child_export(scene, out, **kwargs):
    from dtviewer.core.export_process import export_in_child

    source, target, poses, names = scene
    return export_in_child(out, target, poses, names, prepare=((target, None), dict(source=source)), **kwargs)


def _snapshot(folder):
    """Every file under ``folder`` (hidden ones included) with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _until_held(work, hold):
    """Drive ``work`` until the child waits at its hold; the items seen, the child's pid."""
    import time

    items, t0 = [], time.monotonic()
    for item in work:
        items.append(item)
        if (hold / "held").exists():
            return items, int((hold / "held").read_text().split()[0])
        assert time.monotonic() - t0 < 300, "the child never reached its hold"
    raise AssertionError("the export ended before the child's hold")


def test_the_child_writes_the_bytes_of_the_export_in_process(scene, tmp_path):
    """Same inputs, same files byte for byte (manifest included), pins and extras too; the child's
    progress is the export's, with the process's own items around it."""
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.export_process import PHASE, FramePositions
    from dtviewer.core.markers import Markers
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    source, target, poses, names = scene
    pins = [0, 7]
    follow = lambda P: P[pins] * 1.01                      # noqa: E731 - per-frame pin positions
    markers = Markers(np.array([[0, 0], [5, 5], [9, 9]]))
    corr = correspond(source, target, markers)
    common = dict(fmt="obj", indices=[3, 4, 5, 6], markers=markers, correspondence=corr, source="src.obj",
                  target_path="tgt.obj", pins=[{"vertex": v, "mode": "follow"} for v in pins])
    here_items = []
    here = run(export_transfer_iter(tmp_path / "here", target, poses, names, constraint_positions=follow,
                                    transfer=Transfer.prepare(target, None, source=source, constraints=pins),
                                    **common), here_items.append)
    from dtviewer.core.export_process import export_in_child

    items = []
    files = run(export_in_child(tmp_path / "child", target, poses, names,
                                prepare=((target, None), dict(source=source, constraints=pins)),
                                constraint_positions=FramePositions([follow(P) for P in poses]), **common),
                items.append)
    assert [p.name for p in files] == [p.name for p in here.files]
    assert all(p.parent == tmp_path / "child" for p in files)
    assert _snapshot(tmp_path / "child") == _snapshot(tmp_path / "here")
    ours = [(p.phase, p.done, p.total) for p in items if p.phase != PHASE]
    # the export's items in order, each once or again while the child works on its next step
    assert [k for i, k in enumerate(ours) if i == 0 or ours[i - 1] != k] == \
        [(p.phase, p.done, p.total) for p in here_items]
    assert items[-1].phase == PHASE and items[-1].message == "moving the files into place"
    assert not _private_folders()


def test_the_childs_warnings_are_raised_in_the_caller_as_in_process(scene, tmp_path):
    """The export's warnings in the child (the float32 precision warning of a mesh far from the
    origin, the files of a replaced export left in the folder) are raised again by the caller's
    generator: the same texts and categories, in the same order, as the export in this process
    raises, none on the child's stderr only."""
    import warnings

    from dtviewer.core.errors import DtviewerWarning
    from dtviewer.core.export_process import export_in_child
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    source, target, poses, names = scene
    far = np.array([1e6, 0.0, 0.0])
    source, target = type(source)(source.vertices + far, source.faces, name="src"), \
        type(target)(target.vertices + far, target.faces, name="tgt")
    poses = poses + far
    seen = {}
    for where in ("here", "child"):
        out = tmp_path / where
        caught_all = []
        for frames in (slice(0, 4), slice(1, 3)):          # the second replaces the first: 2 files left
            kw = dict(fmt="obj", indices=list(range(4))[frames], force=True)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                if where == "here":
                    run(export_transfer_iter(out, target, poses[frames], names[frames],
                                             transfer=Transfer.prepare(target, None, source=source), **kw))
                else:
                    run(export_in_child(out, target, poses[frames], names[frames],
                                        prepare=((target, None), dict(source=source)), **kw))
            caught_all += [(str(w.message).replace(str(out), "OUT"), w.category) for w in caught]
        seen[where] = caught_all
    texts = [t for t, *_ in seen["here"]]
    assert sum("stores float32" in t for t in texts) == 2
    assert sum("were left in the folder (walk-1.obj, walk-4.obj)" in t for t in texts) == 1
    assert all(issubclass(c, DtviewerWarning) for _, c in seen["here"])
    assert seen["child"] == seen["here"]


def test_the_inputs_arrays_reach_the_child_as_files_not_pickled(scene, tmp_path, monkeypatch):
    """The child's start carries the inputs pickled without their arrays of FILE_ABOVE bytes or
    more (the meshes, the correspondence: 70 MB at 1.1 M triangles; here every array), each left
    as a placeholder -- one per array, however often it is referred to -- and written to the
    private folder as .npy, mapped by the child; the files are the export in this process's, byte
    for byte, and the private folder is gone after."""
    import io
    import multiprocessing.context as mpc
    import pickle

    from dtviewer.core import export_process
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.markers import Markers
    from dtviewer.core.progress import run
    from dtviewer.core.transfer import Transfer
    from dtviewer.core.transfer_export import export_transfer_iter

    monkeypatch.setattr(export_process, "FILE_ABOVE", 0)
    started = []
    real_init = mpc.SpawnProcess.__init__

    def recording(self, *a, **k):
        if k.get("name") == "dtviewer-export":
            started.append(k["args"])
        real_init(self, *a, **k)

    monkeypatch.setattr(mpc.SpawnProcess, "__init__", recording)
    source, target, poses, names = scene
    markers = Markers(np.array([[0, 0], [5, 5], [9, 9]]))
    corr = correspond(source, target, markers)
    pins = [0, 7]
    common = dict(fmt="obj", indices=[0, 1, 2, 3], markers=markers, correspondence=corr, source="src.obj",
                  target_path="tgt.obj", pins=[{"vertex": v, "mode": "reference"} for v in pins])
    run(export_transfer_iter(tmp_path / "here", target, poses, names,
                             transfer=Transfer.prepare(target, corr.pairs, source=source, constraints=pins), **common))
    run(export_process.export_in_child(tmp_path / "child", target, poses, names,
                                       prepare=((target, corr.pairs), dict(source=source, constraints=pins)),
                                       **common))
    assert _snapshot(tmp_path / "child") == _snapshot(tmp_path / "here")
    assert not _private_folders()
    (args,) = started
    assert isinstance(args[2], bytes)

    class Placeholders(pickle.Unpickler):
        def persistent_load(self, pid):
            return pid

    got_target, prepare, kwargs, rig_job = Placeholders(io.BytesIO(args[2])).load()
    got_source, got_corr = prepare[1]["source"], kwargs["correspondence"]
    places = [got_target.vertices, got_target.faces, got_source.vertices, got_source.faces, prepare[0][1],
              got_corr.pairs, got_corr.deformed, kwargs["markers"].pairs]
    assert all(isinstance(p, tuple) and p[0] == "array" for p in places)
    originals = [target.vertices, target.faces, source.vertices, source.faces, corr.pairs, corr.pairs,
                 corr.deformed, markers.pairs]
    # the same placeholder exactly where the same array was (the pairs twice; the faces, shared)
    assert [[a is b for b in originals] for a in originals] == [[p == q for q in places] for p in places]
    assert prepare[0][0] is got_target and rig_job is None


def _private_folders():
    """The folders of poses handed to a child by this process (removed when its export ends)."""
    import os
    from pathlib import Path

    from dtviewer.core.factor_process import _temp_root

    return list(Path(_temp_root()).glob(f"dtviewer-export-{os.getpid()}-*"))


@pytest.mark.parametrize("existed", [False, True])
def test_a_cancel_just_before_the_commit_leaves_the_folder_as_it_was(scene, tmp_path, monkeypatch, existed):
    """The child has staged every file and waits to move them in: closing the generator then kills
    it, and the folder is as it was -- gone with its missing parents when the export made it, the
    earlier export untouched when it was there (overwritten with force)."""
    import multiprocessing

    from dtviewer.core.progress import run

    out = tmp_path / "a" / "b" / "out"
    if existed:
        run(_child_export(scene, out))
        before = _snapshot(out)
    hold = tmp_path / "hold"
    hold.mkdir()
    monkeypatch.setenv("DTVIEWER_TEST_EXPORT_HOLD", f"commit@{hold}")
    work = _child_export(scene, out, force=existed)
    items, pid = _until_held(work, hold)
    staging = [p for p in out.iterdir() if p.name.startswith(".dtviewer-staging-")]
    assert len(staging) == 1 and sorted(p.name for p in staging[0].iterdir()) == \
        sorted(f"{n}.obj" for n in scene[3])                  # every file staged, none in place
    work.close()
    assert not any(p.name == "dtviewer-export" for p in multiprocessing.active_children())
    assert not _alive(pid) and not _private_folders()
    if existed:
        assert _snapshot(out) == before
    else:
        assert not (tmp_path / "a").exists()


def test_a_killed_child_leaves_nothing_and_says_nothing_was_written(scene, tmp_path, monkeypatch):
    import os
    import signal

    from dtviewer.core.export_process import ExportProcessError

    out = tmp_path / "made" / "out"
    hold = tmp_path / "hold"
    hold.mkdir()
    monkeypatch.setenv("DTVIEWER_TEST_EXPORT_HOLD", f"export:2@{hold}")
    work = _child_export(scene, out)
    _, pid = _until_held(work, hold)
    assert (out / ".dtviewer.lock").exists()
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(ExportProcessError, match=r"killed by SIGKILL.*nothing was written"):
        for _ in work:
            pass
    assert not (tmp_path / "made").exists() and not _private_folders()


def test_a_child_killed_after_moving_the_files_in_gives_the_complete_export(scene, tmp_path, monkeypatch):
    """Killed after the commit, before its last words: the export is in place and is returned."""
    import os
    import signal

    from dtviewer.core.progress import run

    out = tmp_path / "out"
    expect = run(_child_export(scene, tmp_path / "expect"))
    hold = tmp_path / "hold"
    hold.mkdir()
    monkeypatch.setenv("DTVIEWER_TEST_EXPORT_HOLD", f"committed@{hold}")
    work = _child_export(scene, out)
    import threading

    got = {}
    runner = threading.Thread(target=lambda: got.setdefault("files", run(work)))
    runner.start()
    import time

    t0 = time.monotonic()
    while not (hold / "held").exists():
        assert time.monotonic() - t0 < 300
        time.sleep(0.02)
    os.kill(int((hold / "held").read_text().split()[0]), signal.SIGKILL)
    runner.join(60)
    assert [p.name for p in got["files"]] == [p.name for p in expect]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in expect)   # no lock, no staging
    assert _snapshot(out) == _snapshot(tmp_path / "expect") and not _private_folders()


def test_the_childs_refusal_is_the_users_one_line_and_touches_nothing(scene, tmp_path):
    from dtviewer.core.export import ExportError
    from dtviewer.core.progress import run

    out = tmp_path / "out"
    run(_child_export(scene, out))
    before = _snapshot(out)
    with pytest.raises(ExportError, match="already exists") as caught:
        run(_child_export(scene, out))
    assert any("in the export's process" in n for n in caught.value.__notes__)
    assert _snapshot(out) == before


def test_died_in_commit_says_how_many_files_are_in_place(tmp_path):
    from dtviewer.core.export_process import ExportProcessError, _died_in_commit

    class Dead:
        exitcode = -9

    out = tmp_path / "out"
    staging = out / ".dtviewer-staging-x"
    staging.mkdir(parents=True)
    names = ["a.obj", "b.obj", "c.obj"]
    for n in names[:1]:
        (out / n).write_text(n)
    for n in names[1:] + ["manifest.json"]:
        (staging / n).write_text(n)
    (out / "manifest.json").write_text("the earlier export's")
    commit = {"staging": str(staging), "names": names, "manifest": "manifest.json"}
    with pytest.raises(ExportProcessError, match=r"killed by SIGKILL\): 1 of its 3 files are in place, without "
                                                 r"manifest.json"):
        _died_in_commit(Dead(), out, commit)
    for n in names[1:]:
        (staging / n).rename(out / n)
    with pytest.raises(ExportProcessError, match="3 of its 3 files are in place"):   # the new manifest not moved
        _died_in_commit(Dead(), out, commit)
    (staging / "manifest.json").rename(out / "manifest.json")
    assert _died_in_commit(Dead(), out, commit) == [out / n for n in names] + [out / "manifest.json"]


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] != "Z"
    except OSError:
        return False


def _kill_and_see_the_child_end(caller, child: int) -> None:
    """SIGKILL the ``caller`` process and check that its ``child`` ends within a minute."""
    import os
    import signal
    import time

    os.kill(caller.pid, signal.SIGKILL)
    caller.wait()
    t0 = time.monotonic()
    while _alive(child) and time.monotonic() - t0 < 60:
        time.sleep(0.05)
    assert not _alive(child), "the child outlived its caller"


def _end_both(caller, child: int | None) -> None:
    """Leave neither the ``caller`` process nor its ``child`` running."""
    import os
    import signal

    if caller.poll() is None:
        caller.kill()
        caller.wait()
    if child is not None and _alive(child):
        os.kill(child, signal.SIGKILL)


def _small_shm(monkeypatch, tmp_path, free: int):
    """The memory file system stood for by ``tmp_path/shm`` with ``free`` bytes free (statvfs's
    answer), the system's temporary folder by ``tmp_path/tmp``."""
    import os
    import tempfile

    from dtviewer.core import factor_process

    shm, tmp = tmp_path / "shm", tmp_path / "tmp"
    shm.mkdir()
    tmp.mkdir()
    monkeypatch.setattr(factor_process, "SHM", str(shm))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    real = os.statvfs

    def statvfs(path):
        st = real(path)
        if os.path.abspath(path) != str(shm):
            return st
        return os.statvfs_result((st.f_bsize, 1, st.f_blocks, free, free, st.f_files, st.f_ffree, st.f_favail,
                                  st.f_flag, st.f_namemax))

    monkeypatch.setattr(os, "statvfs", statvfs)
    return shm, tmp


@pytest.mark.parametrize("room", [True, False])
def test_the_poses_go_through_the_temporary_folder_when_the_memory_one_has_no_room(scene, tmp_path, monkeypatch,
                                                                                   room):
    """/dev/shm without room for the poses and a margin (Docker's is 64 MB; here statvfs says it
    has exactly their bytes free): the poses are handed over through the system's temporary folder
    and the export writes the same bytes as with room, where they go through /dev/shm."""
    from dtviewer.core import factor_process
    from dtviewer.core.progress import run

    poses = scene[2]
    free = poses.nbytes + poses.nbytes // 4 + factor_process._SHM_SPARE + (0 if room else -1)
    shm, tmp = _small_shm(monkeypatch, tmp_path, free)
    hold = tmp_path / "hold"
    hold.mkdir()
    monkeypatch.setenv("DTVIEWER_TEST_EXPORT_HOLD", f"export:1@{hold}")
    work = _child_export(scene, tmp_path / "out")
    _until_held(work, hold)
    used, unused = (shm, tmp) if room else (tmp, shm)
    (folder,) = used.glob("dtviewer-export-*")
    assert sorted(p.name for p in folder.iterdir()) == ["poses.npy"] and not list(unused.iterdir())
    (hold / "release").write_text("")
    files = run(work)
    assert [p.name for p in files] == [f"{n}.obj" for n in scene[3]] + ["manifest.json"]
    assert not list(shm.iterdir()) and not list(tmp.iterdir())
    monkeypatch.delenv("DTVIEWER_TEST_EXPORT_HOLD")
    monkeypatch.setattr(factor_process, "SHM", str(tmp_path / "none"))         # no memory file system
    run(_child_export(scene, tmp_path / "plain"))
    assert _snapshot(tmp_path / "out") == _snapshot(tmp_path / "plain")


_CALLER = """
import sys
from meshes import export_scene
from slow_work import locked_factorize
from dtviewer.core.export_process import export_in_child

source, target, poses, names = export_scene()
for item in export_in_child(sys.argv[1], target, poses, names, fmt="obj",
                            prepare=((target, None), dict(source=source, factorize=locked_factorize))):
    pass
"""


def test_the_child_dies_with_its_caller_and_the_next_export_cleans_up(scene, tmp_path):
    """A caller killed (SIGKILL) while its child is inside a factorization that keeps the child's
    interpreter locked for hours: the kernel ends the child (it does not go on, orphaned, holding
    the folder's lock); the next export into the folder takes over its lock, removes its staging
    folder and the dead caller's private folder, and writes the export."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    from dtviewer.core.factor_process import _temp_root
    from dtviewer.core.progress import run

    tests = Path(__file__).parent
    out, started, stamps = tmp_path / "out", tmp_path / "started", tmp_path / "stamps"
    env = dict(os.environ, DTVIEWER_TEST_LOCKED_STARTED=str(started), DTVIEWER_TEST_LOCKED_LENGTH="44",
               DTVIEWER_TEST_LOCKED_STAMPS=str(stamps),
               PYTHONPATH=os.pathsep.join([str(tests.parent), str(tests), str(tests / "gui")]))
    caller = subprocess.Popen([sys.executable, "-c", _CALLER, str(out)], env=env)
    child = None
    try:
        t0 = time.monotonic()
        while not started.exists():
            assert caller.poll() is None, "the caller ended before its child's factorization"
            assert time.monotonic() - t0 < 300, "the child never started its factorization"
            time.sleep(0.05)
        child = int(started.read_text())
        assert _alive(child) and (out / ".dtviewer.lock").exists()
        private = list(Path(_temp_root()).glob(f"dtviewer-export-{caller.pid}-*"))
        assert len(private) == 1
        _kill_and_see_the_child_end(caller, child)
        assert not stamps.exists()                       # its locked call never ended
        left = sorted(p.name for p in out.iterdir())
        assert left[0] == ".dtviewer-staging-" + left[0].split("-", 2)[2] and left[1:] == [".dtviewer.lock"]
        files = run(_child_export(scene, out))
        assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in files) == \
            sorted([f"{n}.obj" for n in scene[3]] + ["manifest.json"])
        assert not private[0].exists()
    finally:
        _end_both(caller, child)


_WATCHED = """
import os, sys, time
import multiprocessing as mp


def child(parent, started):
    sys.platform = "darwin"                      # as where there is no parent-death signal
    from dtviewer.core.export_process import _die_with

    _die_with(parent)
    open(started, "w").write(str(os.getpid()))
    while True:
        time.sleep(0.01)


if __name__ == "__main__":
    proc = mp.get_context("spawn").Process(target=child, args=(os.getpid(), sys.argv[1]), daemon=True)
    proc.start()
    proc.join()
"""


def test_where_there_is_no_parent_death_signal_a_thread_watches_the_caller(tmp_path):
    """Not Linux: the child's thread sees its caller gone (``os.getppid()`` changes) and ends it."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    script, started = tmp_path / "caller.py", tmp_path / "started"
    script.write_text(_WATCHED)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent))
    caller = subprocess.Popen([sys.executable, str(script), str(started)], env=env)
    child = None
    try:
        t0 = time.monotonic()
        while not started.exists() or not started.read_text():
            assert caller.poll() is None and time.monotonic() - t0 < 300
            time.sleep(0.05)
        child = int(started.read_text())
        assert _alive(child)
        _kill_and_see_the_child_end(caller, child)
    finally:
        _end_both(caller, child)


def test_a_childs_exception_travels_pickled_or_as_its_text():
    """child_error_message, what both child entry points (the export's, the worker's) send: the
    exception itself when it pickles, else None; its traceback and its one-line summary either way."""
    import pickle

    from dtviewer.core.errors import child_error_message

    def raised(exc):
        try:
            raise exc
        except BaseException as e:  # noqa: BLE001
            return e

    plain = raised(ValueError("bad frame 3"))
    kind, sent, tb, summary = child_error_message(plain)
    assert (kind, sent, summary) == ("error", plain, "ValueError: bad frame 3")
    assert tb.startswith("Traceback") and tb.endswith("ValueError: bad frame 3\n")
    assert isinstance(pickle.loads(pickle.dumps(sent)), ValueError)

    stuck = raised(RuntimeError("held", lambda: None))            # a lambda does not pickle
    kind, sent, tb, summary = child_error_message(stuck)
    assert (kind, sent) == ("error", None)
    assert summary == f"RuntimeError: {stuck}" and tb.endswith(f"RuntimeError: {stuck}\n")
