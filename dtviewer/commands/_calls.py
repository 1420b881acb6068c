"""Ctrl-C and SIGTERM during a long C call that holds the interpreter lock.

CHOLMOD's factorization (``dtviewer correspond`` with a big source, ``Transfer.prepare`` in
``dtviewer transfer``) is one call into scikit-sparse that keeps the interpreter lock until it
returns: Python runs no signal handler meanwhile, so Ctrl-C used to wait for the end of the call
(about 20 s at a million triangles).  The core announces each such call: the
:class:`~dtviewer.core.progress.Progress` it yields just before has ``"estimated_seconds"`` in
its data (:func:`announced`), and :func:`step` runs the next step of the work inside it.

At the first announced call the program forks (``os.fork``): the child goes on with the work
(that call and everything after it, until the program's end), and the parent only waits and
keeps signals working:

- a signal while the child is inside an announced step: the parent kills the child (SIGKILL) and
  raises :class:`~dtviewer.core.errors.Interrupted` itself, so the command's own clean-up (the
  ``finally`` blocks and context managers still open in the parent: staging folder, locks) runs
  and it exits 130 / 143 with its one line at once;
- a signal at any other time goes to the child, which stops and cleans up as the program always
  did (a commit in progress finishes first, see :func:`dtviewer.core.errors.uninterruptible`);
- when the child ends, the parent exits with the child's exit code (or dies of the signal that
  ended the child) and writes nothing.

Killing the child inside an announced step leaves nothing the parent does not remove: every
output is written into a staging folder or through :func:`dtviewer.core.atomic.atomic_write`
(whose temporary file lives inside its ``with`` block, and no announced call runs inside one), and
the locks and staging folders were made before the work started, so the parent holds them too.
Entering and leaving a step is a message the parent acknowledges before the child goes on, so
the parent's choice (kill, or hand the signal on) is never made on a stale state.  The child dies
with the parent (``PR_SET_PDEATHSIG``): a ``kill -9`` of the program leaves no process behind.

Only the program itself does this (:func:`enable`, from :func:`dtviewer.cli.main` for the headless
commands): a caller of ``main()`` in its own process (the tests) keeps one process.  Linux only
(elsewhere there is no parent-death signal, and nothing changes); not when the process already
runs other threads, which a fork would not copy.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

#: True once :func:`enable` found this process fit (the program, on Linux)
_enabled = False
#: in the child: (write end of the messages, read end of the acknowledgements); None elsewhere
_child: tuple[int, int] | None = None

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_PR_SET_PDEATHSIG = 1


def enable() -> bool:
    """Let announced calls run in a supervised child (see the module docstring); returns whether
    this process can."""
    global _enabled
    _enabled = sys.platform.startswith("linux") and hasattr(os, "fork") and \
        threading.current_thread() is threading.main_thread()
    if _enabled:
        import ctypes   # noqa: F401 - the child's prctl needs it; imported before the fork
        import select   # noqa: F401
    return _enabled


def announced(item) -> bool:
    """True when ``item`` (a Progress) announces a long C call as the work's next step."""
    return bool(getattr(item, "data", None)) and "estimated_seconds" in item.data


class step:
    """``with step(long_call):`` runs the body (the step of the work after an announcement, when
    ``long_call``) where a signal takes effect at once: see the module docstring."""

    def __init__(self, long_call: bool) -> None:
        self.active = long_call and _enabled

    def __enter__(self) -> "step":
        if self.active:
            _enter()
        return self

    def __exit__(self, *exc) -> None:
        if self.active:
            _message(b"L")


def _enter() -> None:
    if _child is not None:
        _message(b"E")
    elif threading.active_count() == 1:
        _fork()      # returns in the child only


def _message(what: bytes) -> None:
    """In the child: tell the parent ``what`` and wait until it has taken note."""
    if _child is None:
        return
    os.write(_child[0], what)
    if not os.read(_child[1], 1):
        os._exit(128 + signal.SIGKILL)   # the parent is gone  # pragma: no cover


def _ignore(signum, frame) -> None:
    """The parent's handler while it supervises: the signal number reaches the wake-up pipe."""


def _fork() -> None:
    global _child
    r_msg, w_msg = os.pipe()
    r_ack, w_ack = os.pipe()
    r_sig, w_sig = os.pipe()
    os.set_blocking(w_sig, False)
    for stream in (sys.stdout, sys.stderr):   # nothing buffered is written twice
        with contextlib.suppress(Exception):
            stream.flush()
    _trim()
    # from here on a signal is a byte in r_sig, read by the supervising loop (which kills the child:
    # it is inside the announced step from its first instruction)
    saved = {s: signal.signal(s, _ignore) for s in _SIGNALS}
    wakeup = signal.set_wakeup_fd(w_sig)
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:
        signal.set_wakeup_fd(wakeup)
        for s, handler in saved.items():
            signal.signal(s, handler)
        for fd in (r_msg, w_ack, r_sig, w_sig):
            os.close(fd)
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:   # the parent died before the line above
            os._exit(128 + signal.SIGKILL)
        _child = (w_msg, r_ack)
        return
    os.close(w_msg)
    os.close(r_ack)
    try:
        code = _supervise(pid, r_msg, w_ack, r_sig)
    except BaseException:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
        _reap(pid)
        signal.set_wakeup_fd(wakeup)
        for fd in (r_msg, w_ack, r_sig, w_sig):
            os.close(fd)
        for s, handler in saved.items():   # last: the command's handlers for its clean-up
            signal.signal(s, handler)
        raise
    if code < 0:   # the child died of signal -code: so does this process (exit code 128 + N)
        with contextlib.suppress(OSError, ValueError):   # SIGKILL's disposition cannot be set
            signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
    os._exit(code if code >= 0 else 128 - code)


def _trim() -> None:
    """Give the memory malloc keeps free back to the system (glibc): the child would otherwise write
    its new arrays into those pages, each a copy of the parent's (about 0.3 GiB more at a million
    triangles)."""
    import ctypes

    with contextlib.suppress(AttributeError, OSError):
        ctypes.CDLL(None).malloc_trim(0)


def _supervise(pid: int, r_msg: int, w_ack: int, r_sig: int) -> int:
    """The parent's loop: returns the child's exit code (-N: signal N) when it has ended; raises
    :class:`~dtviewer.core.errors.Interrupted` for a signal that came while the child was inside
    an announced step."""
    import select

    from dtviewer.core.errors import Interrupted

    inside = True
    while True:
        ready = select.select([r_msg, r_sig], [], [])[0]
        if r_msg in ready:
            data = os.read(r_msg, 64)
            if not data:
                return _reap(pid)
            for what in data:
                inside = what == ord("E")
                os.write(w_ack, b"k")
        if r_sig in ready:
            for signum in os.read(r_sig, 64):
                if signum not in _SIGNALS:
                    continue
                if inside:
                    raise Interrupted(signum)
                with contextlib.suppress(OSError):
                    os.kill(pid, signum)


def _reap(pid: int) -> int:
    """Wait for the child; its exit code (-N when signal N ended it)."""
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
