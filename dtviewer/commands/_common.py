"""Shared CLI plumbing: error reporting, progress bars, JSON output."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from dtviewer.core.atomic import json_text
from dtviewer.core.progress import Progress, Work
from dtviewer.core.errors import DtviewerError, report

from . import _calls


class InputError(DtviewerError):
    """Bad command-line input: exit code 2 with this message."""


def output_argument(text: str) -> Path | None:
    """The ``type`` of ``-o/--output``: the path; None for the empty string, which ``Path`` makes
    ``.`` (a run would write into the current folder): :func:`require_output` refuses it."""
    return Path(text) if text else None


def recorded(path):
    """An input's path as a manifest records it: absolute (a manifest is read from elsewhere than the
    folder the command ran in, which it does not record; a path relative to that named no file from
    the output folder), not resolved (the links the user named are kept); None stays None.  A ``..``
    after a link is kept: ``link/../x`` is ``x`` beside the link's target, which the system opens, not
    ``x`` beside the link (``os.path.abspath`` drops both, naming another file)."""
    import os

    if path is None:
        return None
    full = os.path.join(os.getcwd(), os.fspath(path))
    if os.name == "nt":   # pragma: no cover
        return os.path.abspath(full)
    parts: list[str] = []
    for part in full.split("/"):
        if part in ("", "."):
            continue
        if part == ".." and parts and parts[-1] != ".." and not os.path.islink("/" + "/".join(parts)):
            parts.pop()
        else:
            parts.append(part)
    return "/" + "/".join(parts)


def require_output(args, what: str = "an output folder") -> Path:
    """``args.output``, or :class:`InputError` for an empty ``-o``."""
    if args.output is None:
        raise InputError(f"-o/--output is empty; give {what} (-o . for the current folder)")
    return args.output


def report_error(exc: BaseException, context: str | None = None) -> int:
    """Print ``dtviewer: error: <one line>`` to stderr and return the exit code: 2 for bad input,
    70 for an internal error (its traceback goes to a log file the line names)."""
    rep = report(exc, context)
    print(f"dtviewer: error: {rep.message}", file=sys.stderr)
    return rep.exit_code


class ProgressBar:
    """A one-line progress bar on stderr (silent when ``enabled`` is False).

    On a terminal the line is redrawn in place; into a file or a CI log (not a tty) a line is
    written only at each quarter and at the end, so logs stay readable.
    """

    def __init__(self, label: str, enabled: bool = True, width: int = 28) -> None:
        self.label = label
        self.enabled = enabled and sys.stderr is not None
        self.width = width
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._shown = False
        self._tty = bool(self.enabled and getattr(sys.stderr, "isatty", lambda: False)())
        self._quarter = -1

    def update(self, p: Progress) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not self._tty:
            quarter = int(4 * p.fraction) if p.total else 0
            if quarter == self._quarter and not (p.total and p.done >= p.total):
                return
            self._quarter = quarter
        elif p.total and p.done < p.total and now - self._last < 0.05:
            return
        self._last = now
        frac = p.fraction if p.total else 0.0
        fill = int(round(frac * self.width))
        bar = "#" * fill + "-" * (self.width - fill)
        count = f"{p.done}/{p.total}" if p.total else str(p.done)
        msg = f"{self.label} [{bar}] {count} {p.message[:40]:<40} {now - self.t0:6.1f}s"
        sys.stderr.write("\r" + msg if self._tty else msg.rstrip() + "\n")
        sys.stderr.flush()
        self._shown = True

    def close(self) -> None:
        if self.enabled and self._shown and self._tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


def drive(work: Work, label: str, enabled: bool = True, on_item=None):
    """Run a progress generator with a bar; return its result."""
    bar = ProgressBar(label, enabled)
    try:
        item = None
        while True:
            try:
                item = _next(work, item)
            except StopIteration as stop:
                return stop.value
            bar.update(item)
            if on_item is not None:
                on_item(item)
    finally:
        _close(work)
        bar.close()


def drive_phases(work: Work, labels: dict[str, str] | None = None, enabled: bool = True, on_item=None):
    """Run a progress generator with one bar per phase (labelled ``labels.get(phase, phase)``);
    return its result."""
    labels = labels or {}
    bar, phase, item = None, None, None
    try:
        while True:
            try:
                item = _next(work, item)
            except StopIteration as stop:
                return stop.value
            if item.phase != phase:
                if bar is not None:
                    bar.close()
                phase = item.phase
                bar = ProgressBar(labels.get(phase, phase), enabled)
            bar.update(item)
            if on_item is not None:
                on_item(item)
    finally:
        _close(work)
        if bar is not None:
            bar.close()


def _next(work: Work, last: Progress | None) -> Progress:
    """The work's next item; when ``last`` announced a long C call, Ctrl-C takes effect during it
    (:mod:`dtviewer.commands._calls`)."""
    with _calls.step(_calls.announced(last)):
        return next(work)


def _close(work: Work) -> None:
    """Finish ``work`` now when an error or an interrupt left it suspended (its clean-up, e.g. an
    export's writer threads, runs before the caller's own: the staged output is left after it)."""
    close = getattr(work, "close", None)
    if close is not None:
        close()


def print_json(obj: Any) -> None:
    """One JSON object on stdout."""
    sys.stdout.write(json_text(obj, "the JSON report on standard output") + "\n")
    sys.stdout.flush()
