"""Neutral-pose check on faces and bodies: the stretch measure, the face and body presets and
their automatic choice, and the verdict that uses the source poses.

The face cases are expressive variants of the built-in face demo made from its own rig
(tests/facevariants.py); the body cases are the creature demo's pony bent at its joints by the
demo's skinning, with denser landmarks (tests/bodylike.py).  Calibration figures:
benchmarks/calibrate_check.py and the README.
"""

from __future__ import annotations

import numpy as np
import pytest

from dtviewer.core.check import (PRESETS, CheckError, NeutralCheck, TriangleDeformation, check_neutral,
                                 is_open_surface, local_stretch, medoid, polar_rotation_3x2, pose_spread,
                                 singular_values_3x2)
from dtviewer.core.meshio import Mesh, PoseSequence

import bodylike
import facevariants as fv
from meshes import rotation


def neutral_frames() -> set[int]:
    """Frames of the face demo's animation with no blendshape weight above 1 %."""
    from dtviewer.demos import face

    with np.load(fv.scene().source_path.parent / face.FILES["rig"]) as z:
        W = z["weights"]
    return set(np.flatnonzero(np.abs(W).max(axis=1) < 0.01).tolist())


def with_rest(poses: PoseSequence, rest: np.ndarray) -> PoseSequence:
    """``poses`` and the rest pose appended as ``"neutral"``."""
    return PoseSequence(np.concatenate([poses.vertices, rest[None]]), poses.names + ["neutral"],
                        [None] * (len(poses) + 1))


def moved(mesh: Mesh, scale: float, axis, angle: float, shift) -> Mesh:
    return Mesh(scale * mesh.vertices @ rotation(axis, angle).T + np.asarray(shift), mesh.faces, name=mesh.name)


# ---------------------------------------------------------------------------
# the measures


def test_local_stretch_of_known_affine_maps(rng):
    """A planar neighbourhood mapped by rotation x diag(s1, s2) has log-stretch max |log s_i|; a
    rotation has none; a neighbourhood along a line reports no stretch across it."""
    k, p = 6, 12
    A = np.zeros((k, p, 3))
    A[:, :, :2] = rng.normal(size=(k, p, 2))                   # planar neighbourhoods (z = 0)
    w = rng.uniform(0.5, 1.0, size=(k, p))
    R = np.stack([rotation(rng.normal(size=3), rng.uniform(0, 3)) for _ in range(k)])
    for s1, s2 in ((1.0, 1.0), (1.5, 1.0), (1.0, 0.6), (2.0, 0.5)):
        S = np.diag([s1, s2, 1.0])
        B = np.einsum("kij,kpj->kpi", R @ S, A) + rng.normal(size=(k, 1, 3))
        got = local_stretch(A, B, w, R, ridge=0.0)
        np.testing.assert_allclose(got, max(abs(np.log(s1)), abs(np.log(s2))), atol=1e-9)
        # the ridge only pulls towards the similarity: never more stretch than the plain fit
        assert np.all(local_stretch(A, B, w, R, ridge=0.1) <= got + 1e-12)
    line = np.zeros((k, p, 3))
    line[:, :, 0] = rng.normal(size=(k, p))
    line[:, :, 1] = 1e-9 * rng.normal(size=(k, p))             # (numerically) collinear
    B = np.einsum("kij,kpj->kpi", R, line)
    assert np.all(local_stretch(line, B, w, R) < 1e-6)


def test_closed_forms_match_the_svd(rng):
    M = rng.normal(size=(50, 3, 2))
    np.testing.assert_allclose(singular_values_3x2(M), np.linalg.svd(M, compute_uv=False), rtol=1e-10)
    U, _, Vt = np.linalg.svd(M, full_matrices=False)
    np.testing.assert_allclose(polar_rotation_3x2(M), U @ Vt, atol=1e-9)


def test_triangle_deformation_and_spread(horse):
    """Exact per-triangle rotation and stretch: a moved, rotated and scaled copy has none; a
    stretched copy has the stretch everywhere, and a bent one the rotation where it bends."""
    tri = TriangleDeformation(horse)
    rot, st = tri(moved(horse, 2.5, [1, 2, 3], 1.1, [4, -1, 2]).vertices)
    assert rot.max() < 1e-5 and st.max() < 1e-9
    V = horse.vertices.copy()
    c = V.mean(0)
    V = c + (V - c) * [1.3, 1.0, 1.0]                          # stretch x by 30 %
    _, st = tri(V)
    assert np.median(st) > 0.01 and st.max() <= np.log(1.3) + 1e-9
    rot, stretch = pose_spread(horse, np.stack([horse.vertices, V]))
    assert rot < 20 and 0 < stretch <= 30.0 + 1e-6


