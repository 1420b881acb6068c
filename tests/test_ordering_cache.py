"""The fill-reducing ordering kept per sparsity pattern (dtviewer.core.ordering_cache) and the
factor that uses it (linalg.Factor's ordering "auto"): a kept ordering gives the factor a fresh
one gives, a damaged or foreign file is ignored and replaced, the key follows the pattern, nothing
is written with the cache off, and concurrent writers leave a valid file."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from dtviewer.core import linalg, ordering_cache

pytest.importorskip("sksparse.cholmod")


def grid_matrix(k: int = 30, extra: tuple[int, int] | None = None) -> sp.csc_matrix:
    """An SPD matrix of a ``k x k`` grid (its Laplacian plus a little of the identity; ``extra``: one
    more coupling, which changes the pattern), CSC canonical."""
    n = k * k
    T = sp.diags([-np.ones(k - 1), 2 * np.ones(k), -np.ones(k - 1)], [-1, 0, 1])
    A = sp.kron(sp.identity(k), T) + sp.kron(T, sp.identity(k)) + 0.01 * sp.identity(n)
    A = sp.lil_matrix(A)
    if extra is not None:
        i, j = extra
        A[i, j] = A[j, i] = -0.5
        A[i, i] += 0.5
        A[j, j] += 0.5
    A = sp.csc_matrix(A)
    A.sort_indices()
    return A


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The cache in ``tmp_path/cache`` and on; METIS (cached) for any matrix of 100 unknowns or more."""
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    monkeypatch.setattr(linalg, "ORDERED_FROM", 100)
    return tmp_path / "cache" / "orderings"


def only_file(folder: Path) -> Path:
    files = sorted(folder.glob("*.npz"))
    assert len(files) == 1 and not list(folder.glob(".*.part"))
    return files[0]


def test_a_kept_ordering_gives_the_factor_and_solution_of_a_fresh_one(cache, rng):
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 3))
    fresh = linalg.Factor(K, ordering="auto")
    assert (fresh._ordering, fresh.ordering_source, fresh.supernodal) == ("metis", "computed", False)
    kept = linalg.Factor(K, ordering="auto")
    assert kept.ordering_source == "read"
    np.testing.assert_array_equal(kept.permutation(), fresh.permutation())
    # the same factor (a kept ordering and a computed one go the same way), so the same bits
    Lf, Lk = fresh._cholmod.L(), kept._cholmod.L()
    np.testing.assert_array_equal(Lf.indptr, Lk.indptr)
    np.testing.assert_array_equal(Lf.data, Lk.data)
    np.testing.assert_array_equal(kept.solve(B), fresh.solve(B))
    # ... and the solution of the system, as CHOLMOD's own ordering's (AMD) to rounding
    x = linalg.Factor(K, ordering="default").solve(B)
    assert kept._ordering == "metis" and not np.array_equal(kept.permutation(), linalg.Factor(
        K, ordering="default").permutation())
    assert np.abs(kept.solve(B) - x).max() <= 1e-12 * np.abs(x).max()
    assert np.abs(K @ kept.solve(B) - B).max() <= 1e-10 * np.abs(B).max()
    # in the factor's own order, and its multi-column solve, the same solution
    p = kept.permutation()
    np.testing.assert_array_equal(kept.solve_permuted(B[p]), kept.solve(B)[p])
    multi = kept.multi_solver()
    if multi is not None:
        assert np.abs(multi.solve(B) - kept.solve(B)).max() <= 1e-13 * np.abs(x).max()


def test_a_supernodal_factor_of_a_kept_ordering_solves_as_the_simplicial_one(cache, rng):
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 6))
    simplicial = linalg.Factor(K, ordering="auto")
    supernodal = linalg.Factor(K, supernodal=True, ordering="auto")
    assert supernodal.supernodal and supernodal.ordering_source == "read"
    x = simplicial.solve(B)
    assert np.abs(supernodal.solve(B) - x).max() <= 1e-12 * np.abs(x).max()
    p = supernodal.permutation()
    assert np.abs(supernodal.solve_permuted(B[p]) - x[p]).max() <= 1e-12 * np.abs(x).max()


