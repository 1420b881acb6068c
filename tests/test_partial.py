"""Partial maps: target triangles the source does not reach (a face mask driving a whole head)."""

from __future__ import annotations

import numpy as np
import pytest

import partial_head as ph
from test_transfer import _full_solution
from dtviewer.core.correspondence import triangle_map
from dtviewer.core.meshio import bbox_diagonal
from dtviewer.core.transfer import UNMATCHED_WEIGHT, Transfer, TransferError, transfer


@pytest.fixture(scope="module")
def same():
    """The mask cut from the head (source), the whole head (target), the mask's own triangles as map."""
    V, F, D = ph.head(4)
    keep = ph.mask_faces(F, D)
    Vm, Fm, idx = ph.cut(V, F, keep)
    pairs = np.stack([np.arange(len(Fm)), np.flatnonzero(keep)], 1)
    return dict(V=V, F=F, D=D, source=(Vm, Fm), idx=idx, pairs=pairs)


@pytest.fixture(scope="module")
def remeshed(same):
    """The same mask onto another triangulation of the head (4x the triangles), map by closest triangles."""
    Vt, Ft, Dt = ph.head(5, rotation=ph._rotation([0.3, 1.0, 0.2], 0.5))
    Vm, Fm = same["source"]
    pairs = triangle_map(Vm, Fm, Vt, Ft, 0.05 * bbox_diagonal(Vt))
    return dict(V=Vt, F=Ft, D=Dt, pairs=pairs)


def _groups(F, pairs, n):
    """inner (matched, >= 3 edges from the border), band (<= 2 edges), outer (unmatched, >= 3 edges)."""
    matched = np.zeros(len(F), bool)
    matched[pairs[:, 1]] = True
    hops = ph.ring_distance(F, ph.border_vertices(F, matched), n)
    in_matched = np.zeros(n, bool)
    in_matched[F[matched].ravel()] = True
    return in_matched & (hops >= 3), hops <= 2, ~in_matched & (hops >= 3)


def test_unmatched_triangles_are_regularized_by_default(same):
    assert UNMATCHED_WEIGHT > 0
    T = Transfer((same["V"], same["F"]), same["pairs"], source=same["source"])
    assert T.unmatched_weight == UNMATCHED_WEIGHT
    keep = np.zeros(len(same["F"]), bool)
    keep[same["pairs"][:, 1]] = True
    np.testing.assert_array_equal(T.unmatched, np.flatnonzero(~keep))


def test_mask_onto_the_whole_head_gives_the_posed_head(same):
    """Same geometry, poses deforming only the masked part: the answer is the posed whole head, exactly,
    in the mask, across its border and on the rest of the head."""
    V, F, D = same["V"], same["F"], same["D"]
    diag = bbox_diagonal(V)
    T = Transfer((V, F), same["pairs"], source=same["source"])
    inner, band, outer = _groups(F, same["pairs"], len(V))
    for name in ph.POSES:
        answer = ph.pose(V, D, name)
        assert np.abs(answer - V).max() > 0.01 * diag        # the pose really moves the face
        assert np.abs(answer[~inner] - V[~inner]).max() == 0  # ... and only the mask's inside
        err = np.linalg.norm(T.pose(answer[same["idx"]]) - answer, axis=1)
        assert err.max() <= 1e-9 * diag, name
        assert err[band].mean() <= err[inner].mean() + 1e-12 * diag


def test_before_partial_maps_the_same_pair_was_wrong(same):
    """w_u = 0 (the system before): the head outside the mask got no equation and the placement
    followed the whole mask's centroid: errors of percents of the head."""
    V, F, D = same["V"], same["F"], same["D"]
    T = Transfer((V, F), same["pairs"], source=same["source"], unmatched_weight=0.0)
    answer = ph.pose(V, D, "jaw_open")
    err = np.linalg.norm(T.pose(answer[same["idx"]]) - answer, axis=1)
    assert err.max() > 0.01 * bbox_diagonal(V)


