"""The pose check a correspondence file records, so that a transfer says what it found.

``dtviewer correspond`` (and a batch's computed maps) runs :func:`~dtviewer.core.check.check_neutral`
on the markers right after the solve and stores its verdict in the file's ``report`` under
:data:`KEY`: :func:`make_record`.  A transfer then reads it at no cost (:func:`trusted_record`)
instead of checking again, and warns when the references are not comparable
(:func:`warning_text`): every transferred frame would carry their difference.

The check is the markers-only one, as ``dtviewer check`` without ``--correspondence`` runs it:
that is the check its thresholds were calibrated with (the paper's horse and camel read 30.1 deg
against the body preset's 35; with the map's dense points 34.6, at the edge of a false alarm), it
costs about a quarter of the horse-camel correspondence where the dense one doubles it, and the
``dtviewer check`` command the warning names reproduces it.

A record is trusted only when it is of this record version, was made with the check's default
parameters and for the meshes and markers of the file it is in (whose own hashes the file's loader
compares with the inputs); otherwise it is as if there were none.  Adding the record needs no new
file version: older readers ignore the report's entries they do not know, and files without it
still load (they record no check).
"""

from __future__ import annotations

import time
from dataclasses import asdict

from .check import CheckError, CheckParams, CheckResult, _plain, check_neutral_iter, verdict_text
from .errors import DtviewerWarning
from .progress import Work

#: the report entry that holds the record
KEY = "check"
#: version of the record's content (a record of another version is not trusted)
RECORD_VERSION = 1
#: the record's regions (the worst first)
RECORD_REGIONS = 8


class PoseCheckWarning(DtviewerWarning):
    """The source and target references are not in a comparable pose: every transferred frame
    carries their difference."""


def default_params() -> dict:
    """The check's parameters as a record holds them (the defaults: ``preset="auto"``...)."""
    return _plain(asdict(CheckParams()))


def hashes_of(source, target, markers) -> dict:
    """``{"source_hash", "target_hash", "markers_hash"}`` of the inputs (as a correspondence file
    records them)."""
    from .correspondence import markers_hash, mesh_hash

    return {"source_hash": mesh_hash(source.vertices, source.faces),
            "target_hash": mesh_hash(target.vertices, target.faces), "markers_hash": markers_hash(markers)}


def file_hashes(corr) -> dict:
    """``{"source_hash", "target_hash", "markers_hash"}`` a correspondence ``corr`` records (what its
    pose check record must have been made for: :func:`trusted_record`)."""
    return {"source_hash": corr.source_hash, "target_hash": corr.target_hash, "markers_hash": corr.markers_hash}


def manifest_entry(how: str | None, rec: dict | None) -> dict:
    """A manifest's ``pose_check``: ``from`` (``how`` the verdict was had), and the record's
    ``comparable`` and ``summary`` when the check ran (else null)."""
    ran = bool(rec and rec.get("ran"))
    return {"from": how, "comparable": rec["comparable"] if ran else None,
            "summary": rec.get("summary") if ran else None}


def make_record(source, target, markers, hashes: dict | None = None) -> dict:
    """:func:`record_iter` run to its end."""
    from .progress import run

    return run(record_iter(source, target, markers, hashes))


def record_iter(source, target, markers, hashes: dict | None = None) -> Work[dict]:
    """Run the markers-only check of ``source`` against ``target`` (yielding its progress, cancellable
    with ``.close()``) and return its record (JSON-able):
    ``version``, ``ran`` (False when the check cannot run, e.g. fewer than 4 markers: ``why``),
    ``comparable``, ``reasons``, ``summary`` (:func:`~dtviewer.core.check.verdict_text`), ``score``,
    ``threshold``, ``stretch_score``, ``stretch_threshold``, ``severity``, ``preset``,
    ``preset_reason``, ``regions`` (name, place, angle_deg, stretch_pct, severity, markers and
    vertex counts), ``orientation`` (kind), ``mode``, ``markers``, ``params`` (asked for),
    ``settings`` (used), ``seconds`` and the inputs' hashes."""
    from .align import AlignmentError
    from .markers import MarkerError

    hashes = hashes or hashes_of(source, target, markers)
    base = _base(len(markers), hashes)
    t0 = time.perf_counter()
    try:
        result = yield from check_neutral_iter(source, target, markers)
    except (CheckError, AlignmentError, MarkerError) as exc:
        return {**base, "ran": False, "comparable": None, "why": str(exc).removeprefix("markers: "),
                "seconds": time.perf_counter() - t0}
    return {**base, **record_of(result), "seconds": time.perf_counter() - t0}


def _base(n_markers: int, hashes: dict) -> dict:
    return {"version": RECORD_VERSION, "mode": "markers only", "markers": int(n_markers),
            "params": default_params(), **hashes}


def record_from(result: CheckResult, n_markers: int, hashes: dict, seconds: float | None = None) -> dict:
    """The record of a markers-only check of the default parameters already run (``result``, e.g.
    the viewer's), for the inputs whose ``hashes`` are given (:func:`hashes_of`), as
    :func:`record_iter` makes it.  The caller vouches that ``result`` is that check of those inputs
    (no correspondence, no source poses, the default parameters)."""
    return {**_base(n_markers, hashes), **record_of(result), "seconds": seconds}


