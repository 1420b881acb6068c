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
