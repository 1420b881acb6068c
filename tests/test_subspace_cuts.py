"""Cuts in the subspace (rig) transfer: a slit modelled with coincident vertices (closed lips)
opens in the rig's result only if a blendshape opens it.  The subspace solve joins nothing, so a
rig whose blendshapes open the slit reproduces a slit-opening pose; a rig built by the full
transfer opens it only when built with ``keep_cuts=True`` (by default the build joins the target's
coincident vertices, so every built blendshape keeps the slit shut), and then the rig path warns
as the free transfer does."""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.subspace import (RIG_JOINED, SubspaceTransfer, TargetBasis, build_target_rig, rig_opening_cut,
                                    rig_opens_cuts)
from batchdata import slit_job
from meshes import bend_twist
from test_transfer_cuts import opened, slit_grid, slits_grid

pytestmark = pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")

WEIGHTS = np.array([[0.6, 0.3, 0.2], [0.0, 0.5, 0.0], [1.0, 0.0, 0.7]])


def slit_rig(V=None):
    """The slit grid (its vertices ``V`` if given, e.g. as read back from a file) and a source rig
    of three shapes, the first opening the slit; poses made of them (``WEIGHTS``: the first and
    third open the slit, the second does not)."""
    V0, F, originals, copies = slit_grid()
    V = V0 if V is None else V
    shapes = np.stack([opened(V, copies), bend_twist(V, 0.9, 0.0), bend_twist(V, 0.0, 0.8)])
    rig = TargetBasis(V, shapes - V, ["open", "bend", "twist"])
    return V, F, originals, copies, rig, rig.evaluate(WEIGHTS)


@pytest.mark.parametrize("objective", ["edge", "full"])
def test_a_rig_that_opens_the_slit_reproduces_a_slit_opening_pose(objective):
    V, F, originals, copies, rig, P = slit_rig()
    diag = bbox_diagonal(V)
    T = SubspaceTransfer((V, F), rig, None, source=(V, F), objective=objective)
    W, X = T.weights_many(P), rig.evaluate(T.weights_many(P))
    assert np.abs(W - WEIGHTS).max() <= 1e-9
    assert np.abs(X - P).max() <= 1e-9 * diag
    assert rig_opens_cuts(rig) is True
    assert T.opening_cut(P) is None                       # nothing to warn: the rig opens it


def test_a_rig_built_with_keep_cuts_opens_the_slit_and_the_default_build_keeps_it_shut():
    V, F, originals, copies, source_rig, P = slit_rig()
    diag = bbox_diagonal(V)
    kept = build_target_rig((V, F), source_rig, (V, F), keep_cuts=True)
    assert np.abs(kept.basis - source_rig.basis).max() <= 1e-9 * diag     # identity: the source rig back
    T = SubspaceTransfer((V, F), kept, None, source=(V, F))
    W = T.weights_many(P)
    assert np.abs(W - WEIGHTS).max() <= 1e-9
    assert np.abs(kept.evaluate(W) - P).max() <= 1e-9 * diag
    assert T.opening_cut(P) is None

    joined = build_target_rig((V, F), source_rig, (V, F))              # the default: lips joined
    assert np.array_equal(joined.basis[:, copies], joined.basis[:, originals])
    assert rig_opens_cuts(joined) is False
    T = SubspaceTransfer((V, F), joined, None, source=(V, F))
    X = joined.evaluate(T.weights_many(P))
    assert np.array_equal(X[:, copies], X[:, originals])                # shut in every frame
    # a shut slit misses half the opening on one lip at least (0.6 x 0.8 = 0.48 in the first pose)
    gap = np.linalg.norm(P[0, copies] - P[0, originals], axis=1)
    assert gap.max() == pytest.approx(0.48, abs=1e-12)
    assert np.linalg.norm(X[0] - P[0], axis=1).max() >= 0.5 * gap.max() - 1e-12
    cut = T.opening_cut(P)
    assert cut is not None and cut.pose == 0 and set(cut.vertices) == {originals[0], copies[0]}
    assert cut.distance == pytest.approx(np.linalg.norm(P[0, copies[0]] - P[0, originals[0]]), abs=0)
    text = cut.message("talk", "pass --keep-cuts", joined=RIG_JOINED)
    assert text == (f"source vertices {originals[0]}, {copies[0]} share one position in the reference but move "
                    f"apart in pose 1 (talk) by {cut.distance:.3g} (a cut that opens, such as lips); {RIG_JOINED}; "
                    "pass --keep-cuts if they must open too")


