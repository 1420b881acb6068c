"""Shared fixtures.

Real meshes are read in place from ``../shared/data/horse-camel`` (never
copied into the repository).  Tests that need them skip, with a reason, only
when the folder is absent *outside CI*; under ``CI=true`` a missing folder is
an error.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DTVIEWER_SHARED_DATA", ROOT.parent / "shared" / "data")) / "horse-camel"


def _need_shared() -> Path:
    if not (SHARED / "horse-reference.obj").exists():
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI must have the shared data at {SHARED}")
        pytest.skip(f"shared horse-camel data not found at {SHARED} (outside CI)")
    return SHARED


@pytest.fixture(scope="session", autouse=True)
def _user_cache_in_tmp(tmp_path_factory):
    """Every test (and every process it starts) keeps dtviewer's user cache (the fill-reducing
    orderings of dtviewer.core.ordering_cache, the demos) in a temporary folder, never the home's."""
    patch = pytest.MonkeyPatch()
    patch.setenv("DTVIEWER_CACHE", str(tmp_path_factory.mktemp("user-cache")))
    patch.delenv("DTVIEWER_ORDERING_CACHE", raising=False)
    yield
    patch.undo()


@pytest.fixture(scope="session")
def horse_camel_dir() -> Path:
    """Folder of the paper's horse/camel data."""
    return _need_shared()


@pytest.fixture(scope="session")
def horse(horse_camel_dir):
    from dtviewer.core.meshio import load_mesh

    return load_mesh(horse_camel_dir / "horse-reference.obj")


@pytest.fixture(scope="session")
def camel(horse_camel_dir):
    from dtviewer.core.meshio import load_mesh

    return load_mesh(horse_camel_dir / "camel-reference.obj")


@pytest.fixture(scope="session")
def horse_poses(horse_camel_dir, horse):
    from dtviewer.core.meshio import load_poses

    return load_poses(sorted(horse_camel_dir.glob("horse-[0-9]*.obj")), horse)


@pytest.fixture(scope="session")
def horse_camel_markers(horse_camel_dir, horse, camel):
    from dtviewer.core.markers import load_markers

    return load_markers(horse_camel_dir / "horse-camel.cons", horse.n_vertices, camel.n_vertices)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
