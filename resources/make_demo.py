"""Regenerate the built-in demo files in resources/demo/<name>/.

    python resources/make_demo.py            # every demo
    python resources/make_demo.py creature   # one demo

The generators live in the package (dtviewer/demos/<name>.py) and are
deterministic, so the committed files equal a fresh run (tests/test_demos.py
checks it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))   # run from a checkout without installing

from dtviewer.demos import list_demos, resources_dir, scene_module  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"demos to build (default: all of {', '.join(list_demos())})")
    args = parser.parse_args(argv)
    for name in args.names or list_demos():
        paths = scene_module(name).build(resources_dir(name))
        total = sum(p.stat().st_size for p in paths.values())
        print(f"{name}: {total / 1024:.0f} KiB")
        for key, path in paths.items():
            shown = path.relative_to(HERE.parent) if path.is_relative_to(HERE.parent) else path
            print(f"  {key:8s} {shown}  {path.stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
