"""The transfer's factorization in a child process (dtviewer.core.factor_process): the factor the
child ships back as plain arrays gives the in-process transfer's results (the multi-column solves
in every bit, the single-pose solve to rounding), the child's own construction of the solve's
arrays is MultiSolve's in every bit, errors come back with their traceback (the user's errors and
running out of memory as themselves, as in process), and without the compiled solve the
factorization stays in process."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from dtviewer.core import factor_process
from dtviewer.core.factor_process import FactorProcessError, ShippedFactor, factorize_in_child
from dtviewer.core.linalg import Factor, MultiSolve, multi_solve_available
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder

fast = pytest.mark.skipif(not multi_solve_available(), reason="needs the [fast] extra (numba, scikit-sparse)")


@pytest.fixture(scope="module")
def tube():
    V, F = cylinder(24, 30)
    poses = np.stack([bend_twist(V, bend=b, twist=t) for b, t in ((0.3, 0.2), (0.6, -0.4), (0.9, 0.8),
                                                                  (-0.5, 0.1), (0.2, -0.9))])
    return V, F, poses


@fast
def test_the_childs_factor_gives_the_in_process_transfer(tube):
    V, F, poses = tube
    pins = [0, 17, 301]
    inproc = Transfer((V, F), None, source=(V, F), constraints=pins)
    child = Transfer((V, F), None, source=(V, F), constraints=pins, factorize=factorize_in_child)
    assert isinstance(child._factor, ShippedFactor) and isinstance(inproc._factor, Factor)
    assert child.backend == inproc.backend == "cholmod"
    np.testing.assert_array_equal(child._factor.permutation(), inproc._factor.permutation())
    diag = bbox_diagonal(V)
    cps = [V[pins] + 0.01 * k for k in range(len(poses))]
    # one pose (the timeline's frame): the shipped factor's substitution against CHOLMOD's solve
    worst = max(np.abs(child.pose(P, c) - inproc.pose(P, c)).max() for P, c in zip(poses, cps)) / diag
    assert worst <= 1e-12, worst
    S = inproc.gradients(poses[2])
    np.testing.assert_allclose(child.solve(S), inproc.solve(S), rtol=0, atol=1e-12 * diag)
    # a batch: the multi-column solve of the same factor, in every bit (float64 and float32)
    np.testing.assert_array_equal(child.poses(poses, cps), inproc.poses(poses, cps))
    np.testing.assert_array_equal(child.poses(poses, precision="float32"), inproc.poses(poses, precision="float32"))
    # a sequence taking the multi-column path
    child.MULTI_SEQUENCE_WORK = inproc.MULTI_SEQUENCE_WORK = 1
    np.testing.assert_array_equal(run(child.sequence(poses)), run(inproc.sequence(poses)))
    assert not [p for p in multiprocessing.active_children() if p.name == "dtviewer-factor"]


@fast
def test_the_childs_arrays_are_the_in_process_multisolves_in_every_bit(tube):
    """The child ships MultiSolve.columns' arrays (one copy of the factor); the parent's solve of
    them equals the in-process factor's multi-column solve in every bit (float64 and float32)."""
    V, F, _ = tube
    K = Transfer((V, F), None, source=(V, F))._K_ff
    f = Factor(K, "cholmod", ordering="auto")
    shipped = run(factorize_in_child(K))
    want = MultiSolve.columns(f._cholmod.L(), f.permutation()).parts()
    assert list(shipped._parts) == list(MultiSolve.COLUMN_PARTS) == list(want)
    for k in MultiSolve.COLUMN_PARTS:
        assert shipped._parts[k].dtype == want[k].dtype and np.array_equal(shipped._parts[k], want[k]), k
    B = np.random.default_rng(1).normal(size=(K.shape[0], 6))
    for dtype in (np.float64, np.float32):
        np.testing.assert_array_equal(shipped.multi_solver(dtype).solve(B), f.multi_solver(dtype).solve(B))


@fast
def test_the_childs_error_comes_back_with_its_traceback():
    import scipy.sparse as sp

    with pytest.raises(FactorProcessError, match="factorization's process failed") as info:
        run(factorize_in_child(-sp.identity(5, format="csc")))         # not positive definite
    assert any("in the factorization's process" in note for note in info.value.__notes__)


@fast
@pytest.mark.parametrize("child, kind", [("_raises_user_error", "DtviewerError"), ("_runs_out_of_memory", "MemoryError")])
def test_the_users_errors_and_memory_come_back_as_themselves(monkeypatch, tmp_path, child, kind):
    """A user's error (the one class naming the fix) and a MemoryError raised in the child are
    raised as themselves, so the command line and the viewer report them as they do in process
    (exit 2 with the line; "ran out of memory"), not as this module's internal error."""
    import scipy.sparse as sp

    from dtviewer.core.errors import DtviewerError, report

    monkeypatch.setenv("DTVIEWER_STATE_DIR", str(tmp_path))       # the internal error's log
    monkeypatch.setattr(factor_process, "CHILD", globals()[child])
    with pytest.raises((DtviewerError, MemoryError)) as info:
        run(factorize_in_child(sp.identity(5, format="csc") * 2.0))
    assert type(info.value).__name__ == kind
    assert any("in the factorization's process" in note and child in note for note in info.value.__notes__)
    report = report(info.value)
    if kind == "DtviewerError":
        assert not report.internal and report.message == "the target is made of pebbles; give it a surface"
    else:
        assert report.internal and "ran out of memory" in report.message
        assert report.log_path.parent == tmp_path


