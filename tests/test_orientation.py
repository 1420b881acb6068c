"""A target turned relative to the source by an axis rotation (Z-up vs Y-up, facing +X vs -Z)
takes the deformation turned the same way: the source reference and every pose are turned by that
exact rotation before the gradients (``S' = R S R^T``; the map is rotation invariant), so the result
is the unturned target's result turned, to rounding.  A turn near no axis rotation (37 degrees) and
a mirrored target are reported by check, correspond and transfer."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dtviewer.cli import main
from dtviewer.core.align import (AXIS_TOLERANCE_DEG, OrientationWarning, axis_rotations, describe_rotation,
                                 orientation_of, turn_points)
from dtviewer.core.check import check_neutral
from dtviewer.core.correspondence import CorrespondenceParams, correspond
from dtviewer.core.markers import Markers, save_markers
from dtviewer.core.meshio import Mesh, bbox_diagonal, load_mesh, write_obj
from dtviewer.core.transfer import Transfer

#: axis rotations tried (source axes onto the target's): Y-up -> Z-up, facing +Z -> +X, a half turn,
#: a third turn about the diagonal
TURNS = {
    "x90": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "y-90": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
    "z180": np.array([[-1.0, 0, 0], [0, -1, 0], [0, 0, 1]]),
    "diag120": np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]),
}


def blob(subdivisions: int = 3):
    """A closed, asymmetric blob (no symmetry a rotation could confuse) and its faces."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions)
    V = np.asarray(s.vertices, np.float64)
    V = V * [1.6, 1.0, 0.7] + 0.15 * np.c_[np.sin(3 * V[:, 1]), np.cos(2 * V[:, 2]), V[:, 0] ** 2]
    return V, np.asarray(s.faces, np.int64)


@pytest.fixture(scope="module")
def scene():
    V, F = blob()
    target = V * [1.2, 0.9, 1.1] + 0.05 * np.c_[V[:, 1] ** 2, np.zeros(len(V)), V[:, 0]]
    poses = []
    for a in (0.4, -0.3):
        P = V.copy()
        P[:, 1] += a * np.maximum(P[:, 0], 0) ** 2          # bend the +x end
        P[:, 2] += 0.2 * a * P[:, 0] * P[:, 1]                # and twist it
        poses.append(P)
    markers = Markers(np.stack([np.arange(0, len(V), 37)] * 2, axis=1))
    return Mesh(V, F, name="src"), Mesh(target, F, name="tgt"), np.array(poses), markers


def _close(a, b, diag):
    return float(np.abs(a - b).max()) / diag


def test_axis_rotations_are_the_cube_group():
    R = axis_rotations()
    assert len(R) == 24 and np.array_equal(R[0], np.eye(3))
    assert np.allclose(np.linalg.det(R), 1.0)
    assert len({r.tobytes() for r in R}) == 24
    for r in R:                                       # closed: every product is one of them
        assert any(np.array_equal(r @ q, p) for q in R[:3] for p in R)
    assert describe_rotation(TURNS["x90"]) == "90 deg about +X"
    X = np.arange(12.0).reshape(4, 3)
    for C in R:
        assert np.array_equal(turn_points(X, C), X @ C.T)


@pytest.mark.parametrize("name", sorted(TURNS))
def test_turned_target_without_markers(scene, name):
    """Same topology, identity map: the turned target's result is the result turned, to 1e-9."""
    src, tgt, poses, _ = scene
    C = TURNS[name]
    turned = Mesh(tgt.vertices @ C.T, tgt.faces, name="turned")
    base = Transfer(tgt, None, source=src)
    assert base.orientation.kind == "aligned" and base._turn is None
    solver = Transfer(turned, None, source=src)
    assert solver.orientation.kind == "turned" and np.array_equal(solver.orientation.turn, C)
    diag = bbox_diagonal(turned.vertices)
    want = turn_points(base.poses(poses), C)
    assert _close(solver.poses(poses), want, diag) < 1e-9
    assert _close(solver.pose(poses[0]), want[0], diag) < 1e-9
    from dtviewer.core.progress import run

    assert _close(run(solver.sequence(list(poses))), want, diag) < 1e-9
    # the gradients are the source's in the target's axes: R S R^T
    S, S_t = base.gradients(poses[1]), solver.gradients(poses[1])
    assert np.abs(S_t - C @ S @ C.T).max() < 1e-12