def test_remeshed_head_equals_the_posed_head_outside_a_band_without_a_seam(same, remeshed):
    """Other triangulation of the head: the map is approximate near the border and the mask's inside is
    resampled, so the answer holds to a tolerance; the border band is no worse than the inside."""
    V, F, D = remeshed["V"], remeshed["F"], remeshed["D"]
    diag = bbox_diagonal(V)
    inner, band, outer = _groups(F, remeshed["pairs"], len(V))
    assert 0.3 < len(np.unique(remeshed["pairs"][:, 1])) / len(F) < 0.6
    T = Transfer((V, F), remeshed["pairs"], source=same["source"])
    T0 = Transfer((V, F), remeshed["pairs"], source=same["source"], unmatched_weight=0.0)
    Vs, Ds = same["V"], same["D"]
    for name in ph.POSES:
        answer = ph.pose(V, D, name)
        P = ph.pose(Vs, Ds, name)[same["idx"]]
        err = np.linalg.norm(T.pose(P) - answer, axis=1)
        moved = np.linalg.norm(answer - V, axis=1).max()
        assert err[band].mean() <= err[inner].mean(), name
        assert err[outer].max() <= 5e-3 * moved, name         # the rest of the head keeps its place
        assert err.max() < 0.1 * moved, name                  # far better than leaving the head undeformed
        before = np.linalg.norm(T0.pose(P) - answer, axis=1)
        assert before[outer].max() > 10 * err[outer].max()    # w_u = 0 misplaced the unmatched head


def test_elimination_stays_exact_with_the_identity_rows(same, remeshed):
    V, F = remeshed["V"], remeshed["F"]
    for w in (0.01, UNMATCHED_WEIGHT, 10.0):
        T = Transfer((V, F), remeshed["pairs"], source=same["source"], unmatched_weight=w)
        A, _ = T.full_system()
        assert A.shape[0] == 3 * (len(T.pairs) + len(T.unmatched))
        P = ph.pose(same["V"], same["D"], "jaw_open")[same["idx"]]
        S, d = T.gradients(P), T.displacement(P)
        X = T.solve(S, displacement=d)
        np.testing.assert_allclose(X, _full_solution(T, S, d), rtol=0, atol=1e-9 * bbox_diagonal(V))
        np.testing.assert_allclose(T.pose(P), X, rtol=0, atol=1e-10 * bbox_diagonal(V))


def test_factorized_once_poses_change_only_the_right_hand_side(same):
    T = Transfer((same["V"], same["F"]), same["pairs"], source=same["source"])
    factor, const = T._factor, T._rhs_constant.copy()
    for name in ph.POSES:
        T.pose(ph.pose(same["V"], same["D"], name)[same["idx"]])
    assert T._factor is factor
    np.testing.assert_array_equal(T._rhs_constant, const)


def test_identity_pose_and_rigid_motion_of_the_mask(same):
    """The mask at rest gives the head back; the mask translated moves the whole head with it."""
    V, F = same["V"], same["F"]
    Vm, _ = same["source"]
    T = Transfer((V, F), same["pairs"], source=same["source"])
    diag = bbox_diagonal(V)
    np.testing.assert_allclose(T.pose(Vm), V, rtol=0, atol=1e-9 * diag)
    shift = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(T.pose(Vm + shift), V + shift, rtol=0, atol=1e-9 * diag)
    # a smaller target head: the shift scales with the matched regions' size ratio
    Ts = Transfer((0.5 * V, F), same["pairs"], source=same["source"])
    np.testing.assert_allclose(Ts.pose(Vm + shift), 0.5 * V + 0.5 * shift, rtol=0, atol=1e-9 * diag)


