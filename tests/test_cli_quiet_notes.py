"""`transfer -q` drops the progress bars and the closing summary, not what the run says about its
result.

``-q`` ("no progress bar") also silenced the line saying how much of the target the map does not
reach (65 % of the head here: those triangles only keep their shape) and the note that the
deformation is carried turned (a Z-up target): a pipeline running with ``-q`` to keep progress bars
out of its logs lost the only words about both, while ``correspond -q`` and ``batch -q`` keep theirs."""

from __future__ import annotations

import numpy as np

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj
from test_orientation import TURNS, blob
from test_partial import _write_case, same  # noqa: F401  (the fixture)


def _run(capfd, *args):
    capfd.readouterr()
    code = main([str(a) for a in args])
    out, err = capfd.readouterr()
    assert code == 0, err
    return out, err


def test_quiet_keeps_the_partial_map_line(tmp_path, capfd, same):  # noqa: F811
    _write_case(tmp_path, same)
    common = ("transfer", "--source", tmp_path / "mask.obj", "--target", tmp_path / "head.obj",
              "--poses", tmp_path / "poses.npz", "--correspondence", tmp_path / "corr.npz", "--format", "npz")
    _, loud = _run(capfd, *common, "-o", tmp_path / "loud")
    out, quiet = _run(capfd, *common, "-o", tmp_path / "quiet", "-q")
    said = [ln for ln in loud.splitlines() if ln.startswith("dtviewer: note:") or "not reached by" in ln]
    # the map's file records no pose check (a note), and the head is 65 % unmatched
    assert [ln.split(": ", 2)[1] for ln in said[:1]] == ["note"] and len(said) == 2
    assert said[1].startswith(f"{tmp_path / 'head.obj'}: 65.0% of the target's triangles (63.9% of its area) "
                              "are not reached by the correspondence")
    assert (out, quiet.splitlines()) == ("", said)


def test_quiet_keeps_the_note_of_a_turned_target(tmp_path, capfd):
    V, F = blob()
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "zup.obj", V @ TURNS["x90"].T, F)      # the source's topology, turned Z-up
    P = V.copy()
    P[:, 1] += 0.4 * np.maximum(P[:, 0], 0) ** 2
    np.savez(tmp_path / "poses.npz", vertices=P[None])
    out, err = _run(capfd, "transfer", "--source", tmp_path / "src.obj", "--target", tmp_path / "zup.obj",
                    "--poses", tmp_path / "poses.npz", "-o", tmp_path / "out", "--format", "npz", "-q")
    assert (out, err.splitlines()) == ("", [
        f"dtviewer: note: {tmp_path / 'zup.obj'}: the target is turned 90 deg about +X relative to the source "
        "(the source's +Y is the target's +Z, its +Z the target's -Y, e.g. Y-up vs Z-up): the deformation is "
        "carried turned the same way"])