@pytest.mark.parametrize("name", ["x90", "y-90"])
def test_turned_target_with_markers(scene, name):
    """Through a correspondence from markers: the map is the same and the result the result turned."""
    src, tgt, poses, markers = scene
    C = TURNS[name]
    turned = Mesh(tgt.vertices @ C.T, tgt.faces, name="turned")
    params = CorrespondenceParams(w_closest=(1.0, 100.0, 1000.0))
    a = correspond(src, tgt, markers, params)
    b = correspond(src, turned, markers, params)
    assert np.array_equal(a.pairs, b.pairs)
    assert b.report["orientation"] == "turned" and a.report["orientation"] == "aligned"
    assert b.report["orientation_turn"] == describe_rotation(C) and a.report["orientation_message"] is None
    diag = bbox_diagonal(turned.vertices)
    want = turn_points(Transfer(tgt, a.pairs, source=src).poses(poses), C)
    got = Transfer(turned, b.pairs, source=src).poses(poses)
    assert _close(got, want, diag) < 1e-9


def test_subspace_rig_of_a_turned_target(scene):
    """A rig built onto the turned target through the free transfer, driven by the subspace solve:
    the weights are the unturned target's."""
    from dtviewer.core.subspace import SubspaceTransfer, TargetBasis, build_target_rig

    src, tgt, poses, _ = scene
    C = TURNS["x90"]
    turned = Mesh(tgt.vertices @ C.T, tgt.faces, name="turned")
    source_rig = TargetBasis(src.vertices, poses - src.vertices, ["a", "b"])
    rig = build_target_rig(src, source_rig, tgt)
    rig_t = build_target_rig(src, source_rig, turned)
    diag = bbox_diagonal(turned.vertices)
    assert _close(rig_t.basis, turn_points(rig.basis, C), diag) < 1e-9
    mix = src.vertices + 0.5 * (poses[0] - src.vertices) + 0.25 * (poses[1] - src.vertices)
    d, X = SubspaceTransfer(tgt, rig, source=src).pose(mix)
    d_t, X_t = SubspaceTransfer(turned, rig_t, source=src).pose(mix)
    assert np.abs(d_t - d).max() < 1e-9
    assert _close(X_t, turn_points(X, C), diag) < 1e-9


def test_z_up_camel(tmp_path, horse, camel, horse_camel_markers, horse_camel_dir):
    """The paper's camel turned Z-up (+90 deg about X): correspond finds the same map, transfer says
    so in one line and its result is the Y-up camel's turned, to 1e-9 of the diagonal."""
    C = TURNS["x90"]
    zup = tmp_path / "camel-zup.obj"
    write_obj(zup, camel.vertices @ C.T, camel.faces)
    d = horse_camel_dir
    out = {}
    for name, target in (("yup", d / "camel-reference.obj"), ("zup", zup)):
        code = main(["transfer", "--source", str(d / "horse-reference.obj"), "--target", str(target),
                     "--markers", str(d / "horse-camel.cons"), "--poses", str(d / "horse-03.obj"),
                     str(d / "horse-07.obj"), "-o", str(tmp_path / name), "--format", "npz", "--json"])
        assert code == 0
        out[name] = np.load(tmp_path / name / "sequence.npz")["vertices"]
    a = np.load(tmp_path / "yup" / "correspondence.npz")["pairs"]
    b = np.load(tmp_path / "zup" / "correspondence.npz")["pairs"]
    assert np.array_equal(a, b)
    diag = bbox_diagonal(camel.vertices)
    assert _close(out["zup"], turn_points(out["yup"], C), diag) < 1e-9


def test_z_up_camel_says_so(tmp_path, capfd, horse_camel_dir, camel):
    C = TURNS["x90"]
    zup = tmp_path / "camel-zup.obj"
    write_obj(zup, camel.vertices @ C.T, camel.faces)
    d = horse_camel_dir
    code = main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(zup),
                 "--markers", str(d / "horse-camel.cons")])
    out, _ = capfd.readouterr()
    assert code == 0 and "camel-zup.obj: COMPARABLE" in out
    assert ("  note: the target is turned 90 deg about +X relative to the source (the source's +Y is the "
            "target's +Z, its +Z the target's -Y, e.g. Y-up vs Z-up): the deformation is carried turned the "
            "same way") in out
    code = main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(d / "camel-reference.obj"),
                 "--markers", str(d / "horse-camel.cons"), "--json"])
    obj = json.loads(capfd.readouterr()[0])
    assert obj["orientation"]["kind"] == "aligned" and obj["orientation"]["message"] is None
    assert obj["orientation"]["off_deg"] < AXIS_TOLERANCE_DEG