def test_anchor_modes_on_a_partial_map(same):
    V, F, D = same["V"], same["F"], same["D"]
    P = ph.pose(V, D, "jaw_open")[same["idx"]] + [0.2, 0, 0]
    X = transfer(same["source"], P, (V, F), same["pairs"], anchor="vertex:0")
    assert np.abs(X[0] - V[0]).max() <= 1e-12
    answer = ph.pose(V, D, "jaw_open")
    np.testing.assert_allclose(X, answer, rtol=0, atol=1e-9)     # vertex 0 is on the back of the head
    Xn = transfer(same["source"], P, (V, F), same["pairs"], anchor="none")
    # "none": the centroid anchor's result less its displacement (the matched part's reference point
    # stays), that result being the posed head moved as the mask moved
    T = Transfer((V, F), same["pairs"], source=same["source"])
    np.testing.assert_allclose(T.pose(P), answer + [0.2, 0, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(Xn, answer + [0.2, 0, 0] - T.displacement(P), rtol=0, atol=1e-9)
    np.testing.assert_allclose(T.displacement(P), T.displacement(answer[same["idx"]]) + [0.2, 0, 0], rtol=0, atol=1e-12)


def test_an_opening_jaw_does_not_move_the_skull(same):
    """The median placement: most of the face stays where it is, so the transferred head's forehead and
    back stay put while the jaw opens (a centroid rule would shift the whole head with the jaw)."""
    V, F, D = same["V"], same["F"], same["D"]
    T = Transfer((V, F), same["pairs"], source=same["source"])
    answer = ph.pose(V, D, "jaw_open", 1.5)
    X = T.pose(answer[same["idx"]])
    still = np.linalg.norm(answer - V, axis=1) == 0
    assert still.mean() > 0.7
    np.testing.assert_allclose(X[still], V[still], rtol=0, atol=1e-9 * bbox_diagonal(V))


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "x"])
def test_bad_unmatched_weight_is_refused(same, bad):
    with pytest.raises(TransferError, match="unmatched weight"):
        Transfer((same["V"], same["F"]), same["pairs"], source=same["source"], unmatched_weight=bad)


def test_weight_zero_is_the_system_before(same):
    """w_u = 0: no identity rows, whole-mesh centroid placement; vertices only unmatched triangles use
    stay at their reference position plus the anchor's translation."""
    V, F, D = same["V"], same["F"], same["D"]
    T = Transfer((V, F), same["pairs"], source=same["source"], unmatched_weight=0.0)
    assert T.full_system()[0].shape[0] == 3 * len(T.pairs) and T._rhs_constant is None
    P = ph.pose(V, D, "brow_raise")[same["idx"]]
    X = T.pose(P)
    d = T.displacement(P)
    Vm = same["source"][0]
    np.testing.assert_allclose(d, bbox_diagonal(V) / bbox_diagonal(Vm) * (P.mean(0) - Vm.mean(0)))
    inside = np.zeros(len(V), bool)
    inside[F[same["pairs"][:, 1]].ravel()] = True
    np.testing.assert_allclose(X[~inside], V[~inside] + d, atol=1e-12)


def test_full_coverage_is_unchanged_on_horse_and_camel(horse, camel, horse_camel_markers, horse_poses):
    from dtviewer.core.correspondence import correspond

    corr = correspond(horse, camel, horse_camel_markers)
    T = Transfer(camel, corr.pairs, source=horse)
    T0 = Transfer(camel, corr.pairs, source=horse, unmatched_weight=0.0)
    assert len(T.unmatched) == 0 and T._rhs_constant is None
    diag = bbox_diagonal(camel.vertices)
    for P in horse_poses.vertices[[0, 3, 7, 9]]:
        np.testing.assert_allclose(T.pose(P), T0.pose(P), rtol=0, atol=1e-9 * diag)