def test_a_refactorization_of_the_same_pattern_reuses_the_permuted_pattern(cache, rng):
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 2))
    f = linalg.Factor(K, ordering="auto")
    K2 = K + sp.diags(rng.random(K.shape[0]))                     # the diagonal changed: same pattern
    K2 = sp.csc_matrix(K2)
    K2.sort_indices()
    f.refactor(K2)
    x = linalg.Factor(K2, ordering="default").solve(B)
    assert np.abs(f.solve(B) - x).max() <= 1e-12 * np.abs(x).max()
    # the lower triangle given (as the correspondence gives it)
    L2 = sp.tril(K2, format="csc")
    g = linalg.Factor(sp.tril(K, format="csc"), lower=True, supernodal=True, ordering="default", cache=True)
    assert g.ordering_source == "computed"          # CHOLMOD's default ordering: another key
    g.refactor(L2)
    assert np.abs(g.solve(B) - x).max() <= 1e-12 * np.abs(x).max()


def damaged_files(good: Path, n: int, key: str, other: Path):
    """(why, bytes) of files that must not be trusted in place of ``good`` (``key``, ``n`` unknowns;
    ``other``: a good file of another pattern)."""
    data = good.read_bytes()
    perm = np.load(good, allow_pickle=False)["perm"]
    out = [("garbage", b"not an npz at all"), ("truncated", data[: len(data) // 2]),
           ("empty", b""), ("foreign", other.read_bytes())]

    def npz(**arrays) -> bytes:
        import io

        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    out.append(("short", npz(perm=perm[:-1], key=np.array(key))))
    out.append(("long", npz(perm=np.append(perm, n), key=np.array(key))))
    repeated = perm.copy()
    repeated[0] = repeated[1]
    out.append(("repeated", npz(perm=repeated, key=np.array(key))))
    out.append(("out of range", npz(perm=perm - 1, key=np.array(key))))
    out.append(("floats", npz(perm=perm.astype(np.float64), key=np.array(key))))
    out.append(("no key", npz(perm=perm)))
    out.append(("pickled", npz(perm=np.array([perm], dtype=object), key=np.array(key))))
    return out


def test_a_damaged_or_foreign_file_is_ignored_logged_and_replaced(cache, rng, caplog):
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 3))
    fresh = linalg.Factor(K, ordering="auto")
    good = only_file(cache)
    keep = good.read_bytes()
    # a good file of another pattern (one more coupling), for the foreign case
    linalg.Factor(grid_matrix(extra=(0, 57)), ordering="auto")
    other = next(p for p in cache.glob("*.npz") if p != good)
    key = good.stem
    assert key == ordering_cache.pattern_key(linalg.lower_triangle(K), "metis")
    x = fresh.solve(B)
    for why, content in damaged_files(good, K.shape[0], key, other):
        good.write_bytes(content)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
            f = linalg.Factor(K, ordering="auto")
        assert f.ordering_source == "computed", why
        np.testing.assert_array_equal(f.solve(B), x)
        said = [r.getMessage() for r in caplog.records if r.name == "dtviewer.core.ordering_cache"]
        assert len(said) == 1 and str(good) in said[0] and "ignoring" in said[0], (why, said)
        assert good.read_bytes() == keep, why        # replaced by the good one
        assert linalg.Factor(K, ordering="auto").ordering_source == "read", why


def test_the_key_follows_the_pattern_method_and_libraries_not_the_values(cache, monkeypatch):
    K = grid_matrix()
    L = linalg.lower_triangle(K)
    key = ordering_cache.pattern_key(L, "metis")
    # other values, same pattern: the same key
    L2 = L.copy()
    L2.data = L2.data * 3.0 + 1.0
    assert ordering_cache.pattern_key(L2, "metis") == key
    # the index arrays' type does not matter
    L3 = sp.csc_matrix((L.data, L.indices.astype(np.int64), L.indptr.astype(np.int64)), shape=L.shape)
    assert ordering_cache.pattern_key(L3, "metis") == key
    # one more coupling, one entry moved, another size, another method, another library: another key
    assert ordering_cache.pattern_key(linalg.lower_triangle(grid_matrix(extra=(0, 57))), "metis") != key
    moved = L.copy()
    col = 5
    lo, hi = moved.indptr[col], moved.indptr[col + 1]
    assert moved.indices[hi - 1] + 1 < moved.shape[0] and hi - lo >= 2
    moved.indices[hi - 1] += 1
    assert moved.nnz == L.nnz and ordering_cache.pattern_key(moved, "metis") != key
    assert ordering_cache.pattern_key(linalg.lower_triangle(grid_matrix(31)), "metis") != key
    assert ordering_cache.pattern_key(L, "amd") != key
    monkeypatch.setattr(ordering_cache, "_versions", ["scikit-sparse 9; libmetis.so.6.0.0"])
    assert ordering_cache.pattern_key(L, "metis") != key
    # and the factor's file is named by its key: a changed pattern is another file
    monkeypatch.undo()
    monkeypatch.setenv("DTVIEWER_CACHE", str(cache.parent))
    monkeypatch.setattr(linalg, "ORDERED_FROM", 100)
    linalg.Factor(K, ordering="auto")
    linalg.Factor(grid_matrix(extra=(0, 57)), ordering="auto")
    assert len(list(cache.glob("*.npz"))) == 2 and (cache / f"{key}.npz").is_file()


