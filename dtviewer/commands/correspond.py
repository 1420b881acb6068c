"""``dtviewer correspond``: the triangle map between two meshes from marker pairs, headless."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._common import InputError, drive, print_json

#: report keys printed by the CLI, in order, with their format
_REPORT_LINES = (
    ("pairs", "triangle pairs", "{:d}"),
    ("source_coverage", "source coverage", "{:.2%}"),
    ("target_coverage", "target coverage", "{:.2%}"),
    ("mean_distance_pct", "mean distance", "{:.3f} % of the target's bbox diagonal"),
    ("p95_distance_pct", "95th percentile distance", "{:.3f} %"),
    ("max_distance_pct", "max distance", "{:.3f} %"),
    ("marker_residual_max", "max marker residual", "{:.3g}"),
    ("flipped", "flipped triangles", "{:d}"),
    ("schedule", "schedule", "{}"),
)


def unmatched_lines(report: dict) -> list[str]:
    """Report lines for the parts of each mesh the map does not reach (none when it covers both)."""
    out = []
    for side in ("source", "target"):
        regions = report.get(f"{side}_unmatched_regions") or []
        if not regions:
            continue
        count = report.get(f"{side}_unmatched_region_count", len(regions))
        shown = ", ".join(f"{r['name']} {r['area_share']:.1%}" for r in regions[:4])
        more = f", {count - 4} more" if count > 4 else ""
        out.append(f"  {side + ' unmatched:':<26} {report[f'{side}_unmatched']:.2%} of the triangles "
                   f"({report[f'{side}_unmatched_area']:.2%} of the area) in {count} region(s): {shown}{more}")
    return out


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers") from None
    if not values:
        raise argparse.ArgumentTypeError("give at least one weight")
    return values


def add_params_arguments(p: argparse.ArgumentParser) -> None:
    """The solve's parameters as options (defaults from CorrespondenceParams)."""
    from dtviewer.core.correspondence import CorrespondenceParams

    d = CorrespondenceParams()
    g = p.add_argument_group("correspondence parameters")
    g.add_argument("--w-smooth", type=float, default=d.w_smooth, help=f"smoothness weight (default {d.w_smooth:g})")
    g.add_argument("--w-identity", type=float, default=d.w_identity,
                   help=f"identity weight (default {d.w_identity:g})")
    g.add_argument("--w-closest", type=_floats, default=d.w_closest,
                   help="closest-point weights, one per step, comma-separated (default "
                        + ",".join(f"{w:g}" for w in d.w_closest) + ")")
    g.add_argument("--iterations", type=int, default=d.iterations,
                   help=f"solves per closest-point step (default {d.iterations})")
    g.add_argument("--map-threshold", type=float, default=d.map_threshold,
                   help="centroid distance for compatible triangles, fraction of the target's bbox "
                        f"diagonal (default {d.map_threshold:g})")
    g.add_argument("--coarse-above", type=int, default=d.coarse_above, metavar="TRIANGLES",
                   help="sources of more triangles run the closest-point schedule on a decimated copy and "
                        f"only the last step on the full mesh (faster, slightly different map; 0: never; "
                        f"default {d.coarse_above:,})")
    g.add_argument("--coarse-triangles", type=int, default=d.coarse_triangles, metavar="TRIANGLES",
                   help=f"triangles of the decimated copy (default {d.coarse_triangles:,})")
    g.add_argument("--fine-iterations", type=int, default=d.fine_iterations, metavar="N",
                   help="last solves of the schedule repeated on the full mesh after the decimated copy "
                        f"(default {d.fine_iterations}; 0: the carried fit as it is)")


#: parameter name -> its option, for messages
_OPTIONS = {"w_smooth": "--w-smooth", "w_identity": "--w-identity", "w_closest": "--w-closest",
            "iterations": "--iterations", "map_threshold": "--map-threshold",
            "coarse_above": "--coarse-above", "coarse_triangles": "--coarse-triangles",
            "fine_iterations": "--fine-iterations"}


def params_from_args(args):
    """The solve's parameters from the options; a bad value is an :class:`InputError` naming its option."""
    import re

    from dtviewer.core.correspondence import CorrespondenceError, CorrespondenceParams

    try:
        return CorrespondenceParams(w_smooth=args.w_smooth, w_identity=args.w_identity,
                                    w_closest=args.w_closest, iterations=args.iterations,
                                    map_threshold=args.map_threshold, coarse_above=args.coarse_above,
                                    coarse_triangles=args.coarse_triangles,
                                    fine_iterations=args.fine_iterations).validate()
    except CorrespondenceError as exc:
        msg = re.sub(r"\b(" + "|".join(_OPTIONS) + r")\b", lambda m: _OPTIONS[m.group(1)], str(exc))
        raise InputError(msg) from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "correspond", help="compute the triangle map between source and target from markers",
        description="Deform the source reference onto the target, driven by marker pairs (Sumner & "
                    "Popovic 2004, section 5), and pair up the triangles that end up close. Writes a "
                    ".npz for `dtviewer transfer --correspondence` and prints a quality report.")
    p.add_argument("--source", required=True, type=Path, help="source reference mesh")
    p.add_argument("--target", required=True, type=Path, help="target reference mesh")
    p.add_argument("--markers", required=True, type=Path, help="marker pairs (.cons or .json)")
    p.add_argument("-o", "--output", required=True, type=Path, help="correspondence file to write (.npz)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--no-check", action="store_true",
                   help="do not check that the two references are in a comparable pose (by default the "
                        "markers-only `dtviewer check` runs after the solve and its verdict is recorded in the "
                        "file, for `dtviewer transfer` to warn from)")
    add_params_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (report and timing) on stdout")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def compute(source, target, markers, markers_path, params, quiet: bool = False, check: bool = True):
    """Run the solve with a progress bar, then (``check``) the markers-only pose check, whose record
    goes into the report (:mod:`dtviewer.core.check_record`); bad markers become an
    :class:`InputError` naming the file."""
    from dtviewer.core.check_record import KEY, file_hashes, record_iter
    from dtviewer.core.correspondence import correspond_iter
    from dtviewer.core.markers import MarkerError

    try:
        markers.validate(source, target, markers_path)
        corr = drive(correspond_iter(source, target, markers, params), "correspond", enabled=not quiet)
    except MarkerError as exc:
        msg = str(exc)
        if not msg.startswith(str(markers_path)):
            msg = f"{markers_path}: {msg.removeprefix('markers: ')}"
        raise InputError(msg) from None
    if check:
        corr.report[KEY] = drive(record_iter(source, target, markers, file_hashes(corr)), "check", enabled=not quiet)
    return corr


