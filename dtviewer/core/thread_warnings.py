"""Warnings of tasks that share one process's threads (a Dask worker's).

Python's warnings state (the filters and ``warnings.showwarning``) is one for the whole process, and
``warnings.catch_warnings`` replaces it for every thread while its block runs: a block with
``record=True`` in one thread would collect the other threads' warnings too, one with
``simplefilter("ignore")`` would silence them. So while tasks collect their warnings
(:func:`capture`), the process's ``showwarning`` is :func:`route`, which hands each warning to the
thread that raised it, and the code the tasks run opens its warnings blocks with
:func:`recorded_warnings` / :func:`ignored_warnings` instead of ``catch_warnings``: on a collecting
thread they keep the block's warnings to that thread (through :func:`route`) and change nothing
global; elsewhere they are ``catch_warnings`` as before.
"""

from __future__ import annotations

import contextlib
import threading
import warnings
from typing import Any, Callable, Iterator

#: per thread: ``texts``, the warnings of the task collecting in this thread (None: none collects);
#: ``blocks``, its open warnings blocks, innermost last (a list collecting the block's warnings, or
#: None for a block that ignores them)
_local = threading.local()
_lock = threading.Lock()
_capturing = 0                     # tasks collecting their warnings now, in this process's threads
_saved: tuple | None = None        # (filters, showwarning) before the first of them
_ours: list | None = None          # the filters the collecting put in front of them


def route(message, category, filename, lineno, file=None, line=None):
    """``warnings.showwarning`` while tasks collect theirs: a warning raised inside a collecting
    thread's :func:`recorded_warnings` block goes into that block's list (none, in an
    :func:`ignored_warnings` block), any other of a collecting thread into its task's list, and
    another thread's where it went before."""
    blocks = getattr(_local, "blocks", None)
    if blocks:
        if blocks[-1] is not None:
            blocks[-1].append(warnings.WarningMessage(message, category, filename, lineno, file, line))
        return
    texts = getattr(_local, "texts", None)
    if texts is not None:
        texts.append(str(message))
        return
    before = _saved[1] if _saved is not None else None
    show = before if before is not None and before is not route else warnings._showwarning_orig
    show(message, category, filename, lineno, file, line)


def _among(f, filters: list) -> bool:
    """Whether the filter entry ``f`` is one of ``filters`` (the same entry, not an equal one)."""
    return any(f is g for g in filters)


def _restored_filters(current: list, saved: list, ours: list) -> list:
    """The filters to put back when the last task ends: those before the first task (``saved``),
    with the ones added meanwhile (by other threads) kept where they went, in front or at the end."""
    head, tail, known = [], [], False
    for f in current:
        if _among(f, ours) or _among(f, saved):
            known = True
        elif known:
            tail.append(f)
        else:
            head.append(f)
    return head + saved + tail


def capture(task_fn: Callable, args=(), kwargs=None) -> tuple[Any, list[str]]:
    """Run ``task_fn(*args, **kwargs)`` in this thread, which shares the warnings state with others
    (a Dask worker's): ``(its result, the texts of the warnings raised in this thread)``. While any
    task collects, the process's filters are :func:`~dtviewer.core.errors.warning_filters` in front
    of the ones before, and its ``showwarning`` :func:`route`; when the last one ends the filters
    before are put back (with any added meanwhile) and the ``showwarning`` before."""
    from .errors import warning_filters

    global _capturing, _saved, _ours
    with _lock:
        if _capturing == 0:
            _saved = (list(warnings.filters), warnings.showwarning)
            warning_filters()
            _ours = [f for f in warnings.filters if not _among(f, _saved[0])]
        warnings.showwarning = route      # again: another thread's catch_warnings may have reset it
        _capturing += 1
    outer = (getattr(_local, "texts", None), getattr(_local, "blocks", None))
    texts: list[str] = []
    _local.texts, _local.blocks = texts, []
    try:
        return task_fn(*args, **(kwargs or {})), texts
    finally:
        _local.texts, _local.blocks = outer
        with _lock:
            _capturing -= 1
            if _capturing == 0:
                filters, show = _saved
                warnings.filters[:] = _restored_filters(list(warnings.filters), filters, _ours)
                warnings._filters_mutated()
                warnings.showwarning = show
                _saved = _ours = None


def _collecting() -> list | None:
    """This thread's open warnings blocks when a task collects its warnings in it, else None."""
    return getattr(_local, "blocks", None) if getattr(_local, "texts", None) is not None else None


@contextlib.contextmanager
def recorded_warnings() -> Iterator[list]:
    """``warnings.catch_warnings(record=True)`` with every warning recorded, for task code: yields
    the list of the block's ``warnings.WarningMessage``. In a thread whose task collects its
    warnings (:func:`capture`) only this thread's warnings go into it, and nothing global changes
    (deprecation warnings are left out there, as the task's filters leave them out anyway)."""
    blocks = _collecting()
    if blocks is None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield caught
        return
    caught: list = []
    blocks.append(caught)
    try:
        yield caught
    finally:
        blocks.pop()


@contextlib.contextmanager
def ignored_warnings() -> Iterator[None]:
    """``warnings.catch_warnings()`` with ``simplefilter("ignore")``, for task code: in a thread
    whose task collects its warnings (:func:`capture`) only this thread's warnings are dropped, and
    nothing global changes."""
    blocks = _collecting()
    if blocks is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
        return
    blocks.append(None)
    try:
        yield
    finally:
        blocks.pop()