def test_medoid_is_the_centre_of_a_star(rng):
    """Poses that each move another vertex of a rest pose: the rest pose is their medoid."""
    rest = rng.normal(size=(8, 3))
    deltas = np.zeros((4, 8, 3))
    for i in range(4):
        deltas[i, i, i % 3] = 0.3
    poses = np.stack([rest + d for d in deltas] + [rest, rest + 2 * deltas[0]])
    assert medoid(poses, rest) == 4
    assert medoid(poses[:2], rest) == 0                          # fewer than three: the first


def test_open_surface_tells_masks_from_bodies(horse, camel):
    sc = fv.scene()
    assert is_open_surface(sc.source)                # the face mask; the target head is open only at the neck
    assert not is_open_surface(sc.target)
    assert not is_open_surface(horse) and not is_open_surface(camel)
    body = bodylike.scene()
    assert not is_open_surface(body.source) and not is_open_surface(body.target)


# ---------------------------------------------------------------------------
# presets and their automatic choice


def test_auto_preset_from_the_poses_and_from_the_meshes(horse, camel, horse_camel_markers, horse_poses):
    sc = fv.scene()
    check = NeutralCheck(sc.source, sc.target, sc.markers)
    assert check.settings().preset == "face" and "open surface" in check.settings().reason
    st = check.settings(sc.poses.vertices)
    assert st.preset == "face" and "expression sequence" in st.reason
    assert st.threshold_deg == PRESETS["face"].threshold_deg
    assert st.stretch_threshold_pct == PRESETS["face"].stretch_threshold_pct
    body = bodylike.scene()
    check = NeutralCheck(body.source, body.target, body.markers)
    assert check.settings().preset == "body" and "closed surfaces" in check.settings().reason
    assert check.settings(body.poses.vertices).preset == "body"
    check = NeutralCheck(horse, camel, horse_camel_markers)
    st = check.settings(horse_poses)
    assert st.preset == "body" and "body sequence" in st.reason and st.stretch_threshold_pct is None


def test_preset_and_explicit_parameters_override():
    body = bodylike.scene()
    auto = check_neutral(body.source, body.target, body.markers)
    assert auto.preset == "body" and auto.comparable and auto.stretch_threshold is None
    face = check_neutral(body.source, body.target, body.markers, preset="face")
    assert face.preset == "face" and face.preset_reason == "preset 'face' chosen by the user"
    assert face.threshold == PRESETS["face"].threshold_deg
    # a pony and a camel differ by far more stretch than two faces: judged as faces, they differ
    assert not face.comparable and "stretch" in face.reasons and face.stretch_score > face.stretch_threshold
    loose = check_neutral(body.source, body.target, body.markers, preset="face", stretch_threshold_pct=np.inf,
                          threshold_deg=60.0)
    assert loose.comparable and loose.stretch_threshold is None and loose.threshold == 60.0
    with pytest.raises(CheckError, match="preset"):
        check_neutral(body.source, body.target, body.markers, preset="hand")
    with pytest.raises(CheckError, match="stretch threshold"):
        check_neutral(body.source, body.target, body.markers, stretch_threshold_pct=0)


# ---------------------------------------------------------------------------
# faces: the demo's expressions as the source reference


def test_face_demo_neutral_pair_passes_with_and_without_poses():
    sc = fv.scene()
    for poses in (None, sc.poses):
        r = check_neutral(sc.source, sc.target, sc.markers, poses=poses)
        assert r.comparable and r.reasons == [] and r.regions == [] and r.preset == "face"
        assert r.severity < 0.6                                   # measured 0.41
    assert not r.best_source_pose["clearly_better"]
    # the neutral face is the rest pose of its animation
    rest = r.rest_pose
    assert rest["at_rest"] and rest["regions"] == [] and rest["severity"] < 0.5          # measured 0.30
    assert rest["closest_pose"]["index"] in neutral_frames() and rest["frames"] == len(sc.poses)
    # with a neutral frame as the reference too
    k = max(neutral_frames())
    rk = check_neutral(Mesh(sc.poses.vertices[k], sc.source.faces), sc.target, sc.markers, poses=sc.poses)
    assert rk.comparable and rk.rest_pose["severity"] == pytest.approx(rest["severity"], abs=0.05)


