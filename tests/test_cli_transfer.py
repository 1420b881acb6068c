"""``dtviewer transfer`` end to end, as a user runs it (a real subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dtviewer.core.meshio import load_mesh, write_obj
from meshes import bend_twist, cylinder


def dtv(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dtviewer", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, env={**os.environ, "PYTHONWARNINGS": "ignore"})


@pytest.fixture
def scene(tmp_path):
    V, F = cylinder(12, 8)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.5, 1.5], F)
    for i, a in enumerate((0.2, 0.5, 0.8), start=1):
        write_obj(tmp_path / "poses" / f"walk-{i}.obj", bend_twist(V, a, a / 2), F)
    return tmp_path


def test_help_and_version():
    out = dtv("--help")
    assert out.returncode == 0 and "transfer" in out.stdout
    out = dtv("--version")
    assert out.returncode == 0 and out.stdout.startswith("dtviewer ")


def test_transfer_writes_one_file_per_pose_and_a_manifest(scene):
    out = dtv("transfer", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
              "--poses", scene / "poses", "-o", scene / "out", "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    names = [f"walk-{i}.obj" for i in (1, 2, 3)]
    assert [os.path.basename(p) for p in info["outputs"]] == names
    assert len(info["per_pose_seconds"]) == 3 and info["factor_seconds"] > 0
    manifest = json.loads((scene / "out" / "manifest.json").read_text())
    assert [f["output"] for f in manifest["frames"]] == names
    assert manifest["frames"][1]["source_pose"].endswith("walk-2.obj")
    assert "transfer [" in out.stderr  # the progress bar
    # the files hold the transfer the API computes
    from dtviewer.core.transfer import Transfer
    src, tgt = load_mesh(scene / "src.obj"), load_mesh(scene / "tgt.obj")
    T = Transfer(tgt, None, source=src)
    expect = T.pose(load_mesh(scene / "poses" / "walk-2.obj").vertices)
    got = load_mesh(scene / "out" / "walk-2.obj")
    np.testing.assert_allclose(got.vertices, expect, atol=1e-6)
    np.testing.assert_array_equal(got.faces, tgt.faces)
    # no overwrite without --force
    again = dtv("transfer", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                "--poses", scene / "poses", "-o", scene / "out", "-q")
    assert again.returncode == 2 and "already exists" in again.stderr and "--force" in again.stderr
    forced = dtv("transfer", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                 "--poses", scene / "poses", "-o", scene / "out", "-q", "--force", "--format", "npz")
    assert forced.returncode == 0, forced.stderr
    with np.load(scene / "out" / "sequence.npz", allow_pickle=False) as data:
        assert data["vertices"].shape == (3, len(tgt.vertices), 3)
        np.testing.assert_allclose(data["vertices"][1], expect, atol=1e-12)


def test_bad_inputs_exit_2_with_a_message_and_no_traceback(scene):
    V, F = cylinder(9, 5)
    write_obj(scene / "other.obj", V, F)
    (scene / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    cases = [
        (["--target", scene / "other.obj"], "do not share topology"),
        (["--target", scene / "missing.obj"], "missing.obj: no such file"),
        (["--target", scene / "broken.obj"], "broken.obj: line 4 ('f 1 2 7') uses vertex 7, but the file has 3 vertices"),
        (["--target", scene / "tgt.obj", "--anchor", "middle"], "anchor"),
        (["--target", scene / "tgt.obj", "--format", "fbx"], "--format"),
    ]
    for extra, message in cases:
        out = dtv("transfer", "--source", scene / "src.obj", "--poses", scene / "poses",
                  "-o", scene / "o2", *extra)
        assert out.returncode == 2, (extra, out.stderr)
        assert message in out.stderr, (message, out.stderr)
        assert "Traceback" not in out.stderr
    assert not (scene / "o2" / "manifest.json").exists()


def test_transfer_horse_poses_onto_the_horse(horse_camel_dir, tmp_path):
    d = horse_camel_dir
    out = dtv("transfer", "--source", d / "horse-reference.obj", "--target", d / "horse-reference.obj",
              "--poses", d / "horse-0[1-3].obj", "-o", tmp_path, "--json", "-q")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert len(info["outputs"]) == 3
    for p, name in zip(info["outputs"], ("horse-01", "horse-02", "horse-03")):
        want = load_mesh(d / f"{name}.obj").vertices
        np.testing.assert_allclose(load_mesh(p).vertices, want, atol=1e-5)


def test_progress_bar_writes_quarter_lines_into_a_log(capsys):
    from dtviewer.commands._common import drive
    from dtviewer.core.progress import Progress

    def work():
        for i in range(1, 101):
            yield Progress("pose", i, 100, f"pose {i}/100")
        return "done"

    assert drive(work(), "transfer") == "done"
    lines = capsys.readouterr().err.splitlines()       # stderr is not a tty under pytest
    assert [ln.split()[2] for ln in lines] == ["1/100", "25/100", "50/100", "75/100", "100/100"]
    assert all(ln.startswith("transfer [") and "\r" not in ln for ln in lines)


def test_a_headless_command_leaves_the_numpy_modules_it_does_not_use_unloaded_until_used():
    """scipy.sparse imports numpy's whole namespace (f2py, testing...); the command line makes
    those lazy: not run by the import, whole at their first use."""
    code = """if True:
        import sys
        from dtviewer import cli
        deferred = cli.defer_unused_numpy_modules()
        import scipy.sparse
        from scipy.sparse.csgraph import connected_components
        import sksparse.cholmod
        import numpy as np
        ran = [n for n in deferred if type(sys.modules[n]).__name__ != "_LazyModule"]   # type(): no load
        print(sorted(deferred), ran)
        np.testing.assert_allclose([1.0], [1.0])
        print(np.ma.masked_array([1, 2], mask=[0, 1]).sum(), type(sys.modules["numpy.testing"]).__name__)
    """
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.splitlines()
    assert first == "['numpy.f2py', 'numpy.polynomial', 'numpy.testing'] []"
    assert second == "1 module"


def test_the_commands_modules_import_one_another_one_way():
    """No import circle among dtviewer/commands/*.py (imports inside functions count): transfer
    uses _subspace, and both take what they say from _say (_subspace imported transfer's helpers,
    and transfer imported _subspace)."""
    import ast
    from pathlib import Path

    import dtviewer.commands

    pkg = Path(dtviewer.commands.__file__).parent
    names = {f.stem for f in pkg.glob("*.py")}
    uses: dict[str, set[str]] = {}
    for f in pkg.glob("*.py"):
        found = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                found |= {node.module.split(".")[0]} if node.module else {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dtviewer.commands"):
                parts = node.module.split(".")
                found |= {parts[2]} if len(parts) > 2 else {a.name for a in node.names}
            elif isinstance(node, ast.Import):
                found |= {a.name.split(".")[2] for a in node.names if a.name.startswith("dtviewer.commands.")}
        uses[f.stem] = (found & names) - {f.stem}

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        return any(m == goal or (m not in seen and not seen.add(m) and reaches(m, goal, seen)) for m in uses[start])

    circles = sorted(m for m in uses if reaches(m, m, set()))
    assert circles == [], f"modules in an import circle: {circles} ({ {m: sorted(uses[m]) for m in circles} })"
    assert uses["transfer"] >= {"_subspace", "_say"} and "_say" in uses["_subspace"]
