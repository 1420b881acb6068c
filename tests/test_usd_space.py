"""A USD export needs room for its layer once on the output's disk.

The layer was exported into a staging folder beside the output and then copied into place, so the
disk held it twice: an export that fits failed with 'no space left' (and a full disk was pxr's raw
ErrorException, not a UsdError).  Now the staged layer is renamed into place.  The disk tests run
on a small tmpfs mounted in a user namespace (``unshare -rm``, no root needed), skipped where the
system does not allow one."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from meshes import bend_twist, cylinder

pytest.importorskip("pxr")

from dtviewer.core import usd  # noqa: E402
from dtviewer.core.atomic import OutputError  # noqa: E402
from dtviewer.core.usd import UsdError, write_usd_sequence  # noqa: E402

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent


def _poses(frames: int = 150):
    V, F = cylinder(40, 30)
    return F, np.stack([bend_twist(V, 0.01 * k, 0.005 * k) for k in range(frames)])


def _can_mount_tmpfs(where: Path) -> bool:
    if shutil.which("unshare") is None or not sys.platform.startswith("linux"):
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs '{where}'"],
                       capture_output=True)
    return r.returncode == 0


CHILD = textwrap.dedent("""
    import json, os, sys
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_usd_space import _poses
    from dtviewer.core.usd import write_usd_sequence
    small, frames = Path(sys.argv[1]), int(sys.argv[2])
    F, P = _poses()
    out = small / "out"
    out.mkdir()
    before = write_usd_sequence(out / "s.usdc", F, P[:2], ["a", "b"])     # a small earlier export
    kept = before.read_bytes()
    try:
        write_usd_sequence(out / "s.usdc", F, P[:frames], [f"f{{i}}" for i in range(frames)])
        error = None
    except Exception as exc:
        error = [type(exc).__name__, str(exc)]
    left = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    data = (out / "s.usdc").read_bytes()
    print(json.dumps({{"error": error, "left": left, "kept": data == kept, "size": len(data),
                      "sha": __import__("hashlib").sha256(data).hexdigest()}}))
""")


def _write_on_small_disk(tmp_path: Path, size: int, frames: int) -> dict:
    small = tmp_path / "small"
    small.mkdir()
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(tests=str(TESTS)))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = f"mount -t tmpfs -o size={size} tmpfs '{small}' && exec '{sys.executable}' '{script}' '{small}' {frames}"
    r = subprocess.run(["unshare", "-rm", "sh", "-c", cmd], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture
def layer_size(tmp_path):
    if not _can_mount_tmpfs(tmp_path):
        pytest.skip("no tmpfs in a user namespace here (unshare -rm)")
    F, P = _poses()
    ref = write_usd_sequence(tmp_path / "ref" / "s.usdc", F, P, [f"f{i}" for i in range(len(P))])
    return ref.stat().st_size, __import__("hashlib").sha256(ref.read_bytes()).hexdigest()


def test_a_layer_is_written_on_a_disk_with_room_for_it_once(tmp_path, layer_size):
    size, sha = layer_size
    free = (size * 3 // 2) // 4096 * 4096               # 1.5 times the layer: a copy needed 2 times
    got = _write_on_small_disk(tmp_path, free, 150)
    assert got["error"] is None, got["error"]          # before: OutputError 'no space left on the device'
    assert got["left"] == ["s.usdc"]                   # the staging folder is gone
    assert (got["size"], got["sha"]) == (size, sha)    # the very bytes written on a big disk


def test_a_full_disk_is_a_usd_error_and_the_earlier_file_stays(tmp_path, layer_size):
    size, _ = layer_size
    got = _write_on_small_disk(tmp_path, (size // 2) // 4096 * 4096, 150)
    assert got["error"][0] == "UsdError", got["error"]    # before: pxr's Tf.ErrorException
    assert "s.usdc: USD could not write the layer (Error occurred writing file: No space left on device)" \
        in got["error"][1]
    assert got["left"] == ["s.usdc"] and got["kept"]      # nothing staged left; the earlier export intact


def test_the_staged_layer_is_renamed_into_place_not_copied(tmp_path, monkeypatch):
    """Everywhere (no tmpfs needed): the final file is the staged file itself (same inode), and no
    copy is made."""
    F, P = _poses(6)
    staged = {}
    real = usd.move_into_place

    def spy(written, path):
        staged["inode"] = os.stat(written).st_ino
        staged["bytes"] = Path(written).read_bytes()
        return real(written, path)

    def no_copy(*args, **kwargs):
        raise AssertionError("the layer was copied")

    monkeypatch.setattr(usd, "move_into_place", spy)
    monkeypatch.setattr(shutil, "copyfileobj", no_copy)
    monkeypatch.setattr(shutil, "copyfile", no_copy)
    path = write_usd_sequence(tmp_path / "s.usdc", F, P, [f"f{i}" for i in range(len(P))])
    assert os.stat(path).st_ino == staged["inode"]
    assert path.read_bytes() == staged["bytes"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.usdc"]
    mode = os.stat(path).st_mode & 0o777
    mask = os.umask(0)
    os.umask(mask)
    assert mode == 0o666 & ~mask


def test_a_folder_in_the_way_is_refused_naming_the_file(tmp_path):
    F, P = _poses(2)
    (tmp_path / "s.usdc").mkdir()
    with pytest.raises(OutputError, match=r"s\.usdc: is a folder; give a file name"):
        write_usd_sequence(tmp_path / "s.usdc", F, P, ["a", "b"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.usdc"]
