"""The classes of bug of the hardening review made impossible, not patched one case at a time.

- **Names**: any text taken from a file becomes one plain path component through one function
  (:func:`dtviewer.core.names.safe_name`, property-tested here), and names that only travel as data
  (GLB node and mesh names, marker names) never name an output.
- **Writes**: every file dtviewer writes goes through :mod:`dtviewer.core.atomic` (a temporary file
  and a rename), and every JSON through :func:`dtviewer.core.atomic.json_text`, which refuses NaN
  and inf as the array writers do: checked on the source itself, so a new writer cannot bypass them.
"""

from __future__ import annotations

import ast
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dtviewer.cli import main
from dtviewer.core.atomic import OutputError, StagedOutput, is_plain_name, json_text
from dtviewer.core.markers import Markers, load_markers
from dtviewer.core.meshio import Mesh, load_mesh, write_obj
from dtviewer.core.names import MAX_BYTES, MAX_LENGTH, UnsafeNameError, safe_name, unique_names
from dtviewer.core.transfer import Transfer
from meshes import bend_twist, cylinder

PACKAGE = Path(__file__).resolve().parents[1] / "dtviewer"
PROPERTY = settings(max_examples=int(os.environ.get("DTVIEWER_FUZZ_EXAMPLES", "300")), deadline=None,
                    database=None)
#: text as hostile as a file can hold: separators, dots, controls, any unicode, long runs
HOSTILE = st.text(st.one_of(st.sampled_from(list("/\\.:\0\n\t -_~*?<>|\"'")), st.characters()), max_size=300)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------------------
# names


def assert_one_plain_component(name: str) -> None:
    assert is_plain_name(name) and 0 < len(name) <= MAX_LENGTH, name
    assert len(name.encode("utf-8", "surrogatepass")) <= MAX_BYTES, name
    assert name not in (".", "..") and "/" not in name and "\\" not in name and "\0" not in name
    assert (Path("out") / name).parent == Path("out") and os.path.normpath(f"out/{name}") == f"out/{name}"


@PROPERTY
@given(HOSTILE)
def test_safe_name_of_any_text_is_one_plain_component(text):
    s = safe_name(text)
    assert_one_plain_component(s)
    assert safe_name(s) == s                                     # idempotent: a safe name is kept
    try:
        strict = safe_name(text, fallback=None)
    except UnsafeNameError as exc:
        assert "rename" in str(exc)
    else:
        assert strict == s


@PROPERTY
@given(st.lists(HOSTILE, max_size=12))
def test_unique_names_of_any_texts_are_distinct_plain_and_deterministic(texts):
    out = unique_names(texts)
    assert len(out) == len(texts) and out == unique_names(texts)
    assert len({o.casefold() for o in out}) == len(out)         # distinct on case-insensitive disks too
    for o in out:   # a -N counter may go past the bounds by its few characters
        assert is_plain_name(o) and len(o.encode("utf-8", "surrogatepass")) <= MAX_BYTES + 8, o
    assert unique_names(out) == out                               # names already unique and safe are kept


def test_a_long_name_of_four_byte_letters_stays_within_a_file_names_bytes(tmp_path):
    """80 characters of a letter that takes 4 bytes in UTF-8 (CJK Extension B) were 293 bytes: the
    export of a frame so named failed with 'the name is too long' (a path component holds 255)."""
    name = "\U00020000" * 300
    s = safe_name(name)
    assert_one_plain_component(s)
    assert s.startswith("\U00020000") and s != safe_name(name[:-1] + "a")
    frames = np.stack([cylinder(6, 3)[0]] * 2)
    from dtviewer.core.export import export_sequence
    from dtviewer.core.progress import run

    paths = run(export_sequence(tmp_path / "out", frames, cylinder(6, 3)[1], [name, name], "obj"))
    assert len({p.name for p in paths}) == 2 and all(p.exists() for p in paths)


def test_staged_output_refuses_any_name_that_is_not_plain(tmp_path):
    for bad in ("../x", "/abs", "a/b", ".hidden", "", "a\0b", "a\\b"):
        with pytest.raises(OutputError, match="plain file name"):
            StagedOutput(tmp_path / "out", [bad]).__enter__()
        with StagedOutput(tmp_path / "out") as out:
            with pytest.raises(OutputError, match="plain file name"):
                out.path(bad)
    assert not (tmp_path / "out").exists()           # made for the last one and removed: nothing committed


