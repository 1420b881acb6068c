"""The ordering cache is bounded ($DTVIEWER_ORDERING_CACHE_SIZE): after a write the least recently
used orderings are removed until the rest fit, a read refreshes a file's use time, the file just
written is always kept, nothing but the cache's own files is touched, and several processes
reading, writing and evicting at once never see a partial or wrong ordering."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from dtviewer.core import ordering_cache

pytest.importorskip("sksparse.cholmod")

N = 5000


def pattern(i: int, n: int = N) -> sp.csc_matrix:
    """The lower triangle of a pattern of ``n`` unknowns, one of its own for each ``i``: the
    diagonal and one coupling ``(n - 1 - i, i)``."""
    L = sp.csc_matrix((np.ones(2), ([i, n - 1 - i], [i, i])), shape=(n, n)) + sp.identity(n, format="csc")
    L = sp.csc_matrix(sp.tril(L))
    L.sort_indices()
    return L


def perm_of(i: int, n: int = N) -> np.ndarray:
    return np.random.default_rng(100 + i).permutation(n)


def keep(i: int, n: int = N) -> tuple[np.ndarray, str]:
    """``ordering_cache.ordering`` of pattern ``i``: its permutation and how it was got."""
    perm, how = ordering_cache.ordering(pattern(i, n), "metis", lambda: perm_of(i, n))
    np.testing.assert_array_equal(perm, perm_of(i, n))
    return perm, how


def file_of(i: int, n: int = N) -> Path:
    return ordering_cache.path_for(ordering_cache.pattern_key(pattern(i, n), "metis"))


def kept_files(folder: Path) -> set[str]:
    return {p.name for p in folder.glob("*.npz")}


def used_at(path: Path, t: float) -> None:
    os.utime(path, (t, t))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE_SIZE", raising=False)
    return tmp_path / "cache" / "orderings"


HOUR = 3600.0


def test_the_least_recently_used_go_first_and_a_read_refreshes_a_file(cache, monkeypatch):
    # three orderings, used 3, 2 and 1 hours ago, in a cache bounded to three and a half of them
    for i in range(3):
        assert keep(i)[1] == "computed"
    size = file_of(0).stat().st_size
    sizes = [file_of(i).stat().st_size for i in range(3)]
    assert max(sizes) - min(sizes) < 0.05 * size          # about the same size each
    monkeypatch.setenv("DTVIEWER_ORDERING_CACHE_SIZE", str(int(3.5 * size)))
    now = time.time()
    for i in range(3):
        used_at(file_of(i), now - (3 - i) * HOUR)
    names = {i: file_of(i).name for i in range(6)}
    # reading the oldest makes it the most recently used
    assert keep(0)[1] == "read"
    assert file_of(0).stat().st_mtime > now - 60
    # a fourth: the least recently used (1) is removed, the one read (0) stays
    assert keep(3)[1] == "computed"
    assert kept_files(cache) == {names[0], names[2], names[3]}
    assert sum(p.stat().st_size for p in cache.glob("*.npz")) <= 3.5 * size
    # a fifth: 2 (an hour ago) goes, and the survivors are still read as kept
    for i in (0, 3):
        used_at(file_of(i), now - 0.5 * HOUR)
    assert keep(4)[1] == "computed"
    assert kept_files(cache) == {names[0], names[3], names[4]}
    assert [keep(i)[1] for i in (0, 3, 4)] == ["read"] * 3
    # used in the last ten minutes (the grace, for a reader on another host): kept over the bound
    assert keep(1)[1] == "computed"                       # removed: computed again (and kept)
    assert kept_files(cache) == {names[0], names[1], names[3], names[4]}
    for i, ago in [(0, 3), (3, 2), (4, 1)]:
        used_at(file_of(i), now - ago * HOUR)
    assert keep(2)[1] == "computed"
    assert kept_files(cache) == {names[1], names[2], names[4]}


def test_the_file_just_written_stays_whatever_the_bound_and_others_files_are_left_alone(cache, monkeypatch):
    keep(0)
    cache.joinpath("notes.txt").write_text("mine")
    (cache / ("f" * 64 + ".npz.bak")).write_bytes(b"x" * 100_000)
    os.symlink(cache / "notes.txt", cache / ("e" * 64 + ".npz"))
    monkeypatch.setenv("DTVIEWER_ORDERING_CACHE_SIZE", "1K")
    used_at(file_of(0), time.time() - HOUR)
    keep(1)
    assert kept_files(cache) == {file_of(1).name, "e" * 64 + ".npz"}
    assert sorted(p.name for p in cache.iterdir() if not p.name.endswith(".npz")) == \
        ["f" * 64 + ".npz.bak", "notes.txt"]
    assert (cache / "notes.txt").read_text() == "mine"


def test_the_bound_is_the_variables_and_zero_is_none(cache, monkeypatch, caplog):
    assert ordering_cache.size_limit() == ordering_cache.DEFAULT_SIZE == 1 << 30
    for text, want in [("64K", 64 << 10), ("2G", 2 << 30), ("1.5M", 3 << 19), ("12345", 12345), ("0", 0)]:
        monkeypatch.setenv("DTVIEWER_ORDERING_CACHE_SIZE", text)
        assert ordering_cache.size_limit() == want, text
    for i in range(4):
        keep(i)
    assert len(kept_files(cache)) == 4                    # 0: no bound
    monkeypatch.setenv("DTVIEWER_ORDERING_CACHE_SIZE", "a lot")
    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        assert ordering_cache.size_limit() == ordering_cache.DEFAULT_SIZE
    assert "DTVIEWER_ORDERING_CACHE_SIZE" in caplog.text and "'a lot'" in caplog.text


def test_a_file_removed_while_it_is_read_is_read_whole(cache, monkeypatch):
    """Another process's eviction removes a file between this reader's open and its read: the
    reader holds it open and reads the whole ordering."""
    keep(0)
    path = file_of(0)
    real = ordering_cache._open_regular

    def open_then_evicted(p):
        fh = real(p)
        assert ordering_cache.evict(cache, limit=1, grace=0) == [path]
        return fh

    monkeypatch.setattr(ordering_cache, "_open_regular", open_then_evicted)
    key = ordering_cache.pattern_key(pattern(0), "metis")
    np.testing.assert_array_equal(ordering_cache.read(path, key, N), perm_of(0))
    assert not path.exists()


def test_a_file_used_since_the_folder_was_listed_is_not_removed(cache, monkeypatch):
    for i in range(3):
        keep(i)
    now = time.time()
    for i in range(3):
        used_at(file_of(i), now - (3 - i) * HOUR)
    real = os.lstat

    def read_meanwhile(p, *a, **kw):          # another process reads 0 as the evictor looks at it
        if Path(p) == file_of(0):
            used_at(file_of(0), time.time())
        return real(p, *a, **kw)

    size = file_of(0).stat().st_size
    with monkeypatch.context() as m:
        m.setattr(os, "lstat", read_meanwhile)
        removed = ordering_cache.evict(cache, limit=int(2.5 * size))
    assert removed == [file_of(1)]
    assert kept_files(cache) == {file_of(0).name, file_of(2).name}


def _churn(folder: str, worker: int, rounds: int, start, bad, computed) -> None:
    """Keep and read the orderings of patterns 0..5 in turn, over and over; count in ``bad`` any
    wrong permutation or logged warning (a partial or foreign file), in ``computed`` the orderings
    not found kept."""
    os.environ["DTVIEWER_CACHE"] = folder
    ordering_cache.EVICT_GRACE = 0.0       # every file may go: the worst case on one machine
    warned = []

    class Seen(logging.Handler):
        def emit(self, record):
            warned.append(record.getMessage())

    logging.getLogger("dtviewer.core.ordering_cache").addHandler(Seen(logging.WARNING))
    start.wait()
    for r in range(rounds):
        for i in range(6):
            j = (i + worker + r) % 6
            perm, how = ordering_cache.ordering(pattern(j), "metis", lambda: perm_of(j))
            if how == "computed":
                with computed.get_lock():
                    computed.value += 1
            if not np.array_equal(perm, perm_of(j)):
                with bad.get_lock():
                    bad.value += 1
    if warned:
        with bad.get_lock():
            bad.value += 1000


def test_processes_reading_writing_and_evicting_at_once_never_see_a_partial_file(cache, monkeypatch, caplog):
    """Three processes keep six orderings in turn in a cache that holds about three, so each write
    evicts what the others are about to read, while this one reads them all: every ordering got
    is the right one, nothing is logged (no partial or foreign file was ever opened), no temporary
    file is left, and the bound holds once they are done."""
    keep(0)
    size = file_of(0).stat().st_size
    monkeypatch.setenv("DTVIEWER_ORDERING_CACHE_SIZE", str(int(3.5 * size)))
    monkeypatch.setattr(ordering_cache, "EVICT_GRACE", 0.0)
    ctx = mp.get_context("spawn")
    start, bad, computed = ctx.Event(), ctx.Value("i", 0), ctx.Value("i", 0)
    procs = [ctx.Process(target=_churn, args=(str(cache.parent), w, 8, start, bad, computed)) for w in range(3)]
    for p in procs:
        p.start()
    start.set()
    keys = {i: ordering_cache.pattern_key(pattern(i), "metis") for i in range(6)}
    reads = 0
    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        while any(p.is_alive() for p in procs):
            for i in range(6):
                got = ordering_cache.read(cache / f"{keys[i]}.npz", keys[i], N)
                if got is not None:
                    reads += 1
                    np.testing.assert_array_equal(got, perm_of(i))
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    assert bad.value == 0
    # without the bound each process computes each of the five orderings not kept at most once
    assert reads > 0 and computed.value > 3 * 5, computed.value
    assert not [r for r in caplog.records if r.name == "dtviewer.core.ordering_cache"]
    assert not list(cache.glob(".*.part"))
    ordering_cache.evict(cache)
    left = list(cache.glob("*.npz"))
    assert 1 <= len(left) <= 3 and sum(p.stat().st_size for p in left) <= 3.5 * size
    for p in left:
        i = next(i for i in range(6) if keys[i] == p.stem)
        np.testing.assert_array_equal(ordering_cache.read(p, keys[i], N), perm_of(i))
