"""``dtviewer transfer --target-basis``: drive a target blendshape rig by subspace transfer.

Called from :mod:`dtviewer.commands.transfer` once the meshes, poses and
triangle map are loaded.  Writes the meshes (``--format``), ``weights.csv``
(one row per frame, one named column per blendshape), a GLB whose morph
targets are the rig's blendshapes and whose animation keys the solved weights
(``animation.glb``; with ``--format glb`` that GLB is the mesh output
``sequence.glb``) and ``manifest.json``.  With ``--fit-error`` the free
transfer is solved too and ``fit-error.csv`` says, per frame, how far the
rig's result is from it (mean and max, % of the target's bounding-box
diagonal): where the rig cannot express what the source does.

``--keep-cuts`` builds the ``--source-basis`` rig (and solves the ``--fit-error`` free transfer)
with the target's coincident vertices apart, so blendshapes can open a slit such as closed lips;
the subspace solve itself joins nothing (a rig opens a slit if its blendshapes do).  A source cut
that opens while the rig cannot open the target's is warned about, as the free transfer does.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ._common import InputError, drive, print_json, recorded
from ._say import pose_check_json, pose_check_manifest, say_orientation, say_partial, warn_opening_cut


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The subspace options of ``dtviewer transfer``."""
    g = p.add_argument_group("subspace transfer (drive a blendshape rig: Face2Face)")
    g.add_argument("--target-basis", type=Path, metavar="RIG",
                   help="the target's rig: .npz (neutral, basis (K, n, 3) deltas, names) or a folder of "
                        "blendshape meshes with the target's topology; solve blendshape weights per frame")
    g.add_argument("--source-basis", type=Path, metavar="RIG",
                   help="the target has no rig: build one by transferring these source blendshapes with the "
                        "full transfer (saved as OUTPUT/target-rig.npz), then drive it")
    g.add_argument("--bounded", action="store_true", help="keep every weight in [0, 1]")
    g.add_argument("--tikhonov", type=float, default=0.0, metavar="LAMBDA",
                   help="regularize the weights: + LAMBDA * mean(diag(A^T A)) * |w|^2 (default 0)")
    g.add_argument("--objective", default="edge", choices=("edge", "full"),
                   help="edge: Face2Face's edge form (default); full: the full transfer's objective in "
                        "the rig's span")
    g.add_argument("--fit-error", action="store_true",
                   help="also solve the free transfer and write fit-error.csv: per frame, the mean and max "
                        "distance of the rig's result from it (%% of the target's bounding-box diagonal)")


def wanted(args) -> bool:
    """Whether the subspace options ask for a subspace transfer (and they are consistent)."""
    on = args.target_basis is not None or args.source_basis is not None
    if args.target_basis is not None and args.source_basis is not None:
        raise InputError("--target-basis and --source-basis: give one (a target rig, or source blendshapes "
                         "to build it from)")
    if not on and (args.bounded or args.tikhonov or args.objective != "edge" or getattr(args, "fit_error", False)):
        raise InputError("--bounded, --tikhonov, --objective and --fit-error need --target-basis "
                         "(or --source-basis)")
    if not (args.tikhonov >= 0 and args.tikhonov < float("inf")):
        raise InputError(f"--tikhonov {args.tikhonov}: must be a finite number >= 0")
    return on


def _free_transfer(args, source, target, mapping):
    """The full (free-vertex) transfer with the command's anchor and solver."""
    from dtviewer.core.transfer import Transfer, TransferError

    try:   # driven: a signal during its factorization takes effect at once (commands._calls)
        return drive(Transfer.prepare(target, mapping, source=source, anchor=args.anchor,
                                      unmatched_weight=args.unmatched_weight,
                                      keep_cuts=getattr(args, "keep_cuts", False), backend=args.solver),
                     "factorize", enabled=False)
    except TransferError as exc:
        raise InputError(f"{args.source} -> {args.target}: {exc}") from None