def test_paper_meshes_are_aligned(horse, camel, horse_camel_markers):
    """Horse and camel are in one orientation: the alignment is 8 degrees from the identity, nothing
    is turned (results as before)."""
    o = orientation_of(horse.vertices[horse_camel_markers.source], camel.vertices[horse_camel_markers.target])
    assert o.kind == "aligned" and 5 < o.off_deg < 10 and o.turn is None and not o.mirrored


def test_37_degree_turn_is_reported(scene, tmp_path, capfd):
    src, tgt, poses, markers = scene
    R = Rotation.from_euler("y", 37, degrees=True).as_matrix()
    skew = Mesh(src.vertices @ R.T, src.faces, name="skew")          # the source turned 37 deg
    # check: the pose is judged as ever (the same shape: comparable), the turn reported with the fix
    result = check_neutral(src, skew, markers)
    assert result.comparable
    o = result.orientation
    assert o["kind"] == "skewed" and abs(o["off_deg"] - 37) < 1e-9
    assert "the target is turned 37 deg about +Y relative to the source" in o["message"]
    assert "turn the target to face as the source does" in o["message"]
    # transfer: nothing turned (no axis rotation is near), a warning
    solver = Transfer(skew, None, source=src)
    assert solver.orientation.kind == "skewed" and solver._turn is None
    base = Transfer(src, None, source=src)
    assert np.abs(solver.gradients(poses[0]) - base.gradients(poses[0])).max() == 0
    write_obj(tmp_path / "src.obj", src.vertices, src.faces)
    write_obj(tmp_path / "skew.obj", skew.vertices, skew.faces)
    np.savez(tmp_path / "poses.npz", vertices=poses)
    capfd.readouterr()
    code = main(["transfer", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "skew.obj"),
                 "--poses", str(tmp_path / "poses.npz"), "-o", str(tmp_path / "out"), "--format", "npz", "-q"])
    err = capfd.readouterr()[1]
    assert code == 0
    assert f"dtviewer: warning: {tmp_path / 'skew.obj'}: the target is turned 37 deg about +Y relative to the source" in err
    save_markers(tmp_path / "m.cons", markers)
    code = main(["check", "--source", str(tmp_path / "src.obj"), "--target", str(tmp_path / "skew.obj"),
                 "--markers", str(tmp_path / "m.cons")])
    out = capfd.readouterr()[0]
    assert code == 0 and "skew.obj: COMPARABLE" in out
    assert "\n  warning: the target is turned 37 deg about +Y relative to the source, more than 20 deg" in out
    # within the tolerance of the identity: nothing said, nothing turned
    R = Rotation.from_euler("y", 8, degrees=True).as_matrix()
    small = Transfer(Mesh(tgt.vertices @ R.T, tgt.faces), None, source=src)
    assert small.orientation.kind == "aligned" and small.orientation.message() is None and small._turn is None


def test_mirrored_target(scene, tmp_path, capfd, horse_camel_dir, camel):
    """A mirrored target (z -> -z, winding reversed): check and correspond name the mirror."""
    src, tgt, poses, markers = scene
    mirror = Mesh(tgt.vertices * [1, 1, -1], tgt.faces[:, ::-1], name="mirror")
    result = check_neutral(src, mirror, markers)
    assert not result.comparable and result.reasons[0] == "mirrored"
    assert result.orientation["message"].startswith("the target is mirrored relative to the source")
    assert result.orientation["message"].endswith("mirror it back in the modeller")
    with pytest.warns(OrientationWarning, match="the target is mirrored relative to the source"):
        corr = correspond(src, mirror, markers, CorrespondenceParams(w_closest=(1.0, 100.0)))
    assert corr.report["orientation"] == "mirrored"
    assert corr.report["orientation_message"].startswith("the target is mirrored relative to the source")
    assert corr.report["pairs"] < 0.5 * len(tgt.faces)        # the fit cannot be right
    # the transfer sees it through the map (here the identity of the mirrored shape's triangles)
    flat = Mesh(tgt.vertices * [1, 1, -1], tgt.faces, name="mirror")
    assert Transfer(flat, None, source=src).orientation.kind == "mirrored"
    # the paper's camel mirrored: check says so (it said 'rotation 174.3 deg' alone)
    d = horse_camel_dir
    write_obj(tmp_path / "camel-mirror.obj", camel.vertices * [1, 1, -1], camel.faces[:, ::-1])
    code = main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(tmp_path / "camel-mirror.obj"),
                 "--markers", str(d / "horse-camel.cons")])
    out = capfd.readouterr()[0]
    assert code == 1
    assert ("  the target is mirrored relative to the source (the best fit of the markers is a reflection, "
            "leaving 41% of the best rotation's residual); mirror it back in the modeller") in out
    assert "Pose the meshes alike" not in out