@pytest.mark.parametrize("weight", [0.5, 1.0])
def test_open_jaw_reference_is_flagged_and_the_neutral_pose_named(weight):
    sc = fv.scene()
    ref = fv.expressive("open jaw", weight)
    r = check_neutral(ref, sc.target, sc.markers, poses=sc.poses)
    assert not r.comparable and "pose" in r.reasons
    b = r.best_source_pose
    assert b["clearly_better"] and b["index"] in neutral_frames(), b
    assert b["improvement_ratio"] >= 2.0 and b["improvement_margin"] >= 0.4   # measured 2.5 / 0.43 at x0.5
    # the region is the jaw: below the mouth, on both meshes
    assert r.regions
    jaw = fv.rig().basis[fv.rig().names.index("jaw_open")]
    moving = np.linalg.norm(jaw, axis=1) > 0.2 * np.linalg.norm(jaw, axis=1).max()
    got = np.asarray(r.regions[0]["source_vertices"])
    assert moving[got].mean() > 0.5, moving[got].mean()
    if weight == 1.0:
        # fully open: flagged by the stretch alone, without poses
        r0 = check_neutral(ref, sc.target, sc.markers)
        assert not r0.comparable and r0.reasons == ["stretch"] and r0.preset == "face"
        assert r0.stretch_score > 1.3 * r0.stretch_threshold             # measured 65 % against 40 %


def expression_moves(expression: str) -> np.ndarray:
    """``(n,) bool``: the source vertices ``expression`` moves by at least a fifth of its largest move."""
    r = fv.rig()
    d = sum(w * r.basis[r.names.index(shape)] for shape, w in fv.EXPRESSIONS[expression].items())
    n = np.linalg.norm(d, axis=1)
    return n > 0.2 * n.max()


@pytest.mark.parametrize("weight", [0.5, 1.0])
@pytest.mark.parametrize("expression", ["smile", "raised brows"])
def test_smile_and_brows_reference_flagged(expression, weight):
    """A smile and raised brows match the demo's target as well as the neutral face does (its mouth
    is wider, its brows higher): the target cannot tell.  The source's own animation can: against
    the rest state of the poses, the reference is not at rest where the expression moves it, and a
    neutral frame is at rest and offered."""
    sc = fv.scene()
    r = check_neutral(fv.expressive(expression, weight), sc.target, sc.markers, poses=sc.poses)
    assert not r.comparable and r.reasons == ["rest"] and r.preset == "face"
    rest = r.rest_pose
    assert not rest["at_rest"] and rest["severity"] > 1.5                 # measured 1.91 (smile x0.5) and up
    assert rest["threshold_deg"] == PRESETS["face"].rest_threshold_deg
    assert rest["stretch_threshold_pct"] == PRESETS["face"].rest_stretch_threshold_pct
    c = rest["closest_pose"]
    assert c["at_rest"] and c["index"] in neutral_frames(), c
    moving = expression_moves(expression)
    got = np.concatenate([np.asarray(g["source_vertices"]) for g in rest["regions"]])
    assert np.isin(np.flatnonzero(moving), got).mean() > 0.5              # measured 0.58-0.91
    assert moving[rest["regions"][0]["source_vertices"]].mean() > 0.4     # measured 0.46-0.73
    names = rest["regions"][0]["marker_names"]
    if expression == "smile":
        assert set(names[:2]) & {"mouth_corner_L", "mouth_corner_R"}
    else:
        assert {"brow_L", "brow_R"} & set(names)
    assert rest["regions"][0]["name"] in r.summary()
    # without poses nothing tells: comparable, and no rest-pose test
    r0 = check_neutral(fv.expressive(expression, weight), sc.target, sc.markers)
    assert r0.comparable and r0.rest_pose is None