def test_no_warning_when_the_source_keeps_its_cuts_or_the_target_has_none():
    V, F, originals, copies, source_rig, P = slit_rig()
    joined = build_target_rig((V, F), source_rig, (V, F))
    T = SubspaceTransfer((V, F), joined, None, source=(V, F))
    assert T.opening_cut(P[[1]]) is None                               # the pose that keeps it shut
    n = len(V) - len(copies)                                           # the grid without the slit
    Fp = np.where(F >= n, originals[np.clip(F - n, 0, len(copies) - 1)], F)
    plain = TargetBasis(V[:n], joined.basis[:, :n])
    assert rig_opens_cuts(plain) is None
    assert rig_opening_cut(V, P, plain) is None
    same = np.stack([np.arange(len(F))] * 2, axis=1)                   # triangle t onto triangle t
    assert SubspaceTransfer((V[:n], Fp), plain, same, source=(V, F)).opening_cut(P) is None


# -- dtviewer transfer --target-basis / --source-basis ------------------------------------------

@pytest.fixture
def lips(tmp_path):
    from dtviewer.core.meshio import write_obj

    V, F, originals, copies, rig, P = slit_rig()
    write_obj(tmp_path / "face.obj", V, F)
    np.savez(tmp_path / "talk.npz", vertices=P, names=np.asarray(["say", "hum", "shout"]))
    rig.save(tmp_path / "source-rig.npz")
    build_target_rig((V, F), rig, (V, F)).save(tmp_path / "joined-rig.npz")
    return tmp_path, originals, copies, P


def _rig_transfer(root, out, *extra):
    from dtviewer.cli import main

    return main(["transfer", "--source", str(root / "face.obj"), "--target", str(root / "face.obj"),
                 "--poses", str(root / "talk.npz"), "-o", str(root / out), "--format", "npz", "-q", *extra])


def _weights(folder):
    rows = (folder / "weights.csv").read_text().splitlines()
    assert rows[0] == "frame,open,bend,twist"
    return np.array([[float(x) for x in r.split(",")[1:]] for r in rows[1:]])


def _warning(originals, copies, pose, name, joined, fix):
    return (f"share one position in the reference but move apart in pose {pose} ({name}) by 0.48 (a cut that "
            f"opens, such as lips); {joined}; {fix} if they must open too")


def test_source_basis_builds_a_rig_that_keeps_the_lips_shut_and_says_so(lips, capsys):
    import json

    root, originals, copies, P = lips
    assert _rig_transfer(root, "out", "--source-basis", str(root / "source-rig.npz")) == 0
    err = capsys.readouterr().err
    assert err.count("move apart") == 1
    assert f"dtviewer: warning: {root / 'face.obj'}: source vertices {originals[0]}, {copies[0]} " in err
    assert _warning(originals, copies, 1, "say", RIG_JOINED, "pass --keep-cuts (the rig is then built with them "
                    "apart)") in err
    with np.load(root / "out" / "target-rig.npz", allow_pickle=False) as z:
        basis = z["basis"]
    assert np.array_equal(basis[:, copies], basis[:, originals])
    assert np.abs(_weights(root / "out") - WEIGHTS).max() > 0.01        # the rig cannot say "open"
    manifest = json.loads((root / "out" / "manifest.json").read_text())
    assert manifest["keep_cuts"] is False


def test_source_basis_with_keep_cuts_builds_a_rig_that_opens_the_lips(lips, capsys):
    import json

    root, originals, copies, P = lips
    V, F, _, _, source_rig, _ = slit_rig()
    assert _rig_transfer(root, "out", "--source-basis", str(root / "source-rig.npz"), "--keep-cuts",
                         "--fit-error", "--json") == 0
    captured = capsys.readouterr()
    assert "move apart" not in captured.err
    info = json.loads(captured.out)
    assert info["keep_cuts"] is True and info["opening_cut"] is None
    with np.load(root / "out" / "target-rig.npz", allow_pickle=False) as z:
        assert np.abs(z["basis"] - source_rig.basis).max() <= 1e-9 * bbox_diagonal(V)
    assert np.abs(_weights(root / "out") - WEIGHTS).max() <= 1e-9       # every pose, the slit open
    assert max(info["fit_error"]["max_pct"]) <= 1e-7                   # the free transfer opens it too
    assert json.loads((root / "out" / "manifest.json").read_text())["keep_cuts"] is True


