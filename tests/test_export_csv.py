"""CSV injection: weights.csv and fit-error.csv hold frame and blendshape names from files, and a
spreadsheet opens a cell that starts with =, +, -, @, a tab, CR or LF as a formula.  Such names are
written with a leading ' (OWASP's advice); the manifest and the GLB keep them exact, and
read_rig_csv gives them back exact.  Each test failed before the names were neutralized."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.meshio import write_obj

from meshes import bend_twist, cylinder

FRAMES = ['=HYPERLINK("http://evil.example/?d="&A1,"click")', "+1+1", "-2+3", "@SUM(A1)", "\tTAB",
          "\r=1", "'quoted", "'=also", "plain", "\n=lf", "mid\rdle, \"q\""]
SHAPES = ["=1+1", "@sum", "-jaw", "smile"]


def written(name: str) -> str:
    """What a cell holding ``name`` must read in the file (computed here, not by dtviewer)."""
    return "'" + name if name[0] in "=+-@\t\r\n'" else name


@pytest.fixture(scope="module")
def rig_export(tmp_path_factory):
    root = tmp_path_factory.mktemp("csv")
    V, F = cylinder(8, 6)
    write_obj(root / "ref.obj", V, F)
    np.savez(root / "poses.npz", vertices=np.stack([bend_twist(V, 0.05 * k, 0.03 * k) for k in range(1, len(FRAMES) + 1)]),
             names=np.asarray(FRAMES))
    rig = root / "shapes"
    rig.mkdir()
    for k, name in enumerate(SHAPES):
        write_obj(rig / f"{name}.obj", bend_twist(V, 0.4 * (k % 2 == 0) + 0.1 * k, 0.4 * (k % 2 == 1)), F)
    out = root / "out"
    assert main(["transfer", "--source", str(root / "ref.obj"), "--target", str(root / "ref.obj"),
                 "--poses", str(root / "poses.npz"), "--target-basis", str(rig), "--fit-error",
                 "--format", "glb", "-o", str(out), "-q", "--tikhonov", "1e-6"]) == 0
    return out


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


def test_formula_names_are_written_as_text_in_both_csvs(rig_export):
    weights = _rows(rig_export / "weights.csv")
    shapes = json.loads((rig_export / "manifest.json").read_text())["blendshapes"]
    assert sorted(shapes) == sorted(SHAPES)
    assert weights[0] == ["frame"] + [written(s) for s in shapes]
    assert [r[0] for r in weights[1:]] == [written(f) for f in FRAMES]
    fit = _rows(rig_export / "fit-error.csv")
    assert fit[0] == ["frame", "mean_pct", "max_pct"]
    assert [r[0] for r in fit[1:]] == [written(f) for f in FRAMES]
    for rows in (weights, fit):             # no cell a spreadsheet takes for a formula
        assert all(c[:1] not in ("=", "+", "-", "@", "\t", "\r", "\n") for c in rows[0] + [r[0] for r in rows[1:]])
        for r in rows[1:]:                  # the numbers stay numbers
            assert all(np.isfinite(float(x)) for x in r[1:])


def test_the_manifest_and_the_glb_keep_the_names_exact(rig_export):
    from dtviewer.core.export import read_glb

    manifest = json.loads((rig_export / "manifest.json").read_text())
    assert [f["name"] for f in manifest["frames"]] == FRAMES
    g = read_glb(rig_export / "sequence.glb")
    assert g.frame_names == FRAMES and sorted(g.target_names) == sorted(SHAPES)
    assert g.target_names == manifest["blendshapes"]


def test_read_rig_csv_gives_the_exact_names_and_values_back(rig_export):
    from dtviewer.core.export import read_glb
    from dtviewer.core.rig_export import read_rig_csv

    columns, frames, W = read_rig_csv(rig_export / "weights.csv")
    manifest = json.loads((rig_export / "manifest.json").read_text())
    assert columns == manifest["blendshapes"] and frames == FRAMES
    np.testing.assert_array_equal(W.astype(np.float32), read_glb(rig_export / "sequence.glb").weights)
    columns, frames, E = read_rig_csv(rig_export / "fit-error.csv")
    assert columns == ["mean_pct", "max_pct"] and frames == FRAMES and E.shape == (len(FRAMES), 2)


@pytest.mark.parametrize("name", FRAMES + SHAPES + ["", "'", "''", "a=b", " =x"])
def test_csv_text_and_csv_name_are_inverse(name):
    from dtviewer.core.rig_export import csv_name, csv_text

    assert csv_text(name) == (written(name) if name else name)
    assert csv_name(csv_text(name)) == name


def test_ordinary_names_keep_the_bytes_of_pythons_csv_writer():
    """The names that need nothing are written as before (csv.writer, lineterminator LF)."""
    import io

    from dtviewer.core.rig_export import weights_csv

    frames, shapes = ["walk 1", "walk,2", 'say "a"', "ünï"], ["jaw open", "smile_L"]
    W = np.array([[0.25, -1e-05], [1.0, 0.0], [1 / 3, 2.5], [-0.5, 7.0]])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["frame", *shapes])
    for name, row in zip(frames, W):
        w.writerow([name, *(f"{x:.9g}" for x in row)])
    assert weights_csv(frames, shapes, W) == buf.getvalue()