def check_line(record: dict | None) -> str:
    """The report's line for the pose check's record."""
    from dtviewer.core.check_record import differs_text, verdict_word

    if record is None:
        return "not run (--no-check)"
    if not record["ran"]:
        return f"not run: {record['why']}"
    figures = (f"rotation {record['score']:.1f} deg (threshold {record['threshold']:g}), {record['preset']} "
               f"preset, {record['mode']}, {record['seconds']:.2f} s")
    if record["comparable"]:
        return f"{verdict_word(record)}: {figures}"
    return f"{verdict_word(record)}: {differs_text(record)}; {figures}"


def warn_not_comparable(record: dict | None, source, target, markers, where=None, skip: str | None = None,
                        report: dict | None = None) -> str | None:
    """Warn (one ``dtviewer: warning:`` line on stderr, whatever --quiet says) when the record says
    the references are not comparable (but for a mirrored target, which the orientation's own
    warning names, with its fix: the local measures of a mirrored target say nothing more); returns
    the line (None: nothing to say).  ``report``: the correspondence's; when it says the markers
    look 1-based or fit no rotation and scale, the line says to fix the marker file, not to pose
    the target (a correct camel was "143.5 deg" off under the paper's markers written 1-based)."""
    import warnings

    from dtviewer.core.check_record import SKIP, PoseCheckWarning, warning_text
    from dtviewer.core.check_record import markers_doubt_line

    if record is None or not record.get("ran") or record["comparable"]:
        return None
    line = warning_text(record, str(source), str(target), None if markers is None else str(markers),
                        None if where is None else str(where), skip=skip or SKIP)
    line = markers_doubt_line(report, record, source, target, markers, where, skip or SKIP) or line
    if "mirrored" not in (record.get("reasons") or []):   # a mirrored target's fix is the orientation's line
        warnings.warn(line, PoseCheckWarning, stacklevel=2)
    return line


def run(args) -> int:
    from dtviewer.core.atomic import claim_output_file
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import load_mesh

    if args.output.suffix.lower() != ".npz":
        raise InputError(f"{args.output}: the correspondence file must end in .npz")
    params = params_from_args(args)
    source = load_mesh(args.source)
    target = load_mesh(args.target)
    markers = load_markers(args.markers)
    # lock the output and check it can be written before the solve, not after
    with claim_output_file(args.output, force=args.force):
        t0 = time.perf_counter()
        corr = compute(source, target, markers, args.markers, params, args.quiet, check=not args.no_check)
        seconds = time.perf_counter() - t0
        corr.save(args.output)
    report = dict(corr.report)
    record = report.get("check")
    warn_not_comparable(record, args.source, args.target, args.markers,
                        skip="`dtviewer transfer` warns the same from this file (--no-check skips it)", report=report)
    fit_level, fit_text = warn_fit(report, source, target, args.output, corr, markers)
    if args.json:
        print_json({**report, "fit_level": fit_level, "fit_verdict": fit_text,
                    "seconds": seconds, "solve_seconds": report.get("seconds"),
                    "output": str(args.output), "source": str(args.source), "target": str(args.target),
                    "markers": str(args.markers)})
    else:
        print(f"wrote {args.output} in {seconds:.2f} s")
        for key, label, fmt in _REPORT_LINES:
            print(f"  {label + ':':<26} {fmt.format(report[key])}")
        for line in unmatched_lines(report):
            print(line)
        for side in ("source", "target"):
            if report.get(f"{side}_rewound"):
                print(f"  {side + ' rewound:':<26} {report[f'{side}_rewound']:,} faces wound against their "
                      "neighbours, treated as turned (fix the normals in the modeller)")
        text = report.get("orientation_message")
        if text:
            print(f"  {'orientation:':<26} {text}")
        print(f"  {'pose check:':<26} {check_line(record)}")
        print(f"  {'fit:':<26} {fit_text}")
    return 0


def warn_fit(report: dict, source, target, output, correspondence=None, markers=None) -> tuple[str, str]:
    """The fit's verdict (:func:`dtviewer.core.quality.fit_verdict`: ``good``, ``check`` or
    ``poor``, and its sentence, as the viewer's correspondence panel says it, naming the regions
    that fit worst); a ``check`` or ``poor`` fit is warned of on stderr (whatever --quiet says):
    exit 0 and a report of figures were all a pipeline saw of a map folded by wrong markers."""
    import warnings

    from dtviewer.core.quality import FitWarning, fit_verdict, fit_warning_text

    level, text = fit_verdict(report, source, target, correspondence, markers)
    line = fit_warning_text(level, text, output)
    if line is not None:
        warnings.warn(line, FitWarning, stacklevel=2)
    return level, text