@pytest.mark.parametrize("off", ["off", "0", "no", "FALSE"])
def test_nothing_is_read_or_written_with_the_cache_off(cache, rng, monkeypatch, off):
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 3))
    on = linalg.Factor(K, ordering="auto")
    before = sorted(p.name for p in cache.rglob("*"))
    monkeypatch.setenv("DTVIEWER_ORDERING_CACHE", off)
    assert not ordering_cache.enabled() and ordering_cache.folder() is None
    (cache / f"{ordering_cache.pattern_key(linalg.lower_triangle(K), 'metis')}.npz").write_bytes(b"damaged")
    f = linalg.Factor(K, ordering="auto")
    assert f.ordering_source == "uncached"
    np.testing.assert_array_equal(f.solve(B), on.solve(B))      # the same ordering, computed
    linalg.Factor(grid_matrix(extra=(0, 57)), ordering="auto")
    assert sorted(p.name for p in cache.rglob("*")) == before
    monkeypatch.setenv("DTVIEWER_CACHE", str(cache.parent / "never"))
    linalg.Factor(grid_matrix(32), ordering="auto")
    assert not (cache.parent / "never").exists()


def test_the_cache_folder_is_the_variables_else_the_platforms(tmp_path, monkeypatch):
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "c"))
    assert ordering_cache.folder() == tmp_path / "c" / "orderings"
    monkeypatch.delenv("DTVIEWER_CACHE")
    assert ordering_cache.folder() == ordering_cache.user_cache_root() / "orderings"
    if os.name == "posix" and os.uname().sysname == "Linux":
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert ordering_cache.folder() == tmp_path / "xdg" / "dtviewer" / "orderings"


def test_the_tests_keep_the_cache_in_a_temporary_folder(tmp_path_factory):
    root = Path(os.environ["DTVIEWER_CACHE"])
    assert ordering_cache.folder() == root / "orderings"
    assert root.is_relative_to(tmp_path_factory.getbasetemp())


def test_a_cache_that_cannot_be_written_is_logged_and_the_factor_made(tmp_path, monkeypatch, rng, caplog):
    blocker = tmp_path / "a-file"
    blocker.write_text("in the way")
    monkeypatch.setenv("DTVIEWER_CACHE", str(blocker / "cache"))
    monkeypatch.setattr(linalg, "ORDERED_FROM", 100)
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 3))
    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        f = linalg.Factor(K, ordering="auto")
    assert f.ordering_source == "computed"
    said = [r.getMessage() for r in caplog.records if r.name == "dtviewer.core.ordering_cache"]
    assert len(said) == 1 and "could not keep" in said[0]
    x = linalg.Factor(K, ordering="default").solve(B)
    assert np.abs(f.solve(B) - x).max() <= 1e-12 * np.abs(x).max()


def _write_many(folder: str, key: str, perm_seed: int, times: int, start) -> None:
    from dtviewer.core import ordering_cache as oc

    start.wait()
    perm = np.random.default_rng(perm_seed).permutation(5000)
    for _ in range(times):
        assert oc.write(Path(folder) / f"{key}.npz", key, perm)