def test_full_coverage_is_unchanged_on_the_creature_demo():
    from dtviewer.core.correspondence import correspond
    from dtviewer.demos import load_demo

    scene = load_demo("creature")
    corr = correspond(scene.source, scene.target, scene.markers)
    T = Transfer(scene.target, corr.pairs, source=scene.source)
    T0 = Transfer(scene.target, corr.pairs, source=scene.source, unmatched_weight=0.0)
    assert len(T.unmatched) == 0
    diag = bbox_diagonal(scene.target.vertices)
    for P in scene.poses.vertices[[3, 11, 20, 27]]:
        np.testing.assert_allclose(T.pose(P), T0.pose(P), rtol=0, atol=1e-9 * diag)


# ---------------------------------------------------------------------------
# the subspace (rig) transfer


def _neck_shape(V, D):
    """A shape that moves only the head outside the mask (the back of the neck)."""
    g = np.exp(-((D[:, 1] + 0.7) / 0.25) ** 2) * np.clip(-D[:, 2], 0, None)
    return g[:, None] * np.array([0.0, 0.0, -0.05])


@pytest.mark.parametrize("objective", ["edge", "full"])
def test_rig_with_a_shape_the_mask_cannot_drive(same, objective):
    """Target rig = the three face shapes + a neck shape no matched triangle sees: the neck gets weight 0
    and the face weights are recovered exactly; with w_u = 0 the neck shape made the rig singular."""
    from dtviewer.core.subspace import SubspaceError, SubspaceTransfer, TargetBasis

    V, F, D, idx = same["V"], same["F"], same["D"], same["idx"]
    basis = np.stack([ph.pose(V, D, name) - V for name in ph.POSES] + [_neck_shape(V, D)])
    rig = TargetBasis(V, basis, list(ph.POSES) + ["neck"])
    T = SubspaceTransfer((V, F), rig, same["pairs"], source=same["source"], objective=objective)
    rng = np.random.default_rng(3)
    for _ in range(3):
        w = rng.uniform(0, 1, 3)
        P = V[idx] + np.einsum("k,knc->nc", w, basis[:3, idx])
        d, X = T.pose(P)
        np.testing.assert_allclose(d, np.r_[w, 0.0], rtol=0, atol=1e-8)
        # the weights are the explicit least-squares problem's (identity rows included)
        A, b = T.dense_system(P)
        np.testing.assert_allclose(d, np.linalg.lstsq(A, b, rcond=None)[0], rtol=0, atol=1e-8)
    with pytest.raises(SubspaceError, match="neck"):
        SubspaceTransfer((V, F), rig, same["pairs"], source=same["source"], objective=objective,
                         unmatched_weight=0.0)


