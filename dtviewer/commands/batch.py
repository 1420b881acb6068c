"""``dtviewer batch JOB.toml -o OUTDIR``: retarget a clip library onto characters, locally or on Dask."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ._common import InputError, ProgressBar, output_argument, print_json, require_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch", help="transfer many clips onto many characters (process pool or Dask cluster)",
        description="Run every (character, clip) pair of a job file: correspondences once per (source, "
                    "character), each character factorized once per worker, outputs in "
                    "OUTDIR/<character>/<clip>/ with their manifests. A rerun skips finished pairs.")
    p.add_argument("job", type=Path, help="the job file (TOML): characters, clips, options")
    p.add_argument("-o", "--output", required=True, type=output_argument, help="output folder")
    p.add_argument("--workers", type=int, default=None,
                   help="local process pool size (default: the machine's cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a dask.distributed scheduler, e.g. tcp://HOST:8786 (default $DASK_SCHEDULER_ADDRESS; "
                        "without either, or with 'local', the local pool); needs the [cluster] extra")
    p.add_argument("--force", action="store_true", help="redo every pair, even finished ones")
    p.add_argument("--keep-cuts", action="store_true",
                   help="as keep_cuts = true in the job's options: the targets' coincident vertices stay apart "
                        "in the solve, so slits (closed lips, eyelids) can open (a character or clip setting "
                        "keep_cuts itself keeps its value)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no per-pair lines (failures "
                                                              "are still printed)")
    p.set_defaults(func=run)


def _line(bar: ProgressBar, text: str) -> None:
    """A log line on stderr that does not mangle the progress bar drawn in place on a terminal."""
    if bar._tty:
        sys.stderr.write("\r\x1b[K")
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def run(args) -> int:
    from dtviewer.core.batch import DaskExecutor, LocalExecutor, batch_iter, load_job, prepare

    require_output(args)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be at least 1")
    address = args.scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if address == "local":
        address = None
    if address is not None and args.workers is not None:
        raise InputError(f"--workers sets the local pool, but the batch goes to the Dask scheduler {address} "
                         "(--scheduler or DASK_SCHEDULER_ADDRESS), whose workers run the tasks; pass "
                         "--scheduler local to use the local pool")
    job = load_job(args.job)
    if args.keep_cuts:
        job.options = {**job.options, "keep_cuts": True}
    if args.output.exists() and not args.output.is_dir():
        raise InputError(f"{args.output}: exists and is not a folder; choose an output folder.")
    planned = prepare(job, args.output)   # checks the job and the folder once, before any worker starts
    corr_tasks, pair_tasks = planned.correspondences, planned.pairs
    if any(t.options["format"] in ("usd", "usda") for t in pair_tasks):
        from dtviewer.core.usd import require_pxr

        require_pxr()
    executor = DaskExecutor(address) if address else LocalExecutor(args.workers)
    where = f"Dask scheduler {address} ({executor.workers} workers)" if address else \
        f"local pool of {executor.workers} worker(s)"
    bar = ProgressBar("batch", enabled=not args.quiet)
    if not args.quiet:
        _line(bar, f"batch: {len(pair_tasks)} pair(s), {len(corr_tasks)} correspondence(s) on {where}")
    work = batch_iter(job, args.output, executor, force=args.force, planned=planned)
    try:
        while True:
            try:
                item = next(work)
            except StopIteration as stop:
                report = stop.value
                break
            r = item.data
            failed = r["status"] == "failed"
            what = (f"{r['character']}/{r['clip']}" if r["kind"] == "pair"
                    else f"correspondence {r['character']} <- {r['source']}")
            if failed or not args.quiet:
                tail = f": {r['error']}" if failed else (f", {r['frames']} frames" if r["kind"] == "pair" else "")
                _line(bar, f"batch: {what}: {r['status']}{tail} ({r['seconds']:.2f} s)")
            for text in r.get("warnings", []):   # the task's own warnings, as the commands word them
                _line(bar, f"batch: {what}: warning: {text}")
            if r.get("warning"):          # whatever --quiet says: the result may not be what is wanted
                _line(bar, f"batch: {what}: warning: {r['warning']}")
            bar.update(item)
    except KeyboardInterrupt as exc:
        work.close()
        bar.close()
        code = getattr(exc, "exit_code", 130)      # 143 for SIGTERM, as every command
        print(f"dtviewer: {'terminated' if code == 143 else 'interrupted'}; finished pairs are kept, "
              f"rerun to resume ({args.output / 'batch-report.json'})", file=sys.stderr)
        return code
    finally:
        bar.close()
    counts = report.counts()
    report_path = Path(report.outdir) / "batch-report.json"
    if args.json:
        print_json({"report": str(report_path), "pairs": len(report.pairs), **counts,
                    "correspondences_computed": report.to_dict()["correspondences_computed"],
                    "factorizations": report.to_dict()["factorizations"], "seconds": report.seconds,
                    "scheduler": report.scheduler, "workers": report.workers,
                    "failures": [{"pair": f"{r['character']}/{r['clip']}", "error": r["error"]}
                                 for r in report.pairs if r["status"] == "failed"],
                    "not_comparable": report.not_comparable()})
    elif not args.quiet or report.failed or report.not_comparable():
        apart = report.not_comparable()
        poses = (f"; references not in a comparable pose (every frame carries the difference; the report's "
                 f"pose_check says what differs): {', '.join(apart)}" if apart else "")
        print(f"batch: {counts['done']} done, {counts['skipped']} skipped, {counts['failed']} failed in "
              f"{report.seconds:.1f} s{poses}; report {report_path}", file=sys.stderr)
    return 1 if report.failed else 0
