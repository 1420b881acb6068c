"""What ``dtviewer transfer`` says about a run, free or driving a rig (:mod:`._subspace`): the
partial map's line, an opening cut's warning, the target's orientation, the pose check's JSON and
manifest entries.  Both :mod:`.transfer` and :mod:`._subspace` import them from here."""

from __future__ import annotations

import sys


def partial_summary(target, unmatched, weight: float) -> tuple[dict, str | None]:
    """What the transfer does with the target triangles the map does not reach: a JSON-able dict
    (``target_unmatched`` share of triangles, ``target_unmatched_area``, ``regions``,
    ``unmatched_weight``, ``treatment``) and the line to print (None when every triangle is matched)."""
    from dtviewer.core.correspondence import REPORT_REGIONS
    from dtviewer.core.regions import regions

    found = regions(target.vertices, target.faces, unmatched)
    share = float(sum(r.share for r in found))
    area = float(sum(r.area_share for r in found))
    treatment = "identity" if weight > 0 else "none"
    info = {"target_unmatched": share, "target_unmatched_area": area,
            "regions": [r.to_dict() for r in found[:REPORT_REGIONS]], "region_count": len(found),
            "unmatched_weight": weight, "treatment": treatment if found else None}
    if not found:
        return info, None
    shown = ", ".join(f"{r.name} {r.area_share:.1%}" for r in found[:3]) + (", ..." if len(found) > 3 else "")
    how = (f"they keep their shape and follow the matched part (--unmatched-weight {weight:g})" if weight > 0
           else "they get no equation and vertices only they use stay put (--unmatched-weight 0)")
    line = (f"{target.path or target.name}: {share:.1%} of the target's triangles ({area:.1%} of its area) are "
            f"not reached by the correspondence, in {len(found)} region(s) ({shown}); {how}")
    return info, line


def say_partial(args, target, unmatched, weight: float) -> dict:
    """Print the partial-map line on stderr (--quiet too: it drops the progress bars, not what the run
    says about its result) and return the JSON-able summary."""
    info, line = partial_summary(target, unmatched, weight)
    if line:
        print(line, file=sys.stderr)
    return info


def warn_opening_cut(args, text: str) -> str:
    """Warn ``text``, an opening cut's message, as an :class:`OpeningCutWarning` naming the source;
    returns the warning's line."""
    import warnings

    from dtviewer.core.weld import OpeningCutWarning

    line = f"{args.source}: {text}"
    warnings.warn(line, OpeningCutWarning, stacklevel=3)
    return line


def say_orientation(args, solver) -> dict | None:
    """Say how the target's axes sit relative to the source's (:attr:`Transfer.orientation`): a
    ``dtviewer: note:`` line on stderr (--quiet too) when the deformation is carried turned by an
    axis rotation, a warning (whatever --quiet says) when the target is turned by something else or
    mirrored; returns the JSON-able record (None without a source)."""
    import warnings

    from dtviewer.core.align import OrientationWarning

    o = getattr(solver, "orientation", None)
    if o is None:
        return None
    text = o.message()
    if text is not None and o.kind == "turned":
        print(f"dtviewer: note: {args.target}: {text}", file=sys.stderr)
    elif text is not None:
        warnings.warn(f"{args.target}: {text}", OrientationWarning, stacklevel=2)
    return o.to_dict()


def pose_check_json(args) -> dict:
    """``--json``'s ``pose_check``: ``from`` (see :func:`pose_check`; null for the identity map),
    ``comparable`` (null when not checked), ``summary`` and the ``record``."""
    from dtviewer.core.check_record import manifest_entry

    pc = getattr(args, "pose_check", None) or {"from": None, "record": None}
    return {**manifest_entry(pc.get("from"), pc.get("record")), "record": pc.get("record")}


def pose_check_manifest(args) -> dict:
    """The manifest's ``pose_check``: ``from``, ``comparable`` and ``summary`` of :func:`pose_check_json`."""
    return {k: v for k, v in pose_check_json(args).items() if k != "record"}