def test_target_basis_warns_when_the_rig_cannot_open_the_lips_or_the_fit_s_free_transfer_joins_them(lips, capsys):
    root, originals, copies, P = lips
    assert _rig_transfer(root, "a", "--target-basis", str(root / "joined-rig.npz")) == 0
    err = capsys.readouterr().err
    assert err.count("move apart") == 1
    assert _warning(originals, copies, 1, "say", RIG_JOINED, "drive a rig whose blendshapes open them") in err
    # a rig that opens them: nothing to say, unless --fit-error measures against a free transfer
    # that joins them
    assert _rig_transfer(root, "b", "--target-basis", str(root / "source-rig.npz")) == 0
    assert "move apart" not in capsys.readouterr().err
    assert np.abs(_weights(root / "b") - WEIGHTS).max() <= 1e-9
    assert _rig_transfer(root, "c", "--target-basis", str(root / "source-rig.npz"), "--fit-error") == 0
    err = capsys.readouterr().err
    assert err.count("move apart") == 1
    assert _warning(originals, copies, 1, "say", "the free transfer that --fit-error measures the rig against "
                    "joins the target's cuts", "pass --keep-cuts") in err
    assert _rig_transfer(root, "d", "--target-basis", str(root / "source-rig.npz"), "--fit-error",
                         "--keep-cuts") == 0
    assert "move apart" not in capsys.readouterr().err


def test_batch_rig_pair_warns_as_transfer_target_basis_does(lips, capsys):
    import json

    from dtviewer.cli import main

    root, originals, copies, P = lips
    for rig, out in (("joined-rig.npz", "b0"), ("source-rig.npz", "b1")):
        slit_job(root, character=f'target_basis = "{rig}"')
        assert main(["batch", str(root / "job.toml"), "-o", str(root / out), "-q", "--workers", "1"]) == 0
        err = capsys.readouterr().err
        record = json.loads((root / out / "batch-report.json").read_text())["pairs"][0]
        manifest = json.loads((root / out / "lips" / "talk" / "manifest.json").read_text())
        assert manifest["keep_cuts"] is False
        if rig == "source-rig.npz":                      # the rig opens the lips: nothing to say
            assert "move apart" not in err and "warning" not in record
            assert np.abs(_weights(root / out / "lips" / "talk") - WEIGHTS).max() <= 1e-9
            continue
        text = _warning(originals, copies, 1, "say", RIG_JOINED, "drive a rig whose blendshapes open them")
        assert text in record["warning"]
        assert f"batch: lips/talk: warning: {record['warning']}" in err.splitlines()
        assert _rig_transfer(root, "t", "--target-basis", str(root / rig)) == 0
        assert f"dtviewer: warning: {record['warning']}" in capsys.readouterr().err   # the same words


def two_slits():
    """The 10 x 10 grid with two slits, the lips along row 5 and an eyelid along row 2 (columns 3
    to 5 copied, the quads above each slit using the copies).  Returns ``V, F, lips, eyelid``, each
    slit as ``(originals, copies)``."""
    V, F, (lips, eyelid) = slits_grid((5, 2))
    return V, F, lips, eyelid


