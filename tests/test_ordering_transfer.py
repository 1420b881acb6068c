"""The transfer's factorization with the fill-reducing ordering kept per target
(dtviewer.core.ordering_cache): the set-up that reads it gives the poses of the one that computed
it, bit for bit, and CHOLMOD's default ordering's to rounding; the viewer's child factorization
reads the same file."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core import linalg
from dtviewer.core.meshio import Mesh, bbox_diagonal
from dtviewer.core.progress import run
from dtviewer.core.transfer import Transfer

pytest.importorskip("sksparse.cholmod")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    return tmp_path / "cache" / "orderings"


def test_a_kept_ordering_gives_the_computed_ones_poses_and_amds_to_rounding(camel, horse, horse_poses,
                                                                             horse_camel_markers, cache,
                                                                             monkeypatch, rng):
    P = camel.vertices + 0.01 * rng.standard_normal(camel.vertices.shape)
    Ps = np.stack([P + 0.002 * k * rng.standard_normal(P.shape) for k in range(4)])
    diag = bbox_diagonal(camel.vertices)
    amd = Transfer(camel, None, source=camel)                   # 21,886 unknowns: below ORDERED_FROM
    assert amd._factor._ordering == "default" and amd._factor.ordering_source is None
    assert not cache.exists()
    monkeypatch.setattr(linalg, "ORDERED_FROM", 1000)
    cold = Transfer(camel, None, source=camel)
    assert (cold._factor._ordering, cold._factor.ordering_source) == ("metis", "computed")
    assert len(list(cache.glob("*.npz"))) == 1
    warm = Transfer(camel, None, source=camel)
    assert warm._factor.ordering_source == "read"
    np.testing.assert_array_equal(warm.pose(P), cold.pose(P))
    np.testing.assert_array_equal(warm.poses(Ps), cold.poses(Ps))
    assert np.abs(warm.pose(P) - amd.pose(P)).max() <= 1e-9 * diag
    assert np.abs(warm.poses(Ps) - amd.poses(Ps)).max() <= 1e-9 * diag
    # a sequence as the command line solves it (the multi-column solve where it pays)
    seq_warm, seq_amd = run(warm.sequence(Ps)), run(amd.sequence(Ps))
    assert np.abs(seq_warm - seq_amd).max() <= 1e-9 * diag
    # horse -> camel: the same target's pattern, so the same kept ordering
    from dtviewer.core.correspondence import CorrespondenceParams, correspond

    corr = correspond(horse, camel, horse_camel_markers, CorrespondenceParams())
    a = Transfer(camel, corr.pairs, source=horse)
    assert a._factor.ordering_source == "read" and len(list(cache.glob("*.npz"))) == 1
    monkeypatch.setattr(linalg, "ORDERED_FROM", 10**9)
    b = Transfer(camel, corr.pairs, source=horse)
    for pose in horse_poses.vertices[:3]:
        assert np.abs(a.pose(pose) - b.pose(pose)).max() <= 1e-9 * diag


def test_the_viewers_child_factorization_reads_the_ordering_the_command_line_kept(camel, cache, rng):
    """Above ORDERED_FROM (the camel subdivided: 87,584 unknowns) without any patching, as the
    child process sees it: the in-process set-up keeps the ordering, the child reads it."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from meshes import subdivide

    from dtviewer.core.factor_process import ChildFactorization, child_possible

    if not child_possible():
        pytest.skip("no child factorization on this machine (numba or scikit-sparse missing)")
    big = Mesh(*subdivide(camel.vertices, camel.faces, 2))
    here = Transfer(big, None, source=big)
    assert len(here._layout.free) >= linalg.ORDERED_FROM
    assert (here._factor._ordering, here._factor.ordering_source) == ("metis", "computed")
    kept = sorted(cache.glob("*.npz"))
    assert len(kept) == 1
    before = kept[0].stat().st_ino          # a write renames another file in (a read sets the time)
    child = ChildFactorization()
    there = Transfer(big, None, source=big, factorize=child)
    assert type(there._factor).__name__ == "ShippedFactor"
    np.testing.assert_array_equal(there._factor.permutation(), here._factor.permutation())
    assert kept[0].stat().st_ino == before                       # read, not written again
    P = big.vertices + 0.01 * rng.standard_normal(big.vertices.shape)
    assert np.abs(there.pose(P) - here.pose(P)).max() <= 1e-9 * bbox_diagonal(big.vertices)


def test_the_set_up_estimate_includes_metis_analysis_only_while_no_ordering_is_kept(camel, cache, monkeypatch):
    monkeypatch.setattr(linalg, "ORDERED_FROM", 1000)

    def estimated():
        gen = Transfer.prepare(camel, None, source=camel)
        items = []
        for item in gen:
            items.append(item)
        return [i.data["estimated_seconds"] for i in items if i.data and "estimated_seconds" in i.data][0]

    monkeypatch.setenv("DTVIEWER_CACHE", str(cache.parent.parent / "first"))
    n = len(Transfer(camel, None, source=camel)._layout.free)          # (kept in another folder)
    monkeypatch.setenv("DTVIEWER_CACHE", str(cache.parent))
    cold = estimated()
    assert cold == pytest.approx(linalg.estimate_factor_seconds(n, kept=False))
    warm = estimated()
    assert warm == pytest.approx(linalg.estimate_factor_seconds(n, kept=True)) and warm < cold
    T = Transfer(camel, None, source=camel)
    assert linalg.ordering_kept(T._K_ff)
    monkeypatch.setenv("DTVIEWER_CACHE", str(cache.parent.parent / "another"))
    assert not linalg.ordering_kept(T._K_ff)
    monkeypatch.setenv("DTVIEWER_ORDERING_CACHE", "off")
    assert not linalg.ordering_kept(T._K_ff)
    monkeypatch.setattr(linalg, "ORDERED_FROM", 10**9)          # CHOLMOD's default: nothing to compute
    assert linalg.ordering_kept(T._K_ff)
