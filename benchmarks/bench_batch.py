"""Batch retargeting: 2 characters x 8 clips of horse poses onto the camel and the horse.

Each clip is the paper's 10 horse poses in another order (clip k starts at pose k + 1); the camel
gets its triangle map from the 107 markers, the horse the identity map. All in the same run:

- the baseline: the equivalent sequence of commands, `dtviewer correspond` once for the camel,
  then one `dtviewer transfer` per pair (16 processes, each loading and factorizing);
- `dtviewer batch` on the local pool with 1 worker and with 2 workers (fresh output folders);
- `dtviewer batch --scheduler` on a dask.distributed LocalCluster of 2 single-threaded workers
  (started before the timing);
- the per-task overhead of each executor: N no-op tasks on the 2-worker local pool and on the
  LocalCluster, once both are warm.

    python benchmarks/bench_batch.py [--runs 1] [--format obj] [--tasks 200]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _util import machine, shared_file

BIN = Path(sys.executable).parent


def write_job(root: Path, fmt: str) -> Path:
    poses = [str(shared_file(f"horse-{i:02d}.obj")) for i in range(1, 11)]
    clips = "".join(f"""
[[clips]]
name = "gallop-{k + 1}"
source = "horse"
poses = {[*poses[k:], *poses[:k]]!r}
""".replace("'", '"') for k in range(8))
    job = root / "job.toml"
    job.write_text(f"""version = 1
[options]
format = "{fmt}"

[sources]
horse = "{shared_file('horse-reference.obj')}"

[[characters]]
name = "camel"
target = "{shared_file('camel-reference.obj')}"
markers = "{shared_file('horse-camel.cons')}"

[[characters]]
name = "horse"
target = "{shared_file('horse-reference.obj')}"
{clips}""")
    return job


def commands(root: Path, fmt: str) -> float:
    """The same outputs with one process per step; returns the wall time."""
    poses = [str(shared_file(f"horse-{i:02d}.obj")) for i in range(1, 11)]
    horse, camel = shared_file("horse-reference.obj"), shared_file("camel-reference.obj")
    t0 = time.perf_counter()
    corr = root / "camel-corr.npz"
    subprocess.run([str(BIN / "dtviewer"), "correspond", "--source", str(horse), "--target", str(camel),
                    "--markers", str(shared_file("horse-camel.cons")), "-o", str(corr), "-q"], check=True,
                   stdout=subprocess.DEVNULL)
    for target, extra in ((camel, ["--correspondence", str(corr)]), (horse, [])):
        for k in range(8):
            subprocess.run([str(BIN / "dtviewer"), "transfer", "--source", str(horse), "--target", str(target),
                            "--poses", *poses[k:], *poses[:k], "-o", str(root / f"{target.stem}-{k}"),
                            "--format", fmt, "-q", *extra], check=True)
    return time.perf_counter() - t0


def batch(job: Path, out: Path, *extra: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([str(BIN / "dtviewer"), "batch", str(job), "-o", str(out), "-q", *extra], check=True)
    return time.perf_counter() - t0


def overhead(tasks: int, address: str) -> tuple[float, float]:
    """Seconds per no-op task on the 2-worker local pool and on the Dask cluster (both warm)."""
    from dtviewer.core.batch import DaskExecutor, LocalExecutor, _worker_name

    out = []
    for ex in (LocalExecutor(2), DaskExecutor(address)):
        for _ in range(2):           # warm-up round (starts the pool's workers), then the timed one
            t0 = time.perf_counter()
            pending = {ex.submit(_worker_name) for _ in range(tasks)}
            while pending:
                pending -= ex.wait(pending)
            per = (time.perf_counter() - t0) / tasks
        ex.close()
        out.append(per)
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--format", default="obj")
    ap.add_argument("--tasks", type=int, default=200)
    args = ap.parse_args()
    import distributed

    print(f"2 characters (camel 21,887 vertices, horse 8,431) x 8 clips of 10 horse poses, {args.format}; "
          f"{machine()}; shared machine: compare within one run")
    rows: dict[str, list[float]] = {k: [] for k in ("commands", "batch 1 worker", "batch 2 workers",
                                                     "dask 2 workers")}
    per_task = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        for run in range(args.runs):
            with tempfile.TemporaryDirectory() as tmp:
                root = Path(tmp)
                job = write_job(root, args.format)
                for key, fn in (("commands", lambda: commands(root / "commands", args.format)),
                                ("batch 1 worker", lambda: batch(job, root / "b1", "--workers", "1")),
                                ("batch 2 workers", lambda: batch(job, root / "b2", "--workers", "2")),
                                ("dask 2 workers", lambda: batch(job, root / "d2", "--scheduler",
                                                                 cluster.scheduler_address))):
                    rows[key].append(fn())
                    print(f"  {key}: {rows[key][-1]:.1f} s", flush=True)
                rerun = batch(job, root / "b2", "--workers", "2")
            per_task.append(overhead(args.tasks, cluster.scheduler_address))
            print(f"run {run + 1}: " + ", ".join(f"{k} {v[-1]:.1f} s" for k, v in rows.items())
                  + f"; resume with nothing to do {rerun:.1f} s")
    base = statistics.median(rows["commands"])
    for k, v in rows.items():
        med = statistics.median(v)
        print(f"{k:>16}: {med:6.1f} s  ({base / med:.2f}x the commands)")
    local = statistics.median(p[0] for p in per_task)
    dask = statistics.median(p[1] for p in per_task)
    print(f"per-task overhead ({args.tasks} no-op tasks, 2 workers): local pool {1000 * local:.2f} ms, "
          f"dask {1000 * dask:.2f} ms ({dask / local:.1f}x)")


if __name__ == "__main__":
    main()
