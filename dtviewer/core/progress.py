"""Progress records for long work.

Long operations (correspondence, precomputing a sequence, export) are
generators that yield :class:`Progress` between steps.  The consumer cancels
by simply not asking for the next item (``gen.close()``), so cancellation
happens between steps.  The final result is the generator's return value
(``StopIteration.value``); :func:`run` drives a generator to completion.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Generator, TypeVar

R = TypeVar("R")

#: what the progress line announcing a long factorization says about it: one call into CHOLMOD
#: that reports nothing until it returns (a generator's cancel acts then; the command line's
#: Ctrl-C and the viewer's Cancel act at once, see dtviewer.commands._calls and app.worker)
LONG_CALL = "no progress until it ends"


@dataclass
class Progress:
    """One progress report.

    Attributes
    ----------
    phase : short name of the current phase ("factorize", "pose", "export", ...)
    done, total : steps completed and expected (``total`` 0 when unknown)
    message : human-readable line
    data : phase-specific payload (e.g. the current deformed vertices)
    """

    phase: str
    done: int = 0
    total: int = 0
    message: str = ""
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 0.0


Work = Generator[Progress, None, R]


def run(gen: Work[R], callback: Callable[[Progress], Any] | None = None) -> R:
    """Drive ``gen`` to the end, passing every record to ``callback``; return its result."""
    while True:
        try:
            item = next(gen)
        except StopIteration as stop:
            return stop.value
        if callback is not None:
            callback(item)
