"""What may lie at an ordering cache file's path besides an ordering (a shared cache folder on a
cluster, a file put there by hand): a FIFO, whose read would wait forever, and a small file that
unpacks into gigabytes are ignored, logged and replaced like any damaged file, before anything is
read or decompressed; the factor is made as without the cache."""

from __future__ import annotations

import io
import logging
import os
import threading

import numpy as np
import pytest

from dtviewer.core import linalg, ordering_cache
from test_ordering_cache import grid_matrix

pytest.importorskip("sksparse.cholmod")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    monkeypatch.setattr(linalg, "ORDERED_FROM", 100)
    return tmp_path / "cache" / "orderings"


def key_path(K) -> tuple[str, "os.PathLike"]:
    key = ordering_cache.pattern_key(linalg.lower_triangle(K), "metis")
    return key, ordering_cache.path_for(key)


def said(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "dtviewer.core.ordering_cache"]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_at_the_files_path_is_ignored_not_waited_on(cache, rng, caplog):
    K = grid_matrix()
    B = rng.standard_normal((K.shape[0], 3))
    x = linalg.Factor(K, ordering="auto", cache=False).solve(B)
    key, path = key_path(K)
    cache.mkdir(parents=True)
    os.mkfifo(path)
    made = {}

    def factor():
        made["f"] = linalg.Factor(K, ordering="auto")

    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        worker = threading.Thread(target=factor, daemon=True)
        worker.start()
        worker.join(60)
        waited = worker.is_alive()
        if waited:          # a reader blocked in open(): a writer's open and close lets it go
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
            worker.join(60)
    assert not waited, "the cache's read waited on a FIFO"
    f = made["f"]
    assert f.ordering_source == "computed"
    np.testing.assert_allclose(f.solve(B), x, rtol=0, atol=1e-12 * np.abs(x).max())
    lines = said(caplog)
    assert len(lines) == 1 and str(path) in lines[0] and "not a regular file" in lines[0], lines
    assert path.is_file() and ordering_cache.read(path, key, K.shape[0]) is not None     # replaced


def test_a_file_that_unpacks_beyond_an_ordering_is_not_decompressed(cache, rng, caplog, monkeypatch):
    """The file holds this key and a 'permutation' of 4 million zeros (a few kilobytes
    compressed, 32 MB unpacked): refused by its declared size, never unpacked."""
    K = grid_matrix()
    n = K.shape[0]
    key, path = key_path(K)
    cache.mkdir(parents=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, perm=np.zeros(4_000_000, np.int64), key=np.array(key))
    path.write_bytes(buf.getvalue())
    assert path.stat().st_size < 8 * n + ordering_cache._SLACK        # small: passes the file size check
    unpacked = []
    real = np.lib.npyio.NpzFile.__getitem__
    monkeypatch.setattr(np.lib.npyio.NpzFile, "__getitem__", lambda self, k: unpacked.append(k) or real(self, k))
    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        f = linalg.Factor(K, ordering="auto")
    assert f.ordering_source == "computed" and "perm" not in unpacked
    lines = said(caplog)
    assert len(lines) == 1 and "more than an ordering of 900 unknowns" in lines[0], lines
    B = rng.standard_normal((n, 3))
    np.testing.assert_array_equal(linalg.Factor(K, ordering="auto").solve(B), f.solve(B))


def test_a_big_file_and_a_bare_npy_are_ignored_unread(cache, caplog):
    K = grid_matrix()
    n = K.shape[0]
    key, path = key_path(K)
    cache.mkdir(parents=True)
    with caplog.at_level(logging.WARNING, logger="dtviewer.core.ordering_cache"):
        path.write_bytes(b"\0" * (8 * n + (1 << 17)))
        assert ordering_cache.read(path, key, n) is None
        buf = io.BytesIO()
        np.save(buf, np.arange(n))
        path.write_bytes(buf.getvalue())
        assert ordering_cache.read(path, key, n) is None
    lines = said(caplog)
    assert len(lines) == 2 and "more than an ordering" in lines[0] and "not an .npz archive" in lines[1], lines


def test_kept_is_false_not_an_error_for_a_path_that_cannot_be_looked_at(tmp_path):
    """A name component longer than the file system allows (as a folder without search permission
    on the way, which the tests cannot make as root): Path.is_file raises OSError there."""
    long = tmp_path / ("a" * 300) / "orderings" / "k.npz"
    with pytest.raises(OSError):
        long.is_file()
    assert ordering_cache.kept(long) is False and ordering_cache.kept(None) is False
    good = tmp_path / "k.npz"
    good.write_bytes(b"x")
    assert ordering_cache.kept(good) is True and ordering_cache.kept(tmp_path) is False
