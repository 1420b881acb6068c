"""Markers that fit no rotation and scale between the meshes (a target whose vertices were
renumbered by a re-export, markers of other meshes) are said as such, instead of only as a pose
difference or a turned target.  Thresholds from the paper's data: horse-camel markers leave 16 %,
the gallop poses against the camel at most 47 %, the renumbered camel 99 %."""

from __future__ import annotations

import warnings
import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core import align
from dtviewer.core.markers import MarkerWarning, load_markers
from dtviewer.core.meshio import load_mesh, write_obj

PHRASE = "markers fit no rotation and scale between the meshes"


@pytest.fixture(scope="module")
def data(horse, camel, horse_camel_markers):
    return horse, camel, horse_camel_markers


def test_the_papers_markers_and_every_gallop_pose_fit(data, horse_camel_dir):
    horse, camel, markers = data
    P = np.asarray(markers.pairs)
    assert align.unrelated_text(horse.vertices[P[:, 0]], camel.vertices[P[:, 1]]) is None
    for path in sorted(horse_camel_dir.glob("horse-0*.obj")):
        pose = load_mesh(path)
        o = align.orientation_of(pose.vertices[P[:, 0]], camel.vertices[P[:, 1]])
        assert o.rotation_residual < 0.6, path
        assert align.unrelated_text(pose.vertices[P[:, 0]], camel.vertices[P[:, 1]]) is None


def test_renumbered_target_is_said(data):
    horse, camel, markers = data
    P = np.asarray(markers.pairs)
    rng = np.random.default_rng(1)
    for _ in range(5):
        perm = rng.permutation(camel.n_vertices)
        text = align.unrelated_text(horse.vertices[P[:, 0]], camel.vertices[perm[P[:, 1]]])
        assert text is not None and text.startswith(f"the {len(P)} markers fit no rotation and scale")
        assert "renumbered" in text and "pick the markers again" in text
    # fewer pairs than UNRELATED_MIN: never judged
    few = P[: align.UNRELATED_MIN - 1]
    perm = rng.permutation(camel.n_vertices)
    assert align.unrelated_text(horse.vertices[few[:, 0]], camel.vertices[perm[few[:, 1]]]) is None


@pytest.fixture(scope="module")
def renumbered(tmp_path_factory, data):
    """The camel with its vertices renumbered (faces renumbered to match: the same surface)."""
    _, camel, _ = data
    perm = np.random.default_rng(7).permutation(camel.n_vertices)       # new index -> old vertex
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    path = tmp_path_factory.mktemp("renum") / "camel-renum.obj"
    write_obj(path, camel.vertices[perm], inv[camel.faces])
    return path


def test_check_and_correspond_say_it(renumbered, horse_camel_dir, capsys):
    src, cons = horse_camel_dir / "horse-reference.obj", horse_camel_dir / "horse-camel.cons"
    main(["check", "--source", str(src), "--target", str(renumbered), "--markers", str(cons)])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if PHRASE in line]
    assert len(lines) == 1 and lines[0].startswith(f"dtviewer: warning: {cons}: the 107 markers fit no")
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        from dtviewer.core.correspondence import correspond

        horse, camel = load_mesh(src), load_mesh(renumbered)
        try:
            correspond(horse, camel, load_markers(cons, horse, camel))
        except Exception:      # noqa: BLE001 - what the solve makes of such markers is not the point
            pass
    said = [w for w in got if issubclass(w.category, MarkerWarning) and PHRASE in str(w.message)]
    assert len(said) == 1 and str(said[0].message).startswith(f"{cons}: the 107 markers")    # the marker file


def test_the_papers_pair_is_not_warned(horse_camel_dir, capsys):
    d = horse_camel_dir
    main(["check", "--source", str(d / "horse-reference.obj"), "--target", str(d / "camel-reference.obj"),
          "--markers", str(d / "horse-camel.cons")])
    assert PHRASE not in capsys.readouterr().err
