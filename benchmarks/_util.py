"""Small helpers shared by the benchmark scripts."""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DTVIEWER_SHARED_DATA", ROOT.parent / "shared" / "data")) / "horse-camel"
sys.path.insert(0, str(ROOT / "tests"))


def shared_file(name: str) -> Path:
    p = SHARED / name
    if not p.exists():
        raise SystemExit(f"benchmark needs {p} (the shared horse-camel data)")
    return p


def timed(fn, repeat: int) -> tuple[float, list[float], object]:
    """Median seconds of ``repeat`` calls, all times, and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def machine() -> str:
    import platform

    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def machine_load() -> str:
    """``machine: ...; load a b c``: :func:`machine` and the 1, 5 and 15 minute load averages."""
    return f"machine: {machine()}; load {' '.join(f'{x:.2f}' for x in os.getloadavg())}"


SCREEN_HINT = 'xvfb-run -a -s "-screen 0 1920x1080x24"'


def screen_report(window) -> str:
    """The screen the window is on, and a warning when the window does not fit on it (parts off
    screen are never drawn, which would flatter every figure). xvfb-run's default screen is
    1280x1024: run the GUI benchmarks with ``SCREEN_HINT``."""
    screen = window.screen()
    size, depth = screen.size(), screen.depth()
    text = f"screen {size.width()}x{size.height()}, {depth}-bit; window {window.width()}x{window.height()}"
    if not screen.geometry().contains(window.frameGeometry()):
        text += f"  WARNING: the window does not fit on the screen; run under {SCREEN_HINT}"
    return text
