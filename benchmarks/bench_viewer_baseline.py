"""The viewer benchmarks against an older checkout of dtviewer, in the same run.

Runs ``bench_gui.py`` (open, pick) and ``bench_timeline.py`` (scrub, playback; image canvas) of
this checkout and of ``--base DIR`` (e.g. ``git worktree add /tmp/base 4fdad23``) alternately,
``--runs`` times each, each tree's own scripts importing its own ``dtviewer`` (``PYTHONPATH``), and
prints the median of each figure per tree and the ratio (this checkout's time / the base's; for
frame rates the base's / this one's, so below 1 is faster either way).  Run under an X display::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_viewer_baseline.py --base /tmp/base --runs 3
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

#: (figure, script, regex of its value, unit, True when bigger is better)
FIGURES = (
    ("open horse + camel + markers, drawn", "bench_gui.py", r"open horse\+camel\+markers, drawn: median ([\d.]+) s",
     "s", False),
    ("pick on the camel, click -> marker on screen", "bench_gui.py",
     r"pick on the camel .*?: median ([\d.]+) ms", "ms", False),
    ("scrub, uncached frame on screen", "bench_timeline.py", r"scrub, uncached\s*: median\s+([\d.]+) ms", "ms", False),
    ("scrub, cached frame on screen", "bench_timeline.py", r"scrub, cached\s*: median\s+([\d.]+) ms", "ms", False),
    ("playback at 30 frames/s requested", "bench_timeline.py", r"playback @30 fps\s*:\s*([\d.]+) frames/s", "frames/s",
     True),
    ("playback as fast as it goes (120 requested)", "bench_timeline.py", r"playback @120 fps\s*:\s*([\d.]+) frames/s",
     "frames/s", True),
)
ARGS = {"bench_gui.py": ["--repeat", "3", "--picks", "20"],
        "bench_timeline.py": ["--canvas", "image", "--frames", "60", "--scrubs", "30", "--seconds", "3"]}


def run_script(tree: Path, script: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(tree), "DTVIEWER_SHARED_DATA": str(HERE.parent / "shared" / "data")}
    out = subprocess.run([sys.executable, str(tree / "benchmarks" / script), *ARGS[script]], cwd=tree, env=env,
                         capture_output=True, text=True, timeout=1800)
    if out.returncode != 0:
        raise SystemExit(f"{tree}/benchmarks/{script} failed:\n{out.stdout}\n{out.stderr}")
    return out.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, type=Path, help="the older checkout (a git worktree)")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    trees = {"this": HERE, "base": args.base.resolve()}
    values: dict[str, dict[str, list[float]]] = {t: {f[0]: [] for f in FIGURES} for t in trees}
    for r in range(args.runs):
        order = ("base", "this") if r % 2 == 0 else ("this", "base")
        for tree in order:
            for script in ARGS:
                text = run_script(trees[tree], script)
                for name, s, pattern, _, _ in FIGURES:
                    if s == script:
                        m = re.search(pattern, text)
                        if m is None:
                            raise SystemExit(f"no {name!r} in the output of {trees[tree]}/{script}:\n{text}")
                        values[tree][name].append(float(m.group(1)))
                print(f"run {r + 1}/{args.runs} {tree} {script} done", file=sys.stderr, flush=True)
    print(f"{args.runs} runs each, alternating; this = {HERE}, base = {trees['base']}")
    for name, _, _, unit, bigger in FIGURES:
        a, b = statistics.median(values["this"][name]), statistics.median(values["base"][name])
        ratio = b / a if bigger else a / b
        runs = lambda xs: ", ".join(f"{x:g}" for x in xs)  # noqa: E731
        print(f"{name}: this {a:g} {unit} (runs {runs(values['this'][name])}); base {b:g} {unit} "
              f"(runs {runs(values['base'][name])}); ratio {ratio:.2f} (below 1: this is faster)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