@pytest.fixture
def scene(tmp_path, monkeypatch):
    monkeypatch.setenv("DTVIEWER_STATE_DIR", str(tmp_path / "state"))
    V, F = cylinder(12, 8)
    write_obj(tmp_path / "src.obj", V, F)
    write_obj(tmp_path / "tgt.obj", V * [1.0, 1.5, 1.5], F)
    return tmp_path


def test_glb_node_and_mesh_names_never_name_an_output(scene, capsys):
    """Pose files in GLB whose scene nodes and meshes are named like paths: the frames are named
    after the files, the outputs stay in the output folder; a GLB export keeps hostile frame names
    only as data (``mesh.extras.targetNames``)."""
    import trimesh

    V, F = cylinder(12, 8)
    hostile = ["../../escaped", str(scene / "victim" / "abs"), "sub/dir/x"]
    poses = [bend_twist(V, 0.2 * (k + 1), 0.1) for k in range(len(hostile))]
    (scene / "poses").mkdir()
    for k, (name, X) in enumerate(zip(hostile, poses), start=1):
        sc = trimesh.Scene()
        sc.add_geometry(trimesh.Trimesh(X, F, process=False), geom_name=name, node_name=name)
        sc.export(scene / "poses" / f"walk-{k}.glb")
    before = tree(scene)
    code = main([str(a) for a in ("transfer", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                                  "--poses", scene / "poses", "-o", scene / "out", "-q")])
    assert code == 0, capsys.readouterr().err
    after = tree(scene)
    changed = sorted(k for k in after if before.get(k) != after[k])
    assert changed == ["out/manifest.json", "out/walk-1.obj", "out/walk-2.obj", "out/walk-3.obj"], changed
    assert not (scene / "victim").exists() and not (scene.parent / "escaped").exists()
    src, tgt = load_mesh(scene / "src.obj"), load_mesh(scene / "tgt.obj")
    for k, X in enumerate(poses, start=1):
        expected = Transfer(tgt, None, source=src).pose(X)
        np.testing.assert_allclose(load_mesh(scene / "out" / f"walk-{k}.obj").vertices, expected, atol=1e-5)
    # a GLB export of frames named like paths (from an .npz): one sequence.glb, the names as data
    np.savez(scene / "named.npz", vertices=np.stack(poses), names=np.array(hostile))
    code = main([str(a) for a in ("transfer", "--source", scene / "src.obj", "--target", scene / "tgt.obj",
                                  "--poses", scene / "named.npz", "-o", scene / "glb", "--format", "glb", "-q")])
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in (scene / "glb").iterdir()) == ["manifest.json", "sequence.glb"]
    glb = (scene / "glb" / "sequence.glb").read_bytes()
    length = int.from_bytes(glb[12:16], "little")
    doc = json.loads(glb[20:20 + length])
    assert doc["meshes"][0]["extras"]["targetNames"] == hostile
    assert not (scene / "victim").exists() and not (scene.parent / "escaped").exists()


def test_marker_names_from_a_file_are_data_never_paths(scene, capsys):
    """Marker names like paths, read from a markers file and exported with a sequence (the one
    export path of the command line, the viewer and the batch): only the planned files are written,
    and the names come back verbatim."""
    from dtviewer.core.progress import run
    from dtviewer.core.transfer_export import export_transfer_iter

    src, tgt = load_mesh(scene / "src.obj"), load_mesh(scene / "tgt.obj")
    hostile = ["../../escaped", "/etc/passwd", "a\\b", "con", "sub/dir/x", "\u202e\u0000tricky"]
    idx = [0, 7, 30, 55, 80, src.n_vertices - 1]
    (scene / "m.json").write_text(json.dumps({"format": "dtviewer-markers", "version": 1, "markers": [
        {"source": i, "target": i, "name": n} for i, n in zip(idx, hostile)]}))
    markers = load_markers(scene / "m.json", src.n_vertices, tgt.n_vertices)
    assert markers.names == hostile
    V, F = cylinder(12, 8)
    poses = np.stack([bend_twist(V, 0.3, 0.1), bend_twist(V, 0.6, 0.2)])
    out = scene / "export"
    before = tree(scene)
    run(export_transfer_iter(out, tgt, poses, ["a", "b"], transfer=Transfer(tgt, None, source=src),
                             markers=markers, source=src.path, target_path=tgt.path))
    after = tree(scene)
    changed = sorted(k for k in after if before.get(k) != after[k])
    assert changed == ["export/a.obj", "export/b.obj", "export/manifest.json", "export/markers.cons",
                       "export/markers.json"], changed
    assert load_markers(out / "markers.json").names == hostile
    np.testing.assert_array_equal(load_markers(out / "markers.cons").pairs, markers.pairs)