def test_full_form_returns_the_full_transfer_on_a_partial_map(same, remeshed):
    """The full form's objective is the full transfer's, identity rows included: a rig containing the
    full transfer's answer (remeshed head) returns exactly that answer."""
    from dtviewer.core.subspace import SubspaceTransfer, TargetBasis

    V, F, D = remeshed["V"], remeshed["F"], remeshed["D"]
    P = ph.pose(same["V"], same["D"], "jaw_open", 0.7)[same["idx"]]
    P = ph.pose(P, same["D"][same["idx"]], "smile", 0.5)
    x_full = Transfer((V, F), remeshed["pairs"], source=same["source"]).pose(P)
    basis = np.stack([ph.pose(V, D, "brow_raise") - V, x_full - V, ph.pose(V, D, "smile") - V, _neck_shape(V, D)])
    T = SubspaceTransfer((V, F), TargetBasis(V, basis), remeshed["pairs"], source=same["source"], objective="full")
    d, X = T.pose(P)
    np.testing.assert_allclose(d, [0, 1, 0, 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(X, x_full, rtol=0, atol=1e-8 * bbox_diagonal(V))


def test_target_rig_built_from_a_mask_rig_keeps_the_head(same):
    """Figure 7 on a partial map: each face shape transferred onto the whole head is the posed head."""
    from dtviewer.core.subspace import TargetBasis, build_target_rig

    V, F, D, idx = same["V"], same["F"], same["D"], same["idx"]
    Vm, Fm = same["source"]
    srig = TargetBasis(Vm, np.stack([ph.pose(V, D, name)[idx] - Vm for name in ph.POSES]), list(ph.POSES))
    trig = build_target_rig(same["source"], srig, (V, F), same["pairs"])
    for k, name in enumerate(ph.POSES):
        np.testing.assert_allclose(trig.shapes()[k], ph.pose(V, D, name), rtol=0, atol=1e-9 * bbox_diagonal(V))


# ---------------------------------------------------------------------------
# saying when a map is partial: the report and the command line


def test_report_names_the_unmatched_regions():
    """A head whose mask is the map, plus two ears (separate meshes) the map does not reach."""
    from dtviewer.core.correspondence import partial_map_report, unmatched_regions

    V, F, D = ph.head(3)
    keep = ph.mask_faces(F, D)
    Vm, Fm, _ = ph.cut(V, F, keep)
    Ve, Fe, _ = ph.head(1)
    ears = [(0.15 * Ve + [s * 0.85, 0.05, -0.1], Fe) for s in (1.0, -1.0)]
    Vt = np.vstack([V] + [e[0] for e in ears])
    Ft = np.vstack([F, Fe + len(V), Fe + len(V) + len(Ve)])
    pairs = np.stack([np.arange(len(Fm)), np.flatnonzero(keep)], 1)
    found = unmatched_regions((Vm, Fm), (Vt, Ft), pairs)
    assert found["source"] == []
    names = [r.name for r in found["target"]]
    assert names == ["-z", "+x", "-x"]             # the back of the head, then the ears by their side
    back, left, right = found["target"]
    assert len(back.faces) == (~keep).sum() and len(left.faces) == len(right.faces) == len(Fe)
    np.testing.assert_array_equal(np.sort(back.faces), np.flatnonzero(~keep))
    report = partial_map_report((Vm, Fm), (Vt, Ft), pairs, found)
    assert report["target_unmatched"] == pytest.approx(1 - keep.sum() / len(Ft))
    assert 0 < report["target_unmatched_area"] < 1 and report["source_unmatched"] == 0
    assert report["target_unmatched_region_count"] == 3
    assert [r["triangles"] for r in report["target_unmatched_regions"]] == [len(back.faces), len(Fe), len(Fe)]
    assert sum(r["share"] for r in report["target_unmatched_regions"]) == pytest.approx(report["target_unmatched"])


def _write_case(tmp_path, same):
    """mask.obj, head.obj, poses.npz and a correspondence file for them."""
    from dtviewer.core.atomic import atomic_save_npz
    from dtviewer.core.correspondence import Correspondence, markers_hash, mesh_hash
    from dtviewer.core.meshio import load_mesh, write_obj

    V, F, D, idx = same["V"], same["F"], same["D"], same["idx"]
    Vm, Fm = same["source"]
    write_obj(tmp_path / "mask.obj", Vm, Fm)
    write_obj(tmp_path / "head.obj", V, F)
    mask, head = load_mesh(tmp_path / "mask.obj"), load_mesh(tmp_path / "head.obj")   # as written (float32)
    poses = np.stack([ph.pose(head.vertices, D, name)[idx] for name in ph.POSES])
    atomic_save_npz(tmp_path / "poses.npz", vertices=poses, names=np.asarray(ph.POSES))
    Correspondence(same["pairs"], mask.vertices, {}, mesh_hash(mask.vertices, mask.faces),
                   mesh_hash(head.vertices, head.faces), markers_hash(np.zeros((0, 2), np.int64))
                   ).save(tmp_path / "corr.npz")
    return head


def _dtv(*args):
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "dtviewer", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def test_cli_transfer_says_the_target_is_partly_unmatched_and_stores_the_weight(tmp_path, same):
    import json

    from dtviewer.core.meshio import load_mesh

    head = _write_case(tmp_path, same)
    common = ("transfer", "--source", tmp_path / "mask.obj", "--target", tmp_path / "head.obj",
              "--poses", tmp_path / "poses.npz", "--correspondence", tmp_path / "corr.npz")
    out = _dtv(*common, "-o", tmp_path / "out", "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    lines = [ln for ln in out.stderr.splitlines() if "not reached by the correspondence" in ln]
    assert len(lines) == 1
    assert "65.0% of the target's triangles" in lines[0] and "1 region(s) (-z" in lines[0]
    assert f"--unmatched-weight {UNMATCHED_WEIGHT:g}" in lines[0] and "keep their shape" in lines[0]
    assert info["unmatched"]["target_unmatched"] == pytest.approx(0.65)
    assert info["unmatched"]["treatment"] == "identity" and info["unmatched"]["regions"][0]["name"] == "-z"
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["unmatched_weight"] == UNMATCHED_WEIGHT and manifest["target_unmatched"] == pytest.approx(0.65)
    # the files are the posed whole head
    diag = bbox_diagonal(head.vertices)
    for name in ph.POSES:
        got = load_mesh(tmp_path / "out" / f"{name}.obj").vertices
        assert np.abs(got - ph.pose(head.vertices, same["D"], name)).max() < 1e-5 * diag
    # --unmatched-weight 0: the system before, said so, stored
    out = _dtv(*common, "-o", tmp_path / "zero", "--unmatched-weight", "0", "-q")
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "zero" / "manifest.json").read_text())["unmatched_weight"] == 0.0
    out = _dtv(*common, "-o", tmp_path / "zero2", "--unmatched-weight", "0")
    assert "get no equation" in out.stderr and "--unmatched-weight 0)" in out.stderr
    for bad in ("-1", "nan"):
        out = _dtv(*common, "-o", tmp_path / "bad", "--unmatched-weight", bad)
        assert out.returncode == 2 and out.stderr.count("\n") == 1 and "--unmatched-weight" in out.stderr
        assert not (tmp_path / "bad").exists()


def test_cli_transfer_prints_nothing_for_a_full_map(tmp_path):
    from dtviewer.core.meshio import write_obj

    V, F, _ = ph.head(2)
    write_obj(tmp_path / "a.obj", V, F)
    write_obj(tmp_path / "pose.obj", V * 1.1, F)
    out = _dtv("transfer", "--source", tmp_path / "a.obj", "--target", tmp_path / "a.obj", "--poses",
               tmp_path / "pose.obj", "-o", tmp_path / "out", "--json")
    assert out.returncode == 0, out.stderr
    assert "not reached" not in out.stderr
    import json

    assert json.loads(out.stdout)["unmatched"]["target_unmatched"] == 0.0


def test_cli_correspond_reports_the_unmatched_part(tmp_path, same):
    """Markers on the mask and the head: the report and --json give the unmatched share and regions."""
    import json

    _write_case(tmp_path, same)
    from dtviewer.core.markers import Markers, save_markers

    idx = same["idx"]
    Vm = same["source"][0]
    pick = [int(np.argmin(np.linalg.norm(Vm - p, axis=1))) for p in
            ([0, 0.1, 1.2], [0.4, 0.3, 0.9], [-0.4, 0.3, 0.9], [0, -0.6, 0.95], [0.3, -0.4, 0.95], [-0.3, -0.4, 0.95])]
    save_markers(tmp_path / "m.json", Markers(np.stack([pick, idx[pick]], 1)))
    args = ("correspond", "--source", tmp_path / "mask.obj", "--target", tmp_path / "head.obj",
            "--markers", tmp_path / "m.json")
    out = _dtv(*args, "-o", tmp_path / "c.npz", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["source_unmatched"] < 0.01
    assert 0.5 < report["target_unmatched"] < 0.7
    assert report["target_unmatched_regions"][0]["name"] == "-z"
    out = _dtv(*args, "-o", tmp_path / "c2.npz")
    line = [ln for ln in out.stdout.splitlines() if "target unmatched:" in ln]
    assert len(line) == 1 and "of the area" in line[0] and "-z" in line[0]
