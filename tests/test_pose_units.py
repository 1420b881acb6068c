"""Poses in another unit than their reference (the reference in metres, the poses exported in
centimetres) transferred silently to a character 100 times its size.  A pose moves the
reference's vertices and keeps its edges' lengths; the median ratio of an edge's length in the
pose to the reference's (:func:`pose_scales`) is 1 for bends and twists and exactly the factor for
a unit mismatch: beyond 2 either way, one MeshWarning names the file, the factor and the fix."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from dtviewer.core.meshio import MeshWarning, load_mesh, load_poses, pose_scales, write_obj
from meshes import bend_twist, cylinder, rotation


@pytest.fixture
def tube(tmp_path):
    V, F = cylinder(16, 12)
    write_obj(tmp_path / "ref.obj", V, F)
    return V, F, load_mesh(tmp_path / "ref.obj")


def unit_warnings(record):
    return [str(w.message) for w in record if issubclass(w.category, MeshWarning) and "its edges are" in str(w.message)]


def message(where, times, ref, which, scale):
    return (f"{where}: its edges are {times} the reference {ref}'s (the median ratio of their lengths{which}): "
            "a pose keeps the reference's size within 2 times, so the poses look exported in another unit; "
            f"export them in the reference's unit (scale by {scale}).")


def test_pose_scales_is_one_for_motion_and_the_factor_for_a_unit(tube):
    _, F, reference = tube
    V = reference.vertices
    R = rotation([1, 2, 3], 0.7)
    poses = np.stack([V @ R.T + [5.0, -3.0, 2.0], V * 100.0, V * 2.54, V / 1000.0])
    np.testing.assert_allclose(pose_scales(poses, reference), [1.0, 100.0, 2.54, 0.001], rtol=1e-9)
    bent = pose_scales(np.stack([bend_twist(V, b, b) for b in (0.5, 1.0, 1.5)]), reference)
    assert (np.abs(bent - 1) < 0.05).all()
    # a whole tube stretched 2x (or squashed to half) along its length, its volume kept: within the band
    stretched = pose_scales(np.stack([V * [2, 2 ** -0.5, 2 ** -0.5], V * [0.5, 2 ** 0.5, 2 ** 0.5]]), reference)
    assert (stretched > 0.5).all() and (stretched < 2).all()


def test_centimetre_poses_of_a_metre_reference_are_warned_once(tmp_path, tube):
    V, F, reference = tube
    for k in (1, 2, 3):
        write_obj(tmp_path / "cm" / f"walk-{k}.obj", bend_twist(V, 0.3 * k, 0.2) * 100, F)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        seq = load_poses(tmp_path / "cm", reference)
    assert unit_warnings(record) == [message(tmp_path / "cm" / "walk-1.obj", "100 times as long as",
                                             tmp_path / "ref.obj", "; 3 of the 3 poses, this one first", "0.01")]
    np.testing.assert_allclose(seq.vertices[0], bend_twist(V, 0.3, 0.2) * 100, rtol=1e-7, atol=1e-7)  # read as is
    # one stray file of another unit among poses of the reference's, and a pose alone
    write_obj(tmp_path / "mixed" / "a.obj", bend_twist(V, 0.3, 0.2), F)
    write_obj(tmp_path / "mixed" / "b.obj", bend_twist(V, 0.6, 0.2) / 100, F)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        load_poses(tmp_path / "mixed", reference)
        load_poses([tmp_path / "mixed" / "b.obj"], reference)
    assert unit_warnings(record) == [
        message(tmp_path / "mixed" / "b.obj", "1/100 as long as", tmp_path / "ref.obj", "; 1 of the 2 poses", "100"),
        message(tmp_path / "mixed" / "b.obj", "1/100 as long as", tmp_path / "ref.obj", "", "100")]


def test_npz_poses_in_millimetres_name_the_frame(tmp_path, tube):
    V, F, reference = tube
    frames = np.stack([bend_twist(V, 0.3, 0.1), bend_twist(V, 0.6, 0.1) * 1000])
    np.savez(tmp_path / "take.npz", vertices=frames)
    with pytest.warns(MeshWarning) as record:
        load_poses(tmp_path / "take.npz", reference)
    assert unit_warnings(record) == [message(f"{tmp_path / 'take.npz'}: frame 2 of 2 (take-0002)",
                                             "1000 times as long as", tmp_path / "ref.obj",
                                             "; 1 of the 2 poses", "0.001")]


def test_poses_that_bend_and_stretch_are_not_warned(tmp_path, tube):
    V, F, reference = tube
    frames = np.stack([bend_twist(V, 1.5, 1.5), V * [2, 2 ** -0.5, 2 ** -0.5], V * [0.5, 2 ** 0.5, 2 ** 0.5],
                       V @ rotation([0, 1, 0], 2.0).T + 40.0])
    np.savez(tmp_path / "take.npz", vertices=frames)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        load_poses(tmp_path / "take.npz", reference)
    assert unit_warnings(record) == []


def dtv(*args):
    return subprocess.run([sys.executable, "-m", "dtviewer", *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "default"})


def test_transfer_and_check_say_it(tmp_path, tube):
    V, F, reference = tube
    for k in (1, 2):
        write_obj(tmp_path / "cm" / f"walk-{k}.obj", bend_twist(V, 0.3 * k, 0.2) * 100, F)
    line = "dtviewer: warning: " + message(tmp_path / "cm" / "walk-1.obj", "100 times as long as",
                                           tmp_path / "ref.obj", "; 2 of the 2 poses, this one first", "0.01")
    out = dtv("transfer", "--source", tmp_path / "ref.obj", "--target", tmp_path / "ref.obj", "--poses",
              tmp_path / "cm", "-o", tmp_path / "out", "--format", "npz", "-q")
    assert out.returncode == 0, out.stderr
    assert out.stderr.splitlines().count(line) == 1
    (tmp_path / "m.json").write_text(json.dumps({"format": "dtviewer-markers", "version": 1, "markers": [
        {"source": i, "target": i} for i in range(0, len(V), 17)]}))
    out = dtv("check", "--source", tmp_path / "ref.obj", "--target", tmp_path / "ref.obj", "--markers",
              tmp_path / "m.json", "--poses", tmp_path / "cm")
    assert line in out.stderr.splitlines(), out.stderr
