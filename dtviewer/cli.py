"""Command line: ``dtviewer <command> ...``.

Thin and headless: every command calls the same core functions as the GUI.
One error path (:func:`dtviewer.core.errors.report`): bad input exits with
code 2 and a one-line message naming the file and the fix; any other
exception is an internal error, exit code 70, with one line naming the log
file that holds the traceback (never a traceback on screen).  Ctrl-C and
SIGTERM stop the work, remove temporary files and exit with 130 / 143.
Warnings are one ``dtviewer: warning: ...`` line each.  Each subcommand lives
in :mod:`dtviewer.commands` and registers itself through
``register(subparsers)``.
"""

from __future__ import annotations

import os
import signal
import sys


def _exit_quietly(signum, frame):  # pragma: no cover - timing dependent
    """Before :func:`main` runs and after it returned, an interrupt has nothing to clean up: exit
    with 130 / 143 and one line, never a traceback or a death by the signal."""
    try:
        os.write(2, b"dtviewer: terminated\n" if signum == signal.SIGTERM else b"dtviewer: interrupted\n")
    finally:
        os._exit(128 + signum)


def _headless_command(argv: list[str]) -> bool:
    """True when ``argv`` (without the program) runs a headless command, not the viewer."""
    return bool(argv) and argv[0] in COMMANDS and argv[0] != "gui"


#: subcommand modules, in --help order; each defines register(subparsers)
COMMANDS = ("gui", "transfer", "correspond", "check", "batch")


def _started_as_dtviewer() -> bool:
    """True when this process is the ``dtviewer`` program (not a test or script importing us, nor a
    batch worker: multiprocessing's child imports the program's main module with its arguments)."""
    mp = sys.modules.get("multiprocessing.process")
    if mp is not None and (getattr(mp.current_process(), "_inheriting", False) or mp.parent_process() is not None):
        return False   # a worker's signals are its pool's business: it would print a second line
    a0 = os.path.normpath(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    name = os.path.basename(a0)
    return name in ("dtviewer", "dtviewer.exe") or (
        name == "__main__.py" and os.path.basename(os.path.dirname(a0)) == "dtviewer")


# installed as soon as this module loads, so Ctrl-C (and, for the headless commands, SIGTERM)
# while the rest of the imports run is quiet too; main() puts them back in place when it returns
if _started_as_dtviewer():
    # SIG_IGN too: a program started in the background of a script (`dtviewer ... &`) inherits SIGINT
    # ignored, and main() takes it all the same: ignored until then, a Ctrl-C was lost (exit 0)
    if signal.getsignal(signal.SIGINT) in (signal.default_int_handler, signal.SIG_IGN):
        signal.signal(signal.SIGINT, _exit_quietly)
    if _headless_command(sys.argv[1:]) and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _exit_quietly)

import argparse  # noqa: E402
import importlib  # noqa: E402

from dtviewer import __version__  # noqa: E402


#: numpy submodules no headless command uses, which SciPy's array-API layer imports all the same (it
#: copies numpy's whole namespace when scipy.sparse loads): about 0.1 s of a command's start-up
_DEFERRED_NUMPY = ("numpy.f2py", "numpy.testing", "numpy.polynomial")


