"""Rig mode's precompute is long work: progress between its steps, cancellable, and stopped before its
big allocations when the memory it needs is not there (DTVIEWER_MEMORY_LIMIT, as the free transfer)."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import subspace
from dtviewer.core.memory import SUBSPACE_PEAKS, MemoryBudgetError, estimate_subspace_bytes
from dtviewer.core.meshio import Mesh, write_obj
from dtviewer.core.progress import Progress
from dtviewer.core.subspace import SubspaceTransfer, TargetBasis

from meshes import cylinder, four_bumps


@pytest.fixture(scope="module")
def rig():
    V, F = cylinder(16, 10)
    B = four_bumps(V)
    return Mesh(V, F, "cyl"), TargetBasis(V, B, ["a", "b", "c", "d"])


def _items(gen):
    seen = []
    while True:
        try:
            seen.append(next(gen))
        except StopIteration as stop:
            return seen, stop.value


@pytest.mark.parametrize("objective", ["edge", "full"])
def test_prepare_yields_ordered_progress_and_the_constructors_solver(rig, objective):
    mesh, r = rig
    # a partial map (the first half of the triangles): the unmatched term has its own blocks too
    M = np.stack([np.arange(len(mesh.faces) // 2)] * 2, axis=1)
    kw = dict(source=mesh, objective=objective, chunk=40 if objective == "edge" else 1)
    seen, T = _items(SubspaceTransfer.prepare(mesh, r, M, **kw))
    assert all(isinstance(p, Progress) and p.phase == "precompute" for p in seen)
    total = seen[0].total
    n_blocks = -(-len(M) // 40) if objective == "edge" else r.K
    n_unmatched = -(-(len(mesh.faces) - len(M)) // 40) if objective == "edge" else len(mesh.faces) - len(M)
    assert total == 1 + n_blocks + (objective == "full") + n_unmatched + 1
    assert [p.done for p in seen] == list(range(1, total + 1))
    assert all(p.total == total for p in seen)
    assert seen[-1].message == "rig operator ready"
    ref = SubspaceTransfer(mesh, r, M, **kw)
    poses = mesh.vertices[None] + np.tensordot(np.array([[0.5, 0.0, 0.2, 0.1], [0.3, 0.9, 0.0, 0.4]]), r.basis, 1)
    np.testing.assert_allclose(T.weights_many(poses), ref.weights_many(poses), rtol=0, atol=1e-12)
    np.testing.assert_allclose(T.gram, ref.gram, rtol=0, atol=1e-12 * np.abs(ref.gram).max())


def test_the_blocks_fold_to_the_one_block_answer(rig):
    """Blocks of 7 pairs (the fold restricted to the block's source triangles and vertices) give the
    operator of a single block of every pair, and the dense least squares' weights."""
    mesh, r = rig
    P = mesh.vertices + np.tensordot([0.2, 0.7, -0.3, 0.5], r.basis, 1) + 0.01 * np.sin(3 * mesh.vertices)
    small = SubspaceTransfer(mesh, r, None, source=mesh, chunk=7)
    whole = SubspaceTransfer(mesh, r, None, source=mesh, chunk=len(mesh.faces))
    np.testing.assert_allclose(small._W, whole._W, rtol=0, atol=1e-12 * np.abs(whole._W).max())
    A, b = small.dense_system(P)
    np.testing.assert_allclose(small.weights(P), np.linalg.lstsq(A, b, rcond=None)[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(small.gradient_operator(), whole.gradient_operator(), rtol=0,
                               atol=1e-12 * np.abs(whole.gradient_operator()).max())


def test_cancel_stops_between_blocks(rig, monkeypatch):
    mesh, r = rig
    folds = []
    real = SubspaceTransfer._fold
    monkeypatch.setattr(SubspaceTransfer, "_fold", lambda self, q, Hp: (folds.append(Hp[0]), real(self, q, Hp)))
    gen = SubspaceTransfer.prepare(mesh, r, None, source=mesh, chunk=40)
    first, second, third = next(gen), next(gen), next(gen)
    assert (first.done, second.done, third.done) == (1, 2, 3)
    assert folds == [0, 40]                       # two blocks folded, no more
    gen.close()
    with pytest.raises(StopIteration):
        next(gen)
    assert folds == [0, 40]


def test_memory_limit_refuses_before_the_operator(rig, monkeypatch):
    mesh, r = rig
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "100M")
    monkeypatch.setattr(subspace, "estimate_subspace_bytes", lambda *a: 200 << 20)
    monkeypatch.setattr(SubspaceTransfer, "_passes", lambda self: pytest.fail("the operator was built"))
    gen = SubspaceTransfer.prepare(mesh, r, None, source=mesh)
    with pytest.raises(MemoryBudgetError) as info:
        next(gen)
    assert str(info.value) == (
        f"rig mode (4 blendshapes on the target's {len(mesh.vertices)} vertices, {len(mesh.faces)} triangle pairs) "
        "needs about 0.2 GiB of memory but the limit DTVIEWER_MEMORY_LIMIT=100M allows 100 MiB; raise it "
        "(e.g. DTVIEWER_MEMORY_LIMIT=200M) or unset it to compare against the memory the machine has free.")


def test_estimate_is_above_every_measured_peak():
    for n, m, K, objective, peak in SUBSPACE_PEAKS:
        need = estimate_subspace_bytes(n, K, m, n, m, objective, 3)
        assert peak < need < 1.5 * peak, (n, K, objective, need / peak)
    base = estimate_subspace_bytes(87_585, 10, 175_256, 87_585, 175_256)
    assert estimate_subspace_bytes(87_585, 10, 175_256, 87_585, 175_256, "edge", 100) - base == 100 * (24 * 87_585 + 80)


def test_cli_memory_limit_one_line(rig, tmp_path, monkeypatch, capsys):
    mesh, r = rig
    write_obj(tmp_path / "cyl.obj", mesh.vertices, mesh.faces)
    np.savez(tmp_path / "poses.npz", vertices=r.evaluate(np.eye(4)))
    r.save(tmp_path / "rig.npz")
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "10M")
    out = tmp_path / "out"
    code = main(["transfer", "--source", str(tmp_path / "cyl.obj"), "--target", str(tmp_path / "cyl.obj"),
                 "--poses", str(tmp_path / "poses.npz"), "--target-basis", str(tmp_path / "rig.npz"), "-o", str(out),
                 "-q"])
    err = capsys.readouterr().err
    need = estimate_subspace_bytes(len(mesh.vertices), 4, len(mesh.faces), len(mesh.vertices), len(mesh.faces),
                                   "edge", 4)
    assert code == 2
    assert err == (f"dtviewer: error: rig mode (4 blendshapes on the target's {len(mesh.vertices)} vertices, "
                   f"{len(mesh.faces)} triangle pairs) needs about {need / (1 << 30):.1f} GiB of memory but the limit "
                   f"DTVIEWER_MEMORY_LIMIT=10M allows 10 MiB; raise it (e.g. DTVIEWER_MEMORY_LIMIT="
                   f"{-(-need // (1 << 20))}M) or unset it to compare against the memory the machine has free.\n")
    assert not out.exists()


def test_cli_refuses_before_loading_the_rig(rig, tmp_path, monkeypatch, capsys):
    mesh, r = rig
    write_obj(tmp_path / "cyl.obj", mesh.vertices, mesh.faces)
    np.savez(tmp_path / "poses.npz", vertices=r.evaluate(np.eye(4)))
    r.save(tmp_path / "rig.npz")
    monkeypatch.setenv("DTVIEWER_MEMORY_LIMIT", "10M")
    monkeypatch.setattr(subspace, "load_target_basis", lambda *a, **k: pytest.fail("the rig was loaded"))
    code = main(["transfer", "--source", str(tmp_path / "cyl.obj"), "--target", str(tmp_path / "cyl.obj"),
                 "--poses", str(tmp_path / "poses.npz"), "--target-basis", str(tmp_path / "rig.npz"), "-o",
                 str(tmp_path / "out"), "-q"])
    assert code == 2
    assert capsys.readouterr().err.startswith(
        f"dtviewer: error: rig mode (4 blendshapes on the target's {len(mesh.vertices)} vertices, "
        f"{len(mesh.faces)} triangle pairs) needs about ")


def test_rig_shape_count_reads_no_rig(rig, tmp_path):
    mesh, r = rig
    r.save(tmp_path / "rig.npz")
    assert subspace.rig_shape_count(tmp_path / "rig.npz") == 4
    folder = tmp_path / "shapes"
    folder.mkdir()
    for name in ("a", "b", "neutral"):
        write_obj(folder / f"{name}.obj", mesh.vertices, mesh.faces)
    assert subspace.rig_shape_count(folder) == 2
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    assert subspace.rig_shape_count(tmp_path / "junk.npz") is None
    assert subspace.rig_shape_count(tmp_path / "missing.npz") is None