def _raises_user_error(folder, backend, conn):      # module-level children: spawned by name
    from dtviewer.core.errors import DtviewerError, child_error_message

    try:
        raise DtviewerError("the target is made of pebbles; give it a surface")
    except DtviewerError as exc:
        conn.send(child_error_message(exc))


def _runs_out_of_memory(folder, backend, conn):
    from dtviewer.core.errors import child_error_message

    try:
        raise MemoryError()
    except MemoryError as exc:
        conn.send(child_error_message(exc))


@fast
def test_closing_the_work_ends_the_child(monkeypatch):
    """A cancel (the generator closed at one of its items) kills the child and removes its folder."""
    import scipy.sparse as sp

    monkeypatch.setattr(factor_process, "CHILD", _never_answers)
    work = factorize_in_child(sp.identity(5, format="csc") * 2.0)
    item = next(work)
    pid = item.data["pid"]
    assert [p.pid for p in multiprocessing.active_children() if p.name == "dtviewer-factor"] == [pid]
    work.close()
    assert not [p for p in multiprocessing.active_children() if p.name == "dtviewer-factor"]
    assert not list(__import__("pathlib").Path(factor_process._temp_root()).glob(
        f"{factor_process._PREFIX}{__import__('os').getpid()}-*"))


def _never_answers(folder, backend, conn):          # a module-level child: spawned by name
    import time

    time.sleep(600)


def test_without_the_compiled_solve_the_factorization_stays_in_process(tube, monkeypatch):
    V, F, poses = tube
    monkeypatch.setattr(factor_process, "multi_solve_available", lambda: False)
    T = Transfer((V, F), None, source=(V, F), factorize=factorize_in_child)
    assert type(T._factor) is Factor
    np.testing.assert_array_equal(T.pose(poses[1]), Transfer((V, F), None, source=(V, F)).pose(poses[1]))


@fast
def test_a_child_started_ahead_and_never_used_is_ended():
    """The viewer starts the child before the assembly; a build cancelled before its factorization
    closes it: no child is left."""
    from dtviewer.core.factor_process import ChildFactorization

    c = ChildFactorization()
    assert [p.pid for p in multiprocessing.active_children() if p.name == "dtviewer-factor"] == [c.proc.pid]
    c.close()
    assert not [p for p in multiprocessing.active_children() if p.name == "dtviewer-factor"]


@fast
def test_a_child_started_ahead_gives_the_same_factor(tube):
    from dtviewer.core.factor_process import ChildFactorization

    V, F, poses = tube
    c = ChildFactorization()
    T = Transfer((V, F), None, source=(V, F), factorize=c)
    assert isinstance(T._factor, ShippedFactor) and c.proc is None
    np.testing.assert_array_equal(T.poses(poses), Transfer((V, F), None, source=(V, F)).poses(poses))


@fast
@pytest.mark.parametrize("room", [True, False])
def test_the_matrix_goes_through_the_temporary_folder_when_the_memory_one_has_no_room(tmp_path, monkeypatch,
                                                                                      room):
    """/dev/shm (statvfs's answer) without room for the matrix and the factor's estimated arrays:
    the child's folder is in the system's temporary folder, and the factor is the same."""
    import os
    import tempfile

    import scipy.sparse as sp

    shm, tmp = tmp_path / "shm", tmp_path / "tmp"
    shm.mkdir()
    tmp.mkdir()
    monkeypatch.setattr(factor_process, "SHM", str(shm))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    n = 50
    K = sp.diags([np.full(n - 1, -1.0), np.full(n, 4.0), np.full(n - 1, -1.0)], [-1, 0, 1], format="csc")
    need = factor_process._factor_bytes(K)
    need += need // 4 + factor_process._SHM_SPARE
    real = os.statvfs

    def statvfs(path):
        st = real(path)
        if os.path.abspath(path) != str(shm):
            return st
        free = need if room else need - 1
        return os.statvfs_result((st.f_bsize, 1, st.f_blocks, free, free, st.f_files, st.f_ffree, st.f_favail,
                                  st.f_flag, st.f_namemax))

    monkeypatch.setattr(os, "statvfs", statvfs)
    made, mkdtemp = [], tempfile.mkdtemp
    monkeypatch.setattr(tempfile, "mkdtemp", lambda **kw: made.append(mkdtemp(**kw)) or made[-1])
    factor = run(factorize_in_child(K))
    assert [os.path.dirname(p) for p in made] == [str(shm if room else tmp)]
    assert isinstance(factor, ShippedFactor)
    B = np.arange(n, dtype=float)
    assert np.abs(factor.solve(B) - Factor(K).solve(B)).max() <= 1e-9 * np.abs(B).max()
    assert not list(shm.iterdir()) and not list(tmp.iterdir())