def test_a_rig_that_opens_the_eyelid_but_not_the_lips_is_warned_of_when_the_lips_open():
    from dtviewer.core.subspace import _opening_cuts
    from dtviewer.core.weld import opening_cut

    V, F, (lips, lips_up), (eye, eye_up) = two_slits()
    bend = bend_twist(V, 0.9, 0.0) - V
    open_lips, open_eye = np.zeros_like(V), np.zeros_like(V)
    open_lips[lips_up, 2] = 0.8
    open_eye[eye_up, 2] = 0.3
    source_rig = TargetBasis(V, np.stack([open_lips, open_eye, bend]), ["lips", "eye", "bend"])
    P = source_rig.evaluate(np.array([[1.0, 0.0, 0.2], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]]))
    # every opening cut, in the order opening_cut finds the first: the lips' in pose 1, the eyelid's in pose 2
    cuts = list(_opening_cuts(V, P))
    assert [(c.pose, sorted(c.vertices)) for c in cuts] == \
        [(0, [o, u]) for o, u in zip(lips, lips_up)] + [(1, [o, u]) for o, u in zip(eye, eye_up)]
    first = opening_cut(V, P)
    assert (first.pose, list(first.vertices), first.distance) == (cuts[0].pose, list(cuts[0].vertices),
                                                                 cuts[0].distance)
    assert np.abs(np.array([c.distance for c in cuts]) - np.r_[[0.8] * 3, [0.3] * 3]).max() <= 1e-12
    eye_only = TargetBasis(V, np.stack([open_eye, bend]), ["eye", "bend"])
    both = TargetBasis(V, np.stack([open_lips, open_eye, bend]), ["lips", "eye", "bend"])
    assert rig_opens_cuts(eye_only) is True
    T = SubspaceTransfer((V, F), eye_only, None, source=(V, F))
    cut = T.opening_cut(P)
    assert cut.pose == 0 and sorted(cut.vertices) == [lips[0], lips_up[0]] and abs(cut.distance - 0.8) <= 1e-12
    assert T.opening_cut(P[1:]) is None                                # only the eyelid opens: the rig does
    assert SubspaceTransfer((V, F), both, None, source=(V, F)).opening_cut(P) is None
    # without the map the rig path cannot tell which of the target's cuts a source cut meets
    assert rig_opening_cut(V, P, eye_only) is None


def _grid_cut_along(row: int):
    """The slit grid's 10 x 10 grid with its cut along ``row`` (columns 2 to 6) instead of row 5:
    ``V, F, originals, copies``."""
    V, F, [(originals, copies)] = slits_grid((row,))
    return V, F, originals, copies


def test_a_rig_that_opens_no_cut_is_warned_of_only_where_the_map_puts_the_source_s_opening_cut():
    """The source's lips (row 5) open; a target whose only cut is a UV seam elsewhere (row 1), its
    mouth one surface, gets no warning from a rig that opens no cut (passing --keep-cuts would only
    open the seam); a target with its cut where the map puts the lips is warned of."""
    from dtviewer.core.weld import opening_cut

    Vs, Fs, so, sc = _grid_cut_along(5)
    shapes = np.stack([opened(Vs, sc), bend_twist(Vs, 0.9, 0.0), bend_twist(Vs, 0.0, 0.8)])
    source_rig = TargetBasis(Vs, shapes - Vs, ["open", "bend", "twist"])
    P = source_rig.evaluate(WEIGHTS)
    same = np.stack([np.arange(len(Fs))] * 2, 1)             # triangle t onto triangle t (one layout)
    first = opening_cut(Vs, P)
    assert first.pose == 0 and set(first.vertices) == {so[0], sc[0]}

    Vt, Ft, to, tc = _grid_cut_along(1)                      # a seam along row 1 only
    rig = build_target_rig((Vs, Fs), source_rig, (Vt, Ft), same)
    assert rig_opens_cuts(rig) is False
    T = SubspaceTransfer((Vt, Ft), rig, same, source=(Vs, Fs))
    assert T.opening_cut(P) is None
    assert rig_opening_cut(Vs, P, rig, same, Fs, Ft) is None
    # without the map the rig path cannot tell where the source cut lands: the first that opens
    cut = rig_opening_cut(Vs, P, rig)
    assert (cut.pose, list(cut.vertices), cut.distance) == (first.pose, list(first.vertices), first.distance)

    Vl, Fl, lo, lc = _grid_cut_along(5)                      # the target's lips where the source's are
    rig = build_target_rig((Vs, Fs), source_rig, (Vl, Fl), same)
    assert rig_opens_cuts(rig) is False
    cut = SubspaceTransfer((Vl, Fl), rig, same, source=(Vs, Fs)).opening_cut(P)
    assert (cut.pose, list(cut.vertices), cut.distance) == (first.pose, list(first.vertices), first.distance)
