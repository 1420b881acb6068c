"""``dtviewer transfer`` and ``dtviewer batch`` with a slit (coincident lips) that opens in a pose:
by default the target's lips are joined for the solve and the command warns on stderr, naming the
source vertices, the pose and ``--keep-cuts``; with ``--keep-cuts`` (or ``keep_cuts = true`` in a
job) the slit opens as in the pose."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import bbox_diagonal, write_obj
from batchdata import slit_job
from meshes import bend_twist
from test_transfer_cuts import opened, slit_grid

pytestmark = pytest.mark.filterwarnings("ignore::dtviewer.core.meshio.MeshWarning")


@pytest.fixture
def lips(tmp_path):
    V, F, originals, copies = slit_grid()
    write_obj(tmp_path / "face.obj", V, F)
    P = np.stack([bend_twist(V, 0.4, 0.3), opened(V, copies)])
    np.savez(tmp_path / "talk.npz", vertices=P, names=np.asarray(["still", "open"]))
    return tmp_path, P, originals, copies


def transfer(root, out, *extra):
    return main(["transfer", "--source", str(root / "face.obj"), "--target", str(root / "face.obj"),
                 "--poses", str(root / "talk.npz"), "-o", str(root / out), "--format", "npz", "-q", *extra])


def frames(folder):
    with np.load(folder / "sequence.npz", allow_pickle=False) as z:
        return z["vertices"].astype(np.float64)


def test_transfer_warns_once_that_the_lips_are_joined(lips, capsys):
    root, P, originals, copies = lips
    assert transfer(root, "out") == 0
    err = capsys.readouterr().err
    expect = (f"dtviewer: warning: {root / 'face.obj'}: source vertices {originals[0]}, {copies[0]} share one position in "
              f"the reference but move apart in pose 2 (open) by ")
    assert err.count("move apart") == 1 and expect in err
    assert "(a cut that opens, such as lips); the target's cuts are joined for the solve; pass --keep-cuts " \
           "if they must open too" in err
    R = frames(root / "out")
    assert np.array_equal(R[1][copies], R[1][originals])             # the slit stays shut
    manifest = json.loads((root / "out" / "manifest.json").read_text())
    assert manifest["keep_cuts"] is False


def test_transfer_keep_cuts_opens_the_slit_as_the_pose_does(lips, capsys):
    root, P, originals, copies = lips
    assert transfer(root, "out", "--keep-cuts", "--json") == 0
    captured = capsys.readouterr()
    assert "move apart" not in captured.err
    info = json.loads(captured.out)
    assert info["keep_cuts"] is True and info["opening_cut"] is None
    R = frames(root / "out")                       # float32 on disk: to its precision
    assert np.abs(R - P).max() <= 1e-6 * bbox_diagonal(P)
    assert json.loads((root / "out" / "manifest.json").read_text())["keep_cuts"] is True


def test_batch_warns_and_keep_cuts_opens_the_slit(lips, capsys):
    root, P, originals, copies = lips
    assert main(["batch", str(slit_job(root)), "-o", str(root / "b0"), "-q", "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert err.count("move apart") == 1
    assert (f"batch: lips/talk: warning: {root / 'face.obj'}: source vertices {originals[0]}, {copies[0]} share "
            "one position") in err
    assert "set keep_cuts = true in the job's options (or pass --keep-cuts) if they must open too" in err
    record = json.loads((root / "b0" / "batch-report.json").read_text())["pairs"][0]
    assert "in pose 2 (open)" in record["warning"]
    shut = frames(root / "b0" / "lips" / "talk")
    assert np.array_equal(shut[1][copies], shut[1][originals])
    for how, out in ((["--keep-cuts"], "b1"), ([], "b2")):
        job = slit_job(root, options="" if how else "keep_cuts = true")
        assert main(["batch", str(job), "-o", str(root / out), "-q", "--workers", "1", *how]) == 0
        assert "move apart" not in capsys.readouterr().err
        R = frames(root / out / "lips" / "talk")
        assert np.abs(R - P).max() <= 1e-6 * bbox_diagonal(P)
        # the same bytes as the single command's
        assert transfer(root, f"t-{out}", "--keep-cuts") == 0
        assert (root / out / "lips" / "talk" / "sequence.npz").read_bytes() == \
            (root / f"t-{out}" / "sequence.npz").read_bytes()


def test_batch_keep_cuts_must_be_true_or_false(lips, capsys):
    root = lips[0]
    assert main(["batch", str(slit_job(root, options='keep_cuts = "yes"')), "-o", str(root / "b"), "-q"]) == 2
    assert "keep_cuts must be true or false" in capsys.readouterr().err


def test_keep_cuts_left_off_keeps_the_key_of_pairs_run_before_the_option():
    from dtviewer.core.batch import OPTIONS, pair_key

    hashes, poses = {"target": "a", "source": "b"}, [("p.obj", "c")]
    before = {k: v for k, v in OPTIONS.items() if k != "keep_cuts"}
    assert pair_key(hashes, poses, {**before, "keep_cuts": False}) == pair_key(hashes, poses, before)
    assert pair_key(hashes, poses, {**before, "keep_cuts": True}) != pair_key(hashes, poses, before)


def test_check_with_poses_warns_as_transfer_does(lips, capsys):
    root, P, originals, copies = lips
    (root / "m.json").write_text(json.dumps({"format": "dtviewer-markers", "version": 1,
                                             "markers": [{"source": int(v), "target": int(v)}
                                                         for v in (0, 9, 90, 99, 44)]}))
    args = ["check", "--source", str(root / "face.obj"), "--target", str(root / "face.obj"),
            "--markers", str(root / "m.json")]
    main(args + ["--poses", str(root / "talk.npz")])
    err = capsys.readouterr().err
    assert err.count("move apart") == 1
    assert (f"dtviewer: warning: {root / 'face.obj'}: source vertices {originals[0]}, {copies[0]} share one "
            "position in the reference but move apart in pose 2 (open)") in err
    assert "pass --keep-cuts to dtviewer transfer if they must open too" in err
    main(args)                                       # without poses: nothing to say
    assert "move apart" not in capsys.readouterr().err


def test_batch_workers_say_their_warnings_as_the_batch_s_lines(lips, capfd):
    """A worker's warnings (here the target's seam note) come as `batch: <pair>: warning:` lines
    and in the report, not as raw Python warnings on the worker's stderr."""
    root, P, originals, copies = lips
    assert main(["batch", str(slit_job(root)), "-o", str(root / "bw"), "-q", "--workers", "1"]) == 0
    err = capfd.readouterr().err
    seam = [line for line in err.splitlines() if "lie exactly on another vertex" in line]
    assert seam and all(line.startswith(f"batch: lips/talk: warning: {root / 'face.obj'}: ") for line in seam)
    assert "MeshWarning" not in err and "warnings.warn" not in err
    record = json.loads((root / "bw" / "batch-report.json").read_text())["pairs"][0]
    assert any("lie exactly on another vertex" in w for w in record["warnings"])