def test_a_pose_difference_near_a_quarter_turn_is_not_taken_for_a_turn():
    """A strip and the same strip bent 150 degrees at its middle (one topology, the identity map):
    the best rotation is 75 degrees about the bend, 15 from a quarter turn, but it leaves 88 % of
    the target's size unexplained: a pose, not a turn.  The deformation is carried in the source's
    axes (exactly the transfer of the source's gradients as they are) and the fit is warned about;
    before, every pose was turned a quarter turn first."""
    x, y = np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-0.05, 0.05, 3), indexing="ij")
    V = np.c_[x.ravel(), y.ravel(), 0.02 * np.sin(5 * x.ravel())]
    F = np.array([t for i in range(40) for j in range(2)
                  for a, b, c, d in [(i * 3 + j, (i + 1) * 3 + j, (i + 1) * 3 + j + 1, i * 3 + j + 1)]
                  for t in ((a, b, c), (c, d, a))])
    bend = np.radians(150.0)
    T = V.copy()
    right = V[:, 0] > 0
    T[right, 0], T[right, 2] = V[right, 0] * np.cos(bend), V[right, 0] * np.sin(bend) + V[right, 2]
    P = V.copy()
    P[:, 1] += 0.3 * V[:, 0] ** 2                          # the pose: the ends swing along +Y
    tr = Transfer(Mesh(T, F, name="tgt"), None, source=Mesh(V, F, name="src"))
    o = tr.orientation
    assert o.kind == "skewed" and o.turn is None and o.off_deg <= AXIS_TOLERANCE_DEG
    assert o.rotation_residual > 0.5
    assert o.message().startswith("the best rotation fitting the triangle map turns the target ")
    assert "(a pose?), so the deformation is carried in the source's axes" in o.message()
    # carried as it is: the same as solving the source's gradients unturned
    from dtviewer.core.gradients import frames, reference_inverses
    S = np.matmul(frames(P, F), reference_inverses(V, F))
    X = tr.pose(P)
    Y = tr.solve(S, displacement=tr.part_displacements(P))
    assert _close(X, Y, bbox_diagonal(T)) <= 1e-9


def test_collinear_or_coplanar_pairs_tell_no_turn_and_no_mirror():
    """Pairs on a line (two pairs; a straight strip's centroids) leave the turn about that line
    undetermined: the fit's rotation was the SVD's completion, 22-59 degrees for two identical
    meshes, and a turn or a warning followed.  Three exactly matching pairs (in one plane) were
    sometimes called mirrored (the residuals differ only by rounding).  Now: aligned, nothing said,
    and a transfer along a straight strip is carried as it is."""
    rng = np.random.default_rng(1)
    for k in (1, 2, 3):
        for _ in range(50):
            P = rng.normal(size=(k, 3))
            o = orientation_of(P, 1.3 * P + [1.0, 2.0, 3.0])
            assert o.kind == "aligned" and o.message() is None and not o.mirrored, (k, o.off_deg)
    t = np.linspace(0.0, 1.0, 12)
    line = np.c_[t, 2.0 * t, -t]
    for seed in range(5):
        R = Rotation.random(random_state=seed).as_matrix()
        o = orientation_of(line @ R.T, line @ R.T)
        assert o.kind == "aligned" and o.turn is None and o.off_deg == 0.0
    # one pair of triangles: its centroids are one point each; the transfer carries the pose as it is
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2]])
    tr = Transfer(Mesh(V * 2.0, F, name="tgt"), None, source=Mesh(V, F, name="src"))
    assert tr.orientation.kind == "aligned" and tr.orientation.turn is None