@pytest.mark.parametrize("weight", [0.5, 1.0])
def test_open_jaw_reference_is_not_at_rest_either(weight):
    sc = fv.scene()
    r = check_neutral(fv.expressive("open jaw", weight), sc.target, sc.markers, poses=sc.poses)
    assert "rest" in r.reasons and "pose" in r.reasons
    rest = r.rest_pose
    assert rest["severity"] > 5.0 and rest["closest_pose"]["index"] in neutral_frames()   # measured 10.3 at x0.5
    got = np.concatenate([np.asarray(g["source_vertices"]) for g in rest["regions"]])
    assert np.isin(np.flatnonzero(expression_moves("open jaw")), got).mean() > 0.6


def test_poses_without_rest_frames_leave_the_lips_unjudged():
    """The demo's animation without its three neutral frames moves the lips in every frame (one frame
    has every weight below 0.2): no frame shows their rest state, so the neutral face is not
    flagged there (the place is listed as not judged); a smile and raised brows still are."""
    from dtviewer.demos import face

    sc = fv.scene()
    W = face.animation()
    keep = np.flatnonzero(np.abs(W).max(axis=1) >= 0.01)
    assert len(keep) == len(W) - 3
    poses = PoseSequence(sc.poses.vertices[keep], [sc.poses.names[int(i)] for i in keep], [None] * len(keep))
    r = check_neutral(sc.source, sc.target, sc.markers, poses=poses)
    assert r.comparable and r.rest_pose["at_rest"] and r.rest_pose["regions"] == []
    assert any("lip" in name for name in r.rest_pose["unjudged"]), r.rest_pose["unjudged"]
    assert r.rest_pose["support_frames"] == 5                          # 15 % of 29 frames
    for expression in ("smile", "raised brows"):
        e = check_neutral(fv.expressive(expression, 0.5), sc.target, sc.markers, poses=poses)
        assert e.reasons == ["rest"] and e.rest_pose["severity"] > 1.5   # measured 2.26, 1.91


def test_rest_shape_leaves_what_moves_in_many_frames():
    """The demo's jaw opens in 44 % of its frames, so the plain median of the poses has the mouth
    slightly open (the neutral face 1.17 of the way to the thresholds off it); the median over the frames at rest there does not."""
    from dtviewer.core.check import RestPose

    sc = fv.scene()
    rp = RestPose(sc.source, sc.poses.vertices)
    X = rp.aligned(sc.poses.vertices)
    thr = (PRESETS["face"].rest_threshold_deg, PRESETS["face"].rest_stretch_threshold_pct)
    ref = rp.reference[rp.idx]
    plain = rp.severity(*rp.measure(ref, rp.rest_shape(X, *thr, iterations=0)), *thr).max()
    refined = rp.severity(*rp.measure(ref, rp.rest_shape(X, *thr)), *thr).max()
    assert plain > 0.6 and refined < 0.5 * plain                         # measured 1.17 and 0.30


def test_expressive_target_and_both_expressive():
    """The target with the demo's jaw opened (transferred onto it by deformation transfer, the
    paper's Figure 7, at 1.5 times the full weight: transferred, the full jaw spreads over the head
    and stretches the markers' neighbourhoods by only 23 %): flagged by the stretch, and with the
    animation as source poses a jaw-open frame matches it clearly better than the neutral source and
    is offered; the same expression on both is comparable (and that transfer is right, see the
    README), with the animation as poses flagged by the rest-pose test alone."""
    from dtviewer.core.correspondence import correspond
    from dtviewer.core.subspace import build_target_rig
    from dtviewer.demos import face

    sc = fv.scene()
    corr = correspond(sc.source, sc.target, sc.markers)
    rig = build_target_rig(sc.source, fv.rig(), sc.target, corr.pairs)
    jaw = rig.basis[rig.names.index("jaw_open")]
    open_target = Mesh(sc.target.vertices + 1.5 * jaw, sc.target.faces)
    r = check_neutral(sc.source, open_target, sc.markers)
    assert not r.comparable and r.reasons == ["stretch"]
    rp = check_neutral(sc.source, open_target, sc.markers, poses=sc.poses)
    assert not rp.comparable and "pose" in rp.reasons and rp.best_source_pose["clearly_better"]
    with np.load(sc.source_path.parent / face.FILES["rig"]) as z:
        W = z["weights"]
    assert W[rp.best_source_pose["index"], list(face.SHAPES).index("jaw_open")] > 0.3
    both_target = Mesh(sc.target.vertices + jaw, sc.target.faces)
    both = check_neutral(fv.expressive("open jaw", 1.0), both_target, sc.markers)
    assert both.comparable, both.summary()
    # with the animation (made on the neutral face) as poses, no pose matches the open target better,
    # but the reference is not the rest pose of its poses: the rest-pose test does not look at the
    # target, so it cannot see that the target shares the open jaw (the README says so)
    bp = check_neutral(fv.expressive("open jaw", 1.0), both_target, sc.markers, poses=sc.poses)
    assert bp.reasons == ["rest"] and not bp.best_source_pose["clearly_better"], bp.summary()