# ---------------------------------------------------------------------------
# writes: every file through dtviewer.core.atomic, every JSON through json_text

#: (module, function) allowed to write outside dtviewer.core.atomic, and why
RAW_WRITES_ALLOWED = {
    ("core/errors.py", "append_log"): "the internal-error log is appended to, never replaced",
    ("cli.py", "_stdout_to_devnull"): "standard output pointed at /dev/null after the reader of a pipe left "
                                      "or a write to it failed",
    ("core/meshio.py", "_read_regular"): "reading: os.open O_RDONLY | O_NONBLOCK, checked by fstat",
    ("core/looks.py", "_read"): "reading a texture image: os.open O_RDONLY | O_NONBLOCK, checked by fstat",
    ("core/ordering_cache.py", "_open_regular"): "reading a kept ordering: os.open O_RDONLY | O_NONBLOCK, checked by fstat",
}
#: (module, function) allowed to call json.dump(s) directly: they make no file
JSON_ALLOWED = {
    ("core/batch.py", "_solver"): "a cache key, hashed",
    ("core/batch.py", "pair_key"): "a cache key, hashed",
    ("core/markers.py", "read_json"): "reading: a non-string marker name shown as text",
    ("app/state.py", "solve_settings_key"): "a fingerprint key, compared, never written",
}
_WRITE_METHODS = {"write_text", "write_bytes", "tofile"}
_NUMPY_SAVES = {"save", "savez", "savez_compressed", "savetxt"}


def _calls(tree: ast.AST):
    """(enclosing function name, call node) for every call of a module."""
    def walk(node, fn):
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else fn
            if isinstance(child, ast.Call):
                yield fn, child
            yield from walk(child, name)
    yield from walk(tree, "<module>")


def _open_mode(call: ast.Call) -> str | None:
    mode = call.args[1] if len(call.args) > 1 else next((k.value for k in call.keywords if k.arg == "mode"), None)
    if isinstance(mode, ast.Constant) and isinstance(mode.value, str):
        return mode.value
    return None if mode is None else "?"


def _writers():
    found = {"raw": set(), "json": set()}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = str(path.relative_to(PACKAGE))
        if rel == "core/atomic.py":
            continue
        for fn, call in _calls(ast.parse(path.read_text(encoding="utf-8"))):
            f = call.func
            where = (rel, fn)
            if isinstance(f, ast.Name) and f.id == "open":
                mode = _open_mode(call)
                if mode is not None and set(mode) & set("wax+?"):
                    found["raw"].add(where)
            elif isinstance(f, ast.Attribute):
                owner = f.value.id if isinstance(f.value, ast.Name) else None
                if f.attr in _WRITE_METHODS or (owner in ("np", "numpy") and f.attr in _NUMPY_SAVES):
                    found["raw"].add(where)
                elif owner in ("io", "os", "codecs") and f.attr in ("open", "fdopen"):
                    found["raw"].add(where)
                elif owner == "json" and f.attr in ("dump", "dumps"):
                    found["json"].add(where)
    return found


def test_every_file_write_goes_through_the_atomic_module():
    found = _writers()
    assert found["raw"] == set(RAW_WRITES_ALLOWED), (
        "files written outside dtviewer.core.atomic (use atomic_write, atomic_write_bytes, atomic_save_npz "
        f"or atomic_write_json): {sorted(found['raw'] - set(RAW_WRITES_ALLOWED))}; allowed but gone: "
        f"{sorted(set(RAW_WRITES_ALLOWED) - found['raw'])}")


