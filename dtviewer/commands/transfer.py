"""``dtviewer transfer``: transfer a source pose sequence onto a target, headless."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import _subspace
from ._common import InputError, drive, drive_phases, output_argument, print_json, recorded, require_output
from ._say import pose_check_json, pose_check_manifest, say_orientation, say_partial, warn_opening_cut


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "transfer", help="transfer source poses onto the target",
        description="Transfer the deformation of each source pose onto the target reference. "
                    "Without --correspondence, source and target must share topology.")
    p.add_argument("--source", required=True, type=Path, help="source reference mesh")
    p.add_argument("--target", required=True, type=Path, help="target reference mesh")
    p.add_argument("--poses", required=True, nargs="+",
                   help="source poses: files, a folder, a glob, or an .npz of (frames, n, 3)")
    p.add_argument("-o", "--output", required=True, type=output_argument, help="output folder")
    p.add_argument("--correspondence", type=Path, help="triangle map from `dtviewer correspond` (.npz)")
    p.add_argument("--markers", type=Path,
                   help="marker pairs (.cons/.json): without --correspondence, compute the triangle map "
                        "first (default parameters) and save it as <output>/correspondence.npz")
    p.add_argument("--format", default="obj",
                   help="output format: obj, ply (one file per pose), npz, glb, usd (.usdc), usda "
                        "(one file; default obj)")
    p.add_argument("--fps", type=float, default=24.0,
                   help="glb, usd: animation frames per second, one key per pose (default 24)")
    p.add_argument("--meters-per-unit", type=float, default=1.0,
                   help="usd, glb: the length of one unit of the meshes in metres (default 1): USD's "
                        "metersPerUnit, the GLB node's scale")
    p.add_argument("--up-axis", default="y", type=str.lower, choices=("y", "z"),
                   help="usd, glb: the target's up axis (default y). z (Blender, many scans and CAD): the USD "
                        "stage says upAxis Z, the GLB node turns -90 degrees about X (glTF is +Y up); the "
                        "vertices are written as they are, and obj, ply and npz have no axis to state")
    p.add_argument("--anchor", default="centroid",
                   help="placement: centroid (default; follows the source's centroid), none, vertex:K")
    p.add_argument("--unmatched-weight", type=float, default=None, metavar="W",
                   help="target triangles the correspondence does not reach keep their shape with weight W "
                        f"(||T - I||^2; default {_default_unmatched_weight():g}); 0: they get no equation")
    p.add_argument("--keep-cuts", action="store_true",
                   help="keep the target's coincident vertices apart in the solve, so a cut modelled as a slit "
                        "(closed lips, eyelids) can open; by default they are joined, so UV seams stay closed "
                        "(with --source-basis the rig is built so; a --target-basis rig opens what its "
                        "blendshapes open)")
    p.add_argument("--normals", action="store_true", help="write vertex normals (obj, ply, glb, usd; npz holds none)")
    p.add_argument("--no-check", action="store_true",
                   help="do not check that the source and target references are in a comparable pose (by "
                        "default the verdict --correspondence's file recorded is used, or the check runs: "
                        "with --markers; not comparable: one warning line, or with --strict exit 1)")
    p.add_argument("--strict", action="store_true",
                   help="refuse to transfer (exit 1, nothing written) when the references are not in a "
                        "comparable pose, or (exit 2) when there is no check to go by: a --correspondence "
                        "file that records none, without --markers to run it")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--solver", default="auto",
                   help="sparse solver: auto (default: cholmod with the [fast] extra, else cholespy), "
                        "cholmod, cholespy, splu")
    p.add_argument("--json", action="store_true", help="print one JSON summary object on stdout")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar and no closing summary (notes and warnings are still printed)")
    _subspace.add_arguments(p)   # --target-basis/--source-basis/--bounded/--tikhonov/--objective
    p.set_defaults(func=run)


def _default_unmatched_weight() -> float:
    from dtviewer.core.transfer import UNMATCHED_WEIGHT

    return UNMATCHED_WEIGHT


def unmatched_weight(args) -> float:
    """``--unmatched-weight`` checked (the default when not given)."""
    from dtviewer.core.transfer import TransferError, check_unmatched_weight

    if args.unmatched_weight is None:
        args.unmatched_weight = _default_unmatched_weight()
    try:
        return check_unmatched_weight(args.unmatched_weight)
    except TransferError as exc:
        raise InputError(f"--unmatched-weight: {exc}") from None


def say_opening_cut(args, solver, poses) -> str | None:
    """Warn (one ``dtviewer: warning:`` line on stderr, whatever --quiet says) when a source cut opens
    in a pose while the target's coincident vertices are joined for the solve; returns the warning
    (None: nothing to say)."""
    cut = solver.opening_cut(poses.vertices)
    return None if cut is None else warn_opening_cut(args, cut.message(poses.names[cut.pose]))


def load_mapping(args, source, target):
    """The triangle map for ``args`` and the correspondence computed for it: from --correspondence
    ``(pairs, None)``, else computed from --markers ``(pairs, correspondence)`` (to be saved as
    ``correspondence.npz`` with the outputs), else ``(None, None)`` (identity).

    Then, unless --no-check, the pose check (:func:`pose_check`): the record of the computed map, or
    the one the --correspondence file holds, or the check run now; with --strict a not comparable
    verdict raises :class:`NotComparable`."""
    markers_path = getattr(args, "markers", None)
    if args.correspondence is None and markers_path is None:
        # the identity map: no markers to check the poses with
        if getattr(args, "strict", False):
            raise InputError(f"{args.target}: --strict needs a pose check, and the identity map (no --correspondence "
                             "or --markers) has no markers to run it with: run `dtviewer check` with markers first "
                             "and leave out --strict")
        args.pose_check = {"from": None, "record": None}
        args.fit = None
        return None, None
    from dtviewer.core.correspondence import load_correspondence
    from dtviewer.core.markers import load_markers

    markers = load_markers(markers_path) if markers_path is not None else None
    if args.correspondence is not None:
        corr = load_correspondence(args.correspondence, source, target, markers)
        pose_check(args, source, target, markers, corr, recorded_in=args.correspondence)
        say_fit(args, corr, source, target, markers, args.correspondence, computed=False)
        return corr.pairs, None
    from .correspond import compute

    corr = compute(source, target, markers, markers_path, None, quiet=args.quiet,
                   check=not getattr(args, "no_check", False))
    pose_check(args, source, target, markers, corr)
    say_fit(args, corr, source, target, markers, Path(args.output) / CORRESPONDENCE)
    return corr.pairs, corr


def say_fit(args, corr, source, target, markers, where, computed: bool = True) -> None:
    """Warn of the map's fit as `dtviewer correspond` does (one line when
    :func:`~dtviewer.core.quality.verdict` says ``check`` or ``poor``, whatever --quiet says), for
    the map computed from --markers (``where``: the ``correspondence.npz`` written with the
    outputs) and for a --correspondence file (judged from the report it holds; a report without
    its figures is not judged).  Sets ``args.fit``: ``{"level", "verdict"}`` or None.  Without it a
    map folded by wrong markers went through `transfer` with exit 0 and no word."""
    from dtviewer.core.quality import warn_fit

    got = warn_fit(corr.report, source, target, where, corr if computed else None, markers)
    args.fit = None if got is None else {"level": got[0], "verdict": got[1]}


class NotComparable(Exception):
    """--strict: the references are not in a comparable pose (exit 1, nothing written)."""

    def __init__(self, line: str) -> None:
        super().__init__(line)
        self.line = line


def pose_check(args, source, target, markers, corr, recorded_in=None) -> dict:
    """Are the references in a comparable pose?  Sets and returns ``args.pose_check``: ``{"from":
    "recorded" (the file's record, trusted: no cost) | "ran" (checked now: a file without a trusted
    record, with --markers) | "computed" (the map computed from --markers, checked with it) |
    "none" (nothing to go by: ``why``) | "skipped" (--no-check), "record": the record or None}``.
    Warns in one line when not comparable (:func:`~dtviewer.commands.correspond.warn_not_comparable`),
    says so when there is no check to go by; with --strict raises :class:`NotComparable` (or, with
    no check to go by, :class:`InputError`)."""
    from dtviewer.core.check_record import KEY, UNTRUSTED, file_hashes, record_iter, trusted_record

    from .correspond import warn_not_comparable

    markers_path = getattr(args, "markers", None)
    if getattr(args, "no_check", False):
        args.pose_check = {"from": "skipped", "record": None}
        return args.pose_check
    hashes = file_hashes(corr)
    record, why = trusted_record(corr.report, hashes)
    how = "computed" if recorded_in is None else "recorded"
    if record is None and markers is not None:
        record = drive(record_iter(source, target, markers, hashes), "check", enabled=not args.quiet)
        how = "ran" if recorded_in is not None else "computed"
        if recorded_in is None:
            corr.report[KEY] = record
    if record is None:
        text = (f"{recorded_in}: {UNTRUSTED[why]}, and without --markers the pose check cannot run: pass "
                f"--markers, or run `dtviewer check --source {args.source} --target {args.target} --markers "
                "MARKERS` before transferring")
        args.pose_check = {"from": "none", "record": None, "why": why}
        if args.strict:
            raise InputError(f"{text} (--strict)")
        print(f"dtviewer: note: {text}", file=sys.stderr)
        return args.pose_check
    args.pose_check = {"from": how, "record": record}
    if record.get("ran") and not record["comparable"]:
        if args.strict:
            from dtviewer.core.check_record import warning_text

            raise NotComparable(warning_text(record, str(args.source), str(args.target),
                                             None if markers_path is None else str(markers_path),
                                             None if how != "recorded" else str(recorded_in),
                                             skip="nothing was written (--strict)"))
        warn_not_comparable(record, args.source, args.target, markers_path,
                            where=recorded_in if how == "recorded" else None, report=corr.report)
    elif not record.get("ran"):
        print(f"dtviewer: note: {args.target}: the pose check could not run: {record.get('why')}", file=sys.stderr)
    return args.pose_check


#: exit code for --strict when the references are not comparable (as `dtviewer check`)
NOT_COMPARABLE = 1


#: the triangle map computed by ``--markers``, saved with the outputs
CORRESPONDENCE = "correspondence.npz"


def planned_outputs(args, poses, fmt: str) -> list[str]:
    """Every file the run writes into the output folder (the manifest aside)."""
    from dtviewer.core import export

    if _subspace.wanted(args):
        names = _subspace.extra_outputs(args, poses, fmt)
    else:
        names = export.output_names(poses.names, fmt)
    if args.correspondence is None and getattr(args, "markers", None) is not None:
        names.append(CORRESPONDENCE)
    return names


def run_inputs(args, poses) -> list[tuple[str, object]]:
    """``(role, path)`` of every file the run reads (what no output may replace)."""
    specs = [p for p in args.poses if Path(p).is_file()]   # an .npz of poses
    return [("source", args.source), ("target", args.target), ("markers", getattr(args, "markers", None)),
            ("correspondence", args.correspondence), ("target rig", getattr(args, "target_basis", None)),
            ("source rig", getattr(args, "source_basis", None)),
            *(("poses", p) for p in [*poses.paths, *specs] if p is not None)]


def refuse_overwriting_inputs(args, poses, names: list[str]) -> None:
    """Refuse (before any work, with or without --force) an output that is one of the run's inputs."""
    from dtviewer.core.inputs import refuse_export_inputs

    refuse_export_inputs(args.output, names, run_inputs(args, poses), InputError,
                         fix="choose another output folder (-o): --force never writes over an input")


