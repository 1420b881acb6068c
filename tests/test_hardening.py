"""One test (or a few) per defect of the hardening review: nothing outside the output folder, no NaN
written, no traceback, nothing lost.  Each of them failed on the code before the fix.

The command line runs in-process (``dtviewer.cli.main``) where that shows the behaviour, and as a
real subprocess where Python's own warning and error printing is what is tested.  The kill / SIGTERM
fault tests, the lock and Ctrl-C tests are in ``test_hardening_faults.py``.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.markers import Markers, save_markers
from dtviewer.core.meshio import MeshError, load_mesh, write_obj
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder


# ---------------------------------------------------------------------------
# helpers


def cli(capsys, *args) -> tuple[int, str]:
    """Run ``dtviewer ARGS`` in-process; (exit code, stderr)."""
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def dtv(*args, env=None, timeout=300) -> subprocess.CompletedProcess:
    """Run ``dtviewer ARGS`` as a user does (a subprocess, Python's default warning handling)."""
    full = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    full.update(env or {})
    return subprocess.run([sys.executable, "-m", "dtviewer", *map(str, args)], capture_output=True,
                          text=True, env=full, timeout=timeout)


def one_line_error(err: str, *needles: str) -> str:
    """The error line of ``err``: the last line, starting ``dtviewer: error:``, holding ``needles``;
    no traceback anywhere."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert lines and lines[-1].startswith("dtviewer: error: "), err
    for n in needles:
        assert n in lines[-1], (n, lines[-1])
    return lines[-1]


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> bytes)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def scene(tmp_path, monkeypatch):
    """A source and target sharing topology (the identity map), three poses, a state folder."""
    monkeypatch.setenv("DTVIEWER_STATE_DIR", str(tmp_path / "state"))
    V, F = cylinder(12, 8)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.5, 1.5], F)
    for i, a in enumerate((0.2, 0.5, 0.8), start=1):
        write_obj(tmp_path / "poses" / f"walk-{i}.obj", bend_twist(V, a, a / 2), F)
    return tmp_path


def transfer_args(scene, *extra, poses=None, out="out"):
    return ["transfer", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
            "--poses", *(poses or [scene / "poses"]), "-o", scene / out, "-q", *extra]


def expected(scene, pose_vertices, anchor="centroid"):
    src, tgt = load_mesh(scene / "src.obj"), load_mesh(scene / "tgt.obj")
    return Transfer(tgt, None, source=src, anchor=anchor).pose(pose_vertices)


def manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


def assert_no_leftovers(folder: Path) -> None:
    hidden = [p.name for p in folder.rglob("*") if p.name.startswith(".") or p.name.endswith(".part")]
    assert hidden == [], hidden


# ---------------------------------------------------------------------------
# 1. names from a file become safe basenames in the output folder


def test_frame_names_from_a_poses_file_never_leave_the_output_folder(scene, capsys):
    V = load_mesh(scene / "src.obj").vertices
    victim = scene / "victim"
    names = ["../escaped", str(victim / "abs"), "sub/dir/x", "CON", str(scene / "src")]
    poses = np.stack([bend_twist(V, 0.1 * (k + 1), 0.0) for k in range(len(names))])
    np.savez(scene / "evil.npz", vertices=poses, names=np.array(names))
    before = tree(scene)
    # --force: before the fix the last name overwrote the source mesh itself
    code, err = cli(capsys, *transfer_args(scene, "--force", poses=[scene / "evil.npz"]))
    assert code == 0, err
    after = tree(scene)
    changed = {k for k in after if before.get(k) != after[k]}
    assert changed and all(k.startswith("out/") and k.count("/") == 1 for k in changed), changed
    assert after["src.obj"] == before["src.obj"] and not victim.exists()
    man = manifest(scene / "out")
    outputs = [f["output"] for f in man["frames"]]
    assert len(set(outputs)) == len(names) and [f["name"] for f in man["frames"]] == names
    for k, f in enumerate(man["frames"]):
        got = load_mesh(scene / "out" / f["output"]).vertices
        np.testing.assert_allclose(got, expected(scene, poses[k]), atol=1e-5)


@pytest.mark.parametrize("bad", ["", "..", "/", "./"])
def test_a_frame_name_that_cannot_be_a_file_name_is_refused(scene, capsys, bad):
    V = load_mesh(scene / "src.obj").vertices
    np.savez(scene / "bad.npz", vertices=np.stack([V, V]), names=np.array(["fine", bad]))
    code, err = cli(capsys, *transfer_args(scene, poses=[scene / "bad.npz"]))
    assert code == 2
    one_line_error(err, "bad.npz", "frame 2", "file name")
    assert not (scene / "out").exists()


# ---------------------------------------------------------------------------
# 2. no NaN, inf or float32 overflow is written


def test_poses_beyond_float32_are_refused_and_nothing_is_written(scene, capsys):
    V = load_mesh(scene / "src.obj").vertices
    np.savez(scene / "big.npz", vertices=np.stack([V, V * 1e39]))
    code, err = cli(capsys, *transfer_args(scene, poses=[scene / "big.npz"]))
    assert code == 2
    one_line_error(err, "big.npz", "float32")
    assert not (scene / "out").exists()


def test_a_result_overflowing_float32_names_the_pose_and_nothing_is_written(scene, capsys):
    """Inputs within range, a result beyond it: a tiny source reference posed huge."""
    V, F = cylinder(12, 8)
    write_obj(scene / "tiny.obj", V * 1e-10, F)
    np.savez(scene / "poses.npz", vertices=np.stack([V * 1.1e-10, V * 1e30]), names=np.array(["ok", "huge"]))
    args = ["transfer", "--source", scene / "tiny.obj", "--target", scene / "tgt.obj",
            "--poses", scene / "poses.npz", "-o", scene / "out", "-q"]
    for fmt in ("obj", "ply", "glb"):
        code, err = cli(capsys, *args, "--format", fmt)
        assert code == 2, (fmt, err)
        one_line_error(err, "'huge'", "frame 2", "float32")
        assert not (scene / "out").exists()
    # float64 output holds it: written, finite
    code, err = cli(capsys, *args, "--format", "npz")
    assert code == 0, err
    with np.load(scene / "out" / "sequence.npz") as z:
        assert np.isfinite(z["vertices"]).all() and np.abs(z["vertices"]).max() > 3.5e38


@pytest.mark.parametrize("fmt", ["obj", "ply", "npz", "glb"])
def test_export_refuses_non_finite_frames_before_writing(tmp_path, fmt):
    from dtviewer.core.export import ExportError, export_sequence
    from dtviewer.core.progress import run

    V, F = cylinder(6, 3)
    frames = np.stack([V, V, V])
    frames[2, 5, 1] = np.nan
    with pytest.raises(ExportError, match=r"pose 'c' \(frame 3 of 3\).*NaN"):
        run(export_sequence(tmp_path / "out", frames, F, ["a", "b", "c"], fmt, reference=V))
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------
# 3. a folder with a manifest is one complete, consistent export


def test_a_failed_force_rerun_leaves_the_previous_export_complete(scene, capsys, monkeypatch):
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 0, err
    first = tree(scene / "out")
    import dtviewer.core.atomic as atomic

    real = os.fsync
    calls = []

    def disk_full_on_the_second_file(fd):     # each output file is synced once, when complete
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(atomic.os, "fsync", disk_full_on_the_second_file)
    code, err = cli(capsys, *transfer_args(scene, "--force", "--anchor", "none"))
    monkeypatch.undo()
    # the failing file's sync, and at most that of the file a second writer thread had under way
    assert code == 2 and len(calls) in (2, 3)
    one_line_error(err, "no space left", "free some space")
    # the previous export is whole: its manifest, and every file it lists as it was
    assert tree(scene / "out") == first
    assert_no_leftovers(scene / "out")


def test_a_force_rerun_replaces_the_export_as_a_whole(scene, capsys):
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 0, err
    code, err = cli(capsys, *transfer_args(scene, "--force", "--anchor", "none"))
    assert code == 0, err
    man = manifest(scene / "out")
    assert man["anchor"] == "none" and sorted(man["files"]) == ["walk-1.obj", "walk-2.obj", "walk-3.obj"]
    for f in man["frames"]:
        pose = load_mesh(scene / "poses" / f["output"]).vertices
        np.testing.assert_allclose(load_mesh(scene / "out" / f["output"]).vertices,
                                   expected(scene, pose, anchor="none"), atol=1e-5)
    assert_no_leftovers(scene / "out")


# ---------------------------------------------------------------------------
# 4. output names never collide


def test_colliding_output_names_get_distinct_files_and_lose_no_frame(scene, capsys):
    V, F = cylinder(12, 8)
    paths = [scene / "a" / "p.obj", scene / "b" / "p.obj", scene / "c" / "p-2.obj", scene / "d" / "P.obj"]
    poses = [bend_twist(V, 0.2 * (k + 1), 0.1) for k in range(len(paths))]
    for p, X in zip(paths, poses):
        write_obj(p, X, F)
    code, err = cli(capsys, *transfer_args(scene, poses=paths))
    assert code == 0, err
    frames = manifest(scene / "out")["frames"]
    outputs = [f["output"] for f in frames]
    # distinct also on a case-insensitive file system; a name unique as given is kept
    assert len({o.lower() for o in outputs}) == 4 and outputs[0] == "p.obj" and outputs[2] == "p-2.obj"
    for f, X in zip(frames, poses):
        np.testing.assert_allclose(load_mesh(scene / "out" / f["output"]).vertices, expected(scene, X),
                                   atol=1e-5)


def test_unique_names_is_deterministic_and_keeps_unique_names():
    from dtviewer.core.names import unique_names

    assert unique_names(["p", "p", "p-2"]) == ["p", "p-3", "p-2"]
    assert unique_names(["Walk", "walk", "WALK"]) == ["Walk", "walk-2", "WALK-3"]
    assert unique_names(["a", "b"]) == ["a", "b"]


# ---------------------------------------------------------------------------
# 5. transfer --markers never overwrites OUTDIR/correspondence.npz without --force


def test_transfer_markers_keeps_an_existing_correspondence_without_force(scene, capsys):
    V = load_mesh(scene / "src.obj").vertices
    idx = np.array([0, 7, 30, 55, 80, len(V) - 1])
    save_markers(scene / "m.cons", Markers(np.stack([idx, idx], 1)))
    (scene / "out").mkdir()
    (scene / "out" / "correspondence.npz").write_bytes(b"keep")
    code, err = cli(capsys, *transfer_args(scene, "--markers", scene / "m.cons"))
    assert code == 2
    one_line_error(err, "correspondence.npz", "already exists", "--force")
    assert (scene / "out" / "correspondence.npz").read_bytes() == b"keep"
    assert sorted(p.name for p in (scene / "out").iterdir()) == ["correspondence.npz"]


# ---------------------------------------------------------------------------
# 6. a 0-based OBJ is refused


def test_a_0_based_obj_is_refused_as_such(tmp_path):
    p = tmp_path / "zero.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 0 1 2\nf 1 3 2\n")
    with pytest.raises(MeshError, match=r"line 5 .*vertex index 0.*0-based"):
        load_mesh(p)
    # indices ending in 0, texture index 0 (not a vertex index) and negative indices are fine
    V, F = cylinder(8, 3)
    q = tmp_path / "fine.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in V] + [f"f {a + 1}/1 {b + 1}/0 {c + 1}" for a, b, c in F[:-1]]
    lines.append(f"f -1 -2 -{len(V)}")
    q.write_text("\n".join(lines) + "\n")
    m = load_mesh(q)
    assert m.n_faces == len(F) and (m.faces[:, 0] == F[:-1 or None, 0][:1]).any()
    np.testing.assert_array_equal(m.faces[:-1], F[:-1])
    np.testing.assert_array_equal(m.faces[-1], [len(V) - 1, len(V) - 2, 0])


# ---------------------------------------------------------------------------
# 8. no traceback: every bad input is one line, every bug is exit 70 with a log


def test_an_empty_npz_is_a_one_line_error_wherever_one_is_read(scene, capsys):
    empty = scene / "empty.npz"
    empty.touch()
    V = load_mesh(scene / "src.obj").vertices
    idx = np.array([0, 7, 30, 55, 80, len(V) - 1])
    save_markers(scene / "m.cons", Markers(np.stack([idx, idx], 1)))
    base = ["--source", scene / "src.obj", "--target", scene / "tgt.obj"]
    runs = [
        ["transfer", *base, "--poses", empty, "-o", scene / "o1"],
        ["transfer", *base, "--poses", scene / "poses", "--correspondence", empty, "-o", scene / "o2"],
        ["transfer", *base, "--poses", scene / "poses", "--target-basis", empty, "-o", scene / "o3"],
        ["transfer", *base, "--poses", scene / "poses", "--source-basis", empty, "-o", scene / "o4"],
        ["check", *base, "--markers", scene / "m.cons", "--poses", empty],
        ["check", *base, "--markers", scene / "m.cons", "--correspondence", empty],
    ]
    for args in runs:
        code, err = cli(capsys, *args, *(["-q"] if args[0] == "transfer" else []))
        assert code == 2, (args, err)
        one_line_error(err, "empty.npz", "empty")
    assert not any((scene / o).exists() for o in ("o1", "o2", "o3", "o4"))


@pytest.mark.parametrize("name, text", [
    ("big.cons", "3\n0, 99999999999999999999\n1, 2\n3, 4\n"),
    ("neg.cons", "3\n0, -5\n1, 2\n3, 4\n"),
    ("inf.json", '{"markers": [{"source": Infinity, "target": 1}]}'),
    ("nan.json", '{"markers": [{"source": NaN, "target": 1}]}'),
    ("huge.json", '{"markers": [{"source": 1e300, "target": 1}, {"source": 2, "target": 2}]}'),
    ("long.json", '{"markers": [{"source": 1' + "0" * 5000 + ', "target": 1}]}'),
])
def test_marker_indices_beyond_any_mesh_are_one_line_errors(scene, capsys, name, text):
    (scene / name).write_text(text)
    base = ["--source", scene / "src.obj", "--target", scene / "tgt.obj", "--markers", scene / name]
    for args in (["correspond", *base, "-o", scene / "c.npz", "-q"],
                 ["transfer", *base, "--poses", scene / "poses", "-o", scene / "out", "-q"],
                 ["check", *base]):
        code, err = cli(capsys, *args)
        assert code == 2, (args, err)
        one_line_error(err, name)
    assert not (scene / "c.npz").exists() and not (scene / "out").exists()


def test_project_markers_beyond_any_mesh_are_refused(tmp_path):
    from dtviewer.app.project import ProjectError, read_project

    for value in ("1e300", "Infinity", "99999999999999999999999", "-3", "true"):
        p = tmp_path / "p.dtvproj"
        p.write_text('{"format": "dtviewer-project", "version": 4, "markers": [{"source": %s, "target": 1}]}'
                     % value)
        with pytest.raises(ProjectError, match="p.dtvproj"):
            read_project(p)


def test_coordinates_beyond_float32_are_refused_when_loading(scene, capsys):
    V, F = cylinder(12, 8)
    (scene / "far.obj").write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V * 1e200)
                                   + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F))
    code, err = cli(capsys, *transfer_args(scene)[:1], "--source", scene / "far.obj", "--target",
                    scene / "tgt.obj", "--poses", scene / "poses", "-o", scene / "out")
    assert code == 2
    one_line_error(err, "far.obj", "float32")


def test_a_deeply_nested_project_and_a_wrong_view_are_project_errors(tmp_path):
    from dtviewer.app.project import ProjectError, read_project

    deep = tmp_path / "deep.dtvproj"
    deep.write_text('{"format": "dtviewer-project", "version": 4, "view": ' + "[" * 100000 + "]" * 100000 + "}")
    with pytest.raises(ProjectError, match="deep.dtvproj: nested too deeply"):
        read_project(deep)
    for entry in ('"view": [1, 2]', '"poses": {"a": 1}', '"source": 5', '"pins": [{"vertex": true}]'):
        p = tmp_path / "p.dtvproj"
        p.write_text('{"format": "dtviewer-project", "version": 4, %s}' % entry)
        with pytest.raises(ProjectError, match="p.dtvproj"):
            read_project(p)


def test_a_marker_path_to_an_endless_file_stops_at_the_cap(scene, capsys):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this system")
    (scene / "m.cons").symlink_to("/dev/zero")
    (scene / "m.json").symlink_to("/dev/zero")
    for name in ("m.cons", "m.json"):
        t0 = time.perf_counter()
        code, err = cli(capsys, "correspond", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                        "--markers", scene / name, "-o", scene / "c.npz", "-q")
        assert code == 2
        one_line_error(err, name, "larger than")
        assert time.perf_counter() - t0 < 30


def test_an_internal_error_is_exit_70_one_line_and_a_log_with_the_traceback(scene, capsys, monkeypatch):
    import dtviewer.core.meshio as meshio

    def bug(*a, **k):
        return 1 / 0

    monkeypatch.setattr(meshio, "load_poses", bug)
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 70
    line = one_line_error(err, "internal error", "ZeroDivisionError", "please report it")
    log = scene / "state" / "errors.log"
    assert str(log) in line
    text = log.read_text()
    assert "Traceback" in text and "ZeroDivisionError" in text and "return 1 / 0" in text
    assert "return 1 / 0" not in err
    assert not (scene / "out").exists()


def test_a_numpy_value_error_is_an_internal_error_not_bad_input(scene, capsys, monkeypatch):
    import dtviewer.core.meshio as meshio

    def bug(*a, **k):
        np.zeros(3) + np.zeros(4)

    monkeypatch.setattr(meshio, "load_poses", bug)
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 70
    one_line_error(err, "internal error (ValueError: operands could not be broadcast")


def test_error_report_is_shared_by_the_cli_and_the_viewer(tmp_path, monkeypatch):
    from dtviewer.core.errors import DtviewerError, report

    monkeypatch.setenv("DTVIEWER_STATE_DIR", str(tmp_path))
    user = report(DtviewerError("a.obj: bad\n  file"))
    assert (user.internal, user.exit_code, user.message, user.log_path) == (False, 2, "a.obj: bad file", None)
    os_err = report(PermissionError(errno.EACCES, "Permission denied", "/x/y.obj"))
    assert os_err.exit_code == 2 and os_err.message.startswith("/x/y.obj: permission denied; choose")
    try:
        {}["missing"]
    except KeyError as exc:
        bug = report(exc, context="export")
    assert bug.internal and bug.exit_code == 70 and bug.log_path == tmp_path / "errors.log"
    assert "KeyError" in bug.details and "while: export" in bug.details and str(bug.log_path) in bug.message
    assert bug.details.rstrip() in bug.log_path.read_text()
    monkeypatch.setenv("DTVIEWER_LOG", str(tmp_path / "other.log"))
    again = report(RuntimeError("x"))
    assert again.log_path == tmp_path / "other.log" and "RuntimeError: x" in again.message


# ---------------------------------------------------------------------------
# 10. every message names the file and a fix


def test_disk_full_names_the_output_file_and_a_fix(scene, capsys, monkeypatch):
    import dtviewer.core.atomic as atomic

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 2
    line = one_line_error(err, str(scene / "out" / "walk-1.obj"), "no space left", "free some space")
    assert ".part" not in line and "staging" not in line
    assert not (scene / "out").exists()


def test_an_unwritable_output_names_the_output_never_the_hidden_temporary_file(scene, capsys, monkeypatch):
    import tempfile

    import dtviewer.core.atomic as atomic

    def denied(prefix="", suffix="", dir=None, **k):
        raise PermissionError(errno.EACCES, "Permission denied", os.path.join(dir, f"{prefix}x1y2z3w4{suffix}"))

    monkeypatch.setattr(atomic.tempfile, "mkstemp", denied)
    assert atomic.tempfile is tempfile
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 2
    line = one_line_error(err, "walk-1.obj", "permission denied")
    assert ".part" not in line and "staging" not in line and "x1y2z3w4" not in line


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root can write anywhere")
def test_a_read_only_output_folder_is_refused_before_any_work(scene, capsys):
    ro = scene / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code, err = cli(capsys, *transfer_args(scene, out="ro/out"))
        assert code == 2
        one_line_error(err, "ro", "permission denied")
        code, err = cli(capsys, "correspond", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                        "--markers", scene / "m.cons", "-o", ro / "c.npz")
        assert code == 2 and "correspond [" not in err
    finally:
        ro.chmod(0o755)


def test_correspond_checks_that_the_output_can_be_written_before_the_solve(scene, capsys):
    V = load_mesh(scene / "src.obj").vertices
    idx = np.array([0, 7, 30, 55, 80, len(V) - 1])
    save_markers(scene / "m.cons", Markers(np.stack([idx, idx], 1)))
    (scene / "afile").write_text("not a folder")
    code, err = cli(capsys, "correspond", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                    "--markers", scene / "m.cons", "-o", scene / "afile" / "c.npz")
    assert code == 2
    one_line_error(err, "afile")
    assert "correspond [" not in err   # the solve never started


def test_a_poses_file_with_no_frame_says_so(scene, capsys):
    n = load_mesh(scene / "src.obj").n_vertices
    np.savez(scene / "none.npz", vertices=np.zeros((0, n, 3)))
    code, err = cli(capsys, *transfer_args(scene, poses=[scene / "none.npz"]))
    assert code == 2
    one_line_error(err, "none.npz", "no frames")


@pytest.fixture
def corr_file(scene):
    """A real correspondence file of the scene (source onto itself)."""
    from dtviewer.core.correspondence import correspond

    src = load_mesh(scene / "src.obj")
    idx = np.array([0, 7, 30, 55, 80, src.n_vertices - 1])
    corr = correspond(src, src, Markers(np.stack([idx, idx], 1)))
    corr.save(scene / "c.npz")
    return scene / "c.npz"


def _rewrite_npz(path: Path, **changes) -> None:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data.update(changes)
    np.savez(path, **data)


@pytest.mark.parametrize("change, needle", [
    (dict(params=np.array("{bad json")), "'params'"),
    (dict(report=np.array("[1, 2")), "'report'"),
    (dict(params=np.array('{"w_smooth": NaN}')), "'params'"),
    (dict(pairs=np.zeros((10, 3), np.int64)), "(k, 2)"),
    (dict(pairs=np.zeros((10, 2), np.float64)), "integer"),
    (dict(deformed=np.zeros((10, 3), np.complex128)), "complex"),
    (dict(format=np.array(7)), "not a dtviewer correspondence"),
])
def test_a_tampered_correspondence_file_is_named_with_what_is_wrong(scene, corr_file, change, needle):
    from dtviewer.core.correspondence import CorrespondenceError, load_correspondence

    _rewrite_npz(corr_file, **change)
    src = load_mesh(scene / "src.obj")
    with pytest.raises(CorrespondenceError) as info:
        load_correspondence(corr_file, src, src)
    assert str(corr_file) in str(info.value) and needle in str(info.value)


def test_check_with_collinear_markers_names_the_markers_file(scene, capsys):
    n_around = 12
    line = np.arange(0, 6) * n_around            # vertices along one generator line of the cylinder
    save_markers(scene / "line.cons", Markers(np.stack([line, line], 1)))
    code, err = cli(capsys, "check", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                    "--markers", scene / "line.cons")
    assert code == 2
    one_line_error(err, "line.cons", "collinear")


def test_an_overflowing_weight_is_one_line_naming_the_option(scene):
    V = load_mesh(scene / "src.obj").vertices
    idx = np.array([0, 7, 30, 55, 80, len(V) - 1])
    save_markers(scene / "m.cons", Markers(np.stack([idx, idx], 1)))
    out = dtv("correspond", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
              "--markers", scene / "m.cons", "-o", scene / "c.npz", "--w-identity", "1e308", "-q")
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    one_line_error(out.stderr, "--w-identity", "1e+308")


# ---------------------------------------------------------------------------
# 11. no leftovers


def test_leftovers_of_a_killed_run_are_removed_by_the_next_run(scene, capsys):
    code, err = cli(capsys, *transfer_args(scene))
    assert code == 0, err
    out = scene / "out"
    # what kill -9 leaves: a temporary file of an output and a staging folder
    (out / ".walk-2.obj.k9x2ab7q.part").write_text("v 1 2")
    (out / ".manifest.json.a1b2c3d4.part").write_text("{")
    (out / ".dtviewer-staging-qwerty12").mkdir()
    (out / ".dtviewer-staging-qwerty12" / "walk-1.obj").write_text("v 0 0")
    (out / ".other.txt.a1b2c3d4.part").write_text("not ours")     # not a planned output: kept
    code, err = cli(capsys, *transfer_args(scene, "--force"))
    assert code == 0, err
    hidden = sorted(p.name for p in out.iterdir() if p.name.startswith("."))
    assert hidden == [".other.txt.a1b2c3d4.part"]


@pytest.mark.gui
def test_screenshot_to_a_folder_is_refused_and_leaves_nothing(tmp_path):
    shots = tmp_path / "shots"
    shots.mkdir()
    out = subprocess.run([sys.executable, "-m", "dtviewer", "gui", "--no-demo", "--screenshot", str(shots)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path,
                         env={**os.environ, "DTVIEWER_STATE_DIR": str(tmp_path / "state")})
    assert out.returncode == 2
    one_line_error(out.stderr, "--screenshot", "shots", ".png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shots"] and list(shots.iterdir()) == []


# ---------------------------------------------------------------------------
# 12. no noise, no silent loss


def test_warnings_are_one_dtviewer_line_each_naming_the_file(scene):
    V, F = cylinder(12, 8)
    V2 = np.vstack([V, [[9.0, 9.0, 9.0]]])                     # an unused vertex
    F2 = np.vstack([F, [[0, 1, 0]]])                            # a face repeating a vertex
    write_obj(scene / "odd.obj", V2, F2)
    for k in (1, 2):
        write_obj(scene / "oddposes" / f"p{k}.obj", np.vstack([bend_twist(V, 0.3 * k, 0), [[9.0, 9.0, 9.0]]]), F2)
    out = dtv("transfer", "--source", scene / "odd.obj", "--target", scene / "odd.obj", "--poses",
              scene / "oddposes", "-o", scene / "out", "-q")
    assert out.returncode == 0, out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines and all(ln.startswith(f"dtviewer: warning: {scene / 'odd.obj'}: ") for ln in lines), lines
    assert len(lines) == len(set(lines)) == 2 and ".py" not in out.stderr


def test_numerical_trouble_is_not_a_flood_of_raw_warnings(scene):
    V, F = cylinder(12, 8)
    write_obj(scene / "tiny.obj", V * 1e-10, F)
    np.savez(scene / "poses.npz", vertices=np.stack([V * 1e30]), names=np.array(["huge"]))
    out = dtv("transfer", "--source", scene / "tiny.obj", "--target", scene / "tgt.obj",
              "--poses", scene / "poses.npz", "-o", scene / "out", "-q")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert all(ln.startswith("dtviewer: ") for ln in lines) and len(lines) <= 4, out.stderr
    one_line_error(out.stderr, "'huge'")


def test_complex_poses_are_refused_not_truncated(scene, capsys):
    V = load_mesh(scene / "src.obj").vertices
    np.savez(scene / "c.npz", vertices=np.stack([V + 0.5j]))
    code, err = cli(capsys, *transfer_args(scene, poses=[scene / "c.npz"]))
    assert code == 2
    one_line_error(err, "c.npz", "complex")


def test_export_returns_the_frames_files_in_frame_order(tmp_path):
    from dtviewer.core.export import export_sequence
    from dtviewer.core.progress import run

    V, F = cylinder(6, 3)
    names = [f"bend-{k}" for k in range(1, 12)]            # bend-10 sorts before bend-2 as text
    paths = run(export_sequence(tmp_path / "out", np.stack([V] * len(names)), F, names, "obj"))
    assert [p.name for p in paths] == [f"{n}.obj" for n in names]


def test_a_closed_output_pipe_is_a_quiet_exit_not_an_error(scene, capsys, monkeypatch):
    class ClosedPipe:                    # stdout of `dtviewer ... | head` once head has exited
        def write(self, text):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

        def flush(self):
            pass

    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    code = main([str(a) for a in transfer_args(scene, "--json")])
    err = capsys.readouterr().err
    assert code == 141 and err == "", err
    assert not (scene / "state" / "errors.log").exists()
    assert (scene / "out" / "manifest.json").exists()     # the work itself was done