def test_every_json_is_made_by_json_text():
    found = _writers()
    assert found["json"] == set(JSON_ALLOWED), (
        "JSON made without dtviewer.core.atomic.json_text (which refuses NaN and inf): "
        f"{sorted(found['json'] - set(JSON_ALLOWED))}; allowed but gone: {sorted(set(JSON_ALLOWED) - found['json'])}")


def test_the_source_scan_sees_a_bypass(tmp_path):
    """The scan is not blind: each way of bypassing the atomic writers is found."""
    code = ("import json, numpy as np\nfrom pathlib import Path\n"
            "def a(p):\n    open(p, 'w').write('x')\n"
            "def b(p):\n    Path(p).write_text('x')\n"
            "def c(p, x):\n    np.save(p, x)\n"
            "def d(p, x):\n    json.dump(x, open(p, 'rb'))\n"
            "def e(p):\n    open(p).read()\n")
    calls = list(_calls(ast.parse(code)))
    raw = {fn for fn, c in calls if (isinstance(c.func, ast.Name) and c.func.id == "open"
                                     and set(_open_mode(c) or "") & set("wax+?"))
           or (isinstance(c.func, ast.Attribute) and (c.func.attr in _WRITE_METHODS or c.func.attr in _NUMPY_SAVES))}
    js = {fn for fn, c in calls if isinstance(c.func, ast.Attribute) and c.func.attr in ("dump", "dumps")}
    assert raw == {"a", "b", "c"} and js == {"d"}


def test_json_text_refuses_nan_and_inf_naming_the_entry():
    assert json.loads(json_text({"a": [1, 2.5, np.float32(3)], "b": np.arange(3)}, "x.json")) == \
        {"a": [1, 2.5, 3.0], "b": [0, 1, 2]}
    for value, entry in (({"fps": float("nan")}, "'fps'"), ({"r": {"p95": np.float64("inf")}}, "'r'['p95']"),
                         ([1, [2, float("-inf")]], "the value[1][1]"), ({"a": np.array([0.0, np.nan])}, "'a'")):
        with pytest.raises(OutputError, match=r"x\.json: .*NaN or inf.*nothing was written") as info:
            json_text(value, "x.json")
        assert entry in str(info.value), (entry, str(info.value))


def test_a_correspondence_with_nan_in_its_report_is_not_written(tmp_path):
    """Before: saved with exit 0, and then its own reader refused the file ('report' is not JSON)."""
    from dtviewer.core.correspondence import correspond

    V, F = cylinder(12, 8)
    m = Mesh(V, F)
    idx = np.array([0, 7, 30, 55, 80, len(V) - 1])
    corr = correspond(m, m, Markers(np.stack([idx, idx], 1)))
    corr.report["p95_distance_pct"] = float("nan")
    with pytest.raises(OutputError, match=r"c\.npz: 'report': 'p95_distance_pct' is NaN"):
        corr.save(tmp_path / "c.npz")
    assert list(tmp_path.iterdir()) == []


def test_a_manifest_with_nan_is_not_written_and_the_previous_export_stays(tmp_path):
    from dtviewer.core.export import write_manifest

    with StagedOutput(tmp_path / "out", ["a.txt"]) as out:
        out.path("a.txt").write_text("first")
        out.commit({"format": "test", "n": 1})
    first = tree(tmp_path / "out")
    with pytest.raises(OutputError, match=r"manifest\.json: 'fit' is NaN"):
        with StagedOutput(tmp_path / "out", ["a.txt"], force=True) as out:
            out.path("a.txt").write_text("second")
            out.commit({"format": "test", "fit": float("nan")})
    assert tree(tmp_path / "out") == first
    with pytest.raises(OutputError, match=r"'fit_error' is NaN"):
        write_manifest(tmp_path / "other", [tmp_path / "other" / "a.obj"], ["a"], source="s", target="t",
                       extra={"fit_error": np.float32("nan")})
    assert not (tmp_path / "other" / "manifest.json").exists()
