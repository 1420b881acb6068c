"""GUI-thread stalls with a big target: the longest time the event loop was blocked per action.

Run under an X display, e.g.::

    xvfb-run -a -s "-screen 0 1920x1080x24" python benchmarks/bench_gui_stalls.py [--subdivide 4] [--runs 3]
        [--baseline REV]

The horse reference as source and the camel subdivided ``--subdivide`` times per edge (tests/meshes.py
``subdivide``: 4 gives 701,024 triangles; the original vertices keep their indices, so the markers
stay valid) as target, written to an OBJ file first (not timed).  A 10 ms timer stamps the GUI
thread; an action's figure is the longest gap between two stamps from its start until the window
has settled (the action's own call included): what a user sees as the window frozen.

Actions: File > Load target (the 701 k OBJ), a solve landing (the Correspondence panel's end of a
solve with a correspondence made for the loaded inputs), the fit distances arriving (the heatmap's
worker), a marker moved with the correspondence current, undo, redo, File > Open project (a project of
those meshes and markers, saved first); and, as the floor, one frame
of the full target drawn (what each of those draws at least once).

``--baseline REV``: each run also runs the same actions with the ``dtviewer`` package of git
revision ``REV`` (extracted to a temporary folder), alternating, so both see the same machine load;
the table gives the medians and the ratio.  Each run is a fresh process (``--child``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _util import ROOT, machine_load, shared_file

ACTIONS = ("load target", "solve lands", "distances arrive", "move marker", "undo", "redo", "open project",
           "one frame")


def child(target_path: str) -> dict:
    import threading

    import numpy as np
    from PySide6 import QtCore, QtWidgets

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    from _gui import open_viewer

    win = open_viewer(app)
    st = win.state
    stamps: list[float] = []
    timer = QtCore.QTimer()
    timer.setInterval(10)
    timer.timeout.connect(lambda: stamps.append(time.perf_counter()))
    timer.start()
    assert threading.current_thread() is threading.main_thread()
    # --stacks: where the GUI thread is while it has not stamped for 100 ms (sampled every 20 ms)
    samples: dict[str, int] = {}
    main_id = threading.get_ident()
    sampling = [bool(os.environ.get("DTVIEWER_BENCH_STACKS"))]

    def sample():
        import traceback
        from collections import Counter

        while sampling[0]:
            time.sleep(0.02)
            if stamps and time.perf_counter() - stamps[-1] > 0.1:
                frame = sys._current_frames().get(main_id)
                if frame is None:
                    continue
                st_ = traceback.extract_stack(frame)
                ours = [f for f in st_ if "dtviewer" in f.filename and "benchmarks" not in f.filename]
                key = " < ".join(f"{Path(f.filename).name}:{f.lineno} {f.name}" for f in ours[-3:][::-1])
                key += f"  [{Path(st_[-1].filename).name}:{st_[-1].lineno} {st_[-1].name}]"
                samples[key] = samples.get(key, 0) + 1

    threading.Thread(target=sample, daemon=True).start()

    def spin(seconds: float, until=None) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end and not (until is not None and until()):
            app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)

    def worst(name, fn, settle: float = 2.0, until=None) -> float:
        """The longest gap between stamps from ``fn()``'s start until settled (``until()`` then
        ``settle`` seconds more)."""
        spin(0.3)
        t0 = time.perf_counter()
        stamps.clear()
        stamps.append(t0)
        fn()
        if until is not None:
            spin(600, until)
        spin(settle)
        if samples:
            top = sorted(samples.items(), key=lambda kv: -kv[1])[:6]
            print(f"STACKS {name}: " + " | ".join(f"{n * 20} ms {k}" for k, n in top),
                  file=sys.stderr, flush=True)
            samples.clear()
        return float(np.max(np.diff(stamps))) if len(stamps) > 1 else time.perf_counter() - t0

    out = {}
    win.load_source(shared_file("horse-reference.obj"))
    spin(1.0)
    out["load target"] = worst("load target", lambda: win.load_target(target_path), settle=3.0)
    win.load_markers(shared_file("horse-camel.cons"))
    spin(5.0)                       # the views' proxies, the closed-surface tests

    class Corr:                      # a correspondence made for the loaded inputs
        pairs = np.stack([np.arange(st.source.n_faces)] * 2, axis=1)
        deformed = st.source.vertices.copy()
        report = {"pairs": st.source.n_faces, "source_coverage": 1.0, "target_coverage": 0.97,
                  "p95_distance_pct": 0.4, "flipped": 0, "source_unmatched": 0.0, "target_unmatched": 0.03,
                  "source_unmatched_regions": [], "target_unmatched_regions": [], "seconds": 1.0}

    corr = Corr()
    landed = []
    out["solve lands"] = worst("solve lands", lambda: (st.set_correspondence(corr), landed.append(1)), settle=0.5)
    out["distances arrive"] = worst("distances arrive", lambda: None, until=lambda: st.result("distances") is not None)
    m = st.markers[5]
    out["move marker"] = worst("move marker", lambda: st.move_marker(m.id, "target", m.target + 1))
    out["undo"] = worst("undo", lambda: st.undo())
    out["redo"] = worst("redo", lambda: st.redo())
    # File > Open project of those meshes and markers (its files read on a worker since 3a5e546)
    st.set_correspondence(None)
    project = Path(target_path).with_name("stalls.dtvproj")
    win.save_project(project)
    out["open project"] = worst("open project", lambda: win.open_project(project), settle=3.0)
    # the floor: one frame of the full target (VTK's render under this machine's OpenGL)
    out["one frame"] = worst("one frame", lambda: win.right.render_now(), settle=0.5)
    timer.stop()
    sampling[0] = False
    win.shutdown()
    import dtviewer

    out["_package"] = dtviewer.__file__
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subdivide", type=int, default=4)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--baseline", default=None, help="git revision to compare with (e.g. main~3)")
    ap.add_argument("--stacks", action="store_true", help="say where the GUI thread was while blocked")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print("RESULT " + json.dumps(child(args.child)), flush=True)
        return 0

    from meshes import subdivide

    from dtviewer.core.meshio import load_mesh, write_obj

    work = Path(tempfile.mkdtemp(prefix="dtviewer-stalls-"))
    camel = load_mesh(shared_file("camel-reference.obj"))
    V, F = subdivide(camel.vertices, camel.faces, args.subdivide)
    target = work / f"camel-x{args.subdivide}.obj"
    write_obj(target, V, F)
    trees = {"this": ROOT}
    if args.baseline:
        base = work / "baseline"
        base.mkdir()
        tar = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline, "dtviewer"], check=True,
                             capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=tar, check=True)
        trees["baseline"] = base
    print(f"target: {len(F):,} triangles; {machine_load()}")
    got: dict[str, list[dict]] = {k: [] for k in trees}
    for r in range(args.runs):
        for name, tree in trees.items():
            env = dict(os.environ, DTVIEWER_BENCH_STACKS="1" if args.stacks else "", PYTHONPATH=os.pathsep.join([str(tree), str(ROOT / "benchmarks"),
                                                               str(ROOT / "tests")]))
            proc = subprocess.run([sys.executable, __file__, "--child", str(target)], env=env, cwd=str(work),
                                  capture_output=True, text=True, timeout=1800)
            line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
            if args.stacks:
                print("\n".join(x for x in proc.stderr.splitlines() if x.startswith("STACKS")))
            if not line:
                print(proc.stdout[-2000:], proc.stderr[-4000:])
                raise SystemExit(f"run {r + 1} ({name}) failed")
            got[name].append(json.loads(line[0][7:]))
            print(f"run {r + 1} {name} ({got[name][-1].pop('_package')}): "
                  + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in got[name][-1].items()), flush=True)
    print(f"\nlongest GUI-thread block per action, median of {args.runs} runs (ms):")
    head = f"{'action':<18}" + "".join(f"{k:>12}" for k in trees) + ("   ratio" if args.baseline else "")
    print(head)
    for a in ACTIONS:
        med = {k: statistics.median(run[a] for run in got[k]) for k in trees}
        row = f"{a:<18}" + "".join(f"{med[k] * 1000:>12.0f}" for k in trees)
        if args.baseline:
            row += f"   {med['baseline'] / max(med['this'], 1e-9):5.1f}x"
        print(row)
    print(machine_load())
    return 0


if __name__ == "__main__":
    sys.exit(main())
