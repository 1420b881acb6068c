"""A batch pair whose map is computed from markers records that map and is checked against it: a rerun after the
map in ``OUTDIR/<character>/correspondences/`` was replaced (another valid map of the same meshes and
markers) redoes the pairs made with the old one.  Before, the key held the markers' hash only, so the
rerun said "reused" and skipped those pairs, whose outputs no longer followed from the map beside
them.  A map recomputed identically (its file deleted) keeps the pairs: the key is the map's pairs,
not the file's bytes."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np

from dtviewer.cli import main
from dtviewer.core.correspondence import load_correspondence
from dtviewer.core.meshio import load_mesh

import batchdata


def _batch(job, out) -> int:
    return main(["batch", str(job), "-o", str(out), "-q", "--workers", "1"])


def _status(out) -> dict:
    report = json.loads((Path(out) / "batch-report.json").read_text())
    return {(r["character"], r["clip"]): r["status"] for r in report["pairs"]}


def _fat_pairs(out) -> set:
    return {k for k in _status(out) if k[0] == "fat"}


def test_a_replaced_map_redoes_its_pairs_and_an_identical_one_keeps_them(tmp_path):
    lib = batchdata.write_library(tmp_path / "lib", frames=(2, 2, 2))
    out = tmp_path / "out"
    assert _batch(lib["job"], out) == 0
    fat = _fat_pairs(out)
    assert fat
    saved = out / "fat" / "correspondences" / "tube.npz"
    first = np.load(saved, allow_pickle=False)["pairs"]

    # deleted: computed again, the same map, so every pair is skipped
    saved.unlink()
    assert _batch(lib["job"], out) == 0
    assert np.array_equal(np.load(saved, allow_pickle=False)["pairs"], first)
    assert set(_status(out).values()) == {"skipped"}

    # replaced by another map of the same meshes and markers: fat's pairs are redone with it
    corr = load_correspondence(saved, load_mesh(lib["source"]), load_mesh(lib["targets"]["fat"]))
    other = tmp_path / "other.npz"
    dataclasses.replace(corr, pairs=corr.pairs[::2]).save(other)     # half the pairs: a valid, other map
    shutil.copy(other, saved)
    assert _batch(lib["job"], out) == 0
    status = _status(out)
    assert {k: v for k, v in status.items() if k in fat} == {k: "done" for k in fat}
    assert {v for k, v in status.items() if k not in fat} == {"skipped"}
    pair = out / "fat" / "bend"
    manifest = json.loads((pair / "manifest.json").read_text())
    ref = tmp_path / "ref"
    assert main(["transfer", "--source", str(lib["source"]), "--target", str(lib["targets"]["fat"]),
                 "--poses", str(lib["data"] / "bend"), "--correspondence", str(saved), "-o", str(ref),
                 "-q", "--normals"]) == 0
    meshes = [f for f in manifest["files"] if f.endswith(".obj")]
    assert meshes
    for f in meshes:
        assert (pair / f).read_bytes() == (ref / f).read_bytes(), f
    assert manifest["batch"]["map"]["path"] == "../correspondences/tube.npz"   # OUTDIR may move
    assert "map" not in manifest["batch"]["inputs"]        # the key stays the markers' (older pairs keep theirs)