def test_face_check_invariant_to_moving_rotating_scaling_either_mesh():
    sc = fv.scene()
    ref = fv.expressive("open jaw", 0.5)
    base = check_neutral(ref, sc.target, sc.markers, poses=sc.poses)
    moved_t = moved(sc.target, 3.7, [1.0, -2.0, 0.5], 2.1, [10.0, -4.0, 2.0])
    moved_s = moved(ref, 0.2, [0, 1, 1], -0.9, [-5.0, 0, 1])
    poses_s = PoseSequence(0.2 * sc.poses.vertices @ rotation([0, 1, 1], -0.9).T + [-5.0, 0, 1],
                           sc.poses.names, sc.poses.paths)
    for s, t, p in ((ref, moved_t, sc.poses), (moved_s, sc.target, poses_s), (moved_s, moved_t, poses_s)):
        r = check_neutral(s, t, sc.markers, poses=p)
        assert r.comparable == base.comparable and r.reasons == base.reasons and r.preset == base.preset
        assert abs(r.score - base.score) < 1e-6 and abs(r.stretch_score - base.stretch_score) < 1e-6
        assert r.best_source_pose["index"] == base.best_source_pose["index"]
        np.testing.assert_allclose(r.pose_severity, base.pose_severity, atol=1e-8)
        np.testing.assert_allclose(r.marker_stretch, base.marker_stretch, atol=1e-6)
        rest, rest0 = r.rest_pose, base.rest_pose
        assert abs(rest["severity"] - rest0["severity"]) < 1e-6
        assert rest["closest_pose"]["index"] == rest0["closest_pose"]["index"]
        np.testing.assert_allclose(rest["pose_severity"], rest0["pose_severity"], atol=1e-6)
        assert [g["source_vertices"] for g in rest["regions"]] == [g["source_vertices"] for g in rest0["regions"]]


def test_rest_pose_invariant_to_moving_the_poses_alone():
    """Each pose is aligned onto the reference: poses moved, turned and scaled one by one (as a
    capture in another frame) give the same rest-pose verdict on a smiling reference."""
    sc = fv.scene()
    ref = fv.expressive("smile", 0.5)
    base = check_neutral(ref, sc.target, sc.markers, poses=sc.poses)
    rng = np.random.default_rng(3)
    V = np.stack([rng.uniform(0.5, 2.0) * P @ rotation(rng.normal(size=3), rng.uniform(0, 3)).T + rng.normal(size=3)
                  for P in sc.poses.vertices])
    r = check_neutral(ref, sc.target, sc.markers, poses=PoseSequence(V, sc.poses.names, sc.poses.paths))
    assert r.reasons == base.reasons == ["rest"]
    assert abs(r.rest_pose["severity"] - base.rest_pose["severity"]) < 1e-6
    np.testing.assert_allclose(r.rest_pose["pose_severity"], base.rest_pose["pose_severity"], atol=1e-6)
    # the offered pose: a neutral frame either way (the three neutral frames differ by less than
    # 1 % of a blendshape, so which is the medoid of the frames at rest may follow the rounding)
    assert {r.rest_pose["closest_pose"]["index"], base.rest_pose["closest_pose"]["index"]} <= neutral_frames()


# ---------------------------------------------------------------------------
# bodies: the pony bent at its joints


@pytest.fixture(scope="module")
def body():
    sc = bodylike.scene()
    return sc, bodylike.markers(), with_rest(sc.poses, sc.source.vertices)


def test_neutral_pony_and_camel_pass(body):
    sc, markers, poses = body
    for p in (None, sc.poses, poses):
        r = check_neutral(sc.source, sc.target, markers, poses=p)
        assert r.comparable and r.preset == "body" and r.score < 0.6 * r.threshold   # measured 16.9 deg