def say_rig_opening_cut(args, solver, free, poses) -> str | None:
    """Warn (one ``dtviewer: warning:`` line on stderr, whatever --quiet says) when a source cut
    opens in a pose while the rig cannot open the target's (a rig built without --keep-cuts opens
    none), or, with --fit-error, while the free transfer it is measured against joins them; returns
    the warning (None: nothing to say)."""
    from dtviewer.core.subspace import RIG_JOINED

    keep_cuts = bool(getattr(args, "keep_cuts", False))
    cut = solver.opening_cut(poses.vertices)
    if cut is not None:
        fix = ("drive a rig whose blendshapes open them" if args.source_basis is None else
               "give the source rig blendshapes that open them" if keep_cuts else
               "pass --keep-cuts (the rig is then built with them apart)")
        text = cut.message(poses.names[cut.pose], fix, joined=RIG_JOINED)
    elif free is not None and (cut := free.opening_cut(poses.vertices)) is not None:
        text = cut.message(poses.names[cut.pose], "pass --keep-cuts",
                           joined="the free transfer that --fit-error measures the rig against joins the "
                                  "target's cuts")
    else:
        return None
    return warn_opening_cut(args, text)


#: the rig built by --source-basis, saved with the outputs
RIG = "target-rig.npz"


def say_rig_placement(args, source, poses, target, result) -> list[str]:
    """Warn (whatever --quiet says) when the rig's meshes ``result`` stay behind the source poses'
    motion as a whole (:func:`~dtviewer.core.subspace.warn_root_motion`: a rig's meshes, neutral +
    weighted blendshapes, carry no translation), and when ``--anchor`` is given with a ``--target-basis`` rig,
    whose meshes no anchor places; returns the warnings' lines."""
    import warnings

    from dtviewer.core.subspace import RigPlacementWarning, warn_root_motion
    from dtviewer.core.transfer import parse_anchor

    lines = []
    if source is not None:
        line = warn_root_motion(source, poses.vertices, target, result, poses.names, args.source,
                                "move the rig's node by the poses' motion, or transfer without --target-basis")
        lines += [line] if line else []
    if args.target_basis is not None and parse_anchor(args.anchor) != ("centroid", None):
        line = (f"--anchor {args.anchor}: the meshes of a --target-basis rig are its neutral plus the weighted "
                "blendshapes, which no anchor places (it places the free transfer only, which --fit-error "
                "compares after removing the best translation); leave --anchor out")
        warnings.warn(line, RigPlacementWarning, stacklevel=2)
        lines.append(line)
    return lines


def extra_outputs(args, poses, fmt: str) -> list[str]:
    """Every file of a subspace run (meshes, weights, rig GLB, fit error, built rig; not the manifest)."""
    from dtviewer.core.rig_export import rig_output_names

    names = rig_output_names(poses.names, fmt, fit_error=args.fit_error)
    if args.source_basis is not None:
        names.append(RIG)
    return names


