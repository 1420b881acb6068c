"""The user cache folder (dtviewer.core.cache_folder), read by every user of ``$DTVIEWER_CACHE``
the same way: ``~`` expanded, a relative value taken against the folder the process started in
(not the working directory of the moment), and made absolute in the environment, so a process
started from it in another working directory (a batch worker) reads the same folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dtviewer.core import cache_folder, ordering_cache

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def started_in(tmp_path, monkeypatch):
    """The process "started" in ``tmp_path/start`` and now works in ``tmp_path/elsewhere``."""
    start, elsewhere = tmp_path / "start", tmp_path / "elsewhere"
    start.mkdir()
    elsewhere.mkdir()
    monkeypatch.setattr(cache_folder, "START_DIR", str(start))
    monkeypatch.setattr(cache_folder, "_resolved", {})
    monkeypatch.chdir(elsewhere)
    monkeypatch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    return start


def test_a_relative_cache_is_taken_against_the_folder_the_process_started_in(started_in, monkeypatch):
    from dtviewer import demos

    monkeypatch.setenv("DTVIEWER_CACHE", "shared/cache")
    want = started_in / "shared" / "cache"
    assert ordering_cache.folder() == want / "orderings"
    assert demos.cache_dir("creature").parent == want / "demo"
    assert cache_folder.root() == want
    # made absolute in the environment the process's children inherit
    assert os.environ["DTVIEWER_CACHE"] == str(want)
    # and resolved once: a later change of the working directory changes nothing
    monkeypatch.chdir(started_in.parent)
    assert ordering_cache.folder() == want / "orderings"


def test_a_cache_starting_with_a_tilde_is_in_the_home(started_in, tmp_path, monkeypatch):
    from dtviewer import demos

    home = tmp_path / "home"
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("DTVIEWER_CACHE", "~/dtv-cache")
    assert demos.cache_dir("face").parent == home / "dtv-cache" / "demo"
    assert ordering_cache.folder() == home / "dtv-cache" / "orderings"
    assert cache_folder.root() == home / "dtv-cache"
    assert os.environ["DTVIEWER_CACHE"] == str(home / "dtv-cache")


def test_an_absolute_cache_is_kept_as_given(started_in, tmp_path, monkeypatch):
    monkeypatch.setenv("DTVIEWER_CACHE", str(tmp_path / "abs"))
    assert cache_folder.root() == tmp_path / "abs"
    assert os.environ["DTVIEWER_CACHE"] == str(tmp_path / "abs")
    assert cache_folder.resolve("a/b", start=tmp_path) == tmp_path / "a" / "b"
    assert cache_folder.resolve(str(tmp_path / "x"), start="/elsewhere") == tmp_path / "x"


def test_without_the_variable_the_demos_and_orderings_share_the_platforms_folder(started_in, tmp_path,
                                                                                    monkeypatch):
    from dtviewer import demos

    monkeypatch.delenv("DTVIEWER_CACHE")
    base = cache_folder.platform_root()
    assert ordering_cache.folder() == base / "orderings"
    assert demos.cache_dir("creature").parent == base / "demo"
    assert "DTVIEWER_CACHE" not in os.environ
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert cache_folder.root() == tmp_path / "xdg" / "dtviewer"
        monkeypatch.setenv("XDG_CACHE_HOME", "relative/xdg")       # ignored, as its specification says
        assert cache_folder.root() == Path.home() / ".cache" / "dtviewer"


_CHILD = """
import json, os, subprocess, sys
from dtviewer.cli import main
from dtviewer.core import ordering_cache
try:
    main(["--version"])                                # the command line resolves the variable first
except SystemExit:
    pass
os.chdir(sys.argv[1])                                  # then works elsewhere
worker = subprocess.run([sys.executable, "-c",         # a worker started there, in a third folder
    "from dtviewer.core import ordering_cache; print(ordering_cache.folder())"],
    cwd=sys.argv[2], capture_output=True, text=True, check=True).stdout.strip()
print(json.dumps({"here": str(ordering_cache.folder()), "env": os.environ["DTVIEWER_CACHE"], "worker": worker}))
"""


def test_a_worker_in_another_working_directory_uses_the_commands_cache(tmp_path):
    """The command starts in ``start`` with ``DTVIEWER_CACHE=cache``, moves to ``moved``, and starts
    a worker in ``worker``: all three read ``start/cache/orderings`` (each used its own working
    directory before)."""
    folders = {name: tmp_path / name for name in ("start", "moved", "worker")}
    for d in folders.values():
        d.mkdir()
    env = {**os.environ, "DTVIEWER_CACHE": "cache", "PYTHONPATH": str(ROOT)}
    env.pop("DTVIEWER_ORDERING_CACHE", None)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(folders["moved"]), str(folders["worker"])],
                         cwd=folders["start"], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    want = folders["start"] / "cache"
    assert got == {"here": str(want / "orderings"), "env": str(want), "worker": str(want / "orderings")}
