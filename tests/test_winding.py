"""A target with faces wound against their neighbours (36 % of a closed sphere's faces reversed, as
in many game and scan assets): the correspondence winds each connected component consistently for
its normal tests (the file's faces unchanged) and warns once; the map and the transfer are those of
the consistently wound target."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.correspondence import WindingWarning, consistent_winding, correspond
from dtviewer.core.markers import Markers
from dtviewer.core.meshio import Mesh, bbox_diagonal
from dtviewer.core.transfer import Transfer


@pytest.fixture(scope="module")
def sphere():
    import trimesh

    s = trimesh.creation.icosphere(3)
    V, F = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
    flip = V[F].mean(axis=1)[:, 0] > 0.3
    mixed = F.copy()
    mixed[flip] = mixed[flip][:, ::-1]
    P = V.copy()
    P[:, 1] += 0.5 * np.maximum(P[:, 0], 0) ** 2
    return V, F, mixed, np.flatnonzero(flip), P


def test_consistent_winding(sphere):
    V, F, mixed, flip, _ = sphere
    same, none = consistent_winding(V, F)
    assert same is F and none.size == 0                       # nothing to do: the same array
    fixed, turned = consistent_winding(V, mixed)
    assert np.array_equal(turned, flip)                       # the minority is turned back
    assert np.array_equal(np.sort(fixed, axis=1), np.sort(F, axis=1))
    n = np.cross(V[fixed[:, 1]] - V[fixed[:, 0]], V[fixed[:, 2]] - V[fixed[:, 0]])
    n0 = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (np.einsum("ij,ij->i", n, n0) > 0).all()


def test_mixed_winding_target_maps_and_transfers_as_the_consistent_one(sphere):
    V, F, mixed, flip, P = sphere
    src = Mesh(V, F, name="src")
    ok = Mesh(V * [1.3, 1, 1], F, name="ok")
    bad = Mesh(V * [1.3, 1, 1], mixed, name="bad")
    markers = Markers(np.stack([[0, 3, 7, 11, 50, 120, 300, 500]] * 2, axis=1))
    a = correspond(src, ok, markers)
    with pytest.warns(WindingWarning) as caught:
        b = correspond(src, bad, markers)
    texts = [str(w.message) for w in caught if issubclass(w.category, WindingWarning)]
    assert texts == [f"bad: {len(flip):,} faces are wound against their neighbours (first face {flip[0]}): the "
                     "correspondence treats them as turned; fix the normals in the modeller, e.g. Recalculate "
                     "Outside"]
    assert np.array_equal(a.pairs, b.pairs)
    diag = bbox_diagonal(ok.vertices)
    assert np.abs(a.deformed - b.deformed).max() / diag < 1e-9
    assert b.report["target_unmatched"] == a.report["target_unmatched"] == 0.0
    assert (b.report["target_rewound"], b.report["source_rewound"], a.report["target_rewound"]) == (len(flip), 0, 0)
    # the transfer's gradients do not depend on the winding: the results agree
    x = Transfer(ok, a.pairs, source=src).pose(P)
    y = Transfer(bad, b.pairs, source=src).pose(P)
    assert np.abs(x - y).max() / diag < 1e-9


def test_paper_meshes_are_used_as_they_are(horse, camel):
    """The paper's meshes are wound consistently (the camel has 26 non-manifold edges, around which
    sheets are not linked): nothing is turned, the correspondence's inputs are the files' faces."""
    for mesh in (horse, camel):
        faces, turned = consistent_winding(mesh.vertices, mesh.faces)
        assert faces is mesh.faces and turned.size == 0


def test_correspond_cli_says_it(sphere, tmp_path, capfd):
    from dtviewer.cli import main
    from dtviewer.core.markers import save_markers
    from dtviewer.core.meshio import write_obj

    V, F, mixed, flip, _ = sphere
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "bad.obj", V * [1.3, 1, 1], mixed)
    save_markers(tmp_path / "m.cons", Markers(np.stack([[0, 3, 7, 11, 50, 120, 300, 500]] * 2, axis=1)))
    code = main(["correspond", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "bad.obj"),
                 "--markers", str(tmp_path / "m.cons"), "-o", str(tmp_path / "c.npz"), "-q"])
    out, err = capfd.readouterr()
    assert code == 0
    assert (f"dtviewer: warning: {tmp_path / 'bad.obj'}: {len(flip):,} faces are wound against their neighbours "
            f"(first face {flip[0]})") in err
    assert (f"  target rewound:            {len(flip):,} faces wound against their neighbours, treated as turned "
            "(fix the normals in the modeller)") in out


def test_many_parts_and_a_long_strip_are_each_wound_by_their_own_majority():
    """The parity walk is one breadth-first walk over every part (a walk per part took parts x faces:
    165 s for 8,000 parts of 80 faces); a long strip's faces are many steps from its root."""
    import trimesh

    s = trimesh.creation.icosphere(1)
    V0, F0 = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
    parts = 300
    V = np.concatenate([V0 + [3.0 * i, 0, 0] for i in range(parts)])
    F = np.concatenate([F0 + i * len(V0) for i in range(parts)])
    n = 2000                                         # a strip of 2 n triangles along x
    xs = np.arange(n + 1, dtype=np.float64)
    strip_V = np.concatenate([np.stack([xs, np.zeros_like(xs), np.full_like(xs, 10.0)], 1),
                              np.stack([xs, np.ones_like(xs), np.full_like(xs, 10.0)], 1)])
    i = np.arange(n)
    base = len(V)
    strip_F = np.concatenate([np.stack([i, i + 1, n + 1 + i], 1), np.stack([i + 1, n + 2 + i, n + 1 + i], 1)]) + base
    V, F = np.concatenate([V, strip_V]), np.concatenate([F, strip_F])
    flip = np.random.default_rng(3).random(len(F)) < 0.2
    mixed = F.copy()
    mixed[flip] = mixed[flip][:, [0, 2, 1]]
    out, turned = consistent_winding(V, mixed)
    np.testing.assert_array_equal(turned, np.flatnonzero(flip))   # each part's majority is the original
    np.testing.assert_array_equal(out, F)                          # turned back, the rest as they were