@pytest.mark.parametrize("name", list(bodylike.BENDS))
@pytest.mark.parametrize("weight", [0.5, 1.0])
def test_bent_pony_reference_is_flagged_and_the_neutral_pose_named(body, name, weight):
    sc, markers, poses = body
    ref = bodylike.bent_pony(name, weight)
    r = check_neutral(ref, sc.target, markers, poses=poses)
    assert not r.comparable and "pose" in r.reasons and r.preset == "body"
    assert r.best_source_pose["name"] == "neutral" and r.best_source_pose["clearly_better"]
    assert r.regions
    if weight == 1.0:                                            # bent fully: flagged without poses
        r0 = check_neutral(ref, sc.target, markers)
        assert not r0.comparable and r0.reasons == ["rotation"], (r0.score, r0.threshold)


def test_body_check_invariant_to_moving_rotating_scaling_either_mesh(body):
    sc, markers, poses = body
    ref = bodylike.bent_pony("front knee", 0.5)
    base = check_neutral(ref, sc.target, markers, poses=poses)
    t = moved(sc.target, 0.3, [0.2, 1.0, -0.3], 1.7, [1.0, 2.0, 3.0])
    r = check_neutral(ref, t, markers, poses=poses)
    assert r.reasons == base.reasons and r.best_source_pose["name"] == base.best_source_pose["name"]
    assert abs(r.score - base.score) < 1e-6 and abs(r.severity - base.severity) < 1e-8


# ---------------------------------------------------------------------------
# the paper's horse and camel with the pose verdict


def test_horse_camel_stays_comparable_with_the_ten_poses(horse, camel, horse_camel_markers, horse_poses):
    r = check_neutral(horse, camel, horse_camel_markers, poses=horse_poses)
    assert r.comparable and r.preset == "body" and r.reasons == []
    b = r.best_source_pose
    assert not b["clearly_better"] and b["severity"] > r.severity         # every pose is farther
    assert b["improvement_ratio"] < 1.1                                   # measured 1.03; the rule needs 1.6
    assert r.rest_pose is None                                            # bodies: no rest-pose test


def test_a_gallop_is_no_expression_sequence(horse, camel, horse_camel_markers, horse_poses):
    """Why the body preset does not judge the rest pose: the ten horse poses gallop, the legs move
    in every frame, so the sequence's rest state is no pose of it (the horse at rest is 12.9 from
    it, at the face's thresholds).  Asked for explicitly, the test sees that no frame is at rest
    where they differ and does not judge there."""
    from dtviewer.core.check import RestPose

    thr = (PRESETS["face"].rest_threshold_deg, PRESETS["face"].rest_stretch_threshold_pct)
    j = RestPose(horse, horse_poses.vertices).judge(horse_poses.vertices, *thr)
    assert j["severity"].max() > 5.0 and not j["supported"][j["severity"] > 1.0].any()
    r = check_neutral(horse, camel, horse_camel_markers, poses=horse_poses,
                      rest_threshold_deg=thr[0], rest_stretch_threshold_pct=thr[1])
    assert r.preset == "body" and r.comparable and r.reasons == []
    rest = r.rest_pose
    assert rest["at_rest"] and rest["regions"] == [] and rest["unjudged"] and rest["severity"] <= 1.0
    assert not rest["closest_pose"]["at_rest"]
    sc = fv.scene()
    smiling = check_neutral(fv.expressive("smile", 1.0), sc.target, sc.markers, poses=sc.poses,
                            rest_threshold_deg=np.inf, rest_stretch_threshold_pct=np.inf)
    assert smiling.comparable and smiling.rest_pose is None              # the rest test off: not seen
    with pytest.raises(CheckError, match="rest_threshold_deg"):
        check_neutral(horse, camel, horse_camel_markers, rest_threshold_deg=0.0)


@pytest.mark.parametrize("k", [2, 7])
def test_posed_horse_reference_against_the_camel_is_flagged_and_the_rest_named(horse, camel, horse_camel_markers,
                                                                             horse_poses, k):
    posed = Mesh(horse_poses.vertices[k - 1], horse.faces)
    poses = with_rest(horse_poses, horse.vertices)
    r = check_neutral(posed, camel, horse_camel_markers, poses=poses)
    assert not r.comparable and "rotation" in r.reasons and "pose" in r.reasons
    assert r.best_source_pose["name"] == "neutral"
    assert "rest" not in r.reasons and r.rest_pose is None
