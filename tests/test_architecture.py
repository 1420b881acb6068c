"""The core stays pure: importing it never imports Qt, VTK or pyvista."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import dtviewer.core


GUI_PACKAGES = ("PySide6", "pyvista", "pyvistaqt", "vtk", "vtkmodules")


def gui_modules_loaded_by(code: str) -> str:
    """Run ``code`` in a fresh interpreter; the GUI modules (and dtviewer.app) it imported."""
    probe = (code + "\nimport sys\nprint(','.join(sorted(k for k in sys.modules if k.split('.')[0] in "
             f"{GUI_PACKAGES!r} or k.startswith('dtviewer.app'))))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


#: core modules that import an optional extra at module level, and that extra's package
NEEDS_EXTRA = {"dtviewer.core._kernels": "numba"}


def test_core_imports_no_gui_modules():
    import importlib.util

    modules = [f"dtviewer.core.{m.name}" for m in pkgutil.iter_modules(dtviewer.core.__path__)]
    assert "dtviewer.core.transfer" in modules
    modules = [m for m in modules if importlib.util.find_spec(NEEDS_EXTRA.get(m, "numpy")) is not None]
    assert gui_modules_loaded_by("".join(f"import {m}\n" for m in modules)) == ""


def test_headless_cli_imports_no_gui_modules():
    assert gui_modules_loaded_by("from dtviewer.cli import build_parser\nbuild_parser()") == ""


def test_import_linter_contracts_hold():
    import shutil
    from pathlib import Path

    exe = Path(sys.executable).with_name("lint-imports")
    exe = str(exe) if exe.exists() else shutil.which("lint-imports")
    assert exe, "import-linter is part of the test extra"
    out = subprocess.run([exe], capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stdout + out.stderr


def test_the_viewers_models_import_no_gui_modules():
    """The viewer's plain state (what its widgets are tested from) needs no Qt or VTK."""
    models = ("state", "reading", "stamps", "project", "autosave", "colors", "playback", "session", "actions",
              "rig_session")
    loaded = gui_modules_loaded_by("".join(f"import dtviewer.app.{m}\n" for m in models))
    assert {m for m in loaded.split(",") if m} == {"dtviewer.app"} | {f"dtviewer.app.{m}" for m in models}


def test_every_error_class_is_the_one_user_facing_error():
    """Each module's error class derives from DtviewerError (a ValueError), so one handler
    turns any of them into the one-line message."""
    import importlib
    import inspect

    from dtviewer.core.errors import DtviewerError

    names = ["dtviewer.core.meshio", "dtviewer.core.markers", "dtviewer.core.check",
             "dtviewer.core.correspondence", "dtviewer.core.transfer", "dtviewer.core.export",
             "dtviewer.core.subspace", "dtviewer.app.project", "dtviewer.app.state",
             "dtviewer.demos", "dtviewer.commands._common"]
    found = []
    for name in names:
        module = importlib.import_module(name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == module.__name__ and issubclass(cls, Exception) \
                    and not issubclass(cls, Warning):
                assert issubclass(cls, DtviewerError), f"{name}.{cls.__name__} must derive from DtviewerError"
                found.append(cls)
    assert len(found) >= len(names)


PANELS = ("markers_panel", "correspondence_panel", "neutral_panel", "pins", "timeline", "export_dialog",
          "rig_panel", "weight_curves", "scene")
#: the window's own parts (mixed into it): they may use the window, never import its module
WINDOW_PARTS = ("handlers", "layout")


def test_panels_never_import_or_call_the_window():
    """Panels talk to the document model and emit signals; the window wires them."""
    import ast
    from pathlib import Path

    app = Path(dtviewer.__file__).parent / "app"
    for name in PANELS:
        tree = ast.parse((app / f"{name}.py").read_text())
        imported = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
            {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not any("main_window" in m for m in imported), name
        attrs = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        assert "window" not in attrs, f"{name} reaches for a window"
    for name in WINDOW_PARTS:
        tree = ast.parse((app / f"{name}.py").read_text())
        imported = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not any("main_window" in m for m in imported), name
    loaded = gui_modules_loaded_by("".join(f"import dtviewer.app.{m}\n" for m in PANELS + WINDOW_PARTS))
    assert "dtviewer.app.main_window" not in loaded.split(",")


def test_the_main_window_is_a_thin_assembly():
    """main_window.py assembles and wires the parts; handlers, layout, session, files, screenshots,
    camera linking and the colouring policy live in their own modules."""
    from pathlib import Path

    app = Path(dtviewer.__file__).parent / "app"
    lines = (app / "main_window.py").read_text().count("\n")
    assert lines < 400, f"main_window.py has {lines} lines"
    from dtviewer.app import colors, files, layout, screenshot, session, views

    assert callable(colors.coloring) and callable(files.ask) and callable(screenshot.save_screenshot)
    assert hasattr(views, "CameraLink") and callable(session.load_reference) and layout.DOCKS


def test_the_document_model_session_and_actions_table_need_no_qt():
    loaded = gui_modules_loaded_by("import dtviewer.app.session, dtviewer.app.actions\n"
                                   "from dtviewer.app.actions import key_table, guide_text\nkey_table(); guide_text()")
    assert not [m for m in loaded.split(",") if m.split(".")[0] in GUI_PACKAGES]


def test_the_readme_key_table_is_the_actions_table():
    from pathlib import Path

    from dtviewer.app import actions

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert actions.key_table() in readme
    assert actions.unlisted_shortcuts() == []
    shortcuts = [a.shortcut for a in actions.ACTIONS if a.shortcut]
    assert len(shortcuts) == len(set(shortcuts)), "a shortcut is bound twice"
    guide = actions.guide_text()
    assert all(a.shortcut.split("+")[-1] in guide for a in actions.ACTIONS if a.shortcut)


def _package_imports() -> dict[str, set[str]]:
    """Every module of the dtviewer package (``dtviewer.core.meshio``, packages by their name) and
    the package's modules it imports anywhere in its code (imports inside functions count)."""
    import ast
    from pathlib import Path

    import dtviewer

    root = Path(dtviewer.__file__).parent
    modules = {}
    for f in root.rglob("*.py"):
        parts = ("dtviewer",) + f.relative_to(root).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    uses: dict[str, set[str]] = {}
    for mod, f in modules.items():
        package = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {resolve(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                found |= {resolve(f"{base}.{a.name}") for a in node.names} | {resolve(base)}
        uses[mod] = {m for m in found if m} - {mod}
    return uses


def test_no_two_modules_import_each_other_round_a_circle():
    """The package's modules import one another one way: no circle of imports, counting those
    inside functions (a lazy import only hides a circle).  Circles there were: app.errors <-> app.worker,
    core.subspace <-> core.rig_export, app.proxy <-> app.views, commands._subspace <-> commands.transfer,
    core.export <-> core.usd, core.meshio <-> core.surface, app.project <-> app.session.  A package's
    ``__init__`` importing its own modules is no circle of theirs."""
    uses = _package_imports()
    # a module that imports its package's __init__ (for a name it re-exports) is not in a circle with it
    for mod in uses:
        uses[mod] = {m for m in uses[mod] if not mod.startswith(m + ".")}
    index, low, stack, on, circles = {}, {}, [], set(), []

    def visit(v: str) -> None:                     # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in uses.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                circles.append(sorted(group))

    for v in sorted(uses):
        if v not in index:
            visit(v)
    assert circles == [], f"modules in an import circle: {circles}"