def test_concurrent_writers_leave_a_valid_file_and_readers_never_see_a_partial_one(tmp_path, caplog):
    """Two processes (two batch workers) keep the same key's ordering at once, many times, while
    this one reads it: every read is a whole file (theirs differ, so each read is one of the two),
    nothing is logged, and the file left is valid, with no temporary files beside it."""
    folder = tmp_path / "orderings"
    key = "k" * 64
    ctx = mp.get_context("spawn")
    start = ctx.Event()
    procs = [ctx.Process(target=_write_many, args=(str(folder), key, seed, 60, start)) for seed in (1, 2)]
    for p in procs:
        p.start()
    start.set()
    perms = {seed: np.random.default_rng(seed).permutation(5000) for seed in (1, 2)}
    reads = 0
    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        while any(p.is_alive() for p in procs):
            got = ordering_cache.read(folder / f"{key}.npz", key, 5000)
            if got is not None:
                reads += 1
                assert any(np.array_equal(got, q) for q in perms.values())
    assert reads > 0
    for p in procs:
        p.join(30)
        assert p.exitcode == 0
    assert not [r for r in caplog.records if r.name == "dtviewer.core.ordering_cache"]
    final = ordering_cache.read(folder / f"{key}.npz", key, 5000)
    assert any(np.array_equal(final, q) for q in perms.values())
    assert sorted(p.name for p in folder.iterdir()) == [f"{key}.npz"]


def test_a_cholmod_without_metis_orders_by_its_default_and_keeps_that(cache, rng, monkeypatch, caplog):
    import sksparse.cholmod as cholmod

    real = cholmod.analyze

    def no_metis(A, mode="auto", ordering_method="default", **kw):
        if ordering_method == "metis":
            raise cholmod.CholmodError("METIS not installed")
        return real(A, mode=mode, ordering_method=ordering_method, **kw)

    monkeypatch.setattr(cholmod, "analyze", no_metis)
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 3))
    with caplog.at_level(logging.WARNING):
        f = linalg.Factor(K, ordering="auto")
    assert f.ordering_source == "computed" and any("cannot order by metis" in r.getMessage() for r in caplog.records)
    d = linalg.Factor(K, ordering="default")
    np.testing.assert_array_equal(f.permutation(), d.permutation())
    x = d.solve(B)
    assert np.abs(f.solve(B) - x).max() <= 1e-12 * np.abs(x).max()
    assert linalg.Factor(K, ordering="auto").ordering_source == "read"


def test_a_cache_path_that_cannot_be_looked_at_never_fails_a_transfer(monkeypatch):
    """``linalg.ordering_kept`` (the set-up's estimate) asked ``is_file()`` of the cache path, which
    raises OSError for a name too long: the whole transfer failed at set-up because of the cache."""
    from meshes import cylinder

    from dtviewer.core.transfer import Transfer

    monkeypatch.setenv("DTVIEWER_CACHE", "/tmp/" + "a" * 300)
    monkeypatch.setattr(linalg, "ORDERED_FROM", 100)
    V, F = cylinder(16, 12)
    K = Transfer((V, F))._K_ff
    assert linalg.ordering_kept(K) is False
    T = Transfer((V, F), None, source=(V * 1.1, F))
    assert np.abs(T.pose(V * 1.1) - V).max() < 1e-9 * np.linalg.norm(V.max(0) - V.min(0))


def test_the_key_names_the_ordering_libraries_only_not_others_whose_names_hold_theirs():
    """Mesa maps libdrm_amdgpu.so once a window draws: its name holds "amd", and the key took it
    for one of the ordering's libraries, so a process that had drawn (the viewer, a test run after
    the window tests) computed other keys than the command line's for the same matrix and read
    none of its orderings."""
    maps = [f"7f00-7f01 r-xp 00000000 08:01 1 /usr/lib/x86_64-linux-gnu/{name}\n" for name in (
        "libamd.so.2.4.6", "libcamd.so.2.4.6", "libccolamd.so.2.9.6", "libcholmod.so.3.0.14",
        "libcolamd.so.2.9.6", "libmetis.so.5.1.0", "libsuitesparseconfig.so.5.12.0",
        "libdrm_amdgpu.so.1.0.0", "libamdhip64.so.5", "libLLVM-15.so.1", "libvtkCommonCore-9.3.so.1")]
    maps.append("7f02-7f03 rw-p 00000000 00:00 0 [heap]\n")
    assert ordering_cache.solver_libraries(maps) == [
        "libamd.so.2.4.6", "libcamd.so.2.4.6", "libccolamd.so.2.9.6", "libcholmod.so.3.0.14",
        "libcolamd.so.2.9.6", "libmetis.so.5.1.0", "libsuitesparseconfig.so.5.12.0"]
    pytest.importorskip("sksparse.cholmod")    # the libraries loaded, as library_versions loads them

    with open("/proc/self/maps") as fh:
        here = ordering_cache.solver_libraries(fh)
    assert here and all("amdgpu" not in n for n in here)
