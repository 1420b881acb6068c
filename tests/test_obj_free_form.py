"""OBJ free-form geometry (curves and surfaces: ``cstype``, ``curv``, ``curv2``, ``surf``, ``parm``,
``trim``, ``hole``, ``vp``, ``deg``, ``bmat``, ``step``... lines) is passed over by the mesh readers,
which read polygons; no export carries it.  Before, it was dropped without a word; now every format,
OBJ too, says so in one line naming the file and the count, as ``l`` / ``p`` elements are."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dtviewer.cli import main
from dtviewer.core.export import export_sequence
from dtviewer.core.meshio import load_mesh
from dtviewer.core.progress import run
from test_obj_objects import cli_warnings

KEYWORDS = {"cstype", "curv", "curv2", "surf", "parm", "trim", "hole", "vp", "deg", "bmat", "step", "scrv", "sp",
            "end", "con", "ctech", "stech", "bsp", "bzp", "cdc", "cdp", "res"}

QUADS = ["f 1 2 4 3", "f 3 4 6 5", "f 5 6 8 7"]
GRID = [f"v {x} {y} 0" for y in range(4) for x in range(2)]

#: a B-spline curve and a trimmed surface as Maya / Rhino write them, among a polygon mesh
FREE_FORM = ["vp 0.5 0.5", "vp 1.0 0.0", "cstype bspline", "deg 3", "curv 0.0 1.0 1 2 3 4",
             "parm u 0 0 0 0 1 1 1 1", "end", "curv2 9 10", "parm u 0 1", "end", "cstype bezier", "deg 1 1",
             "surf 0.0 1.0 0.0 1.0 1 2 3 4", "parm u 0 1", "parm v 0 1", "trim 0 1 1", "end"]


def obj_text(free=FREE_FORM, *, continued=False) -> bytes:
    lines = GRID[:4] + free[:2] + GRID[4:] + ["usemtl surface_step"] + QUADS + free[2:]
    if continued:                         # a line continued on the next: the line-by-line reader
        lines[-3] = lines[-3].replace(" 1.0 ", " 1.0 \\\n")
    return ("\n".join(lines) + "\n").encode()


def count(text: bytes) -> tuple[int, int, list[str]]:
    """An independent count: (free-form statement lines, curve and surface elements, their keywords
    in order of first use)."""
    words = [line.split()[0] for line in text.decode().splitlines() if line.split()]
    found = [w for w in words if w in KEYWORDS]
    return len(found), sum(w in ("curv", "curv2", "surf") for w in found), list(dict.fromkeys(found))


def said(path, text: bytes) -> str:
    lines, elements, kinds = count(text)
    return (f"{path}: OBJ free-form curves and surfaces (cstype, curv, curv2, surf...) are not exported (its "
            f"{lines} free-form lines ({', '.join(kinds)}), {elements} curve or surface element"
            f"{'' if elements == 1 else 's'}, are passed over: dtviewer reads and writes polygonal faces (f) only; "
            "convert the curves and surfaces to a mesh and export the target again to keep them)")


def transfer_warnings(tmp_path, path, fmt, capsys):
    return cli_warnings(tmp_path, path, fmt, capsys, moved=(b"v 1 3 0", b"v 1.5 3 0"), about="free-form")


@pytest.mark.parametrize("fmt", ["obj", "ply", "npz", "glb", "usda"])
def test_every_format_says_in_one_line_that_the_curves_and_surfaces_are_not_exported(tmp_path, capsys, fmt):
    if fmt == "usda":
        pytest.importorskip("pxr")
    text = obj_text()
    path = tmp_path / "part.obj"
    path.write_bytes(text)
    assert count(text)[:2] == (17, 3)
    assert transfer_warnings(tmp_path, path, fmt, capsys) == [said(path, text)]


@pytest.mark.parametrize("continued", [False, True])
def test_both_readers_count_them_and_the_mesh_and_its_export_are_those_of_the_file_without(tmp_path, continued):
    """The vp lines are no vertices: the mesh, and the OBJ written of it, are the file's without
    the free-form lines, byte for byte."""
    text, plain = obj_text(continued=continued), obj_text(free=[])
    path, other = tmp_path / "part.obj", tmp_path / "plain.obj"
    path.write_bytes(text)
    other.write_bytes(plain)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, bare = load_mesh(path, validate=False), load_mesh(other, validate=False)
    assert np.array_equal(mesh.vertices, bare.vertices) and np.array_equal(mesh.faces, bare.faces)
    with pytest.warns(Warning) as record:
        mesh.surface.warn_unexported("obj")
    assert [str(w.message) for w in record] == [said(path, text)]
    for m, out in ((mesh, "a"), (bare, "b")):
        run(export_sequence(tmp_path / out, m.vertices[None], m.faces, ["p1"], "obj", surface=m.surface))
    assert (tmp_path / "a" / "p1.obj").read_bytes() == (tmp_path / "b" / "p1.obj").read_bytes()


def test_the_fast_reader_counts_parameter_vertices_alone(tmp_path):
    """A file whose only free-form lines are vp (read by the bulk reader) is said too."""
    text = obj_text(free=FREE_FORM[:2])
    path = tmp_path / "part.obj"
    path.write_bytes(text)
    from dtviewer.core import surface as attributes

    seen = []
    real = attributes._obj_free_form
    attributes._obj_free_form = lambda text, info=None: seen.append(bool(info)) or real(text, info)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh = load_mesh(path, validate=False)
    finally:
        attributes._obj_free_form = real
    assert seen == [True] and count(text)[:2] == (2, 0)       # the bulk reader's lines
    with pytest.warns(Warning) as record:
        mesh.surface.warn_unexported("glb")
    assert [str(w.message) for w in record if "free-form" in str(w.message)] == [said(path, text)]


def test_a_file_without_them_says_nothing(tmp_path, recwarn):
    """Names holding the keywords (a material surface_step), a comment naming them, smoothing
    groups (s) and lines that start like them (vt, vn) are no free-form geometry."""
    text = obj_text(free=[]).replace(b"usemtl", b"# cstype bspline\ns 1\nusemtl")
    path = tmp_path / "plain.obj"
    path.write_bytes(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = load_mesh(path, validate=False)
    assert mesh.surface is not None and not mesh.surface.lost
    assert not [w for w in recwarn if "free-form" in str(w.message)]
