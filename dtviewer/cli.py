"""Command line: ``dtviewer <command> ...``.

Thin and headless: every command calls the same core functions as the GUI.
Bad input exits with code 2 and a one-line message naming the file and the
fix (never a traceback).  Each subcommand lives in :mod:`dtviewer.commands`
and registers itself through ``register(subparsers)``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from dtviewer import __version__

#: subcommand modules, in --help order; each defines register(subparsers)
COMMANDS = ("gui", "transfer", "correspond", "check", "batch")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dtviewer",
        description="Deformation transfer for triangle meshes (Sumner & Popovic 2004). "
                    "Without a command, opens the viewer on the built-in demo.")
    parser.add_argument("--version", action="version", version=f"dtviewer {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"dtviewer.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"dtviewer.commands.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from dtviewer.commands._common import InputError, report_error

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    # no command, or options only: they are the viewer's (`dtviewer --screenshot out.png`)
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version")):
        argv = ["gui", *argv]
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (InputError, ValueError, OSError) as exc:
        return report_error(exc)
    except KeyboardInterrupt:
        print("dtviewer: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