def record_of(result: CheckResult) -> dict:
    """The verdict and figures of a :class:`~dtviewer.core.check.CheckResult` a record keeps."""
    regions = [{"name": r["name"], "place": r.get("place"), "angle_deg": r["angle_deg"],
                "stretch_pct": r["stretch_pct"], "severity": r["severity"], "markers": len(r["markers"]),
                "source_vertices": len(r["source_vertices"]), "target_vertices": len(r["target_vertices"])}
               for r in result.regions[:RECORD_REGIONS]]
    return _plain({"ran": True, "comparable": bool(result.comparable), "reasons": list(result.reasons),
                   "summary": verdict_text(result), "score": result.score, "threshold": result.threshold,
                   "stretch_score": result.stretch_score, "stretch_threshold": result.stretch_threshold,
                   "severity": result.severity, "preset": result.preset, "preset_reason": result.preset_reason,
                   "regions": regions, "region_count": len(result.regions),
                   "orientation": (result.orientation or {}).get("kind"),
                   "settings": result.details.get("settings")})


def trusted_record(report: dict | None, hashes: dict) -> tuple[dict | None, str]:
    """``(record, "")`` when ``report`` (a correspondence file's) holds a record this version trusts
    for the inputs whose ``hashes`` are given (:func:`hashes_of`; ``markers_hash`` may be left out
    when the markers are not known); else ``(None, why)``: ``"none"`` (no record), ``"version"``
    (another record version), ``"params"`` (other check parameters), ``"inputs"`` (made for
    other meshes or markers) or ``"damaged"`` (its fields not of the types this version writes)."""
    rec = (report or {}).get(KEY)
    if not isinstance(rec, dict):
        return None, "none"
    if rec.get("version") != RECORD_VERSION:
        return None, "version"
    if rec.get("params") != default_params():
        return None, "params"
    for key, value in hashes.items():
        if value is not None and rec.get(key) != value:
            return None, "inputs"
    if not isinstance(rec.get("ran"), bool) or (rec["ran"] and not _well_formed(rec)):
        return None, "damaged"
    return rec, ""


def _well_formed(rec: dict) -> bool:
    """Whether a record of a check that ran has the fields a transfer reads, of the types
    :func:`record_of` writes (a file edited by hand or by a script must not crash the warning)."""
    def whole(x):
        return isinstance(x, int) and not isinstance(x, bool)

    regions, reasons = rec.get("regions"), rec.get("reasons")
    return (isinstance(rec.get("comparable"), bool) and isinstance(rec.get("summary"), str)
            and isinstance(reasons, list) and all(isinstance(r, str) for r in reasons)
            and isinstance(regions, list)
            and all(isinstance(r, dict) and isinstance(r.get("name"), str) for r in regions)
            and whole(rec.get("region_count", len(regions))))


#: why a record is not used, in a sentence's words
UNTRUSTED = {"none": "records no pose check (made by an older dtviewer or with --no-check)",
             "version": "records a pose check of another dtviewer version",
             "params": "records a pose check made with other parameters",
             "inputs": "records a pose check made for other meshes or markers",
             "damaged": "records a pose check that is damaged (not as dtviewer writes it)"}


def differs_text(rec: dict) -> str:
    """What the record found different, e.g. ``local rotation 83.6 deg > 35 deg at +y -z (and 1 more
    region)``."""
    text = str(rec.get("summary", "not comparable")).removeprefix("not comparable: ")
    regions = rec.get("regions") or []
    if regions and "mirrored" not in (rec.get("reasons") or []):
        more = int(rec.get("region_count", len(regions))) - 1
        text += f" at {regions[0]['name']}" + (f" (and {more} more region{'s' if more > 1 else ''})"
                                               if more > 0 else "")
    return text


#: the warning's last words: how to skip the check
SKIP = "--no-check skips this check"


def warning_text(rec: dict, source: str, target: str, markers: str | None, where: str | None = None,
                 skip: str = SKIP) -> str:
    """The one line that says the references are not comparable, what differs and the fix."""
    from_ = f", recorded in {where}" if where else ""
    if "mirrored" in (rec.get("reasons") or []):       # the summary is the orientation's message and fix
        return f"{target}: {differs_text(rec)} (the pose check{from_.replace(',', '')}); {skip}"
    return (f"{target}: not in a pose comparable to the source {source}'s ({differs_text(rec)}{from_}); every "
            f"transferred frame carries the difference: pose the target like the source (`dtviewer check "
            f"--source {source} --target {target} --markers {markers or 'MARKERS'}` for details); {skip}")


def markers_doubt_line(report, record: dict, source, target, markers=None, where=None, skip: str = "") -> str | None:
    """The pose check's not-comparable line when the correspondence's ``report`` records markers
    that look 1-based or fit no rotation and scale (``markers_one_based``, ``markers_unrelated``):
    the difference the check measures is then the markers', so the line says to fix the marker
    file, not to pose the target; None for other markers (or a mirrored target, whose line is the
    orientation's).  ``record``: the pose check's (:mod:`dtviewer.core.check_record`), not
    comparable; ``where``: the file it was recorded in; ``skip``: the line's last clause."""
    report = report if isinstance(report, dict) else {}
    doubt = ("look 1-based" if report.get("markers_one_based")
             else "fit no rotation and scale between the meshes" if report.get("markers_unrelated") else None)
    if doubt is None or "mirrored" in (record.get("reasons") or []):
        return None
    recorded = f", recorded in {where}" if where else ""
    return (f"{target}: the pose check finds it not in a pose comparable to the source {source}'s "
            f"({differs_text(record)}{recorded}), but the markers{'' if markers is None else f' of {markers}'} "
            f"{doubt} (see above): that difference is theirs, not the poses'; fix the marker file first, "
            f"then solve again" + (f"; {skip}" if skip else ""))


def verdict_word(rec: dict | None) -> str:
    """``COMPARABLE``, ``NOT COMPARABLE`` or ``not checked`` (no record, or the check could not run)."""
    if rec is None or not rec.get("ran"):
        return "not checked"
    return "COMPARABLE" if rec["comparable"] else "NOT COMPARABLE"