def defer_unused_numpy_modules() -> list[str]:
    """Make :data:`_DEFERRED_NUMPY` lazy modules (:class:`importlib.util.LazyLoader`): in place
    under their names, loaded at their first attribute access, so whatever does use them gets
    them whole.  Returns the names made lazy (none already imported)."""
    import importlib.util

    import numpy

    done = []
    for name in _DEFERRED_NUMPY:
        if name in sys.modules:
            continue
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is None or spec.loader is None:
            continue
        spec.loader = importlib.util.LazyLoader(spec.loader)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        setattr(numpy, name.rpartition(".")[2], module)   # what the import system sets on the parent
        done.append(name)
    return done


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser; ``only``: register that command alone (what :func:`main` runs,
    so the other commands' modules, and the core modules their options name, are not imported)."""
    parser = argparse.ArgumentParser(
        prog="dtviewer",
        description="Deformation transfer for triangle meshes (Sumner & Popovic 2004). "
                    "Without a command, opens the viewer on the built-in demo.",
        epilog="Exit codes: 0 done, 1 check: not comparable, 2 bad input (one line naming the file "
               "and the fix), 70 internal error (one line naming the log with the details), "
               "130 / 143 interrupted (Ctrl-C / SIGTERM).")
    parser.add_argument("--version", action="version", version=f"dtviewer {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in (only,) if only in COMMANDS else COMMANDS:
        try:
            module = importlib.import_module(f"dtviewer.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"dtviewer.commands.{name}":
                raise
            continue
        module.register(sub)
    return parser


class _Signals:
    """SIGINT and SIGTERM raise :class:`~dtviewer.core.errors.Interrupted` in the main thread, so
    ``finally`` blocks remove temporary files and staging folders; restored on exit."""

    def __init__(self, term: bool = True) -> None:
        self.term = term
        self.saved: dict[int, object] = {}
        self.first: float | None = None     # when the first signal came (None: none came)
        self.signum: int | None = None

    def handler(self, signum, frame):
        # no import here: a signal can arrive while a module is half imported (typing, say), and
        # importing in the handler then fails on it ("partially initialized module"): exit 70
        now = self._monotonic()
        if self.first is not None and now - self.first < 5.0:
            return        # already stopping: let the clean-up finish
        self.first, self.signum = now, signum
        self._interrupt(signum)   # raises Interrupted, or holds it until a lock/rename step has finished

    def __enter__(self) -> "_Signals":
        import threading
        import time

        from dtviewer.core.errors import interrupt

        self._monotonic, self._interrupt = time.monotonic, interrupt   # what the handler calls
        self._threading, self._sleep = threading, time.sleep
        if threading.current_thread() is not threading.main_thread():
            return self
        sigs = [signal.SIGINT] + ([signal.SIGTERM] if self.term else [])
        for s in sigs:
            self.saved[s] = signal.signal(s, self.handler)
        self._unraisable, sys.unraisablehook = sys.unraisablehook, self.unraisable
        return self

    def unraisable(self, info) -> None:
        """An interrupt raised where Python ignores exceptions (a weakref callback such as
        importlib's module-lock clean-up, a ``__del__``, a garbage-collector callback) would be
        printed with a traceback and lost: deliver the signal again, a moment later, so it lands
        in the program's own code. Other unraisable errors go to the previous hook."""
        exc = info.exc_value
        if not isinstance(exc, KeyboardInterrupt) or self.signum is None:
            return self._unraisable(info)
        signum, self.first = self.signum, None      # the next delivery counts as the first
        main = self._threading.main_thread().ident

        def again():
            self._sleep(0.01)                       # out of the callback first
            signal.pthread_kill(main, signum)

        self._threading.Thread(target=again, name="dtviewer-interrupt", daemon=True).start()

    def __exit__(self, *exc) -> None:
        # the program's quiet handlers stay until the interpreter is gone: a signal that arrives
        # while it shuts down (the work is finished) is still one line and 130 / 143
        for s, h in self.saved.items():
            signal.signal(s, h)
        if self.saved and sys.unraisablehook == self.unraisable:
            sys.unraisablehook = self._unraisable


class _Warnings:
    """Warnings as one ``dtviewer: warning: <message>`` line each (no source paths, no code lines);
    a repeated message is shown once."""

    def __init__(self) -> None:
        self.seen: set[str] = set()

    def show(self, message, category, filename, lineno, file=None, line=None):
        from dtviewer.core.errors import DtviewerWarning

        text = " ".join(str(message).split())
        if not issubclass(category, DtviewerWarning):
            if issubclass(category, RuntimeWarning) and "encountered" in text:
                text = f"numerical trouble ({text}); results are checked before anything is written"
            else:
                text = f"{category.__name__}: {text}"
        if text in self.seen:
            return
        self.seen.add(text)
        stream = file or sys.stderr
        if stream is not None:
            try:
                stream.write(f"dtviewer: warning: {text}\n")
            except (OSError, ValueError):
                pass

    def __enter__(self) -> "_Warnings":
        import warnings

        from dtviewer.core.errors import warning_filters

        self._catch = warnings.catch_warnings()
        self._catch.__enter__()
        warning_filters()            # the batch's tasks report theirs under the same filters
        warnings.showwarning = self.show
        return self

    def __exit__(self, *exc) -> None:
        self._catch.__exit__(*exc)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # a relative $DTVIEWER_CACHE resolved against the folder the command started in, and made
    # absolute in the environment its worker processes inherit
    from dtviewer.core import cache_folder

    cache_folder.root()
    # no command, or options only: they are the viewer's (`dtviewer --screenshot out.png`)
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version")):
        argv = ["gui", *argv]
    # the viewer keeps Qt's own SIGTERM handling; the headless commands clean up on SIGTERM
    try:
        with _Signals(term=argv[0] != "gui") as signals:
            code = _run(argv, signals)
    except KeyboardInterrupt as exc:     # came as the command returned, before its handlers left
        code = _interrupted(exc)
    return _leave(argv, code)


def _run(argv: list[str], signals: _Signals) -> int:
    """The command's exit code: its own, or the error path's (2 / 70), or an interrupt's."""
    try:
        with _Warnings():
            if _headless_command(argv):
                defer_unused_numpy_modules()
                if _started_as_dtviewer():   # Ctrl-C acts during long C calls too
                    from dtviewer.commands import _calls

                    _calls.enable()
            parser = build_parser(argv[0])
            args = parser.parse_args(argv)
            code = int(args.func(args) or 0)
            _flush_stdout()
            return code
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    except SystemExit:
        raise
    except BrokenPipeError:       # the reader of our output went away (`dtviewer ... | head`)
        _stdout_to_devnull()      # no error at exit
        return 141                # 128 + SIGPIPE, as a program killed by it
    except BaseException as exc:  # noqa: BLE001 - the one error path
        interrupt = _interrupt_behind(exc)
        if interrupt is not None:    # e.g. Ctrl-C inside numpy's import becomes an ImportError
            return _interrupted(interrupt)
        if signals.signum is not None:
            # a signal came and C code turned it into another error, without a trace of it
            # (seen: Ctrl-C in numpy's import gave "PyCapsule_Import could not import module")
            from dtviewer.core.errors import Interrupted

            return _interrupted(Interrupted(signals.signum))
        from dtviewer.commands._common import report_error

        return report_error(exc, context=argv[0])


def _flush_stdout() -> None:
    """Write out what the command left in the standard output's buffer (into a file or a pipe it is
    block-buffered: a command's last lines are still there) while an error can still be said: the
    program ends with ``os._exit`` (:func:`_leave`), whose own flush can only be silent. A reader
    gone is a BrokenPipeError (the caller's 141); another failure (a full disk) is an error naming
    the standard output, not exit 0 with the lines lost."""
    if sys.stdout is None:
        return
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        from dtviewer.core.errors import DtviewerError, os_error_message

        _stdout_to_devnull()     # what is left can never be written: the exit must not try again (120)
        raise DtviewerError(os_error_message(exc, "the standard output")) from None


def _stdout_to_devnull() -> None:
    """Point the standard output's descriptor at /dev/null (its reader is gone, or it cannot be
    written), so that nothing tries to write what is left in its buffer again."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def _interrupted(exc: KeyboardInterrupt) -> int:
    """Print the interrupt's line; its exit code."""
    code = getattr(exc, "exit_code", 130)
    print("dtviewer: terminated" if code == 143 else "dtviewer: interrupted", file=sys.stderr)
    return code


def _leave(argv: list[str], code: int) -> int:
    """Once a headless command has finished (its outputs written or its clean-up run, its lines
    printed), the program ends at once with ``code``, without the interpreter's finalization:
    - with native threads still in flight (an export's writer threads, BLAS / CHOLMOD's pools in
      the work process forked by :mod:`dtviewer.commands._calls`), finalization crashed about 1
      interrupted run in 10 of ``transfer --markers`` (segmentation fault, exit 139);
    - finalization sets SIGINT / SIGTERM back to their default, and tearing down the loaded
      libraries takes a while (about 0.3 s with USD's): a Ctrl-C there killed a finished
      ``transfer`` by the signal (exit 130 without its line, though every file was written).
    The batch keeps the normal exit (its pool and the multiprocessing resource tracker finish at
    exit); a caller of :func:`main` gets ``code``."""
    if not _started_as_dtviewer() or not _headless_command(argv) or argv[0] == "batch":
        return code
    import contextlib

    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C / SIGTERM an exception was raised while handling, if any (its cause or context)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
