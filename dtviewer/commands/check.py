"""``dtviewer check``: are the source and target references in a comparable pose?

Exit code 0 when comparable, 1 when not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ._common import InputError, print_json

#: exit code for "not comparable"
NOT_COMPARABLE = 1


def register(sub: argparse._SubParsersAction) -> None:
    from dtviewer.core.check import PRESET_NAMES, PRESETS

    face, body = PRESETS["face"], PRESETS["body"]
    p = sub.add_parser(
        "check", help="check that the two reference meshes are in a comparable (neutral) pose",
        description="Compare the pose of the source and target reference meshes before a transfer: "
                    "after a similarity alignment from the markers, the local rotation and stretch "
                    "around the markers are compared; a bent limb, an open jaw or a turned head is "
                    "reported with its markers and vertices. With --poses, a source pose that matches "
                    "the target clearly better than the source reference is named and the verdict is "
                    "'not comparable'; with the face preset, so is a source reference that is not the "
                    "rest pose of its own poses (a smile, raised brows), and a pose at rest is named. "
                    "Exit 0 when comparable, 1 when not, 2 on bad input.")
    p.add_argument("--source", required=True, type=Path, help="source reference mesh")
    p.add_argument("--target", required=True, type=Path, help="target reference mesh")
    p.add_argument("--markers", required=True, type=Path, help="marker pairs (.cons or .json)")
    p.add_argument("--correspondence", type=Path,
                   help="triangle map from `dtviewer correspond` (.npz), for a denser analysis")
    p.add_argument("--poses", nargs="+",
                   help="source poses (files, a folder, a glob or an .npz): name the one closest to the "
                        "target's pose, flag the reference when one matches clearly better or (face preset) "
                        "when it is not the rest pose of these poses, and (with --preset auto) tell faces "
                        "from bodies")
    p.add_argument("--preset", choices=PRESET_NAMES, default="auto",
                   help=f"thresholds for faces ({face.threshold_deg:g} deg rotation, "
                        f"{face.stretch_threshold_pct:g} %% stretch) or bodies ({body.threshold_deg:g} deg "
                        "rotation, stretch not judged); auto (default) chooses from the source poses, "
                        "else from the meshes (an open surface is a face mask)")
    p.add_argument("--threshold", type=float, default=None,
                   help="largest local rotation (degrees) still comparable (default: the preset's)")
    p.add_argument("--stretch-threshold", type=float, default=None, metavar="PCT",
                   help="largest local stretch (per cent) still comparable (default: the preset's; "
                        "inf: do not judge the stretch)")
    p.add_argument("--rest-threshold", type=float, default=None, metavar="DEG",
                   help=f"with --poses: largest local rotation (degrees) of the source reference from the "
                        f"rest state of its poses (default: the preset's, {face.rest_threshold_deg:g} for faces, "
                        "not judged for bodies; inf: not judged)")
    p.add_argument("--rest-stretch-threshold", type=float, default=None, metavar="PCT",
                   help=f"with --poses: largest local stretch (per cent) of the source reference from the "
                        f"rest state of its poses (default: the preset's, {face.rest_stretch_threshold_pct:g} %% "
                        "for faces, not judged for bodies; inf: not judged)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from dtviewer.core.align import AlignmentError
    from dtviewer.core.check import CheckError, check_neutral
    from dtviewer.core.markers import MarkerError
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import load_mesh, load_poses

    if args.threshold is not None and not (0 < args.threshold < 180):
        raise InputError(f"--threshold {args.threshold:g}: choose an angle in degrees between 0 and 180.")
    if args.stretch_threshold is not None and not args.stretch_threshold > 0:
        raise InputError(f"--stretch-threshold {args.stretch_threshold:g}: choose a positive percentage "
                         "(inf: do not judge the stretch).")
    for flag, value in (("--rest-threshold", args.rest_threshold),
                        ("--rest-stretch-threshold", args.rest_stretch_threshold)):
        if value is not None and not value > 0:
            raise InputError(f"{flag} {value:g}: choose a positive value (inf: the rest pose is not judged).")
    source = load_mesh(args.source)
    target = load_mesh(args.target)
    markers = load_markers(args.markers, source, target)
    args.markers_doubt = _say_unrelated(args, source, target, markers)
    correspondence = None
    if args.correspondence is not None:
        from dtviewer.core.correspondence import load_correspondence

        correspondence = load_correspondence(args.correspondence, source, target, markers)
    # a folder's --target file of another topology is no pose (as in transfer); a target of the source's
    # topology may well be one of its poses (which one is what the check then says)
    same = target.n_vertices == source.n_vertices and np.array_equal(target.faces, source.faces)
    poses = load_poses(args.poses, source, None if same else target) if args.poses else None
    if poses is not None:
        _say_opening_cut(args, source, target, poses)
    units = pose_units(poses, source) if poses is not None else None
    try:
        result = check_neutral(source, target, markers, correspondence, poses, preset=args.preset,
                               threshold_deg=args.threshold, stretch_threshold_pct=args.stretch_threshold,
                               rest_threshold_deg=args.rest_threshold,
                               rest_stretch_threshold_pct=args.rest_stretch_threshold)
    except (CheckError, AlignmentError, MarkerError) as exc:
        # the files are validated by now: what is left is about the markers
        raise InputError(f"{args.markers}: {str(exc).removeprefix('markers: ')}") from None
    winding = winding_findings(source, target)
    if args.json:
        out = result.to_dict()
        out["source"] = str(args.source)
        out["target"] = str(args.target)
        out["winding"] = winding
        out["pose_units"] = units
        # the markers fit no rotation and scale, or look 1-based (the warning's words; None: neither)
        out["markers_warning"] = args.markers_doubt
        # ``index`` is the pose's array index (0-based); ``frame`` its number as the report and the
        # manifests say it (from 1)
        if out["best_source_pose"] is not None and poses is not None:
            path = poses.paths[out["best_source_pose"]["index"]]
            out["best_source_pose"]["file"] = str(path) if path is not None else None
            out["best_source_pose"]["frame"] = out["best_source_pose"]["index"] + 1
        if out.get("rest_pose") is not None and poses is not None:
            path = poses.paths[out["rest_pose"]["closest_pose"]["index"]]
            out["rest_pose"]["closest_pose"]["file"] = str(path) if path is not None else None
            out["rest_pose"]["closest_pose"]["frame"] = out["rest_pose"]["closest_pose"]["index"] + 1
        print_json(out)
    else:
        print(format_report(result, args, poses, winding))
    return 0 if result.comparable else NOT_COMPARABLE


def pose_units(poses, source) -> dict:
    """``--json``'s ``pose_units``: the poses that look exported in another unit than the source
    reference (:func:`~dtviewer.core.meshio.other_unit`: the median ratio of their edges' lengths to
    the reference's beyond ``band`` times either way), as the warning on stderr says:
    ``{"band", "other_unit": [{"index", "name", "file", "edge_ratio", "scale_by"}], "warning"}``
    (``warning`` that line, null when every pose has the reference's size)."""
    from dtviewer.core.meshio import UNIT_BAND, other_unit

    scale, off, message = other_unit(poses, source)
    return {"band": UNIT_BAND, "warning": message,
            "other_unit": [{"index": int(i), "name": poses.names[i],
                            "file": str(poses.paths[i]) if poses.paths[i] is not None else None,
                            "edge_ratio": float(scale[i]), "scale_by": float(1 / scale[i])} for i in off]}


def winding_findings(source, target) -> dict:
    """Faces wound against their neighbours on either mesh
    (:func:`~dtviewer.core.correspondence.consistent_winding`, tens of milliseconds on the paper's
    camel): ``{"source": {"rewound", "first_face"}, "target": ...}`` (``first_face`` None when
    none). They do not change the check (it measures the vertices over the surface's edges), but the
    correspondence treats them as turned and warns; said here so that they are fixed before."""
    from dtviewer.core.correspondence import consistent_winding

    out = {}
    for side, mesh in (("source", source), ("target", target)):
        turned = consistent_winding(mesh.vertices, mesh.faces)[1]
        out[side] = {"rewound": int(turned.size), "first_face": int(turned[0]) if turned.size else None}
    return out


def winding_lines(args, winding: dict | None) -> list[str]:
    """The report's lines for :func:`winding_findings` (none when both meshes are wound consistently)."""
    lines = []
    for side, path in (("source", args.source), ("target", args.target)):
        w = (winding or {}).get(side) or {}
        if w.get("rewound"):
            lines.append(f"  note: {path.name}: {w['rewound']:,} faces are wound against their neighbours (first "
                         f"face {w['first_face']}): the check is not affected, the correspondence treats them as "
                         "turned; fix the normals in the modeller, e.g. Recalculate Outside")
    return lines


def _times(ratio: float) -> str:
    return f"{ratio:.1f} times" if ratio < 100 else "over 100 times"


def _say_opening_cut(args, source, target, poses) -> None:
    """Warn when a source cut opens in a pose while the transfer would join the target's coincident
    vertices (as ``dtviewer transfer`` warns)."""
    import warnings

    from dtviewer.core.weld import OpeningCutWarning, opening_cut, weld

    cut = opening_cut(source.vertices, poses.vertices) if weld(target.vertices) is not None else None
    if cut is not None:
        warnings.warn(f"{args.source}: {cut.message(poses.names[cut.pose], 'pass --keep-cuts to dtviewer transfer')}",
                      OpeningCutWarning, stacklevel=2)


def format_report(result, args, poses=None, winding: dict | None = None) -> str:
    """The human-readable report (``winding``: :func:`winding_findings`)."""
    from dtviewer.core.meshio import frame_label

    verdict = "COMPARABLE" if result.comparable else "NOT COMPARABLE"
    mode = "markers + correspondence" if result.details.get("dense") else "markers only"
    stretch = (f"threshold {result.stretch_threshold:g} %" if result.stretch_threshold is not None
               and math.isfinite(result.stretch_threshold) else "not judged")
    lines = [
        f"{args.source.name} vs {args.target.name}: {verdict}",
        f"  {result.preset} preset: {result.preset_reason}",
        f"  rotation {result.score:.1f} deg (threshold {result.threshold:g} deg), stretch "
        f"{result.stretch_score:.0f} % ({stretch}): the largest local rotation and stretch left after "
        f"aligning the meshes; {mode}, {result.details.get('markers')} markers",
    ]
    o = result.orientation or {}
    if o.get("message"):
        lines.append(f"  {dict(turned='note: ', skewed='warning: ').get(o['kind'], '')}{o['message']}")
    if result.regions:
        lines.append(f"  {len(result.regions)} region(s) in a different pose (worst first):")
        for i, r in enumerate(result.regions, 1):
            ids = ", ".join(str(m) for m in r["markers"][:12]) + (" ..." if len(r["markers"]) > 12 else "")
            lines.append(f"    {i}. {r['name']}: rotated {r['angle_deg']:.0f} deg, stretched {r['stretch_pct']:.0f} %; "
                         f"markers {ids}; {len(r['source_vertices'])} source / {len(r['target_vertices'])} "
                         "target vertices")
    b = result.best_source_pose
    if b is not None:
        if b["clearly_better"]:
            lines.append(f"  source pose {frame_label(b['index'], b['name'])} matches the target clearly better than the "
                         f"source reference (severity {b['severity']:.2f} against {result.severity:.2f}; "
                         f"{_times(b['improvement_ratio'])} lower where the reference differs most)")
            lines.append("  -> use that pose as the source reference instead.")
        elif b["severity"] >= result.severity:
            # no pose is closer: naming the least far one "closest to the target's pose" read as a
            # pose closer than the reference
            count = f"its {len(poses)} poses" if poses is not None else "its poses"
            lines.append(f"  the source reference is closer to the target's pose than any of {count} "
                         f"(severity {result.severity:.2f}; the closest pose, {frame_label(b['index'], b['name'])}, "
                         f"{b['severity']:.2f})")
        else:
            lines.append(f"  closest source pose to the target's pose: "
                         f"{frame_label(b['index'], b['name'])} "
                         f"(severity {b['severity']:.2f} against {result.severity:.2f} for the reference, not "
                         f"clearly better{'; not comparable either' if not b['comparable'] else ''})")
    rest = result.rest_pose
    if rest is not None:
        c = rest["closest_pose"]
        limits = f"thresholds {rest['threshold_deg']:g} deg, {rest['stretch_threshold_pct']:g} %"
        if rest["at_rest"]:
            lines.append(f"  the source reference is the rest pose of its {rest['frames']} poses (rotation "
                         f"{rest['score']:.1f} deg, stretch {rest['stretch_pct']:.1f} % from their rest state; {limits})")
        else:
            lines.append(f"  the source reference is NOT the rest pose of its {rest['frames']} poses: rotation "
                         f"{rest['score']:.1f} deg, stretch {rest['stretch_pct']:.1f} % from their rest state "
                         f"({limits}) in {len(rest['regions'])} region(s):")
            for i, r in enumerate(rest["regions"], 1):
                lines.append(f"    {i}. {r['name']}: rotated {r['angle_deg']:.1f} deg, stretched {r['stretch_pct']:.1f} %; "
                             f"{len(r['source_vertices'])} source vertices")
            if c["at_rest"]:
                lines.append(f"  -> source pose {frame_label(c['index'], c['name'])} is at rest: use it as the source "
                             "reference (unless the target is in the same expression there: the rest-pose test "
                             "does not look at the target)")
            else:
                lines.append(f"  no source pose is at rest everywhere (closest: {frame_label(c['index'], c['name'])}, "
                             f"rest severity {c['severity']:.2f}); give a neutral source reference")
        if rest["unjudged"]:
            lines.append(f"  no pose shows a rest state at {'; '.join(rest['unjudged'])} (fewer than "
                         f"{rest['support_frames']} frames at rest there): the rest pose is not judged there")
    lines += winding_lines(args, winding)
    if not result.comparable and getattr(args, "markers_doubt", None):
        # markers on the wrong vertices (1-based, or for other meshes): posing would not help
        lines.append(f"  Fix the marker file {args.markers} first (see the warning above): with its markers on other "
                     "vertices than picked, this verdict is about the markers, not the poses.")
    elif not result.comparable and b is None and "mirrored" not in result.reasons:
        lines.append("  Pose the meshes alike (or pass --poses to find a source pose that matches) "
                     "before transferring: the difference would be copied into every result.")
    return "\n".join(lines)


def _say_unrelated(args, source, target, markers) -> str | None:
    """Warn when the markers fit no rotation and scale (:func:`~dtviewer.core.align.unrelated_text`)
    or look 1-based (:func:`~dtviewer.core.correspondence.one_based_text`): the verdict below is then
    about the markers, not the poses.  Returns the warning's words (None: neither)."""
    import warnings

    import numpy as np

    from dtviewer.core.align import unrelated_text
    from dtviewer.core.markers import MarkerWarning

    pairs = np.asarray(markers.pairs, np.int64)
    text = unrelated_text(source.vertices[pairs[:, 0]], target.vertices[pairs[:, 1]])
    if text is None:      # markers of a 1-based file read as 0-based: each on the next vertex
        from dtviewer.core.correspondence import one_based_text

        text = one_based_text(source.vertices, target.vertices, pairs)
    if text is not None:
        warnings.warn(f"{args.markers}: {text}", MarkerWarning, stacklevel=2)
    return text