def run_subspace(args, source, target, poses, mapping, fmt: str, out) -> int:
    """Solve the weights and write everything into ``out`` (a
    :class:`~dtviewer.core.atomic.StagedOutput`, committed with the manifest)."""
    from dtviewer.core import export
    from dtviewer.core.rig_export import export_rig_sequence, rig_glb_path
    from dtviewer.core.subspace import (SubspaceError, SubspaceTransfer, build_target_rig_iter, check_rig_memory,
                                        load_target_basis, rig_fit_error)

    keep_cuts = bool(getattr(args, "keep_cuts", False))
    rig_seconds = 0.0
    free = None   # the free transfer: builds the rig (--source-basis) and measures the fit (--fit-error)
    if args.source_basis is not None:
        source_rig = load_target_basis(args.source_basis, source, role="source")
        t0 = time.perf_counter()
        free = _free_transfer(args, source, target, mapping)
        rig = drive(build_target_rig_iter(source, source_rig, target, mapping, transfer=free),
                    "rig", enabled=not args.quiet)
        rig_seconds = time.perf_counter() - t0
        rig.save(out.path(RIG))
        rig.path = out.final(RIG)
        rig_from = str(args.source_basis)
    else:
        # a rig too big to solve is refused before it is loaded (the solver checks again, exactly)
        check_rig_memory(args.target_basis, target, source, len(mapping) if mapping is not None else target.n_faces,
                         args.objective, len(poses))
        rig = load_target_basis(args.target_basis, target)
        rig_from = str(args.target_basis)
    try:
        solver = drive(SubspaceTransfer.prepare(target, rig, mapping, source=source, objective=args.objective,
                                                bounds=(0.0, 1.0) if args.bounded else None,
                                                tikhonov=args.tikhonov, unmatched_weight=args.unmatched_weight,
                                                n_frames=len(poses)),
                       "precompute", enabled=not args.quiet)
    except SubspaceError as exc:
        raise InputError(f"{args.source} -> {args.target}: {exc}") from None
    partial = say_partial(args, target, solver.unmatched, args.unmatched_weight)
    if args.fit_error and free is None:
        free = _free_transfer(args, source, target, mapping)
    opening = say_rig_opening_cut(args, solver, free if args.fit_error else None, poses)   # before the solves
    orientation = say_orientation(args, solver)
    per_pose: list[float] = []
    weights, result = drive(solver.sequence(poses.vertices, names=poses.names), "subspace", enabled=not args.quiet,
                            on_item=lambda p: per_pose.append(p.data["seconds"]))
    say_rig_placement(args, source, poses, target, result)
    fit = None
    if args.fit_error:
        free_result = drive(free.sequence(poses.vertices), "free transfer", enabled=not args.quiet)
        fit = rig_fit_error(result, free_result, target.vertices)
    t0 = time.perf_counter()
    written = drive(export_rig_sequence(
        out, target.faces, rig, weights, result, poses.names, fmt, normals=args.normals,
        fps=args.fps, meters_per_unit=args.meters_per_unit, up_axis=args.up_axis, name=target.name, fit_error=fit,
        surface=target.surface, source=recorded(args.source), target=recorded(args.target),
        correspondence=recorded(args.correspondence), anchor=args.anchor,
        source_paths=[recorded(p) for p in poses.paths],
        manifest_extra={"rig": recorded(rig_from), "rig_built": args.source_basis is not None,
                        "objective": args.objective, "bounded": bool(args.bounded), "tikhonov": args.tikhonov,
                        "unmatched_weight": args.unmatched_weight, "keep_cuts": keep_cuts,
                        "target_unmatched": partial["target_unmatched"], "pose_check": pose_check_manifest(args)}),
        "write", enabled=not args.quiet)
    write_seconds = time.perf_counter() - t0
    out = out.folder
    glb_path = rig_glb_path(out, fmt)
    outputs = [p for p in written if p in set(export.output_paths(out, poses.names, fmt))] if fmt != "glb" else []
    if args.json:
        print_json({"outputs": [str(p) for p in outputs], "weights": str(out / "weights.csv"),
                    "glb": str(glb_path), "manifest": str(out / "manifest.json"), "frames": len(poses),
                    "blendshapes": rig.K, "objective": args.objective, "bounded": bool(args.bounded),
                    "rig_seconds": rig_seconds, "precompute_seconds": solver.precompute_seconds,
                    "condition_number": solver.condition_number,
                    "per_pose_seconds": per_pose, "write_seconds": write_seconds, "pairs": len(solver.pairs),
                    "unmatched": partial, "keep_cuts": keep_cuts,
                    "opening_cut": opening, "orientation": orientation, "pose_check": pose_check_json(args), "fit_error": None if fit is None else {
                        "csv": str(out / "fit-error.csv"), "mean_pct": fit[0].tolist(),
                        "max_pct": fit[1].tolist()}})
    elif not args.quiet:
        print(f"wrote {len(outputs)} mesh(es), weights.csv and {glb_path.name} to {out} "
              f"({rig.K} blendshapes, precompute {solver.precompute_seconds:.2f} s, "
              f"{1000 * sum(per_pose) / max(len(per_pose), 1):.2f} ms per pose)")
        if fit is not None and len(poses):
            worst = int(fit[1].argmax())
            print(f"rig fit error (fit-error.csv): mean {fit[0].mean():.3g} % of the target's diagonal, "
                  f"worst {fit[1][worst]:.3g} % at frame {poses.names[worst]}")
    return 0
