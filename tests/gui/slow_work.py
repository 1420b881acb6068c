"""A generator for the child-process tests: one progress item, then a call that cannot be
interrupted and keeps the interpreter locked (catastrophic backtracking in the regular-expression
engine, C code that never releases the lock: what a long CHOLMOD factorization does)."""

from __future__ import annotations

import re

from dtviewer.core.progress import Progress


def locked_call(n: int):
    yield Progress("slow", 0, 1, "starting")
    re.match(r"(a+)+$", "a" * n + "b")           # about 2**n steps, the interpreter locked
    yield Progress("slow", 1, 1, "done")
    return n


def locked_factor_child(folder: str, backend: str, conn) -> None:
    """:data:`dtviewer.core.factor_process.CHILD` for the cancel tests: says where it works (the
    file ``$DTVIEWER_TEST_FACTOR_STARTED`` holding its folder), then keeps its interpreter locked
    for minutes (as CHOLMOD's factorization does) before factorizing."""
    import os
    from pathlib import Path

    from dtviewer.core.factor_process import _child_main

    Path(os.environ["DTVIEWER_TEST_FACTOR_STARTED"]).write_text(folder)
    re.match(r"(a+)+$", "a" * 40 + "b")
    _child_main(folder, backend, conn)


def locked_factorize(K, backend="auto", step=None):
    """A ``factorize`` hook for ``Transfer.prepare`` (a generator, as the hook is): keeps the
    interpreter locked for about 1.5 s on an idle machine (as a big CHOLMOD factorization does;
    ``$DTVIEWER_TEST_LOCKED_LENGTH``, default 26, each one more doubles it), then factorizes as the
    default does.  Writes the start and end of the locked call (``time.monotonic()``, one clock for
    every process) to ``$DTVIEWER_TEST_LOCKED_STAMPS``, and its pid to
    ``$DTVIEWER_TEST_LOCKED_STARTED`` (when set) just before it."""
    import os
    import time
    from pathlib import Path

    from dtviewer.core.atomic import atomic_write_bytes
    from dtviewer.core.linalg import Factor

    if os.environ.get("DTVIEWER_TEST_LOCKED_STARTED"):
        atomic_write_bytes(Path(os.environ["DTVIEWER_TEST_LOCKED_STARTED"]), f"{os.getpid()}\n".encode())
    t0 = time.monotonic()
    re.match(r"(a+)+$", "a" * int(os.environ.get("DTVIEWER_TEST_LOCKED_LENGTH", "26")) + "b")
    t1 = time.monotonic()
    atomic_write_bytes(Path(os.environ["DTVIEWER_TEST_LOCKED_STAMPS"]), f"{t0!r} {t1!r}\n".encode())
    return Factor(K, backend)
    yield  # noqa: unreachable - makes this a generator