def run(args) -> int:
    from dtviewer.core import export
    from dtviewer.core.atomic import StagedOutput
    from dtviewer.core.meshio import load_mesh, load_poses
    from dtviewer.core.transfer import Transfer, TransferError, parse_anchor
    from dtviewer.core.transfer_export import export_transfer_iter

    require_output(args)
    fmt = args.format.lower()
    if fmt not in export.FORMATS:
        raise InputError(f"--format {args.format!r}: choose one of {', '.join(export.FORMATS)}")
    if not 0 < args.fps < float("inf"):
        raise InputError(f"--fps {args.fps}: must be a positive number of frames per second")
    if not 0 < args.meters_per_unit < float("inf"):
        raise InputError(f"--meters-per-unit {args.meters_per_unit}: must be a positive length in metres")
    if fmt in ("usd", "usda"):
        from dtviewer.core.usd import require_pxr

        require_pxr()   # before any work: name the [usd] extra if usd-core is missing
    from dtviewer.core.linalg import BACKENDS

    if args.solver not in BACKENDS:
        raise InputError(f"--solver {args.solver!r}: choose one of {', '.join(BACKENDS)}")
    if getattr(args, "strict", False) and getattr(args, "no_check", False):
        raise InputError("--strict --no-check: --strict refuses a transfer the pose check finds not comparable, and "
                         "--no-check skips that check; leave out one of them")
    parse_anchor(args.anchor)
    weight = unmatched_weight(args)
    subspace = _subspace.wanted(args)
    source = load_mesh(args.source)
    target = load_mesh(args.target)
    poses = load_poses(args.poses, source, target)   # a folder's --target file is no pose
    planned = planned_outputs(args, poses, fmt)
    refuse_overwriting_inputs(args, poses, planned)
    # lock the folder, refuse existing outputs (before any long work), stage every file
    with StagedOutput(args.output, planned, force=args.force,
                      manifest=export.MANIFEST) as out:
        try:
            mapping, computed = load_mapping(args, source, target)
        except NotComparable as exc:      # --strict: leaving without a commit writes nothing
            print(f"dtviewer: error: {exc.line}", file=sys.stderr)
            return NOT_COMPARABLE
        if computed is not None:
            args.correspondence = out.final(CORRESPONDENCE)
        if subspace:   # drive a blendshape rig instead of solving free vertices
            if computed is not None:
                computed.save(out.path(CORRESPONDENCE))
            return _subspace.run_subspace(args, source, target, poses, mapping, fmt, out)
        try:
            solver = drive(Transfer.prepare(target, mapping, source=source, anchor=args.anchor,
                                            unmatched_weight=weight, keep_cuts=args.keep_cuts,
                                            backend=args.solver),
                           "factorize", enabled=not args.quiet)
        except TransferError as exc:
            raise InputError(f"{args.source} -> {args.target}: {exc}") from None
        partial = say_partial(args, target, solver.unmatched, weight)
        opening = say_opening_cut(args, solver, poses)
        orientation = say_orientation(args, solver)
        done = drive_phases(export_transfer_iter(
            out, target, poses.vertices, poses.names, transfer=solver, fmt=fmt,
            source_paths=[recorded(p) for p in poses.paths],
            normals=args.normals, fps=args.fps, meters_per_unit=args.meters_per_unit, up_axis=args.up_axis,
            correspondence=computed,
            source=recorded(args.source), target_path=recorded(args.target),
            correspondence_path=recorded(args.correspondence),
            anchor=args.anchor, manifest_extra={"pose_check": pose_check_manifest(args)}),
            {"export": "write", "extras": "write"},
            enabled=not args.quiet)
        outputs, per_pose, write_seconds = done.outputs, done.per_pose_seconds, done.write_seconds
    if args.json:
        print_json({"outputs": [str(p) for p in outputs], "manifest": str(args.output / export.MANIFEST),
                    "frames": len(poses), "factor_seconds": solver.factor_seconds,
                    "per_pose_seconds": per_pose, "write_seconds": write_seconds,
                    "solver": solver.backend, "pairs": len(solver.pairs), "unmatched": partial,
                    "keep_cuts": solver.keep_cuts, "opening_cut": opening, "orientation": orientation,
                    "pose_check": pose_check_json(args), "fit": getattr(args, "fit", None)})
    elif args.quiet is False:
        print(f"wrote {len(outputs)} file(s) to {args.output} (factor {solver.factor_seconds:.2f} s, "
              f"{1000 * sum(per_pose) / max(len(per_pose), 1):.1f} ms per pose)")
    return 0
